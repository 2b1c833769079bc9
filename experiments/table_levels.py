"""The replay tables' levels (`Exact.levels`) against speed, in one process.

    python experiments/table_levels.py [--out experiments/results]   # writes table_levels.{json,png}

Scene 1 (the reference scene, 20 periods): its RMS objective of d, forward and value_and_grad,
with the tables `prepare` sizes (4 levels) and with 6; the reference damper's two-impact steady
state under F = 0.2 N at Omega = 4.5 from a guess 1e-3 away, at 3, 4 (sized) and 6 levels. The
results agree to the bit (extra levels are identities), which the script checks. Timings after
compilation: the minimum (median beside it) over interleaved rounds.
"""

from __future__ import annotations

import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxdamper as jd
from jaxdamper import _periodic
from _common import parser, pyplot, save_figure, save_json

jd.configure_xla_cpu()


def timed(fns, rounds=30):
    """Interleaved calls of each function; {name: (min ms, median ms)}."""
    ts = {k: [] for k in fns}
    for _ in range(rounds):
        for k, f in fns.items():
            t = time.perf_counter()
            jax.block_until_ready(f())
            ts[k].append(1e3 * (time.perf_counter() - t))
    return {k: (min(v), statistics.median(v)) for k, v in ts.items()}


def main(out):
    res = {}
    scene = jd.io.reference_scene()
    p = {"d": jnp.asarray(float(scene.damper.d))}
    sized = jd.Exact().prepare(scene)
    fns, values = {}, {}
    for name, route in (("sized", sized), ("6", jd.Exact(levels=6))):
        f = jd.objective_fn(scene, "rms", route)
        fwd, vg = jax.jit(f), jax.jit(jax.value_and_grad(f))
        values[name] = (float(fwd(p)), float(vg(p)[1]["d"]))
        fns[f"forward, {name}"] = lambda fwd=fwd: fwd(p)
        fns[f"value_and_grad, {name}"] = lambda vg=vg: vg(p)
    assert values["sized"] == values["6"], values
    res["scene1_rms"] = {"levels_sized": sized.levels, "ms": timed(fns)}
    print(res, flush=True)

    forced = jd.io.reference_scene(forcing={"kind": "harmonic", "F": 0.2, "Omega": 4.5},
                                   initial={"x1": 0.0, "v1": 1.0, "x2": 0.0, "v2": 1.0})
    ss = jd.periodic(forced)
    guess = ss.state0 * (1 + 1e-3)
    fns, amps = {}, {}
    for levels in (3, 4, 6):
        prob = _periodic._Problem.make(forced, route=jd.Exact(max_events=32, levels=levels))
        amps[levels] = _periodic._solve(prob, guess, 0, 1e-11, 30).amplitude_x1
        fns[f"steady from guess, {levels} levels"] = (
            lambda prob=prob: _periodic._solve(prob, guess, 0, 1e-11, 30).amplitude_x1)
    assert len(set(amps.values())) == 1, amps
    res["steady_from_guess"] = {"levels_sized": _periodic._Problem.make(forced).route.levels,
                                "ms": timed(fns, rounds=7)}
    print(res["steady_from_guess"], flush=True)
    save_json(out, "table_levels.json", res)
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, (key, title) in zip(axes, (("scene1_rms", "scene 1 RMS (20 periods)"),
                                       ("steady_from_guess", "two-impact steady state from a guess"))):
        names = list(res[key]["ms"])
        ax.barh(names, [res[key]["ms"][k][0] for k in names])
        ax.set_xlabel("ms (minimum over interleaved rounds)")
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    save_figure(fig, out, "table_levels.png", dpi=110)


if __name__ == "__main__":
    main(parser(__doc__, quick=False).parse_args().out)

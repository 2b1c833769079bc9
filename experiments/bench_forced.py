"""Speed of steady states and frequency responses against the brute-force alternative.

    python experiments/bench_forced.py [--out experiments/results]   # writes bench_forced.{json,png}

Scene: the reference damper (mu = 0.05, d = 0.0796, Kelvin-Voigt omega1 = 50 omega, zeta1 = 0.1)
under F = 0.2 N; its symmetric two-impact orbit at Omega = 4.5 rad/s (stable, largest
multiplier about 0.87).

- steady state: `jd.periodic` from a guess 1e-3 away (what continuation does at every point),
  and from the seed state with its settling transient; against scipy DOP853 with events at
  rtol 1e-11, run period by period from the same seed until the stroboscopic state changes by
  less than 1e-9 of its size (the accuracy of the shooting solution, checked against it);
- frequency response: 200 points over [4.0, 5.2] rad/s by `jd.frequency_response`, against
  200 such scipy transients (timed at 5 frequencies of the band and scaled to 200).
All timings after compilation, on this machine, in one process.
"""

from __future__ import annotations

import json
import math

import numpy as np

import jaxdamper as jd
from jaxdamper import plot
from jaxdamper.paper import bench as B
from _common import Stopwatch, parser, pyplot, save_figure, save_json

jd.configure_xla_cpu()  # the CLI's XLA:CPU settings, before the first computation (this times things)

SEED = np.array([0.0, 1.0, 0.0, 1.0])


def scene_at(Omega, z=SEED):
    return jd.io.reference_scene(forcing={"kind": "harmonic", "F": 0.2, "Omega": float(Omega)},
                                 initial=dict(zip(("x1", "v1", "x2", "v2"), map(float, z))))


def scipy_settle(Omega, rtol=1e-11, tol=1e-9, max_periods=2000):
    """Brute force: scipy transients period by period until the stroboscopic map settles."""
    z = SEED.copy()
    T = 2 * math.pi / Omega
    for n in range(1, max_periods + 1):
        s = scene_at(Omega, z)
        s = jd.Scene(s.structure, s.damper, s.initial, T, s.forcing)
        zT = B.scipy_run(s, "DOP853", rtol, events=True)[0][:4]
        scale = max(np.max(np.abs(zT[[0, 2]])), 1e-300)
        change = np.max(np.abs(zT - z) / np.array([scale, scale * Omega, scale, scale * Omega]))
        z = zT
        if change < tol:
            return z, n
    raise RuntimeError("scipy transient did not settle")


def best_of(fn, repeats=5):
    times = []
    for _ in range(repeats):
        with Stopwatch() as sw:
            out = fn()
        times.append(sw.seconds)
    return out, min(times), float(np.median(times))


def main(out):
    Omega = 4.5
    scene = scene_at(Omega)
    with Stopwatch() as sw:
        ss = jd.periodic(scene)
    compile_s = sw.seconds
    guess = ss.state0 * (1 + 1e-3)
    res = {"scene": "reference damper, F = 0.2 N, Omega = 4.5 rad/s, two-impact orbit",
           "orbit": ss.as_dict(), "compile_and_first_s": compile_s}
    _, t_guess, t_guess_med = best_of(lambda: jd.periodic(scene, guess=guess))
    _, t_settle, t_settle_med = best_of(lambda: jd.periodic(scene), repeats=3)
    (z_sp, n_sp), t_sp, _ = best_of(lambda: scipy_settle(Omega), repeats=1)
    err_sp = float(np.max(np.abs(z_sp - ss.state0)) / np.max(np.abs(ss.state0)))
    res["steady"] = {
        "jaxdamper_from_guess_ms": 1e3 * t_guess, "jaxdamper_from_guess_median_ms": 1e3 * t_guess_med,
        "jaxdamper_from_seed_ms": 1e3 * t_settle, "jaxdamper_from_seed_median_ms": 1e3 * t_settle_med,
        "scipy_transient_ms": 1e3 * t_sp, "scipy_periods": n_sp, "scipy_state_error": err_sp,
        "ratio_from_seed": t_sp / t_settle, "ratio_from_guess": t_sp / t_guess,
        "target_ms": 20.0,
    }
    print(json.dumps(res["steady"], indent=1), flush=True)
    Omegas = np.linspace(4.0, 5.2, 200)
    jd.frequency_response(scene, Omegas[:20])  # compile what the curve needs beyond the orbit
    with Stopwatch() as sw:
        fr = jd.frequency_response(scene, Omegas)
    t_fr = sw.seconds
    sample = np.linspace(4.0, 5.2, 5)
    with Stopwatch() as sw:
        for W in sample:
            scipy_settle(W)
    t_sp5 = sw.seconds
    res["frf"] = {"points": int(len(fr.Omega)), "branches": int(len(fr.branch_ends)), "jaxdamper_s": t_fr,
                  "scipy_200_transients_s_estimated": t_sp5 / len(sample) * 200,
                  "ratio": t_sp5 / len(sample) * 200 / t_fr, "target_s": 5.0}
    print(json.dumps(res["frf"], indent=1), flush=True)
    save_json(out, "bench_forced.json", res)
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    names = ["jaxdamper\nfrom guess", "jaxdamper\nfrom seed", "scipy\ntransient"]
    vals = [res["steady"]["jaxdamper_from_guess_ms"], res["steady"]["jaxdamper_from_seed_ms"],
            res["steady"]["scipy_transient_ms"]]
    axes[0].bar(names, vals, color=["C0", "C0", "C1"])
    axes[0].set_yscale("log")
    axes[0].set_ylabel("ms per steady state")
    axes[0].axhline(20.0, color="0.5", ls="--", lw=0.8)
    axes[0].set_title("two-impact steady state at Omega = 4.5")
    plot.frf_figure(fr, scene, ax=axes[1])
    axes[1].set_title(f"{len(fr.Omega)} points in {t_fr:.2f} s (scipy transients: "
                      f"{res['frf']['scipy_200_transients_s_estimated']:.0f} s est.)", fontsize=9)
    fig.tight_layout()
    save_figure(fig, out, "bench_forced.png", dpi=120)


if __name__ == "__main__":
    main(parser(__doc__, quick=False).parse_args().out)

"""Compile time and run time of the exact route under each set of XLA:CPU settings (issue 16, item 3).

    python experiments/compile_time.py [--quick] [--out experiments/results]   # compile_time.{json,png}

XLA reads its flags once per process, so every case runs in a fresh process, and the cases take
turns over `--rounds` rounds (3; 1 with --quick) so that the machine's drift falls on all of
them alike; each figure is the median over the rounds. A case compiles and times, for the
reference scene's RMS objective (`jd.objective_fn(scene, "rms", jd.Exact(max_events=256))`):

- `forward` and `value_and_grad` in (zeta1, x20, d), the bench's gradient parameters, and
- a `vmap` over 200 clearances (the sweep's shape),

recording the first call (tracing, lowering, XLA's compilation and one run: what a user waits
for, as `jaxdamper bench` records it), XLA's compilation alone (`jax.jit(...).lower(...).compile()`)
and the median of later calls.

The settings compared: XLA's defaults (`JAXDAMPER_XLA_FLAGS=0`), the first two of
`jaxdamper._config.XLA_CPU_FLAGS` (no YNNPACK for small reductions, loops compiled whole), and all of them
(`jd.configure_xla_cpu()`, which adds the legacy fusion emitters).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys

from _common import parser, pyplot, save_figure, save_json

CASES = ("forward", "value_and_grad", "vmap")
QUANTITIES = ("first_call_s", "xla_compile_s", "run_ms")

CHILD = r"""
import json, sys, time
import numpy as np
import jax, jax.numpy as jnp
import jaxdamper as jd
if sys.argv[1] == "configure":
    assert jd.configure_xla_cpu()
scene = jd.io.reference_scene()
f = jd.objective_fn(scene, "rms", jd.Exact(max_events=256))
p = {k: jnp.asarray(v) for k, v in jd.get_params(scene, ["zeta1", "x20", "d"]).items()}
ds = float(scene.damper.d) * jnp.linspace(0.5, 1.5, 200)
cases = {"forward": (f, (p,), 15), "value_and_grad": (jax.value_and_grad(f), (p,), 15),
         "vmap": (jax.vmap(lambda d: f({"d": d})), (ds,), 3)}
out = {"flags": __import__("os").environ.get("XLA_FLAGS", "")}
for name, (fn, args, calls) in cases.items():
    t = time.perf_counter()
    jax.block_until_ready(jax.jit(fn)(*args))
    first = time.perf_counter() - t
    lowered = jax.jit(lambda *a: fn(*a)).lower(*args)  # a new jit: nothing cached
    t = time.perf_counter()
    compiled = lowered.compile()
    backend = time.perf_counter() - t
    jax.block_until_ready(compiled(*args))
    runs = []
    for _ in range(calls):
        t = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        runs.append(time.perf_counter() - t)
    out[name] = {"first_call_s": first, "xla_compile_s": backend, "run_ms": 1e3 * float(np.median(runs))}
print(json.dumps(out))
"""


def settings():
    from jaxdamper._config import XLA_CPU_FLAGS

    two = " ".join(flag for _, flag in XLA_CPU_FLAGS[:2])
    return {
        "XLA defaults": ({"JAXDAMPER_XLA_FLAGS": "0", "XLA_FLAGS": ""}, "none"),
        "two flags (no YNNPACK, loops whole)": ({"JAXDAMPER_XLA_FLAGS": "0", "XLA_FLAGS": two}, "none"),
        "jd.configure_xla_cpu()": ({"XLA_FLAGS": ""}, "configure"),
    }


def case(env_extra, mode):
    env = dict(os.environ)
    env.update(env_extra)
    r = subprocess.run([sys.executable, "-c", CHILD, mode], env=env, capture_output=True, text=True, check=True)
    return json.loads(r.stdout.strip().splitlines()[-1])


def main(out, quick, rounds):
    cases = settings()
    runs = {name: [] for name in cases}
    for k in range(1 if quick else rounds):
        for name, (env, mode) in cases.items():
            rec = case(env, mode)
            runs[name].append(rec)
            print(f"round {k + 1}, {name}: " + ", ".join(
                f"{c} first {rec[c]['first_call_s']:.2f} s, xla {rec[c]['xla_compile_s']:.2f} s, run {rec[c]['run_ms']:.2f} ms"
                for c in CASES), flush=True)
    summary = {}
    for name, recs in runs.items():
        summary[name] = {c: {q: statistics.median(r[c][q] for r in recs) for q in QUANTITIES} for c in CASES}
        summary[name]["flags"] = recs[0]["flags"]
    save_json(out, "compile_time.json", {
        "scene": "reference (scene 1), RMS of x1, Exact(max_events=256); forward and value_and_grad in "
                 "(zeta1, x20, d); vmap over 200 clearances",
        "rounds": len(next(iter(runs.values()))), "statistic": "median over rounds, fresh process per case",
        "targets": {"forward_first_call_s": 2.0, "value_and_grad_first_call_s": 4.0},
        "summary": summary, "runs": runs})
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    names = list(summary)
    base = summary[names[0]]
    width = 0.8 / len(names)
    for i, name in enumerate(names):
        xs = [j + (i - (len(names) - 1) / 2) * width for j in range(len(CASES))]
        axes[0].bar(xs, [summary[name][c]["first_call_s"] for c in CASES], width, label=name)
        axes[1].bar(xs, [summary[name][c]["run_ms"] / base[c]["run_ms"] for c in CASES], width, label=name)
    for ax, title in ((axes[0], "first call: trace + compile + one run [s]"), (axes[1], "run time / XLA defaults'")):
        ax.set_xticks(range(len(CASES)), ["forward", "value_and_grad", "vmap 200"])
        ax.set_title(title)
    axes[0].axhline(2.0, color="0.4", lw=0.8, ls="--")
    axes[0].axhline(4.0, color="0.4", lw=0.8, ls=":")
    axes[0].legend(fontsize=8)
    fig.suptitle("scene 1's RMS objective on the exact route, by XLA:CPU settings (targets dashed: 2 s, 4 s)")
    fig.tight_layout()
    save_figure(fig, out, "compile_time.png")


if __name__ == "__main__":
    ap = parser(__doc__)
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()
    main(a.out, a.quick, a.rounds)

"""Memory and time of large clearance sweeps, with and without chunks (issue 16, item 6).

    python experiments/sweep_memory.py [--quick] [--plot-only] [--out experiments/results]   # sweep_memory.{json,png}

Each case runs in a fresh process (so that its peak resident memory is its own): `jd.sweep`
of the reference scene's RMS over N clearances in [0.5 d, 1.5 d], over the process's CPU
devices (`--xla_force_host_platform_device_count`), with `chunk=` members at a time or the whole
batch at once. Recorded: wall time of the sweep after compilation (the first chunk compiles; its
time is recorded apart), throughput, and the process's peak resident set (`ru_maxrss`), which
covers the compilation, the inputs, every chunk's buffers and the results. The full run ends
with a 10^5-member sweep in chunks of 4096 over 2 devices; --quick stops at 2 x 10^4.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

from _common import load_json, parser, pyplot, save_figure, save_json

CHILD = r"""
import json, resource, sys, time
import numpy as np
import jax
import jaxdamper as jd
n, chunk = int(sys.argv[1]), (None if sys.argv[2] == "none" else int(sys.argv[2]))
scene = jd.io.reference_scene()
fn = jd.objective_fn(scene, "rms", jd.Exact())
d = float(scene.damper.d) * np.linspace(0.5, 1.5, n)
first = chunk if chunk is not None else n
t = time.perf_counter()
jax.block_until_ready(jd.sweep(fn, {"d": d[:first]}, chunk=chunk, throw=False))  # compiles
t_first = time.perf_counter() - t
t = time.perf_counter()
values, status = jd.sweep(fn, {"d": d}, chunk=chunk, throw=False)
values = np.asarray(values)
seconds = time.perf_counter() - t
print(json.dumps({"n": n, "chunk": chunk, "devices": len(jax.devices()), "seconds": seconds,
                  "first_call_s": t_first, "trajectories_per_s": n / seconds,
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "ok": int(sum(s == "ok" for s in status)), "finite": int(np.isfinite(values).sum())}))
"""


def case(n, chunk, devices):
    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={devices}").strip()
    prelude = "import jaxdamper as jd; jd.configure_xla_cpu()\n"
    out = subprocess.run([sys.executable, "-c", prelude + CHILD, str(n), str(chunk).lower()], env=env,
                         capture_output=True, text=True, check=True)
    rec = json.loads(out.stdout.strip().splitlines()[-1])
    print(rec, flush=True)
    return rec


_BOUND_GB = 4.0  # issue 16's bound for a 10^5-member sweep


def main(out, quick):
    cases = [(1000, None, 1), (4000, None, 1), (4000, 1000, 1), (20000, 4096, 2)]
    if not quick:
        cases += [(16000, None, 1), (100000, 4096, 2)]
    records = [case(*c) for c in cases]
    save_json(out, "sweep_memory.json", {"scene": "reference (scene 1), RMS of x1, 20 periods", "cases": records})
    plot(records, out)


def plot(records, out):
    """Peak memory against members, from zero, beside the 4 GB bound."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for chunked, marker in ((False, "o"), (True, "s")):
        rs = [r for r in records if (r["chunk"] is not None) == chunked]
        ax.plot([r["n"] for r in rs], [r["peak_rss_mb"] / 1024 for r in rs], marker, ls="-",
                label="chunks of " + ", ".join(sorted({str(r["chunk"]) for r in rs})) if chunked else "one batch")
    ax.axhline(_BOUND_GB, color="k", ls=":", lw=1, label="the 4 GB bound")
    ax.set_ylim(0, 1.1 * max(_BOUND_GB, max(r["peak_rss_mb"] / 1024 for r in records)))
    ax.set_xscale("log")
    ax.set_xlabel("members")
    ax.set_ylabel("peak resident memory [GB]")
    ax.set_title("jd.sweep of scene 1's RMS over the clearance")
    ax.legend()
    fig.tight_layout()
    save_figure(fig, out, "sweep_memory.png")


if __name__ == "__main__":
    a = parser(__doc__, plot_only=True).parse_args()
    if a.plot_only:
        plot(load_json(a.out, "sweep_memory.json")["cases"], a.out)
    else:
        main(a.out, a.quick)

"""Where a jaxdamper call spends its time on XLA:CPU: a jax.profiler trace, summarised.

    python experiments/profile_ops.py [--route exact|hybrid] [--repeats 5] [--top 30]

Runs the reference scene's RMS objective (exact route, or the hybrid with Dopri5 at rtol 1e-6)
once to compile, then `repeats` times under `jax.profiler.trace`, and prints the number of
traced events (XLA:CPU runs each operation outside a compiled loop as one "thunk") and the
operations with the most time per call. Compare `JAXDAMPER_XLA_FLAGS=0 python ...` (XLA's
defaults) with the default run (the flags of `jd.configure_xla_cpu()`). Times under the
profiler are inflated by its own cost per event; use the benchmark for timings.
"""

from __future__ import annotations

import collections
import glob
import gzip
import json
import tempfile

import jax

import jaxdamper as jd
from _common import parser

TUNED = jd.configure_xla_cpu()  # the CLI's XLA:CPU settings, before the first computation (this times things)


def main(argv=None):
    ap = parser(__doc__, quick=False, out=False)  # writes nothing: no --out
    ap.add_argument("--route", choices=["exact", "hybrid"], default="exact")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--top", type=int, default=30)
    a = ap.parse_args(argv)
    import diffrax

    sc = jd.io.reference_scene()
    route = jd.Exact(max_events=256) if a.route == "exact" else jd.Hybrid(solver=diffrax.Dopri5(), rtol=1e-6, atol=1e-8)
    p = jd.get_params(sc, ["zeta1", "x20", "d"])
    f = jax.jit(jd.objective_fn(sc, "rms", route))
    jax.block_until_ready(f(p))
    with tempfile.TemporaryDirectory() as tmp:
        with jax.profiler.trace(tmp, create_perfetto_trace=True):
            for _ in range(a.repeats):
                jax.block_until_ready(f(p))
        (path,) = glob.glob(f"{tmp}/**/perfetto_trace.json.gz", recursive=True)
        events = [e for e in json.load(gzip.open(path))["traceEvents"] if e.get("ph") == "X"]
    total, count = collections.Counter(), collections.Counter()
    for e in events:
        total[e["name"]] += e["dur"]
        count[e["name"]] += 1
    print(f"XLA:CPU settings: {TUNED}; {len(events) / a.repeats:.0f} traced events per call")
    for name, us in total.most_common(a.top):
        print(f"{us / a.repeats:10.1f} us {count[name] / a.repeats:9.1f}x  {name[:90]}")


if __name__ == "__main__":
    main()

"""Work-precision benchmark (issue 5): see `jaxdamper.paper.bench` for what it measures.

    python experiments/bench_work_precision.py [--quick] [--out experiments/results]

Writes work_precision.json (one record per scene, method, tolerance), bench_targets.json and
work_precision.png; prints the table. `jaxdamper bench [--quick]` runs the same.
"""

from pathlib import Path

from jaxdamper.paper import bench
import jaxdamper
from _common import parser, save_json

jaxdamper.configure_xla_cpu()  # the CLI's XLA:CPU settings, before the first computation (this times things)

if __name__ == "__main__":
    a = parser(__doc__).parse_args()
    for name, d in bench.scene_dicts().items():  # keep experiments/scenes/ in step with the benchmark
        save_json(Path(__file__).parent / "scenes", f"{name}.json", d)
    records, _ = bench.run(a.out, a.quick)
    print(bench.table(records))

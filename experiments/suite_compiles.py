"""What the test suite compiles: totals by jitted function and by module, and the share that
compiles a program the same process had compiled before (issue 16, item 7).

    JAXDAMPER_COMPILE_LOG=build/compile-log python -m pytest   # the README's test command, logged
    python experiments/suite_compiles.py build/compile-log [--out experiments/results]
                                                       # suite_compiles.{json,png}

The logs come from `tests/_compile_log.py` (one file per pytest-xdist worker): every XLA
compilation in the tests' own processes, with the jitted function's name and a fingerprint of
its program. A *repeat* is a program whose fingerprint the same worker had compiled before:
within a module (a jit cache miss: a new function object, a fresh `jax.jit` of a lambda) or
across modules (`tests/conftest.py` clears jax's caches after each module, for memory). The
seconds are XLA's compile alone (tracing and lowering are not in them); the notebooks' kernels
and the subprocess tests are other processes and are not counted."""

from __future__ import annotations

import collections
import json
import statistics
from pathlib import Path

from _common import parser, pyplot, save_figure, save_json


def summarise(folder):
    rows = []
    for path in sorted(Path(folder).glob("compiles_*.json")):
        worker = path.stem.split("_", 1)[1]
        rows += [dict(r, worker=worker) for r in json.loads(path.read_text())]
    if not rows:
        raise SystemExit(f"no compiles_*.json in {folder}: run the suite with JAXDAMPER_COMPILE_LOG={folder}")
    by_name, by_module = collections.defaultdict(list), collections.defaultdict(list)
    repeat_in, repeat_across = 0.0, 0.0
    seen, seen_in = set(), set()
    for r in rows:
        module = (r["test"] or "(outside a test)").split("::")[0].rsplit("/", 1)[-1]
        by_name[r["name"]].append(r["seconds"])
        by_module[module].append(r["seconds"])
        key, key_in = (r["worker"], r["fingerprint"]), (r["worker"], module, r["fingerprint"])
        if key_in in seen_in:
            repeat_in += r["seconds"]
        elif key in seen:
            repeat_across += r["seconds"]
        seen.add(key)
        seen_in.add(key_in)

    def table(t):
        return [{"name": k, "compiles": len(v), "seconds": round(sum(v), 2), "median_s": round(statistics.median(v), 2)}
                for k, v in sorted(t.items(), key=lambda kv: -sum(kv[1]))]

    total = sum(r["seconds"] for r in rows)
    return {
        "what": "XLA compile seconds in the test suite's own processes (tests/_compile_log.py)",
        "compiles": len(rows),
        "distinct_programs": len({(r["worker"], r["fingerprint"]) for r in rows}),
        "seconds": round(total, 1),
        "repeat_within_module_s": round(repeat_in, 1),
        "repeat_across_modules_s": round(repeat_across, 1),
        "by_function": table(by_name)[:25],
        "by_module": table(by_module),
    }


def main():
    p = parser(__doc__, quick=False)
    p.add_argument("logs", help="the folder JAXDAMPER_COMPILE_LOG named")
    args = p.parse_args()
    out = summarise(args.logs)
    save_json(args.out, "suite_compiles.json", out)
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, key, title in ((axes[0], "by_function", "by jitted function"), (axes[1], "by_module", "by test module")):
        items = out[key][:12][::-1]
        ax.barh([f"{i['name']} ({i['compiles']})" for i in items], [i["seconds"] for i in items])
        ax.set_xlabel("XLA compile (s)")
        ax.set_title(title, fontsize=10)
        ax.tick_params(axis="y", labelsize=8)
    fig.suptitle(f"test suite: {out['seconds']:.0f} s of XLA compile in {out['compiles']} compilations "
                 f"({out['repeat_within_module_s'] + out['repeat_across_modules_s']:.0f} s repeats)", fontsize=10)
    fig.tight_layout()
    save_figure(fig, args.out, "suite_compiles.png")
    print(f"{out['seconds']:.0f} s of compile; {out['by_function'][0]['name']} "
          f"{out['by_function'][0]['seconds']:.0f} s in {out['by_function'][0]['compiles']} compiles; repeats "
          f"{out['repeat_within_module_s']:.0f} s within modules, {out['repeat_across_modules_s']:.0f} s across")


if __name__ == "__main__":
    main()

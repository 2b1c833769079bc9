"""What the experiment scripts share, in one place: their command line, how they write their
results, and how they time things.

The scripts run as `python experiments/NAME.py`; Python puts a script's folder first on
`sys.path`, so they import this module as `from _common import ...` (from any working folder).

- `parser(doc, quick=True, plot_only=False)`: the command line every script starts from
  (`--out`, default experiments/results; `--quick`; `--plot-only`); a script adds its own
  flags to what it returns.
- `save_json(out, name, obj)`, `load_json(out, name)`, `save_figure(fig, out, name, dpi)`:
  the files under `--out` (the folder is created; each path written is printed).
- `pyplot()`: matplotlib's pyplot on the off-screen Agg backend.
- `Stopwatch`: wall-clock seconds by `time.perf_counter`.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def parser(doc: str | None = None, quick: bool = True, plot_only: bool = False,
           out: bool = True) -> argparse.ArgumentParser:
    """An `ArgumentParser` described by the first paragraph of `doc` (a script's `__doc__`), with
    `--out` (the results folder, default experiments/results), `--quick` (a smaller run) and
    `--plot-only` (redraw the figure from the JSON in `--out`) as asked for."""
    summary = " ".join(doc.strip().split("\n\n")[0].split()) if doc else None
    p = argparse.ArgumentParser(description=summary)
    if out:
        p.add_argument("--out", default=str(RESULTS), help="the results folder (default: %(default)s)")
    if quick:
        p.add_argument("--quick", action="store_true", help="a smaller, faster run")
    if plot_only:
        p.add_argument("--plot-only", action="store_true", help="redraw the figure from the JSON in --out")
    return p


def save_json(out, name: str, obj, indent: int = 1) -> Path:
    """Write `obj` as JSON to `out/name` (creating `out`); print and return the path."""
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(json.dumps(obj, indent=indent))
    print(f"wrote {path}", flush=True)
    return path


def load_json(out, name: str):
    """The JSON in `out/name` (what `save_json` wrote: `--plot-only` redraws from it)."""
    return json.loads((Path(out) / name).read_text())


def pyplot():
    """`matplotlib.pyplot` on the Agg backend: the scripts draw off-screen, into files."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, out, name: str, dpi: int = 110) -> Path:
    """Save `fig` to `out/name` at `dpi` (creating `out`), close it; print and return the path."""
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)
    print(f"wrote {path}", flush=True)
    return path


class Stopwatch:
    """Wall-clock seconds by `time.perf_counter`, from when it is made (or entered).

    `sw = Stopwatch(); ...; sw.seconds` reads the time so far (each read is later); in
    `with Stopwatch() as sw: ...` the reading stops when the block ends.
    """

    def __init__(self):
        self._start = time.perf_counter()
        self._stop = None

    def __enter__(self):
        self._start, self._stop = time.perf_counter(), None
        return self

    def __exit__(self, *exc):
        self._stop = time.perf_counter()
        return False

    @property
    def seconds(self) -> float:
        end = time.perf_counter() if self._stop is None else self._stop
        return end - self._start

"""Execute a notebook with a fresh kernel (nbclient): used by tests/test_notebooks.py, and to
refresh the committed outputs: `python -m jaxdamper._notebooks notebooks/NAME.ipynb ...`."""

from __future__ import annotations

import sys
from pathlib import Path


def execute(path, cwd=None, timeout=600, write=False):
    """Run every cell of the notebook at `path` top to bottom; raise on the first error (the
    message names the cell). With `write`, save the executed notebook over `path`."""
    import nbformat
    from nbclient import NotebookClient

    path = Path(path)
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(nb, timeout=timeout, kernel_name="python3",
                            resources={"metadata": {"path": str(cwd or path.parent)}})
    client.execute()
    if write:
        nbformat.write(nb, path)
    return nb


if __name__ == "__main__":
    import time

    for p in sys.argv[1:]:
        t0 = time.perf_counter()
        execute(p, write=True)
        print(f"{p}: executed in {time.perf_counter() - t0:.0f} s")

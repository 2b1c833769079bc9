"""Every notebook in notebooks/ runs top to bottom on a fresh install (nbclient, a fresh kernel
each, in a scratch copy: the committed notebooks keep their outputs and are not rewritten).

To refresh the committed outputs after editing a notebook:
    python -m jaxdamper._notebooks notebooks/NAME.ipynb   (executes in place)
"""

from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).parent.parent / "notebooks").glob("*.ipynb"))


def test_there_are_notebooks():
    assert len(NOTEBOOKS) >= 5, [p.name for p in NOTEBOOKS]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, tmp_path):
    from jaxdamper._notebooks import execute

    nb = execute(path, cwd=path.parent, timeout=600)
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors
    assert nb.cells[0].cell_type == "markdown" and nb.cells[0].source.startswith("# ")

"""The documentation site builds with `mkdocs build --strict` and documents the public API.

The build reads the committed, executed notebooks (it does not run them) and the API reference
from the docstrings; a broken link, a missing page, a docstring mkdocstrings cannot collect or a
warning of any plugin fails it. It runs in CI, which installs the `test` extra (the `docs`
extra's packages are in it).
"""

import ast
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

if importlib.util.find_spec("mkdocs") is None:
    if os.environ.get("CI"):
        raise RuntimeError("CI must build the docs: mkdocs is missing (pip install -e '.[test]')")
    pytest.skip("mkdocs is not installed (pip install -e '.[docs]')", allow_module_level=True)


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    run = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file", str(ROOT / "mkdocs.yml"),
         "--site-dir", str(out)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=300,
    )
    assert run.returncode == 0, f"mkdocs build --strict failed:\n{run.stdout}\n{run.stderr}"
    return out


def test_every_page_is_built(site):
    assert (site / "index.html").is_file()
    for page in ["model", "gradients", "beam", "forced", "performance", "paper", "errors", "api"]:
        assert (site / page / "index.html").is_file(), page
    for nb in sorted((ROOT / "notebooks").glob("*.ipynb")):
        html = (site / "notebooks" / nb.stem / "index.html").read_text()
        assert "jp-OutputArea-output" in html, f"{nb.name} rendered without its outputs"


def _public_names():
    """The public names bound in jaxdamper/__init__.py (read from the source, so that submodules
    other tests happen to import do not count)."""
    tree = ast.parse((ROOT / "jaxdamper" / "__init__.py").read_text())
    names = []
    for node in tree.body:
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            names += [a.asname or a.name.split(".")[0] for a in node.names]
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names += [t.id for t in targets if isinstance(t, ast.Name)]
        elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.append(node.name)
    return [n for n in names if not n.startswith("_")]


def test_api_reference_documents_every_public_name(site):
    html = (site / "api" / "index.html").read_text()
    anchors = set(re.findall(r'id="jaxdamper\.([A-Za-z_]\w*)"', html))
    public = _public_names()
    assert len(public) > 40
    # A name with a docstring gets its own entry; a constant without one is named in the page's
    # text as code (`jd.NAME`).
    missing = [n for n in public if n not in anchors and f"<code>jd.{n}</code>" not in html]
    assert not missing, f"public names missing from the API reference: {missing}"


def test_performance_page_embeds_the_committed_charts(site):
    html = (site / "performance" / "index.html").read_text()
    for chart in ["work_precision", "scaling", "stability_map", "compile_time", "sweep_memory"]:
        assert f"{chart}.png" in html, chart
        assert (site / "results" / f"{chart}.png").is_file(), chart

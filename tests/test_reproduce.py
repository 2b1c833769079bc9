"""The main job (`jaxdamper reproduce`) at its smallest: two sections, report and figures."""

import json
import subprocess
import sys


def cli(*args):
    return subprocess.run([sys.executable, "-m", "jaxdamper.cli", *args], capture_output=True, text=True)


def test_reproduce_writes_report_with_paper_and_computed_values(tmp_path, run_cli):
    rc, out, err = run_cli(["reproduce", "--quick", "--quiet", "--only", "reference,figs4_5", "--out", str(tmp_path)])
    assert rc == 0, err
    assert out == ""  # --quiet prints nothing (and draws no progress bar)
    report = (tmp_path / "report.md").read_text()
    assert "| alpha at beta = 1 | e^-2 = 0.1353 |" in report and "max \\|alpha_sim - Eq. 27\\|" in report
    for f in ("trajectory.png", "phase.png", "energy.png", "figs4_5.png", "summary.json", "results.json"):
        assert (tmp_path / f).stat().st_size > 0, f
    res = json.loads((tmp_path / "results.json").read_text())
    rec = res["figs4_5"]["data"]["records"]
    # Eq. 27 against one simulated impact per beta: the exact route resolves it to round-off
    # amplified by the contact's stiffness ratio (1e5), measured 8e-12
    assert max(abs(r["alpha"] - r["alpha_eq27"]) for r in rec) < 1e-9
    assert res["reference"]["data"]["n_impacts"] > 50


def test_reproduce_unknown_section_is_a_clear_error(tmp_path):
    r = cli("reproduce", "--only", "fig7", "--out", str(tmp_path))
    assert r.returncode == 2
    assert "--only: sections are reference, closed_forms" in r.stderr and "Traceback" not in r.stderr

"""`smofdi paper`: every artefact written, the audit computed (not typed in)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from smofdi.models.linear_system import load_linear_system
from smofdi.paper.audit import audit_published

FIGURES = ["fig02_state_estimation", "fig03_inputs", "fig04_stuck_input1", "fig05_stuck_input2",
           "fig06_stuck_input3", "fig07_stuck_input4", "fig08_stuck_input3_detail",
           "fig09_ploe20_input2", "fig10_ploe40_input2", "fig11_ploe60_input2",
           "fig12_ploe80_input2"]


def verdicts(system):
    return {e["claim"]: e["holds"] for e in audit_published(system)}


def test_audit_verdicts_follow_the_published_matrices():
    system = load_linear_system("paper-linear")
    base = verdicts(system)
    assert base["the published LQR gain K stabilises the published (A, B)"] is False
    assert base["Assumption 2: the invariant zeros of (A, B, C) are stable"] is False
    assert base["C T1^-1 = C_bar = [0 I]"] is True
    # a stabilising gain in place of the printed one flips the first verdict
    from smofdi.design.lqr import design_lqr

    K = design_lqr(system.A, system.B, Q=np.eye(6), R=np.eye(4)).K
    fixed = system.__class__(system.name, system.A, system.B, system.C, system.D,
                             {**system.published, "K": K})
    assert verdicts(fixed)["the published LQR gain K stabilises the published (A, B)"] is True
    # a printed A_bar consistent with T1 flips the similarity check
    T1 = system.published["T1"]
    consistent = {**system.published, "A_bar": T1 @ system.A @ np.linalg.inv(T1)}
    changed = system.__class__(system.name, system.A, system.B, system.C, system.D, consistent)
    assert base["T1 A T1^-1 = A_bar"] is False
    assert verdicts(changed)["T1 A T1^-1 = A_bar"] is True
    # perturbing a printed matrix that held breaks it
    broken = {**system.published, "B_bar": system.published["B_bar"] * 1.1}
    wrong = system.__class__(system.name, system.A, system.B, system.C, system.D, broken)
    assert verdicts(wrong)["T1 B = B_bar"] is False


@pytest.fixture(scope="module")
def paper_output(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    done = subprocess.run([sys.executable, "-m", "smofdi.cli", "paper", "--out", str(out),
                           "--duration", "12", "--calibration-runs", "6"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return out, done


def test_paper_writes_every_figure_report_and_audit(paper_output):
    out, done = paper_output
    assert "[ 6/6]" in done.stderr  # the progress display
    for folder in (out, out / "paper-linear"):
        for name in FIGURES:
            path = folder / f"{name}.png"
            assert path.is_file() and path.stat().st_size > 20_000, path
    text = (out / "report.md").read_text()
    for heading in ("## 1. Model", "## 2. Trim", "## 3. LQR", "## 4. Sliding mode observers",
                    "## 5. Detection results", "## 7. Audit"):
        assert heading in text
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 2 * len(FIGURES)
    audit = json.loads((out / "audit.json").read_text())
    assert len(audit) >= 15
    for e in audit:
        assert set(e) == {"claim", "published", "computed", "holds", "note"}
        assert isinstance(e["holds"], bool)
    results = json.loads((out / "results.json").read_text())
    assert set(results) == {"own", "paper-linear"}
    stuck = results["own"]["stuck_1"]
    assert stuck["detected"] and stuck["isolated_actuator"] == 1
    assert results["own"]["no_fault"]["false_alarm"] is False

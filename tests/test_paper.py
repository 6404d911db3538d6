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
    import matplotlib.image

    out, done = paper_output
    assert "8/8" in done.stderr  # the progress bar reached its end
    for folder in (out, out / "paper-linear"):
        for name in FIGURES:
            image = matplotlib.image.imread(folder / f"{name}.png")  # a readable PNG
            assert image.shape[0] >= 300 and image.shape[1] >= 600, name
            assert np.std(image[..., :3]) > 0.05, f"{folder / name} is blank"
    text = (out / "report.md").read_text()
    for heading in ("## 1. Model", "## 2. Trim", "## 3. LQR", "## 4. Sliding mode observers",
                    "## 5. Detection results", "## 7. Audit"):
        assert heading in text
    noisy = sorted(p.stem for p in (out / "own-sensors").glob("*.png"))
    assert noisy == ["fig02_state_estimation", "fig04_stuck_input1", "fig05_stuck_input2",
                     "fig06_stuck_input3", "fig07_stuck_input4", "fig12_ploe80_input2"]
    for name in noisy:
        image = matplotlib.image.imread(out / "own-sensors" / f"{name}.png")
        assert np.std(image[..., :3]) > 0.05, name
    assert "## 5b. Under sensor noise, sampled at 100 Hz" in text
    html = (out / "report.html").read_text()
    # the figures, the noisy ones, the trajectory's and the two fault-tolerant runs
    assert html.count("data:image/png;base64,") == 2 * len(FIGURES) + len(noisy) + 3
    # the fault-tolerant section: input 3 stuck diverges without FTC on the own model and
    # flies on with it; the printed model's surfaces cannot hold its trim, and say so
    assert "## 5d. Input 3 stuck: fault-tolerant control" in text
    ftc = json.loads((out / "results.json").read_text())["ftc"]
    own = ftc["own"]
    assert own["without_ftc"]["status"] == "diverged"
    assert own["with_ftc"]["status"] == "completed"
    assert max(own["with_ftc"]["attitude_error_max"]) < 0.01
    assert own["ftc"]["actuator"] == [3] and own["ftc"]["feasible"]
    assert 0 < own["ftc"]["engaged_at"] - own["detection_time"] <= 0.5
    printed = ftc["paper-linear"]["ftc"]
    assert printed["feasible"] is False and printed["moment_deficit_norm"] > 1e-3
    assert printed["engaged_at"] is None and printed["reason"] == "infeasible"
    # the trajectory section: the single-point scheme alarms without a fault, the
    # scheduled one does not, and isolates the stuck rudder
    assert "## 5c. Along a trajectory" in text
    flown = json.loads((out / "results.json").read_text())["trajectory"]
    assert flown["single-point"]["fault-free"]["detected"]
    assert not flown["scheduled"]["fault-free"]["detected"]
    assert flown["scheduled"]["faulty"]["isolated_actuators"] == [3]
    assert 12.0 <= flown["scheduled"]["faulty"]["detection_time"] <= 12.3
    # the audit written is the one computed from the printed matrices, entry by entry
    audit = json.loads((out / "audit.json").read_text())
    computed = audit_published(load_linear_system("paper-linear"))
    assert [e["claim"] for e in audit[:len(computed)]] == [e["claim"] for e in computed]
    assert [e["holds"] for e in audit[:len(computed)]] == [e["holds"] for e in computed]
    for e in audit:
        assert set(e) == {"claim", "published", "computed", "holds", "note"}
        assert isinstance(e["holds"], bool)
        assert e["claim"] in text  # and each verdict is in the report


def test_paper_results_hold_for_every_case(paper_output):
    out, _ = paper_output
    results = json.loads((out / "results.json").read_text())
    assert set(results) == {"own", "own-sensors", "paper-linear", "trajectory", "ftc"}
    own = results["own"]
    assert own["no_fault"]["detected"] is False and own["no_fault"]["status"] == "completed"
    for i in (1, 2, 3, 4):
        case = own[f"stuck_{i}"]
        assert case["detected"] and 0.0 <= case["delay"] <= 0.1, (i, case["delay"])
        assert case["false_alarm"] is False
        assert case["isolation"]["candidates"] == [i]  # each input to itself
        assert case["fault_kind"] == "stuck"
        assert abs(case["estimate"]["offset"] - 0.006) < 0.002
    for loss, lam in ((80, 0.2), (60, 0.4)):  # large PLOE detected without excitation
        case = own[f"ploe_{loss}"]
        assert case["detected"] and case["isolated_actuator"] == 2
        assert abs(case["estimate"]["lambda"] - lam) < 0.05
    for loss in (20, 40, 60, 80):  # with the sines manoeuvre every loss is detected
        case = own[f"ploe_{loss}_sines"]
        assert case["detected"] and case["isolated_actuator"] == 2, loss
    # Fig. 2: from 0.005 rad off in beta and gamma_v every estimate converges (error below
    # 0.05 deg after 5 s)
    audit = {e["claim"]: e for e in json.loads((out / "audit.json").read_text())}
    converged = audit["[own] without faults the SMO observes every state"]
    assert converged["holds"] and max(converged["computed"]) < 0.05
    # the same cases under sensor noise at 100 Hz, discrete-time observers
    noisy = results["own-sensors"]
    assert noisy["no_fault"]["detected"] is False
    for i in (1, 2, 3, 4):
        case = noisy[f"stuck_{i}"]
        assert case["detected"] and 0.0 <= case["delay"] <= 0.5, (i, case["delay"])
        assert case["isolated_actuator"] == i or i in case["isolation"]["candidates"]
    for loss, within in ((80, 1.0), (40, 2.0)):
        case = noisy[f"ploe_{loss}_sines"]
        assert case["detected"] and case["delay"] <= within and case["isolated_actuator"] == 2
    # the printed linear model: stuck input 3 makes it diverge (the paper's finding)
    assert results["paper-linear"]["stuck_3"]["status"] == "diverged"

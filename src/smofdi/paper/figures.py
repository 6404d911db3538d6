"""The figures of Section 4, one PNG per figure, named after the paper's numbering."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..plots import STATE_LABELS, figure_run, plot_inputs, style
from .section4 import CASES, ModelStudy

__all__ = ["write_figures"]


def _inputs_figure(result, path: Path, title: str) -> None:
    import matplotlib.pyplot as plt

    style()
    fig, axes = plt.subplots(2, 2, figsize=(11, 5.2), sharex=True)
    plot_inputs(result, ax=axes)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _stuck_comparison(study: ModelStudy, path: Path, title: str) -> None:
    """States under a stuck fault on each input, 4.5-10.5 s: how much worse input 3 is."""
    import matplotlib.pyplot as plt

    style()
    fig, axes = plt.subplots(3, 2, figsize=(11, 7.5), sharex=True)
    colours = {1: "tab:blue", 2: "tab:green", 3: "tab:red", 4: "tab:purple"}
    for i in (1, 2, 3, 4):
        result = study.results.get(f"stuck_{i}")
        if result is None or not result.t.size:
            continue
        keep = (result.t >= 4.5) & (result.t <= 10.5)
        deviation = np.degrees(result.x_deviation[keep])
        for j, axis in enumerate(axes.ravel()):
            axis.plot(result.t[keep], deviation[:, j], color=colours[i],
                      lw=2.2 if i == 3 else 1.2, label=f"stuck input {i}")
    for j, axis in enumerate(axes.ravel()):
        label, unit = STATE_LABELS[j]
        axis.set_ylabel(f"{label} [{unit}]")
        axis.axvspan(5.0, 10.0, color="tab:red", alpha=0.08, lw=0)
    for axis in axes[-1]:
        axis.set_xlabel("time [s]")
    axes[0, 0].legend(loc="best")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def write_figures(study: ModelStudy, folder: Path, cases=None) -> dict[str, str]:
    """Write the figures of ``study`` into ``folder`` (of the case keys ``cases`` only, when
    given); returns ``{figure name: file name}``."""
    folder.mkdir(parents=True, exist_ok=True)
    written = {}
    suffix = f" ({study.name} model)"
    for case in CASES:
        if case.figure is None or case.key not in study.results:
            continue
        if cases is not None and case.key not in cases:
            continue
        result, diagnosis = study.results[case.key], study.diagnoses[case.key]
        alarm = (f", alarm at {diagnosis.detection_time:.3f} s" if diagnosis.detected
                 else ", no alarm")
        name = f"{case.figure}.png"
        figure_run(result, diagnosis, folder / name, title=case.title + alarm + suffix)
        written[case.figure] = name
    if cases is not None:
        return dict(sorted(written.items()))
    if "no_fault" in study.results:
        name = "fig03_inputs.png"
        _inputs_figure(study.results["no_fault"], folder / name,
                       "Inputs 1-4 without actuator faults" + suffix)
        written["fig03_inputs"] = name
    name = "fig08_stuck_input3_detail.png"
    _stuck_comparison(study, folder / name,
                      "Stuck fault on input 3 against inputs 1, 2, 4 (detail, 4.5-10.5 s)"
                      + suffix)
    written["fig08_stuck_input3_detail"] = name
    return dict(sorted(written.items()))

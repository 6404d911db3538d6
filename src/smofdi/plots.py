"""Figures: states against estimates, inputs, residuals. One style for every figure."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["plot_states", "plot_inputs", "plot_residual", "plot_fault_estimate", "figure_run",
           "figure_ftc",
           "style", "STATE_LABELS", "INPUT_LABELS"]

STATE_LABELS = (
    (r"$\omega_x$", "deg/s"), (r"$\omega_y$", "deg/s"), (r"$\omega_z$", "deg/s"),
    (r"$\alpha$", "deg"), (r"$\beta$", "deg"), (r"$\gamma_v$", "deg"),
)
INPUT_LABELS = (r"$\delta_1$ right flap", r"$\delta_2$ left flap", r"$\delta_3$ right rudder",
                r"$\delta_4$ left rudder")
_ESTIMATE_STYLES = ("--", ":", "-.", (0, (5, 1)))
#: written into every PNG a command draws, so that a later --plot knows the file is its own
#: (:func:`smofdi.datafiles.output_file`)
FIGURE_METADATA = {"Software": "smofdi"}


def style():
    """The project's matplotlib settings (readable at a glance, same across figures)."""
    import matplotlib

    matplotlib.rcParams.update({
        "figure.dpi": 110, "savefig.dpi": 130, "axes.grid": True, "grid.alpha": 0.3,
        "axes.titlesize": 10, "axes.labelsize": 9, "legend.fontsize": 8,
        "xtick.labelsize": 8, "ytick.labelsize": 8, "lines.linewidth": 1.3,
    })


def _axes(ax, count, title=None):
    import matplotlib.pyplot as plt

    if ax is not None:
        axes = np.ravel(ax)
        if axes.size < count:
            raise ValueError(f"ax must hold at least {count} axes, got {axes.size}")
        return axes[0].figure, axes
    style()
    rows = math.ceil(count / 2)
    fig, axes = plt.subplots(rows, 2, figsize=(10, 2.3 * rows + 0.6), sharex=True,
                             squeeze=False)
    if title:
        fig.suptitle(title)
    return fig, np.ravel(axes)


def _shade_faults(axis, result):
    scenario = result.scenario
    for fault in getattr(scenario, "faults", ()):
        end = min(fault.end, result.t[-1]) if result.t.size else fault.end
        axis.axvspan(fault.start, end, color="tab:red", alpha=0.08, lw=0)


def plot_states(result, ax=None, title=None, detection_time=None, observers=None):
    """Six panels: each state's deviation from trim against the estimates of ``observers``
    (names; default the first observer, the detector)."""
    fig, axes = _axes(ax, 6, title)
    deviation = np.degrees(result.x_deviation)
    for j, axis in enumerate(axes[:6]):
        label, unit = STATE_LABELS[j]
        axis.plot(result.t, deviation[:, j], color="black", label="true")
        names = list(result.observers)[:1] if observers is None else list(observers)
        for k, name in enumerate(names):
            obs = result.observers[name]
            if obs.xhat.shape[1] == 0:
                raise ValueError(f"the run did not record {name}'s state estimate: run its "
                                 f"scenario with record_estimates=True to plot it")
            axis.plot(result.t, np.degrees(obs.xhat[:, j]), linestyle=_ESTIMATE_STYLES[k % 4],
                      label=f"{name} estimate")
        _shade_faults(axis, result)
        if detection_time is not None:
            axis.axvline(detection_time, color="tab:red", linestyle="--", lw=1,
                         label=f"alarm {detection_time:.3f} s")
        axis.set_ylabel(f"{label} [{unit}]")
    for axis in axes[4:6]:
        axis.set_xlabel("time [s]")
    axes[0].legend(loc="best")
    return axes


def plot_inputs(result, ax=None, title=None):
    """Four panels: command ``u_c`` and applied deflection ``u`` (deviations, deg)."""
    fig, axes = _axes(ax, 4, title)
    for i, axis in enumerate(axes[:4]):
        axis.plot(result.t, np.degrees(result.u_c[:, i]), color="tab:blue", label="command $u_c$")
        axis.plot(result.t, np.degrees(result.u[:, i]), color="black", linestyle="--",
                  label="applied $u$")
        _shade_faults(axis, result)
        axis.set_ylabel(f"{INPUT_LABELS[i]} [deg]")
    for axis in axes[2:4]:
        axis.set_xlabel("time [s]")
    axes[0].legend(loc="best")
    return axes


def plot_residual(diagnosis, ax=None, result=None):
    """Evaluated residual against its threshold, with the alarm."""
    import matplotlib.pyplot as plt

    if ax is None:
        style()
        _, ax = plt.subplots(figsize=(10, 2.6))
    ax.semilogy(diagnosis.t, np.maximum(diagnosis.residual, 1e-12), color="black",
                label="residual (RMS of injection)")
    ax.semilogy(diagnosis.t, diagnosis.threshold, color="tab:orange", linestyle="--",
                label="threshold")
    if result is not None:
        _shade_faults(ax, result)
    if diagnosis.detected:
        ax.axvline(diagnosis.detection_time, color="tab:red", linestyle="--", lw=1,
                   label=f"alarm {diagnosis.detection_time:.3f} s")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("residual [-]")
    ax.legend(loc="upper right")
    return ax


def plot_fault_estimate(result, observer: str, column: int, actuator: int, ax=None):
    """Reconstructed fault ``g_hat`` of one observer column against the true ``g = u - u_c``."""
    obs = result.observers[observer]
    ax.plot(result.t, np.degrees(result.u[:, actuator - 1] - result.u_c[:, actuator - 1]),
            color="black", label=f"true $g_{actuator}$")
    ax.plot(result.t, np.degrees(obs.fault_estimate[:, column]), color="tab:green",
            linestyle="--", label=rf"$\hat g$ ({observer})")
    _shade_faults(ax, result)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"fault on actuator {actuator} [deg]")
    ax.legend(loc="best")
    return ax


def figure_run(result, diagnosis, path, title=None):
    """One figure per run: states with estimates, the residual and threshold, the inputs.

    Written to ``path`` (PNG). The same layout serves the CLI and the paper study.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    style()
    rows = 6 if diagnosis is not None else 5
    fig = plt.figure(figsize=(11, 2.05 * rows + 0.8))
    grid = fig.add_gridspec(rows, 2)
    states = np.array([fig.add_subplot(grid[i // 2, i % 2]) for i in range(6)])
    plot_states(result, ax=states, detection_time=diagnosis.detection_time
                if diagnosis is not None and diagnosis.detected else None)
    offset = 3
    if diagnosis is not None:
        plot_residual(diagnosis, ax=fig.add_subplot(grid[3, :]), result=result)
        offset = 4
    inputs = np.array([fig.add_subplot(grid[offset + i // 2, i % 2]) for i in range(4)])
    plot_inputs(result, ax=inputs)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, metadata=FIGURE_METADATA)
    plt.close(fig)


def figure_plant_run(result, diagnosis, path, title=None, units=None):
    """:func:`figure_run` for any plant (``--plant``): each state's deviation from trim with
    the detector's estimate, the residual against its threshold, and each surface's command
    and applied deflection, named after the plant's states and inputs; ``units`` one label
    per state (angles in rad are drawn in deg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    style()
    n, m = len(result.state_names), len(result.input_names)
    units = tuple(units) if units is not None else ("rad",) * n
    state_rows, input_rows = (n + 1) // 2, (m + 1) // 2
    rows = state_rows + 1 + input_rows
    fig = plt.figure(figsize=(11, 1.9 * rows + 0.8))
    grid = fig.add_gridspec(rows, 2)
    estimate = next(iter(result.observers.values())).xhat if result.observers else None
    if estimate is not None and estimate.shape[1] == 0:  # not recorded
        estimate = None
    for j, name in enumerate(result.state_names):
        ax = fig.add_subplot(grid[j // 2, j % 2])
        scale, unit = (np.degrees(1.0), units[j].replace("rad", "deg")) \
            if units[j].startswith("rad") else (1.0, units[j])
        ax.plot(result.t, scale * result.x_deviation[:, j], color="black", label=name)
        if estimate is not None:
            ax.plot(result.t, scale * estimate[:, j], color="tab:blue", linestyle="--",
                    label=f"{name} estimate")
        _shade_faults(ax, result)
        ax.set_ylabel(f"{name} [{unit}]")
        ax.legend(loc="upper right", fontsize=7)
    plot_residual(diagnosis, ax=fig.add_subplot(grid[state_rows, :]), result=result)
    for i, name in enumerate(result.input_names):
        ax = fig.add_subplot(grid[state_rows + 1 + i // 2, i % 2])
        ax.plot(result.t, np.degrees(result.u_c[:, i]), color="tab:blue", label="command")
        ax.plot(result.t, np.degrees(result.u[:, i]), color="black", linestyle="--",
                label="applied")
        _shade_faults(ax, result)
        ax.set_ylabel(f"{name} [deg]")
        ax.set_xlabel("time [s]")
        ax.legend(loc="upper right", fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, metadata=FIGURE_METADATA)
    plt.close(fig)


def figure_ftc(outcome, path, title=None):
    """A reconfigured run next to the same run without fault-tolerant control
    (:class:`smofdi.ftc.FTCOutcome`): the attitude (alpha, beta, gamma_v deviations from
    trim) and the applied deflections of both, the fault window shaded, the alarm and the
    engagement marked. Written to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    style()
    fig, axes = plt.subplots(4, 2, figsize=(11, 9.5), sharex=True)
    runs = ((outcome.nominal, "without FTC", "tab:red", "--"),
            (outcome.result, "with FTC", "tab:blue", "-"))
    names = list(outcome.result.state_names)
    detected = outcome.nominal_diagnosis.detection_time
    engaged = outcome.reconfiguration.engage if outcome.reconfiguration is not None else None
    for k, state in enumerate(("alpha", "beta", "gamma_v")):
        ax = axes[k // 2, k % 2]
        j = names.index(state)
        for result, label, color, line in runs:
            ax.plot(result.t, np.degrees(result.x_deviation[:, j]), line, color=color,
                    label=label)
        label, unit = STATE_LABELS[j]
        ax.set_ylabel(f"{label} [{unit}]")
        limit = max(np.max(np.abs(np.degrees(outcome.result.x_deviation[:, j]))), 1e-3)
        ax.set_ylim(-3.0 * limit, 3.0 * limit)
    ax = axes[1, 1]
    columns = [names.index(state) for state in ("alpha", "beta", "gamma_v")]
    for result, label, color, line in runs:
        ax.plot(result.t, np.degrees(np.linalg.norm(result.x_deviation[:, columns], axis=1)),
                line, color=color, label=label)
    ax.axhline(np.degrees(outcome.settings.survival_error), color="k", lw=0.8, ls=":",
               label="survival bound")
    ax.set_yscale("log")
    ax.set_ylabel("attitude error [deg]")
    for i in range(4):
        ax = axes[2 + i // 2, i % 2]
        for result, label, color, line in runs:
            ax.plot(result.t, np.degrees(result.u[:, i] + result.u_trim[i]), line,
                    color=color, label=label)
        ax.set_ylabel(f"{INPUT_LABELS[i]} [deg]")
    for ax in axes.ravel():
        _shade_faults(ax, outcome.result)
        if detected is not None:
            ax.axvline(detected, color="k", lw=0.8, ls="--")
        if engaged is not None:
            ax.axvline(engaged, color="tab:green", lw=0.8)
    axes[0, 0].legend(loc="best")
    axes[1, 1].legend(loc="best")
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    rc = outcome.reconfiguration
    fig.suptitle(title or ("fault-tolerant control: " + (
        f"engaged at {rc.engage:.3f} s ({rc.mode}, actuator {', '.join(map(str, rc.actuators))})"
        if rc is not None else f"not engaged ({outcome.reason})")))
    fig.tight_layout()
    fig.savefig(path, metadata=FIGURE_METADATA)
    plt.close(fig)

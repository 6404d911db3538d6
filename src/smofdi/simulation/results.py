"""Results of a run: named signals, time first ``(T, n)``, and a status that is data."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path

import numpy as np

from ..models.hsv import INPUT_NAMES, STATE_NAMES

__all__ = ["Status", "ObserverResult", "SimulationResult", "assemble_result"]


class Status(StrEnum):
    """How a run ended."""

    COMPLETED = "completed"
    DIVERGED = "diverged"
    FAILED = "failed"


@dataclass(frozen=True)
class ObserverResult:
    """Signals of one observer, deviations from trim.

    Attributes
    ----------
    xhat : (T, n)  state estimate
    e_y : (T, p)  output error ``y - C xhat``
    nu : (T, p)  injection of eq. (11) (zeros for observers without one)
    fault_estimate : (T, q) or None  ``g_hat = W nu``
    """

    name: str
    xhat: np.ndarray
    e_y: np.ndarray
    nu: np.ndarray
    fault_estimate: np.ndarray | None = None


@dataclass(frozen=True)
class SimulationResult:
    """One run. Arrays are time first.

    Attributes
    ----------
    t : (T,)  time [s]
    x : (T, 6)  plant state (absolute)
    x_trim : (6,)  trim state; ``x - x_trim`` is the deviation the observers estimate
    y : (T, p)  measurement (deviation, with noise)
    u_c : (T, 4)  LQR command (deviation)
    u : (T, 4)  applied deflection (deviation, after faults and limits), eq. (5)
    fault_active : (T, F) bool  one column per fault of the scenario
    observers : dict name -> ObserverResult
    status : Status
    message : str
    t_end : float  time the run reached (where it diverged, for ``diverged``)
    """

    t: np.ndarray
    x: np.ndarray
    x_trim: np.ndarray
    y: np.ndarray
    u_c: np.ndarray
    u: np.ndarray
    fault_active: np.ndarray
    observers: dict[str, ObserverResult]
    status: Status
    message: str
    t_end: float
    scenario: object = field(default=None, repr=False)

    @property
    def x_deviation(self) -> np.ndarray:
        return self.x - self.x_trim

    @property
    def observer(self) -> ObserverResult:
        """The first observer (most runs have one)."""
        return next(iter(self.observers.values()))

    def to_dataframe(self):
        """A ``pandas.DataFrame`` indexed by time, one column per named signal."""
        import pandas as pd

        columns: dict[str, np.ndarray] = {}
        for j, name in enumerate(STATE_NAMES):
            columns[name] = self.x[:, j]
        for j in range(self.y.shape[1]):
            columns[f"y_{j + 1}"] = self.y[:, j]
        for j, name in enumerate(INPUT_NAMES):
            columns[f"u_c_{name}"] = self.u_c[:, j]
            columns[f"u_{name}"] = self.u[:, j]
        for k in range(self.fault_active.shape[1]):
            columns[f"fault_{k + 1}_active"] = self.fault_active[:, k]
        for name, obs in self.observers.items():
            for j, state in enumerate(STATE_NAMES):
                columns[f"{name}.xhat_{state}"] = obs.xhat[:, j]
            for j in range(obs.e_y.shape[1]):
                columns[f"{name}.e_y_{j + 1}"] = obs.e_y[:, j]
                columns[f"{name}.nu_{j + 1}"] = obs.nu[:, j]
            if obs.fault_estimate is not None:
                for j in range(obs.fault_estimate.shape[1]):
                    columns[f"{name}.g_hat_{j + 1}"] = obs.fault_estimate[:, j]
        frame = pd.DataFrame(columns, index=pd.Index(self.t, name="t"))
        frame.attrs.update(status=self.status.value, message=self.message, t_end=self.t_end)
        return frame

    def to_parquet(self, path: str | Path) -> None:
        """Write :meth:`to_dataframe` to a Parquet file (status kept in the metadata)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        frame = self.to_dataframe()
        table = pa.Table.from_pandas(frame)
        metadata = {**(table.schema.metadata or {}),
                    b"smofdi.status": self.status.value.encode(),
                    b"smofdi.message": self.message.encode(),
                    b"smofdi.t_end": repr(self.t_end).encode()}
        pq.write_table(table.replace_schema_metadata(metadata), path)

    def plot(self, signals: str = "states", ax=None):
        """Plot ``"states"`` (truth against each observer's estimate) or ``"inputs"``.

        Draws into ``ax`` (an array of 6 or 4 axes) when given; returns the axes.
        """
        from ..plots import plot_inputs, plot_states

        if signals == "states":
            return plot_states(self, ax=ax)
        if signals == "inputs":
            return plot_inputs(self, ax=ax)
        raise ValueError(f"signals must be 'states' or 'inputs', got {signals!r}")


def assemble_result(scenario, forms, t, x, x_trim, y, u_c, u, xhat, nu, e_y, diverged: bool,
                    t_end: float, bound_text: str) -> SimulationResult:
    """A :class:`SimulationResult` from the kernels' stacked outputs (``xhat, nu, e_y`` are
    ``(T, observers, .)``); ``bound_text`` describes the divergence bound for the message."""
    observers = {}
    for o, form in enumerate(forms):
        estimate = nu[:, o] @ form.W.T if form.W is not None else None
        observers[form.name] = ObserverResult(form.name, xhat[:, o], e_y[:, o], nu[:, o],
                                              estimate)
    starts = np.array([f.start for f in scenario.faults])
    ends = np.array([f.end for f in scenario.faults])
    active = (t[:, None] >= starts) & (t[:, None] < ends)  # (T, faults)
    if diverged:
        status = Status.DIVERGED
        message = f"state left the bound ({bound_text}) at t = {t_end:.4g} s"
    else:
        status, message = Status.COMPLETED, ""
    return SimulationResult(t, x, np.asarray(x_trim, float), y, u_c, u, active, observers,
                            status, message, float(t_end), scenario)

"""Results of a run: named signals, time first ``(T, n)``, and a status that is data."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path

import numpy as np

__all__ = ["Status", "ObserverResult", "SimulationResult"]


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
    xhat : (T, n)  state estimate; ``(T, 0)`` where the scenario did not record it
        (``Scenario.record_estimates``)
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
    x : (T, n)  plant state (absolute)
    x_trim : (n,)  the operating point (trim state; zeros for a plant in deviations);
        ``x - x_trim`` is the deviation the observers estimate
    y : (T, p)  measurement (deviation, with noise)
    u_c : (T, m)  command after the actuator limits (deviation): what a healthy surface
        does, and the observers' input
    u : (T, m)  applied input (deviation, after faults and limits), eq. (5)
    fault_active : (T, F) bool  one column per fault of the scenario
    observers : dict name -> ObserverResult
    status : Status
    message : str
    t_end : float  time the run reached (where it diverged, for ``diverged``)
    scenario : the Scenario that was run
    state_names, input_names : names of the plant's states and inputs
    u_trim : (m,) or None  the operating point's inputs (trim deflections, absolute)
    u_op_track : (T, m) or None  a scheduled flight computer's operating-point deflections
        at each sample (absolute; ``None``: fixed at ``u_trim``)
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
    state_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    u_trim: np.ndarray | None = None
    u_op_track: np.ndarray | None = None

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
        states = self.state_names or tuple(f"x{j + 1}" for j in range(self.x.shape[1]))
        inputs = self.input_names or tuple(f"u{i + 1}" for i in range(self.u.shape[1]))
        for j, name in enumerate(states):
            columns[name] = self.x[:, j]
        for j in range(self.y.shape[1]):
            columns[f"y_{j + 1}"] = self.y[:, j]
        for j, name in enumerate(inputs):
            columns[f"u_c_{name}"] = self.u_c[:, j]
            columns[f"u_{name}"] = self.u[:, j]
        for k in range(self.fault_active.shape[1]):
            columns[f"fault_{k + 1}_active"] = self.fault_active[:, k]
        for name, obs in self.observers.items():
            for j, state in enumerate(states[:obs.xhat.shape[1]]):  # none where not recorded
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

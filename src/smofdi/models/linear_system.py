"""Linear systems given as data: the paper's printed Section 4 model, a user's TOML file with
``A``, ``B``, ``C`` and optional ``D`` as arrays of rows, or a ``control.StateSpace``.

Throughout smofdi ``D`` is the distribution of the uncertainty ``eta`` of eq. (4)
(``xdot = A x + B u + D eta``), not a feedthrough. :func:`system_matrices` reads either
form: ``(A, B, C[, D])`` or a python-control system whose inputs named ``eta*`` (as
:meth:`smofdi.models.linearize.LinearModel.to_statespace` writes them) or listed in
``uncertainty`` are the uncertainty channels and whose feedthrough is zero.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import control
import numpy as np

from ..datafiles import check_keys, read_toml, require_number
from ..errors import ConfigError
from ..validation import as_matrix

__all__ = ["LinearSystem", "load_linear_system", "system_matrices", "uncertainty_inputs"]


@dataclass(frozen=True)
class LinearSystem:
    """``xdot = A x + B u + D eta``, ``y = C x``; ``published`` holds any printed design values
    the file records (never used to design)."""

    name: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    published: dict = field(default_factory=dict, repr=False)
    origin: str = ""

    def to_statespace(self) -> control.StateSpace:
        """The system with inputs ``u_1 ..`` and ``eta_1 ..`` and zero feedthrough."""
        m, h = self.B.shape[1], self.D.shape[1]
        return control.ss(self.A, np.hstack([self.B, self.D]), self.C,
                          np.zeros((self.C.shape[0], m + h)),
                          inputs=[f"u_{i + 1}" for i in range(m)]
                          + [f"eta_{i + 1}" for i in range(h)])


def load_linear_system(name_or_path: str | Path = "paper-linear") -> LinearSystem:
    """Load ``paper-linear`` (shipped) or a TOML file; shapes are checked, unknown keys
    rejected."""
    data, origin = read_toml(name_or_path, "systems")
    check_keys(data, origin, {"A", "B", "C"}, {"D", "name", "description", "published"})
    try:
        A, B, C, D = system_matrices(data["A"], data["B"], data["C"], data.get("D"))
    except ValueError as exc:
        raise ConfigError(f"{origin}: {exc}") from None
    table = data.get("published", {})
    if not isinstance(table, dict):
        raise ConfigError(f"{origin}: [published] must be a table of the printed values, got "
                          f"{table!r}")
    published = {}
    for key, value in table.items():  # validated like the rest: numbers and matrices
        where = f"{origin} [published] {key}"
        try:
            published[key] = as_matrix(key, value) if isinstance(value, list) else \
                require_number(value, where)
        except ValueError as exc:
            raise ConfigError(f"{where}: {exc}" if not str(exc).startswith(where)
                              else str(exc)) from None
    return LinearSystem(str(data.get("name", Path(origin).stem)), A, B, C, D, published, origin)


def uncertainty_inputs(system: control.StateSpace, uncertainty=None) -> list[int]:
    """Indices of the inputs of ``system`` that carry the uncertainty ``eta``: those given
    in ``uncertainty`` (names or 0-based indices), else those named ``eta*``."""
    labels = list(system.input_labels)
    if uncertainty is None:
        return [i for i, name in enumerate(labels) if name.startswith("eta")]
    chosen = []
    for item in uncertainty:
        if isinstance(item, str):
            if item not in labels:
                raise ValueError(f"uncertainty input {item!r} is not an input of the system; "
                                 f"inputs: {labels}")
            chosen.append(labels.index(item))
        elif isinstance(item, (int, np.integer)) and 0 <= item < len(labels):
            chosen.append(int(item))
        else:
            raise ValueError(f"uncertainty input {item!r} must be an input name or an index "
                             f"0..{len(labels) - 1}")
    return chosen


def system_matrices(A, B=None, C=None, D=None, *, uncertainty=None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C, D)`` checked, with ``D`` the uncertainty distribution ``(n, h)`` (``h = 0``
    when absent), from four matrices or from a ``control.StateSpace`` passed as ``A``."""
    if isinstance(A, control.StateSpace):
        if B is not None or C is not None or D is not None:
            raise ValueError("give a control.StateSpace alone or the matrices A, B, C[, D], "
                             "not both")
        system = A
        if not system.isctime():
            raise ValueError(f"the system must be continuous-time, got dt = {system.dt}")
        if np.any(np.asarray(system.D) != 0):
            raise ValueError("the state-space system has a non-zero feedthrough D; smofdi's "
                             "observers assume y = C x (its D is the uncertainty distribution)")
        eta = uncertainty_inputs(system, uncertainty)
        u = [i for i in range(system.ninputs) if i not in eta]
        Bs = np.asarray(system.B, float)
        A, B, C, D = np.asarray(system.A, float), Bs[:, u], np.asarray(system.C, float), \
            Bs[:, eta]
    elif uncertainty is not None:
        raise ValueError("uncertainty= names inputs of a control.StateSpace; with matrices "
                         "give D")
    A = as_matrix("A", A)
    n = A.shape[0]
    if A.shape != (n, n):
        raise ValueError(f"A must be square, got shape {A.shape}")
    if B is None or C is None:
        raise ValueError("give the matrices A, B and C (or a control.StateSpace)")
    B = as_matrix("B", B, (n, None))
    C = as_matrix("C", C, (None, n))
    D = np.zeros((n, 0)) if D is None else as_matrix("D", D, (n, None))
    return A, B, C, D

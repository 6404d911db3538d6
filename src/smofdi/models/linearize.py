"""Taylor linearisation of the HSV model at a trim point, eq. (4)."""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from .._validation import as_matrix
from .hsv import INPUT_NAMES, N_INPUTS, N_STATES, STATE_NAMES, HSVModel
from .trim import TrimPoint

__all__ = ["LinearModel", "linearize", "complex_step_jacobian", "PAPER_C", "PAPER_D"]

#: The paper's measurement: the three rates and alpha, C = [I4 0].
PAPER_C = np.hstack([np.eye(4), np.zeros((4, 2))])
#: The paper's uncertainty distribution, D = 0.1 e4 (eta enters the alpha equation).
PAPER_D = np.array([[0.0], [0.0], [0.0], [0.1], [0.0], [0.0]])


@dataclass(frozen=True)
class LinearModel:
    """``xdot = A x + B u + D eta``, ``y = C x`` in deviations from the trim point, eq. (4).

    Attributes
    ----------
    A : (n, n) ndarray  df/dx at the trim
    B : (n, m) ndarray  df/du at the trim
    C : (p, n) ndarray  measurement matrix
    D : (n, h) ndarray  uncertainty distribution of eta (not a feedthrough)
    x_trim : (n,) ndarray
    u_trim : (m,) ndarray
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    x_trim: np.ndarray
    u_trim: np.ndarray
    state_names: tuple[str, ...] = STATE_NAMES
    input_names: tuple[str, ...] = INPUT_NAMES

    def to_statespace(self, include_uncertainty: bool = False) -> control.StateSpace:
        """A ``control.StateSpace`` with inputs ``u`` (and ``eta`` when asked), outputs ``y``
        and zero feedthrough."""
        B = np.hstack([self.B, self.D]) if include_uncertainty else self.B
        inputs = list(self.input_names)
        if include_uncertainty:
            inputs += [f"eta_{i + 1}" for i in range(self.D.shape[1])]
        outputs = [f"y_{i + 1}" for i in range(self.C.shape[0])]
        return control.ss(self.A, B, self.C, np.zeros((self.C.shape[0], B.shape[1])),
                          states=list(self.state_names), inputs=inputs, outputs=outputs)

    def to_dict(self) -> dict:
        return {
            "A": self.A.tolist(), "B": self.B.tolist(), "C": self.C.tolist(),
            "D": self.D.tolist(), "x_trim": self.x_trim.tolist(), "u_trim": self.u_trim.tolist(),
        }


def complex_step_jacobian(function, point: np.ndarray, step: float = 1e-30) -> np.ndarray:
    """Jacobian of ``function`` at ``point`` by the complex step: ``Im f(x + i h e_j) / h``.

    Exact to rounding for real-analytic functions (no subtractive cancellation).
    """
    point = np.asarray(point, dtype=float)
    columns = []
    for j in range(point.size):
        shifted = point.astype(complex)
        shifted[j] += 1j * step
        columns.append(np.asarray(function(shifted)).imag / step)
    return np.column_stack(columns)


def linearize(model: HSVModel, trim_point: TrimPoint, C=None, D=None) -> LinearModel:
    """``A = df/dx``, ``B = df/du`` at ``trim_point`` by complex-step differentiation.

    ``C`` defaults to the paper's ``[I4 0]`` and ``D`` to the paper's ``0.1 e4``.
    """
    x0, u0 = trim_point.x, trim_point.u
    A = complex_step_jacobian(lambda x: model._rhs(x, u0.astype(complex)), x0)
    B = complex_step_jacobian(lambda u: model._rhs(x0.astype(complex), u), u0)
    C = PAPER_C.copy() if C is None else as_matrix("C", C, (None, N_STATES))
    D = PAPER_D.copy() if D is None else as_matrix("D", D, (N_STATES, None))
    for array in (A, B, C, D):
        array.setflags(write=False)
    assert B.shape == (N_STATES, N_INPUTS)
    return LinearModel(A, B, C, D, x0.copy(), u0.copy())

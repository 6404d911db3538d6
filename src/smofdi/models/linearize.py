"""Taylor linearisation at an operating point, eq. (4), by complex-step differentiation.

Works on any system with a public right-hand side ``rhs(x, u)`` that accepts complex arrays
and names for its states and inputs (``state_names``, ``input_names``), such as
:class:`smofdi.models.hsv.HSVModel`.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from ..validation import as_matrix

__all__ = ["LinearModel", "linearize", "complex_step_jacobian", "central_difference_jacobian"]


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
    state_names, input_names : names of the states and inputs
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    x_trim: np.ndarray
    u_trim: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]

    def to_statespace(self, include_uncertainty: bool = False) -> control.StateSpace:
        """A ``control.StateSpace`` with named states, inputs ``u`` (and ``eta_1 ..`` when
        asked), outputs ``y_1 ..`` and zero feedthrough. Every design function of smofdi
        accepts it in place of ``(A, B, C, D)``."""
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

    Exact to rounding for real-analytic functions (no subtractive cancellation). ``point``
    may itself be complex with a zero imaginary part.
    """
    point = np.asarray(point)
    columns = []
    for j in range(point.size):
        shifted = point.astype(complex)
        shifted[j] += 1j * step
        columns.append(np.asarray(function(shifted)).imag / step)
    return np.column_stack(columns)


def central_difference_jacobian(function, point: np.ndarray, relative: float = 1e-6
                                ) -> np.ndarray:
    """Jacobian of ``function`` at ``point`` by central differences, the step of column
    ``j`` ``relative * max(1, |point_j|)``: for functions that take no complex input (a
    compiled right-hand side, a model read from a file)."""
    point = np.asarray(point, float)
    columns = []
    for j in range(point.size):
        e = np.zeros(point.size)
        e[j] = relative * max(1.0, abs(point[j]))
        columns.append((function(point + e) - function(point - e)) / (2 * e[j]))
    return np.column_stack(columns)


def linearize(system, x0, u0, C=None, D=None) -> LinearModel:
    """``A = df/dx``, ``B = df/du`` of ``system.rhs`` at ``(x0, u0)`` (eq. (4)).

    ``C`` defaults to the full state, ``D`` to no uncertainty channel.
    """
    x0 = np.asarray(x0, float)
    u0 = np.asarray(u0, float)
    n = x0.size
    A = complex_step_jacobian(lambda x: system.rhs(x, u0.astype(complex)), x0)
    B = complex_step_jacobian(lambda u: system.rhs(x0.astype(complex), u), u0)
    C = np.eye(n) if C is None else as_matrix("C", C, (None, n))
    D = np.zeros((n, 0)) if D is None else as_matrix("D", D, (n, None))
    for array in (A, B, C, D):
        array.setflags(write=False)
    return LinearModel(A, B, C, D, x0.copy(), u0.copy(), tuple(system.state_names),
                       tuple(system.input_names))

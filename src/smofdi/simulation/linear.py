"""Linear plants with observers: ``xdot = A x + B u + D eta``, ``y = C x``.

:class:`LinearLoop` closes a state-feedback loop ``u_c = -K (x - x_ref) + u(t)`` around a
linear plant of any dimension with the faults of eq. (5), the uncertainty and any number of
observers; it runs on the same stepping loop and preparation as the nonlinear engine and
returns the same :class:`SimulationResult` (so the detection scheme reads both).
:func:`simulate_linear` is the single-observer, open-loop entry point with an additive fault
``g(t)`` as in eq. (9).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..models.linear_system import system_matrices
from ..validation import as_matrix, as_vector
from .engine import ClosedLoopRunner, Exogenous, PackedLoop, pack_loop
from .plants import LinearPlant
from .records import ActuatorRecord, kernel_array
from .results import SimulationResult
from .scenario import Scenario, Uncertainty

__all__ = ["LinearLoop", "LinearSimulation", "simulate_linear"]


@dataclass(frozen=True)
class LinearLoop(ClosedLoopRunner):
    """``xdot = A x + B u + D eta``, ``u = lambda u_c + f`` (eq. (5)), ``u_c = -K (x - x_ref)``,
    with observers; the state is the deviation from the operating point.

    ``position_limit`` is the deflection a hard-over fault drives to; the applied input is
    not saturated. ``state_names`` name the states for manoeuvres (default ``x1, x2, ...``).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    K: np.ndarray
    observers: tuple = ()
    bound: float = 1e3
    position_limit: float = math.radians(20.0)
    state_names: tuple[str, ...] | None = None
    packed: PackedLoop = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        A = kernel_array(as_matrix("A", self.A))
        n = A.shape[0]
        if A.shape != (n, n):
            raise ValueError(f"A must be square, got shape {A.shape}")
        B = kernel_array(as_matrix("B", self.B, (n, None)))
        m = B.shape[1]
        names = tuple(self.state_names) if self.state_names is not None else \
            tuple(f"x{j + 1}" for j in range(n))
        if len(names) != n:
            raise ValueError(f"state_names needs {n} names, got {len(names)}")
        object.__setattr__(self, "observers", tuple(self.observers))
        packed = pack_loop(
            LinearPlant(A, B), x_op=np.zeros(n), u_op=np.zeros(m), K=self.K, C=self.C, D=self.D,
            bound=float(self.bound),
            actuators=ActuatorRecord(float(self.position_limit), math.inf, math.inf, 0.0),
            observers=self.observers, state_names=names,
            input_names=tuple(f"u{i + 1}" for i in range(m)))
        for name, value in (("A", A), ("B", B), ("C", packed.loop.C), ("D", packed.loop.D),
                            ("K", packed.loop.K), ("state_names", names)):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "packed", packed)

    @property
    def bound_text(self) -> str:
        return f"|x| > {self.bound:g}"

    def run(self, scenario: Scenario, u: Callable | None = None, g: Callable | None = None,
            eta: Callable | None = None, reconfiguration=None) -> SimulationResult:
        """Integrate one scenario; ``u(t)`` adds an open-loop input, ``g(t)`` an additive fault,
        ``eta(t)`` an uncertainty (functions of time); ``reconfiguration`` as in
        :meth:`ClosedLoopRunner.run`."""
        return self._run(scenario, Exogenous(u, g, eta), reconfiguration=reconfiguration)

    def dynamics(self, t, x, u):
        return self.A @ x + self.B @ u


@dataclass(frozen=True)
class LinearSimulation:
    """Time-first arrays of :func:`simulate_linear`.

    t (T,), x (T, n), xhat (T, n), y (T, p), e_y (T, p), nu (T, p), fault_estimate (T, q),
    fault (T, m) the true additive fault ``g``, dt the step used.
    """

    t: np.ndarray
    x: np.ndarray
    xhat: np.ndarray
    y: np.ndarray
    e_y: np.ndarray
    nu: np.ndarray
    fault_estimate: np.ndarray
    fault: np.ndarray
    dt: float


def simulate_linear(*args, design=None, t_final: float, x0, u: Callable | None = None,
                    fault: Callable | None = None, eta: Callable | None = None, D=None,
                    dt: float | None = None, xhat0=None, check_step: bool = True,
                    method: str = "rk4") -> LinearSimulation:
    """Simulate the linear plant (9) with the observer (10)-(11) of ``design``.

    Called as ``simulate_linear(A, B, C, design, ...)`` or ``simulate_linear(sys, design,
    ...)`` with a ``control.StateSpace`` ``sys`` (inputs named ``eta*`` are the uncertainty).

    Parameters
    ----------
    A (n, n), B (n, m), C (p, n) : the plant (may differ from the design model)
    design : SMODesign
    t_final : float  [s]
    x0 : (n,)  initial plant state; ``xhat0`` the observer's (default zeros)
    u, fault, eta : callables of t returning (m,), (m,), (h,)  known input, additive actuator
        fault ``g`` of eq. (9), uncertainty
    D : (n, h)  uncertainty matrix (default the design's, or the system's ``eta`` inputs)
    dt : float  step; default the step rule of :func:`smofdi.observers.step_limit`, at most
        ``t_final / 2000``
    check_step : refuse a ``dt`` beyond the step rule (numerical chattering)
    method : ``"rk4"`` or ``"dop853"``
    """
    *matrices, design = _split_design(args, design)
    A, B, C, D_sys = system_matrices(*matrices)
    n = A.shape[0]
    m, p = B.shape[1], C.shape[0]
    if D is not None:
        D = as_matrix("D", D, (n, None))
    elif D_sys.shape[1]:
        D = D_sys
    else:
        D = design.D
    if design.L.shape != (n, p):
        raise ValueError(f"design is for n = {design.L.shape[0]}, p = {design.L.shape[1]}; the "
                         f"plant has n = {n}, p = {p}")
    x0 = as_vector("x0", x0, n)
    xhat0 = np.zeros(n) if xhat0 is None else as_vector("xhat0", xhat0, n)
    if not (np.isfinite(t_final) and t_final > 0):
        raise ValueError(f"t_final must be positive, got {t_final}")
    limit = design.max_step()
    if dt is None:
        dt = min(limit, t_final / 2000.0)
    elif check_step and dt > limit:
        raise ValueError(f"dt = {dt:g} s exceeds the chattering-free step {limit:.3g} s of this "
                         f"design (2/|lambda| of the observer inside the boundary layer, "
                         f"rho/sigma = {design.rho / design.sigma:.3g}); use a smaller dt or a "
                         f"wider boundary layer sigma")
    loop = LinearLoop(A, B, C, D, np.zeros((m, n)), observers=(design,), bound=math.inf)
    scenario = Scenario(duration=float(t_final), dt=float(dt), initial_state=tuple(x0),
                        uncertainty=Uncertainty.none(D.shape[1]), method=method)
    result = loop._run(scenario, Exogenous(u, fault, eta), z0=(xhat0,), step_rule=False)
    observer = result.observer
    g = (np.zeros((result.t.size, m)) if fault is None else
         np.array([np.broadcast_to(np.asarray(fault(t), float), (m,)) for t in result.t]))
    return LinearSimulation(t=result.t, x=result.x, xhat=observer.xhat, y=result.y,
                            e_y=observer.e_y, nu=observer.nu,
                            fault_estimate=observer.fault_estimate, fault=g,
                            dt=float(result.t[1] - result.t[0]))


def _split_design(args: tuple, design):
    """``(A, B, C, design)`` or ``(sys, design)`` positional forms (or ``design=``)."""
    if design is not None:
        return (*args, design)
    if len(args) < 2:
        raise TypeError("simulate_linear needs the plant (A, B, C or a control.StateSpace) "
                        "and the design")
    return args

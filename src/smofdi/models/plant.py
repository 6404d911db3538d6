"""Bring your own vehicle: the plant interface, plants from a Python module, and ``--plant``.

smofdi's own vehicle, the HSV of eqs. (1)-(3), runs in the compiled stepping loop
(:class:`smofdi.simulation.Simulator`). Any other plant is *stepped*: it advances itself and
the flight computer of the sampled-data loop watches it frame by frame
(:class:`smofdi.simulation.external.ExternalLoop`). A stepped plant has

``state_names``, ``input_names``  its states and inputs (inputs are surfaces, in rad)
``limits``                        each surface's deflection limit [rad]
``controller``                    ``"lqr"`` (smofdi's LQR commands it) or ``"fcs"`` (its own)
``trim()``                        a :class:`~smofdi.models.trim.TrimPoint` (absolute ``x, u``)
``linearize(point)``              a :class:`~smofdi.models.linearize.LinearModel` there
``start(deviation, seed)``        begin a run at the trim plus ``deviation``
``state()``, ``positions()``, ``healthy()``  the state, the applied and the commanded
                                  deflections (absolute)
``command(u)``, ``fault(lam, offset)``, ``step()``, ``dt``, ``set_dt(dt)``

Two kinds are shipped: JSBSim aircraft (:class:`smofdi.models.jsbsim_plant.JSBSimPlant`,
``--plant jsbsim:f16``), and :class:`ContinuousPlant`, which makes a stepped plant of any
object with ``state_names``, ``input_names``, ``dynamics(t, x, u)`` and ``trim()`` (returning
``(x, u)``), optionally ``limits``, ``C`` and ``D`` (``--plant path/to/file.py:NAME``; see
``docs/plants.md``).
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from .linearize import LinearModel, central_difference_jacobian
from .trim import TrimPoint, TrimSpec

__all__ = ["ContinuousPlant", "load_plant", "DEFAULT_LIMIT"]

#: [rad] a user's plant's surface limit when it gives none
DEFAULT_LIMIT = math.radians(20.0)


class ContinuousPlant:
    """A stepped plant from a right-hand side ``model.dynamics(t, x, u)``: classical RK4
    steps of ``dt`` with the surfaces' applied deflections ``lam healthy + offset`` held over
    the step; the linearisation by central differences of ``dynamics`` at the trim."""

    controller = "lqr"

    def __init__(self, model, dt: float = 0.005, name: str | None = None):
        for attribute in ("state_names", "input_names", "dynamics", "trim"):
            if not hasattr(model, attribute):
                raise ConfigError(f"plant {type(model).__name__!r} has no {attribute!r}: a "
                                  f"plant needs state_names, input_names, dynamics(t, x, u) and "
                                  f"trim() -> (x, u) (see docs/plants.md)")
        self.model = model
        self.name = name or type(model).__name__
        self.state_names = tuple(str(s) for s in model.state_names)
        self.input_names = tuple(str(s) for s in model.input_names)
        n, m = len(self.state_names), len(self.input_names)
        limits = getattr(model, "limits", None)
        self.limits = (np.full(m, DEFAULT_LIMIT) if limits is None
                       else np.broadcast_to(np.asarray(limits, float), (m,)).copy())
        if not np.all(self.limits > 0):
            raise ConfigError(f"plant {self.name!r}: limits must be positive angles [rad]")
        self._dt = float(dt)
        self._trim: TrimPoint | None = None
        self._x = np.zeros(n)
        self._t = 0.0
        self._healthy = np.zeros(m)
        self._lam, self._offset = np.ones(m), np.zeros(m)

    # ------------------------------------------------------------------ design
    def _derivative(self, t: float, x, u) -> np.ndarray:
        xdot = np.asarray(self.model.dynamics(t, x, u), float)
        if xdot.shape != (len(self.state_names),):
            raise ConfigError(f"plant {self.name!r}: dynamics returned shape {xdot.shape}, "
                              f"expected ({len(self.state_names)},)")
        return xdot

    def trim(self) -> TrimPoint:
        """The model's own trim (``(x, u)`` or a :class:`TrimPoint`), checked: the residual
        is the largest ``|xdot|`` there."""
        if self._trim is None:
            point = self.model.trim()
            x, u = (point.x, point.u) if isinstance(point, TrimPoint) else point
            x, u = np.asarray(x, float), np.asarray(u, float)
            if x.shape != (len(self.state_names),) or u.shape != (len(self.input_names),):
                raise ConfigError(f"plant {self.name!r}: trim() must return x ({len(self.state_names)},) "
                                  f"and u ({len(self.input_names)},)")
            xdot = self._derivative(0.0, x, u)
            self._trim = TrimPoint(x, u, float(np.max(np.abs(xdot))), xdot,
                                   TrimSpec(free_states=()), {})
        return self._trim

    def linearize(self, point: TrimPoint | None = None, C=None, D=None) -> LinearModel:
        """Central differences of ``dynamics`` (relative step 1e-6); ``C`` and ``D`` from the
        arguments, the model's attributes, or every state measured and no uncertainty."""
        point = point or self.trim()
        x0, u0 = point.x, point.u
        A = central_difference_jacobian(lambda x: self._derivative(0.0, x, u0), x0)
        B = central_difference_jacobian(lambda u: self._derivative(0.0, x0, u), u0)
        n = x0.size
        C = np.asarray(C if C is not None else getattr(self.model, "C", np.eye(n)), float)
        D = np.asarray(D if D is not None else getattr(self.model, "D", np.zeros((n, 0))), float)
        return LinearModel(A, B, C, D, x0.copy(), u0.copy(), self.state_names, self.input_names)

    # ------------------------------------------------------------------ stepping
    @property
    def dt(self) -> float:
        return self._dt

    def set_dt(self, dt: float) -> None:
        self._dt = float(dt)

    def start(self, deviation, seed: int = 0) -> None:
        point = self.trim()
        self._x = point.x + np.asarray(deviation, float)
        self._t = 0.0
        self._healthy = point.u.copy()
        self._lam, self._offset = np.ones(point.u.size), np.zeros(point.u.size)

    def state(self) -> np.ndarray:
        return self._x.copy()

    def healthy(self) -> np.ndarray:
        return self._healthy.copy()

    def positions(self) -> np.ndarray:
        return self._lam * self._healthy + self._offset

    def command(self, u) -> None:
        self._healthy = np.asarray(u, float).copy()

    def fault(self, lam, offset) -> None:
        self._lam, self._offset = np.asarray(lam, float).copy(), np.asarray(offset, float).copy()

    def step(self) -> None:
        u, t, x, h = self.positions(), self._t, self._x, self._dt
        k1 = self._derivative(t, x, u)
        k2 = self._derivative(t + h / 2, x + h / 2 * k1, u)
        k3 = self._derivative(t + h / 2, x + h / 2 * k2, u)
        k4 = self._derivative(t + h, x + h * k3, u)
        self._x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        self._t = t + h


def _from_module(path: str, name: str):
    file = Path(path)
    if not file.is_file():
        raise ConfigError(f"plant module {path!r} does not exist")
    spec = importlib.util.spec_from_file_location(f"smofdi_user_plant_{file.stem}", file)
    if spec is None or spec.loader is None:
        raise ConfigError(f"plant module {path!r} is not a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        raise ConfigError(f"plant module {path!r} failed to import: {type(exc).__name__}: "
                          f"{exc}") from None
    if not hasattr(module, name):
        raise ConfigError(f"plant module {path!r} has no {name!r}")
    obj = getattr(module, name)
    return obj() if isinstance(obj, type) or (callable(obj) and not hasattr(obj, "state_names")) \
        else obj


def load_plant(spec: str, controller: str = "lqr", turbulence: int = 0):
    """The stepped plant of ``spec``: ``jsbsim:AIRCRAFT`` (a shipped aircraft file such as
    ``f16``, or a path to one) or ``path/to/file.py:NAME`` (a class, factory or object in a
    Python module: a stepped plant as it is, or a :class:`ContinuousPlant` of an object with
    ``dynamics``)."""
    if spec.startswith("jsbsim:"):
        from .jsbsim_plant import JSBSimPlant, load_aircraft

        return JSBSimPlant(load_aircraft(spec[len("jsbsim:"):]), controller=controller,
                           turbulence=turbulence)
    path, sep, name = spec.rpartition(":")
    if not sep or not path.endswith(".py"):
        raise ConfigError(f"--plant {spec!r}: give hsv, jsbsim:AIRCRAFT (e.g. jsbsim:f16) or "
                          f"path/to/file.py:NAME")
    if turbulence:
        raise ConfigError("--turbulence is JSBSim's: a plant from a module has its own "
                          "disturbances")
    obj = _from_module(path, name)
    if hasattr(obj, "step") and hasattr(obj, "start"):
        return obj
    plant = ContinuousPlant(obj, name=name)
    if controller != "lqr":
        raise ConfigError(f"plant {name!r} from a module has no control system of its own: "
                          f"use --controller lqr")
    return plant

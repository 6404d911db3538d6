"""Plants that step themselves (JSBSim aircraft, a user's simulator) in the sampled-data loop.

A plant of this kind cannot run inside the compiled stepping loop: it advances by its own
steps. :class:`ExternalLoop` runs it frame by frame with the same flight computer as every
sampled-data run of :mod:`smofdi.simulation.core` (:func:`~smofdi.simulation.core.
external_frame`: the sensors, the discrete-time observers, the command held over the frame
and the recorded sample are that loop's code), and the faults of eq. (5) from the same
compiled fault model (:func:`~smofdi.simulation.core.fault_state`), evaluated at each of the
plant's steps and handed to the plant, which applies them to its surfaces itself.

A stepped plant has ``state_names``, ``input_names``, ``dt`` and ``set_dt`` (its step),
``start(deviation, seed)``, ``state()`` (absolute), ``positions()`` (the surfaces' applied
deflections), ``healthy()`` (their commanded deflections before the fault), ``command(u)``
(absolute), ``fault(lam, offset)`` (``applied = lam healthy + offset``), ``step()``, and
``controller``: ``"lqr"`` (smofdi's gain commands it) or ``"fcs"`` (its own control system
does, and the flight computer only watches: the observers' input is the healthy command).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..faults import ActuatorLimits
from ..models.linearize import LinearModel
from .core import diverged, external_frame, fault_state
from .engine import (
    ClosedLoopRunner,
    PackedLoop,
    _buffers,
    fault_record_of,
    pack_loop,
    reference_record,
    uncertainty_record,
)
from .plants import LinearPlant
from .records import ActuatorRecord, ExogenousRecord, ScenarioRecord, no_exogenous, outputs
from .results import SimulationResult
from .scenario import Scenario
from .sensors import Sensors
from .tableaus import tableau

__all__ = ["ExternalLoop"]


@dataclass(frozen=True)
class ExternalLoop(ClosedLoopRunner):
    """A stepped ``plant`` at its trim, its linearisation ``linear`` (the flight computer's
    operating point, ``C`` and ``D``), the gain ``K`` (zeros with the plant's own
    controller), the observers and the surfaces' limits; ``bound`` the divergence bound on
    ``|x - x_trim|``. Runs are sampled data (give the scenario ``Sensors``; 100 Hz
    noise-free when it has none) and sequential (one plant instance)."""

    plant: object
    linear: LinearModel
    K: np.ndarray
    observers: tuple = ()
    limits: ActuatorLimits = field(default_factory=ActuatorLimits)
    bound: np.ndarray | float = math.inf
    packed: PackedLoop = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "observers", tuple(self.observers))
        lin, lim = self.linear, self.limits
        packed = pack_loop(
            LinearPlant(np.ascontiguousarray(lin.A), np.ascontiguousarray(lin.B)),
            x_op=lin.x_trim, u_op=lin.u_trim, K=self.K, C=lin.C, D=lin.D, bound=self.bound,
            actuators=ActuatorRecord(float(lim.position), float(lim.position), float(lim.rate),
                                     0.0),
            observers=self.observers, state_names=lin.state_names, input_names=lin.input_names)
        object.__setattr__(self, "packed", packed)

    @property
    def own_controller(self) -> bool:
        return getattr(self.plant, "controller", "lqr") == "fcs"

    def dynamics(self, t, x, u):
        raise ValueError(f"{getattr(self.plant, 'name', 'this plant')} steps itself: it has no "
                         f"right-hand side for a reference integration")

    def check(self, scenario: Scenario) -> None:
        super().check(scenario)
        if scenario.trajectory is not None:
            raise ValueError("a stepped plant flies its own condition: no trajectory")
        if scenario.first_step is not None:
            raise ValueError("a stepped plant steps at its own rate: no graded steps "
                             "(leave out first_step)")
        if scenario.sensors is not None and not scenario.sensors.discrete:
            raise ValueError("a stepped plant runs in the sampled-data loop: give sensors with "
                             "observer='discrete' (the default)")
        if any(a != 0.0 for a in scenario.uncertainty.amplitude):
            raise ValueError(f"a stepped plant has its own disturbances (JSBSim: turbulence); "
                             f"give uncertainty=Uncertainty.none({self.packed.h})")

    def scenario_sensors(self, scenario: Scenario) -> Scenario:
        """``scenario`` with 100 Hz noise-free sensors when it has none."""
        if scenario.sensors is None:
            return replace(scenario, sensors=Sensors(frame_rate=100.0))
        return scenario

    def run(self, scenario: Scenario, exogenous=None, reconfiguration=None) -> SimulationResult:
        """One run, frame by frame: the flight computer's frame (sensors, observers, the
        command), then the plant's steps over the frame with the command held and the faults
        of eq. (5) at each step's midpoint."""
        if exogenous or reconfiguration is not None:
            raise ValueError("a stepped plant takes neither exogenous inputs nor a "
                             "reconfiguration")
        scenario = self.scenario_sensors(scenario)
        self.check(scenario)
        pk, plant = self.packed, self.plant
        n, m = pk.n, pk.m
        frames, t_out, frame_times = self._frames(scenario, np.zeros(0, np.int64))
        own = self.own_controller
        columns = 2 * m + pk.h
        exo = (ExogenousRecord(np.zeros((0, 0, columns)), np.zeros((frame_times.size, columns)))
               if own else no_exogenous(columns))
        record = ScenarioRecord(fault_record_of(scenario.faults),
                                reference_record(scenario.maneuver, pk.state_names),
                                uncertainty_record(scenario.uncertainty), exo)
        no = len(pk.forms)
        bufs = _buffers(pk, pk.plant, no, n, tableau("rk4"), scenario.record_estimates)
        out = outputs(t_out.size, n, m, pk.p, no, scenario.record_estimates)
        period = scenario.sensors.period
        steps = max(1, math.ceil(period / plant.dt - 1e-9))
        plant.set_dt(period / steps)
        h = period / steps
        x_op, u_op = pk.loop.x_op, pk.loop.u_op
        deviation = (np.zeros(n) if scenario.initial_state is None
                     else np.asarray(scenario.initial_state, float))
        plant.start(deviation, scenario.seed)
        limit = pk.actuators.saturation
        lam, f = np.ones(m), np.zeros(m)
        faults = record.faults
        recorded, left, t_end = 0, False, float(frame_times[-1])
        last = frame_times.size - 1
        for j, t in enumerate(frame_times):
            x = plant.state()
            if own:
                exo.sample[j, :m] = plant.healthy() - u_op
            # the recorded u is eq. (5)'s applied deflection over the coming frame (what the
            # plant is handed at its first step), as in the compiled loop
            recorded = external_frame(j, float(t), x, pk.plant, pk.loop, record, pk.actuators,
                                      frames, bufs.workspace, bufs, out, recorded)
            if diverged(x, x_op, pk.loop.bound):  # the compiled loop's divergence rule
                left, t_end = True, float(t)
                break
            if j == last:
                break
            if not own:
                plant.command(np.clip(u_op + frames.hold, -limit, limit))
            for k in range(steps):
                start = float(t) + k * h
                fault_state(start + 0.5 * h, start, faults, u_op, pk.actuators.position, lam, f)
                plant.fault(lam, (1.0 - lam) * u_op + f)  # absolute: u_op + lam a + f
                plant.step()
        return self.result(scenario, out, recorded, left, t_end)

    def run_batch(self, scenarios, workers: int | None = None) -> list[SimulationResult]:
        """Runs one after another (the plant is one simulator instance)."""
        return super().run_batch(scenarios, workers=1)

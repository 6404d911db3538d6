"""Campaign files (TOML): the scenario grid, random dispersions, detector settings.

Validated on load, before any run starts; every error names the key::

    [campaign]      name, seed, runs, duration, dt, maneuver, chunk_size, ftc (true: each
                    faulty run also flown with fault-tolerant control, smofdi.ftc)
    [model]         aero, vehicle (optional)
    [detector]      calibration_runs, false_alarm_rate, margin, sigma or layer_gain (the
                    SMOs' boundary layer: sigma in output units, or sigma = rho /
                    layer_gain; default layer_gain 500 1/s), multiple_faults,
                    known_nonlinearity
    [faults]        kinds (stuck, ploe, bias, hardover), actuators, stuck_values,
                    ploe_effectiveness, bias_values, hardover_directions (+1, -1),
                    onset = [a, b] (uniform) or a list, fault_duration, fault_free_fraction
    [dispersion]    initial_state_std (6), eta_amplitude = [a, b], mass_scale = [a, b]
    [sensors]       noise_std (4, or 1 for all), frame_rate, bias (4), quantization (4),
                    delay, observer ("discrete" or "continuous"); without the table the
                    paper's ideal continuous measurement
    [trajectory]    points = [[t, mach, altitude], ...] (a single point: a fixed condition),
                    mach_offset = [a, b], altitude_offset = [a, b] (each run's trajectory
                    shifted by a uniform draw), scheduled (true: the TS-fuzzy scheduled
                    scheme of smofdi.schedule, which needs [sensors] with a frame rate)
    [plant]         spec ("jsbsim:f16", "path/to/file.py:NAME"; without the table the
                    HSV), controller ("lqr" or "fcs"), turbulence (JSBSim's Milspec
                    severity); a stepped plant runs by frames (100 Hz unless [sensors] says
                    otherwise), with its own disturbances (no eta, no mass dispersion, no
                    [model] or [trajectory]), one process per worker; initial_state_std has
                    one entry per state (a JSBSim aircraft's default: its own spread)
"""

from __future__ import annotations

import functools
import hashlib
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

from ..datafiles import check_keys, read_toml, require_number
from ..detection.calibration import INITIAL_SPREAD
from ..errors import ConfigError
from ..simulation.scenario import MAX_STEPS
from ..simulation.sensors import Sensors

__all__ = ["CampaignConfig", "load_campaign", "campaign_from_dict"]

_KINDS = ("stuck", "ploe", "bias", "hardover")


@dataclass(frozen=True)
class CampaignConfig:
    name: str
    seed: int
    runs: int
    duration: float = 20.0
    dt: float = 0.01
    maneuver: str = "none"
    chunk_size: int = 25
    aero: str = "winged-cone"
    vehicle: str = "winged-cone"
    calibration_runs: int = 40
    false_alarm_rate: float = 0.01
    margin: float = 2.0
    sigma: float | None = None  # None: rho / layer_gain
    layer_gain: float | None = None  # [1/s] None: LAYER_GAIN (smofdi.detection.scheme)
    multiple_faults: bool = False  # pair observers in the bank (a second fault)
    # the observers take the plant's known nonlinearity (None: with multiple_faults)
    known_nonlinearity: bool | None = None
    kinds: tuple[str, ...] = ("stuck", "ploe")
    actuators: tuple[int, ...] = (1, 2, 3, 4)
    stuck_values: tuple[float, ...] = (0.006,)
    ploe_effectiveness: tuple[float, ...] = (0.2, 0.4, 0.6, 0.8)
    bias_values: tuple[float, ...] = (0.004,)
    hardover_directions: tuple[int, ...] = (1, -1)
    onset: tuple[float, ...] = (5.0,)
    onset_range: bool = False
    fault_duration: float = 5.0
    fault_free_fraction: float = 0.2
    second_fault_gap: float | None = None  # a second fault this long after the first
    initial_state_std: tuple[float, ...] = INITIAL_SPREAD
    eta_amplitude: tuple[float, float] = (0.01, 0.01)
    mass_scale: tuple[float, float] = (1.0, 1.0)
    sensor_options: tuple[tuple[str, object], ...] = ()
    trajectory_points: tuple[tuple[float, float, float], ...] | None = None
    mach_offset: tuple[float, float] = (0.0, 0.0)
    altitude_offset: tuple[float, float] = (0.0, 0.0)
    scheduled: bool = False
    ftc: bool = False  # fly each faulty run with fault-tolerant control too
    plant: str = "hsv"  # or a stepped plant (smofdi.models.plant.load_plant)
    controller: str = "lqr"
    turbulence: int = 0
    source: str = field(default="", compare=False)

    @property
    def stepped(self) -> bool:
        """Whether the plant steps itself (not the HSV of the compiled loop)."""
        return self.plant != "hsv"

    @functools.cached_property
    def trajectory(self):
        """The nominal :class:`~smofdi.models.Trajectory` (``None``: the model's point)."""
        if self.trajectory_points is None:
            return None
        from ..models.trajectory import Trajectory

        return Trajectory.from_rows(self.trajectory_points)

    @functools.cached_property
    def sensors(self) -> Sensors | None:
        """The campaign's sensors (``None``: the ideal continuous measurement)."""
        return Sensors(**dict(self.sensor_options)) if self.sensor_options else None

    def digest(self) -> str:
        """Hash of everything that determines the results (not ``runs`` or the source)."""
        payload = asdict(self)
        payload.pop("source")
        payload.pop("runs")
        for option in ("known_nonlinearity", "layer_gain"):  # the digests from before
            if payload[option] is None:
                payload.pop(option)
        return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> CampaignConfig:
        """The configuration of :meth:`to_dict` back (from JSON: lists become tuples)."""
        def frozen(value):
            return tuple(frozen(v) for v in value) if isinstance(value, list) else value

        return cls(**{k: frozen(v) for k, v in data.items()})


def _numbers(value, where, size=None, positive=False, nonnegative=False):
    if not isinstance(value, list) or not value:
        raise ConfigError(f"{where}: expected a non-empty list of numbers")
    numbers = tuple(require_number(v, where, positive=positive) for v in value)
    if nonnegative and any(v < 0 for v in numbers):
        raise ConfigError(f"{where}: values must be >= 0")
    if size is not None and len(numbers) != size:
        raise ConfigError(f"{where}: expected {size} numbers, got {len(numbers)}")
    return numbers


def _range(value, where):
    low, high = _numbers(value, where, size=2)
    if low > high:
        raise ConfigError(f"{where}: expected [low, high] with low <= high")
    return low, high


def _flag(table: dict, key: str, where: str, meaning: str, kw: dict,
          otherwise: str | None = None) -> bool:
    """``table[key]``, when given, into ``kw`` if it is ``true`` or ``false`` (what each
    means in the message); whether it was given."""
    if key not in table:
        return False
    if not isinstance(table[key], bool):
        raise ConfigError(f"{where} {key}: expected true ({meaning}) or false"
                          + (f" ({otherwise})" if otherwise else ""))
    kw[key] = table[key]
    return True


def _integer(value, where, minimum=1):
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(f"{where}: expected an integer >= {minimum}, got {value!r}")
    return value


def _campaign_table(c: dict, source: str) -> dict:
    check_keys(c, f"{source} [campaign]", {"name", "seed", "runs"},
               {"duration", "dt", "maneuver", "chunk_size", "ftc"})
    kw: dict = {"name": str(c["name"]), "seed": _integer(c["seed"], "[campaign] seed", 0),
                "runs": _integer(c["runs"], "[campaign] runs")}
    for key in ("duration", "dt"):
        if key in c:
            kw[key] = require_number(c[key], f"[campaign] {key}", positive=True)
    if kw.get("dt", 0.01) > kw.get("duration", 20.0):
        raise ConfigError("[campaign] dt must not exceed the duration")
    if kw.get("duration", 20.0) / kw.get("dt", 0.01) > MAX_STEPS:
        raise ConfigError(f"[campaign] duration / dt makes more than {MAX_STEPS:.0e} steps a "
                          f"run: lengthen dt or shorten the duration")
    if "maneuver" in c:
        if c["maneuver"] not in ("none", "doublet", "sines"):
            raise ConfigError(f"[campaign] maneuver: expected none, doublet or sines, got "
                              f"{c['maneuver']!r}")
        kw["maneuver"] = c["maneuver"]
    if "chunk_size" in c:
        kw["chunk_size"] = _integer(c["chunk_size"], "[campaign] chunk_size")
    _flag(c, "ftc", "[campaign]", "each faulty run flown with fault-tolerant control too",
          kw)
    return kw


def _model_table(model: dict, source: str) -> dict:
    check_keys(model, f"{source} [model]", set(), {"aero", "vehicle"})
    return {k: str(v) for k, v in model.items()}


def _detector_table(det: dict, source: str) -> dict:
    check_keys(det, f"{source} [detector]", set(),
               {"calibration_runs", "false_alarm_rate", "margin", "sigma", "layer_gain",
                "multiple_faults", "known_nonlinearity"})
    kw: dict = {}
    if "calibration_runs" in det:
        kw["calibration_runs"] = _integer(det["calibration_runs"], "[detector] calibration_runs", 2)
    if "false_alarm_rate" in det:
        rate = require_number(det["false_alarm_rate"], "[detector] false_alarm_rate")
        if not 0 <= rate < 1:
            raise ConfigError("[detector] false_alarm_rate must lie in [0, 1)")
        kw["false_alarm_rate"] = rate
    for key in ("margin", "sigma", "layer_gain"):
        if key in det:
            kw[key] = require_number(det[key], f"[detector] {key}", positive=True)
    if "sigma" in det and "layer_gain" in det:
        raise ConfigError("[detector] gives both sigma and layer_gain: keep one (sigma, the "
                          "boundary layer in output units for every observer, or layer_gain "
                          "[1/s], sigma = rho / layer_gain for each)")
    _flag(det, "multiple_faults", "[detector]",
          "pair observers in the bank, to isolate a second fault", kw)
    _flag(det, "known_nonlinearity", "[detector]",
          "the observers take the plant's nonlinearity in the measured states and the "
          "healthy surfaces' commands", kw, "linear observers; leave it out: with "
          "multiple_faults")
    return kw


def _faults_table(f: dict, source: str, duration: float) -> dict:
    check_keys(f, f"{source} [faults]", {"kinds", "actuators"},
               {"stuck_values", "ploe_effectiveness", "bias_values", "hardover_directions",
                "onset", "onset_range", "fault_duration", "fault_free_fraction",
                "second_fault_gap"})
    kinds = f["kinds"]
    if not isinstance(kinds, list) or not kinds or any(k not in _KINDS for k in kinds):
        raise ConfigError(f"[faults] kinds: expected a list drawn from {list(_KINDS)}, got "
                          f"{kinds!r}")
    kw: dict = {"kinds": tuple(kinds)}
    actuators = f["actuators"]
    if not isinstance(actuators, list) or not actuators or any(
            isinstance(a, bool) or not isinstance(a, int) or not 1 <= a <= 4 for a in actuators):
        raise ConfigError(f"[faults] actuators: expected a list of integers 1..4, got "
                          f"{actuators!r}")
    kw["actuators"] = tuple(actuators)
    for key in ("stuck_values", "bias_values"):
        if key in f:
            kw[key] = _numbers(f[key], f"[faults] {key}")
    if "hardover_directions" in f:
        values = f["hardover_directions"]
        if not isinstance(values, list) or not values or any(
                isinstance(v, bool) or v not in (1, -1) for v in values):
            raise ConfigError(f"[faults] hardover_directions: expected a list of +1 and -1 (the "
                              f"position limit a hard-over drives to), got {values!r}")
        kw["hardover_directions"] = tuple(int(v) for v in values)
    if "ploe_effectiveness" in f:
        values = _numbers(f["ploe_effectiveness"], "[faults] ploe_effectiveness")
        if any(not 0 <= v <= 1 for v in values):
            raise ConfigError("[faults] ploe_effectiveness: each lambda must lie in [0, 1]")
        kw["ploe_effectiveness"] = values
    if "onset" in f:
        kw["onset"] = _numbers(f["onset"], "[faults] onset", nonnegative=True)
    if _flag(f, "onset_range", "[faults]", "onset = [a, b] uniform", kw,
             "onset = a list to choose from"):
        if kw["onset_range"]:
            _range(list(kw.get("onset", (5.0,))), "[faults] onset")
    if "fault_duration" in f:
        kw["fault_duration"] = require_number(f["fault_duration"], "[faults] fault_duration",
                                              positive=True)
    if "fault_free_fraction" in f:
        value = require_number(f["fault_free_fraction"], "[faults] fault_free_fraction")
        if not 0 <= value <= 1:
            raise ConfigError("[faults] fault_free_fraction must lie in [0, 1]")
        kw["fault_free_fraction"] = value
    if max(kw.get("onset", (5.0,))) >= duration:
        raise ConfigError(f"[faults] onset must be before the end of the run ({duration} s)")
    if "second_fault_gap" in f:
        gap = require_number(f["second_fault_gap"], "[faults] second_fault_gap", positive=True)
        if max(kw.get("onset", (5.0,))) + gap >= duration:
            raise ConfigError(f"[faults] second_fault_gap: the second fault (onset + "
                              f"{gap:g} s) must start before the end of the run "
                              f"({duration} s)")
        if len(kw["actuators"]) < 2:
            raise ConfigError("[faults] second_fault_gap: two faults need at least two "
                              "actuators in [faults] actuators")
        kw["second_fault_gap"] = gap
    return kw


def _dispersion_table(d: dict, source: str, sized: bool = True) -> dict:
    if "noise_std" in d:
        raise ConfigError("[dispersion] noise_std: sensor noise is set in the [sensors] table "
                          "(noise_std, frame_rate, ...)")
    check_keys(d, f"{source} [dispersion]", set(),
               {"initial_state_std", "eta_amplitude", "mass_scale"})
    kw: dict = {}
    if "initial_state_std" in d:
        kw["initial_state_std"] = _numbers(d["initial_state_std"], "[dispersion] initial_state_std",
                                           size=6 if sized else None, nonnegative=True)
    if "eta_amplitude" in d:
        kw["eta_amplitude"] = _range(d["eta_amplitude"], "[dispersion] eta_amplitude")
    if "mass_scale" in d:
        low, high = _range(d["mass_scale"], "[dispersion] mass_scale")
        if low <= 0:
            raise ConfigError("[dispersion] mass_scale must be positive")
        kw["mass_scale"] = (low, high)
    return kw


def _sensors_table(t: dict, source: str, duration: float, outputs: int | None = 4) -> dict:
    keys = ("noise_std", "frame_rate", "bias", "quantization", "delay", "observer")
    check_keys(t, f"{source} [sensors]", set(), set(keys))
    options = {}
    for key in ("noise_std", "bias", "quantization"):
        if key in t:
            value = t[key]
            options[key] = _numbers(value if isinstance(value, list) else [value],
                                    f"[sensors] {key}")
    if "frame_rate" in t:
        options["frame_rate"] = require_number(t["frame_rate"], "[sensors] frame_rate",
                                               positive=True)
    if "delay" in t:
        options["delay"] = _integer(t["delay"], "[sensors] delay", 0)
    if "observer" in t:
        options["observer"] = str(t["observer"])
    try:
        sensors = Sensors(**options)
        if outputs is not None:  # a stepped plant's outputs are checked when it is built
            sensors.check(outputs, duration)
        elif not sensors.discrete:
            raise ValueError("a [plant] runs by frames: observer = 'discrete'")
    except ValueError as exc:
        raise ConfigError(f"[sensors] {exc}") from None
    return {"sensor_options": tuple(sorted(options.items()))}


def _trajectory_table(t: dict, source: str) -> dict:
    check_keys(t, f"{source} [trajectory]", {"points"},
               {"mach_offset", "altitude_offset", "scheduled"})
    from ..models.trajectory import Trajectory

    points = t["points"]
    if not isinstance(points, list) or not points or not all(isinstance(p, list)
                                                              for p in points):
        raise ConfigError("[trajectory] points: expected a list of [time s, Mach, altitude m] "
                          "rows, e.g. [[0, 14, 33528], [20, 16, 33528]]")
    try:
        trajectory = Trajectory.from_rows(points)
    except ValueError as exc:
        raise ConfigError(f"[trajectory] points: {exc}") from None
    kw: dict = {"trajectory_points": tuple(zip(trajectory.time, trajectory.mach,
                                               trajectory.altitude, strict=True))}
    for key in ("mach_offset", "altitude_offset"):
        if key in t:
            kw[key] = _range(t[key], f"[trajectory] {key}")
    _flag(t, "scheduled", "[trajectory]",
          "trim, LQR and observers scheduled over the envelope grid", kw, "the design point's")
    return kw


def _plant_table(t: dict, source: str, data: dict) -> dict:
    check_keys(t, f"{source} [plant]", {"spec"}, {"controller", "turbulence"})
    spec = str(t["spec"])
    if spec == "hsv" or not (spec.startswith("jsbsim:") or ".py:" in spec):
        raise ConfigError(f"[plant] spec: expected jsbsim:AIRCRAFT or path/to/file.py:NAME "
                          f"(leave the table out for the HSV), got {spec!r}")
    kw: dict = {"plant": spec}
    if "controller" in t:
        if t["controller"] not in ("lqr", "fcs"):
            raise ConfigError(f"[plant] controller: expected lqr or fcs, got {t['controller']!r}")
        kw["controller"] = t["controller"]
    if "turbulence" in t:
        kw["turbulence"] = _integer(t["turbulence"], "[plant] turbulence", 0)
    for table in ("model", "trajectory"):
        if table in data:
            raise ConfigError(f"[{table}] is the HSV's: a [plant] flies its own condition")
    dispersion = data.get("dispersion", {})
    for key in ("eta_amplitude", "mass_scale"):
        if key in dispersion:
            raise ConfigError(f"[dispersion] {key} is the HSV's: a [plant] has its own "
                              f"disturbances (JSBSim: [plant] turbulence)")
    kw["eta_amplitude"] = (0.0, 0.0)
    if "initial_state_std" not in dispersion:
        if not spec.startswith("jsbsim:"):
            raise ConfigError("[dispersion] initial_state_std: give one number per state of "
                              "the plant")
        from ..models.jsbsim_plant import JSBSimPlant

        kw["initial_state_std"] = tuple(JSBSimPlant.spread)
    if data["campaign"].get("ftc"):
        raise ConfigError("[campaign] ftc = true is the HSV's; leave it out with a [plant]")
    return kw


def campaign_from_dict(data: dict, source: str = "<dict>") -> CampaignConfig:
    """Validate a parsed campaign file, table by table."""
    check_keys(data, source, {"campaign", "faults"},
               {"model", "detector", "dispersion", "sensors", "trajectory", "plant"})
    for name, table in data.items():
        if not isinstance(table, dict):
            raise ConfigError(f"{source} [{name}] must be a table of keys, got "
                              f"{type(table).__name__} {table!r}")
    kw = _campaign_table(data["campaign"], source)
    kw.update(_model_table(data.get("model", {}), source))
    kw.update(_detector_table(data.get("detector", {}), source))
    kw.update(_faults_table(data["faults"], source, kw.get("duration", 20.0)))
    if kw.get("fault_duration", 5.0) < kw.get("dt", 0.01):
        raise ConfigError(f"[faults] fault_duration ({kw['fault_duration']:g} s) must be at "
                          f"least [campaign] dt ({kw.get('dt', 0.01):g} s): a shorter fault "
                          f"ends within one step and every run would fail")
    stepped = "plant" in data
    kw.update(_dispersion_table(data.get("dispersion", {}), source, sized=not stepped))
    if stepped:
        kw.update(_plant_table(data["plant"], source, data))
    if "sensors" in data:
        kw.update(_sensors_table(data["sensors"], source, kw.get("duration", 20.0),
                                 outputs=None if stepped else 4))
    elif stepped:  # a stepped plant runs by frames
        kw["sensor_options"] = (("frame_rate", 100.0),)
    if stepped and kw.get("known_nonlinearity"):
        raise ConfigError("[detector] known_nonlinearity = true needs the plant's own "
                          "model in the observers; a stepped plant has only its "
                          "linearisation: leave it out")
    if "trajectory" in data:
        kw.update(_trajectory_table(data["trajectory"], source))
        if kw.get("ftc"):
            raise ConfigError("[campaign] ftc = true reconfigures the loop at its design "
                              "point: leave out the [trajectory] table or ftc")
        options = kw.get("sensor_options")
        if kw.get("scheduled") and kw.get("known_nonlinearity"):
            raise ConfigError("[detector] known_nonlinearity = true takes the plant's "
                              "nonlinearity about one trim point, which a scheduled flight "
                              "computer moves: leave it out or scheduled")
        if kw.get("scheduled") and (not options or not Sensors(**dict(options)).discrete):
            raise ConfigError("[trajectory] scheduled = true runs the flight computer by "
                              "frames: add a [sensors] table with a frame_rate (e.g. "
                              "frame_rate = 100; noise_std may be left out for ideal sensors)")
    return CampaignConfig(**kw, source=source)


def load_campaign(name_or_path: str | Path) -> CampaignConfig:
    """A shipped example (``paper``, ``benchmark``) or a TOML file."""
    data, origin = read_toml(name_or_path, "campaigns")
    return campaign_from_dict(data, origin)

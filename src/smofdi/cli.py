"""Command line: ``smofdi trim | linearize | ...``.

Every command prints readable tables, or one JSON object with ``--json``. Bad input exits
with status 2 and a one-line reason on stderr.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from collections.abc import Callable, Sequence

import numpy as np

from .datafiles import json_text, output_file, output_folder, shipped_names
from .errors import SmofdiError

__all__ = ["main", "build_parser"]

COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {}


def command(name: str):
    def register(function):
        COMMANDS[name] = function
        return function

    return register


#: the one default seed of every command that draws random numbers
DEFAULT_SEED = 2022


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _positive_float(text: str) -> float:
    value = _finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def _integer(minimum: int):
    """An argparse type: an integer of at least ``minimum``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {value}")
        return value

    parse.__name__ = f"integer >= {minimum}"
    return parse


def _seed(text: str) -> int:
    return _integer(0)(text)


def _add_model_options(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("model")
    group.add_argument("--mach", type=_finite_float, help="cruise Mach number (default: vehicle file)")
    group.add_argument("--altitude", type=_finite_float, help="cruise altitude in m")
    group.add_argument("--aero", default="winged-cone",
                       help="coefficient set: winged-cone, paper-lsq or a TOML path")
    group.add_argument("--vehicle", default="winged-cone", help="vehicle: winged-cone or a TOML path")
    group.add_argument("--atmosphere", choices=("ussa76", "exponential"))
    group.add_argument("--euler-terms", choices=("paper", "standard"), default="paper",
                       help="gyroscopic terms of eq. (1): as printed (paper) or textbook signs")
    group.add_argument("--plant", default="hsv", metavar="SPEC",
                       help="the vehicle: hsv (the paper's, default; the options above), "
                            "jsbsim:AIRCRAFT (a JSBSim aircraft: f16, 737, x15 or an aircraft "
                            "file; needs pip install -e '.[jsbsim]') or path/to/file.py:NAME "
                            "(your own, see docs/plants.md)")


def _stepped_plant(args: argparse.Namespace):
    """The ``--plant`` of trim and linearize other than the HSV, or ``None``."""
    if args.plant == "hsv":
        return None
    from .models.plant import load_plant

    return load_plant(args.plant)


def model_from_args(args: argparse.Namespace):
    from .models import HSVModel

    return HSVModel.build(args.vehicle, args.aero, mach=args.mach, altitude=args.altitude,
                          atmosphere=args.atmosphere, euler_terms=args.euler_terms)


def _table(title: str, rows: Sequence[Sequence[str]]) -> str:
    widths = [max(len(str(r[i])) for r in rows) for i in range(len(rows[0]))]
    lines = [title]
    for row in rows:
        lines.append("  ".join(str(c).rjust(w) for c, w in zip(row, widths, strict=True)))
    return "\n".join(lines)


def _matrix(title: str, M: np.ndarray) -> str:
    """A matrix as aligned columns, entries below :data:`MATRIX_TOLERANCE` of its largest
    shown as 0 (every command that prints matrices says so once)."""
    from .reporting.html import zeroed

    M = np.atleast_2d(M)
    if M.size == 0:  # e.g. L0 of a fully measured system (n - p = 0 rows)
        return f"{title} [] ({M.shape[0]} x {M.shape[1]})"
    return _table(title, [[f"{v: .5g}" for v in row] for row in zeroed(M)])


def _zero_note() -> str:
    from .reporting.html import MATRIX_TOLERANCE

    return f"(matrix entries below {MATRIX_TOLERANCE:g} of the matrix's largest are shown as 0)"


def _emit(args: argparse.Namespace, payload: dict, text: str) -> None:
    if args.json:
        print(json_text(payload, indent=None))
    else:
        print(text)


@command("trim")
def _trim(args: argparse.Namespace) -> int:
    from .models import INPUT_NAMES, STATE_NAMES

    plant = _stepped_plant(args)
    if plant is not None:
        point = plant.trim()
        rows = [["variable", "value"]]
        rows += [[n, f"{v:.6g}"] for n, v in zip(plant.state_names, point.x, strict=True)]
        rows += [[n, f"{v:.6g}"] for n, v in zip(plant.input_names, point.u, strict=True)]
        _emit(args, {"plant": plant.name, "state_names": list(plant.state_names),
                     "input_names": list(plant.input_names), "x": point.x.tolist(),
                     "u": point.u.tolist(), "residual": point.residual, **point.condition},
              _table(f"trim of {plant.name}", rows) + f"\nresidual {point.residual:.3g}")
        return 0
    model = model_from_args(args)
    point = model.trim()
    rows = [["variable", "value [rad]", "value [deg]"]]
    rows += [[n, f"{v:.6g}", f"{math.degrees(v):.6g}"] for n, v in zip(STATE_NAMES, point.x,
                                                                        strict=True)]
    rows += [[n, f"{v:.6g}", f"{math.degrees(v):.6g}"] for n, v in zip(INPUT_NAMES, point.u,
                                                                        strict=True)]
    text = _table(f"trim of {model.aero.name!r} at Mach {point.mach:g}, {point.altitude:.0f} m",
                  rows) + f"\nscaled residual {point.residual:.3g}"
    _emit(args, point.to_dict(), text)
    return 0


@command("linearize")
def _linearize(args: argparse.Namespace) -> int:
    plant = _stepped_plant(args)
    if plant is not None:
        linear = plant.linearize(plant.trim())
    else:
        model = model_from_args(args)
        linear = model.linearize(model.trim())
    text = "\n\n".join([*(_matrix(f"{k} =", getattr(linear, k)) for k in "ABCD"),
                         _zero_note()])
    _emit(args, linear.to_dict(), text)
    return 0


def _vector(size: int | None):
    """Comma-separated finite numbers: ``size`` of them, or any count (``None``; the plant
    checks it)."""
    count = "" if size is None else f"{size} "

    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(v) for v in text.replace(" ", "").split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {count}comma-separated numbers, got "
                                             f"{text!r}") from None
        if (size is not None and len(values) != size) or \
                not all(math.isfinite(v) for v in values):
            raise argparse.ArgumentTypeError(f"expected {count}finite comma-separated numbers, "
                                             f"got {text!r}")
        return values

    return parse


def _trajectory(text: str):
    from .models.trajectory import parse_trajectory

    try:
        return parse_trajectory(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _fault(text: str):
    """A fault spec, checked; an actuator given by name is resolved against the plant's
    inputs later (:func:`_scenario_from_args`), so the spec stays text."""
    from .faults import parse_fault

    parts = text.split(":")
    named = len(parts) > 1 and not parts[1].strip().lstrip("+-").isdigit()
    checked = ":".join([parts[0], "1", *parts[2:]]) if named else text
    try:
        fault = parse_fault(checked)
    except ValueError as exc:  # the message quotes the spec as given
        raise argparse.ArgumentTypeError(str(exc).replace(repr(checked), repr(text))) from None
    return text if named else fault


SIMULATE_HELP = """\
Fault SPEC: KIND:ACTUATOR:VALUE:START:END with actuators 1-4 as in the paper (right/left
body flap, right/left rudder); END may be inf. VALUE is the stuck deviation from the trim
deflection in rad (stuck, unless --absolute-stuck), the remaining effectiveness lambda
(ploe: 0.2 is an 80 %% loss), the offset in rad (bias), the rate in rad/s (drift), +1/-1
(hardover) or the amplitude in rad (oscillatory, 1 Hz; a sixth field sets the frequency).

Example:
  smofdi simulate --fault stuck:3:0.006:5:10 --fault ploe:2:0.2:5:10 --plot run.png"""

#: the runnable example that ends each command's --help (checked by the tests)
EXAMPLES = {
    "trim": "smofdi trim --mach 15 --altitude 33528",
    "linearize": "smofdi linearize --json",
    "paper": "smofdi paper --out smofdi-paper",
    "campaign": "smofdi campaign --example paper --runs 200 --out paper-campaign",
    "compare": "smofdi compare --example paper --runs 100 --out paper-compare",
    "envelope": "smofdi envelope --mach 14:16:1 --altitude 32000:35000:1500 --runs 1 "
                "--out envelope-small",
    "aircraft": "smofdi aircraft --aircraft f16 --fault-free-runs 5 --calibration-runs 5 "
                "--out aircraft-f16",
    "design": "smofdi design",
    "report": "smofdi report paper-campaign --out paper-report",
}


def _example(name: str) -> str:
    return f"Example:\n  {EXAMPLES[name]}"


def _parser(sub, name: str, **kwargs) -> argparse.ArgumentParser:
    """A sub-command whose --help ends with its runnable example."""
    epilog = kwargs.pop("epilog", None) or _example(name)
    return sub.add_parser(name, epilog=epilog,
                          formatter_class=argparse.RawDescriptionHelpFormatter, **kwargs)


def _add_out_options(parser: argparse.ArgumentParser, kind: str) -> None:
    """``--out`` (required) and ``--force`` of a command that writes a folder of ``kind``."""
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--force", action="store_true",
                        help=f"write into a non-empty folder that holds no {kind} output")


def _add_output_options(parser: argparse.ArgumentParser, quiet: bool = False) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    if quiet:
        parser.add_argument("--quiet", action="store_true", help="no progress bar")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="smofdi",
        description="Sliding mode observer fault detection for a hypersonic vehicle.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    trim_parser = _parser(sub, "trim", help="equilibrium of the nonlinear model")
    _add_model_options(trim_parser)
    _add_output_options(trim_parser)
    lin_parser = _parser(sub, "linearize", help="A, B, C, D at the trim point (eq. 4)")
    _add_model_options(lin_parser)
    _add_output_options(lin_parser)
    sim_parser = _parser(sub, "simulate", help="closed-loop run with faults",
                         description="Simulate the nonlinear HSV with LQR and faults.",
                         epilog=SIMULATE_HELP)
    _add_model_options(sim_parser)
    _add_simulation_options(sim_parser)
    _add_output_options(sim_parser)
    sim_parser.add_argument("--plot", metavar="FILE", help="write a PNG of states and inputs")
    paper_parser = _parser(
        sub, "paper", help="reproduce the paper's Section 4 into a folder",
        description="Run the study on the own nonlinear model and the printed linear model; "
                    "write figures, report.md, report.html, audit.json, results.json.")
    paper_parser.add_argument("--out", default="smofdi-paper", help="folder (./smofdi-paper)")
    paper_parser.add_argument("--force", action="store_true",
                              help="write into a non-empty folder that holds no paper output")
    paper_parser.add_argument("--duration", type=_positive_float, default=20.0,
                              help="seconds per run, more than 10 (20)")
    paper_parser.add_argument("--calibration-runs", type=_integer(2), default=40,
                              help="fault-free runs per threshold calibration (40)")
    paper_parser.add_argument("--seed", type=_seed, default=DEFAULT_SEED,
                              help=f"seed of the calibration draws ({DEFAULT_SEED})")
    _add_output_options(paper_parser, quiet=True)
    campaign_parser = _parser(
        sub, "campaign", help="Monte Carlo fault campaign (local threads or a Dask cluster)",
        description="Run a campaign file; results go to OUT/chunks/*.parquet as they finish, "
                    "then OUT/summary.json and OUT/report.html.")
    _add_campaign_source(campaign_parser)
    campaign_parser.add_argument("--scheduler", help="address of a dask.distributed scheduler "
                                                     "(instead of local --workers)")
    campaign_parser.add_argument("--resume", action="store_true",
                                 help="continue an interrupted campaign in OUT")
    _add_output_options(campaign_parser, quiet=True)
    compare_parser = _parser(
        sub, "compare", help="the SMO against Luenberger, Kalman and unknown-input observers",
        description="Fly a campaign's draws with every observer in the loop and compare "
                    "detection probability, false alarms, delay, isolation and estimation.")
    _add_campaign_source(compare_parser)
    _add_output_options(compare_parser, quiet=True)
    envelope_parser = _parser(
        sub, "envelope", help="the single-point and the scheduled scheme across Mach x altitude",
        description="Fly fault-free and stuck-fault runs at every point of a Mach x altitude "
                    "map and along three trajectories, with the scheme designed at the design "
                    "point and with the scheduled (TS-fuzzy) one; write heatmaps (PNG), "
                    "envelope.json and envelope.html into OUT.")
    _add_out_options(envelope_parser, "envelope")
    envelope_parser.add_argument("--mach", type=_span, default=(10.0, 18.0, 0.5),
                                 metavar="FIRST:LAST:STEP", help="the map's Mach numbers "
                                 "(10:18:0.5)")
    envelope_parser.add_argument("--altitude", type=_span, default=(28000.0, 38000.0, 1250.0),
                                 metavar="FIRST:LAST:STEP", help="the map's altitudes in m "
                                 "(28000:38000:1250)")
    envelope_parser.add_argument("--runs", type=_integer(1), default=4,
                                 help="fault-free runs per point and scheme (4), besides one "
                                      "stuck fault per actuator")
    envelope_parser.add_argument("--calibration-runs", type=_integer(2), default=40,
                                 help="fault-free flights that calibrate each scheme (40)")
    envelope_parser.add_argument("--noise", type=_vector(4), default=None,
                                 metavar="S1,S2,S3,S4", help="sensor noise std per output "
                                 "(rad/s, rad/s, rad/s, rad; default none)")
    envelope_parser.add_argument("--frame-rate", type=_positive_float, default=100.0,
                                 metavar="HZ", help="the flight computer's frame rate (100)")
    envelope_parser.add_argument("--seed", type=_seed, default=DEFAULT_SEED,
                                 help=f"seed of every draw ({DEFAULT_SEED})")
    _add_output_options(envelope_parser, quiet=True)
    aircraft_parser = _parser(
        sub, "aircraft", help="fault detection on JSBSim aircraft: the shipped cases",
        description="Trim, linearise and fly JSBSim's F-16, 737 and X-15 (pip install -e "
                    "'.[jsbsim]'): false alarms on fault-free flights, stuck, bias and PLOE "
                    "faults on each surface; writes aircraft.json, aircraft.md and figures "
                    "into OUT.")
    _add_out_options(aircraft_parser, "aircraft")
    shipped = shipped_names("aircraft")
    aircraft_parser.add_argument("--aircraft", nargs="+", default=shipped, choices=shipped,
                                 help=f"which aircraft ({', '.join(shipped)}; all)")
    aircraft_parser.add_argument("--turbulence", type=_integer(0), default=0,
                                 help="JSBSim's Milspec severity (0 none, 3 light)")
    aircraft_parser.add_argument("--fault-free-runs", type=_integer(1), default=50,
                                 help="fault-free flights that count false alarms (50)")
    aircraft_parser.add_argument("--calibration-runs", type=_integer(2), default=20,
                                 help="fault-free flights that calibrate the threshold (20)")
    aircraft_parser.add_argument("--seed", type=_seed, default=DEFAULT_SEED)
    _add_output_options(aircraft_parser)
    design_parser = _parser(
        sub, "design", help="sliding mode observer design (Section 3)",
        description="Design the sliding mode observer: conditions, T1, LMIs (13)-(14), gains.")
    design_parser.add_argument("--system", default="hsv",
                               help="hsv (the nonlinear model's linearisation), paper-linear (the "
                                    "printed Section 4 model), l1011-lateral (the L-1011's "
                                    "lateral dynamics) or a TOML file with A, B, C[, D]")
    design_parser.add_argument("--unknown-input", default=None,
                               help="one observer with these unknown inputs: actuators (the "
                                    "paper's all-actuator choice) | actuators:1,2 | "
                                    "uncertainty | a '+' combination; default: the scheme's own "
                                    "detector and isolation bank")
    design_parser.add_argument("--sigma", type=_positive_float, default=None,
                               help="boundary layer of eq. (11) (default: 0.001 for one "
                                    "observer, rho / 500 for the scheme's)")
    design_parser.add_argument("--layer-gain", type=_positive_float, default=None,
                               help="[1/s] the boundary layer as sigma = rho / LAYER_GAIN "
                                    "instead of --sigma (the scheme's default: 500)")
    design_parser.add_argument("--rho", type=_positive_float,
                               help="switching gain of one observer (default eq. 24)")
    report_parser = _parser(
        sub, "report", help="a campaign's report again, or two campaigns side by side",
        description="Read the --out folder(s) of smofdi campaign: with one, write its "
                    "report.html (and summary.json) into OUT again; with two, write one "
                    "page that sets them side by side (difference table, overlaid "
                    "detection curves).")
    report_parser.add_argument("campaigns", nargs="+", metavar="FOLDER",
                               help="one or two smofdi campaign --out folders")
    report_parser.add_argument("--label", nargs="+", metavar="NAME",
                               help="a name per campaign (default: each campaign's name)")
    _add_out_options(report_parser, "report")
    _add_output_options(report_parser)
    design_parser.add_argument("--solver", choices=("CLARABEL", "SCS"))
    _add_output_options(design_parser)
    return parser


def _design_system(spec: str):
    """(A, B, C, D, name) of ``--system``: ``hsv``, a shipped system (``paper-linear``,
    ``l1011-lateral``) or a TOML path."""
    if spec == "hsv":
        from .models import HSVModel

        linear = HSVModel.default().linearize()
        return linear.A, linear.B, linear.C, linear.D, "hsv"
    from .models.linear_system import load_linear_system

    system = load_linear_system(spec)
    return system.A, system.B, system.C, system.D, system.name


@command("paper")
def _paper(args: argparse.Namespace) -> int:
    from .paper.report import reproduce

    if args.duration <= 10.0:
        raise ValueError("--duration must exceed 10 s: the faults act over 5-10 s")
    from .simulation import Scenario

    Scenario(duration=args.duration, dt=0.01)  # the study's runs: checked before any work
    output_folder(args.out, "paper", args.force)
    written = reproduce(args.out, duration=args.duration, calibration_runs=args.calibration_runs,
                        seed=args.seed, quiet=args.quiet)
    figures = sum(len(v) for v in written["figures"].values())
    _emit(args, written, f"wrote {written['report']} (and report.html, audit.json, "
                         f"results.json, {figures} figures) in {written['folder']}")
    return 0


def _add_campaign_source(parser: argparse.ArgumentParser) -> None:
    """FILE | --example NAME, --out, --runs, --workers: shared by campaign and compare."""
    parser.add_argument("file", nargs="?", help="campaign TOML file")
    parser.add_argument("--example", help="a shipped campaign instead of FILE: paper, "
                        "realistic, benchmark, sizes, sizes_ploe, two_faults, trajectory, "
                        "ftc, f16 (JSBSim's F-16; campaign only)")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--force", action="store_true",
                        help="write into a non-empty folder that holds no output of this "
                             "command")
    parser.add_argument("--runs", type=_integer(1), help="cap the number of runs")
    parser.add_argument("--workers", type=_integer(1),
                        help="local worker threads (default: all cores)")


def _campaign_config(args: argparse.Namespace):
    """The campaign of ``FILE`` or ``--example``, after checking the shared options."""
    from .campaigns import load_campaign

    if bool(args.file) == bool(args.example):
        raise ValueError("give a campaign FILE or --example NAME (one of them)")
    return load_campaign(args.file or args.example)


@command("campaign")
def _campaign(args: argparse.Namespace) -> int:
    from .campaigns import run_campaign, write_summary

    config = _campaign_config(args)
    if args.scheduler and args.workers:
        raise ValueError("give --workers (local) or --scheduler (Dask), not both")
    output_folder(args.out, "campaign", args.force)
    try:
        frame = run_campaign(config, args.out, workers=args.workers, scheduler=args.scheduler,
                             resume=args.resume, runs=args.runs, progress=not args.quiet)
    except KeyboardInterrupt:
        print(f"interrupted: finished chunks are stored in {args.out}; rerun with --resume",
              file=sys.stderr)
        return 130
    recomputed = frame.attrs.get("recomputed") or {}
    if recomputed:  # what the resume found and did
        print("resume: recomputed " + "; ".join(f"chunk {k} ({why})" for k, why in
                                                 sorted(recomputed.items())), file=sys.stderr)
    summary = write_summary(frame, args.out, config)
    head = {k: summary[k] for k in ("runs", "completed", "diverged", "failed",
                                    "false_alarm_rate", "detection_probability",
                                    "isolation_accuracy")}
    rows = [["figure", "value"]] + [[k, "-" if v is None else f"{v:.4g}"] for k, v in head.items()]
    _emit(args, head, _table(f"campaign {config.name!r} in {args.out}", rows))
    return 0


@command("compare")
def _compare(args: argparse.Namespace) -> int:
    from .campaigns.compare import compare, comparison_table

    config = _campaign_config(args)
    output_folder(args.out, "compare", args.force)
    frame = compare(config, args.out, runs=args.runs, workers=args.workers,
                    progress=not args.quiet)
    table = comparison_table(frame)
    payload = {"runs": int(frame.run.nunique()), "observers": json.loads(
        table.to_json(orient="records"))}
    _emit(args, payload, table.to_string(index=False, na_rep="–",
                                         float_format=lambda v: f"{v:.3g}")
          + f"\n– : not given by that detector; the page is {args.out}/report.html")
    return 0


def _span(text: str) -> tuple[float, float, float]:
    try:
        first, last, step = (float(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: write FIRST:LAST:STEP, e.g. 10:18:0.5") \
            from None
    if not (math.isfinite(first) and math.isfinite(last) and math.isfinite(step) and step > 0
            and last >= first):
        raise argparse.ArgumentTypeError(f"{text!r}: needs LAST >= FIRST and STEP > 0")
    points = math.floor((last - first) / step) + 1
    if points > MAX_SPAN_POINTS:
        raise argparse.ArgumentTypeError(f"{text!r} makes {points:.3g} points, more than "
                                         f"{MAX_SPAN_POINTS}: widen STEP or narrow the span")
    return first, last, step


#: the most points one axis of the envelope map may have
MAX_SPAN_POINTS = 200


@command("envelope")
def _envelope(args: argparse.Namespace) -> int:
    from .envelope import EnvelopeSettings, envelope_map
    from .simulation import Sensors

    def values(span):
        first, last, step = span
        count = int(math.floor((last - first) / step + 1e-9)) + 1
        return tuple(first + step * i for i in range(count))

    settings = EnvelopeSettings(
        mach=values(args.mach), altitude=values(args.altitude), runs=args.runs,
        calibration_runs=args.calibration_runs, seed=args.seed,
        sensors=Sensors(noise_std=args.noise, frame_rate=args.frame_rate))
    say = (lambda text: None) if args.quiet else (lambda text: print(text, file=sys.stderr))
    output_folder(args.out, "envelope", args.force)
    report = envelope_map(args.out, settings, progress=say)
    rows = [["scheme", "points", "with false alarms", "worst delay [s]", "lowest isolation"]]
    for name, summary in report["summary"].items():
        delay = summary["worst_detection_delay"]
        rows.append([name, str(summary["points_flown"]),
                     str(summary["points_with_false_alarms"]),
                     "-" if delay is None else f"{delay:.3g}",
                     f"{summary['lowest_isolation_rate']:.3g}"])
    _emit(args, {"out": str(args.out), "summary": report["summary"],
                 "thresholds": report["thresholds"], "elapsed_s": report["elapsed_s"]},
          _table("envelope map", rows) + f"\nwritten to {args.out}")
    return 0


@command("aircraft")
def _aircraft(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .aircraft import CaseSettings, write_aircraft

    folder = output_folder(args.out, "aircraft", args.force)
    settings = CaseSettings(calibration_runs=args.calibration_runs,
                            fault_free_runs=args.fault_free_runs, turbulence=args.turbulence,
                            seed=args.seed)
    reports = write_aircraft(Path(folder), tuple(dict.fromkeys(args.aircraft)), settings)
    rows = [["aircraft", "false alarms", "detected", "isolated", "s"]]
    for r in reports:
        rows.append([r["aircraft"], f"{r['false_alarms']}/{r['fault_free_runs']}",
                     f"{sum(c['detected'] for c in r['cases'])}/{len(r['cases'])}",
                     f"{sum(c['correct'] for c in r['cases'])}/{len(r['cases'])}",
                     f"{r['seconds']:.0f}"])
    _emit(args, {"out": str(folder), "aircraft": reports},
          _table("JSBSim aircraft", rows) + f"\nwritten to {folder}")
    return 0


def _design_line(design) -> str:
    return (f"{design.name}: unknown input {design.unknown_input.describe()}; rho = "
            f"{design.rho:.4g}, sigma = {design.sigma:.3g}, LMI margin "
            f"{design.lmi.margin:.2e} ({design.lmi.solver}); sliding poles "
            + np.array2string(design.sliding_poles, precision=3))


def _design_scheme(args: argparse.Namespace, A, B, C, D, name: str) -> int:
    """``smofdi design`` without ``--unknown-input``: the scheme's own detector and bank,
    and why the paper's all-actuator choice is not among them."""
    from types import SimpleNamespace

    from .design.smo import design_smo
    from .detection.scheme import build_scheme

    if args.rho is not None:
        raise ValueError("--rho sets the gain of one observer: give --unknown-input too "
                         "(the scheme sizes each observer's rho by eq. (24))")
    scheme = build_scheme(SimpleNamespace(A=A, B=B, C=C, D=D), sigma=args.sigma,
                          layer_gain=args.layer_gain, solver=args.solver)
    chosen = scheme.detector.unknown_input
    try:
        design_smo(A, B, C, D, unknown_input="actuators", solver=args.solver)
        why = ("the detector is the paper's all-actuator choice (--unknown-input actuators)"
               if not chosen.uncertainty and len(chosen.actuators) == B.shape[1] else
               "the paper's all-actuator choice (--unknown-input actuators) is feasible on "
               "this system too; the scheme keeps the uncertainty among the detector's "
               "unknown inputs instead")
    except ValueError as exc:
        why = ("the paper's all-actuator choice (--unknown-input actuators) fails here: "
               + " ".join(str(exc).split()).rstrip("."))
    detector = scheme.detector
    payload = {"system": name, "detector": detector.to_dict(),
               "bank": {str(i): d.to_dict() for i, d in sorted(scheme.bank.items())},
               "unavailable": {str(k): v for k, v in scheme.unavailable.items()},
               "note": why}
    text = "\n\n".join([
        f"FDI scheme for {name!r}: a detector and one isolation observer per actuator",
        "detector " + _design_line(detector),
        _matrix("detector L =", detector.L), _matrix("detector G =", detector.G),
        "isolation bank:\n" + "\n".join("  observer " + _design_line(d)
                                         for _, d in sorted(scheme.bank.items())),
        f"note: {why}.",
        "One observer with its matrices: smofdi design --unknown-input actuators:1,2",
        _zero_note()])
    _emit(args, payload, text)
    return 0


@command("report")
def _report(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .campaigns.report import describe, write_comparison
    from .campaigns.store import CampaignStore
    from .campaigns.summary import write_summary

    if len(args.campaigns) > 2:
        raise ValueError(f"give one or two campaign folders, got {len(args.campaigns)}")
    labels = args.label or []
    if labels and len(labels) != len(args.campaigns):
        raise ValueError(f"--label needs one name per campaign ({len(args.campaigns)}), got "
                         f"{len(labels)}")
    loaded = [CampaignStore(folder).load() for folder in args.campaigns]
    folder = output_folder(args.out, "report", args.force)
    if len(loaded) == 1:
        config, threshold, frame = loaded[0]
        summary = write_summary(frame, folder, config, threshold)
        _emit(args, {"out": str(folder), "runs": int(len(frame)),
                     "detection_probability": summary["detection_probability"]},
              f"wrote {folder}/report.html ({len(frame)} runs of {config.name!r})")
        return 0
    names = labels or [c.name for c, _, _ in loaded]
    if len(set(names)) < len(names):
        names = [f"{n} ({Path(f).name})" for n, f in zip(names, args.campaigns, strict=True)]
    lead = []
    for label, (config, threshold, frame) in zip(names, loaded, strict=True):
        lead.append(f"{label}: " + " ".join(describe(config, len(frame), threshold)))
    arms = {label: frame for label, (_, _, frame) in zip(names, loaded, strict=True)}
    path = write_comparison(arms, folder, f"{names[0]} and {names[1]} side by side", lead,
                            seed=loaded[0][0].seed)
    _emit(args, {"out": str(folder), "report": str(path), "labels": names},
          f"wrote {path}")
    return 0


@command("design")
def _design(args: argparse.Namespace) -> int:
    from .design.smo import design_smo

    A, B, C, D, name = _design_system(args.system)
    if args.sigma is not None and args.layer_gain is not None:
        raise ValueError("give the boundary layer as --sigma or as --layer-gain, not both")
    if args.unknown_input is None:
        return _design_scheme(args, A, B, C, D, name)
    design = design_smo(A, B, C, D, unknown_input=args.unknown_input,
                        sigma=0.001 if args.sigma is None else args.sigma,
                        layer_gain=args.layer_gain, rho=args.rho, solver=args.solver)
    payload = {"system": name, **design.to_dict()}
    text = "\n\n".join([
        f"sliding mode observer for {name!r}, unknown input: {design.unknown_input.describe()}",
        _matrix("T1 =", design.canonical.T1), _matrix("L0 =", design.lmi.L0),
        _matrix("L =", design.L), _matrix("G =", design.G),
        f"rho = {design.rho:.4g}, sigma = {design.sigma:.4g}, gamma = {design.lmi.gamma:.4g}, "
        f"LMI margin = {design.lmi.margin:.3g} ({design.lmi.solver})",
        "sliding poles: " + np.array2string(design.sliding_poles, precision=4),
        "error poles: " + np.array2string(design.error_poles, precision=4),
        "invariant zeros: " + np.array2string(design.invariant_zeros, precision=4),
        f"largest chattering-free RK4 step: {design.max_step():.3g} s",
        _zero_note(),
    ])
    _emit(args, payload, text)
    return 0


def _add_simulation_options(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("simulation")
    group.add_argument("--duration", type=_positive_float, default=20.0, help="seconds (20)")
    group.add_argument("--dt", type=_positive_float, default=0.005,
                       help="largest step, s (0.005)")
    group.add_argument("--method", choices=("rk4", "dop853"), default="rk4",
                       help="integrator: classical RK4 (default) or DOP853, order 8 with dense "
                            "output (the observers' step rule still bounds the step)")
    group.add_argument("--output-dt", type=_positive_float, default=None, metavar="S",
                       help="with --method dop853: record every S seconds by dense output")
    group.add_argument("--first-step", type=_positive_float, default=None, metavar="S",
                       help="graded steps: S seconds after each fault and manoeuvre time, "
                            "growing by 1.2 per step up to --dt (default: uniform steps)")
    group.add_argument("--fault", type=_fault, action="append", default=[], metavar="SPEC",
                       help="a fault, KIND:ACTUATOR:VALUE:START:END (repeatable)")
    group.add_argument("--absolute-stuck", action="store_true",
                       help="stuck VALUEs are absolute surface positions, not deviations")
    group.add_argument("--x0", type=_vector(None), default=None,
                       help="initial deviation from trim: wx,wy,wz,alpha,beta,gamma_v (rad); "
                            "for another --plant one number per state (zero unless given)")
    group.add_argument("--no-uncertainty", action="store_true",
                       help="drop the paper's eta = 0.01 sin t")
    group.add_argument("--maneuver", default="none", choices=("none", "doublet", "sines"),
                       help="attitude commands tracked by the LQR loop (excitation for PLOE)")
    group.add_argument("--trajectory", type=_trajectory, default=None, metavar="T:MACH:ALT,...",
                       help="fly Mach(t) and altitude(t) through these breakpoints (time s, "
                            "Mach, altitude m; linear between, held after the last); the "
                            "threshold is calibrated on the same trajectory")
    group.add_argument("--scheduled", action="store_true",
                       help="schedule trim, LQR and the observer bank over the envelope "
                            "grid (a TS-fuzzy SMO bank run by frames; 100 Hz noise-free "
                            "sampled sensors unless --frame-rate/--noise say otherwise)")
    group.add_argument("--ftc", action="store_true",
                       help="fault-tolerant control: after an isolated fault, re-allocate the "
                            "LQR's moments over the surfaces left (the JSON gains 'ftc'; "
                            "--plot then shows the run with and without it)")
    group.add_argument("--controller", choices=("lqr", "fcs"), default="lqr",
                       help="another --plant: smofdi's LQR on its linearisation (default) or "
                            "the aircraft's own flight control system")
    group.add_argument("--turbulence", type=_integer(0), default=0, metavar="SEVERITY",
                       help="JSBSim's Milspec turbulence severity (0 none, 3 light, 4 moderate, "
                            "6 severe)")
    group.add_argument("--calibration-runs", type=_integer(1), default=40,
                       help="fault-free runs that calibrate the detection threshold (40)")
    group.add_argument("--multiple-faults", action="store_true",
                       help="add one observer per pair of actuators to the bank, to isolate "
                            "a second fault on another actuator after the first")
    group.add_argument("--known-nonlinearity", action=argparse.BooleanOptionalAction,
                       default=None,
                       help="the observers take the plant's nonlinearity in the measured "
                            "states and the healthy surfaces' commands (default: with "
                            "--multiple-faults)")
    group.add_argument("--seed", type=_seed, default=DEFAULT_SEED,
                       help=f"seed of the calibration draws and of the run's sensor noise, "
                            f"from separate streams ({DEFAULT_SEED})")
    sensors = parser.add_argument_group(
        "sensors (any of these samples the outputs at a frame rate; default: the paper's "
        "ideal continuous measurement)")
    sensors.add_argument("--noise", type=_vector(None), default=None, metavar="S1,S2,S3,S4",
                         help="white noise std per sample: wx,wy,wz [rad/s], alpha [rad] "
                              "(another --plant: one per output, or one for all)")
    sensors.add_argument("--frame-rate", type=_positive_float, default=None, metavar="HZ",
                         help="flight computer frame rate, 20-1000 Hz (100)")
    sensors.add_argument("--sensor-bias", type=_vector(None), default=None, metavar="B1,B2,B3,B4",
                         help="constant bias per output")
    sensors.add_argument("--quantization", type=_vector(None), default=None, metavar="Q1,Q2,Q3,Q4",
                         help="quantisation step per output")
    sensors.add_argument("--delay", type=_integer(0), default=None, metavar="FRAMES",
                         help="transport delay in frames (0)")
    sensors.add_argument("--observer", choices=("discrete", "continuous"), default=None,
                         help="observers run by frames (discrete, the default with sensors) "
                              "or in continuous time (the paper's)")


def sensors_from_args(args: argparse.Namespace):
    """The :class:`~smofdi.simulation.Sensors` the options ask for, or ``None``."""
    from .simulation import Sensors

    given = {"noise_std": args.noise, "frame_rate": args.frame_rate, "bias": args.sensor_bias,
             "quantization": args.quantization, "delay": args.delay,
             "observer": args.observer}
    given = {k: v for k, v in given.items() if v is not None}
    return Sensors(**given) if given else None


def _streams(seed: int) -> tuple[np.random.Generator, int]:
    """The calibration draws' generator and the run's noise seed, from separate streams."""
    calibration, run = np.random.SeedSequence(seed).spawn(2)
    return np.random.default_rng(calibration), int(run.generate_state(1)[0])


def _scenario_from_args(args: argparse.Namespace, loop=None):
    """The run's scenario; ``loop`` the closed loop of a stepped plant (``--plant``),
    ``None`` for the HSV."""
    from dataclasses import replace

    from .faults import Stuck, parse_fault
    from .simulation import Scenario, Uncertainty

    plant = loop.model if loop is not None else None
    inputs = plant.input_names if plant is not None else None
    faults = tuple(parse_fault(f, inputs) if isinstance(f, str) else f for f in args.fault)
    n = len(plant.state_names) if plant is not None else 6
    if args.x0 is not None and len(args.x0) != n:
        raise ValueError(f"--x0 needs {n} numbers, one per state "
                         f"({', '.join(plant.state_names) if plant else 'wx,wy,wz,alpha,beta,gamma_v'})"
                         f", got {len(args.x0)}")
    if plant is None:
        for option, value in (("--noise", args.noise), ("--sensor-bias", args.sensor_bias),
                              ("--quantization", args.quantization)):
            if value is not None and len(value) != 4:
                raise ValueError(f"{option} needs 4 numbers (wx,wy,wz [rad/s], alpha [rad]), "
                                 f"got {len(value)}")
    faults = tuple(replace(f, absolute=True) if args.absolute_stuck and isinstance(f, Stuck)
                   else f for f in faults)
    for fault in faults:
        if fault.start >= args.duration:
            raise ValueError(f"fault on actuator {fault.actuator} starts at {fault.start} s, "
                             f"after the end of the run ({args.duration} s)")
    if plant is not None:  # its own disturbances (JSBSim: turbulence)
        uncertainty = Uncertainty.none(loop.linear.D.shape[1])
    else:
        uncertainty = Uncertainty.none() if args.no_uncertainty else Uncertainty()
    sensors = sensors_from_args(args)
    if (args.scheduled or plant is not None) and sensors is None:
        from .simulation import Sensors

        sensors = Sensors(frame_rate=100.0)  # a flight computer that runs by frames
    x0 = args.x0 if args.x0 is not None else (0.0,) * n
    return Scenario(duration=args.duration, dt=args.dt, faults=faults, initial_state=x0,
                    uncertainty=uncertainty, maneuver=args.maneuver, method=args.method,
                    output_dt=args.output_dt, first_step=args.first_step, sensors=sensors,
                    seed=_streams(args.seed)[1], trajectory=args.trajectory)


@command("simulate")
def _simulate(args: argparse.Namespace) -> int:
    from .closed_loop import closed_loop
    from .detection.calibration import calibrated_scheme

    if args.plot:
        output_file(args.plot)
    if args.plant != "hsv":
        return _simulate_plant(args)
    if args.controller != "lqr" or args.turbulence:
        raise ValueError("--controller fcs and --turbulence are options of a JSBSim --plant; "
                         "the HSV flies with smofdi's LQR and the paper's uncertainty")
    scenario = _scenario_from_args(args)
    if args.ftc and (args.scheduled or scenario.trajectory is not None):
        raise ValueError("--ftc reconfigures a loop designed at one flight condition: leave "
                         "out --trajectory and --scheduled (or --ftc)")
    model = model_from_args(args)
    if scenario.trajectory is not None:
        scenario.trajectory.check(model.aero, model.condition.atmosphere)
    loop = scheme = None
    if args.scheduled:
        from .schedule import scheduled_scheme_for

        if not scenario.sensors.discrete:
            raise ValueError("--scheduled runs the observers by frames: leave out "
                             "--observer continuous")

        if args.known_nonlinearity:
            raise ValueError("--known-nonlinearity takes the plant's nonlinearity about one "
                             "trim point, which --scheduled moves: leave one out")
        scheme = scheduled_scheme_for(model, scenario.trajectory, args.duration,
                                      sensors=scenario.sensors,
                                      multiple_faults=args.multiple_faults)
    else:
        loop = closed_loop(model)
    scheme, simulator = calibrated_scheme(loop, runs=args.calibration_runs,
                                          rng=_streams(args.seed)[0],
                                          maneuver=args.maneuver, duration=args.duration,
                                          uncertainty=scenario.uncertainty,
                                          sensors=scenario.sensors,
                                          multiple_faults=args.multiple_faults,
                                          scheme=scheme, trajectory=scenario.trajectory,
                                          known_nonlinearity=args.known_nonlinearity)
    outcome = None
    if args.ftc:
        from .ftc import FaultTolerantLoop

        outcome = FaultTolerantLoop.of(scheme, simulator, loop.linear, lqr=loop.lqr).run(scenario)
        result, diagnosis = outcome.result, outcome.diagnosis
    else:
        result = simulator.run(scenario)
        diagnosis = scheme.diagnose(result)
    from .ftc import attitude_error

    rms, largest = attitude_error(result)
    payload = {
        "status": result.status.value,
        "message": result.message,
        "t_final": float(result.t[-1]),
        "x_final": result.x[-1].tolist(),
        "x_final_deviation": result.x_deviation[-1].tolist(),
        "u_final": result.u[-1].tolist(),
        "faults": [f"{f.kind}:{f.actuator}:{f.start}:{f.end}" for f in scenario.faults],
        "maneuver": args.maneuver,
        "threshold": {"level": scheme.threshold.level, "reference": scheme.threshold.reference},
        "frame_rate": scenario.sensors.frame_rate if scenario.sensors else None,
        "noise_std": list(scenario.sensors.noise_std) if scenario.sensors and
        scenario.sensors.noise_std else None,
        "observer": scenario.sensors.observer if scenario.sensors else "continuous",
        "trajectory": scenario.trajectory.to_dict()["points"] if scenario.trajectory else None,
        "scheduled": bool(args.scheduled),
        **diagnosis.to_dict(scenario.faults),
        # over the last 5 s, on alpha, beta, gamma_v [rad] (null: the run was shorter)
        "attitude_error_rms": None if np.isnan(rms[0]) else rms.tolist(),
        "attitude_error_max": None if np.isnan(largest[0]) else largest.tolist(),
        "ftc": outcome.to_dict() if outcome is not None else None,
    }
    if args.plot and outcome is not None:
        from .plots import figure_ftc

        figure_ftc(outcome, args.plot)
    elif args.plot:
        _plot_run(result, args.plot, diagnosis)
    from .models import STATE_NAMES

    rows = [["state", "final deviation"]] + [
        [n, f"{v:.4g}"] for n, v in zip(STATE_NAMES, result.x_deviation[-1], strict=True)]
    detection = (f"alarm at t = {diagnosis.detection_time:.4f} s, isolated actuator "
                 f"{payload['isolated_actuator']}, kind {payload['fault_kind']}"
                 if diagnosis.detected else "no alarm")
    if outcome is not None:
        rc = outcome.reconfiguration
        detection += ("\nFTC engaged at t = {:.4f} s ({}, actuator {}), feasible {}".format(
            rc.engage, rc.mode, ",".join(map(str, rc.actuators)), rc.feasible)
            if rc is not None else f"\nFTC not engaged: {outcome.reason}")
    text = (f"status {result.status.value} at t = {result.t[-1]:.3f} s {result.message}\n"
            f"{detection}\n" + _table("", rows))
    _emit(args, payload, text)
    return 0


def _simulate_plant(args: argparse.Namespace) -> int:
    """``simulate`` on a stepped plant (``--plant``): its trim and linearisation, the scheme
    designed for the frame rate, calibrated on fault-free flights with the same sensors."""
    from .closed_loop import plant_loop
    from .detection.calibration import calibrated_scheme

    for option in ("trajectory", "scheduled", "ftc", "multiple_faults", "known_nonlinearity"):
        if getattr(args, option):
            raise ValueError(f"--{option.replace('_', '-')} is the HSV's; leave it out with "
                             f"--plant {args.plant}")
    if args.method != "rk4" or args.output_dt is not None or args.first_step is not None:
        raise ValueError("a stepped plant advances by its own steps: leave out --method, "
                         "--output-dt and --first-step")
    loop = plant_loop(args.plant, args.controller, args.turbulence)
    plant = loop.model
    scenario = _scenario_from_args(args, loop)
    scheme, simulator = calibrated_scheme(loop, runs=args.calibration_runs,
                                          rng=_streams(args.seed)[0], maneuver=args.maneuver,
                                          duration=args.duration,
                                          uncertainty=scenario.uncertainty,
                                          sensors=scenario.sensors, spread=loop.spread)
    result = simulator.run(scenario)
    diagnosis = scheme.diagnose(result)
    payload = diagnosis.to_dict(scenario.faults)
    names = plant.input_names

    def named(value):
        if isinstance(value, (list, tuple)):
            return [named(v) for v in value]
        return names[value - 1] if isinstance(value, int) and 1 <= value <= len(names) else value

    for key in ("isolated_actuator", "isolated_actuators"):
        if payload.get(key) is not None:
            payload[key] = named(payload[key])
    isolation = payload.get("isolation") or {}
    for key in ("actuator", "candidates"):
        if isolation.get(key) is not None:
            isolation[key] = named(isolation[key])
    for key in ("residuals",):
        if isinstance(isolation.get(key), dict):
            isolation[key] = {named(int(k)): v for k, v in isolation[key].items()}
    if isinstance(payload.get("estimates"), dict):
        payload["estimates"] = {named(int(k)): v for k, v in payload["estimates"].items()}
    payload = {
        "plant": plant.name, "controller": plant.controller,
        "state_names": list(plant.state_names), "input_names": list(names),
        "trim": {"x": loop.trim.x.tolist(), "u": loop.trim.u.tolist(),
                 "residual": loop.trim.residual},
        "status": result.status.value, "message": result.message,
        "t_final": float(result.t[-1]),
        "x_final_deviation": result.x_deviation[-1].tolist(),
        "u_final": result.u[-1].tolist(),
        "faults": [f"{f.kind}:{names[f.actuator - 1]}:{f.start}:{f.end}"
                   for f in scenario.faults],
        "maneuver": args.maneuver,
        "threshold": {"level": scheme.threshold.level, "reference": scheme.threshold.reference},
        "frame_rate": scenario.sensors.frame_rate,
        "noise_std": list(scenario.sensors.noise_std) if scenario.sensors.noise_std else None,
        "turbulence": args.turbulence,
        **payload,
    }
    if args.plot:
        from .plots import figure_plant_run

        figure_plant_run(result, diagnosis, args.plot, title=plant.name,
                         units=getattr(plant, "state_units", None))
    rows = [["state", "final deviation"]] + [
        [n, f"{v:.4g}"] for n, v in zip(plant.state_names, result.x_deviation[-1], strict=True)]
    detection = (f"alarm at t = {diagnosis.detection_time:.4f} s, isolated actuator "
                 f"{payload['isolated_actuator']}, kind {payload['fault_kind']}"
                 if diagnosis.detected else "no alarm")
    text = (f"{plant.name} ({plant.controller}): status {result.status.value} at t = "
            f"{result.t[-1]:.3f} s {result.message}\n{detection}\n" + _table("", rows))
    _emit(args, payload, text)
    return 0


def _plot_run(result, path: str, diagnosis=None) -> None:
    from .plots import figure_run

    figure_run(result, diagnosis, path)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            return COMMANDS[args.command](args)
    except (SmofdiError, ValueError, OSError) as exc:
        message = " ".join(str(exc).split())
        print(f"smofdi {args.command}: error: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

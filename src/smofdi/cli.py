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

from .errors import SmofdiError

__all__ = ["main", "build_parser"]

COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {}


def command(name: str):
    def register(function):
        COMMANDS[name] = function
        return function

    return register


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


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
    return _table(title, [[f"{v: .5g}" for v in row] for row in np.atleast_2d(M)])


def _emit(args: argparse.Namespace, payload: dict, text: str) -> None:
    if args.json:
        print(json.dumps(payload))
    else:
        print(text)


@command("trim")
def _trim(args: argparse.Namespace) -> int:
    from .models import INPUT_NAMES, STATE_NAMES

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
    model = model_from_args(args)
    linear = model.linearize(model.trim())
    text = "\n\n".join(_matrix(f"{k} =", getattr(linear, k)) for k in ("A", "B", "C", "D"))
    _emit(args, linear.to_dict(), text)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="smofdi",
        description="Sliding mode observer fault detection for a hypersonic vehicle.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    trim_parser = sub.add_parser("trim", help="equilibrium of the nonlinear model")
    _add_model_options(trim_parser)
    trim_parser.add_argument("--json", action="store_true", help="print one JSON object")
    lin_parser = sub.add_parser("linearize", help="A, B, C, D at the trim point (eq. 4)")
    _add_model_options(lin_parser)
    lin_parser.add_argument("--json", action="store_true", help="print one JSON object")
    for extend in _EXTENSIONS:
        extend(sub)
    return parser


_EXTENSIONS: list[Callable] = []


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

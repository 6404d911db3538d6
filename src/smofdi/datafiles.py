"""Reading TOML data files with strict key checking."""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from .errors import ConfigError

__all__ = ["read_toml", "shipped_path", "check_keys", "require_number", "shipped_names"]


def shipped_names(kind: str) -> list[str]:
    """Names of the data files of one kind (``aero``, ``vehicles``, ``systems``) shipped."""
    folder = resources.files("smofdi") / "data" / kind
    return sorted(p.name[:-5].replace("_", "-") for p in folder.iterdir() if p.name.endswith(".toml"))


def shipped_path(kind: str, name: str) -> Path:
    """Path of the shipped data file ``name`` of ``kind``; ``ConfigError`` when unknown."""
    file = resources.files("smofdi") / "data" / kind / (name.replace("-", "_") + ".toml")
    if not file.is_file():
        raise ConfigError(
            f"no shipped {kind} file named {name!r}; shipped: {shipped_names(kind)}, "
            f"or give a path to a .toml file"
        )
    return Path(str(file))


def read_toml(name_or_path: str | Path, kind: str) -> tuple[dict[str, Any], str]:
    """Load a TOML file given as a shipped name or a path. Returns the data and its origin."""
    path = Path(name_or_path)
    if not (path.suffix == ".toml" or path.exists()):
        path = shipped_path(kind, str(name_or_path))
    try:
        with open(path, "rb") as handle:
            return tomllib.load(handle), str(path)
    except FileNotFoundError:
        raise ConfigError(f"{kind} file {str(path)!r} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None


def check_keys(
    table: dict[str, Any],
    where: str,
    required: set[str] | frozenset[str],
    optional: set[str] | frozenset[str] = frozenset(),
) -> None:
    """Reject unknown and missing keys of ``table``, naming them and the table."""
    unknown = sorted(set(table) - set(required) - set(optional))
    if unknown:
        allowed = sorted(set(required) | set(optional))
        raise ConfigError(f"{where}: unknown key {unknown[0]!r}; allowed keys are {allowed}")
    missing = sorted(set(required) - set(table))
    if missing:
        raise ConfigError(f"{where}: missing key {missing[0]!r}")


def require_number(value: Any, where: str, positive: bool = False) -> float:
    """Return ``value`` as a finite float, or raise ``ConfigError`` naming ``where``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where}: expected a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise ConfigError(f"{where}: value must be finite, got {number}")
    if positive and number <= 0.0:
        raise ConfigError(f"{where}: value must be positive, got {number}")
    return number

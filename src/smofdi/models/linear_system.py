"""Linear systems given as data: the paper's printed Section 4 model, or a user's TOML file
with ``A``, ``B``, ``C`` and optional ``D`` as arrays of rows."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._config import check_keys, read_toml
from .._validation import as_matrix
from ..errors import ConfigError

__all__ = ["LinearSystem", "load_linear_system"]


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


def load_linear_system(name_or_path: str | Path = "paper-linear") -> LinearSystem:
    """Load ``paper-linear`` (shipped) or a TOML file; shapes are checked, unknown keys
    rejected."""
    data, origin = read_toml(name_or_path, "systems")
    check_keys(data, origin, {"A", "B", "C"}, {"D", "name", "description", "published"})
    try:
        A = as_matrix("A", data["A"])
        n = A.shape[0]
        if A.shape != (n, n):
            raise ValueError(f"A must be square, got shape {A.shape}")
        B = as_matrix("B", data["B"], (n, None))
        C = as_matrix("C", data["C"], (None, n))
        D = as_matrix("D", data["D"], (n, None)) if "D" in data else np.zeros((n, 0))
    except ValueError as exc:
        raise ConfigError(f"{origin}: {exc}") from None
    published = {k: (np.array(v, dtype=float) if isinstance(v, list) else v)
                 for k, v in data.get("published", {}).items()}
    return LinearSystem(str(data.get("name", Path(origin).stem)), A, B, C, D, published, origin)

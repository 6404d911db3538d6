"""Checks at the public boundary: shapes, finiteness, names in messages."""

from __future__ import annotations

import numpy as np

__all__ = ["as_vector", "as_matrix", "check_finite", "real_array"]


def check_finite(name: str, value: np.ndarray) -> None:
    """Raise ``ValueError`` naming ``name`` when ``value`` holds NaN or infinity."""
    if not np.all(np.isfinite(value)):
        bad = np.flatnonzero(~np.isfinite(np.ravel(value)))
        raise ValueError(
            f"{name} must be finite; entries {bad.tolist()} are NaN or infinite"
        )


def as_vector(name: str, value, size: int | None = None) -> np.ndarray:
    """Return ``value`` as a finite float vector, checking its length."""
    array = real_array(name, value)
    if array.ndim == 0:
        array = array.reshape(1)
    if array.ndim != 1:
        raise ValueError(f"{name} must be a vector, got an array of shape {array.shape}")
    if size is not None and array.shape[0] != size:
        raise ValueError(f"{name} must have {size} entries, got {array.shape[0]}")
    check_finite(name, array)
    return array


def real_array(name: str, value) -> np.ndarray:
    """``value`` as a float array when every entry is a real number; a string, a complex
    number, a boolean or a ragged list is refused by name (``np.asarray(..., float)`` would
    turn ``"1.5"`` into 1.5, and a complex entry into its real part with a warning)."""
    if isinstance(value, np.ndarray) and value.dtype == np.float64:
        return value  # the common case, as np.asarray(value, float) would
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric matrix (rows of equal length): "
                         f"{' '.join(str(exc).split())[:120]}") from None
    if raw.dtype.kind == "O":
        bad = [v for v in raw.ravel() if isinstance(v, (bool, np.bool_))
               or not isinstance(v, (int, float, np.integer, np.floating))]
        if bad:
            raise ValueError(f"{name} must hold real numbers, got {bad[0]!r}")
    elif raw.dtype.kind not in "iuf":
        what = {"b": "booleans", "c": "complex numbers", "U": "strings", "S": "strings"}.get(
            raw.dtype.kind, f"{raw.dtype} entries")
        raise ValueError(f"{name} must hold real numbers, got {what}")
    return raw.astype(float)


def as_matrix(name: str, value, shape: tuple[int | None, int | None] = (None, None)) -> np.ndarray:
    """Return ``value`` as a finite 2-D float array, checking the expected shape.

    ``None`` in ``shape`` accepts any size along that axis.
    """
    array = real_array(name, value)
    if array.ndim == 1 and shape[1] == 1:
        array = array.reshape(-1, 1)
    if array.ndim != 2:
        raise ValueError(f"{name} must be a 2-D matrix, got an array of shape {array.shape}")
    for axis, expected in enumerate(shape):
        if expected is not None and array.shape[axis] != expected:
            raise ValueError(
                f"{name} must have shape {tuple(s if s is not None else '*' for s in shape)}, "
                f"got {array.shape}"
            )
    check_finite(name, array)
    return array

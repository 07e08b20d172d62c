"""Checked config values: each check returns the value converted, or raises a
:class:`pepperjax.ConfigError` naming the key, the value and what was expected."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .._errors import ConfigError

__all__ = ["array", "boolean", "integer", "number", "numbers"]


def _range(lo: float, hi: float) -> str:
    if math.isinf(hi):
        return f"must be >= {lo}"
    if math.isinf(lo):
        return f"must be <= {hi}"
    return f"must be in [{lo}, {hi}]"


def integer(key: str, value: Any, lo: float = -math.inf, hi: float = math.inf) -> int:
    """An integer in ``[lo, hi]`` (a whole float or a numeral string is accepted, a bool not)."""
    if isinstance(value, bool) or not isinstance(value, int | float | str | np.integer):
        raise ConfigError(key, value, "expected an integer")
    try:
        out = int(value.strip()) if isinstance(value, str) else int(value)
    except (TypeError, ValueError, OverflowError):
        raise ConfigError(key, value, "expected an integer") from None
    if isinstance(value, float) and value != out:
        raise ConfigError(key, value, "expected an integer")
    if not lo <= out <= hi:
        raise ConfigError(key, value, _range(lo, hi))
    return out


def number(key: str, value: Any, lo: float = -math.inf, hi: float = math.inf) -> float:
    """A finite number in ``[lo, hi]`` (a bool is refused)."""
    if isinstance(value, bool):
        raise ConfigError(key, value, "expected a number")
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ConfigError(key, value, "expected a number") from None
    if not math.isfinite(out):
        raise ConfigError(key, value, "expected a finite number")
    if not lo <= out <= hi:
        raise ConfigError(key, value, _range(lo, hi))
    return out


def boolean(key: str, value: Any) -> bool:
    """``true`` or ``false`` (not 0/1 or a string)."""
    if not isinstance(value, bool):
        raise ConfigError(key, value, "expected true or false")
    return value


def numbers(key: str, value: Any, n: int | None = None) -> list[float]:
    """A non-empty list of finite numbers (of length ``n`` if given)."""
    if isinstance(value, str | bytes) or not hasattr(value, "__iter__"):
        raise ConfigError(key, value, "expected a list of numbers")
    out = [number(f"{key}[{i}]", v) for i, v in enumerate(value)]
    if not out or (n is not None and len(out) != n):
        raise ConfigError(key, value, f"expected {n or 'a non-empty list of'} numbers")
    return out


def array(key: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    """Finite numbers of the given shape, as a float array."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(key, value, f"expected numbers of shape {shape}") from None
    if a.shape != shape or not np.isfinite(a).all():
        raise ConfigError(key, value, f"expected finite numbers of shape {shape}")
    return a

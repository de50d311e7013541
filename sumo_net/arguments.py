"""Type checks of the envs' constructor arguments: a value of the wrong type is refused with
one `NetworkError` (a `ValueError`) naming the argument, never taken by truthiness or
silently converted (`music_aware="no"` is not True, a seed of 1.5 is not 1)."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from sumo_net.errors import NetworkError


def _got(value: Any) -> str:
    return f"{value!r} of type {type(value).__name__}"


def check_bool(name: str, value: Any) -> bool:
    if not isinstance(value, bool | np.bool_):
        raise NetworkError(f"{name} must be True or False (got {_got(value)})")
    return bool(value)


def check_seed(name: str, value: Any) -> int | None:
    """None, or an integer >= 0 (a Python or numpy integer; not a bool, not a float)."""
    if value is None:
        return None
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
        raise NetworkError(f"{name} must be None or an integer >= 0 (got {_got(value)})")
    if value < 0:
        raise NetworkError(f"{name} must be >= 0 (got {value})")
    return int(value)


def check_speed(name: str, value: Any, high: float) -> float:
    """A finite number in (0, high] m/s."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.number):
        raise NetworkError(f"{name} must be a number of m/s (got {_got(value)})")
    speed = float(value)
    if not (math.isfinite(speed) and 0.0 < speed <= high):
        raise NetworkError(f"{name} must be in (0, {high:g}] m/s (got {value!r})")
    return speed


def check_str(name: str, value: Any) -> str:
    if not isinstance(value, str):
        raise NetworkError(f"{name} must be a string (got {_got(value)})")
    return value


def check_driver(name: str, value: Any) -> None:
    """A driver's name or a driver factory (any callable; `drivers.registry` checks that it
    can be called as `factory(params, rng)`)."""
    if not isinstance(value, str) and not callable(value):
        raise NetworkError(f"{name} must be a driver name or a driver factory (got "
                           f"{_got(value)})")


def check_network(value: Any) -> None:
    from sumo_net.spec import NetworkSpec

    if value is not None and not isinstance(value, NetworkSpec | str | os.PathLike):
        raise NetworkError("network must be None, a NetworkSpec, a shipped network's name or "
                           f"a path (got {_got(value)})")


def check_params(name: str, value: Any) -> None:
    if value is not None and not isinstance(value, Mapping):
        raise NetworkError(f"{name} must be None or a mapping of parameters (got "
                           f"{_got(value)})")

"""Typed, checked driver parameters.

A driver declares its parameters as a frozen dataclass whose fields are made with `param`
(default, unit, allowed range, one-line doc). `parse_params` turns the user's mapping into
that dataclass: values may arrive as strings (`--driver-param cruise_share_mean=0.6`) and are
coerced to the field's type; an unknown key or an out-of-range value raises `DriverError`
with the valid choices:

    unknown parameter 'cruise_sped' for driver 'mood'; did you mean 'cruise_share_mean'? ...
    driver 'mood': 'cruise_share_mean' must be in [0.1, 0.96] x limit (got 30)

Third-party drivers may use this module too; it depends on `drivers.base` only.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple, TypeVar

from drivers.base import DriverError

P = TypeVar("P")

_TRUE = {"1", "true", "yes", "on"}
_FALSE = {"0", "false", "no", "off"}


def param(
    default: Any,
    *,
    unit: str = "",
    low: float | None = None,
    high: float | None = None,
    doc: str = "",
) -> Any:
    """A dataclass field with a default, a unit, an inclusive allowed range and a doc line."""
    return dataclasses.field(
        default=default, metadata={"unit": unit, "low": low, "high": high, "doc": doc}
    )


class ParamInfo(NamedTuple):
    """One row of a driver's parameter table (for docs and `--help`-style listings)."""

    name: str
    type: str
    default: Any
    unit: str
    low: float | None
    high: float | None
    doc: str


def param_table(cls: type) -> list[ParamInfo]:
    """The parameters of the dataclass `cls`, in declaration order."""
    hints = typing.get_type_hints(cls)
    rows = []
    for f in dataclasses.fields(cls):
        md = f.metadata
        rows.append(
            ParamInfo(
                f.name,
                getattr(hints[f.name], "__name__", str(hints[f.name])),
                f.default,
                md.get("unit", ""),
                md.get("low"),
                md.get("high"),
                md.get("doc", ""),
            )
        )
    return rows


def parse_params(cls: type[P], params: Mapping[str, Any] | None, *, driver: str) -> P:
    """Build the parameter dataclass `cls` from `params`, coercing and range-checking."""
    if params is not None and not isinstance(params, Mapping):
        raise DriverError(
            f"driver {driver!r}: parameters must be a mapping of name -> value "
            f"(got {type(params).__name__})"
        )
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    values: dict[str, Any] = {}
    for key, raw in (params or {}).items():
        if key not in fields:
            raise DriverError(_unknown(str(key), driver, list(fields)))
        values[key] = _coerce(raw, hints[key], key, driver)
    for name, f in fields.items():
        _check_range(values.get(name, f.default), f, driver)
    return cls(**values)


def _unknown(key: str, driver: str, valid: list[str]) -> str:
    if not valid:
        return f"unknown parameter {key!r} for driver {driver!r}; it takes no parameters"
    close = difflib.get_close_matches(key, valid, n=1, cutoff=0.6)
    hint = f"; did you mean {close[0]!r}?" if close else ";"
    return f"unknown parameter {key!r} for driver {driver!r}{hint} valid: {', '.join(valid)}"


def _coerce(raw: Any, typ: Any, key: str, driver: str) -> Any:
    where = f"driver {driver!r}: {key!r}"
    if typ is bool:
        if isinstance(raw, bool):
            return raw
        if isinstance(raw, str) and raw.strip().lower() in _TRUE | _FALSE:
            return raw.strip().lower() in _TRUE
        raise DriverError(f"{where} must be true or false (got {raw!r})")
    if typ is float or typ is int:
        if isinstance(raw, bool):
            raise DriverError(f"{where} must be a number (got {raw!r})")
        try:
            value = float(raw.strip()) if isinstance(raw, str) else float(raw)
        except (TypeError, ValueError):
            raise DriverError(f"{where} must be a number (got {raw!r})") from None
        if not math.isfinite(value):
            raise DriverError(f"{where} must be a finite number (got {raw!r})")
        if typ is int:
            if value != int(value):
                raise DriverError(f"{where} must be a whole number (got {raw!r})")
            return int(value)
        return value
    if typ is Path:
        if isinstance(raw, (str, Path)) and str(raw).strip():
            return Path(str(raw).strip()).expanduser()
        raise DriverError(f"{where} must be a file path (got {raw!r})")
    if typ is str:
        return str(raw)
    raise TypeError(f"parameter {key!r} of driver {driver!r} has unsupported type {typ!r}")


def _check_range(value: Any, f: dataclasses.Field[Any], driver: str) -> None:
    low, high, unit = f.metadata.get("low"), f.metadata.get("high"), f.metadata.get("unit", "")
    if low is None and high is None:
        return
    if (low is not None and value < low) or (high is not None and value > high):
        unit_s = f" {unit}" if unit and unit != "1" else ""
        if low is not None and high is not None:
            rule = f"be in [{low:g}, {high:g}]"
        elif low is not None:
            rule = f"be >= {low:g}"
        else:
            rule = f"be <= {high:g}"
        raise DriverError(f"driver {driver!r}: {f.name!r} must {rule}{unit_s} (got {value:g})")

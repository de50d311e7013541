"""Find driver factories by name, or take one as a value.

A driver is named either by an entry point in the `moodcross.drivers` group (the built-ins
are registered there exactly like third-party plugins) or by a `package.module:factory`
string, which needs no installation; or the factory itself is passed (a value such as
`drivers.human.LiveHuman(source)`, which carries what a name cannot). A factory is called as
`factory(params, rng)` and returns a `Driver` (see `drivers.base`).
"""

from __future__ import annotations

import dataclasses
import difflib
import importlib
import importlib.metadata
import inspect
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, cast

import numpy as np

from drivers.base import Driver, DriverError, DriverFactory

GROUP = "moodcross.drivers"

DriverChoice = str | DriverFactory
"""What a caller picks a driver with: an installed name, `package.module:factory`, or a
factory."""


def _entry_points() -> dict[str, importlib.metadata.EntryPoint]:
    found: dict[str, importlib.metadata.EntryPoint] = {}
    for ep in importlib.metadata.entry_points(group=GROUP):
        other = found.get(ep.name)
        if other is not None and other.value != ep.value:
            raise DriverError(
                f"driver name {ep.name!r} is registered twice in {GROUP!r}: "
                f"{other.value!r} and {ep.value!r}; uninstall one of the packages"
            )
        found[ep.name] = ep
    return found


def driver_names() -> list[str]:
    """The names of all installed drivers, sorted."""
    return sorted(_entry_points())


def available_drivers() -> dict[str, str]:
    """Installed driver name -> one-line description (first line of the factory docstring).

    A plugin that fails to load is listed with the reason instead of a description, so one
    broken package does not hide the others.
    """
    out: dict[str, str] = {}
    for name in driver_names():
        try:
            out[name] = describe(load_driver(name))
        except DriverError as exc:
            out[name] = f"(cannot be loaded: {exc})"
    return out


def describe(factory: object) -> str:
    """The first line of a factory's docstring ('' if it has none)."""
    doc = inspect.getdoc(factory) or ""
    return doc.strip().splitlines()[0].strip() if doc.strip() else ""


def driver_label(driver: DriverChoice) -> str:
    """How messages name a driver: its name, or a factory's `module:qualname`."""
    if isinstance(driver, str):
        return driver
    named = driver if hasattr(driver, "__qualname__") else type(driver)
    return f"{named.__module__}:{named.__qualname__}"


def load_driver(name: DriverChoice) -> DriverFactory:
    """The factory for `name`: an installed driver name or `package.module:factory`; a
    factory given as a value is checked like a loaded one and returned."""
    if callable(name) and not isinstance(name, str):
        return _check_factory(driver_label(name), name)
    if not isinstance(name, str) or not name.strip():
        raise DriverError(f"a driver name must be a non-empty string (got {name!r})")
    name = name.strip()
    if ":" in name:
        return _check_factory(name, _import_object(name))
    eps = _entry_points()
    ep = eps.get(name)
    if ep is None:
        names = sorted(eps)
        close = difflib.get_close_matches(name, names, n=1, cutoff=0.5)
        hint = f"; did you mean {close[0]!r}?" if close else ";"
        listing = ", ".join(names) if names else "(none installed)"
        raise DriverError(
            f"unknown driver {name!r}{hint} available: {listing} (or give 'package.module:factory')"
        )
    try:
        obj = ep.load()
    except Exception as exc:  # a broken plugin may raise anything while importing
        raise DriverError(
            f"driver plugin {name!r} ({ep.value}) failed to load: {type(exc).__name__}: {exc}"
        ) from exc
    return _check_factory(f"{name} ({ep.value})", obj)


def make_driver(driver: DriverChoice, params: Mapping[str, Any] | None,
                rng: np.random.Generator) -> Driver:
    """Load `driver`, build one participant's driver, and check it honours the contract."""
    factory = load_driver(driver)
    name = driver_label(driver)
    try:
        built = factory(dict(params or {}), rng)
    except DriverError:
        raise
    except (Exception, SystemExit) as exc:  # a plugin's bug still gets one line naming it
        raise DriverError(f"driver {name!r}: its factory raised {_describe_exc(exc)}") from exc
    lacks = [m for m in ("reset", "act") if not callable(getattr(built, m, None))]
    if lacks:
        raise DriverError(
            f"driver {name!r}: its factory returned {type(built).__name__}, which lacks "
            f"{' and '.join(m + '()' for m in lacks)}; a Driver has reset(*, mood, rng) "
            f"and act(view)"
        )
    return built


def _describe_exc(exc: BaseException) -> str:
    if isinstance(exc, SystemExit):
        return f"SystemExit (it called sys.exit({exc.code!r}))"
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


def input_paths(name: DriverChoice, params: Mapping[str, Any] | None) -> dict[str, Path]:
    """The files a driver reads: each parameter its factory declares as a `Path` (through a
    `parameters` attribute naming its parameter dataclass), given or defaulted."""
    try:
        cls = getattr(load_driver(name), "parameters", None)
    except DriverError:
        return {}
    if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
        return {}
    hints = typing.get_type_hints(cls)
    out = {}
    for f in dataclasses.fields(cls):
        if hints[f.name] is Path:
            value = (params or {}).get(f.name, f.default)
            if isinstance(value, (str, Path)) and str(value).strip():
                out[f.name] = Path(str(value).strip()).expanduser()
    return out


def _import_object(spec: str) -> object:
    module_name, _, attr = spec.partition(":")
    if not module_name or not attr:
        raise DriverError(f"driver {spec!r}: expected 'package.module:factory'")
    try:
        obj: object = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        raise DriverError(f"driver {spec!r}: cannot import module {module_name!r} ({exc})") from exc
    except Exception as exc:
        raise DriverError(
            f"driver {spec!r}: importing {module_name!r} failed: {type(exc).__name__}: {exc}"
        ) from exc
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise DriverError(f"driver {spec!r}: module {module_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    return obj


def _check_factory(label: str, obj: object) -> DriverFactory:
    if not callable(obj):
        raise DriverError(
            f"driver {label}: {type(obj).__name__} object is not callable; an entry point "
            f"must name a factory called as factory(params, rng) that returns a Driver"
        )
    try:
        inspect.signature(obj).bind({}, None)
    except TypeError:
        raise DriverError(
            f"driver {label}: factory {getattr(obj, '__name__', obj)!r} cannot be called as "
            f"factory(params, rng)"
        ) from None
    except ValueError:  # no signature available (some builtins): trust it
        pass
    return cast(DriverFactory, obj)

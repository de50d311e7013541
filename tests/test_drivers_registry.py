"""Driver discovery: entry points, 'package.module:factory' strings, helpful errors."""

from __future__ import annotations

import ast
import importlib.metadata
import sys
from pathlib import Path

import numpy as np
import pytest

import drivers
from drivers import registry
from drivers.base import Driver, DriverError, Mood
from drivers.mood import make_mood_driver

BUILTINS = ["human", "mood", "mood-blind", "mood-v1", "replay", "sumo"]


def test_builtins_are_registered_as_entry_points_with_descriptions():
    found = registry.available_drivers()
    assert sorted(found) == BUILTINS
    assert found["mood"] == registry.describe(make_mood_driver)
    assert found["mood"].startswith("Mood-conditioned driver (default)")
    for name in BUILTINS:
        assert found[name] and not found[name].startswith("(cannot")


def test_load_driver_by_name_returns_the_factory():
    assert registry.load_driver("mood") is make_mood_driver
    driver = registry.make_driver("mood-blind", {}, np.random.default_rng(0))
    assert isinstance(driver, Driver)


def test_unknown_name_lists_drivers_and_suggests_the_closest():
    with pytest.raises(DriverError) as err:
        registry.load_driver("mod")
    msg = str(err.value)
    assert "unknown driver 'mod'; did you mean 'mood'?" in msg
    assert "available: human, mood, mood-blind, mood-v1, replay, sumo" in msg
    with pytest.raises(DriverError, match=r"unknown driver 'qqqq'; available: human, mood"):
        registry.load_driver("qqqq")


def _write_module(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, name: str, body: str) -> None:
    (tmp_path / f"{name}.py").write_text(body)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, name, raising=False)


PLUGIN = '''
from drivers.base import BRAKE

class Stopper:
    def reset(self, *, mood, rng):
        self.mood = mood
    def act(self, view):
        return BRAKE

def make_stopper(params, rng):
    """Always brakes.

    A third-party test driver.
    """
    return Stopper()

not_callable = 42

def wrong_signature():
    return Stopper()

def returns_junk(params, rng):
    return object()
'''


def test_module_colon_factory_string_loads_a_third_party_driver(tmp_path, monkeypatch):
    _write_module(tmp_path, monkeypatch, "my_stopper_plugin", PLUGIN)
    factory = registry.load_driver("my_stopper_plugin:make_stopper")
    assert registry.describe(factory) == "Always brakes."
    driver = registry.make_driver("my_stopper_plugin:make_stopper", {}, np.random.default_rng(0))
    driver.reset(mood=Mood.SAD, rng=np.random.default_rng(1))
    assert driver.act(None) is drivers.BRAKE


@pytest.mark.parametrize(
    ("spec", "expected"),
    [
        ("no_such_module_xyz:make", "cannot import module 'no_such_module_xyz'"),
        ("my_stopper_plugin:missing", "has no attribute 'missing'"),
        ("my_stopper_plugin:not_callable", "int object is not callable"),
        ("my_stopper_plugin:wrong_signature", "cannot be called as factory(params, rng)"),
        ("my_stopper_plugin:", "expected 'package.module:factory'"),
    ],
)
def test_bad_factory_strings_say_what_is_wrong(tmp_path, monkeypatch, spec, expected):
    _write_module(tmp_path, monkeypatch, "my_stopper_plugin", PLUGIN)
    with pytest.raises(DriverError) as err:
        registry.load_driver(spec)
    assert expected in str(err.value)
    assert spec.split(":")[0] in str(err.value)


def test_a_factory_given_as_a_value_is_checked_like_a_loaded_one():
    assert registry.load_driver(make_mood_driver) is make_mood_driver
    driver = registry.make_driver(make_mood_driver, {}, np.random.default_rng(0))
    assert isinstance(driver, Driver)
    with pytest.raises(DriverError, match=r"cannot be called as factory\(params, rng\)"):
        registry.load_driver(lambda: None)
    with pytest.raises(DriverError, match=r"driver 'tests.test_drivers_registry:_junk'.*lacks"):
        registry.make_driver(_junk, {}, np.random.default_rng(0))


def _junk(params, rng):
    return object()


def test_factory_returning_a_non_driver_is_refused(tmp_path, monkeypatch):
    _write_module(tmp_path, monkeypatch, "my_stopper_plugin", PLUGIN)
    with pytest.raises(DriverError, match=r"lacks reset\(\) and act\(\)"):
        registry.make_driver("my_stopper_plugin:returns_junk", {}, np.random.default_rng(0))


def test_module_that_fails_to_import_is_reported(tmp_path, monkeypatch):
    _write_module(tmp_path, monkeypatch, "my_broken_plugin", "import not_installed_dep_xyz\n")
    with pytest.raises(DriverError, match=r"my_broken_plugin.*not_installed_dep_xyz"):
        registry.load_driver("my_broken_plugin:make")


def _fake_entry_points(monkeypatch, extra):
    real = importlib.metadata.entry_points

    def fake(**kw):
        eps = list(real(**kw))
        if kw.get("group") == registry.GROUP:
            eps += [importlib.metadata.EntryPoint(n, v, registry.GROUP) for n, v in extra]
        return eps

    monkeypatch.setattr(importlib.metadata, "entry_points", fake)


def test_broken_entry_point_names_the_plugin_and_does_not_hide_the_others(monkeypatch):
    _fake_entry_points(monkeypatch, [("broken", "no_such_pkg_xyz.mod:make")])
    with pytest.raises(DriverError) as err:
        registry.load_driver("broken")
    assert "driver plugin 'broken' (no_such_pkg_xyz.mod:make) failed to load" in str(err.value)
    found = registry.available_drivers()
    assert found["broken"].startswith("(cannot be loaded:")
    assert found["mood"].startswith("Mood-conditioned")


def test_entry_point_to_a_non_callable_is_refused(monkeypatch):
    _fake_entry_points(monkeypatch, [("constant", "drivers.registry:GROUP")])
    with pytest.raises(
        DriverError, match=r"driver constant \(drivers.registry:GROUP\).*not callable"
    ):
        registry.load_driver("constant")


def test_one_name_registered_twice_is_an_error(monkeypatch):
    _fake_entry_points(monkeypatch, [("mood", "other_pkg:make")])
    with pytest.raises(DriverError, match="registered twice"):
        registry.load_driver("mood")


def test_drivers_import_nothing_of_the_project_and_never_sumo():
    allowed_roots = {"drivers", "numpy"} | set(sys.stdlib_module_names)
    for path in Path(drivers.__file__).parent.glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                roots = [a.name.split(".")[0] for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                roots = [(node.module or "").split(".")[0]]
            else:
                continue
            for root in roots:
                assert root in allowed_roots, f"{path.name} imports {root}"

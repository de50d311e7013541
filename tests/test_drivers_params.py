"""Typed driver parameters: coercion from CLI strings, unknown names, ranges, the docs table."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from drivers.base import DriverError
from drivers.mood import make_mood_driver
from drivers.params import param, param_table, parse_params
from drivers.traits import MoodParams

DOCS = Path(__file__).resolve().parents[1] / "docs" / "drivers.md"


@dataclass(frozen=True)
class Toy:
    speed: float = param(5.0, unit="m/s", low=0, high=10, doc="a speed")
    count: int = param(3, low=1, doc="a count")
    loud: bool = param(False, doc="a flag")
    file: Path = param(Path("x.csv"), doc="a path")


def test_strings_are_coerced_to_the_field_type():
    p = parse_params(
        Toy, {"speed": "7.5", "count": "4", "loud": "yes", "file": "a/b.csv"}, driver="toy"
    )
    assert p == Toy(7.5, 4, True, Path("a/b.csv"))
    assert isinstance(p.speed, float) and isinstance(p.count, int)
    assert parse_params(Toy, {}, driver="toy") == Toy()
    assert parse_params(Toy, None, driver="toy") == Toy()


def test_unknown_parameter_suggests_and_lists_valid_ones():
    with pytest.raises(DriverError) as err:
        parse_params(Toy, {"sped": 1}, driver="toy")
    assert str(err.value) == (
        "unknown parameter 'sped' for driver 'toy'; did you mean 'speed'? "
        "valid: speed, count, loud, file"
    )
    with pytest.raises(DriverError, match=r"did you mean 'cruise_share_mean'\? valid: "):
        make_mood_driver({"cruise_sped_mean": 9}, np.random.default_rng(0))


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"speed": "30"}, "driver 'toy': 'speed' must be in [0, 10] m/s (got 30)"),
        ({"speed": -1}, "driver 'toy': 'speed' must be in [0, 10] m/s (got -1)"),
        ({"count": 0}, "driver 'toy': 'count' must be >= 1 (got 0)"),
        ({"count": "2.5"}, "must be a whole number"),
        ({"speed": "fast"}, "'speed' must be a number (got 'fast')"),
        ({"speed": True}, "'speed' must be a number"),
        ({"speed": "nan"}, "must be a finite number"),
        ({"loud": "maybe"}, "'loud' must be true or false"),
    ],
)
def test_bad_values_are_refused_with_the_rule(params, message):
    with pytest.raises(DriverError) as err:
        parse_params(Toy, params, driver="toy")
    assert message in str(err.value)


def test_mood_range_error_matches_the_project_template():
    with pytest.raises(DriverError) as err:
        make_mood_driver({"cruise_share_mean": "30"}, np.random.default_rng(0))
    assert "'cruise_share_mean' must be in [0.1, 0.96] x limit (got 30)" in str(err.value)


def test_every_mood_parameter_has_a_unit_doc_range_and_a_row_in_the_docs():
    rows = param_table(MoodParams)
    assert len(rows) >= 25
    docs = DOCS.read_text()
    for row in rows:
        assert row.unit and row.doc, row.name
        assert row.low is not None and row.high is not None, row.name
        assert row.low <= row.default <= row.high, row.name
        assert f"`{row.name}`" in docs, f"{row.name} is missing from docs/drivers.md"
        line = next(ln for ln in docs.splitlines() if ln.startswith(f"| `{row.name}`"))
        assert f"| {row.default:g} |" in line, f"docs default of {row.name} is stale"

"""The shipped default world and driver against the paper's targets they were calibrated on
(docs/calibration.md), recomputed here on a small sample."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from moodcross.calibrate import in_band, measure
from moodcross.targets import load_targets
from sumo_net.netbuild import NETWORKS_DIR
from sumo_net.spec import load_network

ROOT = Path(__file__).parents[1]


@pytest.fixture(scope="module")
def measured() -> tuple[dict[str, float], dict]:
    # the file's own sample (8 participants), as the calibration simulated it
    small = load_targets(ROOT / "moodcross" / "paper_targets.toml")
    recorded = tomllib.loads((NETWORKS_DIR / "crossing" / "crossing.toml").read_text())
    return measure(load_network(), "mood", {}, small), recorded["calibration"]


@pytest.mark.slow
def test_the_default_records_where_it_came_from(measured) -> None:
    _, calibration = measured
    assert calibration["source"] == "calibration"
    assert calibration["targets"] == "moodcross/paper_targets.toml"
    assert set(calibration["achieved"]) == {"session_minutes", "contest_share",
                                            "sad_minus_happy_speed", "crash_possible"}


@pytest.mark.slow
def test_the_default_meets_every_target(measured) -> None:
    achieved, calibration = measured
    targets = load_targets(ROOT / "moodcross" / "paper_targets.toml").targets
    assert {t.name for t in targets} == set(calibration["achieved"])
    for target in targets:
        assert in_band(achieved[target.name], target.band), (target.name, achieved[target.name])
        # what the calibration recorded is what this world gives on the same sample
        assert achieved[target.name] == pytest.approx(calibration["achieved"][target.name],
                                                      abs=0.01)

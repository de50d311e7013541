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


def test_the_default_records_where_it_came_from(measured) -> None:
    _, calibration = measured
    assert calibration["source"] == "calibration"
    assert calibration["targets"] == "moodcross/paper_targets.toml"
    assert set(calibration["achieved"]) == {"session_minutes", "contest_share",
                                            "sad_minus_happy_speed", "crash_possible"}


def test_the_default_meets_the_targets_its_calibration_met(measured) -> None:
    achieved, calibration = measured
    targets = {t.name: t for t in load_targets(ROOT / "moodcross" / "paper_targets.toml")
               .targets}
    for name, value in calibration["achieved"].items():
        if in_band(value, targets[name].band):  # met by the calibration: met here too
            assert in_band(achieved[name], targets[name].band), (name, achieved[name])
    # the session length, met or not, is what the calibration found
    assert achieved["session_minutes"] == pytest.approx(
        calibration["achieved"]["session_minutes"], abs=0.01)

"""The music's effect as one dial: 0 is the mood-blind control exactly; it scales every shift."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from drivers.base import Mood
from drivers.traits import MoodParams, Traits, shift
from moodcross.cli import main

PERSON = Traits(cruise_share=0.7, accel=2.0, accepted_gap=2.0, hesitation=1.0,
                reaction_delay=0.7, sensitivity=0.8)
TINY = "participants = 2\nblocks = 2\ntrials_per_block = 4\nexplore_blocks = 1\nseed = 5\n"


@pytest.mark.parametrize("mood", [Mood.HAPPY, Mood.SAD])
def test_the_dial_scales_every_music_shift(mood: Mood) -> None:
    neutral = shift(PERSON, MoodParams(), mood, mood_effect=False)
    one = shift(PERSON, MoodParams(), mood)
    half = shift(PERSON, replace(MoodParams(), music_effect=0.5), mood)
    for field in ("cruise_share", "accepted_gap", "hesitation"):
        base, full, part = (getattr(t, field) for t in (neutral, one, half))
        assert full != base  # every trait moves with the music
        assert part - base == pytest.approx((full - base) / 2.0)
    zero = shift(PERSON, replace(MoodParams(), music_effect=0.0), mood)
    assert zero == neutral


def test_sad_music_slows_and_happy_music_speeds_up() -> None:
    happy, sad = (shift(PERSON, MoodParams(), m) for m in (Mood.HAPPY, Mood.SAD))
    assert sad.cruise_share < happy.cruise_share
    assert sad.accepted_gap > happy.accepted_gap and sad.hesitation > happy.hesitation


@pytest.mark.slow
def test_dial_zero_gives_the_mood_blind_tables_byte_for_byte(tmp_path: Path) -> None:
    config = tmp_path / "tiny.toml"
    config.write_text(TINY)
    runs = {}
    for name, flags in (("zero", ["--driver", "mood", "--driver-param", "music_effect=0"]),
                        ("blind", ["--driver", "mood-blind"]),
                        ("one", ["--driver", "mood"])):
        out = tmp_path / name
        assert main(["run", "--config", str(config), "--out", str(out), "--quiet",
                     "--no-report", "--workers", "1", *flags]) == 0
        runs[name] = [(out / f).read_bytes() for f in ("trials.csv", "decisions.csv")]
    assert runs["zero"] == runs["blind"]
    assert runs["one"] != runs["blind"]  # the dial at its default does move the human


def test_the_dial_has_a_declared_range() -> None:
    import numpy as np

    from drivers.base import DriverError
    from drivers.mood import make_mood_driver

    with pytest.raises(DriverError, match="'music_effect' must be in"):
        make_mood_driver({"music_effect": -1}, np.random.default_rng(0))


@pytest.mark.slow
def test_a_tiny_dose_response_sweep_draws_its_figure(tmp_path: Path) -> None:
    import csv

    from moodcross.analysis.dose import dose_table

    (tmp_path / "tiny.toml").write_text("participants = 4\nblocks = 4\ntrials_per_block = 4\n"
                                        "explore_blocks = 2\nseed = 5\n")
    shipped = (Path(__file__).parents[1] / "moodcross" / "sweeps" / "dose_response.toml")
    assert '"driver.params.music_effect" = [0.0, 0.5, 1.0, 1.5, 2.0, 3.0]' in shipped.read_text()
    sweep = tmp_path / "dose.toml"
    sweep.write_text('base = "tiny.toml"\n[axes]\n"driver.params.music_effect" = [0.0, 3.0]\n')
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "runs"), "--quiet",
                 "--workers", "1"]) == 0
    figure = tmp_path / "runs" / "comparison" / "dose_response.png"
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with (tmp_path / "runs" / "comparison" / "comparison.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert {"human_time_effect_s", "gain_participant_sad_ci_low_s"} <= set(rows[0])
    table = dose_table([{k: _number(v) for k, v in r.items()} for r in rows])
    assert [t["music_effect"] for t in table] == [0.0, 3.0]
    # At 0 the measured human effect is noise (which trials were sad and what the random AV
    # did there); both runs share those random numbers, so at 3 sad people cross slower and
    # drive slower than the same noise gives at 0.
    assert table[1]["human_time_effect_s"] > max(0.0, table[0]["human_time_effect_s"])
    assert table[1]["human_speed_effect_ms"] < min(0.0, table[0]["human_speed_effect_ms"])


def _number(text: str) -> object:
    try:
        return float(text)
    except ValueError:
        return text or None

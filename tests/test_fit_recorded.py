"""Fitting the mood driver to recorded trials: parameter recovery from sessions recorded from
a mood driver with known parameters, and a mood-blind recording's music effect near 0."""

from __future__ import annotations

from pathlib import Path

import pytest

from moodcross.cli import main
from moodcross.fit_recorded import RecordingError, fit_recording, load_recording, moments

STUDY = "participants = 8\nblocks = 2\ntrials_per_block = 10\nexplore_blocks = 1\nseed = 4\n"


@pytest.fixture(scope="module")
def recordings(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("recorded")
    (root / "study.toml").write_text(STUDY)
    out = {}
    for name, flags in (("known", ["--driver", "mood", "--driver-param", "music_effect=2.0",
                                   "--driver-param", "cruise_share_mean=0.6"]),
                        ("blind", ["--driver", "mood-blind", "--driver-param",
                                   "cruise_share_mean=0.6"])):
        out[name] = root / name
        assert main(["run", "--config", str(root / "study.toml"), "--out", str(out[name]),
                     "--quiet", "--no-report", "--workers", "1", *flags]) == 0
    return out


@pytest.mark.slow
def test_moments_by_music(recordings) -> None:
    got = moments(load_recording(recordings["known"]).trials)
    assert set(got) == {f"{m}_{mood}" for m in ("human_time", "human_speed", "human_first")
                        for mood in ("happy", "sad")}
    # recorded from a strongly moved population: sad people drive slower
    assert got["human_speed_sad"][0] < got["human_speed_happy"][0]


@pytest.mark.slow
def test_parameter_recovery_from_a_known_mood_driver(recordings) -> None:
    fit = fit_recording(load_recording(recordings["known"]), evaluations=40, seed=1)
    assert abs(fit.values["cruise_share_mean"] - 0.6) < 0.08, fit.values
    assert abs(fit.values["music_effect"] - 2.0) < 0.8, fit.values


@pytest.mark.slow
def test_a_mood_blind_recording_gives_a_music_effect_near_zero(recordings) -> None:
    fit = fit_recording(load_recording(recordings["blind"]), evaluations=40, seed=1)
    assert fit.values["music_effect"] < 0.5, fit.values
    assert abs(fit.values["cruise_share_mean"] - 0.6) < 0.08, fit.values


@pytest.mark.slow
def test_calibrate_from_writes_a_driver_file_run_takes(recordings, tmp_path, capsys) -> None:
    out = tmp_path / "fit"
    assert main(["calibrate", "--from", str(recordings["blind"]), "--out", str(out),
                 "--evaluations", "6", "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "human_speed_sad" in printed and "music_effect" in printed
    assert 'source = "recording"' in (out / "driver.toml").read_text()


def test_a_folder_without_records_is_one_error(tmp_path, capsys) -> None:
    with pytest.raises(RecordingError, match="no trials.csv"):
        load_recording(tmp_path)
    assert main(["calibrate", "--from", str(tmp_path), "--out", str(tmp_path / "o"),
                 "--quiet"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1

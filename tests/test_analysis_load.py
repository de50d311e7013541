"""Missing or malformed run directories give one ReportError naming the file and the column."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from moodcross.analysis.load import load_run
from moodcross.analysis.report import ReportError, write_report
from moodcross.analysis.synth import write_synthetic_run
from moodcross.errors import MoodcrossError


@pytest.fixture
def run_dir(tmp_path: Path) -> Path:
    return write_synthetic_run(
        tmp_path / "run", participants=2, seed=1, blocks=4, trials_per_block=3
    )


def _edit(path: Path, column: str, row: int, value: str) -> None:
    table = pd.read_csv(path, dtype=str, keep_default_na=False)
    table.loc[row, column] = value
    table.to_csv(path, index=False)


def _error(run_dir: Path) -> str:
    with pytest.raises(ReportError) as info:
        write_report(run_dir)
    return str(info.value)


def test_valid_run_loads_with_parsed_types(run_dir):
    run = load_run(run_dir)
    assert run.seed == 1 and run.driver == "synthetic" and run.participants_config == 2
    assert len(run.trials) == 2 * 4 * 3
    assert run.trials["participant"].dtype.kind == "i"
    assert run.trials["av_time"].dtype.kind == "f"
    assert set(run.decisions["action"]) <= {"SLOW", "FAST", "BRAKE"}


def test_report_error_is_a_moodcross_error():
    assert issubclass(ReportError, MoodcrossError) and issubclass(ReportError, Exception)


@pytest.mark.parametrize("name", ["trials.csv", "decisions.csv", "config.toml"])
def test_missing_file(run_dir, name):
    (run_dir / name).unlink()
    message = _error(run_dir)
    assert message.startswith(f"{name}: file not found")


def test_missing_run_directory(tmp_path):
    assert "run directory not found" in _error(tmp_path / "nope")


@pytest.mark.parametrize(
    "name,column",
    [
        ("trials.csv", "av_time"),
        ("decisions.csv", "action"),
        ("trials.csv", "mood"),
        ("decisions.csv", "q_brake"),
    ],
)
def test_missing_column(run_dir, name, column):
    path = run_dir / name
    pd.read_csv(path, dtype=str, keep_default_na=False).drop(columns=[column]).to_csv(
        path, index=False
    )
    assert _error(run_dir) == f"{name}: missing column {column!r}"


@pytest.mark.parametrize(
    ("name", "column", "value"),
    [
        ("decisions.csv", "action", "JUMP"),
        ("decisions.csv", "point", "end"),
        ("decisions.csv", "model", "greedy"),
        ("decisions.csv", "av_pos", "far"),
        ("trials.csv", "phase", "exploit"),
        ("trials.csv", "mood", "angry"),
        ("trials.csv", "crashed", "2"),
        ("trials.csv", "av_time", "-3.0"),
        ("trials.csv", "av_time", "nan"),
        ("trials.csv", "participant", "1.5"),
        ("trials.csv", "reward", "abc"),
    ],
)
def test_invalid_value_names_file_column_value_and_line(run_dir, name, column, value):
    _edit(run_dir / name, column, 5, value)
    assert _error(run_dir) == f"{name}: column {column!r} has invalid value {value!r} (line 7)"


def test_empty_required_value(run_dir):
    _edit(run_dir / "trials.csv", "reward", 0, "")
    assert _error(run_dir) == "trials.csv: column 'reward' is empty (line 2)"


def test_empty_optional_value_is_allowed(run_dir):
    before = load_run(run_dir).trials["human_time"].isna().sum()
    _edit(run_dir / "trials.csv", "human_time", 0, "")
    _edit(run_dir / "decisions.csv", "q_fast", 0, "")
    run = load_run(run_dir)
    assert pd.isna(run.trials["human_time"].iloc[0]) and pd.isna(run.decisions["q_fast"].iloc[0])
    assert run.trials["human_time"].isna().sum() == before + 1  # that one value, read as NaN


def test_negative_speed_of_a_reversing_human_is_valid(run_dir):
    _edit(run_dir / "decisions.csv", "human_speed", 0, "-1.5")
    _edit(run_dir / "trials.csv", "human_mean_speed", 0, "-0.25")
    assert load_run(run_dir).decisions["human_speed"].iloc[0] == -1.5


def test_duplicate_trial(run_dir):
    path = run_dir / "trials.csv"
    table = pd.read_csv(path, dtype=str, keep_default_na=False)
    pd.concat([table, table.iloc[[3]]]).to_csv(path, index=False)
    message = _error(run_dir)
    assert message.startswith("trials.csv: columns 'participant', 'trial' repeat")
    assert f"(line {len(table) + 2})" in message


def test_decision_of_unknown_trial(run_dir):
    _edit(run_dir / "decisions.csv", "trial", 2, "999")
    message = _error(run_dir)
    assert message.startswith("decisions.csv: columns 'participant', 'trial' name a trial not in")
    assert "(line 4)" in message


@pytest.mark.parametrize("text", ["", "participant,trial\n"])
def test_empty_tables(run_dir, text):
    (run_dir / "trials.csv").write_text(text)
    assert _error(run_dir).startswith("trials.csv: ")


def test_ragged_csv(run_dir):
    path = run_dir / "decisions.csv"
    path.write_text(path.read_text() + "1,2,3,4,5,6,7,8,9,10,11,12,13,14,15,16,17\n")
    assert _error(run_dir).startswith("decisions.csv: not a readable CSV table")


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("participants = 2\n", "config.toml: missing key 'seed'"),
        ('seed = "x"\n', "config.toml: key 'seed' must be a non-negative integer"),
        ("seed = = 1\n", "config.toml: not valid TOML"),
    ],
)
def test_bad_config(run_dir, text, expected):
    (run_dir / "config.toml").write_text(text)
    assert _error(run_dir).startswith(expected)


def test_extra_columns_and_config_keys_are_tolerated(run_dir):
    path = run_dir / "trials.csv"
    pd.read_csv(path, dtype=str, keep_default_na=False).assign(extra="x").to_csv(path, index=False)
    (run_dir / "config.toml").write_text('seed = 4\nother = "y"\n[driver]\nname = "mood"\nk = 1\n')
    run = load_run(run_dir)
    assert run.seed == 4 and run.driver == "mood" and run.participants_config is None

"""The replay driver: the CSV format, following a recording, and errors naming file and line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from drivers.base import BRAKE, CommandKind, DriverError, DriverView, Mood
from drivers.replay import EXAMPLE_REPLAY, make_replay_driver, read_recording
from drivers.testing import Crossing, ScriptedAV, run_trial


def view(t: float, pos: float = 0.0, dt: float = 0.1) -> DriverView:
    return DriverView(t, dt, pos - 100.0, 0.0, -100.0, 0.0, 160.0, pos, -7.0, 6.1, False, False,
                      16.67)


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "drive.csv"
    path.write_text(text)
    return path


def driver_for(path: Path):
    d = make_replay_driver({"file": str(path)}, np.random.default_rng(0))
    d.reset(mood=Mood.HAPPY, rng=np.random.default_rng(0))
    return d


def test_shipped_example_is_a_plausible_15_s_drive_of_160_m():
    rec = read_recording(EXAMPLE_REPLAY)
    assert rec.column == "position"
    assert len(rec.times) == 151 and rec.times[0] == 0 and rec.times[-1] == pytest.approx(15.0)
    assert 155 <= rec.values[-1] <= 170
    speeds = np.diff(rec.values) / 0.1
    assert speeds.min() >= 0 and speeds.max() <= 16
    assert np.abs(np.diff(speeds) / 0.1).max() <= 3.0, "within the vType's accel/decel"


def test_default_file_is_the_example_and_it_is_followed_in_closed_loop():
    d = make_replay_driver({}, np.random.default_rng(0))
    assert d.recording.path == EXAMPLE_REPLAY
    c = Crossing(av_start=-400.0, human_start=-100.0, human_route=160.0)
    out = run_trial(d, Mood.SAD, np.random.default_rng(0), ScriptedAV("B"), c, record=True)
    rec = d.recording
    for t, x, *_ in out.trace[1:150]:
        k = round(t / 0.1)
        assert x - c.human_start == pytest.approx(rec.values[k], abs=0.3)
    assert out.human_time == pytest.approx(15.0, abs=0.3)


def test_position_commands_reach_the_next_row_and_reverse_for_negative_steps(tmp_path):
    d = driver_for(write(tmp_path, "time,position\n0,0\n0.1,1\n0.2,0.5\n0.3,0.5\n"))
    cmd = d.act(view(0.0, pos=0.0))
    assert cmd.kind is CommandKind.FORWARD and cmd.speed == pytest.approx(10.0)
    cmd = d.act(view(0.1, pos=0.8))  # fell short: asks for the rest
    assert cmd.kind is CommandKind.REVERSE and cmd.speed == pytest.approx(3.0)
    assert d.act(view(0.2, pos=0.5)) is BRAKE


def test_positions_are_relative_to_where_the_car_starts(tmp_path):
    # e.g. a world that counts route_position from the route's start, the car 4.5 m along it
    d = driver_for(write(tmp_path, "time,position\n0,10\n0.1,11\n0.2,13\n"))
    assert d.act(view(0.0, pos=4.5)).speed == pytest.approx(10.0)
    assert d.act(view(0.1, pos=5.5)).speed == pytest.approx(20.0)
    d.reset(mood=Mood.SAD, rng=np.random.default_rng(0))  # a new trial takes a new origin
    assert d.act(view(0.0, pos=0.0)).speed == pytest.approx(10.0)


def test_speed_rows_are_commanded_and_the_last_speed_is_held(tmp_path):
    d = driver_for(write(tmp_path, "time,speed,comment\n0,2,a\n0.1,-1.5,b\n0.2,4,c\n"))
    assert d.act(view(0.0)).speed == 2.0
    cmd = d.act(view(0.1))
    assert cmd.kind is CommandKind.REVERSE and cmd.speed == 1.5
    for t in (0.2, 0.3, 5.0):
        cmd = d.act(view(t))
        assert cmd.kind is CommandKind.FORWARD and cmd.speed == 4.0


def test_after_the_data_it_brakes_if_the_last_speed_was_zero(tmp_path):
    d = driver_for(write(tmp_path, "time,speed\n0,3\n0.1,0\n"))
    assert d.act(view(0.5)) is BRAKE
    d = driver_for(write(tmp_path, "time,position\n0,0\n0.1,1\n0.2,1\n"))
    assert d.act(view(3.0, pos=1.0)) is BRAKE
    d = driver_for(write(tmp_path, "# a comment\n\ntime,position\n0,0\n0.1,1\n0.2,1.5\n"))
    cmd = d.act(view(3.0, pos=1.5))
    assert cmd.kind is CommandKind.FORWARD and cmd.speed == pytest.approx(5.0)


@pytest.mark.parametrize(
    ("text", "where", "what"),
    [
        ("time,position\n0,0\n0.1,abc\n", ":3:", "column 'position' is not a number ('abc')"),
        ("time,position\n0,0\n0.1\n", ":3:", "missing value in column 'position'"),
        ("t,position\n0,0\n0.1,1\n", ":1:", "has no column 'time'"),
        ("time,pos\n0,0\n0.1,1\n", ":1:", "has no column 'position' or 'speed'"),
        ("time,speed\n0,0\n0.1,1\n0.1,2\n", ":4:", "time 0.1 s is not after the previous row's"),
        ("time,speed\n0,0\n", "", "needs at least 2 data rows (got 1)"),
        ("time,position\n0,0\n0.1,nan\n", ":3:", "column 'position' is not finite ('nan')"),
        ("time,speed\n0,0\n0.1,500\n", ":3:", "column 'speed' is out of range (500;"),
        ("time,position\n5,0\n5.1,1\n", ":2:", "the first row's time is 5 s"),
        ("time,position\n0,0\n0.1,50\n", ":3:", "position jumps 50 m in 0.1 s"),
        ("# made by hand\n\ntime,speed\n0\n", ":4:", "missing value in column 'speed'"),
        ("", "", "empty"),
    ],
)
def test_malformed_files_name_the_file_and_line(tmp_path, text, where, what):
    path = write(tmp_path, text)
    with pytest.raises(DriverError) as err:
        make_replay_driver({"file": str(path)}, np.random.default_rng(0))
    msg = str(err.value)
    assert str(path) in msg and what in msg
    if where:
        assert f"{path}{where}" in msg


def test_missing_file_is_named(tmp_path):
    with pytest.raises(DriverError, match=r"replay file .*nope\.csv: not found"):
        make_replay_driver({"file": str(tmp_path / "nope.csv")}, np.random.default_rng(0))


def test_time_step_must_match_the_simulation_step(tmp_path):
    path = write(tmp_path, "time,speed\n0,1\n0.1,1\n0.3,1\n")
    d = driver_for(path)
    with pytest.raises(DriverError) as err:
        d.act(view(0.0))
    assert f"{path}:4: time step 0.2 s does not match the simulation step 0.1 s" in str(err.value)
    d = driver_for(write(tmp_path, "time,speed\n0,1\n0.05,1\n0.1,1\n"))
    with pytest.raises(DriverError, match="does not match the simulation step 0.1 s"):
        d.act(view(0.0))
    assert d.act(view(0.0, dt=0.05)).speed == 1.0


def test_bad_parameter_name_is_refused():
    with pytest.raises(DriverError, match=r"unknown parameter 'fil' for driver 'replay'; did you"):
        make_replay_driver({"fil": "x.csv"}, np.random.default_rng(0))


def test_a_file_saved_with_a_byte_order_mark_reads_like_any_other(tmp_path):
    path = tmp_path / "excel.csv"
    path.write_bytes(b"\xef\xbb\xbftime,speed\r\n0,2\r\n0.1,3\r\n")
    assert read_recording(path).values == (2.0, 3.0)

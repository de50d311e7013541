"""The `human` driver: key names to the paper's three controls, the key-timeline format, and
a scripted drive on real SUMO through the ordinary driver contract."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from drivers import human
from drivers.base import BRAKE, CommandKind, DriverError, DriverView
from drivers.human import EXAMPLE_KEYS, LiveHuman, ScriptedKeys, control_of, make_human_driver
from sumo_net.env import CrossingEnv


def view(t: float, speed: float = 5.0) -> DriverView:
    values = dict(time=t, dt=0.1, own_distance=-50.0, own_speed=speed, other_distance=-60.0,
                  other_speed=7.0, route_length=160.0, route_position=50.0,
                  stopline_distance=-7.0, clear_distance=6.1, other_crossed=False,
                  other_finished=False, speed_limit=14.0)
    # by name, so the view fits DriverView with or without newer fields (speed_limit)
    names = {f.name for f in dataclasses.fields(DriverView)}
    return DriverView(**{k: v for k, v in values.items() if k in names})


class Fixed:
    def __init__(self, control: str | None) -> None:
        self.value = control

    def control(self, view: DriverView) -> str | None:
        return self.value


def test_keys_map_to_controls_brake_first():
    assert control_of({"up"}) == "forward" and control_of({"w"}) == "forward"
    assert control_of({"down"}) == control_of({"space"}) == "brake"
    assert control_of({"r"}) == "reverse"
    assert control_of({"up", "down"}) == "brake" and control_of({"up", "r"}) == "reverse"
    assert control_of(set()) is None and control_of({"x"}) is None


@pytest.mark.parametrize(("control", "kind", "speed"), [
    ("forward", CommandKind.FORWARD, 14.0), ("reverse", CommandKind.REVERSE, 3.0),
    ("brake", CommandKind.BRAKE, 0.0), (None, CommandKind.FORWARD, 5.0 - 0.05)])
def test_controls_give_the_driver_commands(control, kind, speed):
    d = human.HumanDriver(Fixed(control), human.HumanParams())
    cmd = d.act(view(1.0, speed=5.0))
    assert cmd.kind is kind and cmd.speed == pytest.approx(speed)


def test_letting_go_of_reverse_stops_the_car():
    d = human.HumanDriver(Fixed(None), human.HumanParams())
    assert d.act(view(1.0, speed=-3.0)) is BRAKE


def test_scripted_example_accelerates_brakes_briefly_and_goes_on():
    keys = ScriptedKeys(EXAMPLE_KEYS)
    assert keys.keys_at(0.0) == frozenset()
    assert control_of(keys.keys_at(1.0)) == "forward"
    assert control_of(keys.keys_at(7.5)) == "brake"
    assert control_of(keys.keys_at(9.0)) == "forward"
    assert control_of(keys.keys_at(99.0)) is None


@pytest.mark.parametrize(("text", "problem"), [
    ("when,key,event\n", "header must be 'time,key,event'"),
    ("time,key,event\n1,up,press\n0.5,up,release\n", ":3: time 0.5 s is before"),
    ("time,key,event\n1,jump,press\n", ":2: unknown key 'jump'"),
    ("time,key,event\n1,up,hold\n", ":2: event must be press or release"),
    ("time,key,event\nsoon,up,press\n", ":2: time 'soon' is not a number"),
])
def test_timeline_errors_name_file_and_line(tmp_path, text, problem):
    path = tmp_path / "keys.csv"
    path.write_text(text)
    with pytest.raises(DriverError, match=problem.replace("(", r"\(")):
        ScriptedKeys(path)


def test_live_input_comes_with_the_factory_value():
    with pytest.raises(DriverError, match="no live input.*LiveHuman"):
        make_human_driver({}, np.random.default_rng(0))
    source = Fixed("forward")
    assert LiveHuman(source)({}, np.random.default_rng(0)).source is source
    # a key timeline among the parameters takes precedence over the live source
    timed = LiveHuman(source)({"input": str(EXAMPLE_KEYS)}, np.random.default_rng(0))
    assert isinstance(timed.source, ScriptedKeys)


def test_two_envs_read_two_live_sources_one_in_a_worker(no_world_left_open):
    """No process-global input: each env's driver value carries its own source, and one that
    pickles reaches a worker process."""
    envs = [CrossingEnv("crossing-v1", driver=LiveHuman(Fixed(control)), driver_seed=0)
            for control in ("forward", "brake")]
    assert [env.simulation for env in envs] == ["local", "worker"]
    starts, ends = [], []
    for env in envs:
        obs, _ = env.reset(seed=0, options={"mood": "sad"})
        starts.append(obs[1])
        for _ in range(2):
            obs, *_ = env.step(2)  # the AV brakes and waits: the human car has time to move
        ends.append(obs[1])
        env.close()
    assert ends[0] > starts[0] + 5.0  # forward: the human car drove on
    assert ends[1] == starts[1]  # brake: it never started


def test_scripted_drive_forward_brake_reverse_on_real_sumo(tmp_path: Path, no_world_left_open):
    keys = tmp_path / "keys.csv"
    keys.write_text("time,key,event\n0.5,up,press\n6,up,release\n6,down,press\n8.5,down,"
                    "release\n8.6,r,press\n9.6,r,release\n9.7,up,press\n")
    env = CrossingEnv("crossing-v1", driver="human", driver_params={"input": str(keys)},
                      driver_seed=0)  # the 160 m world: room to reach 14 m/s
    speeds: dict[float, float] = {}

    def log(env, snap) -> None:
        speeds.setdefault(round(snap.time, 1), snap.human_speed)

    env.add_step_listener(log)
    env.reset(seed=0, options={"mood": "sad"})
    done = False
    while not done:
        _, _, terminated, truncated, info = env.step(2)  # the AV brakes: no crash
        done = terminated or truncated
    env.close()
    assert speeds[0.5] == 0.0 and speeds[5.9] == pytest.approx(14.0)  # forward: accelerates
    assert speeds[8.5] == 0.0  # brake: stopped
    assert speeds[9.0] == pytest.approx(-3.0)  # reverse: backs up
    assert speeds[12.0] > 5.0  # forward again
    assert info["summary"]["human_time"] is not None and not info["summary"]["crashed"]

"""The driver plugins inside the real SUMO world (through CrossingEnv): the mood effect on
completion times, the mood-blind control, the sumo baseline, replay, third-party plugins."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

from drivers.mood import make_mood_driver
from drivers.registry import available_drivers, load_driver
from sumo_net.env import CrossingEnv
from sumo_net.errors import NetworkError

SLOW = 1  # a fixed AV policy: SLOW at every decision

pytestmark = pytest.mark.usefixtures("no_world_left_open")


# the 160 m world (whole routes): long enough for the speeds these tests read off a drive
V1_WORLD = "crossing-v1"

def human_times(env: CrossingEnv, mood: str, trials: int, first_seed: int = 0,
                action: int = SLOW) -> list[float]:
    times = []
    for k in range(trials):
        env.reset(seed=first_seed + k, options={"mood": mood})
        while True:
            _, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        summary = info["summary"]
        if summary["human_time"] is not None:
            times.append(summary["human_time"])
    return times


def test_sad_music_makes_most_participants_slower() -> None:
    slower = 0
    gaps = []
    for participant in range(8):
        # on the 160 m world there is room to cruise, where the music moves the speed
        env = CrossingEnv(V1_WORLD, driver="mood", driver_seed=100 + participant)
        happy = np.mean(human_times(env, "happy", 6))
        sad = np.mean(human_times(env, "sad", 6))
        env.close()
        gaps.append(sad - happy)
        slower += sad > happy + 0.5
    assert slower >= 6, gaps
    assert np.mean(gaps) > 1.0, gaps


def test_mood_blind_driver_ignores_the_music() -> None:
    for participant in range(3):
        env = CrossingEnv(driver="mood-blind", driver_seed=200 + participant)
        # same trial seeds under both moods: the control must give identical drives
        assert human_times(env, "happy", 5) == human_times(env, "sad", 5)
        env.close()


def test_sumo_driver_never_crashes_into_a_driving_av() -> None:
    env = CrossingEnv(driver="sumo")
    rng = np.random.default_rng(0)
    for seed in range(30):
        env.reset(seed=seed)
        while True:  # FAST or SLOW at random: the AV never stops in the junction
            _, _, terminated, truncated, info = env.step(int(rng.integers(2)))
            if terminated or truncated:
                break
        assert not info["summary"]["crashed"], seed
        assert info["summary"]["human_time"] is not None
    env.close()


def human_track(env: CrossingEnv, seed: int, mood: str) -> list[tuple[float, float]]:
    """(time, human arc length) at every simulation step of one SLOW-AV trial."""
    env.reset(seed=seed, options={"mood": mood})
    world = env._world
    track = [(0.0, world.human.arc)]
    step = world.step

    def recording_step(cmd):
        snap = step(cmd)
        if not world.human.done:
            track.append((snap.time, world.human.arc))
        return snap

    world.step = recording_step
    while True:
        _, _, terminated, truncated, _ = env.step(SLOW)
        if terminated or truncated:
            break
    env.close()
    return track


def test_replay_reproduces_its_recorded_positions(tmp_path: Path) -> None:
    recorded = human_track(CrossingEnv(V1_WORLD, driver="mood", driver_seed=5), 3, "sad")
    start = recorded[0][1]
    csv = tmp_path / "drive.csv"
    csv.write_text("time,position\n" + "".join(f"{t!r},{p - start!r}\n" for t, p in recorded))
    replayed = human_track(CrossingEnv(V1_WORLD, driver="replay",
                                       driver_params={"file": str(csv)}), 3, "happy")
    n = min(len(recorded), len(replayed))
    assert n > 100 and abs(len(recorded) - len(replayed)) <= 1
    errors = [abs(a[1] - b[1]) for a, b in zip(recorded[:n], replayed[:n], strict=True)]
    assert max(errors) < 0.05, max(errors)


def test_shipped_replay_example_drives_a_whole_trial() -> None:
    env = CrossingEnv(driver="replay")
    assert human_times(env, "happy", 1)  # the human car reaches the end of its route
    env.close()


def test_a_factory_value_drives_as_its_name_does_in_process_and_in_a_worker() -> None:
    by_name = CrossingEnv(driver="mood", driver_seed=3)
    expected = human_times(by_name, "sad", 3)
    for simulation in ("auto", "worker"):  # auto: a worker too, by_name holds this process's
        env = CrossingEnv(driver=make_mood_driver, driver_seed=3, simulation=simulation)
        assert env.simulation == "worker"
        assert human_times(env, "sad", 3) == expected
        env.close()
    by_name.close()
    local = CrossingEnv(driver=make_mood_driver, driver_seed=3)
    assert local.simulation == "local" and human_times(local, "sad", 3) == expected
    local.close()


def test_a_factory_that_cannot_reach_a_worker_is_one_clear_error() -> None:
    first = CrossingEnv()  # holds this process's simulation: the next env needs a worker
    blind = load_driver("mood-blind")
    with pytest.raises(NetworkError, match="cannot be sent to this env's worker process: it "
                       "does not pickle"):
        CrossingEnv(driver=lambda params, rng: blind(params, rng))
    first.close()


MAIN_FACTORY = """
from drivers.mood import make_mood_driver
from sumo_net.env import CrossingEnv
from sumo_net.errors import NetworkError

def mine(params, rng):
    return make_mood_driver(params, rng)

first = CrossingEnv(driver=mine)  # in-process: a factory of __main__ is fine here
first.reset(seed=0)
try:
    CrossingEnv(driver=mine)
except NetworkError as exc:
    print(exc)
first.close()
"""


def test_a_factory_of_main_is_refused_for_a_worker_by_name() -> None:
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", MAIN_FACTORY], check=True,
                         capture_output=True, text=True).stdout
    assert out.startswith("driver '__main__:mine' cannot be sent to this env's worker "
                          "process: it is defined in __main__"), out


PLUGIN = '''
from drivers.base import DriverCommand


class Steady:
    def reset(self, *, mood, rng):
        self.speed = 9.0 if mood == "happy" else 6.0

    def act(self, view):
        return DriverCommand.forward(self.speed)


def make(params, rng):
    """Drives at a steady 9 m/s under happy music, 6 m/s under sad music."""
    return Steady()
'''


def test_a_third_party_driver_found_through_its_entry_point(tmp_path: Path,
                                                            monkeypatch) -> None:
    # An installed distribution is its module plus a dist-info folder on sys.path.
    (tmp_path / "steady_driver.py").write_text(textwrap.dedent(PLUGIN))
    info = tmp_path / "steady_driver-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: steady-driver\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[moodcross.drivers]\nsteady = steady_driver:make\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert available_drivers()["steady"].startswith("Drives at a steady 9 m/s")
    assert callable(load_driver("steady"))
    env = CrossingEnv(V1_WORLD, driver="steady")
    happy = human_times(env, "happy", 1)
    sad = human_times(env, "sad", 1)
    env.close()
    assert happy and sad and sad[0] > happy[0] + 3


def test_drivers_command_lists_each_driver_with_its_description() -> None:
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "moodcross.cli", "drivers"], check=True,
                         capture_output=True, text=True).stdout.splitlines()
    names = {line.split()[0]: line.split(None, 1)[1] for line in out}
    assert {"mood", "mood-blind", "sumo", "replay"} <= set(names)
    assert all(description.strip() for description in names.values())

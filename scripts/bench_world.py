"""Benchmark: full trials through the World versus the same trial as a bare libsumo loop.

The bare loop resets the way the world does (loadState of an empty saved state), so
`overhead` measures the world's own bookkeeping; a bare loop reset by load() is shown too.

All three run the same SUMO options, the same two cars with the same fixed commands (AV FAST, the
human forward at 12 m/s after 2 s, so no crash) and read the same values every step (lane,
lane position and speed of each car, arrivals, collisions). Runs are interleaved so that
machine noise hits both alike.

    python scripts/bench_world.py [--trials 300]

Last line: {"world_trials_per_s", "bare_trials_per_s", "overhead"}.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import libsumo

from drivers.base import DriverCommand
from sumo_net.spec import NetworkSpec, load_network
from sumo_net.world import AV, HUMAN, World

HUMAN_SPEED, HUMAN_DELAY = 12.0, 2.0


def world_trial(world: World, seed: int) -> int:
    snap = world.reset(seed)
    world.set_av_target(world.spec.fast_speed)
    go, wait = DriverCommand.forward(HUMAN_SPEED), DriverCommand.forward(0.0)
    steps = 0
    while not snap.over:
        snap = world.step(go if snap.time >= HUMAN_DELAY else wait)
        steps += 1
    return steps


def bare_trial(args: list[str], spec: NetworkSpec, seed: int, state: str | None) -> int:
    """The trial in plain libsumo calls; reset by loadState of `state`, else by load()."""
    vehicle, simulation = libsumo.vehicle, libsumo.simulation
    if state is not None:
        simulation.loadState(state)
    else:
        libsumo.load([*args, "--seed", str(seed)])
    for vid, route, length in ((AV, "av_route", spec.av.length),
                               (HUMAN, "human_route", spec.human.length)):
        vehicle.add(vid, route, typeID=f"{vid}_type", depart="0", departLane="0",
                    departPos=repr(length), departSpeed="0")
        vehicle.setSpeedMode(vid, 38)
        vehicle.setLaneChangeMode(vid, 0)
    vehicle.setSpeed(AV, spec.fast_speed)
    vehicle.setSpeed(HUMAN, 0.0)
    done: set[str] = set()
    steps, started = 0, False
    while len(done) < 2:
        if not started and simulation.getTime() >= HUMAN_DELAY:
            vehicle.setSpeed(HUMAN, HUMAN_SPEED)
            started = True
        libsumo.simulationStep()
        steps += 1
        done.update(simulation.getArrivedIDList())
        for vid in (AV, HUMAN):
            if vid not in done:
                vehicle.getLaneID(vid)
                vehicle.getLanePosition(vid)
                vehicle.getSpeed(vid)
        simulation.getCollisions()
    return steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=300)
    opts = parser.parse_args()
    spec = load_network()
    world = World(spec)
    args = world.sumo_args  # the very options the world runs SUMO with
    state = world._pristine  # the same empty state the world resets from
    times: dict[str, list[float]] = {"world": [], "bare": [], "bare_load": []}
    steps = set()
    for k in range(opts.trials):
        t0 = time.perf_counter()
        steps.add(world_trial(world, k))
        t1 = time.perf_counter()
        steps.add(bare_trial(args, spec, k, state))
        t2 = time.perf_counter()
        steps.add(bare_trial(args, spec, k, None))
        t3 = time.perf_counter()
        times["world"].append(t1 - t0)
        times["bare"].append(t2 - t1)
        times["bare_load"].append(t3 - t2)
    world.close()
    assert len(steps) == 1, steps  # all three ran the same trial
    w, b, bl = (statistics.median(times[k]) for k in ("world", "bare", "bare_load"))
    print(f"steps per trial      {steps.pop()}")
    print(f"world                {w * 1e3:.2f} ms/trial  ({1 / w:.0f} trials/s)")
    print(f"bare libsumo loop    {b * 1e3:.2f} ms/trial  ({1 / b:.0f} trials/s), same reset "
          "(loadState of an empty state)")
    print(f"bare, load() reset   {bl * 1e3:.2f} ms/trial  ({1 / bl:.0f} trials/s), for reference")
    print(f"overhead             {w / b:.3f}x  (goal <= 1.5)")
    print(json.dumps({"world_trials_per_s": round(1 / w, 1), "bare_trials_per_s": round(1 / b, 1),
                      "overhead": round(w / b, 3)}))


if __name__ == "__main__":
    main()

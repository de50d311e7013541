"""Benchmark: full trials through the World versus the same trial as a bare libsumo loop.

Both run the same SUMO options, the same two cars with the same fixed commands (AV FAST, the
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


def bare_trial(args: list[str], spec: NetworkSpec, seed: int) -> int:
    vehicle, simulation = libsumo.vehicle, libsumo.simulation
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
    world_times, bare_times = [], []
    world_steps = bare_steps = 0
    for k in range(opts.trials):
        t0 = time.perf_counter()
        world_steps = world_trial(world, k)
        t1 = time.perf_counter()
        bare_steps = bare_trial(args, spec, k)
        t2 = time.perf_counter()
        world_times.append(t1 - t0)
        bare_times.append(t2 - t1)
    world.close()
    assert world_steps == bare_steps, (world_steps, bare_steps)
    w, b = statistics.median(world_times), statistics.median(bare_times)
    print(f"steps per trial      {world_steps}")
    print(f"world                {w * 1e3:.2f} ms/trial  ({1 / w:.0f} trials/s)")
    print(f"bare libsumo loop    {b * 1e3:.2f} ms/trial  ({1 / b:.0f} trials/s)")
    print(f"overhead             {w / b:.3f}x  (goal <= 1.5)")
    print(json.dumps({"world_trials_per_s": round(1 / w, 1), "bare_trials_per_s": round(1 / b, 1),
                      "overhead": round(w / b, 3)}))


if __name__ == "__main__":
    main()

"""Benchmark: full trials through the World versus the same trial as a bare libsumo loop.

The bare loop resets the way the world does (once the cars have left, the next trial starts
where the simulation is, its clock counted from there), so `overhead` measures the world's own
bookkeeping; a bare loop reset by load() is shown too.

All three run the same SUMO options, the same two cars with the same fixed commands (AV FAST, the
human forward at 12 m/s after 2 s, so no crash) and read the same values every step (lane,
lane position and speed of each car, arrivals, collisions). A car is done where the world
ends it (its spec's `finish`, else its route's end); the cars left driving in SUMO are
moved to their routes' ends before the next reset, as the world does. Runs are interleaved
so that machine noise hits both alike.

    python scripts/bench_world.py [--trials 300]

Also the `mood` driver's decision cost: one act() call against one bare SUMO step.

Last line: {"world_trials_per_s", "bare_trials_per_s", "overhead", "mood_act_us",
"act_per_sumo_step"}.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import libsumo
import numpy as np
from machine import machine  # scripts/machine.py: which machine a figure came from

from drivers.base import DriverCommand, DriverView, Mood
from drivers.mood import make_mood_driver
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


def bare_trial(args: list[str], spec: NetworkSpec, seed: int, continues: bool,
               offsets: dict[str, dict[str, float]]) -> int:
    """The trial in plain libsumo calls; started where the simulation is (after draining the
    cars still driving) if `continues`, else after load(). `offsets`: per car, each lane's
    start along its route, to tell where it is done."""
    vehicle, simulation = libsumo.vehicle, libsumo.simulation
    if continues:
        present = set(vehicle.getIDList())
        for vid, path in ((AV, spec.av_path), (HUMAN, spec.human_path)):
            if vid in present:  # to its route's end, to leave in one step, as in the world
                vehicle.moveTo(vid, *path.locate(path.length - 0.01))
        while vehicle.getIDCount():
            libsumo.simulationStep()
    else:
        libsumo.load([*args, "--seed", str(seed)])
    start_ms = round(simulation.getTime() * 1000)
    cars = ((AV, "av_route", spec.av), (HUMAN, "human_route", spec.human))
    for vid, route, vtype in cars:
        vehicle.add(vid, route, typeID=f"{vid}_type", depart="now" if start_ms else "0",
                    departLane="0", departPos=repr(vtype.depart_arc), departSpeed="0")
        vehicle.setSpeedMode(vid, 38)
        vehicle.setLaneChangeMode(vid, 0)
    vehicle.setSpeed(AV, spec.fast_speed)
    vehicle.setSpeed(HUMAN, 0.0)
    finish = {vid: vtype.finish if vtype.finish is not None else float("inf")
              for vid, _, vtype in cars}
    vtype_of = {vid: vtype for vid, _, vtype in cars}
    done: set[str] = set()
    steps, started = 0, False
    while len(done) < 2:
        if not started and round(simulation.getTime() * 1000) - start_ms >= HUMAN_DELAY * 1000:
            vehicle.setSpeed(HUMAN, HUMAN_SPEED)
            started = True
        libsumo.simulationStep()
        steps += 1
        done.update(simulation.getArrivedIDList())
        for vid in (AV, HUMAN):
            if vid not in done:
                arc = offsets[vid][vehicle.getLaneID(vid)] + vehicle.getLanePosition(vid)
                vehicle.getSpeed(vid)
                if arc >= finish[vid]:
                    vehicle.setSpeed(vid, vtype_of[vid].max_speed)  # drives off, as in the world
                    done.add(vid)
        simulation.getCollisions()
    return steps


def mood_act_seconds(calls: int = 10000) -> float:
    """Median seconds per act() of the mood driver over an approach at changing gaps."""
    driver = make_mood_driver({}, np.random.default_rng(0))
    driver.reset(mood=Mood.SAD, rng=np.random.default_rng(0))
    views = [DriverView(0.1 * k, 0.1, -60.0 + 0.1 * k, 9.0, -70.0 + 0.14 * k, 14.0, 160.0,
                        40.0 + 0.1 * k, -7.0, 6.1, False, False, 13.9) for k in range(2000)]
    rounds = []
    for _ in range(max(1, calls // len(views))):
        start = time.perf_counter()
        for view in views:
            driver.act(view)
        rounds.append((time.perf_counter() - start) / len(views))
    return statistics.median(rounds)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=300)
    opts = parser.parse_args()
    spec = load_network()
    world = World(spec)
    args = world.sumo_args  # the very options the world runs SUMO with
    offsets = {AV: world.av.offsets, HUMAN: world.human.offsets}
    times: dict[str, list[float]] = {"world": [], "bare": [], "bare_load": []}
    steps = set()
    for k in range(opts.trials):
        t0 = time.perf_counter()
        steps.add(world_trial(world, k))
        t1 = time.perf_counter()
        steps.add(bare_trial(args, spec, k, True, offsets))
        t2 = time.perf_counter()
        steps.add(bare_trial(args, spec, k, False, offsets))
        t3 = time.perf_counter()
        times["world"].append(t1 - t0)
        times["bare"].append(t2 - t1)
        times["bare_load"].append(t3 - t2)
    world.close()
    assert len(steps) == 1, steps  # all three ran the same trial
    w, b, bl = (statistics.median(times[k]) for k in ("world", "bare", "bare_load"))
    n_steps = steps.pop()
    print(f"steps per trial      {n_steps}")
    print(f"world                {w * 1e3:.2f} ms/trial  ({1 / w:.0f} trials/s)")
    print(f"bare libsumo loop    {b * 1e3:.2f} ms/trial  ({1 / b:.0f} trials/s), same reset "
          "(continued after the cars left)")
    print(f"bare, load() reset   {bl * 1e3:.2f} ms/trial  ({1 / bl:.0f} trials/s), for reference")
    print(f"overhead             {w / b:.3f}x  (goal <= 1.5)")
    act, bare_step = mood_act_seconds(), b / n_steps
    print(f"mood driver act()    {act * 1e6:.1f} us/call = {act / bare_step:.2f} bare SUMO steps "
          f"({bare_step * 1e6:.1f} us)")
    print(json.dumps({"machine": machine(),
                      "world_trials_per_s": round(1 / w, 1), "bare_trials_per_s": round(1 / b, 1),
                      "overhead": round(w / b, 3), "mood_act_us": round(act * 1e6, 2),
                      "act_per_sumo_step": round(act / bare_step, 3)}))


if __name__ == "__main__":
    main()

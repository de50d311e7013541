"""Benchmark: CrossingEnv episodes per second with random AV actions and the `mood` driver,
resets included, for an in-process env and for a worker-process env in the same run.

    python scripts/bench_env.py [--trials 500] [--driver mood]

Both envs play the same seeded trials (a new participant per seeded reset, as the env's
seeding contract says) and must give the same returns. Last line: {"trials_per_s",
"worker_trials_per_s", "worker_ratio", "decisions_per_s", "worker_startup_s"}.
"""

from __future__ import annotations

import argparse
import json
import time

from machine import machine  # scripts/machine.py: which machine a figure came from

from sumo_net.env import CrossingEnv


def play(env: CrossingEnv, trials: int) -> tuple[float, int, list[float]]:
    """Wall time, decisions and returns of `trials` seeded trials."""
    env.action_space.seed(0)
    env.reset(seed=0)  # warm-up: the first reset builds the driver
    decisions, returns = 0, []
    t0 = time.perf_counter()
    for k in range(trials):
        env.reset(seed=k)
        total, done = 0.0, False
        while not done:
            _, reward, done, _, _ = env.step(env.action_space.sample())
            total += float(reward)
            decisions += 1
        returns.append(total)
    return time.perf_counter() - t0, decisions, returns


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=500)
    parser.add_argument("--driver", default="mood")
    opts = parser.parse_args()
    local = CrossingEnv(driver=opts.driver)
    t0 = time.perf_counter()
    worker = CrossingEnv(driver=opts.driver, simulation="worker")
    startup = time.perf_counter() - t0
    wall, decisions, returns = play(local, opts.trials)
    worker_wall, _, worker_returns = play(worker, opts.trials)
    local.close()
    worker.close()
    if returns != worker_returns:
        raise SystemExit("error: the worker env's trials differ from the in-process env's")
    rate, worker_rate = opts.trials / wall, opts.trials / worker_wall
    print(f"trials               {opts.trials} per env")
    print(f"in-process env       {rate:.1f} trials/s  ({decisions / wall:.1f} decisions/s, "
          f"{decisions / opts.trials:.2f} per trial)")
    print(f"worker-process env   {worker_rate:.1f} trials/s  "
          f"({worker_rate / rate:.0%} of in-process; goal >= 60%), start-up {startup:.2f} s")
    print(json.dumps({"machine": machine(),
                      "trials_per_s": round(rate, 1), "worker_trials_per_s": round(worker_rate, 1),
                      "worker_ratio": round(worker_rate / rate, 3),
                      "decisions_per_s": round(decisions / wall, 1),
                      "worker_startup_s": round(startup, 2)}))


if __name__ == "__main__":
    main()

"""Benchmark: CrossingEnv episodes per second with random AV actions and the `mood` driver,
one process, resets included.

    python scripts/bench_env.py [--trials 500]

Last line: {"trials_per_s", "decisions_per_s"}.
"""

from __future__ import annotations

import argparse
import json
import time

from sumo_net.env import CrossingEnv


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=500)
    parser.add_argument("--driver", default="mood")
    opts = parser.parse_args()
    env = CrossingEnv(driver=opts.driver)
    env.action_space.seed(0)
    env.reset(seed=0)  # warm-up: first reset builds the driver
    decisions = 0
    t0 = time.perf_counter()
    for k in range(opts.trials):
        env.reset(seed=k)
        done = False
        while not done:
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            decisions += 1
            done = terminated or truncated
    wall = time.perf_counter() - t0
    env.close()
    print(f"trials               {opts.trials} in {wall:.2f} s")
    print(f"trials/s             {opts.trials / wall:.1f}  (goal >= 100)")
    print(f"decisions/s          {decisions / wall:.1f}  ({decisions / opts.trials:.2f} per trial)")
    print(json.dumps({"trials_per_s": round(opts.trials / wall, 1),
                      "decisions_per_s": round(decisions / wall, 1)}))


if __name__ == "__main__":
    main()

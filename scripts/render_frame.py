"""Save one rendered frame of CrossingEnv as a PNG (the one in docs/env.md).

    python scripts/render_frame.py [--out docs/env_frame.png] [--seed 25] [--driver-seed 1]
        [--before-end 0.8]

Plays FAST at every decision under happy music and keeps the frame `--before-end` seconds
before the trial's end (with the defaults: the moment before this participant's car and the
AV collide). Last line: {"out", "time", "crashed"}.
"""

from __future__ import annotations

import argparse
import json

from PIL import Image

from sumo_net.env import CrossingEnv


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/env_frame.png")
    parser.add_argument("--seed", type=int, default=25)
    parser.add_argument("--driver-seed", type=int, default=1)
    parser.add_argument("--before-end", type=float, default=0.8)
    opts = parser.parse_args()
    env = CrossingEnv(render_mode="rgb_array_list", driver_seed=opts.driver_seed)
    env.reset(seed=opts.seed, options={"mood": "happy"})
    done = False
    while not done:
        obs, _, done, _, info = env.step(0)
    frames = env.render()
    env.close()
    back = round(opts.before_end / env.spec_net.step_length)
    frame = frames[max(0, len(frames) - 1 - back)]
    Image.fromarray(frame).save(opts.out)
    time = (len(frames) - 1 - back) * env.spec_net.step_length
    print(json.dumps({"out": opts.out, "time": round(time, 1),
                      "crashed": info["summary"]["crashed"]}))


if __name__ == "__main__":
    main()

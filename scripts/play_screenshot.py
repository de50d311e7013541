"""Save a picture of the `moodcross play` window mid-trial (docs/play_window.png), rendered
headless with SDL's dummy video driver: the real session (shipped key script driving, the
placeholder music), stopped in its second trial at `--at` seconds, so the panel also shows
the first trial's completion times.

    python scripts/play_screenshot.py [--out docs/play_window.png] [--at 8.5]
"""

from __future__ import annotations

import argparse
import os
import tempfile
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

from drivers.human import EXAMPLE_KEYS  # noqa: E402
from moodcross.play.music import load_music  # noqa: E402
from moodcross.play.session import PlayOptions, PlaySession, SessionQuit  # noqa: E402
from moodcross.play.study import prepare, study_config  # noqa: E402
from moodcross.session import study_network  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/play_window.png"))
    parser.add_argument("--at", type=float, default=8.5, help="seconds into trial 2")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        study = Path(tmp) / "study"
        config = replace(study_config(study, None), warmup_trials=0)
        prepare(study, config, 0, resume=False)
        session = PlaySession(config, study_network(config), PlayOptions(
            study=study, participant=0, music=load_music(None, config.songs_per_mood),
            input=EXAMPLE_KEYS, speed=10.0))
        trial = [0]

        def shoot(env, snap) -> None:
            if snap.time < 0.15:
                trial[0] += 1
            if trial[0] == 2 and snap.time >= args.at - 1e-9:
                session.window.save(args.out)
                raise SessionQuit("screenshot taken")

        session.env.add_step_listener(shoot)
        try:
            session.run()
        except SessionQuit:
            pass
        finally:
            session.close()
    print(f"saved {args.out}")


if __name__ == "__main__":
    main()

"""Pacing of `moodcross play`: the wall-clock period of every simulation step over a real-time
(--speed 1) session, headless (SDL's dummy drivers), with the shipped key script driving;
and the time both models take to train after a trial, against the 3 s pause it must fit in.

The session is the real one (window drawing, music, the AV, recording); the bench only adds
a step listener after the session's own and stops the session after `--seconds` of driving.
The training measure repeats `LearnerPair.train()` with the study's agent settings on a
memory of a full exploration phase's worth of trials (96) shaped like real ones.

    python scripts/bench_play.py [--seconds 60]

Last line: one JSON object with mean_step_s, worst_step_s, p99_step_s, target_step_s,
steps, seconds, train_mean_s, train_max_s, session_train_max_s, pause_s.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

from machine import machine  # noqa: E402  (scripts/machine.py)

from av_agent import LearnerPair  # noqa: E402
from drivers.human import EXAMPLE_KEYS  # noqa: E402
from moodcross.config import StudyConfig  # noqa: E402
from moodcross.play.music import load_music  # noqa: E402
from moodcross.play.session import PAUSE_S, PlayOptions, PlaySession, SessionQuit  # noqa: E402
from moodcross.play.study import prepare, study_config  # noqa: E402
from moodcross.session import agent_config, study_network  # noqa: E402


def pacing(seconds: float) -> tuple[list[float], list[float]]:
    with tempfile.TemporaryDirectory() as tmp:
        study = Path(tmp) / "study"
        # play's defaults (the paper's protocol) without the practice, so that trials are
        # recorded and trained on within the measured minute
        config = replace(study_config(study, None), warmup_trials=0)
        spec = study_network(config)
        prepare(study, config, 0, resume=False)
        session = PlaySession(config, spec, PlayOptions(
            study=study, participant=0, music=load_music(None, config.songs_per_mood),
            input=EXAMPLE_KEYS, speed=1.0))
        periods: list[float] = []
        last: list[float | None] = [None]
        driven = [0.0]

        def clock(env, snap) -> None:
            now = time.perf_counter()
            if last[0] is not None and snap.time > 0.15:  # not across a trial's start
                periods.append(now - last[0])
                driven[0] += now - last[0]
            last[0] = now
            if driven[0] >= seconds:
                raise SessionQuit("bench done")

        session.env.add_step_listener(clock)
        try:
            session.run()
        except SessionQuit:
            pass
        finally:
            train = [t["train_s"] for t in session.log["trials"]]
            session.close()
    return periods, train


def training(config: StudyConfig, repeats: int = 20) -> list[float]:
    import torch

    torch.set_num_threads(1)
    spec = study_network(config)
    agent = LearnerPair(agent_config(config, spec), seed=0)
    rng = np.random.default_rng(0)
    for _ in range(96):  # a full exploration phase: ~4 decisions per trial
        n = int(rng.integers(3, 7))
        obs = rng.uniform(-1, 1, size=(n, 9)).astype(np.float32)
        agent.add_trial(obs, rng.integers(0, 3, size=n), float(-rng.uniform(12, 40)))
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        agent.train()
        times.append(time.perf_counter() - start)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="seconds of driving")
    args = parser.parse_args()
    periods, session_train = pacing(args.seconds)
    train = training(StudyConfig())
    p = np.asarray(periods)
    print(f"{len(p)} steps over {p.sum():.1f} s: mean {p.mean() * 1e3:.2f} ms, worst "
          f"{p.max() * 1e3:.2f} ms (target 100 ms); training after a trial: mean "
          f"{np.mean(train):.3f} s, max {np.max(train):.3f} s (pause {PAUSE_S:g} s)")
    print(json.dumps({
        "machine": machine(), "seconds": round(float(p.sum()), 3), "steps": int(len(p)),
        "target_step_s": 0.1,
        "mean_step_s": round(float(p.mean()), 6), "worst_step_s": round(float(p.max()), 6),
        "p99_step_s": round(float(np.percentile(p, 99)), 6),
        "train_mean_s": round(float(np.mean(train)), 4),
        "train_max_s": round(float(np.max(train)), 4),
        "session_train_max_s": round(max(session_train), 4) if session_train else None,
        "pause_s": PAUSE_S}))


if __name__ == "__main__":
    main()

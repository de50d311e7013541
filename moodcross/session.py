"""One simulated participant's session: the schedule, driven through `CrossingEnv` (the same
reset/step an outside RL library uses), with the two learners acting and training as the
paper says, every finished trial handed to a sink as records."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from av_agent import AgentConfig, LearnerPair
from drivers.base import NonFiniteCommand
from drivers.registry import DriverChoice
from moodcross import seeds
from moodcross.config import StudyConfig
from moodcross.errors import MoodcrossError
from moodcross.protocol import TrialPlan, participant_schedule
from moodcross.run_input import study_network
from moodcross.schema import DecisionRecord, TrialRecord
from sumo_net.env import ACTIONS, OBSERVATION, CrossingEnv, observation_scale
from sumo_net.spec import NetworkSpec


class Sink(Protocol):
    """Takes each finished trial's records; may return False for a trial it already had."""

    def write_trial(self, trial: TrialRecord,
                    decisions: Sequence[DecisionRecord]) -> bool | None: ...


def agent_config(config: StudyConfig, spec: NetworkSpec) -> AgentConfig:
    a = config.agent
    return AgentConfig(gamma=a.gamma, hidden=a.hidden, learning_rate=a.learning_rate,
                       replay_trials=a.replay_trials, iterations=max(a.iterations, 1),
                       target=a.target, target_sync=a.target_sync,
                       obs_scale=observation_scale(spec), shared_init=a.shared_init,
                       kernel=a.kernel)


def make_env(config: StudyConfig, participant: int, spec: NetworkSpec,
             driver: DriverChoice | None = None) -> CrossingEnv:
    """The participant's env; `driver`, a factory (play's live human), replaces the config's
    driver name."""
    return CrossingEnv(spec, driver=config.driver.name if driver is None else driver,
                       driver_params=dict(config.driver.params),
                       music_aware=True, brake_wait_from=config.brake_wait_from,
                       driver_seed=seeds.int_seed(config.seed, participant, "driver-traits"))


@dataclass(frozen=True)
class TrialOutcome:
    trial: TrialRecord
    decisions: tuple[DecisionRecord, ...]


def run_trial(env: CrossingEnv, agent: LearnerPair, config: StudyConfig, participant: int,
              plan: TrialPlan) -> tuple[TrialOutcome, np.ndarray, np.ndarray, float]:
    """Play one trial; return its records and what the learners store of it."""
    obs, info = env.reset(seed=seeds.int_seed(config.seed, participant, "env", *plan.seed_key),
                          options={"mood": plan.mood})
    model = "random" if plan.warmup else plan.model
    observations: list[np.ndarray] = []
    actions: list[int] = []
    decisions: list[DecisionRecord] = []
    while True:
        if model == "random":
            action, q = agent.random_action(), None
        else:
            action, q = agent.greedy(obs, model)
        observations.append(obs)
        actions.append(action)
        decisions.append(DecisionRecord.of(
            dict(zip(OBSERVATION, obs, strict=False)),  # 8 entries for a music-unaware env
            None if q is None else {a: np.float32(v) for a, v in zip(ACTIONS, q, strict=True)},
            participant=participant, trial=plan.trial, index=len(decisions),
            point=info["point"], action=ACTIONS[action], model=model))
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    summary = info["summary"]
    trial = TrialRecord.of(plan, summary, participant=participant, n_decisions=len(decisions))
    return (TrialOutcome(trial, tuple(decisions)), np.stack(observations),
            np.asarray(actions, dtype=np.int64), float(summary.reward))


def run_participant(config: StudyConfig, participant: int, sink: Sink,
                    tick: Callable[[], None] | None = None,
                    spec: NetworkSpec | None = None,
                    watch: Callable[[TrialPlan, CrossingEnv], None] | None = None,
                    last_trial: int | None = None,
                    driver: DriverChoice | None = None) -> LearnerPair:
    """Run one participant's whole schedule; return the trained learner pair. `watch(plan,
    env)` is called before each trial (moodcross.resim attaches step listeners with it);
    `last_trial` stops after that recorded trial (a re-simulation needs no more); `spec`
    and `driver`, the study's network and driver factory if already resolved."""
    if config.agent.kernel == "torch":  # the compiled kernel needs no torch at all
        import torch

        torch.set_num_threads(1)  # bit-identical training needs one thread per process
    plan = None
    env = None
    try:
        spec = spec or study_network(config)
        agent = LearnerPair(agent_config(config, spec),
                            seed=seeds.int_seed(config.seed, participant, "agent-init"))
        env = make_env(config, participant, spec, driver=driver)
        for plan in participant_schedule(config, participant):
            if last_trial is not None and not plan.warmup and plan.trial > last_trial:
                break
            if watch is not None:
                watch(plan, env)
            outcome, observations, actions, reward = run_trial(env, agent, config,
                                                               participant, plan)
            if plan.warmup:
                continue
            agent.add_trial(observations, actions, reward)
            if config.agent.iterations > 0 and (plan.phase == "explore"
                                                or config.train_during_exploitation):
                agent.train()
            new = sink.write_trial(outcome.trial, outcome.decisions)
            if tick is not None and new is not False:
                tick()
    except Exception as exc:
        where = f"participant {participant}" + (f", trial {plan.trial}" if plan else "")
        if isinstance(exc, NonFiniteCommand):
            where += f": driver {config.driver.name!r}"
        raise ParticipantFailed(f"{where}: {exc}", participant=participant,
                                trial=plan.trial if plan else None) from exc
    finally:
        if env is not None:
            env.close()
    return agent


class ParticipantFailed(MoodcrossError):
    def __init__(self, message: str, participant: int = -1, trial: int | None = None) -> None:
        super().__init__(message)
        self.participant, self.trial = participant, trial

    def __reduce__(self):  # keep the fields across process boundaries
        return (type(self), (str(self), self.participant, self.trial))

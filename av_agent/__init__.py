"""The DQN autonomous vehicle: Q-networks, whole-trial replay memory, targets, learners.

Imports torch and numpy only, never SUMO or the rest of the project: the agent sees raw
observation vectors (see ``av_agent.config`` for the layout) and integer actions. The names
below load on first use, so ``av_agent.config`` (settings, no torch) stays cheap to import
for a caller that only validates settings.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from av_agent.config import (
        DEFAULT_OBS_SCALE,
        MODELS,
        N_ACTIONS,
        OBS_SIZE,
        Action,
        AgentConfig,
        AgentError,
    )
    from av_agent.learner import LearnerPair
    from av_agent.memory import Batch, TrialMemory
    from av_agent.targets import mc_targets, td_targets

_HOME = {
    "DEFAULT_OBS_SCALE": "config", "MODELS": "config", "N_ACTIONS": "config",
    "OBS_SIZE": "config", "Action": "config", "AgentConfig": "config", "AgentError": "config",
    "LearnerPair": "learner", "Batch": "memory", "TrialMemory": "memory",
    "mc_targets": "targets", "td_targets": "targets",
}
__all__ = sorted(_HOME)


def __getattr__(name: str) -> Any:
    if name not in _HOME:
        raise AttributeError(f"module 'av_agent' has no attribute {name!r}")
    return getattr(importlib.import_module(f"av_agent.{_HOME[name]}"), name)

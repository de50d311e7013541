"""The DQN autonomous vehicle: Q-networks, whole-trial replay memory, targets, learners.

Imports torch and numpy only, never SUMO or the rest of the project: the agent sees raw
observation vectors (``av_agent.observation`` names their fields) and integer actions.

The learner, memory and targets load on first use, so the env can take the observation's field
names from ``av_agent.observation`` without them; torch itself loads only for the torch
kernel or a torch view of a learner (``LearnerPair.trainer``, ``state_dict()``, ``load()``):
the compiled kernel trains, acts and saves checkpoints without it.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from av_agent.config import (
    DEFAULT_OBS_SCALE,
    MODELS,
    N_ACTIONS,
    OBS_SIZE,
    Action,
    AgentConfig,
    AgentError,
)

if TYPE_CHECKING:
    from av_agent.learner import LearnerPair
    from av_agent.memory import Batch, TrialMemory
    from av_agent.targets import mc_targets, td_targets

_LAZY = {"LearnerPair": "av_agent.learner", "Batch": "av_agent.memory",
         "TrialMemory": "av_agent.memory", "mc_targets": "av_agent.targets",
         "td_targets": "av_agent.targets"}

__all__ = [
    "DEFAULT_OBS_SCALE", "MODELS", "N_ACTIONS", "OBS_SIZE", "Action", "AgentConfig",
    "AgentError", "Batch", "LearnerPair", "TrialMemory", "mc_targets", "td_targets",
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'av_agent' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value

"""The DQN autonomous vehicle: Q-networks, whole-trial replay memory, targets, learners.

Imports torch and numpy only, never SUMO or the rest of the project: the agent sees raw
observation vectors (see ``av_agent.config`` for the layout) and integer actions.
"""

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

__all__ = [
    "DEFAULT_OBS_SCALE", "MODELS", "N_ACTIONS", "OBS_SIZE", "Action", "AgentConfig",
    "AgentError", "Batch", "LearnerPair", "TrialMemory", "mc_targets", "td_targets",
]

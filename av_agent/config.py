"""The agent's settings, its actions and its one error class.

The observation the agent reads (raw float32, 9 values; the music-unaware model reads the
first 8) is laid out in ``av_agent.observation``, which names its fields once for the env
and the agent.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from enum import IntEnum
from typing import Any

# the rest of av_agent imports both from here
from av_agent.observation import OBS_SIZE, UNAWARE_INPUTS  # noqa: F401

N_ACTIONS = 3
MODELS = ("unaware", "aware")
TARGETS = ("q", "mc", "td")
KERNELS = ("compiled", "torch")
COMPILED_MAX_HIDDEN = 128  # av_agent/_kernel.c holds a hidden layer in at most 16 registers


def compiled_fits(hidden: int) -> bool:
    """Whether the compiled kernel takes this hidden width (whole AVX2 registers of 8)."""
    return hidden % 8 == 0 and hidden <= COMPILED_MAX_HIDDEN

# The default crossing (sumo_net/networks/crossing): 160 m routes, 16 m/s top speed, 59 s
# maximum trial (derived from its routes). A swapped network passes its own values.
DEFAULT_OBS_SCALE = (160.0, 160.0, 16.0, 16.0, 59.0, 1.0, 1.0, 1.0, 1.0)


class AgentError(ValueError):
    """A bad agent setting or input; the message names the setting and the bad value."""


class Action(IntEnum):
    """The AV's three target-speed commands; the integer is the Q-network output index."""

    FAST = 0
    SLOW = 1
    BRAKE = 2


@dataclass(frozen=True, kw_only=True)
class AgentConfig:
    """Settings of the two DQN models (paper, section III-D); change copies with
    ``dataclasses.replace``.

    gamma: discount; the paper's 0.9.
    hidden: width of each of the two hidden ReLU layers; the paper's 32.
    learning_rate: Adam step size (other Adam settings: torch defaults). The paper names no
        optimiser; the default is Adam's own 1e-3, for the library and the study alike (the
        study's earlier 5e-4 was chosen by looking at the control's outcome: docs/agent.md).
    replay_trials: trials drawn, uniformly with replacement, for each training call; paper 20.
    iterations: gradient steps per training call (one call after every trial); paper 100.
    target: "q" = the paper's DQN update with the back-propagated reward as each
        transition's reward, y_i = gamma^(T-i) * r_T + gamma * max Q'(s_{i+1}) (terminal 0);
        "mc" = the Monte-Carlo target y_i = gamma^(T-i) * r_T;
        "td" = standard one-step TD on the sparse reward (r_T at the last decision, else 0).
        See av_agent.targets and docs/design.md.
    target_sync: gradient steps between copies of the online into the target network
        ("q" and "td"); the default copies once per training call.
    obs_scale: 9 positive divisors applied to the raw observation (fixed, never running
        statistics): route lengths, max speed, max trial time, 1 for the flags.
    shared_init: the aware model starts as an exact copy of the unaware one plus a zero
        weight on the music input, so the models differ only through what the music teaches
        (with a mood-blind driver they then cannot differ systematically). False draws the
        two initialisations independently.
    kernel: what computes the training steps and the Q-values. "compiled" (the default):
        av_agent/_kernel.c, ~4x faster and the same floats on every x86-64 machine with
        AVX2 (av_agent/compiled.py); needs ``hidden`` a multiple of 8 up to 128. "torch":
        batched torch ops (av_agent/fast.py), the path of moodcross before the kernel, whose
        rounding follows MKL's choice of kernel for the CPU. Same maths, different rounding.
    """

    gamma: float = 0.9
    hidden: int = 32
    learning_rate: float = 1e-3
    replay_trials: int = 20
    iterations: int = 100
    target: str = "q"
    target_sync: int = 100
    obs_scale: tuple[float, ...] = DEFAULT_OBS_SCALE
    shared_init: bool = True
    kernel: str = "compiled"

    def __post_init__(self) -> None:
        # Accept any sequence for obs_scale but store a tuple so the config stays hashable.
        object.__setattr__(self, "obs_scale", tuple(float(s) for s in self.obs_scale))
        _check_real("gamma", self.gamma)
        if not 0.0 < self.gamma <= 1.0:
            raise AgentError(f"'gamma' must be in (0, 1] (got {self.gamma})")
        _check_real("learning_rate", self.learning_rate)
        if not self.learning_rate > 0.0:
            raise AgentError(f"'learning_rate' must be > 0 (got {self.learning_rate})")
        for name in ("hidden", "replay_trials", "iterations", "target_sync"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise AgentError(f"'{name}' must be an integer >= 1 (got {value!r})")
        if self.target not in TARGETS:
            raise AgentError(f"unknown target {self.target!r}; available: {', '.join(TARGETS)}")
        if len(self.obs_scale) != OBS_SIZE:
            raise AgentError(
                f"'obs_scale' must have {OBS_SIZE} values (got {len(self.obs_scale)})")
        for i, s in enumerate(self.obs_scale):
            if not (math.isfinite(s) and s > 0.0):
                raise AgentError(f"'obs_scale[{i}]' must be finite and > 0 (got {s})")
        if not isinstance(self.shared_init, bool):
            raise AgentError(f"'shared_init' must be a bool (got {self.shared_init!r})")
        if self.kernel not in KERNELS:
            raise AgentError(f"unknown kernel {self.kernel!r}; available: {', '.join(KERNELS)}")
        if self.kernel == "compiled" and not compiled_fits(self.hidden):
            raise AgentError(f"kernel 'compiled' needs 'hidden' a multiple of 8 up to "
                             f"{COMPILED_MAX_HIDDEN} (got {self.hidden}); or kernel = \"torch\"")

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "obs_scale": list(self.obs_scale)}

    @classmethod
    def from_dict(cls, raw: dict[str, Any]) -> AgentConfig:
        unknown = sorted(set(raw) - set(cls.__dataclass_fields__))
        if unknown:
            raise AgentError(f"unknown agent setting(s) {', '.join(map(repr, unknown))}; "
                             f"available: {', '.join(cls.__dataclass_fields__)}")
        # written before the kernel existed: trained by the torch path
        return cls(**{"kernel": "torch", **raw})


def _check_real(name: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise AgentError(f"'{name}' must be a finite number (got {value!r})")

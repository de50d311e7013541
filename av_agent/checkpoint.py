"""Checkpoints: one torch file holding everything a ``LearnerPair`` needs to carry on exactly.

Stored: the config, the seed, both models (the flat parameter buffer), the TD target network,
Adam's moments and step count, the whole replay memory and both random streams' states, so a
loaded pair gives the same Q-values *and* continues training bit-identically. Only tensors and
plain Python values go in, so it loads with ``torch.load(weights_only=True)``. It is written
without torch (av_agent/torch_file.py): a study's workers never import it.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from av_agent import layout, torch_file
from av_agent.config import AgentConfig, AgentError

if TYPE_CHECKING:
    from av_agent.learner import LearnerPair

FORMAT = "moodcross.av_agent.learner_pair/1"


def save(pair: LearnerPair, path: Path) -> None:
    arrays = pair.arrays()
    data = torch_file.dumps({
        "format": FORMAT,
        "config": pair.config.to_dict(),
        "seed": pair.seed,
        **arrays,
        "steps": pair.steps,
        "memory": pair.memory.state(),
        "replay_rng": pair.replay_rng.bit_generator.state,
        "action_rng": pair.action_rng.bit_generator.state,
        # for readers that only want the weights
        "state_dict": {name: np.array(a) for name, a in layout.named_layers(
            layout.array_views(arrays["flat"], pair.config.hidden))},
    })
    try:  # a full disk is then an OSError naming the file (ENOSPC)
        with open(path, "wb") as fh:
            fh.write(data)
    except OSError as exc:  # the error of a failed flush names no file
        raise OSError(exc.errno, exc.strerror, str(path)) from None


def load(cls: type[LearnerPair], path: Path) -> LearnerPair:
    """The pair saved at `path`; `AgentError` names the file of anything that is not an
    intact checkpoint (weights_only loading: a tampered file can run no code)."""
    import torch

    try:
        raw: dict[str, Any] = torch.load(path, weights_only=True)
    except FileNotFoundError:
        raise AgentError(f"no checkpoint at {path}") from None
    except Exception as exc:  # torch raises UnpicklingError, RuntimeError, EOFError, ...
        raise AgentError(f"{path}: not a readable checkpoint (damaged or not a torch file: "
                         f"{type(exc).__name__})") from None
    if not isinstance(raw, dict) or raw.get("format") != FORMAT:
        raise AgentError(f"{path} is not a LearnerPair checkpoint (format {FORMAT!r})")
    try:
        return _restore(cls, raw)
    except AgentError as exc:
        raise AgentError(f"{path}: damaged checkpoint: {exc}") from None
    except Exception as exc:  # a missing key, a tensor of the wrong shape or type, ...
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise AgentError(f"{path}: damaged checkpoint ({type(exc).__name__}"
                         f"{': ' + reason[:200] if reason else ''})") from None


def _restore(cls: type[LearnerPair], raw: dict[str, Any]) -> LearnerPair:
    import torch

    pair = cls(AgentConfig.from_dict(raw["config"]), raw["seed"])
    for name, array in pair.arrays().items():  # in place: the pair trains in these
        np.copyto(array, raw[name].numpy())
    pair.steps = int(raw["steps"])
    pair.memory.load_state({k: (v.numpy() if isinstance(v, torch.Tensor) else v)
                            for k, v in raw["memory"].items()})
    pair.replay_rng.bit_generator.state = raw["replay_rng"]
    pair.action_rng.bit_generator.state = raw["action_rng"]
    return pair

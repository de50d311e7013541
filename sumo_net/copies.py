"""Copies of an env (pickle, deepcopy): a new env rebuilt from the original's constructor
arguments, with a simulation of its own, to be reset before use (both envs do it so)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any


def copy_arguments(args: Mapping[str, Any]) -> dict[str, Any]:
    """Constructor arguments for a copy: "local" would fail in the process that holds the
    original, so a copy's simulation is placed as "auto" places it."""
    out = dict(args)
    if out.get("simulation") == "local":
        out["simulation"] = "auto"
    return out


def rebuild(cls: type, kwargs: dict[str, Any], env_spec: Any = None) -> Any:
    env = cls(**kwargs)
    if env_spec is not None:
        env.spec = env_spec  # what gym.make set on the original
    return env

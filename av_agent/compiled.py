"""The compiled training step (av_agent/_kernel.c), the default ``kernel``.

Why: the torch step (av_agent/fast.py) spends most of its time in op dispatch and in MKL's
set-up of tiny matrices; the compiled loop runs all ``iterations`` steps of both models in one
call, about 4x faster on the default batch (scripts/bench_agent.py measures it).

Why its floats can be trusted across machines: the C code fixes every operation's order and
uses no BLAS and no dispatch on the CPU's features (explicit AVX2 FMAs, no implicit
contraction, no fast-math), so one seed gives the same weights on any x86-64 machine with
AVX2 and FMA. The torch path instead follows MKL's choice of kernel, which differs between
AVX2 and AVX-512 machines. The maths is the torch path's; only the rounding differs
(tests/test_agent_compiled.py checks both against the plain PyTorch loop).
"""

from __future__ import annotations

import functools
import importlib
from pathlib import Path
from types import ModuleType

import numpy as np

from av_agent.config import N_ACTIONS, OBS_SIZE, AgentError

MODES = {"mc": 0, "q": 1, "td": 1}  # 1: bootstrapped from the target network


@functools.cache
def _module() -> ModuleType | str:
    """The extension, or why it cannot run here."""
    if not _cpu_has("avx2", "fma"):
        return "this CPU lacks AVX2 or FMA"
    try:
        return importlib.import_module("av_agent._kernel")
    except ImportError as exc:
        return (f"av_agent._kernel is not built ({exc}); reinstall with a C compiler "
                "(`pip install -e .`)")


def _cpu_has(*flags: str) -> bool:
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:  # not Linux: let the import decide
        return True
    line = next((ln for ln in text.splitlines() if ln.startswith("flags")), "")
    return set(flags) <= set(line.split())


def unavailable() -> str | None:
    """None if the kernel runs here, else the reason it does not."""
    module = _module()
    return module if isinstance(module, str) else None


def kernel() -> ModuleType:
    module = _module()
    if isinstance(module, str):
        raise AgentError(f"kernel 'compiled' cannot run: {module}; or set the agent's "
                         "kernel = \"torch\"")
    return module


def fit(flat: np.ndarray, exp_avg: np.ndarray, exp_avg_sq: np.ndarray, target: np.ndarray,
        batch_obs: np.ndarray, next_obs: np.ndarray, actions: np.ndarray,
        rewards: np.ndarray, dones: np.ndarray, *, hidden: int, iterations: int, steps: int,
        target_sync: int, mode: str, gamma: float, learning_rate: float) -> tuple[float, float]:
    """``iterations`` steps of both models in place; each model's MSE at the last step.
    ``rewards`` are the regression targets for "mc", each transition's reward otherwise."""
    return kernel().fit(flat, exp_avg, exp_avg_sq, target,
                        np.ascontiguousarray(batch_obs, np.float32),
                        np.ascontiguousarray(next_obs, np.float32),
                        np.ascontiguousarray(actions, np.int64),
                        np.ascontiguousarray(rewards, np.float32),
                        np.ascontiguousarray(dones, np.uint8), hidden, iterations, steps,
                        target_sync, MODES[mode], gamma, learning_rate)


def q_values(flat: np.ndarray, hidden: int, model: int, x: np.ndarray) -> np.ndarray:
    """Q-values (B, 3) of model 0 | 1 for normalised observations ``x`` (B, 9)."""
    x = np.ascontiguousarray(x, np.float32).reshape(-1, OBS_SIZE)
    out = np.empty((x.shape[0], N_ACTIONS), np.float32)
    kernel().forward(flat, x, hidden, model, out)
    return out

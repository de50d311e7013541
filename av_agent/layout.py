"""The flat parameter buffer's layout and its initial weights, without torch.

Why without torch: the compiled kernel trains on this buffer as a numpy array, so a study
never needs torch, whose import is ~2 s of every run's start-up. The initial weights must
still be torch's: ``init_params`` draws exactly what ``network.init_flat`` draws from a
``torch.Generator`` (tests/test_agent_layout.py compares them bit for bit), by replaying
torch's CPU generator: ``manual_seed(s)`` seeds a standard MT19937 with the low 32 bits of
``s``, and ``torch.rand`` turns each 32-bit output into ``(u & 0xFFFFFF) * 2**-24``.

The layout (both models stacked on a leading axis, 0 = unaware, 1 = aware):
w1 (2, 10, H) rows 0-8 input weights, row 9 the bias; w2 (2, H, H); b2 (2, 1, H);
w3 (2, H, 3); b3 (2, 1, 3).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from av_agent.config import MODELS, N_ACTIONS, OBS_SIZE, UNAWARE_INPUTS, AgentError

N_MODELS = len(MODELS)
_MT_N = 624


def shapes(hidden: int) -> list[tuple[int, ...]]:
    m, h = N_MODELS, hidden
    return [(m, OBS_SIZE + 1, h), (m, h, h), (m, 1, h), (m, h, N_ACTIONS), (m, 1, N_ACTIONS)]


def n_params(hidden: int) -> int:
    return sum(math.prod(s) for s in shapes(hidden))


def model_index(model: str) -> int:
    try:
        return MODELS.index(model)
    except ValueError:
        raise AgentError(f"unknown model {model!r}; available: {', '.join(MODELS)}") from None


def array_views(flat: np.ndarray, hidden: int) -> list[np.ndarray]:
    """w1, w2, b2, w3, b3 as views into ``flat``."""
    out, offset = [], 0
    for shape in shapes(hidden):
        size = math.prod(shape)
        out.append(flat[offset:offset + size].reshape(shape))
        offset += size
    return out


def layers(p: Sequence[Any], k: int) -> list[tuple[Any, Any]]:
    """Model ``k``'s (weight (in, out), bias) per layer, from the views of either kind
    (``array_views`` or torch's ``network.views``)."""
    w1, w2, b2, w3, b3 = p
    n_in = UNAWARE_INPUTS if k == 0 else OBS_SIZE
    return [(w1[k, :n_in], w1[k, OBS_SIZE]), (w2[k], b2[k, 0]), (w3[k], b3[k, 0])]


def named_layers(p: Sequence[Any]) -> Iterator[tuple[str, Any]]:
    """Both models' layers in ``nn.Sequential`` naming, e.g. ``aware.0.weight`` (out, in), as
    views (a weight transposed)."""
    for k, model in enumerate(MODELS):
        for layer, (w, b) in zip((0, 2, 4), layers(p, k), strict=True):
            yield f"{model}.{layer}.weight", w.T
            yield f"{model}.{layer}.bias", b


class TorchCPURand:
    """``torch.rand(n, generator=torch.Generator().manual_seed(seed))``, float32, in numpy:
    successive ``rand`` calls continue one stream as successive torch calls do."""

    def __init__(self, seed: int) -> None:
        key = np.empty(_MT_N, np.uint32)
        s = key[0] = int(seed) & 0xFFFFFFFF
        for j in range(1, _MT_N):  # MT19937's init_genrand, as torch's mt19937(seed)
            s = key[j] = (1812433253 * (s ^ (s >> 30)) + j) & 0xFFFFFFFF
        self._bits = np.random.MT19937()
        self._bits.state = {"bit_generator": "MT19937", "state": {"key": key, "pos": _MT_N}}

    def rand(self, n: int) -> np.ndarray:
        raw = self._bits.random_raw(n)  # MT19937's 32-bit outputs
        return (raw & 0xFFFFFF).astype(np.float32) * np.float32(2.0 ** -24)


def init_params(hidden: int, seed: int, shared: bool) -> np.ndarray:
    """nn.Linear's default initialisation, U(-1/sqrt(fan_in), 1/sqrt(fan_in)) for weights and
    biases, float32, exactly as ``network.init_flat`` draws it from a torch generator seeded
    with ``seed``; with ``shared`` the aware model copies the unaware one."""
    flat = np.zeros(n_params(hidden), np.float32)
    w1, w2, b2, w3, b3 = layers = array_views(flat, hidden)
    rand = TorchCPURand(seed)

    def uniform(t: np.ndarray, fan_in: int) -> None:
        bound = 1.0 / math.sqrt(fan_in)
        # float32 arithmetic as torch's: the scalars rounded to float32 first
        t[...] = (rand.rand(t.size) * np.float32(2 * bound) - np.float32(bound)).reshape(t.shape)

    for k, n_in in enumerate((UNAWARE_INPUTS, OBS_SIZE)):
        if shared and k == 1:
            for t in layers:  # the unaware music row is 0, so the copy's is too
                t[1] = t[0]
            break
        # Weight then bias per layer, the order nn.Linear's reset_parameters uses.
        uniform(w1[k, :n_in], n_in)
        uniform(w1[k, OBS_SIZE], n_in)
        uniform(w2[k], hidden)
        uniform(b2[k], hidden)
        uniform(w3[k], hidden)
        uniform(b3[k], hidden)
    return flat

"""Whole-trial replay memory (paper, section III-D).

"At the end of each trial a random sample of 20 trials (with replacement) was drawn uniformly
from the aggregated trial history thus far". Every decision of every trial is kept in packed
row arrays (trial j owns rows start[j] .. start[j] + length[j] - 1), so a sample of trials
becomes one batch through one index array and one fancy-index gather per field.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from av_agent.config import N_ACTIONS, OBS_SIZE, AgentError
from av_agent.targets import mc_targets


class Batch(NamedTuple):
    """The transitions of the sampled trials, in draw order (a trial drawn twice appears
    twice); observations already normalised."""

    trials: np.ndarray  # (K,) int64, the sampled trial indices
    rows: np.ndarray  # (N,) int64, packed row of each transition
    obs: np.ndarray  # (N, 9) float32
    actions: np.ndarray  # (N,) int64
    mc_targets: np.ndarray  # (N,) float32, gamma^(T-i) * r_T
    rewards: np.ndarray  # (N,) float32, r_T at a trial's last decision, else 0
    next_obs: np.ndarray  # (N, 9) float32, s_{i+1}; the row itself where done
    dones: np.ndarray  # (N,) bool, True at a trial's last decision


class TrialMemory:
    """Stores trials; samples them uniformly with replacement; gathers batches."""

    def __init__(self, obs_scale: tuple[float, ...], gamma: float, capacity: int = 1024) -> None:
        self._scale = np.asarray(obs_scale, dtype=np.float32)
        self._gamma = gamma
        self._rows = 0
        self._obs = np.zeros((capacity, OBS_SIZE), np.float32)
        self._actions = np.zeros(capacity, np.int64)
        self._mc = np.zeros(capacity, np.float32)
        self._rewards = np.zeros(capacity, np.float32)
        self._starts: list[int] = []
        self._lengths: list[int] = []
        self._start_arr = np.zeros(0, np.int64)
        self._length_arr = np.zeros(0, np.int64)

    def __len__(self) -> int:
        return len(self._starts)

    @property
    def n_transitions(self) -> int:
        return self._rows

    def add(self, observations: np.ndarray, actions: np.ndarray, reward: float) -> None:
        """One trial: the raw state at each decision, the action taken, and r_T."""
        obs = np.asarray(observations, dtype=np.float32)
        acts = np.asarray(actions)
        if obs.ndim != 2 or obs.shape[1] != OBS_SIZE or obs.shape[0] < 1:
            raise AgentError(f"'observations' must have shape (T, {OBS_SIZE}) with T >= 1 "
                             f"(got {obs.shape})")
        if not np.isfinite(obs).all():
            raise AgentError("'observations' must be finite (got NaN or inf)")
        if acts.shape != (obs.shape[0],):
            raise AgentError(f"'actions' must have shape ({obs.shape[0]},) to match the "
                             f"observations (got {acts.shape})")
        if not np.issubdtype(acts.dtype, np.integer) or acts.min() < 0 or acts.max() >= N_ACTIONS:
            raise AgentError(f"'actions' must be integers in 0..{N_ACTIONS - 1} (got {acts})")
        if not np.isfinite(reward):
            raise AgentError(f"'reward' must be finite (got {reward})")
        t = obs.shape[0]
        self._reserve(self._rows + t)
        rows = slice(self._rows, self._rows + t)
        self._obs[rows] = obs / self._scale
        self._actions[rows] = acts
        self._mc[rows] = mc_targets(t, float(reward), self._gamma)
        self._rewards[rows] = 0.0
        self._rewards[self._rows + t - 1] = reward
        self._starts.append(self._rows)
        self._lengths.append(t)
        self._rows += t
        self._start_arr = np.asarray(self._starts, np.int64)
        self._length_arr = np.asarray(self._lengths, np.int64)

    def sample(self, rng: np.random.Generator, k: int) -> np.ndarray:
        """k trial indices, uniform over all trials so far, with replacement."""
        if not self._starts:
            raise AgentError("cannot sample from an empty memory; add a trial first")
        return rng.integers(0, len(self._starts), size=k)

    def gather(self, trials: np.ndarray) -> Batch:
        trials = np.asarray(trials, np.int64)
        lengths = self._length_arr[trials]
        # Row r of the batch belongs to draw d: start[d] + (r - first row of draw d).
        firsts = np.cumsum(lengths) - lengths
        rows = np.repeat(self._start_arr[trials] - firsts, lengths) + np.arange(lengths.sum())
        ends = np.repeat(self._start_arr[trials] + lengths - 1, lengths)
        dones = rows == ends
        next_rows = np.where(dones, rows, rows + 1)
        return Batch(trials, rows, self._obs[rows], self._actions[rows], self._mc[rows],
                     self._rewards[rows], self._obs[next_rows], dones)

    def trial(self, j: int) -> Batch:
        """Trial j alone (for inspection and tests)."""
        return self.gather(np.array([j]))

    def state(self) -> dict[str, object]:
        n = self._rows
        return {"obs": self._obs[:n].copy(), "actions": self._actions[:n].copy(),
                "mc": self._mc[:n].copy(), "rewards": self._rewards[:n].copy(),
                "lengths": list(self._lengths)}

    def load_state(self, state: dict[str, object]) -> None:
        lengths = [int(x) for x in state["lengths"]]  # type: ignore[attr-defined]
        n = int(sum(lengths))
        self._rows = 0
        self._reserve(n)
        for name in ("obs", "actions", "mc", "rewards"):
            getattr(self, f"_{name}")[:n] = np.asarray(state[name])
        self._rows = n
        self._lengths = lengths
        self._starts = [int(s) for s in np.cumsum([0, *lengths])[:-1]]
        self._start_arr = np.asarray(self._starts, np.int64)
        self._length_arr = np.asarray(self._lengths, np.int64)

    def _reserve(self, rows: int) -> None:
        cap = self._obs.shape[0]
        if rows <= cap:
            return
        while cap < rows:
            cap *= 2
        for name in ("_obs", "_actions", "_mc", "_rewards"):
            old = getattr(self, name)
            new = np.zeros((cap, *old.shape[1:]), old.dtype)
            new[:self._rows] = old[:self._rows]
            setattr(self, name, new)

"""The learner pair: the music-unaware and music-aware DQN models trained side by side.

The paper (section III-D): "At the end of each trial a random sample of 20 trials (with
replacement) was drawn uniformly from the aggregated trial history thus far, and the two models
were trained repeatedly for 100 iterations." One sample is drawn per ``train()`` call and both
models take every gradient step on that same batch; the unaware model just never sees the music
column.

Randomness: ``seed`` is split by ``np.random.SeedSequence`` into three independent streams,
initialisation (a ``torch.Generator``), replay sampling and random actions (each an
``np.random.Generator``), so acting randomly never shifts which trials get replayed.
Bit-identical results for one seed need one torch thread (``torch.set_num_threads(1)``, which
the runner sets per worker; this package never changes it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from av_agent import checkpoint, compiled
from av_agent.config import MODELS, N_ACTIONS, OBS_SIZE, AgentConfig, AgentError
from av_agent.fast import StackedTrainer
from av_agent.memory import Batch, TrialMemory
from av_agent.network import (
    Params,
    forward,
    init_flat,
    model_index,
    state_dict,
    to_sequential,
    views,
)
from av_agent.targets import td_targets, transition_rewards


class LearnerPair:
    """Both models, their shared replay memory, optimiser state and random streams."""

    def __init__(self, config: AgentConfig, seed: int) -> None:
        if not isinstance(config, AgentConfig):
            raise AgentError(f"'config' must be an AgentConfig (got {type(config).__name__})")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise AgentError(f"'seed' must be an integer >= 0 (got {seed!r})")
        if config.kernel == "compiled":
            compiled.kernel()  # fails here, naming why, not at the first trial
        self.config = config
        self.seed = int(seed)
        init_seq, replay_seq, action_seq = np.random.SeedSequence(self.seed).spawn(3)
        gen = torch.Generator().manual_seed(int(init_seq.generate_state(1, np.uint64)[0]))
        self.replay_rng = np.random.default_rng(replay_seq)
        self.action_rng = np.random.default_rng(action_seq)
        self.memory = TrialMemory(config.obs_scale, config.gamma)
        self.trainer = StackedTrainer(init_flat(config.hidden, gen, config.shared_init),
                                      config.hidden, config.learning_rate)
        self.params: Params = self.trainer.p
        if config.kernel == "compiled" and self.trainer.flat.dtype != torch.float32:
            raise AgentError(f"kernel 'compiled' computes in float32 (torch's default dtype is "
                             f"{self.trainer.flat.dtype}); or kernel = \"torch\"")
        self._flat_np = self.trainer.flat.numpy()  # the same memory, for the compiled kernel
        self.target_flat = self.trainer.flat.clone()  # used by targets "q" and "td"
        self.target_params: Params = views(self.target_flat, config.hidden)
        self._scale = torch.tensor(config.obs_scale, dtype=torch.float32)
        # For logging: each model's MSE at the last gradient step (unaware, aware), and the
        # replay batch the last train() used.
        self.last_loss = torch.full((len(MODELS),), float("nan"))
        self.last_batch: Batch | None = None

    # --- acting -------------------------------------------------------------------------
    def random_action(self) -> int:
        """Uniform over FAST, SLOW, BRAKE (0, 1, 2), from the pair's action stream."""
        return int(self.action_rng.integers(N_ACTIONS))

    def q_values(self, obs: np.ndarray, model: str) -> np.ndarray:
        """Q-values (3,) of one raw observation (9,), or (B, 3) of a batch (B, 9)."""
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        if x.shape[-1:] != (OBS_SIZE,) or x.dim() > 2:
            raise AgentError(f"'obs' must have shape ({OBS_SIZE},) or (B, {OBS_SIZE}) "
                             f"(got {tuple(x.shape)})")
        k = model_index(model)
        normalised = (x / self._scale).reshape(-1, OBS_SIZE)
        if self.config.kernel == "compiled":
            q = compiled.q_values(self._flat_np, self.config.hidden, k, normalised.numpy())
            return q.reshape(*x.shape[:-1], N_ACTIONS)
        with torch.no_grad():
            q = forward(self.params, k, normalised)
        return q.reshape(*x.shape[:-1], N_ACTIONS).numpy().copy()

    def greedy(self, obs: np.ndarray, model: str) -> tuple[int, np.ndarray]:
        """The greedy action under ``model`` (ties go to the lower index) and its Q-values."""
        q = self.q_values(obs, model)
        if q.ndim != 1:
            raise AgentError(f"greedy() takes one observation of shape ({OBS_SIZE},)")
        return int(np.argmax(q)), q

    # --- learning -----------------------------------------------------------------------
    def add_trial(self, observations: np.ndarray, actions: np.ndarray, reward: float) -> None:
        """Store one trial: the raw state at each decision (T, 9), the actions (T,), r_T."""
        self.memory.add(observations, actions, reward)

    def train(self) -> None:
        """The paper's replay: one sample of trials, ``iterations`` steps of both models."""
        cfg = self.config
        self.fit(self.memory.gather(self.memory.sample(self.replay_rng, cfg.replay_trials)))

    def fit(self, batch: Batch) -> None:
        """``iterations`` gradient steps of both models on ``batch``."""
        cfg, trainer = self.config, self.trainer
        if cfg.kernel == "compiled":
            loss = compiled.fit(
                self._flat_np, trainer.exp_avg.numpy(), trainer.exp_avg_sq.numpy(),
                self.target_flat.numpy(), batch.obs, batch.next_obs, batch.actions,
                transition_rewards(batch, cfg.target) if cfg.target != "mc" else batch.mc_targets,
                batch.dones, hidden=cfg.hidden, iterations=cfg.iterations, steps=trainer.steps,
                target_sync=cfg.target_sync, mode=cfg.target, gamma=cfg.gamma,
                learning_rate=cfg.learning_rate)
            trainer.steps += cfg.iterations
            self.last_loss = torch.tensor(loss, dtype=torch.float32)
            self.last_batch = batch
            return
        trainer.load(batch.obs, batch.actions)
        if cfg.target == "mc":
            trainer.set_targets(torch.from_numpy(batch.mc_targets))
        for i in range(cfg.iterations):
            if cfg.target != "mc":  # "q" and "td" bootstrap from the target network
                sync = trainer.steps % cfg.target_sync == 0
                if sync:
                    self.target_flat.copy_(trainer.flat)
                if sync or i == 0:  # a new batch or a new target network: new targets
                    self._set_td_targets(batch)
            trainer.step()
        self.last_loss = trainer.last_loss()
        self.last_batch = batch

    def _set_td_targets(self, batch: Batch) -> None:
        with torch.no_grad():
            next_obs = torch.from_numpy(batch.next_obs).to(self.trainer.flat.dtype)
            next_q = self.trainer.q_of(self.target_params, next_obs)
        y = td_targets(torch.from_numpy(transition_rewards(batch, self.config.target)),
                       torch.from_numpy(batch.dones), next_q, self.config.gamma)
        self.trainer.set_targets(y)

    # --- inspection and persistence -----------------------------------------------------
    @property
    def steps(self) -> int:
        """Gradient steps taken so far (each step trains both models)."""
        return self.trainer.steps

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Both models' weights in ``nn.Sequential`` naming (``unaware.0.weight``, ...)."""
        return state_dict(self.params)

    def network(self, model: str) -> torch.nn.Sequential:
        """A stand-alone copy of one model (8 inputs unaware, 9 aware), on normalised input."""
        return to_sequential(self.params, model_index(model))

    def save(self, path: str | Path) -> None:
        """Both models, config, Adam state, memory and random streams, as one torch file."""
        checkpoint.save(self, Path(path))

    @classmethod
    def load(cls, path: str | Path) -> LearnerPair:
        return checkpoint.load(cls, Path(path))

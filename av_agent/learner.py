"""The learner pair: the music-unaware and music-aware DQN models trained side by side.

The paper (section III-D): "At the end of each trial a random sample of 20 trials (with
replacement) was drawn uniformly from the aggregated trial history thus far, and the two models
were trained repeatedly for 100 iterations." One sample is drawn per ``train()`` call and both
models take every gradient step on that same batch; the unaware model just never sees the music
column.

Randomness: ``seed`` is split by ``np.random.SeedSequence`` into three independent streams,
initialisation (a ``torch.Generator``'s draws), replay sampling and random actions (each an
``np.random.Generator``), so acting randomly never shifts which trials get replayed.
Bit-identical results for one seed need one torch thread on the torch path
(``torch.set_num_threads(1)``, which the runner sets per worker; this package never changes it).

Torch is imported only when something asks for it: the compiled kernel (the default) keeps the
pair's state in numpy arrays and draws torch's initial weights without torch
(av_agent/layout.py), so a study never pays torch's ~2 s import. ``trainer``, ``params``,
``target_flat``, ``state_dict()``, ``save()`` and the torch kernel load it, and their
tensors share the arrays' memory.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from av_agent import compiled
from av_agent.config import MODELS, N_ACTIONS, OBS_SIZE, AgentConfig, AgentError
from av_agent.layout import init_params, model_index
from av_agent.memory import Batch, TrialMemory
from av_agent.targets import td_targets, transition_rewards

if TYPE_CHECKING:
    import torch

    from av_agent.fast import StackedTrainer
    from av_agent.network import Params


class LearnerPair:
    """Both models, their shared replay memory, optimiser state and random streams."""

    def __init__(self, config: AgentConfig, seed: int) -> None:
        if not isinstance(config, AgentConfig):
            raise AgentError(f"'config' must be an AgentConfig (got {type(config).__name__})")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise AgentError(f"'seed' must be an integer >= 0 (got {seed!r})")
        if config.kernel == "compiled":
            compiled.kernel()  # fails here, naming why, not at the first trial
            torch = sys.modules.get("torch")  # loaded by the caller: its tensors are ours too
            if torch is not None and torch.get_default_dtype() != torch.float32:
                raise AgentError(f"kernel 'compiled' computes in float32 (torch's default "
                                 f"dtype is {torch.get_default_dtype()}); or kernel = \"torch\"")
        self.config = config
        self.seed = int(seed)
        init_seq, replay_seq, action_seq = np.random.SeedSequence(self.seed).spawn(3)
        init_seed = int(init_seq.generate_state(1, np.uint64)[0])
        self.replay_rng = np.random.default_rng(replay_seq)
        self.action_rng = np.random.default_rng(action_seq)
        self.memory = TrialMemory(config.obs_scale, config.gamma)
        self._scale = np.asarray(config.obs_scale, np.float32)
        self._trainer: StackedTrainer | None = None
        self._target_tensor: torch.Tensor | None = None  # torch views, made on first use
        self._target_params: Params | None = None
        if config.kernel == "compiled":
            self._flat = init_params(config.hidden, init_seed, config.shared_init)
            self._exp_avg, self._exp_avg_sq = np.zeros_like(self._flat), np.zeros_like(self._flat)
            self._steps = 0
        else:
            import torch

            from av_agent.fast import StackedTrainer
            from av_agent.network import init_flat

            gen = torch.Generator().manual_seed(init_seed)
            t = self._trainer = StackedTrainer(init_flat(config.hidden, gen, config.shared_init),
                                               config.hidden, config.learning_rate)
            self._flat, self._exp_avg, self._exp_avg_sq = (
                t.flat.numpy(), t.exp_avg.numpy(), t.exp_avg_sq.numpy())
        self._target = self._flat.copy()  # used by targets "q" and "td"
        # For logging: each model's MSE at the last gradient step (unaware, aware), a tensor
        # or the kernel's pair of floats, and the replay batch the last train() used.
        self._loss: torch.Tensor | tuple[float, float] | None = None
        self.last_batch: Batch | None = None

    def arrays(self) -> dict[str, np.ndarray]:
        """The pair's live state, ``flat``, ``target_flat``, ``exp_avg`` and ``exp_avg_sq``
        (numpy, in ``av_agent.layout``'s layout): it trains in them, so writing into them
        changes it."""
        return {"flat": self._flat, "target_flat": self._target, "exp_avg": self._exp_avg,
                "exp_avg_sq": self._exp_avg_sq}

    # --- torch views of the state (loaded on first use) ----------------------------------
    @property
    def trainer(self) -> StackedTrainer:
        """The torch trainer; with the compiled kernel, made on first use over the same
        memory, and from then on the keeper of the step count."""
        if self._trainer is None:
            import torch

            from av_agent.fast import StackedTrainer

            t = StackedTrainer(torch.from_numpy(self._flat), self.config.hidden,
                               self.config.learning_rate,
                               moments=(torch.from_numpy(self._exp_avg),
                                        torch.from_numpy(self._exp_avg_sq)))
            t.steps = self._steps
            self._trainer = t
        return self._trainer

    @property
    def params(self) -> Params:
        """Views of both models' layers (torch tensors over the flat buffer)."""
        return self.trainer.p

    @property
    def target_flat(self) -> torch.Tensor:
        """The target network's flat buffer, as a torch tensor over the same memory."""
        if self._target_tensor is None:
            import torch

            self._target_tensor = torch.from_numpy(self._target)
        return self._target_tensor

    @property
    def target_params(self) -> Params:
        if self._target_params is None:
            from av_agent.network import views

            self._target_params = views(self.target_flat, self.config.hidden)
        return self._target_params

    @property
    def last_loss(self) -> torch.Tensor:
        """Each model's MSE at the last gradient step (unaware, aware); NaN before any."""
        import torch

        if self._loss is None:
            return torch.full((len(MODELS),), math.nan)
        if isinstance(self._loss, tuple):
            return torch.tensor(self._loss, dtype=torch.float32)
        return self._loss

    # --- acting -------------------------------------------------------------------------
    def random_action(self) -> int:
        """Uniform over FAST, SLOW, BRAKE (0, 1, 2), from the pair's action stream."""
        return int(self.action_rng.integers(N_ACTIONS))

    def q_values(self, obs: np.ndarray, model: str) -> np.ndarray:
        """Q-values (3,) of one raw observation (9,), or (B, 3) of a batch (B, 9)."""
        x = np.asarray(obs, dtype=np.float32)
        if x.shape[-1:] != (OBS_SIZE,) or x.ndim > 2:
            raise AgentError(f"'obs' must have shape ({OBS_SIZE},) or (B, {OBS_SIZE}) "
                             f"(got {tuple(x.shape)})")
        k = model_index(model)
        normalised = (x / self._scale).reshape(-1, OBS_SIZE)  # float32, as torch divides
        if self.config.kernel == "compiled":
            q = compiled.q_values(self._flat, self.config.hidden, k, normalised)
            return q.reshape(*x.shape[:-1], N_ACTIONS)
        import torch

        from av_agent.network import forward

        with torch.no_grad():
            q = forward(self.params, k, torch.from_numpy(normalised))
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
        cfg = self.config
        if cfg.kernel == "compiled":
            steps = self.steps
            self._loss = compiled.fit(
                self._flat, self._exp_avg, self._exp_avg_sq, self._target, batch.obs,
                batch.next_obs, batch.actions,
                transition_rewards(batch, cfg.target) if cfg.target != "mc" else batch.mc_targets,
                batch.dones, hidden=cfg.hidden, iterations=cfg.iterations, steps=steps,
                target_sync=cfg.target_sync, mode=cfg.target, gamma=cfg.gamma,
                learning_rate=cfg.learning_rate)
            self.steps = steps + cfg.iterations
            self.last_batch = batch
            return
        import torch

        trainer = self.trainer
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
        self._loss = trainer.last_loss()
        self.last_batch = batch

    def _set_td_targets(self, batch: Batch) -> None:
        import torch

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
        return self._steps if self._trainer is None else self._trainer.steps

    @steps.setter
    def steps(self, value: int) -> None:
        if self._trainer is None:
            self._steps = value
        else:
            self._trainer.steps = value

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Both models' weights in ``nn.Sequential`` naming (``unaware.0.weight``, ...)."""
        from av_agent.network import state_dict

        return state_dict(self.params)

    def network(self, model: str) -> torch.nn.Sequential:
        """A stand-alone copy of one model (8 inputs unaware, 9 aware), on normalised input."""
        from av_agent.network import to_sequential

        return to_sequential(self.params, model_index(model))

    def save(self, path: str | Path) -> None:
        """Both models, config, Adam state, memory and random streams, as one torch file."""
        from av_agent import checkpoint

        checkpoint.save(self, Path(path))

    @classmethod
    def load(cls, path: str | Path) -> LearnerPair:
        from av_agent import checkpoint

        return checkpoint.load(cls, Path(path))

"""The configuration of a training run: one frozen dataclass drives the library and the CLI.

:class:`TrainConfig` (with its :class:`PPOHyperparams`) is what :func:`agent.rl.train.train`
takes and what ``twinagent train`` parses: the command's options are generated from these
fields (:func:`agent.cli._common.config_options`), so a default lives in one place, as in
CleanRL's ``Args``. Field ``metadata`` carries what the command line needs beyond the type:
``choices``, an integer ``range`` or a different ``flag``. This module imports neither torch
nor Stable-Baselines3.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from agent.errors import ConfigError
from agent.sim.reward import DEFAULT_GAMMA, VARIANTS, RewardParams
from agent.vlm.registry import DEFAULT_SCORER, SCORERS

__all__ = ["EXTRACTORS", "VEC_ENVS", "PPOHyperparams", "TrainConfig"]

#: Feature extractors (``agent.rl.policies.policy_kwargs``).
EXTRACTORS = ("lean", "compact", "nature")
#: Vectorised-env kinds: chosen by the core count, in-process sequential, or one process per env.
VEC_ENVS = ("auto", "dummy", "thread", "subproc")


@dataclass(frozen=True)
class PPOHyperparams:
    """PPO hyperparameters; the defaults are the FIRE-VLM paper's.

    Attributes:
        learning_rate: Adam step size.
        n_steps: Samples per rollout over all envs (SB3's ``n_steps`` is this / ``n_envs``).
        batch_size: Minibatch size.
        n_epochs: Passes over each rollout.
        gamma: Discount factor.
        gae_lambda: GAE lambda.
        clip_range: PPO clip range.
        ent_coef: Entropy coefficient.
        vf_coef: Value-loss coefficient.
        max_grad_norm: Gradient clipping norm.
    """

    learning_rate: float = field(default=3e-4, metadata={"flag": "--lr"})
    n_steps: int = 2000
    batch_size: int = 400
    n_epochs: int = 20
    gamma: float = DEFAULT_GAMMA
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.01
    vf_coef: float = 0.6
    max_grad_norm: float = 0.5


@dataclass(frozen=True)
class TrainConfig:
    """One training run.

    Attributes:
        server_url: twinserver base URL.
        twin: ``ID@VERSION`` (``latest`` allowed; pinned in ``run.json``).
        out_dir: Run folder.
        variant: Reward variant (:data:`agent.sim.reward.VARIANTS`).
        task: Task id 1..5 to train on.
        timesteps: Total env steps.
        seed: Seed of PPO, the envs and their spawn choice.
        image_size: Camera image size, pixels.
        max_episode_steps: Episode length (the paper's 4000).
        n_envs: Envs collecting the rollout together (the policy acts on all of them in one
            forward pass).
        vec: ``"subproc"`` (one process per env: the envs step in parallel), ``"thread"``
            (in-process, stepped on ``torch_threads`` threads at once, one shared scorer:
            :class:`agent.rl.vec.ThreadVecEnv`), ``"dummy"`` (in-process, one after the
            other) or ``"auto"`` (the default: ``subproc`` when the machine has more cores
            than ``n_envs``, else ``thread`` with two or more torch threads, else ``dummy``;
            on 2 cores the processes cost more than they give, docs/results.md).
        device: ``"auto"`` (CUDA when present), ``"cpu"``, ``"cuda"``.
        extractor: ``"lean"`` (default), ``"compact"`` (:mod:`agent.rl.policies`) or
            ``"nature"`` (SB3's NatureCNN).
        ppo: PPO hyperparameters.
        eval_every: Env steps between evaluations (0: no periodic evaluation).
        eval_episodes: Episodes per evaluation (cycling over the task's spawn points).
        eval_max_steps: Episode length during evaluation (``None``: ``max_episode_steps``).
        checkpoint_every: Env steps between checkpoints (0: only the final model).
        scorer: Scorer name (:data:`agent.vlm.registry.SCORERS`); a learned one by default,
            the colour heuristic is the ablation floor.
        scorer_model: The scorer's weights: a firelite folder, a CLIP folder or Hugging
            Face model id, an open_clip file (``None``: the scorer's default).
        prompt: Reward prompt: P1..P4 (the paper's four; P3 its default) or any text.
        shaping_gamma: Discount of the VLM potential shaping (``None``: PPO's gamma).
        torch_threads: Torch threads of the learner (the update and the policy's forward);
            env processes use one each.
        progress: Show a progress bar on stderr.
        tensorboard: Write TensorBoard logs under ``tb/``.
    """

    server_url: str = field(metadata={"flag": "--server"})
    twin: str
    out_dir: Path = field(metadata={"flag": "--out"})
    variant: str = field(default="vlm-final", metadata={"choices": VARIANTS})
    task: int = field(default=2, metadata={"range": (1, 5)})
    timesteps: int = 200_000
    seed: int = 0
    image_size: int = 64
    max_episode_steps: int = 4000
    n_envs: int = 4
    vec: str = field(default="auto", metadata={"choices": VEC_ENVS})
    device: str = "auto"
    extractor: str = field(default="lean", metadata={"choices": EXTRACTORS})
    ppo: PPOHyperparams = field(default_factory=PPOHyperparams)
    eval_every: int = 20_000
    eval_episodes: int = 5
    eval_max_steps: int | None = None
    checkpoint_every: int = 20_000
    scorer: str = field(default=DEFAULT_SCORER, metadata={"choices": SCORERS})
    scorer_model: str | None = None
    prompt: str = "P3"
    shaping_gamma: float | None = None
    torch_threads: int = 2
    progress: bool = True
    tensorboard: bool = True

    @property
    def resolved_vec(self) -> str:
        """The vectorised env the run uses: ``dummy``, ``thread`` or ``subproc``.

        ``auto`` is resolved by this machine's cores; one env is always ``dummy``, and
        ``thread`` with one torch thread is ``dummy`` (one thread steps one env at a time).
        """
        if self.n_envs == 1:
            return "dummy"
        vec = self.vec
        if vec == "auto":
            vec = "subproc" if (os.cpu_count() or 1) > self.n_envs else "thread"
        return "dummy" if vec == "thread" and self.torch_threads < 2 else vec

    @property
    def resolved_shaping_gamma(self) -> float:
        """The shaping discount: ``shaping_gamma``, or PPO's gamma when unset."""
        return self.ppo.gamma if self.shaping_gamma is None else self.shaping_gamma

    def reward(self) -> RewardParams:
        """The env's reward parameters: the variant's switches, prompt and shaping discount."""
        return RewardParams(prompt=self.prompt, gamma=self.resolved_shaping_gamma).with_variant(
            self.variant
        )

    def validate(self) -> None:
        """Check the settings against each other.

        Raises:
            ConfigError: With the offending parameter named.
        """
        p = self.ppo
        if self.variant not in VARIANTS:
            raise ConfigError(f"--variant {self.variant!r} is not one of {', '.join(VARIANTS)}")
        if self.extractor not in EXTRACTORS:
            raise ConfigError(f"--extractor {self.extractor!r} is not one of {EXTRACTORS}")
        if self.scorer not in SCORERS:
            raise ConfigError(f"--scorer {self.scorer!r} is not one of {', '.join(SCORERS)}")
        if self.vec not in VEC_ENVS:
            raise ConfigError(f"--vec {self.vec!r} must be one of {', '.join(VEC_ENVS)}")
        if not self.prompt.strip():
            raise ConfigError("--prompt is empty: give P1..P4 or a text")
        if self.shaping_gamma is not None and not 0.0 < self.shaping_gamma <= 1.0:
            raise ConfigError(f"--shaping-gamma {self.shaping_gamma} must be in (0, 1]")
        if not 36 <= self.image_size <= 512:
            raise ConfigError(f"--image-size {self.image_size} must be in 36..512 pixels")
        if self.n_envs < 1 or self.timesteps < 1 or self.max_episode_steps < 1:
            raise ConfigError("--n-envs, --timesteps and --max-episode-steps must be >= 1")
        if p.n_steps % self.n_envs:
            raise ConfigError(f"--n-steps {p.n_steps} must be a multiple of --n-envs {self.n_envs}")
        if p.n_steps < 2 or p.batch_size < 2 or p.n_steps % p.batch_size:
            raise ConfigError(
                f"--n-steps {p.n_steps} must be a multiple of --batch-size {p.batch_size} "
                "(both >= 2), so every minibatch is full"
            )
        if self.eval_every < 0 or self.checkpoint_every < 0 or self.eval_episodes < 1:
            raise ConfigError("--eval-every and --checkpoint-every must be >= 0, episodes >= 1")

"""PPO training of the tracking agent against a served twin (Stable-Baselines3).

:func:`train` runs SB3's PPO with :class:`~agent.rl.policies.FireTwinPolicy` (SB3's
multi-input actor-critic) on :class:`~agent.sim.env.FireTwinTrackEnv` with the FIRE-VLM paper's
hyperparameters by default (:class:`PPOHyperparams`), vectorised envs, periodic evaluation
that keeps the best checkpoint by evaluation return, resumable checkpoints, TensorBoard and
CSV logs, and a progress bar.

A run folder (``TrainConfig.out_dir``)::

    run.json                  the configuration, scorer, versions (written first, atomically)
    checkpoints/latest.zip    the newest checkpoint (what --resume continues from)
    checkpoints/ppo_<N>_steps.zip
    best/best_model.zip       best evaluation return so far (SB3 EvalCallback)
    best/evaluations.npz
    final.zip                 the model after the last step
    monitor/train_<i>.monitor.csv, monitor/eval.monitor.csv
    progress.csv              SB3's logger (losses, rollout means)
    tb/                       TensorBoard event files

Rollout size: ``PPOHyperparams.n_steps`` is the *total* rollout (the paper's 2000 samples per
update with one env); with ``n_envs`` envs each collects ``n_steps / n_envs``, so the update sees
the same batch whatever the parallelism.

Determinism: with one seed, ``vec="dummy"`` and the CPU device, two runs give the same curve
(tested); ``vec="thread"`` steps the envs to ``DummyVecEnv``'s results bit for bit (tested).
``SubprocVecEnv`` is deterministic as well (each env is seeded ``seed + i``), but GPU
updates are not bit-reproducible. A resumed run continues the policy, optimiser and step count,
not the envs' random state.
"""

from __future__ import annotations

import json
import logging
import os
import platform
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agent.errors import ConfigError
from agent.rl.config import TrainConfig
from agent.rl.heap import keep_heap
from agent.rl.policies import FireTwinPolicy, policy_kwargs
from agent.sim.env import EnvConfig, FireTwinTrackEnv
from agent.sim.reward import get_variant
from agent.vlm.registry import scorer_provenance, shared_scorer
from twinbuilder.files import atomic_path, atomic_write_text

__all__ = [
    "SpawnCycle",
    "TrainResult",
    "configure_threads",
    "make_env",
    "make_model",
    "make_vec_env",
    "resolve_device",
    "save_model_atomic",
    "train",
]

log = logging.getLogger(__name__)

#: Per-episode entries copied from the env's last ``info`` into the monitor CSV.
MONITOR_KEYS = (
    "metrics/fire_in_view_pct",
    "metrics/detection_step",
    "metrics/distance_xy_m",
)


@dataclass(frozen=True)
class TrainResult:
    """What a run produced.

    Attributes:
        out_dir: Run folder.
        final_model: ``final.zip``.
        best_model: ``best/best_model.zip`` when an evaluation ran, else ``None``.
        timesteps: Env steps done in total (including a resumed run's earlier steps).
        episode_returns: Returns of the training episodes that ended, in order.
        resumed_from: The checkpoint continued from, if any.
    """

    out_dir: Path
    final_model: Path
    best_model: Path | None
    timesteps: int
    episode_returns: tuple[float, ...]
    resumed_from: Path | None


def configure_threads(n: int = 1) -> None:
    """Make torch and the renderer use ``n`` threads, OpenMP wait passively (per process).

    On a few shared cores the default active OpenMP wait makes PPO several times slower.
    The variable only takes effect before OpenMP starts, so the CLI sets it before importing
    torch as well. With ``n >= 2`` the renderer draws the two cameras at once
    (:func:`agent.render.renderer.set_num_threads`).
    """
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    import torch

    from agent.render.renderer import set_num_threads

    torch.set_num_threads(max(int(n), 1))
    set_num_threads(max(int(n), 1))


def resolve_device(device: str) -> str:
    """``"auto"`` -> ``"cuda"`` when a CUDA device is present, else ``"cpu"``."""
    import torch

    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(f"--device {device}: no CUDA device is available here")
    return device


class SpawnCycle(gym.Wrapper[Any, Any, Any, Any]):
    """Reset to spawn points ``0, 1, 2, ...`` in turn (evaluation flies every point equally)."""

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        super().__init__(env)
        self._next = 0

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Reset at the next spawn point."""
        n = len(getattr(self.env.unwrapped, "spawns", (None,)))
        options = dict(kwargs.pop("options", None) or {})
        options.setdefault("spawn_index", self._next % n)
        self._next += 1
        return self.env.reset(options=options, **kwargs)


def make_env(
    cfg: TrainConfig,
    max_steps: int,
    monitor_file: Path | None = None,
    cycle_spawns: bool = False,
    append: bool = False,
) -> Callable[[], gym.Env[Any, Any]]:
    """A picklable factory of one monitored env of a run (for SB3's vectorised envs).

    The env gets the run's variant (reward switches and cameras), prompt, shaping discount
    (PPO's gamma unless ``shaping_gamma`` is set) and scorer. In an env process the factory
    sets one torch thread (the learner's process keeps ``torch_threads``). ``append`` keeps
    an existing monitor file (a resumed run).
    """
    from stable_baselines3.common.monitor import Monitor

    def _init() -> gym.Env[Any, Any]:
        if cfg.resolved_vec == "subproc":
            configure_threads(1)  # an env process: the scorer's forward on one thread
        env: gym.Env[Any, Any] = FireTwinTrackEnv(
            cfg.server_url,
            cfg.twin,
            variant=cfg.variant,
            config=EnvConfig(
                task=cfg.task,
                image_size=cfg.image_size,
                max_steps=max_steps,
                reward=cfg.reward(),
            ),
            scorer=shared_scorer(cfg.scorer, cfg.scorer_model),
        )
        if cycle_spawns:
            env = SpawnCycle(env)
        return Monitor(
            env,
            filename=None if monitor_file is None else str(monitor_file),
            info_keywords=MONITOR_KEYS,
            override_existing=not append,
        )

    return _init


def make_vec_env(cfg: TrainConfig, monitor_dir: Path | None = None, append: bool = False) -> Any:
    """The run's training envs: ``n_envs`` of them, in this process or one process each.

    Args:
        cfg: The run (``n_envs``, ``vec``; ``torch_threads`` threads step ``vec="thread"``).
        monitor_dir: Folder of the per-env monitor CSVs (``None``: no files).
        append: Keep existing monitor files (a resumed run).
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from agent.rl.vec import ThreadVecEnv

    factories = [
        make_env(
            cfg,
            cfg.max_episode_steps,
            monitor_file=None if monitor_dir is None else monitor_dir / f"train_{i}",
            append=append,
        )
        for i in range(cfg.n_envs)
    ]
    vec = cfg.resolved_vec
    if vec == "subproc":
        return SubprocVecEnv(factories, start_method="forkserver")
    if vec == "thread":
        return ThreadVecEnv(factories, cfg.torch_threads)
    return DummyVecEnv(factories)


def make_model(cfg: TrainConfig, vec_env: Any, device: str) -> Any:
    """A fresh SB3 PPO with the run's hyperparameters and feature extractor."""
    from stable_baselines3 import PPO

    p = cfg.ppo
    return PPO(
        FireTwinPolicy,
        vec_env,
        learning_rate=p.learning_rate,
        n_steps=p.n_steps // cfg.n_envs,
        batch_size=p.batch_size,
        n_epochs=p.n_epochs,
        gamma=p.gamma,
        gae_lambda=p.gae_lambda,
        clip_range=p.clip_range,
        ent_coef=p.ent_coef,
        vf_coef=p.vf_coef,
        max_grad_norm=p.max_grad_norm,
        policy_kwargs=policy_kwargs(cfg.extractor),
        seed=cfg.seed,
        device=device,
        verbose=0,
    )


def save_model_atomic(model: Any, path: Path) -> None:
    """``model.save`` to a temporary file in the same folder, then rename into place."""
    with atomic_path(path, suffix=".zip") as tmp:
        model.save(tmp)


def _run_metadata(cfg: TrainConfig, pinned_twin: str, device: str) -> dict[str, Any]:
    import stable_baselines3
    import torch

    from agent import __version__

    d = asdict(cfg)
    d["out_dir"] = str(cfg.out_dir)
    d["twin"] = pinned_twin
    d["twin_requested"] = cfg.twin
    d["device_resolved"] = device
    d["vec_resolved"] = cfg.resolved_vec
    d["sb3_n_steps_per_env"] = cfg.ppo.n_steps // cfg.n_envs
    d["malloc_heap_kept"] = keep_heap()
    reward = cfg.reward()
    d["prompt_text"] = reward.prompt_text
    d["shaping_gamma_resolved"] = reward.gamma
    d["cameras"] = list(get_variant(cfg.variant).cameras)
    d["scorer_provenance"] = scorer_provenance(shared_scorer(cfg.scorer, cfg.scorer_model))
    d["versions"] = {
        "firetwin": __version__,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "gymnasium": gym.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }
    d["hardware"] = {"machine": platform.machine(), "cpus": os.cpu_count()}
    return d


def _pin_twin(server_url: str, twin: str) -> str:
    """``ID@latest`` -> ``ID@X.Y.Z`` as the server resolves it now (runs record the version)."""
    from agent.client import TwinClient

    with TwinClient(server_url, twin) as client:
        return f"{client.twin_id}@{client.version}"


def _callbacks(cfg: TrainConfig, eval_env: Any, done_steps: int) -> list[Any]:
    from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

    out = cfg.out_dir
    callbacks: list[Any] = []

    class _Checkpoint(BaseCallback):
        """Save ``latest.zip`` and ``ppo_<N>_steps.zip`` every ``checkpoint_every`` steps."""

        def __init__(self, every: int) -> None:
            super().__init__()
            self.every = every
            self.next_at = (done_steps // every + 1) * every

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_at:
                self.next_at += self.every
                folder = out / "checkpoints"
                save_model_atomic(self.model, folder / f"ppo_{self.num_timesteps}_steps.zip")
                save_model_atomic(self.model, folder / "latest.zip")
            return True

    class _Progress(BaseCallback):
        """A tqdm bar over env steps on stderr."""

        def _on_training_start(self) -> None:
            from tqdm import tqdm

            self.bar = tqdm(
                total=cfg.timesteps,
                initial=done_steps,
                unit="step",
                desc=f"train {cfg.variant}",
                dynamic_ncols=True,
            )
            self.seen = self.num_timesteps

        def _on_step(self) -> bool:
            self.bar.update(self.num_timesteps - self.seen)
            self.seen = self.num_timesteps
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    if cfg.checkpoint_every:
        callbacks.append(_Checkpoint(cfg.checkpoint_every))
    if cfg.eval_every and eval_env is not None:
        callbacks.append(
            EvalCallback(
                eval_env,
                n_eval_episodes=cfg.eval_episodes,
                eval_freq=max(cfg.eval_every // cfg.n_envs, 1),
                best_model_save_path=str(out / "best"),
                log_path=str(out / "best"),
                deterministic=True,
                verbose=0,
            )
        )
    if cfg.progress:
        callbacks.append(_Progress())
    return callbacks


def _logger(out: Path, tensorboard: bool, done_steps: int) -> Any:
    """SB3 logger: ``progress.csv`` and TensorBoard files under ``tb/``.

    A run resumed at step N logs to ``progress_<N>.csv``, so the earlier log is kept.
    """
    from stable_baselines3.common.logger import CSVOutputFormat, Logger, TensorBoardOutputFormat

    name = "progress.csv" if done_steps == 0 else f"progress_{done_steps}.csv"
    formats: list[Any] = [CSVOutputFormat(str(out / name))]
    if tensorboard:
        formats.append(TensorBoardOutputFormat(str(out / "tb")))
    return Logger(folder=str(out), output_formats=formats)


def _monitor_returns(folder: Path) -> tuple[float, ...]:
    """Episode returns from the training monitor CSVs (env 0 first, then the others)."""
    out: list[float] = []
    for path in sorted(folder.glob("train_*.monitor.csv")):
        lines = path.read_text().splitlines()[2:]  # a JSON comment line, then the header
        out.extend(float(line.split(",")[0]) for line in lines if line)
    return tuple(out)


def train(cfg: TrainConfig, resume: bool = False) -> TrainResult:
    """Train PPO as configured.

    Args:
        cfg: The run.
        resume: Continue from ``checkpoints/latest.zip`` in ``cfg.out_dir`` up to
            ``cfg.timesteps`` steps in total. Without it an existing run folder is an error.

    Returns:
        The run's outputs.

    Raises:
        ConfigError: For inconsistent settings, an existing run without ``resume``, or a
            ``resume`` without a checkpoint.
    """
    cfg.validate()
    configure_threads(cfg.torch_threads)
    keep_heap()  # the update's memory reused, not faulted in afresh (agent.rl.heap)
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecTransposeImage

    out = cfg.out_dir
    run_json = out / "run.json"
    latest = out / "checkpoints" / "latest.zip"
    resumed_from: Path | None = None
    if resume:
        if not latest.is_file():
            raise ConfigError(f"--resume: no checkpoint {latest}; start a new run instead")
        resumed_from = latest
    elif run_json.exists():
        raise ConfigError(f"{run_json} exists: pass --resume to continue, or choose a new --out")
    device = resolve_device(cfg.device)
    pinned = _pin_twin(cfg.server_url, cfg.twin)
    out.mkdir(parents=True, exist_ok=True)
    (out / "monitor").mkdir(exist_ok=True)
    if not resume:
        atomic_write_text(run_json, json.dumps(_run_metadata(cfg, pinned, device), indent=2))
    run_cfg = replace(cfg, twin=pinned)

    vec_env = make_vec_env(run_cfg, out / "monitor", append=resume)
    eval_env = None
    if run_cfg.eval_every:
        # The training env gets SB3's image transpose wrapper; the eval env must match it.
        eval_env = VecTransposeImage(
            DummyVecEnv(
                [
                    make_env(
                        run_cfg,
                        run_cfg.eval_max_steps or run_cfg.max_episode_steps,
                        monitor_file=out / "monitor" / "eval",
                        cycle_spawns=True,
                        append=resume,
                    )
                ]
            )
        )
    model: Any = None
    try:
        vec_env.seed(run_cfg.seed)
        if eval_env is not None:
            eval_env.seed(run_cfg.seed + 10_000)
        if resumed_from is not None:
            model = PPO.load(str(resumed_from), env=vec_env, device=device)
            done = int(model.num_timesteps)
        else:
            model = make_model(run_cfg, vec_env, device)
            done = 0
        model.set_logger(_logger(out, run_cfg.tensorboard, done))
        remaining = run_cfg.timesteps - done
        if remaining > 0:
            model.learn(
                total_timesteps=remaining,
                callback=_callbacks(run_cfg, eval_env, done),
                reset_num_timesteps=resumed_from is None,
                tb_log_name="ppo",
            )
        final = out / "final.zip"
        save_model_atomic(model, final)
        save_model_atomic(model, latest)
        timesteps = int(model.num_timesteps)
    finally:
        if model is not None:
            model.logger.close()
        vec_env.close()
        if eval_env is not None:
            eval_env.close()
    best = out / "best" / "best_model.zip"
    log.info("trained %s for %d steps into %s", run_cfg.variant, timesteps, out)
    return TrainResult(
        out_dir=out,
        final_model=final,
        best_model=best if best.is_file() else None,
        timesteps=timesteps,
        episode_returns=_monitor_returns(out / "monitor"),
        resumed_from=resumed_from,
    )

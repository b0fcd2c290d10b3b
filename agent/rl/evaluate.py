"""Evaluation: fly a controller (a trained PPO policy or a baseline) over tasks x spawn points.

:func:`run_episodes` flies one controller in each task from each of ``runs`` spawn points (the
env draws the points once from ``spawn_seed``, so every method flies the *same* points) and
records per-step traces and the env's episode metrics. :func:`evaluate` adds the tables and
plots of :mod:`agent.rl.report` in an output folder; several methods evaluated into the same folder
share one ``episodes.csv`` and one table per task.

A PPO policy acts deterministically (the mode of its action distribution), or samples from that
distribution with its own seeded generator (``PPOController(deterministic=False)``, ``twinagent
eval --stochastic``); the env's reward is
the variant's (the checkpoint's own variant for a policy, ``vlm-final`` by default for a
baseline), so total rewards are comparable only within a variant, the other metrics across all.
"""

from __future__ import annotations

import json
import logging
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agent.client import TwinClient
from agent.errors import ConfigError
from agent.rl.baselines import Controller
from agent.rl.episodes import EpisodeTrace, TaskContext
from agent.sim.env import EnvConfig, FireTwinTrackEnv
from agent.sim.reward import DEFAULT_GAMMA, RewardParams
from agent.sim.tasks import SpawnParams
from agent.vlm.registry import DEFAULT_SCORER
from twinbuilder.files import atomic_write_text

__all__ = [
    "EvalSetup",
    "PPOController",
    "check_cameras",
    "check_image_size",
    "evaluate",
    "fly_episode",
    "load_policy",
    "parse_tasks",
    "run_episodes",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class EvalSetup:
    """Where and how to evaluate.

    Attributes:
        server_url: twinserver base URL.
        twin: ``ID@VERSION``.
        tasks: Task ids.
        runs: Spawn points per task (one episode each).
        variant: Reward variant the env scores with (and the cameras a policy observes).
        image_size: Camera image size (a policy's must match its training size).
        max_steps: Episode length (the paper's 4000).
        scorer: Scorer name (:data:`agent.vlm.registry.SCORERS`).
        scorer_model: The scorer's weights (``None``: its default).
        prompt: Reward prompt, P1..P4 or text.
        shaping_gamma: Discount of the potential shaping (a run's, or PPO's default).
        spawn_seed: Seed of the spawn points (the same for every method).
        seed: Base seed of the episodes' ``reset``.
    """

    server_url: str
    twin: str
    tasks: tuple[int, ...] = (2,)
    runs: int = 5
    variant: str = "vlm-final"
    image_size: int = 64
    max_steps: int = 4000
    scorer: str = DEFAULT_SCORER
    scorer_model: str | None = None
    prompt: str = "P3"
    shaping_gamma: float = DEFAULT_GAMMA
    spawn_seed: int = 0
    seed: int = 0

    def env_config(self, task: int) -> EnvConfig:
        """The env configuration of one task (the variant is applied by the env)."""
        return EnvConfig(
            task=task,
            image_size=self.image_size,
            max_steps=self.max_steps,
            spawn=SpawnParams(n_spawns=self.runs),
            spawn_seed=self.spawn_seed,
            reward=RewardParams(prompt=self.prompt, gamma=self.shaping_gamma),
        )


@dataclass
class PPOController:
    """A trained SB3 policy as a controller.

    By default it flies the mode of the policy's action distribution (deterministic). With
    ``deterministic=False`` it samples from the distribution, as the policy acted while it was
    trained, with its own generator: episode ``k`` since construction draws from
    ``SeedSequence([seed, k])``, so a sampled evaluation is reproducible and does not touch
    torch's or numpy's global random state.

    Attributes:
        model: The loaded ``PPO``.
        label: Name in tables and plots.
        deterministic: Fly the most likely action (else sample one).
        seed: Seed of the sampled actions.
    """

    model: Any
    label: str = "ppo"
    deterministic: bool = True
    seed: int = 0

    def __post_init__(self) -> None:
        self._episodes = 0
        self._rng = np.random.default_rng([self.seed, 0])

    @property
    def name(self) -> str:
        """The label."""
        return self.label

    def reset(self) -> None:
        """Start the next episode's action draws (feed-forward policy: nothing else)."""
        self._rng = np.random.default_rng([self.seed, self._episodes])
        self._episodes += 1

    def act(self, obs: dict[str, NDArray[Any]]) -> int:
        """The policy's most likely action, or one drawn from its distribution."""
        if self.deterministic:
            action, _ = self.model.predict(obs, deterministic=True)
            return int(action)
        import torch

        policy = self.model.policy
        policy.set_training_mode(False)
        tensor, _ = policy.obs_to_tensor(obs)
        with torch.no_grad():
            probs = policy.get_distribution(tensor).distribution.probs
        p = probs.reshape(-1).double().cpu().numpy()
        return int(self._rng.choice(p.size, p=p / p.sum()))


def load_policy(checkpoint: Path, device: str = "cpu") -> tuple[Any, dict[str, Any]]:
    """Load a PPO checkpoint and its run's ``run.json`` (when found).

    ``checkpoint`` may be a ``.zip`` or a run folder (then ``best/best_model.zip``, else
    ``final.zip``, else ``checkpoints/latest.zip``). ``run.json`` is looked for next to the zip
    and one and two folders up.

    Raises:
        ConfigError: When no checkpoint is there or it does not load.
    """
    from stable_baselines3 import PPO

    path = checkpoint
    if path.is_dir():
        for cand in ("best/best_model.zip", "final.zip", "checkpoints/latest.zip"):
            if (path / cand).is_file():
                path = path / cand
                break
        else:
            raise ConfigError(f"{checkpoint}: no best/best_model.zip, final.zip or checkpoint")
    if not path.is_file():
        raise ConfigError(f"{checkpoint}: no such checkpoint file")
    try:
        model = PPO.load(str(path), device=device)
    except (ValueError, KeyError, OSError, RuntimeError) as exc:  # zipfile.BadZipFile is OSError
        raise ConfigError(f"{path}: not a loadable SB3 PPO checkpoint ({exc})") from exc
    meta: dict[str, Any] = {}
    for folder in (path.parent, path.parent.parent, path.parent.parent.parent):
        if (folder / "run.json").is_file():
            meta = json.loads((folder / "run.json").read_text())
            break
    return model, meta


def run_episodes(
    controller: Controller,
    setup: EvalSetup,
    progress: bool = True,
    on_episode: Callable[[EpisodeTrace], None] | None = None,
) -> tuple[list[EpisodeTrace], dict[int, TaskContext]]:
    """Fly ``controller`` in every task of ``setup`` from each of its spawn points.

    Args:
        controller: What chooses the actions.
        setup: Server, twin, tasks, runs, variant, sizes.
        progress: Show a progress bar over env steps on stderr.
        on_episode: Called with each finished episode.

    Returns:
        The episodes and, per task, what the maps draw under them.
    """
    from tqdm import tqdm

    from agent.vlm.registry import shared_scorer

    traces: list[EpisodeTrace] = []
    contexts: dict[int, TaskContext] = {}
    scorer = shared_scorer(setup.scorer, setup.scorer_model)
    total = len(setup.tasks) * setup.runs * setup.max_steps
    with (
        TwinClient(setup.server_url, setup.twin) as client,
        tqdm(
            total=total,
            unit="step",
            desc=f"eval {controller.name}",
            disable=not progress,
            file=sys.stderr,
            dynamic_ncols=True,
        ) as bar,
    ):
        for task in setup.tasks:
            cfg = setup.env_config(task)
            env = FireTwinTrackEnv(
                setup.server_url,
                setup.twin,
                variant=setup.variant,
                config=cfg,
                scorer=scorer,
                client=client,
            )
            try:
                contexts[task] = TaskContext(
                    task=task,
                    grid=env.static.grid,
                    elevation_m=env.static.elevation_m,
                    arrival_time_s=env.static.arrival_time_s,
                    start_time_s=env.start_time_s,
                    end_time_s=env.start_time_s + setup.max_steps * cfg.dynamics.dt_s,
                )
                for run in range(setup.runs):
                    trace = _fly(env, controller, task, run, setup.seed + run, bar)
                    traces.append(trace)
                    if on_episode is not None:
                        on_episode(trace)
            finally:
                env.close()
    return traces, contexts


def fly_episode(
    env: FireTwinTrackEnv,
    controller: Controller,
    *,
    method: str,
    task: int,
    run: int,
    seed: int,
    spawn: int | None = None,
    on_step: Callable[[], None] | None = None,
    seed_index: int = 0,
) -> EpisodeTrace:
    """Fly one episode from a spawn point and record its trace.

    Args:
        env: The env (its task is ``task``).
        controller: Policy or baseline; ``reset`` is called first.
        method: Name recorded in the trace.
        task: Task id recorded in the trace.
        run: Run index recorded in the trace.
        seed: Seed of ``env.reset``.
        spawn: Spawn-point index (``reset(options={"spawn_index": ...})``); default ``run``.
        on_step: Called after each step (a progress bar).
        seed_index: Training seed index of the policy, recorded in the trace.

    Returns:
        The episode's trace.
    """
    spawn_index = run if spawn is None else spawn
    obs, info = env.reset(seed=seed, options={"spawn_index": spawn_index})
    controller.reset()
    xs, ys, hs = [info["x_m"]], [info["y_m"]], [info["height_agl_m"]]
    rewards: list[float] = []
    speeds: list[float] = []
    terminated = truncated = False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(controller.act(obs))
        rewards.append(float(reward))
        xs.append(info["x_m"])
        ys.append(info["y_m"])
        hs.append(info["height_agl_m"])
        speeds.append(float(np.linalg.norm(env.uav.ground_velocity_ned_mps)))
        if on_step is not None:
            on_step()
    return EpisodeTrace(
        method=method,
        task=task,
        run=run,
        metrics={k: v for k, v in info.items() if k.startswith("metrics/")},
        reward=np.asarray(rewards, dtype=np.float64),
        x_m=np.asarray(xs, dtype=np.float64),
        y_m=np.asarray(ys, dtype=np.float64),
        height_agl_m=np.asarray(hs, dtype=np.float64),
        speed_mps=np.asarray(speeds, dtype=np.float64),
        terminated=bool(terminated),
        left_grid=bool(info.get("left_grid", False)),
        seed_index=seed_index,
        spawn=spawn_index,
    )


def _fly(
    env: FireTwinTrackEnv, controller: Controller, task: int, run: int, seed: int, bar: Any
) -> EpisodeTrace:
    trace = fly_episode(
        env, controller, method=controller.name, task=task, run=run, seed=seed,
        on_step=lambda: bar.update(1),
    )  # fmt: skip
    bar.update(env.config.max_steps - len(trace.reward))
    return trace


def evaluate(
    controller: Controller,
    setup: EvalSetup,
    out_dir: Path,
    progress: bool = True,
    extra: dict[str, Any] | None = None,
) -> list[Path]:
    """Fly, then write ``episodes.csv``, ``summary.csv``, ``tables.md`` and the PNG plots.

    Rows of other methods already in ``out_dir/episodes.csv`` are kept (this method's are
    replaced), so one folder collects a comparison.

    Args:
        controller: What chooses the actions.
        setup: The evaluation.
        out_dir: Output folder (created).
        progress: Progress bar on stderr.
        extra: Recorded in ``eval_<method>.json`` (checkpoint path, run metadata).

    Returns:
        The files written.
    """
    from agent.rl import report

    if setup.runs < 1:
        raise ConfigError(f"--runs {setup.runs} must be >= 1")
    traces, contexts = run_episodes(controller, setup, progress)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = report.write_tables(out_dir, [t.row() for t in traces], replace_methods=True)
    written += report.write_plots(out_dir, traces, contexts)
    meta = {"method": controller.name, "setup": _jsonable(setup), **(extra or {})}
    path = out_dir / f"eval_{controller.name}.json"
    atomic_write_text(path, json.dumps(meta, indent=2, default=str))
    written.append(path)
    return written


def _jsonable(setup: EvalSetup) -> dict[str, Any]:
    from dataclasses import asdict

    return asdict(setup)


def parse_tasks(text: str) -> tuple[int, ...]:
    """``"all"`` -> ``(1, 2, 3, 4, 5)``; ``"2"`` or ``"1,3"`` -> those tasks.

    Raises:
        ConfigError: For anything else.
    """
    if text.strip().lower() == "all":
        return (1, 2, 3, 4, 5)
    try:
        tasks = tuple(int(t) for t in text.split(","))
    except ValueError:
        raise ConfigError(f"--task {text!r}: give 1..5, a comma list, or 'all'") from None
    if not tasks or any(t < 1 or t > 5 for t in tasks):
        raise ConfigError(f"--task {text!r}: tasks are 1..5")
    return tasks


def check_cameras(model: Any, variant: str) -> None:
    """Raise :class:`ConfigError` when the variant's cameras are not what the policy observes."""
    from agent.sim.reward import get_variant

    try:
        cameras = set(get_variant(variant).cameras)
    except ValueError as exc:
        raise ConfigError(f"--variant: {exc}") from None
    observed = {k for k in model.observation_space.spaces if k != "state"}
    if observed != cameras:
        raise ConfigError(
            f"the checkpoint observes {sorted(observed)}, variant {variant} gives "
            f"{sorted(cameras)}; evaluate it with its own variant"
        )


def check_image_size(model: Any, image_size: int) -> None:
    """Raise :class:`ConfigError` when the policy was trained on another image size."""
    spaces = model.observation_space.spaces
    space = spaces["top"] if "top" in spaces else spaces["angled"]
    trained = int(space.shape[-1] if space.shape[0] == 3 else space.shape[0])
    if trained != image_size:
        raise ConfigError(f"checkpoint expects {trained} px images, --image-size is {image_size}")

"""The train-and-evaluate protocol as a graph of Dask tasks (``python -m pipelines ablation``).

The graph::

    one twinserver per worker machine (loopback), for the run's length
    train(variant, seed)            one per variant x seed             agent.rl.train.train
      -> eval(variant, seed, task, spawn)   one per checkpoint x task x spawn point
    baseline(name, task, spawn)     one per baseline x task x spawn point
    -> report                       tables (CSV, Markdown) and PNG plots, agent.rl.report

No more trainings are in flight than the cluster has threads, each sent to a worker with a
thread no other training holds (Dask pins a task to a worker at submission, so a training
queued there behind another would wait for it while other workers fly short episodes); the next
is submitted as one finishes, and work stealing may not move it (``pipelines.pinning``: it
would take a training waiting behind a short episode to a worker busy training). An evaluation
task depends on its training task's future, so it starts as soon as that checkpoint exists, on
whichever worker is free. Every unit writes its result to the results store
(``<out>/units/*.json``; episodes as ``<out>/episodes/<unit>.npz``) and is skipped on a re-run
when its key is unchanged; a training unit whose worker died resumes from its last checkpoint
(``checkpoint_every``) or starts over. A failed training makes its evaluations fail with
``upstream training failed``; the report covers every unit that succeeded.

Seeds (docs/style.md rule 12): ``SeedSequence(seed)`` is spawned into a training and an
evaluation child; the training child is spawned once per seed index (the PPO seed is the
first 32-bit word of each grandchild); the evaluation child gives the spawn-point seed and the
episodes' reset seed, the same for every method so all fly the same spawn points. Entropy,
spawn keys and the integers are recorded in ``<out>/manifest.json``.

Report layout (as ``twinagent eval``): ``<out>/report/episodes.csv``, ``summary.csv``,
``tables.md``, ``<method>_task<N>_{reward,trajectories,altitude_speed}.png`` and
``eval_<method>.json``. A PPO method is labelled by its variant; its runs are its seeds x
spawn points (``run = seed index x n_spawns + spawn``), so the tables give mean ± std over
both.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import tempfile
import time
import uuid
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from agent.rl.baselines import BASELINES
from agent.rl.config import VEC_ENVS
from agent.sim.reward import VARIANTS
from agent.vlm.registry import DEFAULT_SCORER
from pipelines.cluster import describe, drive
from pipelines.errors import PipelineError
from pipelines.store import ResultStore, UnitRecord, stable_key, utc_now, write_json_atomic
from twinbuilder.files import atomic_open, atomic_write_text

if TYPE_CHECKING:
    from agent.rl.config import PPOHyperparams
    from agent.rl.episodes import EpisodeTrace, TaskContext

__all__ = [
    "AblationConfig",
    "AblationPlan",
    "AblationResult",
    "EvalUnit",
    "Seeds",
    "TrainUnit",
    "derive_seeds",
    "pin_twin",
    "plan_ablation",
    "results_section",
    "run_ablation",
    "run_eval_unit",
    "run_report_unit",
    "run_train_unit",
    "seeds_note",
    "write_results_doc",
]

logger = logging.getLogger(__name__)

#: The paper's six variants.
ALL_VARIANTS = VARIANTS
#: The search baselines.
ALL_BASELINES = BASELINES
#: Reward variant the env scores baselines with (as ``twinagent baseline``).
BASELINE_VARIANT = "vlm-final"


def _default_ppo() -> PPOHyperparams:
    from agent.rl.config import PPOHyperparams

    return PPOHyperparams()


@dataclass(frozen=True)
class AblationConfig:
    """The ablation to run.

    Attributes:
        twins_dir: Folder of twin packages the servers serve (same path on every host).
        twin: ``ID@VERSION`` (``latest`` is pinned at planning from ``twins_dir``).
        out_dir: Results store and report folder.
        variants: Reward variants to train.
        n_seeds: Training seeds per variant.
        variant_seeds: ``(variant, n)`` pairs: these variants train ``n`` seeds instead of
            ``n_seeds``, the first ``n`` of the same seeds (a variant added to a store later,
            on a smaller budget of time, keeps the others' seeds and episodes).
        seed: Entropy of the root ``SeedSequence``.
        train_task: Task the policies train on.
        tasks: Tasks evaluated.
        n_spawns: Spawn points per task (one episode each, per checkpoint and baseline).
        baselines: Search baselines evaluated.
        timesteps: Training env steps per run.
        max_episode_steps: Training episode length.
        eval_max_steps: Evaluation episode length.
        image_size: Camera image size, pixels.
        extractor: Feature extractor (``lean``, ``compact``, ``nature``).
        scorer: VLM scorer name (:data:`agent.vlm.registry.SCORERS`; firelite by default).
        scorer_model: The scorer's weights (``None``: its default).
        prompt: Reward prompt, P1..P4 or text.
        shaping_gamma: Discount of the potential shaping (``None``: PPO's gamma).
        ppo: PPO hyperparameters (the paper's by default).
        eval_every: Env steps between training-time evaluations (0: none; then the final
            model is evaluated).
        checkpoint_every: Env steps between checkpoints (what a lost training resumes from).
        eval_episodes: Episodes per training-time evaluation.
        device: Torch device of training (``auto``: CUDA when the worker has one).
        tensorboard: Write TensorBoard logs of each training run.
        torch_threads: Torch threads per training (1: the workers already share the cores;
            with fewer workers than cores, more threads per training use the rest).
        n_envs: Envs per training rollout (one policy forward for all of them).
        vec: ``dummy`` (the envs in the worker's process, one after the other: the workers
            already share the cores), ``thread`` (``torch_threads`` of them at once),
            ``subproc`` or ``auto`` (:class:`agent.rl.config.TrainConfig`'s ``vec``).
            Neither setting is part of a unit's key (as ``device`` is not): they are how a
            training runs, recorded in its ``run.json``. They change its numbers by float
            rounding (the update's gradient is summed over ``torch_threads`` parts), which
            PPO amplifies, so the same seed on 1 and on 2 threads trains different policies,
            as it does on another machine.
        sampled_tasks: Tasks (of ``tasks``) on which every checkpoint also flies with each
            action sampled from its policy's distribution (method ``<variant>-sampled``,
            seeded per episode), beside the most-likely-action episodes.
    """

    twins_dir: Path
    twin: str
    out_dir: Path
    variants: tuple[str, ...] = ALL_VARIANTS
    n_seeds: int = 3
    variant_seeds: tuple[tuple[str, int], ...] = ()
    seed: int = 0
    train_task: int = 2
    tasks: tuple[int, ...] = (1, 2, 3, 4, 5)
    n_spawns: int = 5
    baselines: tuple[str, ...] = ALL_BASELINES
    timesteps: int = 200_000
    max_episode_steps: int = 4000
    eval_max_steps: int = 4000
    image_size: int = 64
    extractor: str = "lean"
    scorer: str = DEFAULT_SCORER
    scorer_model: str | None = None
    prompt: str = "P3"
    shaping_gamma: float | None = None
    ppo: PPOHyperparams = field(default_factory=_default_ppo)
    eval_every: int = 20_000
    checkpoint_every: int = 20_000
    eval_episodes: int = 5
    device: str = "auto"
    tensorboard: bool = True
    torch_threads: int = 1
    n_envs: int = 4
    vec: str = "dummy"
    sampled_tasks: tuple[int, ...] = ()

    def validate(self) -> None:
        """Check the settings.

        Raises:
            PipelineError: Naming the bad setting.
        """
        bad = [v for v in self.variants if v not in ALL_VARIANTS]
        if bad or not self.variants:
            raise PipelineError(
                f"--variants {','.join(bad) or '(none)'}: choose from {', '.join(ALL_VARIANTS)}"
            )
        bad = [b for b in self.baselines if b not in ALL_BASELINES]
        if bad:
            raise PipelineError(
                f"--baselines {','.join(bad)}: choose from {', '.join(ALL_BASELINES)}"
            )
        if self.n_seeds < 1 or self.n_spawns < 1 or self.timesteps < 1:
            raise PipelineError("--seeds, --spawns and --timesteps must be >= 1")
        named = [v for v, _ in self.variant_seeds]
        for variant, n in self.variant_seeds:
            if variant not in self.variants or named.count(variant) > 1 or n < 1:
                raise PipelineError(
                    f"--variant-seeds {variant}={n}: give each of --variants "
                    f"{','.join(self.variants)} at most once, with 1 or more seeds"
                )
        if not self.tasks or any(t < 1 or t > 5 for t in (*self.tasks, self.train_task)):
            raise PipelineError("tasks are 1..5")
        if "@" not in self.twin:
            raise PipelineError(f"--twin {self.twin!r}: give ID@VERSION (latest allowed)")
        if self.torch_threads < 1:
            raise PipelineError(f"--threads {self.torch_threads}: give 1 or more")
        if self.vec not in VEC_ENVS:
            raise PipelineError(f"--vec {self.vec!r}: choose from {', '.join(VEC_ENVS)}")
        bad_tasks = [t for t in self.sampled_tasks if t not in self.tasks]
        if bad_tasks:
            raise PipelineError(
                f"--sampled-tasks {','.join(map(str, bad_tasks))}: not among the evaluated "
                f"--tasks {','.join(map(str, self.tasks))}"
            )

    def seeds_of(self, variant: str) -> int:
        """How many training seeds ``variant`` has (``variant_seeds``, else ``n_seeds``)."""
        return dict(self.variant_seeds).get(variant, self.n_seeds)


@dataclass(frozen=True)
class Seeds:
    """Seeds of an ablation, derived with ``SeedSequence.spawn``.

    Attributes:
        entropy: Root entropy.
        train: PPO seed per seed index.
        train_spawn_keys: ``spawn_key`` of each training seed's ``SeedSequence``.
        spawn_seed: Seed of the spawn points (every method flies the same).
        reset_seed: Base seed of the evaluation episodes' ``reset`` (+ spawn index).
        eval_spawn_key: ``spawn_key`` of the evaluation ``SeedSequence``.
    """

    entropy: int
    train: tuple[int, ...]
    train_spawn_keys: tuple[tuple[int, ...], ...]
    spawn_seed: int
    reset_seed: int
    eval_spawn_key: tuple[int, ...]

    def to_json(self) -> dict[str, Any]:
        """JSON-able form (for the manifest)."""
        return asdict(self)


def derive_seeds(entropy: int, n_seeds: int) -> Seeds:
    """The ablation's seeds (see the module docstring)."""
    root = np.random.SeedSequence(entropy)
    train_ss, eval_ss = root.spawn(2)
    children = train_ss.spawn(n_seeds)
    spawn_seed, reset_seed = (int(v) for v in eval_ss.generate_state(2))
    return Seeds(
        entropy=int(entropy),
        train=tuple(int(c.generate_state(1)[0]) for c in children),
        train_spawn_keys=tuple(tuple(int(k) for k in c.spawn_key) for c in children),
        spawn_seed=spawn_seed,
        reset_seed=reset_seed,
        eval_spawn_key=tuple(int(k) for k in eval_ss.spawn_key),
    )


@dataclass(frozen=True)
class TrainUnit:
    """One training run.

    Attributes:
        unit_id: ``train-<variant>-s<index>``.
        key: Unit key.
        variant: Reward variant.
        seed_index: Index of the seed.
        seed: PPO seed.
        run_dir: The training run folder.
    """

    unit_id: str
    key: str
    variant: str
    seed_index: int
    seed: int
    run_dir: Path


@dataclass(frozen=True)
class EvalUnit:
    """One evaluation episode: a checkpoint's or a baseline's, in one task, one spawn point.

    Attributes:
        unit_id: ``eval-<variant>-s<i>-t<task>-p<spawn>`` or ``baseline-<name>-t<task>-p<spawn>``.
        kind: ``eval`` or ``baseline``.
        key: Unit key (an evaluation's includes its training unit's key).
        method: Label in the tables (the variant, or the baseline's name).
        variant: Reward variant the env scores with.
        task: Task id.
        spawn: Spawn index.
        run: Run index in the tables (``seed index x n_spawns + spawn`` for a checkpoint).
        train_unit: The training unit (``None`` for a baseline).
        seed_index: The training seed index (0 for a baseline).
        sampled: The policy samples its actions (``eval-...-sampled`` units).
    """

    unit_id: str
    kind: str
    key: str
    method: str
    variant: str
    task: int
    spawn: int
    run: int
    train_unit: str | None = None
    seed_index: int = 0
    sampled: bool = False


@dataclass(frozen=True)
class AblationPlan:
    """Every unit of an ablation.

    Attributes:
        config: The ablation (twin pinned).
        seeds: Its seeds.
        train: Training units.
        evals: Evaluation and baseline units.
    """

    config: AblationConfig
    seeds: Seeds
    train: tuple[TrainUnit, ...]
    evals: tuple[EvalUnit, ...]


@dataclass(frozen=True)
class AblationResult:
    """The outcome of :func:`run_ablation`.

    Attributes:
        out_dir: Results store and report folder.
        report_dir: The report (``None`` when no evaluation succeeded).
        records: Every unit's record, by unit id (report included).
        ran: Unit ids that ran in this call (the others were done already).
        wall_s: Wall time, s.
    """

    out_dir: Path
    report_dir: Path | None
    records: dict[str, UnitRecord]
    ran: tuple[str, ...]
    wall_s: float

    @property
    def failed(self) -> tuple[str, ...]:
        """Unit ids whose record is ``failed``."""
        return tuple(u for u, r in sorted(self.records.items()) if r.status == "failed")

    @property
    def ok(self) -> bool:
        """Whether every unit succeeded."""
        return not self.failed


# ----------------------------------------------------------------------------- planning


def pin_twin(twins_dir: Path, twin: str) -> str:
    """``ID@latest`` -> ``ID@X.Y.Z`` from the packages in ``twins_dir``.

    Raises:
        PipelineError: No such twin or version there.
    """
    from twinbuilder.errors import PackageError
    from twinbuilder.package.versioned import list_packages

    twin_id, _, version = twin.partition("@")
    try:
        versions = [p.version for p in list_packages(twins_dir) if p.incident_id == twin_id]
    except PackageError as exc:
        raise PipelineError(str(exc)) from exc
    if not versions:
        raise PipelineError(f"no twin {twin_id!r} in {twins_dir}; build it first")
    if version == "latest":
        return f"{twin_id}@{versions[-1]}"
    if version not in versions:
        raise PipelineError(
            f"twin {twin_id} has no version {version} in {twins_dir} ({', '.join(versions)})"
        )
    return twin


def _shaping_gamma(cfg: AblationConfig) -> float:
    return cfg.ppo.gamma if cfg.shaping_gamma is None else cfg.shaping_gamma


def _train_params(cfg: AblationConfig) -> dict[str, Any]:
    return {
        "twin": cfg.twin,
        "task": cfg.train_task,
        "timesteps": cfg.timesteps,
        "max_episode_steps": cfg.max_episode_steps,
        "image_size": cfg.image_size,
        "extractor": cfg.extractor,
        "scorer": cfg.scorer,
        "scorer_model": cfg.scorer_model,
        "prompt": cfg.prompt,
        "shaping_gamma": cfg.shaping_gamma,
        "ppo": asdict(cfg.ppo),
        "n_envs": cfg.n_envs,
        "eval_every": cfg.eval_every,
        "checkpoint_every": cfg.checkpoint_every,
        "eval_episodes": cfg.eval_episodes,
    }


def plan_ablation(cfg: AblationConfig) -> AblationPlan:
    """Every unit of the ablation, with its key (nothing is written).

    Raises:
        PipelineError: Bad settings, or the twin is not in ``twins_dir``.
    """
    cfg.validate()
    cfg = replace(
        cfg,
        twins_dir=Path(cfg.twins_dir).resolve(),
        out_dir=Path(cfg.out_dir).resolve(),
        twin=pin_twin(Path(cfg.twins_dir), cfg.twin),
    )
    seeds = derive_seeds(cfg.seed, max(cfg.seeds_of(v) for v in cfg.variants))
    params = _train_params(cfg)
    train: list[TrainUnit] = []
    evals: list[EvalUnit] = []
    episode = {
        "twin": cfg.twin,
        "n_spawns": cfg.n_spawns,
        "spawn_seed": seeds.spawn_seed,
        "reset_seed": seeds.reset_seed,
        "max_steps": cfg.eval_max_steps,
        "image_size": cfg.image_size,
        "scorer": cfg.scorer,
        "scorer_model": cfg.scorer_model,
        "prompt": cfg.prompt,
        "shaping_gamma": _shaping_gamma(cfg),
    }
    for variant in cfg.variants:
        for i, seed in enumerate(seeds.train[: cfg.seeds_of(variant)]):
            unit_id = f"train-{variant}-s{i}"
            key = stable_key({"kind": "train", "variant": variant, "seed": seed, **params})
            train.append(TrainUnit(unit_id, key, variant, i, seed, cfg.out_dir / "runs" / unit_id))
            for task in cfg.tasks:
                for spawn in range(cfg.n_spawns):
                    for sampled in (False, True) if task in cfg.sampled_tasks else (False,):
                        material = {"kind": "eval", "train": key, "task": task, "spawn": spawn}
                        if sampled:  # the most-likely-action units keep their keys
                            material["actions"] = "sampled"
                        suffix = "-sampled" if sampled else ""
                        evals.append(
                            EvalUnit(
                                f"eval-{variant}-s{i}-t{task}-p{spawn}{suffix}",
                                "eval",
                                stable_key({**material, **episode}),
                                variant + suffix,
                                variant,
                                task,
                                spawn,
                                i * cfg.n_spawns + spawn,
                                unit_id,
                                i,
                                sampled,
                            )
                        )
    for name in cfg.baselines:
        for task in cfg.tasks:
            for spawn in range(cfg.n_spawns):
                bkey = stable_key(
                    {
                        "kind": "baseline",
                        "name": name,
                        "task": task,
                        "spawn": spawn,
                        "variant": BASELINE_VARIANT,
                        **episode,
                    }
                )
                evals.append(
                    EvalUnit(
                        f"baseline-{name}-t{task}-p{spawn}",
                        "baseline",
                        bkey,
                        name,
                        BASELINE_VARIANT,
                        task,
                        spawn,
                        spawn,
                    )
                )
    return AblationPlan(cfg, seeds, tuple(train), tuple(evals))


# ---------------------------------------------------------------------------- the tasks


def _worker() -> str | None:
    from pipelines.build import _worker_address

    return _worker_address()


def _url(servers: Mapping[str, str]) -> str:
    from pipelines.servers import server_url

    return server_url(servers)


def _failed(unit_id: str, kind: str, key: str, exc: BaseException, tick: float) -> UnitRecord:
    return UnitRecord(
        unit_id,
        kind,
        key,
        "failed",
        error=f"{type(exc).__name__}: {exc}",
        seconds=round(time.perf_counter() - tick, 3),
        worker=_worker(),
    )


def run_train_unit(
    unit: TrainUnit, cfg: AblationConfig, servers: Mapping[str, str], store_root: str
) -> UnitRecord:
    """Train one (variant, seed) with :func:`agent.rl.train.train` (a Dask task).

    An earlier attempt that left ``checkpoints/latest.zip`` is resumed; one that left a run
    folder without a checkpoint is removed first.

    Returns:
        The record (``ok`` with the checkpoint to evaluate, or ``failed``).
    """
    from agent.errors import AgentError
    from agent.rl.config import TrainConfig
    from agent.rl.train import train

    store = ResultStore(store_root)
    tick = time.perf_counter()
    resume = (unit.run_dir / "checkpoints" / "latest.zip").is_file()
    if not resume and unit.run_dir.exists():
        shutil.rmtree(unit.run_dir)
    tcfg = TrainConfig(
        server_url=_url(servers),
        twin=cfg.twin,
        out_dir=unit.run_dir,
        variant=unit.variant,
        task=cfg.train_task,
        timesteps=cfg.timesteps,
        seed=unit.seed,
        image_size=cfg.image_size,
        max_episode_steps=cfg.max_episode_steps,
        device=cfg.device,
        extractor=cfg.extractor,
        ppo=cfg.ppo,
        eval_every=cfg.eval_every,
        eval_episodes=cfg.eval_episodes,
        eval_max_steps=cfg.eval_max_steps,
        checkpoint_every=cfg.checkpoint_every,
        scorer=cfg.scorer,
        scorer_model=cfg.scorer_model,
        prompt=cfg.prompt,
        shaping_gamma=cfg.shaping_gamma,
        progress=False,
        tensorboard=cfg.tensorboard,
        torch_threads=cfg.torch_threads,
        n_envs=cfg.n_envs,
        vec=cfg.vec,
    )
    try:
        result = train(tcfg, resume=resume)
    except AgentError as exc:
        record = _failed(unit.unit_id, "train", unit.key, exc, tick)
    else:
        checkpoint = result.best_model or result.final_model
        record = UnitRecord(
            unit.unit_id,
            "train",
            unit.key,
            "ok",
            result={
                "checkpoint": str(checkpoint),
                "run_dir": str(result.out_dir),
                "timesteps": result.timesteps,
                "seed": unit.seed,
                "variant": unit.variant,
                "resumed": resume,
                "episode_returns": list(result.episode_returns),
            },
            seconds=round(time.perf_counter() - tick, 3),
            worker=_worker(),
        )
    store.put(record)
    return record


def _save_trace(trace: EpisodeTrace, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(path, "wb") as fh:
        np.savez(
            fh,
            reward=trace.reward,
            x_m=trace.x_m,
            y_m=trace.y_m,
            height_agl_m=trace.height_agl_m,
            speed_mps=trace.speed_mps,
        )


def _load_trace(record: UnitRecord) -> EpisodeTrace:
    from agent.rl.episodes import EpisodeTrace

    r = record.result
    with np.load(r["trace"]) as z:
        arrays = {k: np.asarray(z[k], dtype=np.float64) for k in z.files}
    return EpisodeTrace(
        method=str(r["method"]),
        task=int(r["task"]),
        run=int(r["run"]),
        metrics=dict(r["metrics"]),
        terminated=bool(r["terminated"]),
        left_grid=bool(r["left_grid"]),
        seed_index=int(r.get("seed_index", 0)),
        spawn=int(r.get("spawn", r["run"])),
        **arrays,
    )


def _env(cfg: AblationConfig, seeds: Seeds, url: str, task: int, variant: str) -> Any:
    from agent.rl.evaluate import EvalSetup
    from agent.sim.env import FireTwinTrackEnv
    from agent.vlm.registry import shared_scorer

    setup = EvalSetup(
        url,
        cfg.twin,
        runs=cfg.n_spawns,
        image_size=cfg.image_size,
        max_steps=cfg.eval_max_steps,
        prompt=cfg.prompt,
        shaping_gamma=_shaping_gamma(cfg),
        spawn_seed=seeds.spawn_seed,
    )
    scorer = shared_scorer(cfg.scorer, cfg.scorer_model)  # loaded once per worker
    return FireTwinTrackEnv(
        url, cfg.twin, variant=variant, config=setup.env_config(task), scorer=scorer
    )


def run_eval_unit(
    unit: EvalUnit,
    train: UnitRecord | None,
    cfg: AblationConfig,
    seeds: Seeds,
    servers: Mapping[str, str],
    store_root: str,
) -> UnitRecord:
    """Fly one evaluation episode of a checkpoint or a baseline (a Dask task).

    Args:
        unit: The episode.
        train: The training unit's record (a future's result in the graph); ``None`` for a
            baseline.
        cfg: The ablation.
        seeds: Its seeds.
        servers: ``{host: twinserver URL}``.
        store_root: The results store.

    Returns:
        The record: ``ok`` with the episode row and its trace file, or ``failed``.
    """
    from agent.errors import AgentError
    from agent.rl.baselines import make_baseline
    from agent.rl.evaluate import PPOController, fly_episode, load_policy
    from agent.rl.train import configure_threads

    store = ResultStore(store_root)
    tick = time.perf_counter()
    configure_threads(1)
    episode_seed = seeds.reset_seed + unit.spawn  # the env's reset and a policy's draws
    try:
        if unit.kind == "eval":
            if train is None or train.status != "ok":
                why = "missing" if train is None else train.error
                raise PipelineError(f"upstream training {unit.train_unit} failed: {why}")
            model, _meta = load_policy(Path(train.result["checkpoint"]), device="cpu")
            controller: Any = PPOController(
                model,
                label=unit.method,
                deterministic=not unit.sampled,
                seed=episode_seed,
            )
        else:
            controller = make_baseline(unit.method)
        env = _env(cfg, seeds, _url(servers), unit.task, unit.variant)
        try:
            trace = fly_episode(
                env,
                controller,
                method=unit.method,
                task=unit.task,
                run=unit.run,
                seed=episode_seed,
                spawn=unit.spawn,
                seed_index=unit.seed_index,
            )
        finally:
            env.close()
    except (AgentError, PipelineError) as exc:
        record = _failed(unit.unit_id, unit.kind, unit.key, exc, tick)
    else:
        trace_file = store.root / "episodes" / f"{unit.unit_id}.npz"
        _save_trace(trace, trace_file)
        record = UnitRecord(
            unit.unit_id,
            unit.kind,
            unit.key,
            "ok",
            result={
                "method": unit.method,
                "task": unit.task,
                "run": unit.run,
                "spawn": unit.spawn,
                "seed_index": unit.seed_index,
                "variant": unit.variant,
                "metrics": trace.metrics,
                "row": trace.row(),
                "terminated": trace.terminated,
                "left_grid": trace.left_grid,
                "trace": str(trace_file),
                **({"checkpoint": train.result["checkpoint"]} if train is not None else {}),
            },
            seconds=round(time.perf_counter() - tick, 3),
            worker=_worker(),
        )
    store.put(record)
    return record


def _contexts(
    cfg: AblationConfig, seeds: Seeds, url: str, tasks: Sequence[int]
) -> dict[int, TaskContext]:
    from agent.rl.episodes import TaskContext

    out: dict[int, TaskContext] = {}
    for task in tasks:
        env = _env(cfg, seeds, url, task, BASELINE_VARIANT)
        try:
            out[task] = TaskContext(
                task=task,
                grid=env.static.grid,
                elevation_m=env.static.elevation_m,
                arrival_time_s=env.static.arrival_time_s,
                start_time_s=env.start_time_s,
                end_time_s=env.start_time_s + cfg.eval_max_steps * env.config.dynamics.dt_s,
            )
        finally:
            env.close()
    return out


def _training_curves(
    store: ResultStore, cfg: AblationConfig
) -> dict[str, list[tuple[NDArray[np.float64], NDArray[np.float64]]]]:
    """Training curves from the monitor files of the store's training runs.

    Per variant, per seed: the end step of each training episode and its return.
    """
    curves: dict[str, list[tuple[NDArray[np.float64], NDArray[np.float64]]]] = {}
    for record in store.records():
        if record.kind != "train" or record.status != "ok":
            continue
        variant = str(record.result.get("variant"))
        if variant not in cfg.variants:
            continue
        monitor = Path(record.result["run_dir"]) / "monitor"
        returns: list[float] = []
        lengths: list[float] = []
        for path in sorted(monitor.glob("train_*.monitor.csv")):
            for line in path.read_text().splitlines()[2:]:
                if line:
                    r, length, *_ = line.split(",")
                    returns.append(float(r))
                    lengths.append(float(length))
        if returns:
            ends = np.cumsum(np.asarray(lengths, dtype=np.float64))
            curves.setdefault(variant, []).append((ends, np.asarray(returns, dtype=np.float64)))
    return curves


def run_report_unit(
    records: Sequence[UnitRecord],
    key: str,
    cfg: AblationConfig,
    seeds: Seeds,
    servers: Mapping[str, str],
    store_root: str,
) -> UnitRecord:
    """Write the report from every successful episode (a Dask task).

    The report is written into a temporary folder beside ``<out>/report`` and swapped in, so
    a reader sees the old report or the new one, never half of one.
    """
    from agent.rl import report

    store = ResultStore(store_root)
    tick = time.perf_counter()
    episodes = [r for r in records if r.status == "ok" and r.kind in ("eval", "baseline")]
    episodes = sorted(episodes, key=lambda r: r.unit_id)
    traces = [_load_trace(r) for r in episodes]
    contexts = _contexts(cfg, seeds, _url(servers), sorted({t.task for t in traces}))
    final = store.root / "report"
    tmp = Path(tempfile.mkdtemp(prefix=".report.tmp-", dir=store.root))
    try:
        rows = [t.row() for t in traces]
        written = report.write_tables(tmp, rows, replace_methods=True)
        written += report.write_seed_tables(tmp, rows)
        trained = [row for row, r in zip(rows, episodes, strict=True) if r.kind == "eval"]
        written += report.write_paired_tables(tmp, trained)
        written += report.write_plots(tmp, traces, contexts)
        curves = _training_curves(store, cfg)
        if curves:
            written.append(report.plot_training_curves(curves, tmp / "training_curves.png"))
        by_method: dict[str, list[UnitRecord]] = {}
        for r in episodes:
            by_method.setdefault(str(r.result["method"]), []).append(r)
        for method, group in sorted(by_method.items()):
            meta = {
                "method": method,
                "kind": group[0].kind,
                "variant": group[0].result["variant"],
                "twin": cfg.twin,
                "tasks": sorted({int(r.result["task"]) for r in group}),
                "episodes": len(group),
                "checkpoints": sorted(
                    {str(r.result.get("checkpoint")) for r in group if r.result.get("checkpoint")}
                ),
                "seeds": seeds.to_json(),
            }
            path = tmp / f"eval_{method}.json"
            atomic_write_text(path, json.dumps(meta, indent=2))
            written.append(path)
        old = store.root / f".report.old-{uuid.uuid4().hex[:8]}"
        if final.exists():
            os.replace(final, old)
        os.replace(tmp, final)
        shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    record = UnitRecord(
        "report",
        "report",
        key,
        "ok",
        result={
            "report_dir": str(final),
            "files": sorted(p.name for p in written),
            "episodes": len(traces),
        },
        seconds=round(time.perf_counter() - tick, 3),
        worker=_worker(),
    )
    store.put(record)
    return record


# ------------------------------------------------------------------------------ the run


def _manifest(plan: AblationPlan, client: Any, previous: Mapping[str, Any]) -> dict[str, Any]:
    from pipelines import __version__

    cfg = plan.config
    return {
        "kind": "ablation",
        "pipelines_version": __version__,
        "created": previous.get("created", utc_now()),
        "config": {
            **{k: v for k, v in asdict(cfg).items() if k != "ppo"},
            "ppo": asdict(cfg.ppo),
        },
        "seeds": plan.seeds.to_json(),
        "cluster": describe(client),
        "units_planned": {
            "train": len(plan.train),
            "eval": sum(u.kind == "eval" for u in plan.evals),
            "baseline": sum(u.kind == "baseline" for u in plan.evals),
        },
        "runs": list(previous.get("runs", [])),
    }


def run_ablation(
    cfg: AblationConfig,
    client: Any,
    *,
    progress: bool = True,
    on_record: Callable[[UnitRecord], None] | None = None,
) -> AblationResult:
    """Run the ablation graph on the client's cluster (see the module docstring).

    Args:
        cfg: The ablation.
        client: A ``distributed.Client``.
        progress: Progress bar on stderr.
        on_record: Called with each unit record as it arrives.

    Returns:
        Every unit's record, the report folder, what ran.

    Raises:
        PipelineError: Bad settings or no twin; a per-machine server that does not start.
    """
    from pipelines.servers import serve_per_host

    tick = time.perf_counter()
    plan = plan_ablation(cfg)
    cfg = plan.config
    store = ResultStore(cfg.out_dir)
    manifest = _manifest(plan, client, store.read_manifest() or {})
    records: dict[str, UnitRecord] = {}
    todo_train = []
    for unit in plan.train:
        rec = store.get(unit.unit_id)
        if rec is not None and rec.status == "ok" and rec.key == unit.key:
            records[unit.unit_id] = rec
        else:
            todo_train.append(unit)
    todo_eval = []
    for eunit in plan.evals:
        rec = store.get(eunit.unit_id)
        if rec is not None and rec.status == "ok" and rec.key == eunit.key:
            records[eunit.unit_id] = rec
        else:
            todo_eval.append(eunit)
    episode_keys = sorted(u.key for u in plan.evals)
    report_key = stable_key({"kind": "report", "episodes": episode_keys})
    report_rec = store.get("report")
    report_done = (
        report_rec is not None
        and report_rec.status == "ok"
        and report_rec.key == report_key
        and not todo_eval
        and (cfg.out_dir / "report" / "tables.md").is_file()
    )
    ran: list[str] = []
    manifest["runs"].append({"started": utc_now(), "submitted": len(todo_train) + len(todo_eval)})
    store.write_manifest(manifest)
    if not todo_train and not todo_eval and report_done and report_rec is not None:
        records["report"] = report_rec
        return AblationResult(cfg.out_dir, cfg.out_dir / "report", records, (), 0.0)

    from pipelines.pinning import pinned  # imports distributed

    with (
        serve_per_host(client, cfg.twins_dir, cfg.out_dir / "servers") as handles,
        pinned(client, "train-"),  # a training stays on the worker it is sent to
    ):
        urls = {host: h.url for host, h in handles.items()}
        manifest["servers"] = {host: {"url": h.url, "pid": h.pid} for host, h in handles.items()}
        nonce = uuid.uuid4().hex[:8]
        root = str(store.root)
        futures: dict[Any, tuple[str, str, str]] = {}
        train_futures: dict[str, Any] = {}
        waiting = list(todo_train)
        placed: dict[str, str] = {}  # training unit -> the worker it was sent to
        evals_of: dict[str, list[EvalUnit]] = {}
        for eunit in todo_eval:
            evals_of.setdefault(eunit.train_unit or "", []).append(eunit)

        def submit_evals(upstream_id: str, upstream: Any) -> dict[Any, tuple[str, str, str]]:
            submitted = {}
            for eunit in evals_of.pop(upstream_id, []):
                fut = client.submit(
                    run_eval_unit,
                    eunit,
                    upstream,
                    cfg,
                    plan.seeds,
                    urls,
                    root,
                    key=f"{eunit.unit_id}-{nonce}",
                    pure=False,
                    retries=1,
                )
                submitted[fut] = (eunit.unit_id, eunit.kind, eunit.key)
            return submitted

        def submit_trainings() -> dict[Any, tuple[str, str, str]]:
            # As many as there are threads no training holds, each to such a worker (the
            # module docstring says why); called again as units finish or workers join.
            submitted: dict[Any, tuple[str, str, str]] = {}
            room = dict(client.nthreads())
            for unit_id, fut in train_futures.items():
                if not fut.done() and placed.get(unit_id) in room:
                    room[placed[unit_id]] -= 1
            while waiting and (not room or max(room.values()) > 0):
                unit = waiting.pop(0)
                worker = max(room, key=room.__getitem__) if room else None  # None: no worker yet
                if worker is not None:
                    room[worker] -= 1
                fut = client.submit(
                    run_train_unit,
                    unit,
                    cfg,
                    urls,
                    root,
                    key=f"{unit.unit_id}-{nonce}",
                    pure=False,
                    priority=10,
                    retries=1,
                    workers=None if worker is None else [worker],
                    allow_other_workers=worker is not None,  # a lost worker's runs elsewhere
                )
                train_futures[unit.unit_id] = fut
                if worker is not None:
                    placed[unit.unit_id] = worker
                submitted[fut] = (unit.unit_id, "train", unit.key)
                submitted.update(submit_evals(unit.unit_id, fut))
            return submitted

        def refill(record: UnitRecord) -> dict[Any, tuple[str, str, str]]:
            return submit_trainings() if waiting else {}

        to_train = {u.unit_id for u in todo_train}
        for upstream_id in list(evals_of):  # baselines, and checkpoints trained earlier
            if upstream_id not in to_train:
                futures.update(submit_evals(upstream_id, records.get(upstream_id)))
        futures.update(submit_trainings())
        for rec in drive(
            client,
            futures,
            store,
            label="ablation",
            progress=progress,
            on_record=on_record,
            refill=refill,
            total=len(todo_train) + len(todo_eval),
        ):
            records[rec.unit_id] = rec
            ran.append(rec.unit_id)
        episodes = [records[u.unit_id] for u in plan.evals if u.unit_id in records]
        report_dir: Path | None = None
        if any(r.status == "ok" for r in episodes):
            fut = client.submit(
                run_report_unit,
                episodes,
                report_key,
                cfg,
                plan.seeds,
                urls,
                root,
                key=f"report-{nonce}",
                pure=False,
                retries=1,
            )
            (rep,) = drive(
                client,
                {fut: ("report", "report", report_key)},
                store,
                label="report",
                progress=progress,
                on_record=on_record,
            )
            records["report"] = rep
            ran.append("report")
            if rep.status == "ok":
                report_dir = Path(rep.result["report_dir"])
        store.write_manifest(manifest)
    write_json_atomic(cfg.out_dir / "seeds.json", plan.seeds.to_json())
    return AblationResult(
        cfg.out_dir, report_dir, records, tuple(ran), round(time.perf_counter() - tick, 3)
    )


#: Markers of the section of docs/results.md that :func:`write_results_doc` owns.
RESULTS_BEGIN = "<!-- ablation-results:begin (written from the results store; do not edit) -->"
RESULTS_END = "<!-- ablation-results:end -->"


def seeds_note(variant_seeds: Sequence[Sequence[Any]]) -> str:
    """The heading's note on variants with fewer seeds: ``" (vlm-top: 3, vlm-angled: 1)"``."""
    if not variant_seeds:
        return ""
    return " (" + ", ".join(f"{v}: {n}" for v, n in variant_seeds) + ")"


def results_section(out_dir: Path, command: str = "") -> str:
    """The Markdown section on an ablation, from its results store (report and manifest).

    Raises:
        PipelineError: The store has no report yet.
    """
    out = Path(out_dir)
    tables = out / "report" / "tables_ci.md"
    manifest = ResultStore(out).read_manifest()
    if manifest is None or not tables.is_file():
        raise PipelineError(f"{out} holds no ablation report; run the ablation first")
    cfg = manifest["config"]
    store = ResultStore(out)
    records = list(store.records())
    train = [r for r in records if r.kind == "train" and r.status == "ok"]
    episodes = [r for r in records if r.kind in ("eval", "baseline") and r.status == "ok"]
    failed = [r.unit_id for r in records if r.status == "failed"]
    train_s = sum(r.seconds for r in train)
    eval_s = sum(r.seconds for r in episodes)
    runs = manifest.get("runs", [])
    lines = [
        RESULTS_BEGIN,
        "",
        f"## Reduced protocol: {len(cfg['variants'])} variants x {cfg['n_seeds']} seeds"
        + seeds_note(cfg.get("variant_seeds", ()))
        + f", {cfg['timesteps']:,} PPO steps, tasks {', '.join(map(str, cfg['tasks']))}",
        "",
        f"- Twin `{cfg['twin']}`; trained on task {cfg['train_task']}; scorer `{cfg['scorer']}`"
        f", prompt {cfg['prompt']}; extractor `{cfg['extractor']}`; PPO "
        + ", ".join(f"{k} {v}" for k, v in cfg["ppo"].items())
        + ".",
        f"- Evaluation: {cfg['n_spawns']} spawn points per task (the same for every method), "
        f"{cfg['eval_max_steps']}-step episodes; baselines "
        + (", ".join(cfg["baselines"]) or "none")
        + "; a policy flies its most likely action"
        + (
            f", and as `<variant>-sampled` on task(s) "
            f"{', '.join(map(str, cfg['sampled_tasks']))} each action drawn from its "
            "distribution (seeded per episode)"
            if cfg.get("sampled_tasks")
            else ""
        )
        + ".",
        f"- Units: {len(train)} trainings ({train_s / 3600:.2f} unit-hours), {len(episodes)} "
        f"episodes ({eval_s / 3600:.2f} unit-hours)"
        + (f"; failed: {', '.join(failed)}" if failed else "; none failed")
        + f"; {len(runs)} invocation(s) of the command; each training on "
        f"{cfg.get('torch_threads', 1)} torch thread(s), envs `{cfg.get('vec', 'dummy')}`.",
        f"- Seeds: root entropy {manifest['seeds']['entropy']}, PPO seeds "
        f"{', '.join(map(str, manifest['seeds']['train']))}.",
    ]
    if command:
        lines += ["", "```bash", command, "```"]
    lines += ["", tables.read_text().strip(), ""]
    paired = out / "report" / "tables_paired.md"
    if paired.is_file():  # a store reported before it was written has none
        lines += [
            "### Seed by seed, and each variant paired with `base`",
            "",
            paired.read_text().strip(),
            "",
        ]
    figures = sorted(p.name for p in (out / "report").glob("*.png"))
    shown = out / "report"
    if shown.is_absolute() and shown.is_relative_to(Path.cwd()):
        shown = shown.relative_to(Path.cwd())  # as the command's --out was given, usually
    if figures:
        lines += [
            f"Figures in `{shown}`: `training_curves.png` (reward curves) and per "
            "method and task `<method>_task<N>_{reward,trajectories,altitude_speed}.png` "
            f"({len(figures)} files).",
            "",
        ]
    lines.append(RESULTS_END)
    return "\n".join(lines) + "\n"


def write_results_doc(out_dir: Path, doc: Path, command: str = "") -> Path:
    """Write :func:`results_section` into ``doc`` between its markers (appended if absent)."""
    section = results_section(out_dir, command)
    text = doc.read_text() if doc.is_file() else ""
    if RESULTS_BEGIN in text and RESULTS_END in text:
        head, rest = text.split(RESULTS_BEGIN, 1)
        tail = rest.split(RESULTS_END, 1)[1]
        text = head + section.rstrip("\n") + tail
    else:
        text = text.rstrip("\n") + ("\n\n" if text else "") + section
    atomic_write_text(doc, text)
    return doc

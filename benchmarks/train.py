"""Benchmark: PPO training throughput end to end, today's loop against the faster one and a floor.

Measures env steps per second of ``PPO.learn`` at the paper's PPO settings (n_steps 2000,
batch 400, 20 epochs) in one run, one configuration after the other, against one live
``twinserver`` on loopback (a test twin built here, or ``--server``/``--twin``):

* ``floor``: an env with the tracking env's exact spaces whose observations come from a
  pre-drawn pool (it costs nothing), one env, the compact CNN, one torch thread: PPO itself
  (rollout bookkeeping + the update), the floor of the issue; ``floor, after learner``: the
  same free env under the ``after`` learner (four envs, lean CNN, two threads), the ceiling of
  ``after``;
* ``before``: the loop as it was: ``FireTwinTrackEnv`` (both cameras), one env in-process
  (``DummyVecEnv``), the compact CNN, one torch thread;
* ``after``: the faster loop (``TrainConfig``'s defaults): the lean CNN
  (``agent.rl.policies.LeanExtractor``), two threads in the learner (the update on two torch
  threads, the rollout's small policy forwards on one, ``agent.rl.policies.FireTwinPolicy``),
  four envs, in-process, stepped two at a time on two threads (``agent.rl.vec.ThreadVecEnv``,
  each rendering and scoring on one thread; the policy acts on the four in one forward pass,
  one shared scorer): what ``vec="auto"`` picks with no more cores than envs;
* ``after/dummy``: the same with the four envs stepped one after the other (SB3's
  ``DummyVecEnv``; the scorer on the learner's two threads, the two cameras rendered at once,
  ``agent.render.renderer.set_num_threads``); the Dask ablation's workers run it so, with one
  thread each;
* ``after/subproc``: the same with the four envs in four processes (``SubprocVecEnv``),
  what ``vec="auto"`` picks on a machine with more cores than envs.

* ``after@glibc``: ``after`` in a subprocess of this script that leaves glibc's malloc
  as it starts (``--glibc-malloc``), where every other configuration of this process runs
  with :func:`agent.rl.heap.keep_heap`, as ``agent.rl.train.train`` does: the memory an
  update frees is kept for the next instead of faulting in afresh. It uses this run's server
  (whose CPU it does not count).

* ``dask``: the Dask ablation's training loop where it runs, in a worker of a one-worker local
  cluster (``pipelines.cluster.connect``): the four envs one after the other, one torch
  thread (``python -m pipelines ablation``'s defaults); ``dask-threads``: the same with
  ``--threads 2 --vec thread`` (the ``after`` loop); their baselines, each in a worker
  started with one entry of Dask's own config that ``connect`` changes (docs/pipelines.md):
  ``dask@nanny-malloc`` and ``dask-threads@nanny-malloc`` with the nanny's environment
  (``MALLOC_TRIM_THRESHOLD_=65536``, which ``connect`` unsets), ``dask@profiler`` and
  ``dask-threads@profiler`` with Dask's statistical profiler on (``connect`` turns it off).

``base`` and ``vlm-final`` each, with the same scorer (``--scorer``, default the training
default ``firelite``). ``before`` runs today's env; the code as it was when the throughput
target was set is measured too, in the same run:

* ``before@a5c726c``: that revision (``--before-rev``; the last commit before the faster loop)
  exported with ``git archive`` into ``.bench/before-<rev>/`` and its own
  ``benchmarks/train.py`` run there in a subprocess (after a short warm-up run that fills its
  numba cache, when that cache is not there yet): its floor, ``base`` and ``vlm-final``, each
  its own env and loop (one env, the compact CNN, one torch thread). Its ``vlm-final``
  scores with the colour heuristic, that code's only default: compare it with a run of this
  script with ``--scorer heuristic``.

Every figure is steps per wall-clock second and per CPU-second (this process, its env
processes and the server), and the ratio to the floor and to ``before`` of
the same variant. The machine load is printed before and after: on a shared box wall-clock
figures move with it, per-CPU-second ones much less.

``--repeat N`` runs N rounds over the configurations, one after the other, and prints the
median of each rate and of each round's ratio to ``before``: on a shared box one round's
figures move by 10 % or more.

Run: ``python benchmarks/train.py [--timesteps 4000] [--scorer firelite] [--shape 120]
[--only before,after] [--repeat 3] [--before-rev a5c726c|none]``.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import io
import os
import platform
import re
import subprocess
import sys
import tarfile
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("NUMBA_CACHE_DIR", str(ROOT / ".numba_cache"))
sys.path.insert(0, str(ROOT))  # the tests' helpers (tests.helpers) for the test twin

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from gymnasium import spaces  # noqa: E402

from agent.rl.config import PPOHyperparams, TrainConfig  # noqa: E402
from agent.rl.heap import keep_heap  # noqa: E402
from agent.rl.train import configure_threads, make_env, make_model, make_vec_env  # noqa: E402
from pipelines.cluster import (  # noqa: E402
    LOCAL_WORKER_CONFIG,
    NANNY_MALLOC_KEY,
    WORKER_PROFILER_KEY,
)


class DummyTrackEnv(gym.Env):  # type: ignore[type-arg,unused-ignore]
    """The tracking env's spaces with free observations (a pool drawn once)."""

    def __init__(self, size: int = 64, max_steps: int = 4000, pool: int = 64) -> None:
        image = spaces.Box(0, 255, (size, size, 3), np.uint8)
        self.observation_space = spaces.Dict(
            {"top": image, "angled": image, "state": spaces.Box(-1e4, 1e4, (10,), np.float32)}
        )
        self.action_space = spaces.Discrete(7)
        rng = np.random.default_rng(0)
        self._pool = [
            {
                "top": rng.integers(0, 256, (size, size, 3), dtype=np.uint8),
                "angled": rng.integers(0, 256, (size, size, 3), dtype=np.uint8),
                "state": rng.normal(size=10).astype(np.float32),
            }
            for _ in range(pool)
        ]
        self._t = 0
        self._max = max_steps

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        super().reset(seed=seed)
        self._t = 0
        return self._pool[0], {}

    def step(self, action: Any) -> Any:
        self._t += 1
        return self._pool[self._t % len(self._pool)], 0.0, False, self._t >= self._max, {}


def _proc_cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process (Linux /proc), 0 elsewhere."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return 0.0


def _load() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "n/a"


@contextlib.contextmanager
def _served(shape: int) -> Iterator[tuple[str, str, int]]:
    """A test twin with height-resolved winds, served by a real ``twinserver serve``."""
    from tests.helpers.live_server import serving
    from tests.helpers.twin_factory import make_test_twin
    from twinbuilder.package.versioned import write_package

    with tempfile.TemporaryDirectory(prefix="firetwin-bench-train-") as tmp:
        twins = Path(tmp) / "twins"
        write_package(make_test_twin(3, shape=(shape, shape), wind_3d=True), twins, version="1.0.0")
        with serving(twins, log=Path(tmp) / "server.log") as live:
            yield live.url, "test_fire@latest", live.process.pid


def _learn(model: Any, env: Any, timesteps: int, server_pid: int) -> dict[str, float]:
    workers = [p.pid for p in getattr(env, "processes", [])]
    cpu0 = time.process_time() + sum(_proc_cpu_s(p) for p in (server_pid, *workers) if p)
    t0 = time.perf_counter()
    model.learn(total_timesteps=timesteps)
    wall = time.perf_counter() - t0
    cpu1 = time.process_time() + sum(_proc_cpu_s(p) for p in (server_pid, *workers) if p)
    env.close()
    return {"wall": timesteps / wall, "cpu": timesteps / max(cpu1 - cpu0, 1e-9)}


#: ``--glibc-malloc``: no :func:`agent.rl.heap.keep_heap` in this process.
GLIBC_MALLOC = False


def _setup(threads: int) -> None:
    configure_threads(threads)
    if not GLIBC_MALLOC:
        keep_heap()


def bench_config(cfg: TrainConfig, timesteps: int, server_pid: int) -> dict[str, float]:
    _setup(cfg.torch_threads)
    env = make_vec_env(cfg)
    model = make_model(cfg, env, "cpu")
    return _learn(model, env, timesteps, server_pid)


def bench_floor(cfg: TrainConfig, timesteps: int) -> dict[str, float]:
    from stable_baselines3.common.vec_env import DummyVecEnv

    _setup(cfg.torch_threads)
    env = DummyVecEnv([DummyTrackEnv] * cfg.n_envs)
    return _learn(make_model(cfg, env, "cpu"), env, timesteps, 0)


#: The ``@`` baselines of the Dask configurations: a worker started with one entry of
#: ``pipelines.cluster.LOCAL_WORKER_CONFIG`` back at Dask's own default.
DASK_DEFAULTS = {"nanny-malloc": (NANNY_MALLOC_KEY, 65536), "profiler": (WORKER_PROFILER_KEY, True)}


@contextlib.contextmanager
def _dask_default_client(entry: str) -> Iterator[Any]:
    """A client of a one-worker local cluster started with ``connect``'s config but for one
    entry at Dask's default (``DASK_DEFAULTS``). The nanny also leaves its environment entries
    (``MALLOC_TRIM_THRESHOLD_``) in this process's ``os.environ``: put back afterwards, so that
    later workers do not inherit them."""
    import importlib

    import dask

    dist: Any = importlib.import_module("distributed")  # untyped: its annotations fail strict
    key, value = DASK_DEFAULTS[entry]
    variable = NANNY_MALLOC_KEY.rsplit(".", 1)[1]
    ours = os.environ.get(variable)
    try:
        with dask.config.set({**LOCAL_WORKER_CONFIG, key: value}):
            cluster = dist.LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=":0")
        with contextlib.closing(cluster), dist.Client(cluster) as client:
            yield client
    finally:
        if ours is None:
            os.environ.pop(variable, None)
        else:
            os.environ[variable] = ours


def bench_in_dask(
    cfg: TrainConfig, timesteps: int, server_pid: int, default: str | None
) -> dict[str, float]:
    """:func:`bench_config` in the worker of a one-worker local Dask cluster.

    ``default``: a key of ``DASK_DEFAULTS``, the worker started with that entry of Dask's
    own config instead of ``pipelines.cluster.connect``'s; ``None``: ``connect``'s worker.
    """
    from pipelines.cluster import connect

    ctx = _dask_default_client(default) if default else connect(n_workers=1)
    with ctx as client:
        return dict(client.submit(bench_config, cfg, timesteps, server_pid).result())


#: The code as it was when the throughput target was set: the last commit before the faster loop.
BEFORE_REV = "a5c726c"
_REV_LINE = re.compile(r"^(dummy|base|vlm-final)\s*:\s*([\d.]+) steps/s wall,\s*([\d.]+) per CPU-s")


def bench_revision(rev: str, timesteps: int) -> dict[str, dict[str, float]]:
    """A revision's own ``benchmarks/train.py``, run from an export of it in a subprocess.

    Returns ``{"floor@REV": rates, "before@REV/base": ..., "before@REV/vlm-final": ...}``.

    Raises:
        RuntimeError: When the revision cannot be exported or its benchmark fails.
    """
    tree = ROOT / ".bench" / f"before-{rev}"
    script = tree / "benchmarks" / "train.py"
    if not script.exists():
        export = subprocess.run(
            ["git", "-C", str(ROOT), "archive", "--format=tar", rev], capture_output=True
        )
        if export.returncode:
            raise RuntimeError(f"git archive {rev}: {export.stderr.decode().strip()}")
        tree.mkdir(parents=True, exist_ok=True)
        with tarfile.open(fileobj=io.BytesIO(export.stdout)) as tar:
            tar.extractall(tree, filter="data")
    env = {**os.environ, "PYTHONPATH": str(tree)}  # its packages, not this checkout's
    env.pop("NUMBA_CACHE_DIR", None)  # its own cache, under its tree
    warm = ["--timesteps", "16", "--n-steps", "16", "--batch-size", "16", "--n-epochs", "1"]
    runs = [["--timesteps", str(timesteps)]]
    if not (tree / ".numba_cache").is_dir():  # its kernels compiled once, outside the timing
        runs.insert(0, warm)
    label = f"{rev}'s benchmarks/train.py"
    for argv in runs:
        stdout = _run_script([str(script), *argv], tree, env, label)
    return _figures(
        stdout,
        _REV_LINE,
        lambda m: f"floor@{rev}" if m == "dummy" else f"before@{rev}/{m}",
        3,
        label,
    )


def _run_script(argv: list[str], cwd: Path, env: dict[str, str] | None, label: str) -> str:
    """``python ARGV`` in ``cwd``; its stdout.

    Raises:
        RuntimeError: Naming ``label`` and the last line of its stderr, when it fails.
    """
    run = subprocess.run([sys.executable, *argv], cwd=cwd, env=env, capture_output=True, text=True)
    if run.returncode:
        tail = (run.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"{label} failed: {tail}")
    return run.stdout


def _figures(
    stdout: str, line: re.Pattern[str], name: Callable[[str], str], count: int, label: str
) -> dict[str, dict[str, float]]:
    """``{name(group 1): {"wall": group 2, "cpu": group 3}}`` from the lines ``line`` matches.

    Raises:
        RuntimeError: When there are not ``count`` of them.
    """
    out = {}
    for text in stdout.splitlines():
        m = line.match(text)
        if m:
            out[name(m[1])] = {"wall": float(m[2]), "cpu": float(m[3])}
    if len(out) != count:
        raise RuntimeError(f"{label} printed no figures: {stdout!r}")
    return out


_AFTER_LINE = re.compile(
    r"^after/(base|vlm-final)\s*:\s*([\d.]+) steps/s wall,\s*([\d.]+) per CPU-s"
)


def bench_glibc_malloc(
    url: str, twin: str, args: argparse.Namespace
) -> dict[str, dict[str, float]]:
    """``after`` (both variants) in a subprocess of this script with ``--glibc-malloc``.

    Raises:
        RuntimeError: When it fails or prints no figures.
    """
    argv = [
        __file__, "--only", "after", "--before-rev", "none", "--glibc-malloc",
        "--server", url, "--twin", twin, "--timesteps", str(args.timesteps),
        "--scorer", args.scorer, "--task", str(args.task),
    ]  # fmt: skip
    label = "--glibc-malloc run"
    stdout = _run_script(argv, ROOT, None, label)
    return _figures(stdout, _AFTER_LINE, lambda m: f"after@glibc/{m}", 2, label)


def _priors(name: str, rev: str) -> list[str]:
    """The configurations a line is compared with: for ``after``, ``before`` of its variant
    and the old revision's; for ``dask`` and ``dask-threads``, their ``@`` baselines."""
    variant = name.rsplit("/", 1)[-1]
    if name.startswith("dask") and "@" not in name:
        return [f"{name.rsplit('/', 1)[0]}@{entry}/{variant}" for entry in DASK_DEFAULTS]
    if not name.startswith("after"):
        return []
    if name.startswith("after@glibc"):
        return [f"before@{rev}/{variant}"]
    return [f"before/{variant}", f"before@{rev}/{variant}", f"after@glibc/{variant}"]


def _line(name: str, r: dict[str, float], results: dict[str, dict[str, float]], rev: str) -> str:
    line = f"{name:23s}: {r['wall']:6.1f} steps/s wall, {r['cpu']:6.1f} per CPU-s"
    if "floor" in results and not name.startswith("floor"):
        fl = results["floor"]
        line += f"; x{r['wall'] / fl['wall']:.2f} of the floor (wall)"
        line += f", x{r['cpu'] / fl['cpu']:.2f} (CPU)"
    for key in _priors(name, rev):
        prior = results.get(key)
        if prior is not None:
            line += f"; x{r['wall'] / prior['wall']:.2f} of {key.rsplit('/', 1)[0]} (wall)"
            line += f", x{r['cpu'] / prior['cpu']:.2f} (CPU)"
    return line


def _round(
    only: set[str],
    configs: dict[str, TrainConfig],
    before: TrainConfig,
    after: TrainConfig,
    timesteps: int,
    pid: int,
    rev: str | None,
    glibc: Callable[[], dict[str, dict[str, float]]] | None = None,
) -> dict[str, dict[str, float]]:
    """One pass over the configurations, printing a line each; ``{name: rates}``."""
    results: dict[str, dict[str, float]] = {}
    if rev is not None:
        try:
            for name, rates in bench_revision(rev, timesteps).items():
                results[name] = rates
                print(_line(name, rates, results, rev), flush=True)
        except (OSError, RuntimeError) as exc:
            print(f"before@{rev}: skipped ({exc})", flush=True)
    if glibc is not None:
        try:
            for name, rates in glibc().items():
                results[name] = rates
                print(_line(name, rates, results, str(rev)), flush=True)
        except (OSError, RuntimeError) as exc:
            print(f"after@glibc: skipped ({exc})", flush=True)
    if "floor" in only:
        for name, cfg in (("floor", before), ("floor, after learner", after)):
            results[name] = bench_floor(cfg, timesteps)
            print(_line(name, results[name], results, str(rev)), flush=True)
    for variant in ("base", "vlm-final"):
        for name, cfg in configs.items():
            if name in only:
                key = f"{name}/{variant}"
                results[key] = bench_config(replace(cfg, variant=variant), timesteps, pid)
                print(_line(key, results[key], results, str(rev)), flush=True)
        for loop in ("dask", "dask-threads"):
            for default in (*DASK_DEFAULTS, None):  # its baselines, then connect's worker
                name = f"{loop}@{default}" if default else loop
                if name not in only:  # the ablation's loop, in a Dask worker
                    continue
                key = f"{name}/{variant}"
                threads = 2 if loop == "dask-threads" else 1
                vec = "thread" if threads > 1 else "dummy"
                cfg = replace(after, variant=variant, torch_threads=threads, vec=vec)
                results[key] = bench_in_dask(cfg, timesteps, pid, default)
                print(_line(key, results[key], results, str(rev)), flush=True)
    return results


def _medians(rounds: list[dict[str, dict[str, float]]], rev: str) -> None:
    """Median over rounds of each rate, and the median of each round's ratio to before."""
    print(f"median of {len(rounds)} rounds:")
    for name in rounds[0]:
        wall = float(np.median([r[name]["wall"] for r in rounds]))
        cpu = float(np.median([r[name]["cpu"] for r in rounds]))
        line = f"  {name:23s}: {wall:6.1f} steps/s wall, {cpu:6.1f} per CPU-s"
        for prior in _priors(name, rev):
            if all(prior in r for r in rounds):
                ratios = [r[name]["wall"] / r[prior]["wall"] for r in rounds]
                cpu_ratios = [r[name]["cpu"] / r[prior]["cpu"] for r in rounds]
                line += f"; x{np.median(ratios):.2f} of {prior.rsplit('/', 1)[0]} (wall; rounds "
                line += ", ".join(f"{x:.2f}" for x in ratios)
                line += f"), x{np.median(cpu_ratios):.2f} (CPU)"
        print(line, flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timesteps", type=int, default=4000)
    ap.add_argument("--scorer", default="firelite")
    ap.add_argument("--shape", type=int, default=120, help="test twin grid size (cells/side)")
    ap.add_argument("--server", default=None, help="use this server instead of a test twin")
    ap.add_argument("--twin", default="king_fire@latest")
    ap.add_argument("--task", type=int, default=2)
    ap.add_argument(
        "--only",
        default="before@REV,floor,before,after,after/dummy,after/subproc",
        help="configurations to run (also: after@glibc, dask, dask-threads and their "
        "@nanny-malloc and @profiler)",
    )
    ap.add_argument(
        "--repeat", type=int, default=1, help="rounds over every configuration (medians printed)"
    )
    ap.add_argument(
        "--before-rev",
        default=BEFORE_REV,
        help="the old revision measured as before@REV ('none': skip it)",
    )
    ap.add_argument(
        "--glibc-malloc",
        action="store_true",
        help="leave glibc's malloc as it starts (no agent.rl.heap.keep_heap)",
    )
    args = ap.parse_args()
    global GLIBC_MALLOC
    GLIBC_MALLOC = args.glibc_malloc
    only = set(args.only.split(","))
    rev = None if args.before_rev == "none" or "before@REV" not in only else args.before_rev
    print(
        f"python {platform.python_version()}, torch {torch.__version__}, {os.cpu_count()} CPUs, "
        f"load {_load()}; PPO n_steps 2000, batch 400, 20 epochs; {args.timesteps} timesteps "
        f"per configuration; scorer {args.scorer}",
        flush=True,
    )
    ctx: Any = (
        contextlib.nullcontext((args.server, args.twin, 0)) if args.server else _served(args.shape)
    )
    with ctx as (url, twin, pid):
        common = TrainConfig(
            server_url=url,
            twin=twin,
            out_dir=Path("unused"),
            task=args.task,
            ppo=PPOHyperparams(),
            scorer=args.scorer,
            max_episode_steps=4000,
        )
        before = replace(common, extractor="compact", torch_threads=1, n_envs=1, vec="dummy")
        after = replace(common, extractor="lean", torch_threads=2, n_envs=4, vec="thread")
        configs = {
            "before": before,
            "after": after,
            "after/dummy": replace(after, vec="dummy"),
            "after/subproc": replace(after, vec="subproc"),
        }
        warm = make_env(replace(common, variant="vlm-final"), 8)()  # before any timing: the
        warm.reset(seed=0)  # scorer's weights and text tower, the render kernels
        warm.close()
        rounds: list[dict[str, dict[str, float]]] = []
        for k in range(args.repeat):
            if args.repeat > 1:
                print(f"round {k + 1} of {args.repeat} (load {_load()})", flush=True)
            glibc = (
                functools.partial(bench_glibc_malloc, url, twin, args)
                if "after@glibc" in only
                else None
            )
            rounds.append(_round(only, configs, before, after, args.timesteps, pid, rev, glibc))
        if args.repeat > 1:
            _medians(rounds, str(rev))
    print(f"load after: {_load()}")


if __name__ == "__main__":
    main()

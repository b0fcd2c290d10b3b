"""pipelines ablation: 2 variants x 2 seeds x 1 task with tiny budgets, on a real LocalCluster
of 2 worker processes, real twinservers, a worker killed mid-training, then a no-op re-run."""

from __future__ import annotations

import csv
import json
import os
import platform
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from distributed.diagnostics.plugin import SchedulerPlugin

from pipelines.store import ResultStore
from tests.helpers.tiny_incidents import write_tiny_catalog


@pytest.fixture(scope="module")
def client() -> Iterator[Any]:
    from pipelines.cluster import connect

    with connect(n_workers=2, threads_per_worker=1) as c:
        yield c


@pytest.fixture(scope="module")
def twins(tmp_path_factory: pytest.TempPathFactory, client: Any) -> Path:
    """A 3 x 3 km, 4-hour twin (burning at mid-run, where the env starts its episodes)."""
    from pipelines.build import run_builds
    from pipelines.catalog import load_catalog

    root = tmp_path_factory.mktemp("ablation")
    cat = write_tiny_catalog(root / "cat", ["abl_tiny"], hours=4)
    summary = run_builds(load_catalog([cat]), root / "twins", client, progress=False)
    assert summary.ok, summary.rows
    return root / "twins"


def _config(twins: Path, out: Path) -> Any:
    from agent.rl.config import PPOHyperparams
    from pipelines.ablation import AblationConfig

    return AblationConfig(
        twins_dir=twins, twin="abl_tiny@latest", out_dir=out, variants=("base", "vlm-final"),
        n_seeds=2, seed=7, train_task=2, tasks=(2,), n_spawns=2, baselines=("lawnmower",),
        timesteps=48, max_episode_steps=24, eval_max_steps=16, image_size=64,
        extractor="compact", scorer="heuristic", n_envs=1,
        ppo=PPOHyperparams(n_steps=24, batch_size=12, n_epochs=1),
        eval_every=0, checkpoint_every=0, device="cpu", tensorboard=False,
    )  # fmt: skip


def _kill_when_training(client: Any, killed: dict[str, str]) -> None:
    pids = client.run(os.getpid)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        for worker, keys in client.processing().items():
            if any(str(k).startswith("train-") for k in keys):
                time.sleep(0.5)
                killed["worker"] = str(worker)
                os.kill(pids[worker], signal.SIGKILL)
                return
        time.sleep(0.05)


@pytest.mark.e2e
def test_ablation_end_to_end_with_a_killed_worker_then_noop(
    twins: Path, tmp_path: Path, client: Any
) -> None:
    from pipelines.ablation import derive_seeds, run_ablation

    out = tmp_path / "ablation"
    cfg = _config(twins, out)
    killed: dict[str, str] = {}
    killer = threading.Thread(target=_kill_when_training, args=(client, killed), daemon=True)
    killer.start()
    result = run_ablation(cfg, client, progress=False)
    killer.join(timeout=5)
    assert killed, "no worker was killed"
    assert result.ok, [result.records[u].error for u in result.failed]
    kinds = sorted(r.kind for r in result.records.values())
    assert {k: kinds.count(k) for k in set(kinds)} == {
        "train": 4,
        "eval": 8,
        "baseline": 2,
        "report": 1,
    }

    # report: the `twinagent eval` layout, every method and run
    report = out / "report"
    assert result.report_dir == report
    for name in ("episodes.csv", "summary.csv", "tables.md", "eval_base.json"):
        assert (report / name).is_file(), name
    for method in ("base", "vlm-final", "lawnmower"):
        for plot in ("reward", "trajectories", "altitude_speed"):
            assert (report / f"{method}_task2_{plot}.png").stat().st_size > 1000
    with (report / "episodes.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    runs = {(r["method"], r["run"]) for r in rows}
    assert runs == {(m, str(i)) for m in ("base", "vlm-final") for i in range(4)} | {
        ("lawnmower", "0"),
        ("lawnmower", "1"),
    }
    tables = (report / "tables.md").read_text()
    assert "| vlm-final |" in tables
    assert "| lawnmower |" in tables
    # mean and 95 % CI over the 2 training seeds (each seed: its mean over the 2 spawns)
    assert (report / "training_curves.png").stat().st_size > 1000
    with (report / "seeds_summary.csv").open() as fh:
        summary = {r["method"]: r for r in csv.DictReader(fh)}
    assert summary["vlm-final"]["seeds"] == "2"
    assert summary["lawnmower"]["seeds"] == "1"
    per_seed = [
        sum(
            float(r["fire_in_view_pct"])
            for r in rows
            if r["method"] == "base" and r["seed_index"] == i
        )
        / 2
        for i in ("0", "1")
    ]
    assert float(summary["base"]["fire_in_view_pct_mean"]) == pytest.approx(sum(per_seed) / 2)
    ci_md = (report / "tables_ci.md").read_text()
    assert "| base | 2 |" in ci_md
    # each variant against base on the same seeds, in the report and in the doc
    paired = list(csv.DictReader((report / "paired_summary.csv").read_text().splitlines()))
    assert {(r["method"], r["reference"], r["pairs"]) for r in paired if r["task"] == "2"} == {
        ("vlm-final", "base", "2")
    }
    assert "| vlm-final | base | 2 |" in (report / "tables_paired.md").read_text()

    # seeds: SeedSequence.spawn, recorded in the manifest and used by the training runs
    seeds = derive_seeds(7, 2)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["seeds"]["train"] == list(seeds.train)
    assert manifest["seeds"]["train_spawn_keys"] == [[0, 0], [0, 1]]
    assert len(set(seeds.train)) == 2
    run_json = json.loads((out / "runs" / "train-vlm-final-s1" / "run.json").read_text())
    assert run_json["seed"] == seeds.train[1]
    assert run_json["variant"] == "vlm-final"

    # the killed worker's unit ran again elsewhere and finished
    assert all(r.worker != killed["worker"] for r in result.records.values() if r.kind == "train")

    # the per-machine server is stopped at the end
    server = manifest["servers"]["127.0.0.1"]["url"]
    with pytest.raises(httpx.TransportError):
        httpx.get(f"{server}/healthz", timeout=2.0)

    # a second run is a no-op
    client.wait_for_workers(2, timeout=60)
    again = run_ablation(cfg, client, progress=False)
    assert again.ran == ()
    assert again.ok
    assert set(again.records) == set(result.records)

    # the same ablation through the CLI, against the cluster's scheduler: same keys, nothing to do
    from click.testing import CliRunner

    from pipelines.cli import cli

    args = [
        "ablation", "--twins", str(twins), "--twin", "abl_tiny@latest", "--out", str(out),
        "--variants", "base,vlm-final", "--seeds", "2", "--seed", "7", "--tasks", "2",
        "--spawns", "2", "--baselines", "lawnmower", "--timesteps", "48",
        "--max-episode-steps", "24", "--eval-max-steps", "16", "--extractor", "compact",
        "--n-steps", "24", "--n-envs", "1", "--batch-size", "12", "--n-epochs", "1",
        "--eval-every", "0",
        "--checkpoint-every", "0", "--device", "cpu", "--no-tensorboard", "--no-progress",
        "--scorer", "heuristic", "--results-doc", str(tmp_path / "results.md"),
        "--scheduler", client.scheduler_info()["address"],
    ]  # fmt: skip
    cli_run = CliRunner().invoke(cli, args)
    assert cli_run.exit_code == 0, cli_run.output
    assert "0 unit(s) ran, 15 already done, 0 failed" in cli_run.output
    assert f"report: {out / 'report' / 'tables.md'}" in cli_run.output
    doc = (tmp_path / "results.md").read_text()  # written by code from the results store
    assert doc.startswith("<!-- ablation-results:begin")
    assert "2 variants x 2 seeds, 48 PPO steps, tasks 2" in doc
    assert ci_md.strip() in doc
    assert (report / "tables_paired.md").read_text().strip() in doc
    assert "python -m pipelines ablation" in doc
    assert "each training on 1 torch thread(s), envs `dummy`" in doc

    # the checkpoints also flown sampling their actions: only the new episodes run
    before = {u: r.key for u, r in result.records.items()}
    sampled_run = CliRunner().invoke(cli, [*args, "--sampled-tasks", "2"])
    assert sampled_run.exit_code == 0, sampled_run.output
    after = ResultStore(out)
    sampled = [r for r in after.records() if r.unit_id.endswith("-sampled")]
    assert len(sampled) == 8
    assert all(r.status == "ok" and r.kind == "eval" for r in sampled)
    for unit_id, key in before.items():  # every earlier unit kept, with its key
        record = after.get(unit_id)
        assert record is not None
        assert record.key == key or record.kind == "report"
    with (report / "episodes.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    methods = {r["method"] for r in rows}
    assert {"base", "base-sampled", "vlm-final", "vlm-final-sampled", "lawnmower"} == methods
    by = {(r["method"], r["run"]): r for r in rows}
    assert any(  # sampling changes the flights (the same spawn points and resets)
        by[("base", str(i))]["distance_xy_m"] != by[("base-sampled", str(i))]["distance_xy_m"]
        for i in range(4)
    )
    bad = CliRunner().invoke(cli, [*args, "--sampled-tasks", "3"])
    assert bad.exit_code == 2
    assert "--sampled-tasks 3" in bad.output

    # a variant on fewer seeds: the first of the same seeds, no unit trained or flown again
    fewer_args = [*args, "--sampled-tasks", "2", "--variant-seeds", "vlm-final=1"]
    fewer = CliRunner().invoke(cli, fewer_args)
    assert fewer.exit_code == 0, fewer.output
    assert "1 unit(s) ran" in fewer.output  # the report only
    doc = (tmp_path / "results.md").read_text()
    assert "2 variants x 2 seeds (vlm-final: 1), 48 PPO steps" in doc
    assert "--variant-seeds vlm-final=1 " in doc  # the command that regenerates it
    ci_md = (report / "tables_ci.md").read_text()
    assert "| base | 2 |" in ci_md
    assert "| vlm-final | 1 |" in ci_md


class _TrainingsPerWorker(SchedulerPlugin):
    """Scheduler plugin: the most trainings a worker held at once beyond its threads."""

    name = "trainings-per-worker"

    def __init__(self) -> None:
        self.excess = 0
        self.workers: set[str] = set()
        self.scheduler: Any = None
        self.queued: list[str] = []  # what the worker held each time one queued, and how

    async def start(self, scheduler: Any) -> None:
        self.scheduler = scheduler

    def transition(self, key: Any, start: str, finish: str, *args: Any, **kwargs: Any) -> None:
        if finish != "processing" or not str(key).startswith("train-"):
            return
        ws = self.scheduler.tasks[key].processing_on
        held = [str(ts.key) for ts in ws.processing if str(ts.key).startswith("train-")]
        if len(held) > ws.nthreads:
            self.queued.append(f"{key} from {start} onto {ws.address} holding {held}")
        self.excess = max(self.excess, len(held) - ws.nthreads)
        self.workers.add(ws.address)


@pytest.mark.e2e
def test_no_training_waits_on_a_worker_behind_another(
    twins: Path, tmp_path: Path, client: Any
) -> None:
    """Three trainings on two one-thread workers: the third is sent when one finishes, to that
    worker, not queued at submission behind a running one (where Dask would leave it while
    the other worker flies episodes)."""
    from dataclasses import replace

    from pipelines.ablation import run_ablation

    client.wait_for_workers(2, timeout=60)
    client.register_plugin(_TrainingsPerWorker())
    try:
        cfg = replace(_config(twins, tmp_path / "three"), variants=("base",), n_seeds=3, n_spawns=1)
        result = run_ablation(cfg, client, progress=False)

        def seen(dask_scheduler: Any) -> tuple[int, int, list[str], Any]:
            mine = dask_scheduler.plugins[_TrainingsPerWorker.name]
            steals = [e for e in dask_scheduler.get_events("stealing") if "train-" in str(e)]
            return mine.excess, len(mine.workers), mine.queued, steals

        excess, n_workers, queued, steals = client.run_on_scheduler(seen)
    finally:
        client.unregister_scheduler_plugin(_TrainingsPerWorker.name)
    assert result.ok, [result.records[u].error for u in result.failed]
    assert sorted(u for u, r in result.records.items() if r.kind == "train") == [
        "train-base-s0", "train-base-s1", "train-base-s2"
    ]  # fmt: skip
    assert excess == 0, (queued, steals)  # never a training queued behind another on a worker
    assert n_workers == 2  # both workers trained


@pytest.mark.parametrize(
    ("option", "named"),
    [(["--threads", "0"], "--threads"), (["--vec", "threads"], "--vec"),
     (["--sampled-tasks", "3", "--tasks", "2"], "--sampled-tasks 3"),
     (["--variants", "base", "--variant-seeds", "vlm-final=2"], "--variant-seeds vlm-final=2"),
     (["--variant-seeds", "base=0"], "--variant-seeds base=0"),
     (["--variant-seeds", "base:2"], "--variant-seeds")],
)  # fmt: skip
def test_ablation_cli_names_a_bad_option_before_it_starts(
    tmp_path: Path, option: list[str], named: str
) -> None:
    from click.testing import CliRunner

    from pipelines.cli import cli

    twins = tmp_path / "twins"
    twins.mkdir()
    args = ["ablation", "--twins", str(twins), "--out", str(tmp_path / "out"), *option]
    run = CliRunner().invoke(cli, args)
    assert run.exit_code == 2, run.output
    assert named in run.output
    assert not (tmp_path / "out").exists()  # nothing started, nothing written


def test_failed_training_fails_its_evaluations_only(tmp_path: Path) -> None:
    from pipelines.ablation import EvalUnit, derive_seeds, run_eval_unit
    from pipelines.store import ResultStore, UnitRecord

    cfg = _config(tmp_path / "twins", tmp_path / "out")
    train = UnitRecord("train-base-s0", "train", "k", "failed", error="ConfigError: bad")
    unit = EvalUnit("eval-base-s0-t2-p0", "eval", "e", "base", "base", 2, 0, 0, "train-base-s0", 0)
    record = run_eval_unit(unit, train, cfg, derive_seeds(7, 2), {}, str(tmp_path / "out"))
    assert record.status == "failed"
    assert record.error == (
        "PipelineError: upstream training train-base-s0 failed: ConfigError: bad"
    )
    assert ResultStore(tmp_path / "out").get(unit.unit_id) == record


@pytest.mark.e2e
def test_sigterm_stops_the_command_and_the_servers_it_started(twins: Path, tmp_path: Path) -> None:
    out = tmp_path / "stopped"
    args = [
        "--twins", str(twins), "--twin", "abl_tiny@latest", "--out", str(out),
        "--variants", "base", "--seeds", "1", "--tasks", "2", "--spawns", "1",
        "--baselines", "lawnmower", "--timesteps", "1000000", "--max-episode-steps", "24",
        "--eval-max-steps", "16", "--n-steps", "24", "--batch-size", "12", "--n-epochs", "1",
        "--n-envs", "2", "--extractor", "compact", "--scorer", "heuristic", "--eval-every", "0",
        "--checkpoint-every", "0", "--device", "cpu", "--no-tensorboard", "--workers", "1",
        "--threads", "2", "--vec", "thread", "--no-progress",
    ]  # fmt: skip
    proc = subprocess.Popen(
        [sys.executable, "-m", "pipelines", "ablation", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        progress = out / "runs" / "train-base-s0" / "progress.csv"
        deadline = time.monotonic() + 180
        while not progress.is_file() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        assert progress.is_file(), proc.communicate(timeout=30)[0]  # training is under way
        run = json.loads((out / "runs" / "train-base-s0" / "run.json").read_text())
        assert (run["torch_threads"], run["vec_resolved"]) == (2, "thread")  # --threads, --vec
        assert run["malloc_heap_kept"] == (platform.libc_ver()[0] == "glibc")  # agent.rl.heap
        (log,) = (out / "servers").glob("twinserver-*.log")
        url = f"http://127.0.0.1:{log.stem.rsplit('-', 1)[1]}"
        assert httpx.get(f"{url}/healthz", timeout=5).status_code == 200
        proc.send_signal(signal.SIGTERM)
        output = proc.communicate(timeout=90)[0]
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, output  # stopped, as by Ctrl-C
    assert "Aborted" in output
    with pytest.raises(httpx.TransportError):  # the server in its own session is gone too
        httpx.get(f"{url}/healthz", timeout=5)
    from pipelines.store import ResultStore

    assert ResultStore(out).get("train-base-s0") is None  # nothing half-recorded as done


def test_a_variant_on_fewer_seeds_keeps_the_others_units(
    served_twins: Path, tmp_path: Path
) -> None:
    """``variant_seeds``: that variant's units are the first of the full plan's, with their keys;
    every other unit is unchanged; the seeds are the same SeedSequence children."""
    from dataclasses import replace

    from pipelines.ablation import derive_seeds, plan_ablation
    from tests.helpers.served_twin import TWIN_ID, VERSION

    cfg = replace(
        _config(served_twins, tmp_path / "out"), twin=f"{TWIN_ID}@{VERSION}", n_seeds=3,
        sampled_tasks=(2,),
    )  # fmt: skip
    full = plan_ablation(cfg)
    fewer = plan_ablation(replace(cfg, variant_seeds=(("vlm-final", 1),)))
    keys = {u.unit_id: u.key for u in (*full.train, *full.evals)}
    kept = {u.unit_id: u.key for u in (*fewer.train, *fewer.evals)}
    dropped = ("vlm-final-s1", "vlm-final-s2")
    assert kept == {u: k for u, k in keys.items() if not any(d in u for d in dropped)}
    assert [u.unit_id for u in fewer.train] == [
        "train-base-s0", "train-base-s1", "train-base-s2", "train-vlm-final-s0"
    ]  # fmt: skip
    assert fewer.seeds == full.seeds == derive_seeds(7, 3)

    one = plan_ablation(replace(cfg, variants=("base",), n_seeds=5, variant_seeds=(("base", 2),)))
    assert one.seeds.train == derive_seeds(7, 5).train[:2]
    assert [u.key for u in one.train] == [u.key for u in full.train[:2]]


def test_the_heading_names_every_variant_on_fewer_seeds() -> None:
    from pipelines.ablation import seeds_note

    assert seeds_note(()) == ""
    assert seeds_note([["vlm-final", 1]]) == " (vlm-final: 1)"  # as the manifest's JSON holds it
    assert seeds_note((("vlm-top", 3), ("vlm-angled", 1))) == " (vlm-top: 3, vlm-angled: 1)"

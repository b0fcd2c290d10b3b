"""``twinagent eval``: tables in the paper's layout, plots, determinism; report helpers."""

from __future__ import annotations

import csv
import math
import statistics
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from agent.cli.main import cli
from agent.errors import ConfigError
from agent.rl.evaluate import EvalSetup, PPOController, load_policy, parse_tasks, run_episodes
from agent.rl.report import hillshade, markdown_tables, moving_average, summarize
from agent.rl.train import train
from tests.helpers.agent_runs import TWIN, tiny_config


@pytest.fixture(scope="module")
def checkpoint(server: str, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ckpt") / "run"
    train(tiny_config(server, out, timesteps=32, eval_every=0))
    return out / "final.zip"


def _rows(path: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(path.read_text().splitlines()))


def test_eval_cli_writes_tables_and_plots(server: str, checkpoint: Path, tmp_path: Path) -> None:
    out = tmp_path / "eval"
    args = [
        "eval",
        "--server",
        server,
        "--twin",
        TWIN,
        "--checkpoint",
        str(checkpoint),
        "--task",
        "1,2",
        "--runs",
        "2",
        "--max-steps",
        "30",
        "--out",
        str(out),
        "--no-progress",
    ]
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 0, res.output
    rows = _rows(out / "episodes.csv")
    assert [(r["task"], r["run"]) for r in rows] == [("1", "0"), ("1", "1"), ("2", "0"), ("2", "1")]
    assert {r["method"] for r in rows} == {"ppo-vlm-final"}
    for r in rows:
        if r["task"] == "1":  # task 1 spawns above the fire: detected in the first frame
            assert float(r["detection_step"]) == 1.0  # which is timestep 1, as in the paper
            assert float(r["detection_time_s"]) == 1.0  # 1 timestep x the 1 s control period
            assert float(r["detection_wall_s"]) == 0.0
        assert float(r["control_period_s"]) == 1.0
        assert 0.0 <= float(r["fire_in_view_pct"]) <= 100.0
        assert float(r["runtime_s"]) > 0.0  # wall-clock, in its own column
    table = (out / "tables.md").read_text()
    assert "### Task 1" in table
    assert "### Task 2" in table
    header = (
        "| Method | Total reward | % time in FOV | Time to detection (sim s) | "
        "Timesteps to detection | Distance (m) | Runtime (wall s) | Wall to detection (s) | "
        "Detected | Collided |"
    )
    assert header in table
    t2 = [r for r in rows if r["task"] == "2"]
    dist = [float(r["distance_xy_m"]) for r in t2]
    expected = f"{statistics.fmean(dist):.0f} ± {statistics.pstdev(dist):.0f}"
    assert expected in table.split("### Task 2")[1]
    summary = _rows(out / "summary.csv")
    assert len(summary) == 2
    assert summary[0]["runs"] == "2"
    for task in (1, 2):
        for kind in ("reward", "trajectories", "altitude_speed"):
            png = out / f"ppo-vlm-final_task{task}_{kind}.png"
            with Image.open(png) as im:
                assert im.size[0] > 300
                assert im.size[1] > 200
                assert np.asarray(im.convert("L")).std() > 5  # not blank

    # A baseline into the same folder joins the table; re-running eval replaces its own rows.
    res = CliRunner().invoke(
        cli,
        [
            "baseline",
            "spiral",
            "--server",
            server,
            "--twin",
            TWIN,
            "--task",
            "2",
            "--runs",
            "2",
            "--max-steps",
            "30",
            "--out",
            str(out),
            "--no-progress",
        ],
    )
    assert res.exit_code == 0, res.output
    assert CliRunner().invoke(cli, args).exit_code == 0
    rows = _rows(out / "episodes.csv")
    assert sorted({(r["method"], r["task"]) for r in rows}) == [
        ("ppo-vlm-final", "1"),
        ("ppo-vlm-final", "2"),
        ("spiral", "2"),
    ]
    assert len(rows) == 6
    assert "| spiral |" in (out / "tables.md").read_text()
    assert not list(out.glob(".*.tmp"))


def test_evaluation_is_deterministic(server: str, checkpoint: Path) -> None:
    model, _ = load_policy(checkpoint)
    setup = EvalSetup(server, TWIN, tasks=(2,), runs=2, max_steps=25)
    a, _ = run_episodes(PPOController(model), setup, progress=False)
    b, ctx = run_episodes(PPOController(model), setup, progress=False)
    for ta, tb in zip(a, b, strict=True):
        np.testing.assert_array_equal(ta.reward, tb.reward)
        np.testing.assert_array_equal(ta.x_m, tb.x_m)
        assert ta.row()["total_reward"] == pytest.approx(float(ta.reward.sum()))
        assert ta.x_m.size == ta.reward.size + 1 == ta.height_agl_m.size
    assert a[0].x_m[0] != a[1].x_m[0]  # two different spawn points
    assert ctx[2].end_time_s == ctx[2].start_time_s + 25.0


def test_sampled_actions_are_seeded_and_follow_the_policy(server: str, checkpoint: Path) -> None:
    import torch

    model, _ = load_policy(checkpoint)
    setup = EvalSetup(server, TWIN, tasks=(2,), runs=2, max_steps=40)
    mode, _ = run_episodes(PPOController(model), setup, progress=False)
    legacy = np.random.get_state()[1][:4].copy()  # noqa: NPY002 (the global state itself)
    rng_state = (legacy, torch.random.get_rng_state().clone())
    a, _ = run_episodes(PPOController(model, deterministic=False, seed=1), setup, progress=False)
    b, _ = run_episodes(PPOController(model, deterministic=False, seed=1), setup, progress=False)
    c, _ = run_episodes(PPOController(model, deterministic=False, seed=2), setup, progress=False)
    np.testing.assert_array_equal(rng_state[0], np.random.get_state()[1][:4])  # noqa: NPY002
    assert torch.equal(rng_state[1], torch.random.get_rng_state())
    for ta, tb in zip(a, b, strict=True):  # the same seed: the same flights
        np.testing.assert_array_equal(ta.x_m, tb.x_m)
    assert any(not np.array_equal(ta.x_m, tc.x_m) for ta, tc in zip(a, c, strict=True))
    assert any(not np.array_equal(ta.x_m, tm.x_m) for ta, tm in zip(a, mode, strict=True))
    # The draws follow the policy's distribution: frequencies over many draws on one frame.
    env_obs = {
        "top": np.zeros((64, 64, 3), np.uint8),
        "angled": np.zeros((64, 64, 3), np.uint8),
        "state": np.zeros(10, np.float32),
    }
    obs = {k: v for k, v in env_obs.items() if k in model.observation_space.spaces}
    tensor, _ = model.policy.obs_to_tensor(obs)
    with torch.no_grad():
        probs = model.policy.get_distribution(tensor).distribution.probs.numpy().reshape(-1)
    sampler = PPOController(model, deterministic=False, seed=3)
    sampler.reset()
    counts = np.bincount([sampler.act(obs) for _ in range(4000)], minlength=probs.size)
    np.testing.assert_allclose(counts / 4000, probs, atol=0.03)


def test_eval_bad_inputs_exit_2(server: str, checkpoint: Path, tmp_path: Path) -> None:
    runner = CliRunner()
    base = ["eval", "--server", server, "--twin", TWIN, "--runs", "1", "--out", str(tmp_path / "o")]
    missing = runner.invoke(cli, [*base, "--checkpoint", str(tmp_path / "nope.zip")])
    assert missing.exit_code == 2
    assert "nope.zip" in missing.output
    junk = tmp_path / "junk.zip"
    junk.write_bytes(b"not a zip")
    bad = runner.invoke(cli, [*base, "--checkpoint", str(junk)])
    assert bad.exit_code == 2
    assert "junk.zip" in bad.output
    assert "Traceback" not in bad.output
    task = runner.invoke(cli, [*base, "--checkpoint", str(checkpoint), "--task", "7"])
    assert task.exit_code == 2
    assert "--task" in task.output
    assert not (tmp_path / "o").exists()


def test_parse_tasks() -> None:
    assert parse_tasks("all") == (1, 2, 3, 4, 5)
    assert parse_tasks("2") == (2,)
    assert parse_tasks("1,3") == (1, 3)
    with pytest.raises(ConfigError):
        parse_tasks("0")
    with pytest.raises(ConfigError):
        parse_tasks("two")


def test_moving_average_matches_a_direct_window() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=130)
    ma = moving_average(x, 50)
    for i in (0, 10, 49, 50, 129):
        assert ma[i] == pytest.approx(x[max(0, i - 49) : i + 1].mean())


def test_summary_mean_std_and_detected_count() -> None:
    rows = [
        {
            "method": "m",
            "task": 2,
            "total_reward": r,
            "fire_in_view_pct": f,
            "detection_step": d,
            "detection_time_s": d,
            "distance_xy_m": 10.0,
            "runtime_s": 1.0,
            "detection_wall_s": None if d is None else d / 10.0,
            "collided": r == 5.0,
        }
        for r, f, d in ((1.0, 10.0, 5.0), (3.0, 30.0, None), (5.0, 20.0, 15.0))
    ]
    (s,) = summarize(rows)
    assert s.runs == 3
    assert s.detected == 2
    assert s.collided == 1
    assert s.mean["total_reward"] == pytest.approx(3.0)
    assert s.std["total_reward"] == pytest.approx(statistics.pstdev([1.0, 3.0, 5.0]))
    assert s.mean["detection_step"] == pytest.approx(10.0)  # over the detected runs
    assert s.std["distance_xy_m"] == 0.0
    table = markdown_tables([s])
    cells = (
        "3.00 ± 1.63 | 20.0 ± 8.2 | 10.0 ± 5.0 | 10.0 ± 5.0 | 10 ± 0 | 1.0 ± 0.0 | "
        "1.00 ± 0.50 | 2/3 | 1/3"
    )
    assert f"| m | {cells} |" in table
    none = summarize([{**rows[1], "method": "n"}])[0]
    assert math.isnan(none.mean["detection_time_s"])
    assert "| n |" in markdown_tables([none])
    assert "—" in markdown_tables([none])


def test_seed_summary_mean_and_student_t_interval() -> None:
    from agent.rl.report import ci_tables, summarize_over_seeds

    def row(seed: int, spawn: int, fov: float, det: float | None) -> dict[str, object]:
        return {
            "method": "m", "task": 3, "seed_index": seed, "spawn": spawn,
            "total_reward": 1.0, "fire_in_view_pct": fov, "detection_step": det,
            "detection_time_s": det, "distance_xy_m": 5.0, "runtime_s": 2.0,
            "detection_wall_s": None, "collided": False,
        }  # fmt: skip

    rows = [
        row(0, 0, 10.0, 4.0), row(0, 1, 30.0, None),  # seed 0: FOV 20, detects 1 of 2 at 4
        row(1, 0, 40.0, 8.0), row(1, 1, 40.0, 12.0),  # seed 1: FOV 40, detects both, mean 10
        row(2, 0, 60.0, None), row(2, 1, 60.0, None),  # seed 2: FOV 60, never detects
    ]  # fmt: skip
    (s,) = summarize_over_seeds(rows)
    assert (s.seeds, s.runs, s.detected) == (3, 6, 3)
    assert s.mean["fire_in_view_pct"] == pytest.approx(40.0)
    # t(0.975, 2) = 4.302653, s = 20 over the seeds' means (20, 40, 60)
    assert s.ci95["fire_in_view_pct"] == pytest.approx(4.302653 * 20.0 / math.sqrt(3), rel=1e-6)
    assert s.mean["detected_pct"] == pytest.approx(50.0)  # 50, 100, 0 %
    assert s.n["detection_step"] == 2  # the seed that never detected adds no value
    assert s.mean["detection_step"] == pytest.approx(7.0)  # (4 + 10) / 2
    assert s.ci95["detection_step"] == pytest.approx(12.706205 * math.sqrt(18.0) / math.sqrt(2))
    assert math.isnan(s.mean["detection_wall_s"])
    one = summarize_over_seeds([dict(r, seed_index=0) for r in rows[:2]])[0]
    assert math.isnan(one.ci95["fire_in_view_pct"])  # one seed: no interval
    assert "| m | 3 | 50 ± " in ci_tables([s])


def test_paired_with_base_seed_by_seed() -> None:
    from agent.rl.report import paired_tables, paired_with_reference

    def row(method: str, seed: int, spawn: int, fov: float, det: float | None) -> dict[str, object]:
        return {
            "method": method, "task": 2, "seed_index": seed, "spawn": spawn,
            "total_reward": 1.0, "fire_in_view_pct": fov, "detection_step": det,
            "detection_time_s": det, "distance_xy_m": 5.0, "runtime_s": 2.0,
            "detection_wall_s": None, "collided": False,
        }  # fmt: skip

    rows = [
        row("base", 0, 0, 50.0, 4.0), row("base", 0, 1, 50.0, 6.0),  # 100 %, 5 s, FOV 50
        row("base", 1, 0, 20.0, None), row("base", 1, 1, 20.0, 8.0),  # 50 %, 8 s, FOV 20
        row("base", 2, 0, 10.0, None), row("base", 2, 1, 10.0, None),  # 0 %, FOV 10
        row("vlm", 0, 0, 30.0, 9.0), row("vlm", 0, 1, 30.0, None),  # 50 %, 9 s, FOV 30
        row("vlm", 1, 0, 40.0, 2.0), row("vlm", 1, 1, 40.0, 4.0),  # 100 %, 3 s, FOV 40
        row("vlm", 2, 0, 10.0, None), row("vlm", 2, 1, 10.0, None),  # 0 %, FOV 10
        row("vlm-sampled", 0, 0, 1.0, None),  # no base-sampled to pair with
        row("vlm", 3, 0, 99.0, 1.0),  # a seed base did not fly: left out of the pairs
    ]  # fmt: skip
    (p,) = paired_with_reference(rows)
    assert (p.method, p.reference, p.seeds) == ("vlm", "base", (0, 1, 2))
    assert (p.ahead, p.level, p.behind) == (1, 1, 1)
    # detected: -50, +50, 0 points; t(0.975, 2) = 4.302653, s = 50
    assert p.mean["detected_pct"] == pytest.approx(0.0)
    assert p.ci95["detected_pct"] == pytest.approx(4.302653 * 50.0 / math.sqrt(3), rel=1e-6)
    # time to detection: the two pairs where both detected, +4 and -5 s
    assert p.n["detection_time_s"] == 2
    assert p.mean["detection_time_s"] == pytest.approx(-0.5)
    assert p.ci95["detection_time_s"] == pytest.approx(
        12.706205 * math.sqrt(40.5) / math.sqrt(2), rel=1e-6
    )
    assert p.mean["fire_in_view_pct"] == pytest.approx((-20.0 + 20.0 + 0.0) / 3)
    md = paired_tables(rows)
    assert "| base | 2/2 (5.0 s) | 1/2 (8.0 s) | 0/2 |  |" in md
    assert "| vlm | 1/2 (9.0 s) | 2/2 (3.0 s) | 0/2 | 1/1 (1.0 s) |" in md
    assert "| vlm | base | 3 | 0 ± 124 | -0.5 ± 57.2 | 0.0 ± 49.7 | 1 / 1 / 1 |" in md
    assert "vlm-sampled | base-sampled" not in md


def test_hillshade_of_a_plane() -> None:
    flat = np.zeros((5, 6), dtype=np.float32)
    assert hillshade(flat, 30.0) == pytest.approx(np.full((5, 6), math.sin(math.radians(45))))
    # a slope facing the light (north-west, rising to the south-east) is brighter than flat
    yy, xx = np.mgrid[0:8, 0:8]
    facing = (yy + xx).astype(np.float32) * 10.0
    assert hillshade(facing, 30.0).mean() > hillshade(-facing, 30.0).mean()

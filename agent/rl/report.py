"""Evaluation tables (CSV, Markdown in the FIRE-VLM paper's layout) and plots (PNG).

Tables: one per task, a row per method, the paper's columns — total reward, % of time with fire
in the nadir view, time to detection (simulated s), steps to detection, distance flown (m) and
wall-clock runtime (s) — as ``mean ± std`` over the runs (population std, ``ddof=0``). Time and
steps to detection average the runs that detected fire; the ``detected`` column says how many
did (``k/N``) and ``collided`` how many ended on the terrain.

Plots, per method and task: ``<method>_task<N>_reward.png`` (per-step reward of each run, raw
and as a 50-step moving average), ``<method>_task<N>_trajectories.png`` (the tracks over the
hillshade, with the fire perimeter at the episode's start and end), and
``<method>_task<N>_altitude_speed.png`` (height above the terrain and ground speed per step).

Every file is written to a temporary name and renamed into place.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agent.rl.episodes import EpisodeTrace, TaskContext
from twinbuilder.files import atomic_write_bytes, atomic_write_text

__all__ = [
    "EPISODE_COLUMNS",
    "METRIC_COLUMNS",
    "PAIRED_METRICS",
    "SEED_METRICS",
    "PairedRow",
    "SeedSummaryRow",
    "SummaryRow",
    "ci_tables",
    "hillshade",
    "markdown_tables",
    "moving_average",
    "paired_tables",
    "paired_with_reference",
    "plot_training_curves",
    "read_episodes",
    "summarize",
    "summarize_over_seeds",
    "write_paired_tables",
    "write_plots",
    "write_seed_tables",
    "write_tables",
]

EPISODE_COLUMNS = (
    "method",
    "task",
    "run",
    "seed_index",
    "spawn",
    "steps",
    "total_reward",
    "fire_in_view_pct",
    "detection_step",
    "detection_time_s",
    "control_period_s",
    "distance_xy_m",
    "runtime_s",
    "detection_wall_s",
    "collided",
    "left_grid",
)

#: (column, table header, digits): the paper's metrics, simulated time and wall-clock apart.
METRIC_COLUMNS = (
    ("total_reward", "Total reward", 2),
    ("fire_in_view_pct", "% time in FOV", 1),
    ("detection_time_s", "Time to detection (sim s)", 1),
    ("detection_step", "Timesteps to detection", 1),
    ("distance_xy_m", "Distance (m)", 0),
    ("runtime_s", "Runtime (wall s)", 1),
    ("detection_wall_s", "Wall to detection (s)", 2),
)


def _cell(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def read_episodes(path: Path) -> list[dict[str, Any]]:
    """Rows of an ``episodes.csv`` (numbers as float, empty cells as ``None``)."""
    rows: list[dict[str, Any]] = []
    with path.open(newline="") as fh:
        for raw in csv.DictReader(fh):
            row: dict[str, Any] = {}
            for key, text in raw.items():
                if key in ("method",):
                    row[key] = text
                elif key in ("collided", "left_grid"):
                    row[key] = text == "True"
                elif key in ("task", "run", "steps", "seed_index", "spawn"):
                    row[key] = int(text) if text != "" else None
                else:
                    row[key] = None if text == "" else float(text)
            rows.append(row)
    return rows


@dataclass(frozen=True)
class SummaryRow:
    """Mean and std of each metric of one method in one task.

    Attributes:
        method: Method label.
        task: Task id.
        runs: Episodes.
        detected: Episodes that detected fire.
        collided: Episodes that ended in a collision with the terrain.
        mean: Metric -> mean (``nan`` where no run has a value).
        std: Metric -> population std.
    """

    method: str
    task: int
    runs: int
    detected: int
    collided: int
    mean: dict[str, float]
    std: dict[str, float]


def summarize(rows: Iterable[dict[str, Any]]) -> list[SummaryRow]:
    """Group episode rows by (task, method) and take mean ± std of each metric."""
    groups: dict[tuple[int, str], list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault((int(row["task"]), str(row["method"])), []).append(row)
    out: list[SummaryRow] = []
    for (task, method), group in groups.items():
        mean: dict[str, float] = {}
        std: dict[str, float] = {}
        for key, _label, _digits in METRIC_COLUMNS:
            vals = np.array([float(r[key]) for r in group if r.get(key) is not None])
            mean[key] = float(vals.mean()) if vals.size else math.nan
            std[key] = float(vals.std()) if vals.size else math.nan
        detected = sum(1 for r in group if r.get("detection_step") is not None)
        collided = sum(1 for r in group if r.get("collided"))
        out.append(SummaryRow(method, task, len(group), detected, collided, mean, std))
    out.sort(key=lambda s: s.task)
    return out


def _pm(mean: float, std: float, digits: int) -> str:
    if math.isnan(mean):
        return "—"
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def markdown_tables(summary: Sequence[SummaryRow]) -> str:
    """One Markdown table per task in the paper's layout (methods as rows)."""
    lines: list[str] = []
    header = ["Method", *[label for _k, label, _d in METRIC_COLUMNS], "Detected", "Collided"]
    for task in sorted({s.task for s in summary}):
        lines += [f"### Task {task}", ""]
        lines.append("| " + " | ".join(header) + " |")
        lines.append("|" + "|".join(["---"] + ["---:"] * (len(header) - 1)) + "|")
        for s in (r for r in summary if r.task == task):
            cells = [_pm(s.mean[k], s.std[k], d) for k, _label, d in METRIC_COLUMNS]
            counts = f" | {s.detected}/{s.runs} | {s.collided}/{s.runs} |"
            lines.append(f"| {s.method} | " + " | ".join(cells) + counts)
        lines.append("")
    lines.append(
        "Mean ± standard deviation over spawn points (population std). Time and timesteps to "
        "detection average the runs that detected fire; *Detected* counts them. Timestep 1 is "
        "the first frame; time to detection is timesteps x the control period (simulated "
        "seconds); runtime and wall to detection are wall-clock seconds of the machine. % time "
        "in FOV is over the steps an episode lasted (a collision ends it early). *Collided*: "
        "episodes ended by hitting the terrain. Total rewards compare only within one reward "
        "variant."
    )
    return "\n".join(lines) + "\n"


def write_tables(
    out_dir: Path, rows: Sequence[dict[str, Any]], replace_methods: bool = True
) -> list[Path]:
    """Write ``episodes.csv``, ``summary.csv`` and ``tables.md`` into ``out_dir``.

    Args:
        out_dir: Output folder (exists).
        rows: New episode rows (:meth:`agent.rl.episodes.EpisodeTrace.row`).
        replace_methods: Drop earlier rows of the same (method, task) from an existing
            ``episodes.csv`` before adding these; other methods' rows are kept.

    Returns:
        The three paths.
    """
    episodes = out_dir / "episodes.csv"
    keep: list[dict[str, Any]] = []
    if episodes.is_file():
        new_keys = {(str(r["method"]), int(r["task"])) for r in rows}
        keep = [
            r
            for r in read_episodes(episodes)
            if not replace_methods or (str(r["method"]), int(r["task"])) not in new_keys
        ]
    all_rows = [*keep, *rows]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(EPISODE_COLUMNS)
    for r in all_rows:
        writer.writerow([_cell(r.get(c)) for c in EPISODE_COLUMNS])
    atomic_write_text(episodes, buf.getvalue())

    summary = summarize(all_rows)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    keys = [k for k, _l, _d in METRIC_COLUMNS]
    writer.writerow(
        ["task", "method", "runs", "detected", "collided"]
        + [f"{k}_{s}" for k in keys for s in ("mean", "std")]
    )
    for s in summary:
        writer.writerow(
            [s.task, s.method, s.runs, s.detected, s.collided]
            + [_cell(v) for k in keys for v in (s.mean[k], s.std[k])]
        )
    summary_csv = out_dir / "summary.csv"
    atomic_write_text(summary_csv, buf.getvalue())
    tables = out_dir / "tables.md"
    atomic_write_text(tables, markdown_tables(summary))
    return [episodes, summary_csv, tables]


def moving_average(values: NDArray[np.float64], window: int = 50) -> NDArray[np.float64]:
    """Trailing moving average (the first ``window - 1`` entries average what exists so far)."""
    if values.size == 0:
        return values.astype(np.float64)
    c = np.cumsum(np.insert(values.astype(np.float64), 0, 0.0))
    n = np.minimum(np.arange(1, values.size + 1), window)
    idx = np.arange(1, values.size + 1)
    return np.asarray((c[idx] - c[idx - n]) / n, dtype=np.float64)


def hillshade(
    elevation_m: NDArray[np.floating[Any]],
    cell_size_m: float,
    azimuth_deg: float = 315.0,
    altitude_deg: float = 45.0,
) -> NDArray[np.float64]:
    """Lambertian hillshade in [0, 1] of a ``(y, x)`` DEM (row 0 north).

    Central-difference slopes; light from ``azimuth_deg`` clockwise from north at
    ``altitude_deg`` above the horizon.
    """
    dz_dy, dz_dx = np.gradient(elevation_m.astype(np.float64), cell_size_m)
    dz_dn = -dz_dy  # rows run south
    slope = np.arctan(np.hypot(dz_dx, dz_dn))
    aspect = np.arctan2(-dz_dx, -dz_dn)  # azimuth of the downslope direction
    az = math.radians(azimuth_deg)
    alt = math.radians(altitude_deg)
    shade = np.sin(alt) * np.cos(slope) + np.cos(alt) * np.sin(slope) * np.cos(az - aspect)
    return np.asarray(np.clip(shade, 0.0, 1.0), dtype=np.float64)


def _save(fig: Any, path: Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    atomic_write_bytes(path, buf.getvalue())
    return path


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)


def write_plots(
    out_dir: Path, traces: Sequence[EpisodeTrace], contexts: dict[int, TaskContext]
) -> list[Path]:
    """The three PNG plots of every (method, task) in ``traces``."""
    written: list[Path] = []
    groups: dict[tuple[str, int], list[EpisodeTrace]] = {}
    for t in traces:
        groups.setdefault((t.method, t.task), []).append(t)
    for (method, task), group in groups.items():
        stem = out_dir / f"{_safe(method)}_task{task}"
        written.append(_plot_rewards(group, Path(f"{stem}_reward.png")))
        written.append(_plot_tracks(group, contexts[task], Path(f"{stem}_trajectories.png")))
        written.append(_plot_altitude_speed(group, Path(f"{stem}_altitude_speed.png")))
    return written


def _plot_rewards(group: Sequence[EpisodeTrace], path: Path) -> Path:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 4.5))
    ax = fig.add_subplot()
    colors = [f"C{i % 10}" for i in range(len(group))]
    for t, color in zip(group, colors, strict=True):
        steps = np.arange(1, t.reward.size + 1)
        ax.plot(steps, t.reward, color=color, alpha=0.25, linewidth=0.6)
        ax.plot(
            steps,
            moving_average(t.reward, 50),
            color=color,
            linewidth=1.5,
            label=f"run {t.run} (50-step mean)",
        )
    ax.set_xlabel("step")
    ax.set_ylabel("reward per step")
    ax.set_title(f"{group[0].method}, task {group[0].task}: reward (raw, faint; 50-step mean)")
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)
    return _save(fig, path)


def _plot_tracks(group: Sequence[EpisodeTrace], ctx: TaskContext, path: Path) -> Path:
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    g = ctx.grid
    xs = np.concatenate([t.x_m for t in group])
    ys = np.concatenate([t.y_m for t in group])
    margin = 300.0
    x0, x1 = (
        max(xs.min() - margin, g.x_min_m),
        min(xs.max() + margin, g.x_min_m + g.width * g.cell_size_m),
    )
    y1 = min(ys.max() + margin, g.y_max_m)
    y0 = max(ys.min() - margin, g.y_max_m - g.height * g.cell_size_m)
    c0 = int(max((x0 - g.x_min_m) // g.cell_size_m, 0))
    c1 = int(min((x1 - g.x_min_m) // g.cell_size_m + 1, g.width))
    r0 = int(max((g.y_max_m - y1) // g.cell_size_m, 0))
    r1 = int(min((g.y_max_m - y0) // g.cell_size_m + 1, g.height))
    elev = ctx.elevation_m[r0:r1, c0:c1]
    arrival = ctx.arrival_time_s[r0:r1, c0:c1].astype(np.float64)
    extent = (
        g.x_min_m + c0 * g.cell_size_m,
        g.x_min_m + c1 * g.cell_size_m,
        g.y_max_m - r1 * g.cell_size_m,
        g.y_max_m - r0 * g.cell_size_m,
    )
    fig = Figure(figsize=(7, 7))
    ax = fig.add_subplot()
    ax.imshow(
        hillshade(elev, g.cell_size_m), cmap="gray", extent=extent, origin="upper", vmin=0, vmax=1
    )
    burned = np.where(np.isfinite(arrival) & (arrival <= ctx.start_time_s), 1.0, np.nan)
    ax.imshow(burned, cmap="autumn", alpha=0.35, extent=extent, origin="upper")
    handles: list[Any] = [Patch(color="red", alpha=0.35, label="burned or burning at start")]
    filled = np.where(np.isfinite(arrival), arrival, np.nanmax(arrival, initial=0.0) + 1e9)
    if min(filled.shape) >= 2:
        cx = extent[0] + (np.arange(filled.shape[1]) + 0.5) * g.cell_size_m
        cy = extent[3] - (np.arange(filled.shape[0]) + 0.5) * g.cell_size_m
        for level, color, label in (
            (ctx.start_time_s, "red", "fire front at start"),
            (ctx.end_time_s, "orange", "fire front at episode end"),
        ):
            if filled.min() < level < filled.max():
                ax.contour(cx, cy, filled, levels=[level], colors=color, linewidths=1.2)
                handles.append(Line2D([], [], color=color, label=label))
    for i, t in enumerate(group):
        color = f"C{i % 10}"
        ax.plot(t.x_m, t.y_m, color=color, linewidth=1.0)
        ax.plot(t.x_m[0], t.y_m[0], "o", color=color, markersize=5)
        ax.plot(t.x_m[-1], t.y_m[-1], "x", color=color, markersize=6)
        handles.append(Line2D([], [], color=color, label=f"run {t.run}"))
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.set_xlabel("easting (m)")
    ax.set_ylabel("northing (m)")
    ax.set_title(f"{group[0].method}, task {group[0].task}: tracks (o spawn, x end)")
    ax.legend(handles=handles, fontsize=7, loc="best")
    return _save(fig, path)


def _plot_altitude_speed(group: Sequence[EpisodeTrace], path: Path) -> Path:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 5.5))
    ax_h, ax_v = fig.subplots(2, 1, sharex=True)
    for i, t in enumerate(group):
        color = f"C{i % 10}"
        ax_h.plot(
            np.arange(t.height_agl_m.size),
            t.height_agl_m,
            color=color,
            linewidth=0.9,
            label=f"run {t.run}",
        )
        ax_v.plot(np.arange(1, t.speed_mps.size + 1), t.speed_mps, color=color, linewidth=0.7)
    ax_h.set_ylabel("height AGL (m)")
    ax_v.set_ylabel("ground speed (m/s)")
    ax_v.set_xlabel("step")
    ax_h.set_title(f"{group[0].method}, task {group[0].task}: altitude and speed")
    ax_h.legend(fontsize=7, loc="best")
    for ax in (ax_h, ax_v):
        ax.grid(alpha=0.3)
    return _save(fig, path)


@dataclass(frozen=True)
class SeedSummaryRow:
    """Mean and 95 % confidence interval over training seeds of one method in one task.

    Each seed's value of a metric is its mean over the spawn points (time and timesteps to
    detection over the spawns where it detected); the interval is Student's t over the seeds'
    values, ``mean ± t(0.975, n - 1) s / sqrt(n)`` (``nan`` with fewer than two values).

    Attributes:
        method: Method label.
        task: Task id.
        seeds: Training seeds (1 for a baseline).
        runs: Episodes.
        detected: Episodes that detected fire.
        collided: Episodes that ended on the terrain.
        mean: Metric -> mean over seeds.
        ci95: Metric -> half-width of the 95 % interval.
        n: Metric -> seeds with a value.
    """

    method: str
    task: int
    seeds: int
    runs: int
    detected: int
    collided: int
    mean: dict[str, float]
    ci95: dict[str, float]
    n: dict[str, int]


#: Metrics of the seed summary: the paper's, the detection rate, simulated and wall apart.
SEED_METRICS = (
    ("detected_pct", "Detected (%)", 0),
    *METRIC_COLUMNS,
)


def _ci95(values: NDArray[np.float64]) -> float:
    from scipy.stats import t as student_t

    if values.size < 2:
        return math.nan
    return float(
        student_t.ppf(0.975, values.size - 1) * values.std(ddof=1) / math.sqrt(values.size)
    )


def _seed_values(rows: Sequence[dict[str, Any]]) -> dict[str, float | None]:
    """One seed's value of each :data:`SEED_METRICS` metric: its mean over the spawn points.

    ``detected_pct`` is the share of its episodes that detected fire; every other metric
    averages the episodes with a value (time to detection: those that detected), ``None``
    where none has one.
    """
    values: dict[str, float | None] = {}
    for key, _label, _digits in SEED_METRICS:
        if key == "detected_pct":
            hits = [r.get("detection_step") is not None for r in rows]
            values[key] = 100.0 * sum(hits) / len(hits)
            continue
        vals = [float(r[key]) for r in rows if r.get(key) is not None]
        values[key] = float(np.mean(vals)) if vals else None
    return values


def _intervals(
    samples: dict[str, list[float]],
) -> tuple[dict[str, float], dict[str, float], dict[str, int]]:
    """Per metric: mean (``nan`` with no value), :func:`_ci95` half-width and count."""
    mean: dict[str, float] = {}
    ci: dict[str, float] = {}
    n: dict[str, int] = {}
    for key, values in samples.items():
        arr = np.asarray(values, dtype=np.float64)
        mean[key] = float(arr.mean()) if arr.size else math.nan
        ci[key] = _ci95(arr)
        n[key] = int(arr.size)
    return mean, ci, n


_BySeed = dict[tuple[int, str], dict[int, list[dict[str, Any]]]]


def _by_seed(rows: Iterable[dict[str, Any]]) -> _BySeed:
    """Episode rows grouped by (task, method), then by ``seed_index`` (a baseline's: 0)."""
    groups: _BySeed = {}
    for row in rows:
        group = groups.setdefault((int(row["task"]), str(row["method"])), {})
        group.setdefault(int(row.get("seed_index") or 0), []).append(row)
    return groups


def summarize_over_seeds(rows: Iterable[dict[str, Any]]) -> list[SeedSummaryRow]:
    """Group episode rows by (task, method), then by ``seed_index``: mean and 95 % CI."""
    out: list[SeedSummaryRow] = []
    for (task, method), by_seed in sorted(_by_seed(rows).items()):
        values = [_seed_values(seed_rows) for seed_rows in by_seed.values()]
        mean, ci, n = _intervals(
            {
                key: [x for v in values if (x := v[key]) is not None]
                for key, _label, _digits in SEED_METRICS
            }
        )
        group = [r for seed_rows in by_seed.values() for r in seed_rows]
        detected = sum(1 for r in group if r.get("detection_step") is not None)
        collided = sum(1 for r in group if r.get("collided"))
        out.append(
            SeedSummaryRow(method, task, len(by_seed), len(group), detected, collided, mean, ci, n)
        )
    return out


def _ci_cell(mean: float, ci: float, digits: int) -> str:
    if math.isnan(mean):
        return "—"
    if math.isnan(ci):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} ± {ci:.{digits}f}"


def ci_tables(summary: Sequence[SeedSummaryRow]) -> str:
    """One Markdown table per task: mean ± 95 % CI over seeds of every metric."""
    lines: list[str] = []
    header = ["Method", "Seeds", *[label for _k, label, _d in SEED_METRICS], "Collided"]
    for task in sorted({s.task for s in summary}):
        lines += [f"### Task {task}", ""]
        lines.append("| " + " | ".join(header) + " |")
        lines.append("|" + "|".join(["---"] + ["---:"] * (len(header) - 1)) + "|")
        for s in (r for r in summary if r.task == task):
            cells = [_ci_cell(s.mean[k], s.ci95[k], d) for k, _label, d in SEED_METRICS]
            lines.append(
                f"| {s.method} | {s.seeds} | " + " | ".join(cells) + f" | {s.collided}/{s.runs} |"
            )
        lines.append("")
    lines.append(
        "Mean ± 95 % confidence interval (Student's t) over training seeds; each seed's value "
        "is its mean over the spawn points (time and timesteps to detection over the spawns "
        "where it detected, so a seed that never detects adds no value there). Baselines are "
        "deterministic: one value, the mean over spawn points. Timestep 1 is the first frame; "
        "time to detection is timesteps x the control period (simulated seconds); runtime and "
        "wall to detection are wall-clock seconds. Total rewards compare within a variant only."
    )
    return "\n".join(lines) + "\n"


def write_seed_tables(out_dir: Path, rows: Sequence[dict[str, Any]]) -> list[Path]:
    """Write ``seeds_summary.csv`` and ``tables_ci.md`` (:func:`summarize_over_seeds`)."""
    summary = summarize_over_seeds(rows)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    keys = [k for k, _l, _d in SEED_METRICS]
    writer.writerow(
        ["task", "method", "seeds", "runs", "detected", "collided"]
        + [f"{k}_{s}" for k in keys for s in ("mean", "ci95", "n")]
    )
    for s in summary:
        writer.writerow(
            [s.task, s.method, s.seeds, s.runs, s.detected, s.collided]
            + [_cell(v) for k in keys for v in (s.mean[k], s.ci95[k], s.n[k])]
        )
    csv_path = out_dir / "seeds_summary.csv"
    atomic_write_text(csv_path, buf.getvalue())
    md_path = out_dir / "tables_ci.md"
    atomic_write_text(md_path, ci_tables(summary))
    return [csv_path, md_path]


#: Metrics compared seed by seed with the reference method. Rewards are left out: each
#: variant's reward is its own.
PAIRED_METRICS = (
    ("detected_pct", "Δ Detected (pts)", 0),
    ("detection_time_s", "Δ Time to detection (sim s)", 1),
    ("fire_in_view_pct", "Δ % time in FOV", 1),
)


@dataclass(frozen=True)
class PairedRow:
    """One trained method against the reference method on the same training seeds, one task.

    An ablation's variants share their PPO seeds (the same initial weights, the same env
    seeds), so seed ``i`` of a variant and seed ``i`` of ``base`` are a pair. Each metric's
    per-seed values (as :func:`summarize_over_seeds` takes them) are subtracted pair by pair,
    method minus reference; the mean and Student's t 95 % interval are over the pairs where
    both have a value (time to detection: where both detected at least once).

    Attributes:
        method: Method label.
        reference: The method it is paired with (``base``, or ``base-sampled`` for a
            ``-sampled`` method).
        task: Task id.
        seeds: Seed indices both flew.
        ahead: Pairs where the method detected from more spawns than the reference.
        level: Pairs where both detected from as many.
        behind: Pairs where it detected from fewer.
        mean: Metric -> mean difference.
        ci95: Metric -> half-width of the 95 % interval (``nan`` with fewer than two pairs).
        n: Metric -> pairs with a difference.
    """

    method: str
    reference: str
    task: int
    seeds: tuple[int, ...]
    ahead: int
    level: int
    behind: int
    mean: dict[str, float]
    ci95: dict[str, float]
    n: dict[str, int]


def _reference_of(method: str, reference: str) -> str:
    return f"{reference}-sampled" if method.endswith("-sampled") else reference


def paired_with_reference(
    rows: Iterable[dict[str, Any]], reference: str = "base"
) -> list[PairedRow]:
    """Each trained method against ``reference`` seed by seed (:class:`PairedRow`).

    ``rows`` are the trained methods' episodes (a baseline has no seeds to pair). A method
    whose reference did not fly that task, or shares no seed with it, gets no row.
    """
    groups = _by_seed(rows)
    out: list[PairedRow] = []
    for (task, method), by_seed in sorted(groups.items()):
        ref = _reference_of(method, reference)
        ref_seeds = groups.get((task, ref))
        if method == ref or ref_seeds is None:
            continue
        seeds = tuple(sorted(set(by_seed) & set(ref_seeds)))
        if not seeds:
            continue
        mine = {i: _seed_values(by_seed[i]) for i in seeds}
        theirs = {i: _seed_values(ref_seeds[i]) for i in seeds}
        mean, ci, n = _intervals(
            {
                key: [
                    a - b
                    for i in seeds
                    if (a := mine[i][key]) is not None and (b := theirs[i][key]) is not None
                ]
                for key, _label, _digits in PAIRED_METRICS
            }
        )
        signs = [
            np.sign((mine[i]["detected_pct"] or 0.0) - (theirs[i]["detected_pct"] or 0.0))
            for i in seeds
        ]
        out.append(
            PairedRow(
                method,
                ref,
                task,
                seeds,
                ahead=signs.count(1),
                level=signs.count(0),
                behind=signs.count(-1),
                mean=mean,
                ci95=ci,
                n=n,
            )
        )
    return out


def _seed_cell(rows: Sequence[dict[str, Any]]) -> str:
    hits = [r for r in rows if r.get("detection_step") is not None]
    cell = f"{len(hits)}/{len(rows)}"
    times = [float(r["detection_time_s"]) for r in hits if r.get("detection_time_s") is not None]
    return cell + (f" ({np.mean(times):.1f} s)" if times else "")


def paired_tables(rows: Sequence[dict[str, Any]], reference: str = "base") -> str:
    """Per task: each trained method seed by seed, then paired with ``reference``.

    ``rows`` are the trained methods' episodes, as for :func:`paired_with_reference`.
    """
    groups = _by_seed(rows)
    paired = paired_with_reference(rows, reference)
    lines: list[str] = []
    for task in sorted({t for t, _m in groups}):
        methods = sorted(m for t, m in groups if t == task)
        seeds = sorted({i for (t, _m), by in groups.items() if t == task for i in by})
        lines += [f"#### Task {task}", ""]
        header = ["Method", *[f"Seed {i}" for i in seeds]]
        lines.append("| " + " | ".join(header) + " |")
        lines.append("|" + "|".join(["---"] + ["---:"] * len(seeds)) + "|")
        for method in methods:
            by = groups[(task, method)]
            cells = [_seed_cell(by[i]) if i in by else "" for i in seeds]
            lines.append(f"| {method} | " + " | ".join(cells) + " |")
        rows_here = [p for p in paired if p.task == task]
        if rows_here:
            lines.append("")
            header = [
                "Method",
                "Against",
                "Seeds",
                *[label for _k, label, _d in PAIRED_METRICS],
                "Ahead / level / behind",
            ]
            lines.append("| " + " | ".join(header) + " |")
            lines.append("|" + "|".join(["---", "---"] + ["---:"] * (len(header) - 2)) + "|")
            for p in rows_here:
                cells = [_ci_cell(p.mean[k], p.ci95[k], d) for k, _l, d in PAIRED_METRICS]
                lines.append(
                    f"| {p.method} | {p.reference} | {len(p.seeds)} | "
                    + " | ".join(cells)
                    + f" | {p.ahead} / {p.level} / {p.behind} |"
                )
        lines.append("")
    lines.append(
        "Seed by seed: spawns that detected fire out of those flown, and in brackets the mean "
        "time to detection (simulated s) over those that did. Paired: the variants share their "
        f"PPO seeds, so each seed is compared with the same seed of `{reference}` (a "
        f"`-sampled` method with `{reference}-sampled`): mean difference, method minus "
        "reference, ± the 95 % interval (Student's t) over the pairs; time to detection over "
        "the pairs where both detected. Ahead / level / behind counts the pairs by who "
        "detected from more spawns."
    )
    return "\n".join(lines) + "\n"


def write_paired_tables(
    out_dir: Path, rows: Sequence[dict[str, Any]], reference: str = "base"
) -> list[Path]:
    """Write ``paired_summary.csv`` and ``tables_paired.md`` from the trained methods' rows."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    keys = [k for k, _l, _d in PAIRED_METRICS]
    writer.writerow(
        ["task", "method", "reference", "pairs", "ahead", "level", "behind"]
        + [f"{k}_diff_{s}" for k in keys for s in ("mean", "ci95", "n")]
    )
    for p in paired_with_reference(rows, reference):
        writer.writerow(
            [p.task, p.method, p.reference, len(p.seeds), p.ahead, p.level, p.behind]
            + [_cell(v) for k in keys for v in (p.mean[k], p.ci95[k], p.n[k])]
        )
    csv_path = out_dir / "paired_summary.csv"
    atomic_write_text(csv_path, buf.getvalue())
    md_path = out_dir / "tables_paired.md"
    atomic_write_text(md_path, paired_tables(rows, reference))
    return [csv_path, md_path]


def plot_training_curves(
    curves: dict[str, list[tuple[NDArray[np.float64], NDArray[np.float64]]]], path: Path
) -> Path:
    """Episode return against env steps per variant: each seed faint, the seed mean bold.

    Args:
        curves: Variant -> per seed ``(end step of each episode, episode return)``.
        path: PNG to write.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 5))
    ax = fig.add_subplot()
    for i, (variant, runs) in enumerate(sorted(curves.items())):
        color = f"C{i % 10}"
        ends = [float(x[-1]) for x, _y in runs if x.size]
        if not ends:
            continue
        grid = np.linspace(0.0, min(ends), 100)
        smoothed = []
        for x, y in runs:
            if x.size < 2:
                continue
            ys = moving_average(y, 10)
            ax.plot(x, ys, color=color, alpha=0.25, linewidth=0.7)
            smoothed.append(np.interp(grid, x, ys))
        if smoothed:
            ax.plot(grid, np.mean(smoothed, axis=0), color=color, linewidth=2.0, label=variant)
    ax.set_xlabel("env steps")
    ax.set_ylabel("episode return (10-episode mean)")
    ax.set_title("Training curves: each seed faint, mean over seeds bold")
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    return _save(fig, path)

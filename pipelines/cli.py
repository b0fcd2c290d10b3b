"""``python -m pipelines``: the pipeline command line (a thin shell over the library).

Subcommands: ``build`` (every incident of a catalog) and ``ablation`` (train, evaluate,
baselines, report). Both run on a local Dask cluster unless ``--scheduler`` or
``--scheduler-file`` names an existing one.

Exit codes: 0 every unit succeeded (or was already done), 1 some units failed (each is in the
summary and the results store) or the command was stopped (Ctrl-C, SIGTERM, SIGHUP), 2 bad
input (one line naming the file and the problem).

SIGTERM and SIGHUP stop a command as Ctrl-C does: the cleanup runs (the twinservers it started,
which live in their own sessions, and the local Dask cluster are stopped), and the units that
finished stay in the results store for the next run to skip.
"""

from __future__ import annotations

import functools
import logging
import os
import shlex
import signal
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, ParamSpec, TypeVar

import click

from agent.rl.config import EXTRACTORS, VEC_ENVS
from agent.vlm.registry import DEFAULT_SCORER, SCORERS
from pipelines import __version__
from pipelines.errors import PipelineError

__all__ = ["cli", "main"]

P = ParamSpec("P")
R = TypeVar("R")
EXIT_UNITS_FAILED = 1
EXIT_BAD_INPUT = 2


def _handle_errors(func: Callable[P, R]) -> Callable[P, R]:
    """Pipeline, builder and agent errors become one line on stderr and exit code 2."""

    @functools.wraps(func)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        from twinbuilder.errors import TwinBuilderError

        try:
            return func(*args, **kwargs)
        except (PipelineError, TwinBuilderError) as exc:
            click.echo(f"error: {exc}", err=True)
            sys.exit(EXIT_BAD_INPUT)

    return wrapper


def _say(message: str) -> None:
    click.echo(message, err=True)


def cluster_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """The options every subcommand shares: where to run."""
    options = [
        click.option(
            "--scheduler",
            default=None,
            metavar="ADDRESS",
            help="Existing Dask scheduler, e.g. tcp://host:8786 (default: a local cluster).",
        ),
        click.option(
            "--scheduler-file",
            default=None,
            type=click.Path(dir_okay=False),
            help="Scheduler file of an existing cluster (dask scheduler --scheduler-file).",
        ),
        click.option(
            "--workers",
            "n_workers",
            type=click.IntRange(min=1),
            default=None,
            help="Worker processes of the local cluster [CPU count].",
        ),
        click.option("--no-progress", is_flag=True, help="No progress bar."),
    ]
    for option in reversed(options):
        func = option(func)
    return func


@click.group()
@click.version_option(__version__, prog_name="pipelines")
@click.option("-v", "--verbose", count=True, help="More log output (-vv for debug).")
def cli(verbose: int) -> None:
    """FireTwin pipelines: many incidents, seeds and variants at once, on Dask."""
    if verbose == 0:
        # distributed logs every worker start and stop at INFO; keep the console readable
        # (read when distributed is imported, here and in the local workers it spawns)
        os.environ.setdefault("DASK_LOGGING__DISTRIBUTED", "warning")
    level = logging.DEBUG if verbose >= 2 else logging.INFO if verbose else logging.WARNING
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")


@cli.command()
@click.argument("catalog", nargs=-1, required=True)
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("twins"),
    show_default=True,
    help="Root folder of twin packages (shared by every worker).",
)
@click.option(
    "--store",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Results store folder [OUT/.pipelines/build].",
)
@click.option("--version", "version", default=None, help="One version X.Y.Z for every package.")
@click.option("--cell-size", type=float, default=None, help="Override every cell size, m.")
@click.option("--retries", type=click.IntRange(min=0), default=1, show_default=True)
@click.option("--force", is_flag=True, help="Rebuild what is done (as new versions).")
@cluster_options
@_handle_errors
def build(
    catalog: tuple[str, ...],
    out: Path,
    store: Path | None,
    version: str | None,
    cell_size: float | None,
    retries: int,
    force: bool,
    scheduler: str | None,
    scheduler_file: str | None,
    n_workers: int | None,
    no_progress: bool,
) -> None:
    """Build every incident of CATALOG (folders, .toml files, list files or names)."""
    from pipelines.build import run_builds
    from pipelines.catalog import load_catalog
    from pipelines.cluster import connect
    from pipelines.summary import build_table

    entries = load_catalog(catalog)
    with connect(scheduler, scheduler_file=scheduler_file, n_workers=n_workers, say=_say) as client:
        summary = run_builds(
            entries,
            out,
            client,
            store=store,
            version=version,
            cell_size_m=cell_size,
            retries=retries,
            force=force,
            progress=not no_progress,
        )
    click.echo(build_table(summary))
    click.echo(
        f"{summary.n_built} built, {summary.n_skipped} already done, {summary.n_failed} "
        f"failed in {summary.wall_s:.1f} s; results store {summary.store}"
    )
    if not summary.ok:
        sys.exit(EXIT_UNITS_FAILED)


def _csv(text: str) -> tuple[str, ...]:
    return tuple(t.strip() for t in text.split(",") if t.strip() and t.strip() != "none")


def _tasks(text: str) -> tuple[int, ...]:
    if text.strip().lower() == "all":
        return (1, 2, 3, 4, 5)
    try:
        return tuple(int(t) for t in _csv(text))
    except ValueError:
        raise click.BadParameter(f"{text!r}: give 1..5, a comma list, or 'all'") from None


def _variant_seeds(text: str) -> tuple[tuple[str, int], ...]:
    pairs = []
    for item in _csv(text):
        variant, eq, n = item.partition("=")
        if not eq or not n.strip().isdigit():
            raise click.BadParameter(
                f"{item!r}: give VARIANT=N, comma-separated", param_hint="'--variant-seeds'"
            )
        pairs.append((variant.strip(), int(n)))
    return tuple(pairs)


@cli.command()
@click.option(
    "--twins",
    "twins_dir",
    type=click.Path(file_okay=False, exists=True, path_type=Path),
    default=Path("twins"),
    show_default=True,
    help="Folder of twin packages the per-machine servers serve.",
)
@click.option("--twin", default="king_fire@latest", show_default=True, help="ID@VERSION.")
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("runs/ablation"),
    show_default=True,
    help="Results store and report folder.",
)
@click.option(
    "--variants",
    default="base,vlm-only,vlm-top,vlm-angled,vlm-unsegmented,vlm-final",
    show_default=True,
    help="Comma list of reward variants.",
)
@click.option("--seeds", "n_seeds", type=click.IntRange(min=1), default=3, show_default=True)
@click.option(
    "--variant-seeds",
    default="none",
    show_default=True,
    help="VARIANT=N comma list: these variants train the first N of the seeds instead of "
    "--seeds (their other units keep their keys).",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Root SeedSequence entropy.")
@click.option("--train-task", type=click.IntRange(1, 5), default=2, show_default=True)
@click.option("--tasks", default="all", show_default=True, help="Evaluated tasks: 1..5, list, all.")
@click.option("--spawns", "n_spawns", type=click.IntRange(min=1), default=5, show_default=True)
@click.option(
    "--baselines",
    default="lawnmower,spiral,smoke-follow",
    show_default=True,
    help="Comma list of baselines, or none.",
)
@click.option("--timesteps", type=click.IntRange(min=1), default=200_000, show_default=True)
@click.option("--max-episode-steps", type=click.IntRange(min=1), default=4000, show_default=True)
@click.option("--eval-max-steps", type=click.IntRange(min=1), default=4000, show_default=True)
@click.option("--image-size", type=click.IntRange(min=16), default=64, show_default=True)
@click.option("--extractor", type=click.Choice(EXTRACTORS), default="lean", show_default=True)
@click.option("--scorer", type=click.Choice(SCORERS), default=DEFAULT_SCORER, show_default=True)
@click.option("--scorer-model", default=None, help="The scorer's weights (default: its own).")
@click.option("--prompt", default="P3", show_default=True, help="Reward prompt: P1..P4 or text.")
@click.option("--shaping-gamma", type=float, default=None, help="Shaping discount [PPO's gamma].")
@click.option(
    "--results-doc",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Write the results section (tables with 95 % CI over seeds) into this Markdown file.",
)
@click.option("--n-steps", type=click.IntRange(min=2), default=2000, show_default=True)
@click.option(
    "--n-envs", type=click.IntRange(min=1), default=4, show_default=True, help="Envs per rollout."
)
@click.option(
    "--threads",
    "torch_threads",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    help="Torch threads of each training (workers x threads should not exceed the cores).",
)
@click.option(
    "--vec",
    type=click.Choice(VEC_ENVS),
    default="dummy",
    show_default=True,
    help="How each training steps its envs (thread: --threads at once).",
)
@click.option("--batch-size", type=click.IntRange(min=2), default=400, show_default=True)
@click.option("--n-epochs", type=click.IntRange(min=1), default=20, show_default=True)
@click.option("--eval-every", type=click.IntRange(min=0), default=20_000, show_default=True)
@click.option("--checkpoint-every", type=click.IntRange(min=0), default=20_000, show_default=True)
@click.option("--device", default="auto", show_default=True, help="auto, cpu or cuda.")
@click.option("--no-tensorboard", is_flag=True, help="No TensorBoard logs.")
@click.option(
    "--sampled-tasks",
    default="none",
    show_default=True,
    help="Tasks (1..5, list, all, none) where every checkpoint also flies sampling its "
    "actions (method <variant>-sampled).",
)
@cluster_options
@_handle_errors
def ablation(
    twins_dir: Path,
    twin: str,
    out: Path,
    variants: str,
    n_seeds: int,
    variant_seeds: str,
    seed: int,
    train_task: int,
    tasks: str,
    n_spawns: int,
    baselines: str,
    timesteps: int,
    max_episode_steps: int,
    eval_max_steps: int,
    image_size: int,
    extractor: str,
    scorer: str,
    scorer_model: str | None,
    prompt: str,
    shaping_gamma: float | None,
    results_doc: Path | None,
    n_steps: int,
    n_envs: int,
    torch_threads: int,
    vec: str,
    batch_size: int,
    n_epochs: int,
    eval_every: int,
    checkpoint_every: int,
    device: str,
    no_tensorboard: bool,
    sampled_tasks: str,
    scheduler: str | None,
    scheduler_file: str | None,
    n_workers: int | None,
    no_progress: bool,
) -> None:
    """Train every variant x seed, evaluate every checkpoint and baseline, write the report."""
    from agent.errors import AgentError
    from agent.rl.config import PPOHyperparams
    from pipelines.ablation import AblationConfig, run_ablation
    from pipelines.cluster import connect
    from pipelines.summary import ablation_table

    cfg = AblationConfig(
        twins_dir=twins_dir,
        twin=twin,
        out_dir=out,
        variants=_csv(variants),
        n_seeds=n_seeds,
        variant_seeds=_variant_seeds(variant_seeds),
        seed=seed,
        train_task=train_task,
        tasks=_tasks(tasks),
        n_spawns=n_spawns,
        baselines=_csv(baselines),
        timesteps=timesteps,
        max_episode_steps=max_episode_steps,
        eval_max_steps=eval_max_steps,
        image_size=image_size,
        extractor=extractor,
        scorer=scorer,
        scorer_model=scorer_model,
        prompt=prompt,
        shaping_gamma=shaping_gamma,
        ppo=PPOHyperparams(n_steps=n_steps, batch_size=batch_size, n_epochs=n_epochs),
        n_envs=n_envs,
        torch_threads=torch_threads,
        vec=vec,
        eval_every=eval_every,
        checkpoint_every=checkpoint_every,
        device=device,
        tensorboard=not no_tensorboard,
        sampled_tasks=() if sampled_tasks.strip() == "none" else _tasks(sampled_tasks),
    )
    try:
        with connect(
            scheduler, scheduler_file=scheduler_file, n_workers=n_workers, say=_say
        ) as client:
            result = run_ablation(cfg, client, progress=not no_progress)
    except AgentError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(EXIT_BAD_INPUT)
    click.echo(ablation_table(result))
    if result.report_dir is not None:
        click.echo(f"report: {result.report_dir / 'tables.md'}")
        if results_doc is not None:
            from pipelines.ablation import write_results_doc

            command = _command_line(click.get_current_context())
            click.echo(f"results: {write_results_doc(result.out_dir, results_doc, command)}")
    click.echo(
        f"{len(result.ran)} unit(s) ran, {len(result.records) - len(result.ran)} already done, "
        f"{len(result.failed)} failed; results store {result.out_dir}"
    )
    if not result.ok:
        sys.exit(EXIT_UNITS_FAILED)


def _command_line(ctx: click.Context) -> str:
    """The invocation as a command line: the options given, in the command's order."""
    from click.core import ParameterSource

    words = ["python -m pipelines", ctx.info_name or "ablation"]
    for param in ctx.command.params:
        name = param.name or ""
        if ctx.get_parameter_source(name) != ParameterSource.COMMANDLINE:
            continue
        if name in ("scheduler", "scheduler_file"):
            continue  # where it ran, not what
        flag = param.opts[0]
        value = ctx.params[name]
        if isinstance(param, click.Option) and param.is_flag:
            words.append(flag)
        else:
            words += [flag, shlex.quote(str(value))]
    return " ".join(words)


def _interrupt(signum: int, _frame: Any) -> None:
    raise KeyboardInterrupt(f"stopped by {signal.Signals(signum).name}")


def main() -> None:
    """Entry point of ``python -m pipelines`` (SIGTERM and SIGHUP unwind like Ctrl-C)."""
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _interrupt)
    cli(prog_name="python -m pipelines")

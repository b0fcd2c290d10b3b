"""``twinagent eval``: fly a PPO checkpoint over tasks x spawn points; tables and plots."""

from __future__ import annotations

from pathlib import Path

import click

from agent.cli._common import handle_errors, passive_openmp
from agent.vlm.registry import SCORERS

__all__ = ["eval_cmd"]


@click.command("eval")
@click.option("--server", "server_url", required=True, help="twinserver URL.")
@click.option("--twin", required=True, help="ID@VERSION (latest allowed).")
@click.option(
    "--checkpoint",
    type=click.Path(path_type=Path),
    required=True,
    help="A PPO .zip or a run folder (best/best_model.zip, else final.zip).",
)
@click.option("--task", "task_text", default="2", show_default=True, help="1..5, '1,3' or all.")
@click.option(
    "--runs",
    type=click.IntRange(1),
    default=5,
    show_default=True,
    help="Spawn points per task (one episode each).",
)
@click.option("--out", "out_dir", type=click.Path(path_type=Path, file_okay=False), required=True)
@click.option("--label", default=None, help="Method name in tables (default: the run's variant).")
@click.option("--variant", default=None, help="Reward variant to score with (default: the run's).")
@click.option("--max-steps", type=click.IntRange(1), default=4000, show_default=True)
@click.option(
    "--scorer", type=click.Choice(SCORERS), default=None, help="Scorer (default: the run's)."
)
@click.option("--device", default="cpu", show_default=True)
@click.option("--prompt", default=None, help="Reward prompt, P1..P4 or text (default: the run's).")
@click.option(
    "--seed", type=int, default=0, show_default=True, help="Seed of the resets and draws."
)
@click.option(
    "--stochastic/--deterministic",
    default=False,
    show_default=True,
    help="Sample each action from the policy's distribution (seeded by --seed), "
    "not its most likely one.",
)
@click.option("--progress/--no-progress", default=True, show_default=True)
@handle_errors
def eval_cmd(
    server_url: str,
    twin: str,
    checkpoint: Path,
    task_text: str,
    runs: int,
    out_dir: Path,
    label: str | None,
    variant: str | None,
    max_steps: int,
    scorer: str | None,
    device: str,
    prompt: str | None,
    seed: int,
    stochastic: bool,
    progress: bool,
) -> None:
    """Evaluate a checkpoint: CSV + Markdown tables (mean ± std) and PNG plots in OUT."""
    passive_openmp()
    from agent.rl.evaluate import (
        EvalSetup,
        PPOController,
        check_cameras,
        check_image_size,
        evaluate,
        load_policy,
        parse_tasks,
    )
    from agent.rl.train import configure_threads, resolve_device
    from agent.sim.reward import DEFAULT_GAMMA
    from agent.vlm.registry import DEFAULT_SCORER

    configure_threads(1)
    tasks = parse_tasks(task_text)
    model, meta = load_policy(checkpoint, device=resolve_device(device))
    image_size = int(meta.get("image_size", 64))
    check_image_size(model, image_size)
    chosen_variant = variant or str(meta.get("variant", "vlm-final"))
    check_cameras(model, chosen_variant)
    setup = EvalSetup(
        server_url=server_url,
        twin=twin,
        tasks=tasks,
        runs=runs,
        variant=chosen_variant,
        image_size=image_size,
        max_steps=max_steps,
        scorer=scorer or str(meta.get("scorer", DEFAULT_SCORER)),
        scorer_model=None if scorer else meta.get("scorer_model"),
        prompt=prompt or str(meta.get("prompt", "P3")),
        shaping_gamma=float(meta.get("shaping_gamma_resolved", DEFAULT_GAMMA)),
        seed=seed,
    )
    default_label = f"ppo-{chosen_variant}" + ("-sampled" if stochastic else "")
    controller = PPOController(
        model, label=label or default_label, deterministic=not stochastic, seed=seed
    )
    extra = {
        "checkpoint": str(checkpoint),
        "actions": "sampled" if stochastic else "most likely",
        "run": meta,
    }
    written = evaluate(controller, setup, out_dir, progress, extra=extra)
    click.echo(f"tables: {out_dir / 'tables.md'}")
    for path in written:
        click.echo(str(path))

"""``sonarlab demo``: the whole of sonarlab on simulated data."""

from __future__ import annotations

from pathlib import Path

import click


@click.command()
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("sonarlab-demo"),
    show_default=True,
    help="Folder for the demo's files.",
)
@click.pass_context
def demo(ctx: click.Context, /, out: Path) -> None:
    """Run the whole of sonarlab on simulated data, with no data of your own.

    Simulates a bottom-only pass and a survey pass along a pipe (written as MCAP), fits the
    sea-bottom model on the first, loads the simulator's ground truth into a label store, replays
    the criterion over the survey, evaluates the sign of eps against the labels and builds the
    HTML report, all in --out. At the end it prints the headline, where each file is, and the
    commands that redo each step by hand. Takes well under a minute.

    \b
    Example:
      sonarlab demo --out /tmp/sonarlab-demo
    """
    from sonarlab.demo import run_demo  # noqa: PLC0415

    result = run_demo(out, progress=not ctx.obj["quiet"], echo=click.echo)
    click.echo(f"\n{result.evaluation.headline()}")
    click.echo("\nfiles:")
    for what, path in (
        ("report", result.report),
        ("logs", f"{result.bottom_log}, {result.survey_log}"),
        ("label store", result.store),
        ("bottom model", result.model),
        ("eps per scan", result.results),
    ):
        click.echo(f"  {what:<13} {path}")
    click.echo("\neach step by hand:")
    for command in result.commands:
        click.echo(f"  {command}")

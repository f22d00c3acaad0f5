"""``sonarlab simulate``: synthetic logs with ground truth, and the paper's closed-loop runs."""

from __future__ import annotations

import math
from pathlib import Path
from typing import cast, get_args

import click

from sonarlab.errors import ConfigError
from sonarlab.io.writers import WriteFormat

__all__: list[str] = []


def _key_values(items: tuple[str, ...]) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item!r} is not KEY=VALUE", hint="write it like --set duration_s=60")
        out[key.strip()] = value.strip()
    return out


@click.command()
@click.argument("scenario", metavar="SCENARIO")
@click.option(
    "-o",
    "--output",
    type=click.Path(path_type=Path),
    required=True,
    help="Output log: .mcap, .bag (ROS1), .csv, .parquet, or a folder name for a ROS2 bag.",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(get_args(WriteFormat)),
    help="Output format (default: from OUTPUT's suffix).",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of every random draw.")
@click.option(
    "--set",
    "settings",
    multiple=True,
    metavar="KEY=VALUE",
    help="Override a parameter, e.g. --set duration_s=60 --set n_samples=1000. Repeatable; "
    "see docs/simulator.md for the keys.",
)
@click.option(
    "--figures",
    "figures_dir",
    type=click.Path(file_okay=False, path_type=Path),
    help="Folder to save the trajectory and tracking-error figures in (PNG).",
)
@click.option(
    "--truth-csv",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Also write the per-scan ground truth as a labels CSV, for `sonarlab label import`.",
)
@click.pass_context
def simulate(
    ctx: click.Context,
    /,
    scenario: str,
    output: Path,
    fmt: str | None,
    seed: int,
    settings: tuple[str, ...],
    figures_dir: Path | None,
    truth_csv: Path | None,
) -> None:
    """Simulate a scenario and write it as a log with its ground truth.

    SCENARIO is one of straight, right-angle, seafloor-change (closed-loop tracking with the
    criterion, the paper's Figs. 10-15), survey (a manually driven pass along a pipe) and
    bottom-only (seabed without pipe, for fitting p1). The log holds the pings; the per-scan
    truth, the vehicle track and the pipe's axis travel on the /sonarlab/truth, /sonarlab/track
    and /sonarlab/pipe streams.

    \b
    Example:
      sonarlab simulate survey -o survey.mcap --seed 1 --truth-csv survey-truth.csv
      sonarlab simulate straight -o straight.mcap --set duration_s=120 --figures figs
    """
    from sonarlab.io.writers import output_format  # noqa: PLC0415
    from sonarlab.sim import parse_params  # noqa: PLC0415
    from sonarlab.sim import simulate as run_simulation  # noqa: PLC0415

    params = parse_params(scenario, _key_values(settings))
    # Before the run, not after minutes of simulation: the output must be writable.
    kind = output_format(output, cast("WriteFormat | None", fmt))
    if kind in ("rosbag1", "rosbag2") and output.exists():
        raise click.ClickException(
            f"{output}: exists already, and sonarlab does not overwrite bags; "
            "remove it or choose another name"
        )
    run = run_simulation(scenario, seed, progress=not ctx.obj["quiet"], **params)
    n = run.write(output, kind)
    truth = run.truth
    visible = int(truth["pipe_visible"].sum())
    click.echo(f"wrote {n:,} pings to {output}")
    click.echo(f"scenario     {run.scenario} (seed {run.seed})")
    click.echo(f"duration     {(int(run.pings.t_ns[-1]) - int(run.pings.t_ns[0])) / 1e9:.1f} s")
    click.echo(f"scans        {len(truth):,} ({visible:,} with the pipe in view)")
    if run.results is not None:
        ok = run.results["eps"].notna().sum()
        click.echo(f"eps          {ok:,} scans evaluated on line")
    err = run.final_error_m
    if math.isfinite(err):
        click.echo(f"final error  {err:.3f} m (|e_traj| at the last ping)")
    elif len(run.pipe_xy):
        click.echo("final error  none: the vehicle ended past the end of the pipe (see pipe_length_m)")
    if truth_csv is not None:
        from sonarlab.sim import truth_labels  # noqa: PLC0415

        truth_labels(output).to_csv(truth_csv, index=False)
        click.echo(f"truth labels {truth_csv} (sonarlab label import {truth_csv} --log {output})")
    if figures_dir is not None:
        from sonarlab import plot  # noqa: PLC0415

        figures_dir.mkdir(parents=True, exist_ok=True)
        names = [f"{run.scenario}-track.png", f"{run.scenario}-error.png"]
        plot.track(run.track, run.pipe_xy).savefig(figures_dir / names[0], dpi=120)
        plot.tracking_error(run.track).savefig(figures_dir / names[1], dpi=120)
        click.echo(f"figures      {', '.join(str(figures_dir / n) for n in names)}")

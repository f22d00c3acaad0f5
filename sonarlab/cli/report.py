"""``sonarlab report``: a campaign of logs as HTML pages."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import click

from sonarlab.cli.options import (
    bottom_option,
    dead_band_option,
    half_angle_option,
    label_set_option,
    labels_option,
    log_options,
    mounting_and_mapping,
    radians_or_none,
)

MAX_JOBS = 256
"""The most local worker processes (each holds a log's scans and figures while it works)."""


@click.command("report")
@click.argument("logs", nargs=-1, required=True, type=click.Path(path_type=Path))
@labels_option(True)
@label_set_option
@bottom_option(True)
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Folder for index.html, the log pages and their figures.",
)
@click.option(
    "--jobs",
    type=click.IntRange(1, MAX_JOBS),
    default=1,
    show_default=True,
    help=f"Logs analysed in parallel processes (at most {MAX_JOBS}).",
)
@click.option(
    "--scheduler",
    metavar="tcp://HOST:PORT",
    help="Run the per-log work on this Dask distributed scheduler instead of local processes.",
)
@half_angle_option
@dead_band_option
@click.option(
    "--max-miss-images",
    type=click.IntRange(min=0),
    default=12,
    show_default=True,
    help="Misses per log drawn as scan images.",
)
@click.option(
    "--tuned",
    "tuned_file",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    help="A model from `sonarlab tune`: add its leaderboard and both estimates to the index.",
)
@log_options
@click.pass_context
def report_cmd(
    ctx: click.Context,
    /,
    logs: tuple[Path, ...],
    labels_file: Path,
    label_set: str | None,
    model_file: Path,
    out_dir: Path,
    jobs: int,
    scheduler: str | None,
    half_angle: float | None,
    dead_band: float,
    max_miss_images: int,
    tuned_file: Path | None,
    **options: Any,
) -> None:
    """Build an HTML report over a campaign of logs: an index and one page per log.

    Each page has the log's sign agreement with its interval, the agreement by pipe angle, the
    figures, its misses as scan images and its provenance (sonarlab version, log and bottom-model
    SHA-256, label-set snapshot, settings). The pages open from the disk, with no server. A log
    that cannot be read is listed on the index with its error; the others are still reported,
    and the command then exits with status 1.

    \b
    Example:
      sonarlab report dives/*.mcap --labels labels.db --bottom bottom.json --out report --jobs 4
      sonarlab report dives/*.mcap --labels labels.db --bottom bottom.json --out report \\
          --scheduler tcp://10.0.0.5:8786
      sonarlab report dives/*.mcap --labels labels.db --bottom tuned.json --tuned tuned.json --out report
    """
    from sonarlab.report import build  # noqa: PLC0415

    topic = options.pop("topic")
    mount, mapping = mounting_and_mapping(**options)
    index = build(
        logs,
        labels_path=labels_file,
        label_set=label_set,
        bottom_path=model_file,
        out_dir=out_dir,
        jobs=jobs,
        scheduler=scheduler,
        progress=not ctx.obj["quiet"],
        half_angle_rad=radians_or_none(half_angle),
        dead_band_rad=math.radians(dead_band),
        max_miss_images=max_miss_images,
        topic=topic,
        mounting=mount,
        mapping=mapping,
        tuned_path=tuned_file,
    )
    text = index.read_text(encoding="utf-8")
    failed = text.count('<tr class="failed">')
    click.echo(
        f"{len(logs)} logs, {len(logs) - failed} reported" + (f", {failed} not readable" if failed else "")
    )
    click.echo(f"wrote {index}")
    if failed:
        # the report is whole, but a script running a campaign must see that logs are missing
        click.echo(
            f"error: {failed} of {len(logs)} logs could not be read; their errors are listed in {index}",
            err=True,
        )
        ctx.exit(1)

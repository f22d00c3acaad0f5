"""``sonarlab evaluate``: the sign of eps against the labels (the paper's sea-trial statistics)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from sonarlab.cli.common import (
    DIVERGENCE_CHOICE,
    angle_table,
    checked_labels,
    labels_head,
    options_with,
    replay_for,
    with_percentages,
)
from sonarlab.cli.options import (
    bottom_option,
    dead_band_option,
    half_angle_option,
    label_set_option,
    labels_option,
    log_options,
    open_from,
    radians_or_none,
)
from sonarlab.criterion import DIVERGENCES
from sonarlab.io import file_sha256

if TYPE_CHECKING:
    import pandas as pd

    from sonarlab.evaluate import Evaluation


@click.command("evaluate")
@click.argument("log", type=click.Path(path_type=Path))
@labels_option(True)
@label_set_option
@bottom_option(True)
@half_angle_option
@dead_band_option
@click.option("--divergence", type=DIVERGENCE_CHOICE, help="D in eps (default: the model's, kl).")
@click.option("--compare", is_flag=True, help="Also evaluate every divergence and print them side by side.")
@click.option(
    "--json", "json_file", type=click.Path(dir_okay=False, path_type=Path), help="Write the metrics as JSON."
)
@click.option(
    "--csv",
    "csv_file",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Write the per-scan table as CSV.",
)
@click.option(
    "--metrics-csv",
    "metrics_file",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Write the metrics as CSV: one row for all scans and one per |pipe angle| bin, with "
    "counts, agreement and interval (a row per divergence too with --compare).",
)
@click.option(
    "--queue",
    "queue_file",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    help="The queue the labels were made from (`sonarlab label queue`): an evaluation queue's "
    "labelled prefix is used, an unbiased sample; a tuning queue is recorded as biased. Kept in --json.",
)
@log_options
@click.pass_context
def evaluate_cmd(
    ctx: click.Context,
    /,
    log: Path,
    labels_file: Path,
    label_set: str | None,
    model_file: Path,
    half_angle: float | None,
    dead_band: float,
    divergence: str | None,
    compare: bool,
    json_file: Path | None,
    csv_file: Path | None,
    metrics_file: Path | None,
    queue_file: Path | None,
    **options: Any,
) -> None:
    """Compare the sign of eps with the labelled pipe side (the paper's sea-trial statistics).

    Replays the criterion over LOG, joins each scan with its label in the store, and prints the
    correct-sign count with a Wilson 95% interval and the agreement by |pipe angle|. eps > 0
    should go with a pipe to starboard (right), eps < 0 with one to port (left).

    \b
    Example:
      sonarlab evaluate dive.mcap --labels labels.db --bottom bottom.json --json metrics.json
      sonarlab evaluate dive.mcap --labels labels.db --bottom bottom.json --metrics-csv metrics.csv
      sonarlab evaluate dive.mcap --labels labels.db --label-set alice --bottom bottom.json --compare
      sonarlab evaluate dive.mcap --labels labels.db --bottom tuned.json --queue eval-queue.csv
    """
    from sonarlab import __version__  # noqa: PLC0415
    from sonarlab.criterion import BottomModel  # noqa: PLC0415
    from sonarlab.evaluate import compare as compare_runs  # noqa: PLC0415
    from sonarlab.evaluate import evaluate  # noqa: PLC0415

    model = BottomModel.load(model_file)
    opts = options_with(model, divergence)
    opened = open_from(ctx, log, **options)
    sha = opened.sha256()
    labels = checked_labels(labels_file, log, sha, label_set)
    sample = None
    if queue_file is not None:
        from sonarlab.labels.queue import queue_sample, read_queue  # noqa: PLC0415

        labels, sample = queue_sample(read_queue(queue_file), labels, log_sha256=sha)
    results = replay_for(ctx, opened, model, half_angle, opts)
    dead_band_rad = math.radians(dead_band)
    ev = evaluate(results, labels, label_set=label_set, dead_band_rad=dead_band_rad)
    click.echo(ev.headline())
    if sample is not None:
        click.echo(("" if sample.unbiased else "warning: ") + sample.describe(), err=not sample.unbiased)
    click.echo(
        f"{ev.n_scans} scans, {ev.n_labelled} labelled, {ev.n_evaluated} evaluable; "
        f"Spearman(eps, pipe angle) = {'-' if math.isnan(ev.spearman) else f'{ev.spearman:+.2f}'}"
    )
    reasons = {k: v for k, v in ev.reasons().items() if k != "evaluated"}
    if reasons:
        click.echo("not evaluated: " + ", ".join(f"{v} {k}" for k, v in reasons.items()))
    if len(ev.unmatched):
        click.echo(f"{len(ev.unmatched)} labels match no scan")
    click.echo("")
    click.echo(angle_table(ev.by_angle))
    side_by_side = None
    if compare:
        from sonarlab.evaluate import replay_divergences  # noqa: PLC0415

        others = replay_divergences(
            opened,
            model,
            [d for d in DIVERGENCES if d != opts.divergence],
            options=opts,
            half_angle_rad=radians_or_none(half_angle),
            progress=not ctx.obj["quiet"],
        )
        runs = {opts.divergence: results, **others}
        side_by_side = compare_runs(runs, labels, label_set=label_set, dead_band_rad=dead_band_rad)
        click.echo("")
        shown = with_percentages(side_by_side).assign(
            spearman=[f"{v:+.2f}" if math.isfinite(v) else "-" for v in side_by_side["spearman"]],
        )[["name", "n_evaluated", "n_correct", "agreement", "interval", "spearman"]]
        click.echo(shown.rename(columns={"name": "divergence"}).to_string(index=False))
    if json_file is not None:
        data = ev.to_dict()
        data["provenance"] = {
            "sonarlab_version": __version__,
            "log": str(log),
            "log_sha256": sha,
            "bottom_model": str(model_file),
            "bottom_model_sha256": file_sha256(model_file),
            "labels": str(labels_file),
            "labels_head_sha256": labels_head(labels_file),
            "half_angle_deg": half_angle,
            "dead_band_deg": dead_band,
            "criterion": opts.to_dict(),
            "label_queue": None if sample is None else {"path": str(queue_file), **sample.to_dict()},
        }
        if side_by_side is not None:
            data["divergences"] = [
                {k: (v if not (isinstance(v, float) and math.isnan(v)) else None) for k, v in row.items()}
                for row in side_by_side.to_dict(orient="records")
            ]
        json_file.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n", encoding="utf-8")
        click.echo(f"wrote {json_file}")
    if csv_file is not None:
        ev.joined.to_csv(csv_file, index=False)
        click.echo(f"wrote {csv_file}")
    if metrics_file is not None:
        _metrics_frame(ev, opts.divergence, side_by_side).to_csv(metrics_file, index=False)
        click.echo(f"wrote {metrics_file}")


def _metrics_frame(ev: Evaluation, divergence: str, side_by_side: pd.DataFrame | None) -> pd.DataFrame:
    """The metrics as one table: all scans, each angle bin, and each divergence when compared."""
    import pandas as pd  # noqa: PLC0415

    cols = ["n_evaluated", "n_correct", "agreement", "ci_low", "ci_high"]
    overall = {
        "scope": "all scans",
        "divergence": divergence,
        "low_deg": math.nan,
        "high_deg": math.nan,
        **ev.stats(),
    }
    bins = ev.by_angle.rename(columns={"bin": "scope"}).assign(divergence=divergence, spearman=math.nan)
    parts = [pd.DataFrame([overall]), bins]
    if side_by_side is not None:
        others = side_by_side[side_by_side["name"] != divergence]
        parts.append(
            others.rename(columns={"name": "divergence"})[["divergence", *cols, "spearman"]].assign(
                scope="all scans", low_deg=math.nan, high_deg=math.nan
            )
        )
    order = ["scope", "divergence", "low_deg", "high_deg", *cols, "spearman"]
    return pd.concat(parts, ignore_index=True)[order]

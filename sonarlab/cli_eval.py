"""The ``sonarlab evaluate``, ``sonarlab plot`` and ``sonarlab report`` commands.

They are registered on :data:`sonarlab.cli.main` when this module is imported (at the bottom of
:mod:`sonarlab.cli`).
"""

# ruff: noqa: D301 - click needs a real \b before unwrapped paragraphs, as in sonarlab/cli.py

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import click

from sonarlab.cli import _log_options, _mounting_and_mapping, _open, main
from sonarlab.criterion import DIVERGENCES
from sonarlab.io import file_sha256

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

    from sonarlab.criterion import BottomModel, CriterionOptions
    from sonarlab.evaluate import Evaluation
    from sonarlab.io.base import Log
    from sonarlab.types import Scan

__all__: list[str] = []

F = TypeVar("F", bound=Callable[..., Any])

FIGURE_SUFFIXES = (".png", ".svg", ".pdf")


def _radians(deg: float | None) -> float | None:
    return None if deg is None else math.radians(deg)


def _bottom_option(required: bool) -> Callable[[F], F]:
    return click.option(
        "--bottom",
        "model_file",
        type=click.Path(exists=True, dir_okay=False, path_type=Path),
        required=required,
        help="Bottom model from `sonarlab bottom fit`.",
    )


def _labels_option(required: bool) -> Callable[[F], F]:
    return click.option(
        "--labels",
        "labels_file",
        type=click.Path(exists=True, dir_okay=False, path_type=Path),
        required=required,
        help="Label store (SQLite file from `sonarlab label`).",
    )


_label_set_option = click.option(
    "--label-set", help="Label set to use (needed when the store holds several for the log)."
)
_half_angle_option = click.option(
    "--half-angle",
    type=click.FloatRange(0.0, 180.0, min_open=True),
    metavar="DEG",
    help="Half-width of the scanned sector in degrees.",
)
_dead_band_option = click.option(
    "--dead-band",
    type=click.FloatRange(0.0, 180.0),
    default=0.0,
    show_default=True,
    metavar="DEG",
    help="Pipe angles within this many degrees of the sonar axis give no side and are not evaluated.",
)
_output_figure = click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="Figure file: .png, .svg or .pdf.",
)
_scan_option = click.option(
    "--scan",
    "scan_index",
    type=int,
    required=True,
    help="Index of the scan (as `sonarlab scans` lists them).",
)


def _check_figure_path(output: Path) -> None:
    if output.suffix.lower() not in FIGURE_SUFFIXES:
        raise click.ClickException(f"{output}: write the figure as .png, .svg or .pdf")


def _save(fig: Figure, output: Path) -> None:
    fig.savefig(output, dpi=150)
    click.echo(f"wrote {output}")


def _labels_of(labels_file: Path, log_sha256: str) -> pd.DataFrame:
    from sonarlab.labels import LabelStore  # noqa: PLC0415

    with LabelStore(labels_file, read_only=True) as store:
        return store.labels(log_sha256)


def _checked_labels(labels_file: Path, log: Path, log_sha256: str, label_set: str | None) -> pd.DataFrame:
    """The log's labels, with the label set checked before the (long) replay.

    A log without labels is not an error (every scan is then unlabelled), but is said on stderr,
    with the likely cause: labels are keyed by the log's SHA-256, so an edited or cut copy of a
    labelled log has none.
    """
    labels = _labels_of(labels_file, log_sha256)
    sets = sorted({str(s) for s in labels["label_set"]})
    if not sets:
        click.echo(
            f"warning: {labels_file}: no labels for {log} (SHA-256 {log_sha256[:12]}...); labels "
            "follow a log's bytes, so a copy that was cut or edited has none (see `sonarlab label "
            "stats --store " + str(labels_file) + "`)",
            err=True,
        )
    elif label_set is not None and label_set not in sets:
        raise click.ClickException(
            f"{labels_file}: {log} has no labels in label set {label_set!r}; its label sets are "
            f"{', '.join(sets)}; choose one with --label-set"
        )
    elif label_set is None and len(sets) > 1:
        raise click.ClickException(
            f"{labels_file}: {log} has labels in {len(sets)} label sets ({', '.join(sets)}); "
            "choose one with --label-set"
        )
    return labels


def _replay(
    ctx: click.Context, opened: Log, model: BottomModel, half_angle: float | None, options: CriterionOptions
) -> pd.DataFrame:
    from sonarlab.replay import replay  # noqa: PLC0415

    return replay(
        opened,
        model,
        half_angle_rad=_radians(half_angle),
        options=options,
        progress=not ctx.obj["quiet"],
    )


def _find_scan(opened: Log, index: int, half_angle: float | None) -> Scan:
    from sonarlab.scans import assemble_scans  # noqa: PLC0415

    if index < 0:
        raise click.ClickException(f"--scan {index}: a scan index is >= 0 (see `sonarlab scans`)")
    last = -1
    for found in assemble_scans(opened.pings(), _radians(half_angle)):
        last = found.index
        if found.index == index:
            return found
        if found.index > index:
            break
    raise click.ClickException(
        f"{opened.path}: no scan {index}; the log's scans are 0..{last} (see `sonarlab scans`)"
    )


def _options_with(model: BottomModel, divergence: str | None) -> CriterionOptions:
    from dataclasses import replace  # noqa: PLC0415

    return model.options if divergence is None else replace(model.options, divergence=divergence)  # type: ignore[arg-type]


_DIVERGENCE_CHOICE = click.Choice(DIVERGENCES)


def _percent(value: float) -> str:
    return "-" if not math.isfinite(value) else f"{100 * value:.1f}%"


def _with_percentages(table: pd.DataFrame) -> pd.DataFrame:
    """``agreement`` as a percentage and an ``interval`` column from ``ci_low``, ``ci_high``."""
    return table.assign(
        agreement=[_percent(v) for v in table["agreement"]],
        interval=[
            "-" if not math.isfinite(lo) else f"[{_percent(lo)}, {_percent(hi)}]"
            for lo, hi in zip(table["ci_low"], table["ci_high"], strict=True)
        ],
    )


def _angle_table(by_angle: pd.DataFrame) -> str:
    shown = _with_percentages(by_angle)[["bin", "n_evaluated", "n_correct", "agreement", "interval"]]
    return str(shown.to_string(index=False))


@main.command("evaluate")
@click.argument("log", type=click.Path(path_type=Path))
@_labels_option(True)
@_label_set_option
@_bottom_option(True)
@_half_angle_option
@_dead_band_option
@click.option("--divergence", type=_DIVERGENCE_CHOICE, help="D in eps (default: the model's, kl).")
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
@_log_options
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
    """
    from sonarlab import __version__  # noqa: PLC0415
    from sonarlab.criterion import BottomModel  # noqa: PLC0415
    from sonarlab.evaluate import compare as compare_runs  # noqa: PLC0415
    from sonarlab.evaluate import evaluate  # noqa: PLC0415

    model = BottomModel.load(model_file)
    opts = _options_with(model, divergence)
    opened = _open(ctx, log, **options)
    sha = opened.sha256()
    labels = _checked_labels(labels_file, log, sha, label_set)
    results = _replay(ctx, opened, model, half_angle, opts)
    dead_band_rad = math.radians(dead_band)
    ev = evaluate(results, labels, label_set=label_set, dead_band_rad=dead_band_rad)
    click.echo(ev.headline())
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
    click.echo(_angle_table(ev.by_angle))
    side_by_side = None
    if compare:
        from sonarlab.evaluate import replay_divergences  # noqa: PLC0415

        others = replay_divergences(
            opened,
            model,
            [d for d in DIVERGENCES if d != opts.divergence],
            options=opts,
            half_angle_rad=_radians(half_angle),
            progress=not ctx.obj["quiet"],
        )
        runs = {opts.divergence: results, **others}
        side_by_side = compare_runs(runs, labels, label_set=label_set, dead_band_rad=dead_band_rad)
        click.echo("")
        shown = _with_percentages(side_by_side).assign(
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
            "half_angle_deg": half_angle,
            "dead_band_deg": dead_band,
            "criterion": opts.to_dict(),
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


# -- plot -------------------------------------------------------------------------------------


@main.group("plot")
def plot() -> None:
    """Draw the paper's figures from your own logs and labels, as .png, .svg or .pdf.

    \b
    Examples:
      sonarlab plot eps-angle dive.mcap --labels labels.db --bottom bottom.json -o fig16.png
      sonarlab plot scan dive.mcap --scan 12 --bottom bottom.json --labels labels.db -o scan12.png
    """


@plot.command("eps-angle")
@click.argument("log", type=click.Path(path_type=Path))
@_labels_option(True)
@_label_set_option
@_bottom_option(True)
@_half_angle_option
@_dead_band_option
@click.option("--divergence", type=_DIVERGENCE_CHOICE, help="D in eps (default: the model's, kl).")
@_output_figure
@_log_options
@click.pass_context
def plot_eps_angle(
    ctx: click.Context,
    /,
    log: Path,
    labels_file: Path,
    label_set: str | None,
    model_file: Path,
    half_angle: float | None,
    dead_band: float,
    divergence: str | None,
    output: Path,
    **options: Any,
) -> None:
    """Eps of every labelled scan against the pipe angle, wrong signs as + (paper Fig. 16).

    \b
    Example:
      sonarlab plot eps-angle dive.mcap --labels labels.db --bottom bottom.json -o fig16.png
    """
    from sonarlab.criterion import BottomModel  # noqa: PLC0415
    from sonarlab.evaluate import evaluate  # noqa: PLC0415
    from sonarlab.plot import eps_angle  # noqa: PLC0415
    from sonarlab.plot.evaluation import eps_label_for  # noqa: PLC0415

    _check_figure_path(output)
    model = BottomModel.load(model_file)
    opts = _options_with(model, divergence)
    opened = _open(ctx, log, **options)
    labels = _checked_labels(labels_file, log, opened.sha256(), label_set)
    results = _replay(ctx, opened, model, half_angle, opts)
    ev = evaluate(results, labels, label_set=label_set, dead_band_rad=math.radians(dead_band))
    click.echo(ev.headline())
    _save(eps_angle(ev, eps_label=eps_label_for(opts.divergence)), output)


def _label_row(
    labels_file: Path | None, opened: Log, found: Scan, label_set: str | None
) -> dict[str, Any] | None:
    if labels_file is None:
        return None
    labels = _labels_of(labels_file, opened.sha256())
    if label_set is not None:
        labels = labels[labels["label_set"] == label_set]
    inside = labels[(labels["t_ns"] >= found.t_start_ns) & (labels["t_ns"] <= found.t_end_ns)]
    if inside.empty:
        return None
    sets = sorted(set(inside["label_set"]))
    if len(sets) > 1:
        raise click.ClickException(
            f"{labels_file}: scan {found.index} of {opened.path} has labels in {len(sets)} sets "
            f"({', '.join(sets)}); choose one with --label-set"
        )
    return {str(k): v for k, v in inside.iloc[-1].to_dict().items()}


@plot.command("scan")
@click.argument("log", type=click.Path(path_type=Path))
@_scan_option
@_bottom_option(False)
@_labels_option(False)
@_label_set_option
@_half_angle_option
@click.option("--pipe-angle", type=float, metavar="DEG", help="Mark the pipe centre at this angle (degrees).")
@_output_figure
@_log_options
@click.pass_context
def plot_scan(
    ctx: click.Context,
    /,
    log: Path,
    scan_index: int,
    model_file: Path | None,
    labels_file: Path | None,
    label_set: str | None,
    half_angle: float | None,
    pipe_angle: float | None,
    output: Path,
    **options: Any,
) -> None:
    """One scan as a fan with the sonar axis, the pipe centre and eps (paper Figs. 2 and 17).

    With --bottom the title gives eps; with --labels (or --pipe-angle) the pipe centre is marked.

    \b
    Example:
      sonarlab plot scan dive.mcap --scan 12 --bottom bottom.json --labels labels.db -o scan12.png
    """
    from sonarlab.criterion import BottomModel  # noqa: PLC0415
    from sonarlab.plot import scan as scan_figure  # noqa: PLC0415
    from sonarlab.plot.evaluation import EPS_UNITS  # noqa: PLC0415

    _check_figure_path(output)
    opened = _open(ctx, log, **options)
    found = _find_scan(opened, scan_index, half_angle)
    model = None if model_file is None else BottomModel.load(model_file)
    result = None if model is None else model.evaluate_scan(found)
    eps_unit = None if model is None else EPS_UNITS.get(model.options.divergence)
    label: float | dict[str, Any] | None = (
        math.radians(pipe_angle)
        if pipe_angle is not None
        else _label_row(labels_file, opened, found, label_set)
    )
    _save(scan_figure(found, result=result, label=label, eps_unit=eps_unit), output)


@plot.command("profiles")
@click.argument("log", type=click.Path(path_type=Path))
@_scan_option
@click.option(
    "--pipe-angle", type=float, metavar="DEG", help="Angle of the pipe centre (degrees, + = starboard)."
)
@_labels_option(False)
@_label_set_option
@_half_angle_option
@click.option(
    "-n", "n_profiles", type=click.IntRange(min=1), default=3, show_default=True, help="Profiles per panel."
)
@_output_figure
@_log_options
@click.pass_context
def plot_profiles(
    ctx: click.Context,
    /,
    log: Path,
    scan_index: int,
    pipe_angle: float | None,
    labels_file: Path | None,
    label_set: str | None,
    half_angle: float | None,
    n_profiles: int,
    output: Path,
    **options: Any,
) -> None:
    """Example profiles from the pipe and from the seabed in one scan (paper Figs. 3 and 4).

    The pipe centre comes from --pipe-angle or from the scan's label in --labels.

    \b
    Example:
      sonarlab plot profiles dive.mcap --scan 12 --pipe-angle -4.5 -o profiles.png
    """
    from sonarlab.plot import profiles  # noqa: PLC0415

    _check_figure_path(output)
    opened = _open(ctx, log, **options)
    found = _find_scan(opened, scan_index, half_angle)
    if pipe_angle is not None:
        angle = math.radians(pipe_angle)
    else:
        row = _label_row(labels_file, opened, found, label_set)
        angle = math.nan if row is None else float(row.get("pipe_angle_rad", math.nan))
        if not math.isfinite(angle):
            raise click.ClickException(
                f"scan {scan_index} has no labelled pipe angle; give --pipe-angle DEG or label it first"
            )
    _save(profiles(found, angle, n=n_profiles), output)


@plot.command("hist")
@click.argument("log", type=click.Path(path_type=Path))
@_scan_option
@_bottom_option(True)
@_half_angle_option
@_output_figure
@_log_options
@click.pass_context
def plot_hist(
    ctx: click.Context,
    /,
    log: Path,
    scan_index: int,
    model_file: Path,
    half_angle: float | None,
    output: Path,
    **options: Any,
) -> None:
    """The symbol histograms v+ and v- of one scan beside the bottom distribution p1.

    \b
    Example:
      sonarlab plot hist dive.mcap --scan 12 --bottom bottom.json -o hist12.svg
    """
    from sonarlab.criterion import BottomModel  # noqa: PLC0415
    from sonarlab.plot import hist  # noqa: PLC0415

    _check_figure_path(output)
    model = BottomModel.load(model_file)
    opened = _open(ctx, log, **options)
    _save(hist(model, _find_scan(opened, scan_index, half_angle)), output)


@plot.command("series")
@click.argument("log", type=click.Path(path_type=Path))
@_bottom_option(True)
@_labels_option(False)
@_label_set_option
@_half_angle_option
@_dead_band_option
@click.option("--divergence", type=_DIVERGENCE_CHOICE, help="D in eps (default: the model's, kl).")
@_output_figure
@_log_options
@click.pass_context
def plot_series(
    ctx: click.Context,
    /,
    log: Path,
    model_file: Path,
    labels_file: Path | None,
    label_set: str | None,
    half_angle: float | None,
    dead_band: float,
    divergence: str | None,
    output: Path,
    **options: Any,
) -> None:
    """Eps of every scan over time, with the labels below it when --labels is given.

    \b
    Example:
      sonarlab plot series dive.mcap --bottom bottom.json --labels labels.db -o eps-time.png
    """
    from sonarlab.criterion import BottomModel  # noqa: PLC0415
    from sonarlab.plot import series  # noqa: PLC0415
    from sonarlab.plot.evaluation import eps_label_for  # noqa: PLC0415

    _check_figure_path(output)
    model = BottomModel.load(model_file)
    opts = _options_with(model, divergence)
    opened = _open(ctx, log, **options)
    labels = None if labels_file is None else _checked_labels(labels_file, log, opened.sha256(), label_set)
    results = _replay(ctx, opened, model, half_angle, opts)
    eps_label = eps_label_for(opts.divergence)
    fig = (
        series(results, eps_label=eps_label)
        if labels is None
        else series(
            results, labels, eps_label=eps_label, label_set=label_set, dead_band_rad=math.radians(dead_band)
        )
    )
    _save(fig, output)


@plot.command("track")
@click.argument("log", type=click.Path(exists=True, path_type=Path))
@click.option(
    "--pipe",
    "pipe_file",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    help="CSV of the pipe axis with columns x_m (north), y_m (east), in metres (default: the log's "
    "/sonarlab/pipe stream, which `sonarlab simulate` writes).",
)
@click.option("--error", "show_error", is_flag=True, help="Plot the tracking error over time instead.")
@_output_figure
def plot_track(log: Path, pipe_file: Path | None, show_error: bool, output: Path) -> None:
    """A simulated run: the trajectory against the pipe, or the tracking error (Figs. 10-15).

    LOG is a log written by `sonarlab simulate`; its /sonarlab/track stream holds the vehicle's
    track and its /sonarlab/pipe stream the pipe's axis.

    \b
    Example:
      sonarlab plot track run.mcap -o trajectory.png
      sonarlab plot track run.mcap --pipe pipe.csv -o trajectory.png
      sonarlab plot track run.mcap --error -o tracking-error.png
    """
    import numpy as np  # noqa: PLC0415
    import pandas as pd  # noqa: PLC0415

    from sonarlab.io import read_extra  # noqa: PLC0415
    from sonarlab.plot import track, tracking_error  # noqa: PLC0415

    _check_figure_path(output)
    records = read_extra(log, "/sonarlab/track")
    frame = pd.DataFrame([record for _, record in records])
    if "t_ns" not in frame.columns:
        frame["t_ns"] = [t for t, _ in records]
    frame = frame.astype({"t_ns": "int64"})
    if show_error:
        fig = tracking_error(frame)
    else:
        if pipe_file is not None:
            table = pd.read_csv(pipe_file)
            missing = [c for c in ("x_m", "y_m") if c not in table.columns]
            if missing:
                raise click.ClickException(
                    f"{pipe_file}:1: the pipe CSV lacks column(s) {', '.join(missing)}; it has "
                    f"{', '.join(map(str, table.columns)) or 'none'}; give the pipe axis as x_m (north), "
                    "y_m (east) in metres"
                )
            try:
                pipe = table[["x_m", "y_m"]].to_numpy(np.float64)
            except ValueError as err:
                raise click.ClickException(
                    f"{pipe_file}: x_m and y_m must be numbers in metres ({err})"
                ) from err
        else:
            pipe = _pipe_stream(log)
        fig = track(frame, pipe)
    _save(fig, output)


def _pipe_stream(log: Path) -> Any:
    """The pipe's axis from a simulated log's ``/sonarlab/pipe`` stream, (n, 2) metres (empty if none)."""
    import numpy as np  # noqa: PLC0415

    from sonarlab.io import extra_topics, read_extra  # noqa: PLC0415

    if "/sonarlab/pipe" not in extra_topics(log):
        return np.zeros((0, 2))
    (_, record), *_ = read_extra(log, "/sonarlab/pipe")
    try:
        return np.column_stack([np.asarray(record["x_m"], float), np.asarray(record["y_m"], float)])
    except (KeyError, TypeError, ValueError) as err:
        raise click.ClickException(
            f"{log}: the /sonarlab/pipe record is not x_m and y_m lists of metres ({err}); pass --pipe"
        ) from err


# -- report -----------------------------------------------------------------------------------


@main.command("report")
@click.argument("logs", nargs=-1, required=True, type=click.Path(path_type=Path))
@_labels_option(True)
@_label_set_option
@_bottom_option(True)
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Folder for index.html, the log pages and their figures.",
)
@click.option(
    "--jobs",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    help="Logs analysed in parallel processes.",
)
@click.option(
    "--scheduler",
    metavar="tcp://HOST:PORT",
    help="Run the per-log work on this Dask distributed scheduler instead of local processes.",
)
@_half_angle_option
@_dead_band_option
@click.option(
    "--max-miss-images",
    type=click.IntRange(min=0),
    default=12,
    show_default=True,
    help="Misses per log drawn as scan images.",
)
@_log_options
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
    """
    from sonarlab.report import build  # noqa: PLC0415

    topic = options.pop("topic")
    mount, mapping = _mounting_and_mapping(**options)
    index = build(
        logs,
        labels_path=labels_file,
        label_set=label_set,
        bottom_path=model_file,
        out_dir=out_dir,
        jobs=jobs,
        scheduler=scheduler,
        progress=not ctx.obj["quiet"],
        half_angle_rad=_radians(half_angle),
        dead_band_rad=math.radians(dead_band),
        max_miss_images=max_miss_images,
        topic=topic,
        mounting=mount,
        mapping=mapping,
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

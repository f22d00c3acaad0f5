"""``sonarlab plot``: the paper's figures from the user's own logs and labels."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from sonarlab.cli.common import (
    DIVERGENCE_CHOICE,
    check_figure_path,
    checked_labels,
    find_scan,
    labels_of,
    options_with,
    replay_for,
    save_figure,
)
from sonarlab.cli.options import (
    ANGLE_DEG,
    bottom_option,
    dead_band_option,
    half_angle_option,
    label_set_option,
    labels_option,
    log_options,
    open_from,
    output_figure_option,
    scan_option,
)

if TYPE_CHECKING:
    from sonarlab.io.base import Log
    from sonarlab.types import Scan


@click.group("plot")
def plot() -> None:
    """Draw the paper's figures from your own logs and labels, as .png, .svg or .pdf.

    \b
    Examples:
      sonarlab plot eps-angle dive.mcap --labels labels.db --bottom bottom.json -o fig16.png
      sonarlab plot scan dive.mcap --scan 12 --bottom bottom.json --labels labels.db -o scan12.png
    """


@plot.command("eps-angle")
@click.argument("log", type=click.Path(path_type=Path))
@labels_option(True)
@label_set_option
@bottom_option(True)
@half_angle_option
@dead_band_option
@click.option("--divergence", type=DIVERGENCE_CHOICE, help="D in eps (default: the model's, kl).")
@output_figure_option
@log_options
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

    check_figure_path(output)
    model = BottomModel.load(model_file)
    opts = options_with(model, divergence)
    opened = open_from(ctx, log, **options)
    labels = checked_labels(labels_file, log, opened.sha256(), label_set)
    results = replay_for(ctx, opened, model, half_angle, opts)
    ev = evaluate(results, labels, label_set=label_set, dead_band_rad=math.radians(dead_band))
    click.echo(ev.headline())
    save_figure(eps_angle(ev, eps_label=eps_label_for(opts.divergence)), output)


def _label_row(
    labels_file: Path | None, opened: Log, found: Scan, label_set: str | None
) -> dict[str, Any] | None:
    if labels_file is None:
        return None
    labels = labels_of(labels_file, opened.sha256())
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
@scan_option
@bottom_option(False)
@labels_option(False)
@label_set_option
@half_angle_option
@click.option(
    "--pipe-angle", type=ANGLE_DEG, metavar="DEG", help="Mark the pipe centre at this angle (degrees)."
)
@output_figure_option
@log_options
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

    check_figure_path(output)
    opened = open_from(ctx, log, **options)
    found = find_scan(opened, scan_index, half_angle)
    model = None if model_file is None else BottomModel.load(model_file)
    result = None if model is None else model.evaluate_scan(found)
    eps_unit = None if model is None else EPS_UNITS.get(model.options.divergence)
    label: float | dict[str, Any] | None = (
        math.radians(pipe_angle)
        if pipe_angle is not None
        else _label_row(labels_file, opened, found, label_set)
    )
    save_figure(scan_figure(found, result=result, label=label, eps_unit=eps_unit), output)


@plot.command("profiles")
@click.argument("log", type=click.Path(path_type=Path))
@scan_option
@click.option(
    "--pipe-angle", type=ANGLE_DEG, metavar="DEG", help="Angle of the pipe centre (degrees, + = starboard)."
)
@labels_option(False)
@label_set_option
@half_angle_option
@click.option(
    "-n", "n_profiles", type=click.IntRange(min=1), default=3, show_default=True, help="Profiles per panel."
)
@output_figure_option
@log_options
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

    check_figure_path(output)
    opened = open_from(ctx, log, **options)
    found = find_scan(opened, scan_index, half_angle)
    if pipe_angle is not None:
        angle = math.radians(pipe_angle)
    else:
        row = _label_row(labels_file, opened, found, label_set)
        angle = math.nan if row is None else float(row.get("pipe_angle_rad", math.nan))
        if not math.isfinite(angle):
            raise click.ClickException(
                f"scan {scan_index} has no labelled pipe angle; give --pipe-angle DEG or label it first"
            )
    save_figure(profiles(found, angle, n=n_profiles), output)


@plot.command("hist")
@click.argument("log", type=click.Path(path_type=Path))
@scan_option
@bottom_option(True)
@half_angle_option
@output_figure_option
@log_options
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

    check_figure_path(output)
    model = BottomModel.load(model_file)
    opened = open_from(ctx, log, **options)
    save_figure(hist(model, find_scan(opened, scan_index, half_angle)), output)


@plot.command("series")
@click.argument("log", type=click.Path(path_type=Path))
@bottom_option(True)
@labels_option(False)
@label_set_option
@half_angle_option
@dead_band_option
@click.option("--divergence", type=DIVERGENCE_CHOICE, help="D in eps (default: the model's, kl).")
@output_figure_option
@log_options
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

    check_figure_path(output)
    model = BottomModel.load(model_file)
    opts = options_with(model, divergence)
    opened = open_from(ctx, log, **options)
    labels = None if labels_file is None else checked_labels(labels_file, log, opened.sha256(), label_set)
    results = replay_for(ctx, opened, model, half_angle, opts)
    eps_label = eps_label_for(opts.divergence)
    fig = (
        series(results, eps_label=eps_label)
        if labels is None
        else series(
            results, labels, eps_label=eps_label, label_set=label_set, dead_band_rad=math.radians(dead_band)
        )
    )
    save_figure(fig, output)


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
@output_figure_option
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

    check_figure_path(output)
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
    save_figure(fig, output)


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

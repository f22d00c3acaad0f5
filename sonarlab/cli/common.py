"""Steps shared by the evaluate, plot and report commands: labels, replay, scans, figures."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import click

from sonarlab.cli.options import radians_or_none
from sonarlab.criterion import DIVERGENCES

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

    from sonarlab.criterion import BottomModel, CriterionOptions
    from sonarlab.io.base import Log
    from sonarlab.types import Scan

FIGURE_SUFFIXES = (".png", ".svg", ".pdf")


def check_figure_path(output: Path) -> None:
    """Refuse a figure path whose suffix matplotlib would not write as asked."""
    if output.suffix.lower() not in FIGURE_SUFFIXES:
        raise click.ClickException(f"{output}: write the figure as .png, .svg or .pdf")


def save_figure(fig: Figure, output: Path) -> None:
    """Write a figure and say where."""
    fig.savefig(output, dpi=150)
    click.echo(f"wrote {output}")


def labels_of(labels_file: Path, log_sha256: str) -> pd.DataFrame:
    """The store's labels of one log (by its SHA-256)."""
    from sonarlab.labels import LabelStore  # noqa: PLC0415

    with LabelStore(labels_file, read_only=True) as store:
        return store.labels(log_sha256)


def labels_head(labels_file: Path) -> str:
    """The label store's head hash: it names the exact state of its history (see `label verify`)."""
    from sonarlab.labels import LabelStore  # noqa: PLC0415

    with LabelStore(labels_file, read_only=True) as store:
        return store.head_sha256()


def checked_labels(labels_file: Path, log: Path, log_sha256: str, label_set: str | None) -> pd.DataFrame:
    """The log's labels, with the label set checked before the (long) replay.

    A log without labels is not an error (every scan is then unlabelled), but is said on stderr,
    with the likely cause: labels are keyed by the log's SHA-256, so an edited or cut copy of a
    labelled log has none.
    """
    labels = labels_of(labels_file, log_sha256)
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


def replay_for(
    ctx: click.Context, opened: Log, model: BottomModel, half_angle: float | None, options: CriterionOptions
) -> pd.DataFrame:
    """Replay the criterion over a log with the command's half-angle and progress setting."""
    from sonarlab.replay import replay  # noqa: PLC0415

    return replay(
        opened,
        model,
        half_angle_rad=radians_or_none(half_angle),
        options=options,
        progress=not ctx.obj["quiet"],
    )


def find_scan(opened: Log, index: int, half_angle: float | None) -> Scan:
    """The scan of a log with this index, or a one-line error naming the valid indices."""
    from sonarlab.scans import assemble_scans  # noqa: PLC0415

    if index < 0:
        raise click.ClickException(f"--scan {index}: a scan index is >= 0 (see `sonarlab scans`)")
    last = -1
    for found in assemble_scans(opened.pings(), radians_or_none(half_angle)):
        last = found.index
        if found.index == index:
            return found
        if found.index > index:
            break
    raise click.ClickException(
        f"{opened.path}: no scan {index}; the log's scans are 0..{last} (see `sonarlab scans`)"
    )


def options_with(model: BottomModel, divergence: str | None) -> CriterionOptions:
    """The model's criterion options, with another divergence if one is given."""
    from dataclasses import replace  # noqa: PLC0415

    return model.options if divergence is None else replace(model.options, divergence=divergence)  # type: ignore[arg-type]


DIVERGENCE_CHOICE = click.Choice(DIVERGENCES)


def percent(value: float) -> str:
    """A fraction as a percentage with one decimal, ``-`` when not finite."""
    return "-" if not math.isfinite(value) else f"{100 * value:.1f}%"


def with_percentages(table: pd.DataFrame) -> pd.DataFrame:
    """``agreement`` as a percentage and an ``interval`` column from ``ci_low``, ``ci_high``."""
    return table.assign(
        agreement=[percent(v) for v in table["agreement"]],
        interval=[
            "-" if not math.isfinite(lo) else f"[{percent(lo)}, {percent(hi)}]"
            for lo, hi in zip(table["ci_low"], table["ci_high"], strict=True)
        ],
    )


def angle_table(by_angle: pd.DataFrame) -> str:
    """The agreement by |pipe angle| bin as text."""
    shown = with_percentages(by_angle)[["bin", "n_evaluated", "n_correct", "agreement", "interval"]]
    return str(shown.to_string(index=False))

"""``sonarlab tune``: a cross-validated leaderboard of criterion configurations on your own logs."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import click

from sonarlab.cli.common import check_figure_path, percent, save_figure
from sonarlab.cli.options import dead_band_option, label_set_option, labels_option, log_options, open_from
from sonarlab.criterion import DIVERGENCES
from sonarlab.features import FEATURE_NAMES
from sonarlab.quantize import QUANTIZER_KINDS
from sonarlab.tune.space import DEFAULT_FEATURE_ORDER, DEFAULT_SYMBOL_CHOICES

if TYPE_CHECKING:
    from sonarlab.tune import SearchSpace, TuneResult

T = TypeVar("T")


def _choices(text: str, option: str, allowed: Sequence[T]) -> tuple[T, ...]:
    """A comma-separated list of allowed names, or a one-line error naming the option."""
    names = [p.strip() for p in text.split(",") if p.strip()]
    by_name = {str(a): a for a in allowed}
    bad = [n for n in names if n not in by_name]
    if bad or not names:
        what = f"{', '.join(map(repr, bad))} not known" if bad else "nothing given"
        raise click.BadParameter(f"{what}; choose from {', '.join(by_name)}", param_hint=option)
    return tuple(by_name[n] for n in names)


def _symbols(text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(p) for p in text.split(",") if p.strip())
    except ValueError:
        values = ()
    if not values or any(v < 2 for v in values):
        raise click.BadParameter(f"{text!r}: give integers >= 2, e.g. 4,8,16,32", param_hint="--symbols")
    return values


def _half_angles(text: str) -> tuple[float | None, ...] | None:
    if text.strip() == "auto":
        return None
    out: list[float | None] = []
    for part in (p.strip() for p in text.split(",") if p.strip()):
        if part == "full":
            out.append(None)
            continue
        try:
            value = float(part)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and 0 < value <= 180):
            raise click.BadParameter(
                f"{part!r}: give degrees in (0, 180], 'full' (no crop) or 'auto'", param_hint="--half-angles"
            )
        out.append(value)
    if not out:
        raise click.BadParameter("nothing given; e.g. full,30,20 or auto", param_hint="--half-angles")
    return tuple(out)


def _space(
    features: str,
    min_features: int,
    max_features: int,
    quantizers: str,
    symbols: str,
    divergences: str,
    half_angles: str,
) -> SearchSpace:
    from sonarlab.tune import SearchSpace  # noqa: PLC0415

    return SearchSpace(
        features=_choices(features, "--features", FEATURE_NAMES),
        min_features=min_features,
        max_features=max_features,
        quantizers=_choices(quantizers, "--quantizers", QUANTIZER_KINDS),
        symbols=_symbols(symbols),
        divergences=_choices(divergences, "--divergences", DIVERGENCES),
        half_angles_deg=_half_angles(half_angles),
    )


def board_text(result: TuneResult, top: int) -> str:
    """The board's leading rows as a terminal table."""
    shown = result.board.head(top)
    rows = [("rank", "configuration", "correct", "agreement [Wilson 95%]", "folds min-max", "no eps")]
    for r in shown.to_dict(orient="records"):
        rows.append(
            (
                str(r["rank"]),
                str(r["configuration"]) + (" (default)" if r["default"] else ""),
                f"{r['n_correct']}/{r['n_scored']}",
                f"{percent(r['agreement'])} [{percent(r['ci_low'])}, {percent(r['ci_high'])}]",
                f"{percent(r['fold_min'])}-{percent(r['fold_max'])}",
                str(r["n_no_eps"]),
            )
        )
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip() for row in rows)


@click.command("tune")
@click.argument("logs", nargs=-1, required=True, type=click.Path(path_type=Path))
@labels_option(True)
@label_set_option
@click.option(
    "--bottom",
    "bottom_log",
    type=click.Path(path_type=Path),
    required=True,
    help="A log of seabed without the pipe: every configuration's p1 is fitted on it, and only on it.",
)
@click.option(
    "--scans",
    "scan_range",
    metavar="START:STOP",
    help="Fit p1 on these scans of the bottom log only (indices as `sonarlab scans` lists them).",
)
@click.option("--bottom-start-ns", type=int, help="Fit p1 on the bottom log's pings at or after this time.")
@click.option("--bottom-stop-ns", type=int, help="Fit p1 on the bottom log's pings before this time.")
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="The chosen model: a bottom model file (JSON) whose provenance holds the search.",
)
@click.option(
    "--leaderboard",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Write the board: .csv (a row per configuration, every fold) or .json (the whole record).",
)
@click.option(
    "--figure",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Draw the leading configurations' agreement with intervals: .png, .svg or .pdf.",
)
@click.option(
    "--features",
    default=",".join(DEFAULT_FEATURE_ORDER),
    show_default=True,
    help="Features the sets are drawn from.",
)
@click.option(
    "--min-features", type=click.IntRange(1, 7), default=1, show_default=True, help="Fewest per set."
)
@click.option("--max-features", type=click.IntRange(1, 7), default=3, show_default=True, help="Most per set.")
@click.option("--quantizers", default=",".join(QUANTIZER_KINDS), show_default=True, help="Quantizer kinds.")
@click.option(
    "--symbols", default=",".join(map(str, DEFAULT_SYMBOL_CHOICES)), show_default=True, help="Values of L."
)
@click.option("--divergences", default=",".join(DIVERGENCES), show_default=True, help="Divergences.")
@click.option(
    "--half-angles",
    default="auto",
    show_default=True,
    help="Half-angles in degrees ('full': no crop), e.g. full,30,20; auto: the whole sector, "
    "3/4 and 1/2 of it.",
)
@click.option(
    "--budget",
    type=click.IntRange(min=1),
    default=200,
    show_default=True,
    help="Most configurations scored; a larger space is sampled at random (seeded).",
)
@click.option(
    "--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Seed of the draw and fits."
)
@click.option(
    "--folds",
    "n_folds",
    type=click.IntRange(min=2),
    default=5,
    show_default=True,
    help="Blocks of time when fewer than 3 logs are labelled (from 3 on, one fold per log).",
)
@dead_band_option
@click.option(
    "--committee",
    "committee_size",
    type=click.IntRange(1, 10),
    default=5,
    show_default=True,
    help="Leading configurations kept with their models, for `sonarlab label queue`.",
)
@click.option(
    "--top", type=click.IntRange(min=1), default=15, show_default=True, help="Rows of the board shown."
)
@log_options
@click.pass_context
def tune_cmd(
    ctx: click.Context,
    /,
    logs: tuple[Path, ...],
    labels_file: Path,
    label_set: str | None,
    bottom_log: Path,
    scan_range: str | None,
    bottom_start_ns: int | None,
    bottom_stop_ns: int | None,
    output: Path,
    leaderboard: Path | None,
    figure: Path | None,
    features: str,
    min_features: int,
    max_features: int,
    quantizers: str,
    symbols: str,
    divergences: str,
    half_angles: str,
    budget: int,
    seed: int,
    n_folds: int,
    dead_band: float,
    committee_size: int,
    top: int,
    **options: Any,
) -> None:
    """Tune the criterion to your sonar: a cross-validated board of configurations on labelled LOGS.

    Each configuration (a set of 1-3 echo-shape features, a quantizer, L, a divergence, a
    half-angle) has its p1 fitted on the bottom log only and is scored by the sign agreement of
    eps with the labels. Folds are the logs (leave one out) from three labelled logs on, else
    contiguous blocks of time. The board's best is optimistic (the maximum of many tries); the
    nested cross-validation estimate (selection inside each fold) is the one to quote. The chosen
    model is written with -o, a normal bottom model for `replay`, `evaluate` and `report`.

    \b
    Example:
      sonarlab tune dives/*.mcap --labels labels.db --label-set first-pass \\
          --bottom bottom-pass.mcap --scans 0:30 -o tuned.json --leaderboard board.csv
      sonarlab tune dive.mcap --labels labels.db --bottom bottom-pass.mcap -o tuned.json \\
          --features decay,ewidth,kurtosis --quantizers vq --half-angles full,30 --figure board.png
    """
    from sonarlab.labels import LabelStore  # noqa: PLC0415
    from sonarlab.replay import parse_scan_range  # noqa: PLC0415
    from sonarlab.tune import candidates, select  # noqa: PLC0415

    if figure is not None:
        check_figure_path(figure)
    if leaderboard is not None and leaderboard.suffix.lower() not in (".csv", ".json"):
        raise click.ClickException(f"{leaderboard}: write the leaderboard as .csv or .json")
    if min_features > max_features:
        raise click.BadParameter(
            f"{min_features} is more than --max-features {max_features}", param_hint="--min-features"
        )
    space = _space(features, min_features, max_features, quantizers, symbols, divergences, half_angles)
    opened = [open_from(ctx, p, **options) for p in logs]
    with LabelStore(labels_file, read_only=True) as store:
        labels = store.labels(None, label_set)
        if label_set is not None and labels.empty:
            sets = store.label_sets()
            raise click.ClickException(
                f"{labels_file}: no labels in label set {label_set!r}"
                + (f"; its label sets are {', '.join(sets)}" if sets else "; the store holds no labels")
            )
    mine = {log.sha256() for log in opened}
    unlabelled = [
        str(p) for p, log in zip(logs, opened, strict=True) if log.sha256() not in set(labels["log_sha256"])
    ]
    if unlabelled:
        click.echo(f"warning: no labels in {labels_file} for {', '.join(unlabelled)}", err=True)
    cands = candidates(
        opened,
        open_from(ctx, bottom_log, **options),
        bottom_scans=None if scan_range is None else parse_scan_range(scan_range),
        bottom_start_ns=bottom_start_ns,
        bottom_stop_ns=bottom_stop_ns,
        space=space,
        budget=budget,
        seed=seed,
        progress=not ctx.obj["quiet"],
    )
    result = select(
        cands,
        labels[labels["log_sha256"].isin(mine)],
        label_set=label_set,
        n_folds=n_folds,
        dead_band_rad=math.radians(dead_band),
        committee_size=committee_size,
    )
    n_space = cands.space_size
    click.echo(
        f"{len(result.board)} of {n_space} configurations scored on {result.nested.n_scored} labelled scans "
        f"of {sum(1 for s in result.settings['logs'] if s['n_scored'])} logs; folds by {result.fold_kind}: "
        + ", ".join(f"{r['name']} ({r['n_scored']})" for r in result.folds.to_dict(orient="records"))
    )
    click.echo("")
    click.echo(board_text(result, top))
    click.echo("")
    click.echo(result.headline())
    chosen = result.chosen
    use = (
        ""
        if chosen.half_angle_deg is None
        else f" (assemble its scans with --half-angle {chosen.half_angle_deg:g})"
    )
    click.echo(f"chosen: {chosen.name}{use}")
    result.save(output)
    click.echo(f"wrote {output}")
    if leaderboard is not None:
        result.write_board(leaderboard)
        click.echo(f"wrote {leaderboard}")
    if figure is not None:
        from sonarlab.plot import board  # noqa: PLC0415

        save_figure(board(result, top=max(top, 10)), figure)

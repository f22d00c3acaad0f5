"""The ``sonarlab label`` commands: annotate, import, export, list, history, stats and verify.

Each opens the label store (``--store``, default ``./labels.db``), calls one function of
:mod:`sonarlab.labels` and prints.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import click

from sonarlab.cli.options import (
    HALF_ANGLE_DEG,
    bottom_option,
    log_options,
    open_from,
    radians_or_none,
    table_format_option,
)

if TYPE_CHECKING:
    import pandas as pd

    from sonarlab.labels import LabelStore

__all__: list[str] = []

F = TypeVar("F", bound=Callable[..., Any])

DEFAULT_STORE = Path("labels.db")
_SHA256 = re.compile(r"[0-9a-fA-F]{64}")
_NON_INTERACTIVE = {"agg", "cairo", "pdf", "pgf", "ps", "svg", "template"}


def _store_option(*, creates: bool) -> Callable[[F], F]:
    return click.option(
        "--store",
        "store_path",
        type=click.Path(dir_okay=False, path_type=Path),
        default=DEFAULT_STORE,
        show_default=True,
        help="The label store (an SQLite file"
        + ("; created when missing)." if creates else ", which must exist)."),
    )


def _label_set_option(default: str | None) -> Callable[[F], F]:
    return click.option(
        "--label-set",
        default=default,
        show_default=default is not None,
        help="The label set (a campaign or an annotator's pass)."
        + ("" if default else " Default: every label set."),
    )


def _store(path: Path, *, create: bool = False) -> LabelStore:
    """Open the store; commands that only read it refuse a missing file rather than create it."""
    from sonarlab.labels import LabelStore  # noqa: PLC0415

    if not create and not path.exists():
        raise click.ClickException(
            f"{path}: no label store here; give --store PATH, or create one with "
            "`sonarlab label import` or `sonarlab label annotate`"
        )
    # Reading commands open the store read-only: they work on a read-only share, and never
    # migrate a colleague's store behind their back.
    return LabelStore(path, read_only=not create)


def _check_label_set(store: LabelStore, store_path: Path, sha: str, label_set: str | None) -> None:
    """Refuse a --label-set the log has no revision in (a typo must not look like "no labels")."""
    if label_set is None:
        return
    sets = store.label_sets(sha)
    if label_set not in sets:
        raise click.ClickException(
            f"{store_path}: log {sha[:12]} has no label set {label_set!r}; "
            + (f"its label sets are {', '.join(sets)}" if sets else "it has no labels in this store")
        )


def _log_sha(ctx: click.Context, log: str, options: dict[str, Any]) -> str:
    """The SHA-256 of LOG: a log file or folder, or a SHA-256 the store already knows."""
    if not Path(log).exists() and _SHA256.fullmatch(log):
        return log.lower()
    return open_from(ctx, Path(log), **options).sha256()


def _table(frame: pd.DataFrame) -> str:
    shown = frame.astype(object).where(frame.notna(), "-")
    return shown.to_string(index=False)


def _shown_labels(frame: pd.DataFrame) -> pd.DataFrame:
    import numpy as np  # noqa: PLC0415

    from sonarlab.cli.options import iso_time  # noqa: PLC0415

    out = frame.copy()
    columns = list(out.columns)
    out.insert(columns.index("t_ns") + 1, "time", [iso_time(int(t)) for t in frame["t_ns"]])
    out.insert(
        list(out.columns).index("pipe_angle_rad") + 1,
        "pipe_angle_deg",
        np.round(np.degrees(frame["pipe_angle_rad"].to_numpy()), 2),
    )
    drop = [c for c in ("log_sha256", "t_start_ns", "t_end_ns", "pipe_angle_rad", "created_at") if c in out]
    return out.drop(columns=drop)


@click.group()
def label() -> None:
    """Mark where the pipe is in each scan, and keep those labels in a store.

    Labels live in an SQLite file (--store, default ./labels.db) as revisions that are never
    rewritten: a correction supersedes a label, a retraction withdraws it, and the history of
    every scan stays. A label refers to a scan by the log's SHA-256 and a time inside the scan.

    \b
    Examples:
      sonarlab label annotate dive.mcap --store labels.db --label-set first-pass
      sonarlab label import marks.csv --log dive.mcap
      sonarlab label list dive.mcap
      sonarlab label stats --compare first-pass second-pass
      sonarlab label export -o labels.json
      sonarlab label verify --store labels.db
    """


@label.command("annotate")
@click.argument("log", type=click.Path(path_type=Path))
@_store_option(creates=True)
@_label_set_option("default")
@click.option("--annotator", help="Your name in the labels (default: $USER).")
@click.option(
    "--half-angle", type=HALF_ANGLE_DEG, metavar="DEG", help="Half-width of the scanned sector in degrees."
)
@click.option(
    "--order",
    type=click.Choice(["time", "queue", "random"]),
    help="Order of the scans: time, queue (the --queue file's rank order) or random (seeded by "
    "--seed). Default: queue when --queue is given, else time.",
)
@click.option(
    "--queue",
    "queue_file",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    help="A queue CSV (log_sha256, t_ns rows in rank order), as `sonarlab label queue` writes.",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of --order random.")
@bottom_option(required=False)
@click.option(
    "--session-scale",
    is_flag=True,
    help="Start with one colour scale for the whole session (the median of the scans' own) "
    "instead of each scan's; the c key switches.",
)
@click.option(
    "--start-scan",
    type=int,
    help="Index of the first scan shown (default: the first scan of the order without a label).",
)
@log_options
@click.pass_context
def annotate_cmd(
    ctx: click.Context,
    /,
    log: Path,
    store_path: Path,
    label_set: str,
    annotator: str | None,
    half_angle: float | None,
    order: str | None,
    queue_file: Path | None,
    seed: int,
    model_file: Path | None,
    session_scale: bool,
    start_scan: int | None,
    **options: Any,
) -> None:
    """Open a window to mark the pipe centre in each scan of LOG.

    The scan is drawn twice, zoomed on the band that holds its echoes: as a fan (across-track
    against depth, as the sonar saw it) and rectified (head angle against range), with the
    echo profile of the ping under the cursor below. A click marks the pipe centre, snapped to
    the echo under it (hold Shift to place it exactly); the previous scan's mark is drawn
    dotted. Keys: n/p next/previous, a absent, u unusable, z undo, s skip, f full fan / echo
    band, c scan / session colour scale, q quit. Every mark is saved at once, and the session
    resumes at the first scan of the order without a label. With --bottom, eps and its side
    are shown once a scan is marked, never before.

    \b
    Examples:
      sonarlab label annotate dive.mcap --store labels.db --label-set first-pass
      sonarlab label annotate dive.mcap --queue queue.csv --bottom bottom.json
      sonarlab label annotate dive.mcap --order random --seed 7 --half-angle 40
    """
    import matplotlib as mpl  # noqa: PLC0415

    backend = str(mpl.get_backend()).lower()
    if backend in _NON_INTERACTIVE:
        raise click.ClickException(
            f"matplotlib's backend {backend!r} cannot open a window; "
            "run where a display is available, with e.g. MPLBACKEND=QtAgg or MPLBACKEND=TkAgg"
        )
    from sonarlab.labels.window import annotate  # noqa: PLC0415

    chosen = order or ("queue" if queue_file is not None else "time")
    if chosen == "queue" and queue_file is None:
        raise click.UsageError("--order queue needs --queue FILE (from `sonarlab label queue`)")
    opened = open_from(ctx, log, **options)
    with _store(store_path, create=True) as store:
        try:
            window = annotate(
                opened,
                store,
                label_set=label_set,
                annotator=annotator,
                half_angle_rad=radians_or_none(half_angle),
                order=chosen,  # type: ignore[arg-type]
                queue=queue_file,
                seed=seed,
                bottom=model_file,
                session_scale=session_scale,
            )
        except ValueError as err:
            raise click.ClickException(f"{log}: {err}") from err
        ann = window.annotator
        if start_scan is not None:
            wanted = [i for i, k in enumerate(ann.order) if ann.scans.summaries[k].index == start_scan]
            if not wanted:
                window.close()
                raise click.ClickException(f"{log}: no scan {start_scan} in this order; see `sonarlab scans`")
            ann.position = wanted[0]
            window.redraw()
        window.show()
        progress = ann.progress()
    click.echo(
        f"{progress.done} of {len(ann.order)} scans of {log} are labelled in label set {label_set!r} "
        f"({store_path}); {progress.marks} marks this session"
    )


@label.command("import")
@click.argument("file", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option(
    "--log",
    "log_path",
    type=click.Path(path_type=Path),
    help="The log the labels refer to (rows are matched to its scans); not needed for a history export.",
)
@_store_option(creates=True)
@_label_set_option(None)
@click.option("--annotator", help="Annotator of rows without an annotator cell (default: $USER).")
@click.option(
    "--skip-bad", is_flag=True, help="Import the good rows and list the bad ones (default: all or nothing)."
)
@click.option(
    "--half-angle", type=HALF_ANGLE_DEG, metavar="DEG", help="Half-width of the scanned sector in degrees."
)
@log_options
@click.pass_context
def import_cmd(
    ctx: click.Context,
    /,
    file: Path,
    log_path: Path | None,
    store_path: Path,
    label_set: str | None,
    annotator: str | None,
    skip_bad: bool,
    half_angle: float | None,
    **options: Any,
) -> None:
    """Import labels from a CSV file (one row per scan), or a CSV or JSON export of a store.

    A labels CSV has t_ns or scan_index, and one of pipe_angle_deg, pipe_angle_rad, side or
    kind (see the README). A bad row (a time in no scan, an angle outside the sector, an unknown
    log, a duplicate, a malformed number) is reported as FILE:LINE: reason, and nothing is
    imported unless --skip-bad.

    \b
    Example:
      sonarlab label import marks.csv --log dive.mcap --label-set diver-notes
    """
    from sonarlab.labels.transfer import import_csv, import_json  # noqa: PLC0415

    opened = None if log_path is None else open_from(ctx, log_path, **options)
    with _store(store_path, create=True) as store:
        if file.suffix.lower() == ".json":
            report = import_json(store, file, skip_bad=skip_bad)
        else:
            report = import_csv(
                store,
                file,
                log=opened,
                label_set=label_set,
                skip_bad=skip_bad,
                annotator=annotator,
                half_angle_rad=None if half_angle is None else math.radians(half_angle),
            )
    for bad in report.bad:
        click.echo(f"skipped {bad}", err=True)
    click.echo(
        f"imported {report.imported} of {report.n_rows} rows from {file} into {store_path}"
        + (f" ({report.unchanged} already there)" if report.unchanged else "")
        + (f", {len(report.bad)} bad rows skipped" if report.bad else "")
    )


@label.command("export")
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="Output file: .csv or .json (every revision, readable back with `sonarlab label import`).",
)
@_store_option(creates=False)
def export_cmd(output: Path, store_path: Path) -> None:
    """Export the whole store, every revision with its links, to CSV or JSON.

    \b
    Example:
      sonarlab label export -o labels.json --store labels.db
    """
    suffix = output.suffix.lower()
    if suffix not in (".csv", ".json"):
        raise click.ClickException(f"{output}: export to a .csv or a .json file")
    with _store(store_path) as store:
        n = store.export_json(output) if suffix == ".json" else store.export_csv(output)
    click.echo(f"wrote {n} revisions to {output}")


@label.command("verify")
@_store_option(creates=False)
def verify_cmd(store_path: Path) -> None:
    """Check that no revision of the store was rewritten or removed after it was written.

    Each revision is stored with a hash of its content and of the revision it supersedes; this
    recomputes every hash along every chain and checks that no revision is missing. It prints the
    store's head hash (which `sonarlab evaluate --json` and `sonarlab report` record) and exits
    with status 1, naming the first revision that does not match, when one does not.

    \b
    Example:
      sonarlab label verify --store labels.db
    """
    with _store(store_path) as store:
        found = store.verify()
    if found.ok:
        click.echo(
            f"{store_path}: {found.n_revisions} revisions in {found.n_chains} chains match their hashes; "
            f"head {found.head_sha256}"
        )
        return
    more = len(found.problems) - 1
    also = f" ({more} more revision{'s' if more > 1 else ''} do not match either)" if more else ""
    raise click.ClickException(
        f"{store_path}: {found.problems[0]}{also}; the history was edited outside sonarlab: restore the "
        "store from a backup or an export (`sonarlab label export`)"
    )


@label.command("list")
@click.argument("log")
@_store_option(creates=False)
@_label_set_option(None)
@table_format_option
@log_options
@click.pass_context
def list_cmd(
    ctx: click.Context, /, log: str, store_path: Path, label_set: str | None, fmt: str, **options: Any
) -> None:
    """List the current labels of LOG (a log file, or its SHA-256), one row per scan.

    \b
    Example:
      sonarlab label list dive.mcap --label-set first-pass
    """
    sha = _log_sha(ctx, log, options)
    with _store(store_path) as store:
        frame = store.labels(sha, label_set)
        _check_label_set(store, store_path, sha, label_set)
    if fmt == "csv":
        click.echo(frame.to_csv(index=False), nl=False)
    elif fmt == "json":
        click.echo(frame.to_json(orient="records", indent=2))
    elif frame.empty:
        click.echo(f"no labels for log {sha[:12]} in {store_path}")
    else:
        click.echo(_table(_shown_labels(frame)))
        click.echo(f"{len(frame)} labels of log {sha[:12]}")


@label.command("history")
@click.argument("log")
@click.option("--t-ns", "t_ns", type=int, required=True, help="A time inside the scan (ns since the epoch).")
@_store_option(creates=False)
@_label_set_option(None)
@log_options
@click.pass_context
def history_cmd(
    ctx: click.Context, /, log: str, t_ns: int, store_path: Path, label_set: str | None, **options: Any
) -> None:
    """Show every revision of the labels of one scan of LOG, oldest first.

    \b
    Example:
      sonarlab label history dive.mcap --t-ns 1780308004000000000
    """
    sha = _log_sha(ctx, log, options)
    with _store(store_path) as store:
        frame = store.history(sha, t_ns, label_set)
        _check_label_set(store, store_path, sha, label_set)
    if frame.empty:
        click.echo(f"no labels at t_ns {t_ns} for log {sha[:12]}")
        return
    shown = _shown_labels(frame)
    shown.insert(list(shown.columns).index("kind"), "created_at", frame["created_at"])
    shown["retracted"] = ["retracted" if r else "" for r in frame["retracted"]]
    click.echo(_table(shown.drop(columns=["tool", "tool_version"])))


@label.command("stats")
@_store_option(creates=False)
@click.option(
    "--compare",
    nargs=2,
    metavar="SET_A SET_B",
    help="Two label sets to compare: sign agreement and RMS angle difference on the scans both label.",
)
@click.option("--log", "log", help="Only this log (a log file, or its SHA-256).")
@log_options
@click.pass_context
def stats_cmd(
    ctx: click.Context,
    /,
    store_path: Path,
    compare: tuple[str, str] | None,
    log: str | None,
    **options: Any,
) -> None:
    """Count the current labels per log, label set and annotator; compare two label sets.

    \b
    Example:
      sonarlab label stats --store labels.db --compare alice bob
    """
    from sonarlab.labels.stats import agreement, counts  # noqa: PLC0415

    sha = None if log is None else _log_sha(ctx, log, options)
    with _store(store_path) as store:
        labels = store.labels(sha)
        logs = store.logs()
    if labels.empty:
        click.echo(f"no labels in {store_path}")
    else:
        names = {
            str(s): (Path(p).name if isinstance(p, str) else "?")
            for s, p in zip(logs["sha256"], logs["first_path"], strict=True)
        }
        table = counts(labels)
        table.insert(0, "log", [f"{names.get(s, '?')} ({s[:8]})" for s in table["log_sha256"]])
        click.echo(_table(table.drop(columns=["log_sha256"])))
        click.echo(f"{len(labels)} labels of {labels['log_sha256'].nunique()} logs")
    if compare:
        a, b = compare
        sets = sorted(set(labels["label_set"]))
        for name in (a, b):
            if name not in sets:
                raise click.ClickException(
                    f"{store_path}: no current labels in label set {name!r}; "
                    + (f"compare two of {', '.join(sets)}" if sets else "the store has no current labels")
                )
        result = agreement(labels, a, b)
        click.echo(f"\n{a} vs {b}: {result.n_pairs} scans labelled in both")
        if result.n_signed:
            click.echo(
                f"  sign agreement    {result.sign_agreement:.1%} ({result.n_same_sign} of {result.n_signed})"
            )
        else:
            click.echo("  sign agreement    - (no scan with a side in both)")
        if result.n_angles:
            click.echo(
                f"  RMS angle diff    {math.degrees(result.rms_angle_diff_rad):.2f} deg "
                f"({result.n_angles} scans)"
            )
        else:
            click.echo("  RMS angle diff    - (no scan with an angle in both)")
        click.echo(f"  kinds differ      {result.n_kind_mismatch}")


@label.command("queue")
@click.argument("logs", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option(
    "--bottom",
    "model_file",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    help="Reference bottom model: its bootstrap interval of eps ranks the scans (default: --tuned's).",
)
@click.option(
    "--tuned",
    "tuned_file",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    help="Model from `sonarlab tune`: its committee of leading configurations votes on each scan.",
)
@click.option(
    "--purpose",
    type=click.Choice(["tuning", "evaluation"]),
    default="tuning",
    show_default=True,
    help="tuning: where the committee disagrees first; evaluation: a seeded random order "
    "stratified over time, for an unbiased agreement.",
)
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="The queue (CSV), one row per scan in rank order.",
)
@click.option(
    "--store",
    "store_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=DEFAULT_STORE,
    show_default=True,
    help="Label store whose labelled scans a tuning queue leaves out (an evaluation queue marks them); "
    "none is used when the file does not exist.",
)
@_label_set_option(None)
@click.option(
    "--half-angle",
    type=click.FloatRange(0.0, 180.0, min_open=True),
    metavar="DEG",
    help="Half-width of the scanned sector in degrees (default: the tuned configuration's).",
)
@click.option(
    "--bootstrap",
    type=click.IntRange(min=1),
    default=200,
    show_default=True,
    help="Bootstrap replicates of the reference model's eps (tuning).",
)
@click.option(
    "--committee",
    "committee_size",
    type=click.IntRange(min=1),
    help="Use only the first N members of --tuned's committee (default: all).",
)
@click.option(
    "--strata", type=click.IntRange(min=1), default=10, show_default=True, help="Runs of time (evaluation)."
)
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Seed of the order.")
@log_options
@click.pass_context
def queue_cmd(
    ctx: click.Context,
    /,
    logs: tuple[Path, ...],
    model_file: Path | None,
    tuned_file: Path | None,
    purpose: str,
    output: Path,
    store_path: Path,
    label_set: str | None,
    half_angle: float | None,
    bootstrap: int,
    committee_size: int | None,
    strata: int,
    seed: int,
    **options: Any,
) -> None:
    """Rank the scans of LOGS for labelling: for tuning, or for evaluation.

    For tuning, the scans where the leading configurations of a `sonarlab tune` board disagree
    on the sign of eps come first (query by committee), then those whose bootstrap interval of
    eps straddles 0; labelled scans are left out. For evaluation, every scan in a seeded uniform
    random order stratified over time: the agreement on a prefix of it estimates the log's,
    where one on hand-picked hard scans would not (`sonarlab evaluate --queue` records which).
    `sonarlab label annotate --order queue` presents the scans in this order.

    \b
    Example:
      sonarlab label queue dive.mcap --bottom tuned.json --tuned tuned.json -o queue.csv
      sonarlab label queue dive.mcap --purpose evaluation --seed 1 -o eval-queue.csv
    """
    from sonarlab.criterion import BottomModel  # noqa: PLC0415
    from sonarlab.labels.queue import evaluation_queue, tuning_queue, write_queue  # noqa: PLC0415
    from sonarlab.tune import TuneResult  # noqa: PLC0415

    if output.suffix.lower() != ".csv":
        raise click.ClickException(f"{output}: write the queue as a .csv file")
    opened = [open_from(ctx, p, **options) for p in logs]
    labels = None
    if store_path.exists():
        with _store(store_path) as store:
            labels = store.labels(None, label_set)
    tuned = None if tuned_file is None else TuneResult.load(tuned_file)
    if half_angle is None and tuned is not None and tuned.chosen.half_angle_deg is not None:
        half_angle = tuned.chosen.half_angle_deg
    rad = None if half_angle is None else math.radians(half_angle)
    what = f"{sum(1 for _ in opened)} log{'s' if len(opened) > 1 else ''}"
    if purpose == "evaluation":
        queue = evaluation_queue(opened, half_angle_rad=rad, labels=labels, strata=strata, seed=seed)
        write_queue(queue, output)
        n_done = int(queue["labelled"].sum())
        click.echo(
            f"wrote {output}: {len(queue)} scans of {what} in a random order stratified over "
            f"{min(strata, max(len(queue), 1))} runs of time (seed {seed})"
            + (f"; {n_done} already labelled" if n_done else "")
        )
        click.echo(f"label from the top, then: sonarlab evaluate LOG ... --queue {output}")
        return
    if model_file is None and tuned_file is None:
        raise click.ClickException(
            "a tuning queue needs a model: give --tuned TUNED.json (from `sonarlab tune`) "
            "and/or --bottom MODEL"
        )
    model = BottomModel.load(model_file) if model_file is not None else (tuned.model if tuned else None)
    assert model is not None
    committee = () if tuned is None else tuned.committee[:committee_size]
    queue = tuning_queue(
        opened,
        model,
        committee=committee,
        half_angle_rad=rad,
        labels=labels,
        bootstrap=bootstrap,
        seed=seed,
        progress=not ctx.obj["quiet"],
    )
    write_queue(queue, output)
    split = int((queue["disagreement"] > 0).sum())
    straddle = int(((queue["disagreement"] == 0) & (queue["ambiguity"] > 0.5)).sum())
    voters = (
        f"the committee of {len(committee)} from {tuned_file} disagrees on {split}, " if committee else ""
    )
    click.echo(
        f"wrote {output}: {len(queue)} unlabelled scans of {what} for tuning; {voters}"
        f"the bootstrap interval of eps straddles 0 on {straddle} {'more' if committee else ''}".rstrip()
    )
    if not committee:
        click.echo("no --tuned committee: the scans are ranked by the bootstrap interval alone", err=True)

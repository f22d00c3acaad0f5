"""The per-log work of the batch report and the pages around it (see :mod:`sonarlab.report`)."""

from __future__ import annotations

import functools
import hashlib
import io
import json
import math
import os
import re
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sonarlab._version import __version__
from sonarlab.errors import ConfigError
from sonarlab.io.base import file_sha256

if TYPE_CHECKING:
    import pandas as pd
    from jinja2 import Environment
    from matplotlib.figure import Figure

    from sonarlab.evaluate import Evaluation
    from sonarlab.types import FieldMapping, Mounting

__all__ = ["LogPage", "LogTask", "analyse_log", "build"]

FIGURE_DPI = 110
NONE = "\N{EN DASH}"
"""Shown where a number does not exist (no evaluable scan, no eps)."""


@dataclass(frozen=True, slots=True)
class LogTask:
    """Everything one log's analysis needs; plain data, so it travels to worker processes.

    Attributes:
        path: The log (a file, or a ROS2 bag folder).
        slug: Name of its page (``slug.html``) and figure folder (``slug/``).
        labels_path: The label store.
        bottom_path: The bottom model file.
        label_set: The label set; None: the only one the log has.
        half_angle_rad: Sector half-width for scan assembly (radians), None: from the data.
        dead_band_rad: Pipe angles within this of the axis are not evaluated (radians).
        max_miss_images: Draw at most this many misses as scan images.
        topic: Topic to read, for containers that hold several.
        mounting: Mounting to apply, None: the log's own.
        mapping: Field mapping for logs of one's own, None: the built-in ones.
    """

    path: str
    slug: str
    labels_path: str
    bottom_path: str
    label_set: str | None = None
    half_angle_rad: float | None = None
    dead_band_rad: float = 0.0
    max_miss_images: int = 12
    topic: str | None = None
    mounting: Mounting | None = None
    mapping: FieldMapping | None = None


@dataclass(frozen=True, slots=True)
class LogPage:
    """What one log's analysis gives back: its index row, its page and its figures.

    Attributes:
        path: The log as given.
        slug: Page name, as in the task.
        ok: False when the log could not be analysed (``error`` says why).
        error: The error, one line, when ``ok`` is False.
        summary: Numbers for the index row (see :func:`analyse_log`).
        html: The log's page.
        files: Figure files by name relative to the output folder, as bytes.
    """

    path: str
    slug: str
    ok: bool
    error: str | None = None
    summary: dict[str, Any] = field(default_factory=dict)
    html: str = ""
    files: dict[str, bytes] = field(default_factory=dict)


def _environment() -> Environment:
    import jinja2  # noqa: PLC0415 - jinja2 is loaded only for reports

    env = jinja2.Environment(
        loader=jinja2.PackageLoader("sonarlab.report", "templates"),
        autoescape=jinja2.select_autoescape(["html"]),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    env.filters["pct"] = _pct
    env.filters["num"] = _num
    env.filters["deg"] = lambda rad: _num(math.degrees(rad), 1) if _finite(rad) else NONE
    env.filters["iso"] = _iso
    env.tests["finite"] = _finite
    return env


def _finite(value: object) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value)


def _pct(value: object) -> str:
    return f"{100 * float(value):.1f}%" if _finite(value) else NONE  # type: ignore[arg-type]


def _num(value: object, digits: int = 3) -> str:
    if isinstance(value, bool) or not _finite(value):
        return NONE
    if isinstance(value, int):
        return f"{value:,}"
    return f"{float(value):.{digits}f}"  # type: ignore[arg-type]


def _iso(t_ns: object) -> str:
    if not isinstance(t_ns, int):
        return NONE
    stamp = datetime.fromtimestamp(t_ns // 1_000_000_000, tz=UTC)
    return f"{stamp:%Y-%m-%d %H:%M:%S}.{t_ns % 1_000_000_000 // 1_000_000:03d} UTC"


def _degrees(rad: float | None) -> float | None:
    """Radians to degrees, rounded so that 30 degrees shows as 30.0, not 29.999999999999996."""
    return None if rad is None else round(math.degrees(rad), 9)


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=FIGURE_DPI)
    return buf.getvalue()


def label_snapshot(labels: pd.DataFrame, label_set: str | None) -> dict[str, Any]:
    """What identifies the labels used: their set, count, annotators, revisions and a SHA-256.

    The hash covers the label rows (revision, time, kind, angle, side, set) in a canonical text
    form, so two reports used the same labels exactly when their hashes agree.
    """
    used = labels if label_set is None else labels[labels["label_set"] == label_set]
    columns = [c for c in ("revision", "t_ns", "kind", "pipe_angle_rad", "side", "label_set") if c in used]
    canonical = used[columns].sort_values(columns[:2]).to_csv(index=False, float_format="%.17g")
    annotators = sorted({str(a) for a in used["annotator"].dropna()}) if "annotator" in used else []
    created = [str(c) for c in used["created_at"].dropna()] if "created_at" in used else []
    return {
        "label_set": label_set,
        "n_labels": len(used),
        "annotators": annotators,
        "max_revision": int(used["revision"].max()) if "revision" in used and len(used) else None,
        "latest_created_at": max(created) if created else None,
        "sha256": hashlib.sha256(canonical.encode("utf-8")).hexdigest(),
    }


def _eps_stats(results: pd.DataFrame) -> dict[str, Any]:
    import numpy as np  # noqa: PLC0415

    eps = results["eps"].to_numpy(np.float64)
    finite = eps[np.isfinite(eps)]
    return {
        "n_eps": int(finite.size),
        "n_no_eps": int(eps.size - finite.size),
        "n_pos": int((finite > 0).sum()),
        "n_neg": int((finite < 0).sum()),
        "median_abs_eps": float(np.median(np.abs(finite))) if finite.size else math.nan,
        "eps_min": float(finite.min()) if finite.size else math.nan,
        "eps_max": float(finite.max()) if finite.size else math.nan,
    }


def _rows(frame: pd.DataFrame) -> list[dict[str, Any]]:
    out = []
    for row in frame.to_dict(orient="records"):
        clean: dict[str, Any] = {}
        for key, value in row.items():
            if hasattr(value, "item"):
                value = value.item()  # noqa: PLW2901 - numpy scalar to Python
            clean[str(key)] = None if value is None or value is _na() else value
        out.append(clean)
    return out


def _na() -> object:
    import pandas as pd  # noqa: PLC0415

    return pd.NA


def analyse_log(task: LogTask) -> LogPage:
    """Replay, evaluate and draw one log; never raises for a bad log.

    Args:
        task: The log and the campaign's settings.

    Returns:
        A :class:`LogPage`. Its ``summary`` holds ``log_sha256``, ``format``, ``n_pings``, the
        counts of the :class:`~sonarlab.evaluate.Evaluation` (``n_scans``, ``n_labelled``,
        ``n_evaluated``, ``n_correct``, ``agreement``, ``ci_low``, ``ci_high``, ``spearman``),
        eps statistics and ``n_problems``. When the log cannot be read or analysed, ``ok`` is
        False and ``error`` says why in one line.
    """
    try:
        with warnings.catch_warnings(record=True):
            warnings.simplefilter("always")
            return _analyse(task)
    # One damaged log must not stop a campaign: whatever it raises is reported on the index.
    except Exception as err:  # noqa: BLE001
        return LogPage(
            path=task.path, slug=task.slug, ok=False, error=f"{type(err).__name__}: {_one_line(err)}"
        )


def _one_line(err: BaseException) -> str:
    """The error's message on one line (for a row of the index), or its type when it has none."""
    return " ".join(str(err).split()) or type(err).__name__


def _analyse(task: LogTask) -> LogPage:
    # The figures are Figure objects saved to bytes: no backend is chosen, the caller's stays.
    from sonarlab.criterion import BottomModel  # noqa: PLC0415
    from sonarlab.evaluate import evaluate  # noqa: PLC0415
    from sonarlab.io import open_log  # noqa: PLC0415
    from sonarlab.labels import LabelStore  # noqa: PLC0415
    from sonarlab.plot import eps_angle, scan, series  # noqa: PLC0415
    from sonarlab.plot.evaluation import EPS_UNITS, eps_label_for  # noqa: PLC0415
    from sonarlab.replay import replay  # noqa: PLC0415
    from sonarlab.scans import assemble_scans  # noqa: PLC0415

    log = open_log(task.path, topic=task.topic, mounting=task.mounting, mapping=task.mapping)
    info = log.info()
    model = BottomModel.load(task.bottom_path)
    results = replay(log, model, half_angle_rad=task.half_angle_rad)
    with LabelStore(task.labels_path, read_only=True) as store:
        labels = store.labels(info.sha256)
        labels_head = store.head_sha256()
    ev = evaluate(results, labels, label_set=task.label_set, dead_band_rad=task.dead_band_rad)
    files: dict[str, bytes] = {}
    figures: list[dict[str, str]] = []

    def add(name: str, fig: Figure, caption: str) -> str:
        rel = f"{task.slug}/{name}"
        files[rel] = _png(fig)
        figures.append({"src": rel, "caption": caption})
        return rel

    eps_label = eps_label_for(model.options.divergence)
    add(
        "eps-angle.png",
        eps_angle(ev, eps_label=eps_label),
        "eps against the labelled pipe angle; wrong signs as + (paper Fig. 16)",
    )
    add("series.png", series(results, labels, eps_label=eps_label, label_set=ev.label_set,
                             dead_band_rad=task.dead_band_rad),
        "eps over time, with the labels below")  # fmt: skip
    eps_unit = EPS_UNITS.get(model.options.divergence)
    misses = _miss_images(
        task,
        ev,
        assemble_scans(log.pings(), task.half_angle_rad),
        functools.partial(scan, eps_unit=eps_unit),
        files,
    )
    summary = {
        "log_sha256": info.sha256,
        "format": info.format,
        "size_bytes": info.size_bytes,
        "n_pings": info.n_pings,
        "t_start_ns": info.t_start_ns,
        "t_end_ns": info.t_end_ns,
        "n_scans": ev.n_scans,
        "n_labelled": ev.n_labelled,
        **ev.stats(),
        "n_unmatched": len(ev.unmatched),
        "n_problems": len(info.problems),
        "problems": [f"{p.kind}: {p.message} ({p.count})" for p in info.problems],
        "label_set": ev.label_set,
        **_eps_stats(results),
    }
    provenance = {
        "sonarlab_version": __version__,
        "log": task.path,
        "log_sha256": info.sha256,
        "bottom_model": task.bottom_path,
        "bottom_model_sha256": file_sha256(task.bottom_path),
        "bottom_model_source_sha256": model.provenance.source_sha256,
        "labels": task.labels_path,
        "labels_head_sha256": labels_head,
        "labels_snapshot": label_snapshot(labels, ev.label_set),
        "configuration": {
            "half_angle_deg": _degrees(task.half_angle_rad),
            "dead_band_deg": _degrees(task.dead_band_rad),
            "criterion": json.dumps(model.options.to_dict()),
            "topic": task.topic,
            "mounting": None if task.mounting is None else task.mounting.describe(),
            "mapping": None if task.mapping is None else json.dumps(task.mapping.as_dict()),
        },
    }
    html = (
        _environment()
        .get_template("log.html")
        .render(
            slug=task.slug,
            name=Path(task.path).name,
            ev=ev,
            headline=ev.headline(),
            summary=summary,
            info=info,
            reasons=ev.reasons(),
            by_angle=_rows(ev.by_angle),
            figures=figures,
            misses=misses,
            n_misses=len(ev.misses),
            provenance=provenance,
            eps_unit=eps_unit or "unit of the divergence",
            generated=datetime.now(UTC).strftime("%Y-%m-%d %H:%M:%S UTC"),
        )
    )
    summary["provenance"] = provenance
    return LogPage(path=task.path, slug=task.slug, ok=True, summary=summary, html=html, files=files)


def _miss_images(
    task: LogTask,
    ev: Evaluation,
    scans: Iterable[Any],
    draw: Callable[..., Figure],
    files: dict[str, bytes],
) -> list[dict[str, Any]]:
    """Rows of the misses table, the first ``max_miss_images`` of them with a scan image."""
    rows = _rows(ev.misses)
    wanted = {int(r["scan_index"]): r for r in rows[: task.max_miss_images]}
    if wanted:
        last = max(wanted)
        for found in scans:
            if found.index > last:
                break
            row = wanted.get(found.index)
            if row is None:
                continue
            rel = f"{task.slug}/miss-scan-{found.index}.png"
            files[rel] = _png(draw(found, result=row, label=row))
            row["image"] = rel
    return rows


def _slugs(paths: Sequence[str]) -> list[str]:
    # "index" is the campaign page: a log named so must not overwrite it.
    seen: dict[str, int] = {"index": 1}
    out = []
    for p in paths:
        base = re.sub(r"[^A-Za-z0-9._-]+", "-", Path(p).name).strip("-.") or "log"
        n = seen.get(base, 0)
        seen[base] = n + 1
        out.append(base if n == 0 else f"{base}-{n + 1}")
    return out


def _run_local(tasks: Sequence[LogTask], jobs: int) -> Iterator[LogPage]:
    if jobs <= 1 or len(tasks) <= 1:
        yield from map(analyse_log, tasks)
        return
    import multiprocessing  # noqa: PLC0415
    from concurrent.futures import ProcessPoolExecutor, as_completed  # noqa: PLC0415

    # spawn: a fresh interpreter per worker, safe whatever threads the parent runs.
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(jobs, len(tasks)), mp_context=context) as pool:
        futures = {pool.submit(analyse_log, t): t for t in tasks}
        for future in as_completed(futures):
            yield _result(future, futures[future])


def _result(future: Any, task: LogTask) -> LogPage:
    """A finished future's page; a worker that died (crash, out of memory) fails its log only."""
    try:
        page: LogPage = future.result()
    except Exception as err:  # noqa: BLE001 - the campaign goes on, the index says what happened
        return LogPage(
            path=task.path,
            slug=task.slug,
            ok=False,
            error=f"{type(err).__name__}: the worker analysing the log failed ({_one_line(err)})",
        )
    return page


def _run_dask(tasks: Sequence[LogTask], scheduler: Any) -> Iterator[LogPage]:
    try:
        from distributed import Client, as_completed  # noqa: PLC0415 - only for --scheduler
    except ImportError as err:
        raise ConfigError(
            f"a Dask scheduler was given ({scheduler!r}) but Dask's distributed package is not installed",
            hint="pip install 'sonarlab[dask]', or leave out --scheduler to use local processes",
        ) from err

    own = not isinstance(scheduler, Client)
    try:
        client = Client(scheduler) if own else scheduler  # type: ignore[no-untyped-call]
    except (OSError, TimeoutError, ValueError, TypeError) as err:
        raise ConfigError(
            f"cannot reach the Dask scheduler {scheduler!r} ({err})",
            hint="check the address (tcp://HOST:PORT) and that the scheduler is running, "
            "or leave out --scheduler to use local processes",
        ) from err
    try:
        futures = client.map(analyse_log, list(tasks), pure=False)
        by_key = {f.key: t for f, t in zip(futures, tasks, strict=True)}
        for future in as_completed(futures):  # type: ignore[no-untyped-call]
            yield _result(future, by_key[future.key])
    finally:
        if own:
            client.close()


def build(
    logs: Iterable[str | os.PathLike[str]],
    *,
    labels_path: str | os.PathLike[str],
    label_set: str | None = None,
    bottom_path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    jobs: int = 1,
    scheduler: str | Any | None = None,
    progress: bool = False,
    half_angle_rad: float | None = None,
    dead_band_rad: float = 0.0,
    max_miss_images: int = 12,
    topic: str | None = None,
    mounting: Mounting | None = None,
    mapping: FieldMapping | None = None,
    tuned_path: str | os.PathLike[str] | None = None,
) -> Path:
    """Build the campaign report: ``out_dir/index.html`` and one page per log.

    Args:
        logs: The logs (files, or ROS2 bag folders), in the order of the index.
        labels_path: The label store (SQLite) holding their labels.
        label_set: The label set to evaluate; None: each log's only set.
        bottom_path: The bottom model file (from ``BottomModel.save``).
        out_dir: Output folder, created if needed; existing pages of the same names are replaced.
        jobs: Worker processes on this machine (1: in this process).
        scheduler: A Dask distributed scheduler address (``tcp://host:8786``) or a
            ``distributed.Client``; the per-log work then runs on that cluster and ``jobs`` is
            ignored. The workers must see the logs, the store and the model at the same paths.
        progress: Show a progress bar (logs) on stderr.
        half_angle_rad: Sector half-width for scan assembly (radians); None: from the data.
        dead_band_rad: Pipe angles within this of the sonar axis are not evaluated (radians).
        max_miss_images: Draw at most this many misses per log as scan images.
        topic: Topic to read, for containers that hold several.
        mounting: Mounting for every log; None: each log's own.
        mapping: Field mapping for every log; None: the built-in ones.
        tuned_path: A model written by ``sonarlab tune``: the index gets its leaderboard.

    Returns:
        The path of ``index.html``.

    Raises:
        ConfigError: no logs, ``jobs`` < 1, ``max_miss_images`` < 0, or ``label_set`` names a set
            the store does not hold (the message lists those it holds).
        ModelError: the bottom model cannot be read.
        LabelStoreError: the label store cannot be read (not a store, or a newer schema).
        FileNotFoundError: the label store or the bottom model does not exist.

    What concerns every log (the model, the store, the label set) is checked here, once, before
    any log is analysed; what concerns one log only is reported on its row of the index.
    """
    from tqdm import tqdm  # noqa: PLC0415

    from sonarlab.criterion import BottomModel  # noqa: PLC0415
    from sonarlab.labels import LabelStore  # noqa: PLC0415

    paths = [os.fspath(p) for p in logs]
    if not paths:
        raise ConfigError("the report needs at least one log")
    if jobs < 1:
        raise ConfigError(f"jobs must be >= 1, got {jobs}")
    if max_miss_images < 0:
        raise ConfigError(f"max_miss_images must be >= 0, got {max_miss_images}")
    for needed in (labels_path, bottom_path):
        if not Path(needed).is_file():
            raise FileNotFoundError(2, "No such file", os.fspath(needed))
    labels_abs = str(Path(labels_path).resolve())
    bottom_abs = str(Path(bottom_path).resolve())
    BottomModel.load(bottom_abs)
    tuned = None
    if tuned_path is not None:
        from sonarlab.tune import TuneResult  # noqa: PLC0415

        tuned = {"path": str(Path(tuned_path).resolve()), **TuneResult.load(tuned_path).summary()}
    with LabelStore(labels_abs, read_only=True) as store:
        sets = store.label_sets()
    if label_set is not None and label_set not in sets:
        raise ConfigError(
            f"the label store {labels_abs} holds no label set {label_set!r}"
            + (f"; it holds {', '.join(sets)}" if sets else " (it holds no labels)"),
            hint="choose one of those with --label-set, or leave it out when each log has one set",
        )
    tasks = [
        LogTask(
            path=p,
            slug=slug,
            labels_path=labels_abs,
            bottom_path=bottom_abs,
            label_set=label_set,
            half_angle_rad=half_angle_rad,
            dead_band_rad=dead_band_rad,
            max_miss_images=max_miss_images,
            topic=topic,
            mounting=mounting,
            mapping=mapping,
        )
        for p, slug in zip(paths, _slugs(paths), strict=True)
    ]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pages: dict[str, LogPage] = {}
    runner = _run_dask(tasks, scheduler) if scheduler is not None else _run_local(tasks, jobs)
    with tqdm(total=len(tasks), unit=" logs", desc="report", disable=not progress, leave=False) as bar:
        for page in runner:
            _write_page(out, page)
            pages[page.slug] = page
            bar.update()
    ordered = [pages[t.slug] for t in tasks]
    index = out / "index.html"
    index.write_text(_index_html(ordered, tasks, bottom_abs, labels_abs, label_set, tuned), encoding="utf-8")
    return index


def _write_page(out: Path, page: LogPage) -> None:
    for rel, data in page.files.items():
        target = out / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)
    if page.ok:
        (out / f"{page.slug}.html").write_text(page.html, encoding="utf-8")


def _index_html(
    pages: Sequence[LogPage],
    tasks: Sequence[LogTask],
    bottom: str,
    labels: str,
    label_set: str | None,
    tuned: Mapping[str, Any] | None = None,
) -> str:
    from sonarlab.evaluate import wilson_interval  # noqa: PLC0415

    good = [p for p in pages if p.ok]
    k = sum(int(p.summary["n_correct"]) for p in good)
    n = sum(int(p.summary["n_evaluated"]) for p in good)
    low, high = wilson_interval(k, n)
    total: Mapping[str, Any] = {
        "n_logs": len(pages),
        "n_failed": len(pages) - len(good),
        "n_scans": sum(int(p.summary["n_scans"]) for p in good),
        "n_labelled": sum(int(p.summary["n_labelled"]) for p in good),
        "n_evaluated": n,
        "n_correct": k,
        "agreement": k / n if n else math.nan,
        "ci_low": low,
        "ci_high": high,
    }
    first = tasks[0]
    configuration = {
        "half_angle_deg": _degrees(first.half_angle_rad),
        "dead_band_deg": _degrees(first.dead_band_rad),
        "label_set": label_set,
        "topic": first.topic,
        "mounting": None if first.mounting is None else first.mounting.describe(),
        "max_miss_images": first.max_miss_images,
    }
    return (
        _environment()
        .get_template("index.html")
        .render(
            pages=pages,
            total=total,
            version=__version__,
            bottom=bottom,
            bottom_sha256=file_sha256(bottom),
            labels=labels,
            configuration=configuration,
            tuned=tuned,
            generated=datetime.now(UTC).strftime("%Y-%m-%d %H:%M:%S UTC"),
        )
    )

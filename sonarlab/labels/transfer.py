"""CSV and JSON import and export of the label store.

Two CSV shapes are read:

* **Labels**, one row per scan (what a person or another tool writes). Columns: ``t_ns`` or
  ``scan_index`` (resolved against the log); one of ``pipe_angle_deg``, ``pipe_angle_rad``,
  ``side`` or ``kind``; optional ``log_sha256`` (needed without a log), ``annotator``,
  ``label_set``, ``confidence``, ``note``, ``reason``, ``source`` (default ``import``),
  ``t_start_ns``, ``t_end_ns``. Empty cells are missing values. A row given by ``scan_index``
  is stored at the middle of that scan. A ``label_set`` or ``annotator`` column wins over the
  caller's default. The output of ``sonarlab label list --format csv`` is such a file (its
  ``revision`` and ``created_at`` columns are ignored).
* **History**, as written by :func:`export_csv`: every revision with its ``revision`` number,
  the one it ``supersedes``, ``retracted``, tool, version and time, plus the log's metadata in
  ``log_*`` columns. Importing it restores the chains (ids renumbered, order and links kept).

An import is all or nothing: every bad row is reported with ``file:line`` and its reason, and
nothing is written, unless ``skip_bad`` asks to import the good rows and list the bad ones.
Re-importing a row that equals a scan's current label (or a history revision already present)
adds nothing.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from sonarlab._version import __version__
from sonarlab.errors import LabelStoreError
from sonarlab.labels.revision import (
    HISTORY_COLUMNS,
    SECTOR_SLACK_RAD,
    SHA256_PATTERN,
    Revision,
    check_revision,
)
from sonarlab.labels.schema import SCHEMA_VERSION, now_iso

if TYPE_CHECKING:
    from sonarlab.io.base import Log
    from sonarlab.labels.store import LabelStore

__all__ = [
    "EXPORT_COLUMNS",
    "LABEL_FILE_COLUMNS",
    "BadRow",
    "ImportReport",
    "ScanBounds",
    "export_csv",
    "export_json",
    "import_csv",
    "import_json",
    "scan_bounds",
]

LABEL_FILE_COLUMNS: Final = (
    "log_sha256",
    "t_ns",
    "scan_index",
    "t_start_ns",
    "t_end_ns",
    "pipe_angle_deg",
    "pipe_angle_rad",
    "side",
    "kind",
    "confidence",
    "annotator",
    "label_set",
    "source",
    "note",
    "reason",
)
"""Columns a labels CSV may have."""

LISTING_ONLY_COLUMNS: Final = ("revision", "created_at")
"""Columns of ``sonarlab label list --format csv`` that describe the store's revision, not the
label; a labels CSV may carry them (a listing edited in a spreadsheet imports back) and they are
ignored."""
_HISTORY_ONLY: Final = frozenset({"supersedes", "retracted", "tool", "tool_version"})
"""Columns that make a CSV with ``revision`` a history (from :func:`export_csv`), not a listing."""

_LOG_COLUMNS: Final = ("size_bytes", "format", "topic", "first_path", "first_seen_at")
EXPORT_COLUMNS: Final = (*HISTORY_COLUMNS, *(f"log_{c}" for c in _LOG_COLUMNS))
"""Columns of the history CSV written by :func:`export_csv`."""

JSON_FORMAT: Final = "sonarlab-labels"
JSON_FORMAT_VERSION: Final = 1
_MAX_LISTED: Final = 20
_EXTRA: Final = "\0extra"
"""Key of a row with more cells than the header (no real column can be named so)."""
_CONTENT: Final = ("kind", "pipe_angle_rad", "side", "confidence", "annotator", "note", "reason")


@dataclass(frozen=True, slots=True)
class BadRow:
    """A row that was not imported.

    Attributes:
        path: The file.
        line: 1-based line of the row in the file.
        reason: Why it was refused.
    """

    path: str
    line: int
    reason: str

    def __str__(self) -> str:
        return f"{self.path}:{self.line}: {self.reason}"


@dataclass(frozen=True, slots=True)
class ImportReport:
    """What an import did.

    Attributes:
        path: The file imported.
        n_rows: Data rows (or revisions) in the file.
        revisions: Ids of the revisions written, in file order.
        unchanged: Rows that equal what the store already holds (nothing written for them).
        bad: Rows refused (only with ``skip_bad``; otherwise the import raises).
    """

    path: str
    n_rows: int
    revisions: tuple[int, ...] = ()
    unchanged: int = 0
    bad: tuple[BadRow, ...] = field(default_factory=tuple)

    @property
    def imported(self) -> int:
        """Number of revisions written."""
        return len(self.revisions)


@dataclass(frozen=True, slots=True)
class ScanBounds:
    """Where a scan lies in time and angle, for resolving labels against a log.

    Attributes:
        index: The scan's index.
        t_start_ns: Its first ping's time.
        t_end_ns: Its last ping's time.
        angle_min_rad: Smallest ping angle (scan convention).
        angle_max_rad: Largest ping angle.
    """

    index: int
    t_start_ns: int
    t_end_ns: int
    angle_min_rad: float
    angle_max_rad: float

    @property
    def middle_ns(self) -> int:
        """The time halfway through the scan, where a label given by scan index is stored."""
        return self.t_start_ns + (self.t_end_ns - self.t_start_ns) // 2


def scan_bounds(log: Log, half_angle_rad: float | None = None) -> list[ScanBounds]:
    """The bounds of every scan of a log (one streaming pass; keeps no pings).

    Args:
        log: The opened log.
        half_angle_rad: Passed to :func:`sonarlab.assemble_scans`.
    """
    from sonarlab.scans import assemble_scans  # noqa: PLC0415

    return [
        ScanBounds(
            index=s.index,
            t_start_ns=s.t_start_ns,
            t_end_ns=s.t_end_ns,
            angle_min_rad=float(s.pings.angle_rad.min()),
            angle_max_rad=float(s.pings.angle_rad.max()),
        )
        for s in assemble_scans(log.pings(), half_angle_rad)
    ]


class _Scans:
    """Scan lookup by time or index."""

    def __init__(self, bounds: Sequence[ScanBounds]) -> None:
        self.bounds = list(bounds)
        self.starts = np.array([b.t_start_ns for b in self.bounds], dtype=np.int64)

    def at(self, t_ns: int) -> ScanBounds | None:
        i = int(np.searchsorted(self.starts, t_ns, side="right")) - 1
        if i >= 0 and t_ns <= self.bounds[i].t_end_ns:
            return self.bounds[i]
        return None

    def where(self, t_ns: int) -> str:
        """Where a time that is in no scan lies."""
        if not self.bounds:
            return "the log has no scans"
        i = int(np.searchsorted(self.starts, t_ns, side="right")) - 1
        if i < 0:
            return f"it lies before the first scan, which starts at {self.bounds[0].t_start_ns}"
        if i == len(self.bounds) - 1:
            return f"it lies after the last scan, which ends at {self.bounds[-1].t_end_ns}"
        return f"it lies between scans {i} and {i + 1}, in the pause from {self.bounds[i].t_end_ns}"


class _RowError(Exception):
    """A row-level problem (internal: becomes a :class:`BadRow`)."""


def _cell(row: Mapping[str, str | None], name: str) -> str | None:
    value = row.get(name)
    if value is None:
        return None
    value = value.strip()
    return value or None


def _int_cell(row: Mapping[str, str | None], name: str) -> int | None:
    text = _cell(row, name)
    if text is None:
        return None
    try:
        return int(text)
    except ValueError:
        raise _RowError(f"{name} {text!r} is not an integer") from None


def _float_cell(row: Mapping[str, str | None], name: str) -> float | None:
    text = _cell(row, name)
    if text is None:
        return None
    try:
        value = float(text)
    except ValueError:
        raise _RowError(f"{name} {text!r} is not a number") from None
    if not math.isfinite(value):
        raise _RowError(f"{name} {text!r} is not a finite number")
    return value


def _read_rows(path: Path) -> tuple[list[str], list[tuple[int, dict[str, str | None]]]]:
    """Header and ``(line, row)`` pairs of a CSV file; blank lines are skipped.

    The file is UTF-8, with or without the byte-order mark spreadsheet programs write.
    """
    data = path.read_bytes()
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        line = data[: err.start].count(b"\n") + 1
        raise LabelStoreError(
            f"the file is not UTF-8 text (byte {data[err.start]:#04x} at offset {err.start})",
            path=path,
            line=line,
            hint="save it as CSV UTF-8 (in a spreadsheet: 'CSV UTF-8'), or convert it, e.g. with "
            "iconv -f latin1 -t utf-8",
        ) from err
    with io.StringIO(text, newline="") as f:
        reader = csv.reader(f)
        try:
            header = next(reader)
        except StopIteration:
            raise LabelStoreError(
                "the file is empty", path=path, line=1, hint="give a CSV with a header row"
            ) from None
        except csv.Error as err:
            raise LabelStoreError(f"the header is not CSV ({err})", path=path, line=1) from err
        header = [h.strip() for h in header]
        rows: list[tuple[int, dict[str, str | None]]] = []
        line = reader.line_num + 1
        try:
            for cells in reader:
                if any(c.strip() for c in cells):
                    if len(cells) > len(header):
                        rows.append((line, {_EXTRA: str(len(cells))}))
                    else:
                        rows.append((line, dict(zip(header, cells, strict=False))))
                line = reader.line_num + 1
        except csv.Error as err:
            raise LabelStoreError(f"the file is not valid CSV ({err})", path=path, line=line) from err
    return header, rows


def _refuse(path: Path, bad: Sequence[BadRow]) -> LabelStoreError:
    first, rest = bad[0], bad[1:_MAX_LISTED]
    more = "".join(f"\n{b}" for b in rest)
    if len(bad) > _MAX_LISTED:
        more += f"\n... and {len(bad) - _MAX_LISTED} more bad rows"
    return LabelStoreError(
        first.reason + more,
        path=path,
        line=first.line,
        hint=f"nothing was imported ({len(bad)} bad row{'s' if len(bad) > 1 else ''}); fix "
        f"{'them' if len(bad) > 1 else 'it'}, or import the good rows with skip_bad (--skip-bad)",
    )


def import_csv(
    store: LabelStore,
    path: str | os.PathLike[str],
    *,
    log: Log | None = None,
    label_set: str | None = None,
    skip_bad: bool = False,
    annotator: str | None = None,
    half_angle_rad: float | None = None,
) -> ImportReport:
    """Import a labels CSV (one row per scan) or a history CSV (from :func:`export_csv`).

    Args:
        store: The store to import into.
        path: The CSV file (UTF-8).
        log: The log the labels refer to: rows are resolved against its scans (``scan_index``
            rows, the scan holding ``t_ns``, the scanned sector) and it is registered. Without
            it, rows need a ``log_sha256`` of a log the store knows, and ``t_ns``.
        label_set: Label set of rows without a ``label_set`` cell (default ``default``).
        skip_bad: Import the good rows and report the bad ones instead of refusing the file.
        annotator: Annotator of rows without an ``annotator`` cell (default ``$USER``).
        half_angle_rad: Sector used to assemble the log's scans (as ``sonarlab scans``).

    Returns:
        What was imported.

    Raises:
        LabelStoreError: the file is not a labels CSV (bad header), or has bad rows and
            ``skip_bad`` is False: a time in no scan, an angle outside the scanned sector, an
            unknown log, a duplicate row, a malformed number or value. Each is reported as
            ``file:line: reason``.
        FileNotFoundError: the file does not exist.
    """
    path = Path(path)
    header, rows = _read_rows(path)
    if "revision" in header and set(header) >= _HISTORY_ONLY:
        unknown = sorted(set(header) - set(EXPORT_COLUMNS))
        if unknown:
            raise LabelStoreError(
                f"unknown column {unknown[0]!r} in a history CSV",
                path=path,
                line=1,
                hint=f"the columns are {', '.join(EXPORT_COLUMNS)}",
            )
        records: list[tuple[int, dict[str, Any]]] = []
        bad: list[BadRow] = []
        for line, row in rows:
            try:
                records.append((line, _history_record(row)))
            except _RowError as err:
                bad.append(BadRow(str(path), line, str(err)))
        return _restore(store, path, records, bad, skip_bad=skip_bad)

    unknown = sorted(set(header) - set(LABEL_FILE_COLUMNS) - set(LISTING_ONLY_COLUMNS))
    if unknown:
        raise LabelStoreError(
            f"unknown column {unknown[0]!r}",
            path=path,
            line=1,
            hint=f"a labels CSV may have the columns {', '.join(LABEL_FILE_COLUMNS)}",
        )
    if "t_ns" not in header and "scan_index" not in header:
        raise LabelStoreError(
            "the file has neither a t_ns nor a scan_index column", path=path, line=1, hint="add one of them"
        )
    if not {"pipe_angle_deg", "pipe_angle_rad", "side", "kind"} & set(header):
        raise LabelStoreError(
            "the file has none of the columns pipe_angle_deg, pipe_angle_rad, side, kind",
            path=path,
            line=1,
            hint="add the label itself in one of them",
        )
    if log is None and "log_sha256" not in header:
        raise LabelStoreError(
            "the file has no log_sha256 column and no log was given",
            path=path,
            line=1,
            hint="give the log (--log LOG) or add a log_sha256 column",
        )
    scans: _Scans | None = None
    log_sha: str | None = None
    if log is not None:
        log_sha = log.sha256()  # registered with the rows, so a refused file leaves no trace
        scans = _Scans(scan_bounds(log, half_angle_rad))

    bad = []
    good: list[tuple[int, Revision]] = []
    seen: dict[tuple[str, str, int | str], int] = {}
    for line, row in rows:
        try:
            revision, key = _label_row(store, row, log_sha, scans, label_set, annotator)
            if key in seen:
                raise _RowError(f"duplicate of line {seen[key]}: the same scan in the same label set")
            seen[key] = line
            good.append((line, revision))
        except (_RowError, LabelStoreError) as err:
            bad.append(BadRow(str(path), line, err.message if isinstance(err, LabelStoreError) else str(err)))
    if bad and not skip_bad:
        raise _refuse(path, bad)

    written: list[int] = []
    unchanged = 0
    with store.atomic():
        if log is not None:
            store.register_log(log)
        for line, revision in good:
            try:
                with store.atomic():
                    head = store.head_of(revision)
                    if head is not None and not head["retracted"] and _same(head, revision):
                        unchanged += 1
                        continue
                    written.append(store.append(revision))
            except LabelStoreError as err:
                bad.append(BadRow(str(path), line, err.message))
        return _report(path, len(rows), written, unchanged, bad, skip_bad=skip_bad)


def _report(
    path: Path, n_rows: int, written: Sequence[int], unchanged: int, bad: Sequence[BadRow], *, skip_bad: bool
) -> ImportReport:
    """What an import did, its bad rows in file order.

    Raises:
        LabelStoreError: there are bad rows and no ``skip_bad`` (raised inside the import's
            transaction, it rolls the import back).
    """
    bad = sorted(bad, key=lambda b: b.line)
    if bad and not skip_bad:
        raise _refuse(path, bad)
    return ImportReport(str(path), n_rows, tuple(written), unchanged, tuple(bad))


def _same(head: Mapping[str, Any], revision: Revision) -> bool:
    return all(head[name] == getattr(revision, name) for name in _CONTENT)


def _label_row(
    store: LabelStore,
    row: Mapping[str, str | None],
    log_sha: str | None,
    scans: _Scans | None,
    label_set: str | None,
    annotator: str | None,
) -> tuple[Revision, tuple[str, str, int | str]]:
    if _EXTRA in row:
        raise _RowError(f"the row has {row[_EXTRA]} cells, more than the header's columns")
    sha = _cell(row, "log_sha256")
    if sha is not None:
        sha = sha.lower()
        if log_sha is not None and sha != log_sha:
            raise _RowError(f"the row is for log {sha[:12]}, not for the given log {log_sha[:12]}")
        if log_sha is None and not store.known_log(sha):
            raise _RowError(
                f"unknown log {sha}: the store has no labels or metadata for it; give the log (--log)"
            )
    sha = sha or log_sha
    if sha is None:
        raise _RowError("no log_sha256 in the row and no log was given")
    t_ns = _int_cell(row, "t_ns")
    index = _int_cell(row, "scan_index")
    t_start = _int_cell(row, "t_start_ns")
    t_end = _int_cell(row, "t_end_ns")
    deg = _float_cell(row, "pipe_angle_deg")
    rad = _float_cell(row, "pipe_angle_rad")
    if deg is not None and rad is not None and not math.isclose(math.radians(deg), rad, abs_tol=1e-9):
        raise _RowError(f"pipe_angle_deg {deg!r} and pipe_angle_rad {rad!r} disagree")
    angle = math.radians(deg) if rad is None and deg is not None else rad
    bounds: ScanBounds | None = None
    if scans is not None:
        if index is not None:
            if not 0 <= index < len(scans.bounds):
                raise _RowError(f"scan_index {index} is not a scan of the log (it has {len(scans.bounds)})")
            bounds = scans.bounds[index]
            if t_ns is not None and not bounds.t_start_ns <= t_ns <= bounds.t_end_ns:
                raise _RowError(f"t_ns {t_ns} is not inside scan {index}")
        elif t_ns is not None:
            bounds = scans.at(t_ns)
            if bounds is None:
                raise _RowError(f"t_ns {t_ns} falls in no scan: {scans.where(t_ns)}")
        else:
            raise _RowError("the row has neither t_ns nor scan_index")
        t_ns = bounds.middle_ns if t_ns is None else t_ns
        t_start, t_end, index = bounds.t_start_ns, bounds.t_end_ns, bounds.index
        if angle is not None and not (
            bounds.angle_min_rad - SECTOR_SLACK_RAD <= angle <= bounds.angle_max_rad + SECTOR_SLACK_RAD
        ):
            raise _RowError(
                f"pipe angle {math.degrees(angle):.2f} deg lies outside scan {bounds.index}'s sector "
                f"[{math.degrees(bounds.angle_min_rad):.2f}, {math.degrees(bounds.angle_max_rad):.2f}] deg"
            )
    elif t_ns is None:
        raise _RowError("a row given by scan_index needs the log to find the scan (--log)")
    revision = check_revision(
        sha,
        t_ns,
        kind=_cell(row, "kind"),
        pipe_angle_rad=angle,
        side=_cell(row, "side"),
        annotator=_cell(row, "annotator") or annotator,
        label_set=_cell(row, "label_set") or label_set or "default",
        source=_cell(row, "source") or "import",
        confidence=_float_cell(row, "confidence"),
        note=_cell(row, "note"),
        scan_index=index,
        t_start_ns=t_start,
        t_end_ns=t_end,
        reason=_cell(row, "reason"),
    )
    key: int | str = f"t{revision.t_ns}" if bounds is None else bounds.index
    return revision, (revision.log_sha256, revision.label_set, key)


# -- history ---------------------------------------------------------------------------------------


def _history_record(row: Mapping[str, str | None]) -> dict[str, Any]:
    """A history CSV row as a record of :data:`EXPORT_COLUMNS` (text, ints, floats or None)."""
    if _EXTRA in row:
        raise _RowError(f"the row has {row[_EXTRA]} cells, more than the header's columns")
    rec: dict[str, Any] = {}
    for name in EXPORT_COLUMNS:
        if name in (
            "revision",
            "supersedes",
            "t_ns",
            "scan_index",
            "t_start_ns",
            "t_end_ns",
            "log_size_bytes",
        ):
            rec[name] = _int_cell(row, name)
        elif name in ("pipe_angle_rad", "confidence"):
            rec[name] = _float_cell(row, name)
        elif name == "retracted":
            text = _cell(row, name)
            if text not in ("0", "1", "True", "False", None):
                raise _RowError(f"retracted {text!r} must be 0 or 1")
            rec[name] = text in ("1", "True")
        else:
            rec[name] = _cell(row, name)
    return rec


def _revision_of(rec: Mapping[str, Any]) -> Revision:
    """Check a history record and make it a :class:`Revision` keeping its time and tool."""
    if rec.get("revision") is None:
        raise _RowError("revision is missing")
    for name in ("created_at", "tool", "tool_version"):
        if not rec.get(name):
            raise _RowError(f"{name} is missing")
    retracted = bool(rec.get("retracted"))
    if retracted and (rec.get("kind") or rec.get("pipe_angle_rad") is not None or rec.get("side")):
        raise _RowError("a retraction carries no kind, angle or side")
    checked = check_revision(
        rec.get("log_sha256"),
        rec.get("t_ns"),
        kind="absent" if retracted else rec.get("kind"),
        pipe_angle_rad=rec.get("pipe_angle_rad"),
        side=rec.get("side"),
        annotator=rec.get("annotator"),
        label_set=rec.get("label_set"),
        source=rec.get("source"),
        confidence=rec.get("confidence"),
        note=rec.get("note"),
        scan_index=rec.get("scan_index"),
        t_start_ns=rec.get("t_start_ns"),
        t_end_ns=rec.get("t_end_ns"),
        reason=rec.get("reason"),
    )
    side = rec.get("side")
    return replace(
        checked,
        kind=None if retracted else checked.kind,
        # Keep the side as recorded (None stays None, so the round trip is exact).
        side=None if retracted or side is None else checked.side,
        retracted=retracted,
        created_at=str(rec["created_at"]),
        tool=str(rec["tool"]),
        tool_version=str(rec["tool_version"]),
    )


def _restore(
    store: LabelStore,
    path: Path,
    records: Sequence[tuple[int, Mapping[str, Any]]],
    bad: list[BadRow],
    *,
    skip_bad: bool,
    logs: Iterable[tuple[int, Mapping[str, Any]]] = (),
) -> ImportReport:
    """Append a history's revisions, keeping their order and links (ids are renumbered).

    A revision already in the store (same content and time) is not added again; a chain root
    joins the chain of the same scan already in the store, by the store's rule.
    """
    log_meta: dict[str, dict[str, Any]] = {}
    for where, meta in logs:
        try:
            checked = _log_meta(meta)
        except _RowError as err:
            bad.append(BadRow(str(path), where, f"logs entry {where}: {err}"))
            continue
        log_meta[checked["sha256"]] = checked
    parsed: list[tuple[int, int, int | None, Revision]] = []
    seen_ids: dict[int, int] = {}
    for line, rec in records:
        try:
            revision = _revision_of(rec)
            rid = int(rec["revision"])
            parent = rec.get("supersedes")
            if rid in seen_ids:
                raise _RowError(f"revision {rid} appears twice (also on line {seen_ids[rid]})")
            if parent is not None and int(parent) not in seen_ids:
                raise _RowError(f"revision {rid} supersedes {parent}, which is not earlier in the file")
            seen_ids[rid] = line
            parsed.append((line, rid, None if parent is None else int(parent), revision))
            if rec.get("log_sha256") and "log_first_seen_at" in rec:
                sha = revision.log_sha256
                meta = {c: rec.get(f"log_{c}") for c in _LOG_COLUMNS}
                if sha not in log_meta and any(v is not None for v in meta.values()):
                    log_meta[sha] = _log_meta({"sha256": sha, **meta})
        except (_RowError, LabelStoreError) as err:
            bad.append(BadRow(str(path), line, err.message if isinstance(err, LabelStoreError) else str(err)))
    if bad and not skip_bad:
        raise _refuse(path, bad)

    id_map: dict[int, int] = {}
    written: list[int] = []
    unchanged = 0
    with store.atomic():
        for sha, meta in log_meta.items():
            store.record_log(
                sha,
                meta.get("size_bytes"),
                meta.get("format"),
                meta.get("topic"),
                meta.get("first_path"),
                meta.get("first_seen_at") or now_iso(),
            )
        for line, rid, parent, revision in parsed:
            if parent is not None and parent not in id_map:
                bad.append(
                    BadRow(str(path), line, f"revision {rid} supersedes the refused revision {parent}")
                )
                continue
            try:
                with store.atomic():
                    existing = store.find_revision(revision)
                    if existing is not None:
                        id_map[rid] = existing
                        unchanged += 1
                        continue
                    if parent is None:
                        head = store.head_of(revision)
                        link = None if head is None else int(head["id"])
                    else:
                        link = store.chain_head(id_map[parent])
                    new = store.append_after(revision, link)
                    id_map[rid] = new
                    written.append(new)
            except LabelStoreError as err:
                bad.append(BadRow(str(path), line, err.message))
        return _report(path, len(records), written, unchanged, bad, skip_bad=skip_bad)


def _log_meta(meta: Mapping[str, Any]) -> dict[str, Any]:
    """Check a log's metadata from a history (JSON ``logs`` entry or CSV ``log_*`` cells)."""
    sha = meta.get("sha256")
    if not isinstance(sha, str) or not SHA256_PATTERN.fullmatch(sha.strip().lower()):
        raise _RowError(f"sha256 must be 64 hexadecimal digits, got {sha!r}")
    out: dict[str, Any] = {"sha256": sha.strip().lower()}
    size = meta.get("size_bytes")
    if size is not None and (isinstance(size, bool) or not isinstance(size, int) or size < 0):
        raise _RowError(f"size_bytes must be a whole number of bytes >= 0, got {size!r}")
    out["size_bytes"] = size
    for name in ("format", "topic", "first_path", "first_seen_at"):
        value = meta.get(name)
        if value is not None and (not isinstance(value, str) or "\x00" in value):
            raise _RowError(f"{name} must be text without NUL characters, got {value!r}")
        out[name] = value
    return out


# -- export ----------------------------------------------------------------------------------------


def _history_rows(store: LabelStore) -> Iterator[dict[str, Any]]:
    logs, revisions = store.snapshot()
    by_sha = {str(m["sha256"]): m for m in logs}
    for r in revisions:
        rec: dict[str, Any] = {name: r.get(name) for name in HISTORY_COLUMNS if name != "revision"}
        rec["revision"] = r["id"]
        rec["retracted"] = bool(r["retracted"])
        meta = by_sha.get(str(r["log_sha256"]), {})
        for c in _LOG_COLUMNS:
            rec[f"log_{c}"] = meta.get(c)
        yield rec


def _write_atomically(path: Path, write: Any) -> None:
    """Write through a temporary file in the same folder, renamed into place when complete.

    The file gets the permissions an ordinary new file would (those of the file it replaces, or
    ``0o666`` less the umask), not the owner-only ones of a temporary file.

    Raises:
        LabelStoreError: the folder does not exist.
    """
    folder = path.parent if str(path.parent) else Path()
    if not folder.is_dir():
        raise LabelStoreError(
            f"cannot write the export: the folder {str(folder)!r} does not exist",
            path=path,
            hint="create the folder first, or give another output path",
        )
    try:
        mode = path.stat().st_mode & 0o7777
    except FileNotFoundError:
        mask = os.umask(0)
        os.umask(mask)
        mode = 0o666 & ~mask
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=folder)
    try:
        with os.fdopen(fd, "w", newline="", encoding="utf-8") as f:
            write(f)
        Path(tmp).chmod(mode)
        Path(tmp).replace(path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def export_csv(store: LabelStore, path: str | os.PathLike[str]) -> int:
    """Write the store's whole history to CSV (the columns of :data:`EXPORT_COLUMNS`).

    Floats are written exactly (shortest round-trip text), missing values as empty cells,
    ``retracted`` as 0/1. Importing the file into an empty store with :func:`import_csv` gives
    the same labels and history. Logs without any revision are not in a CSV (they are in JSON).

    Returns:
        The number of revisions written.
    """
    rows = list(_history_rows(store))

    def write(f: Any) -> None:
        # CRLF: the writer quotes a field holding a character of the terminator, so a bare \r too.
        writer = csv.writer(f, lineterminator="\r\n")
        writer.writerow(EXPORT_COLUMNS)
        for rec in rows:
            writer.writerow(["" if rec[c] is None else _text_of(rec[c]) for c in EXPORT_COLUMNS])

    _write_atomically(Path(path), write)
    return len(rows)


def _text_of(value: object) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def export_json(store: LabelStore, path: str | os.PathLike[str]) -> int:
    """Write the logs and every revision to one JSON document, losslessly.

    The document: ``{"format": "sonarlab-labels", "format_version": 1, "schema_version": ...,
    "sonarlab_version": ..., "exported_at": ..., "logs": [...], "revisions": [...]}``; a revision
    has the keys of :data:`~sonarlab.labels.store.HISTORY_COLUMNS`.

    Returns:
        The number of revisions written.
    """
    logs, revisions = store.snapshot()
    records = []
    for r in revisions:
        rec: dict[str, Any] = {"revision": r["id"]}
        rec.update({name: r.get(name) for name in HISTORY_COLUMNS if name != "revision"})
        rec["retracted"] = bool(r["retracted"])
        records.append(rec)
    doc = {
        "format": JSON_FORMAT,
        "format_version": JSON_FORMAT_VERSION,
        "schema_version": SCHEMA_VERSION,
        "sonarlab_version": __version__,
        "exported_at": now_iso(),
        "logs": logs,
        "revisions": records,
    }
    _write_atomically(Path(path), lambda f: json.dump(doc, f, indent=1, ensure_ascii=False, allow_nan=False))
    return len(records)


def import_json(store: LabelStore, path: str | os.PathLike[str], *, skip_bad: bool = False) -> ImportReport:
    """Import a document written by :func:`export_json`: logs, revisions and their links.

    Raises:
        LabelStoreError: the file is not such a document, or a revision is malformed (unless
            ``skip_bad``); revisions are located by their index in the list.
    """
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8-sig"))
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        line = getattr(err, "lineno", None)
        raise LabelStoreError(f"the file is not JSON ({err})", path=path, line=line) from err
    if not isinstance(doc, dict) or doc.get("format") != JSON_FORMAT:
        raise LabelStoreError(
            f"the file is not a {JSON_FORMAT} document",
            path=path,
            hint="export one with `sonarlab label export`",
        )
    if not isinstance(doc.get("format_version"), int) or doc["format_version"] > JSON_FORMAT_VERSION:
        raise LabelStoreError(
            f"format_version {doc.get('format_version')!r} is newer than this sonarlab reads "
            f"({JSON_FORMAT_VERSION})",
            path=path,
            hint="upgrade sonarlab",
        )
    logs = doc.get("logs", [])
    revisions = doc.get("revisions", [])
    if not isinstance(logs, list) or not isinstance(revisions, list):
        raise LabelStoreError("logs and revisions must be lists", path=path)
    bad: list[BadRow] = []
    records: list[tuple[int, Mapping[str, Any]]] = []
    for i, rec in enumerate(revisions, start=1):
        if not isinstance(rec, dict):
            bad.append(BadRow(str(path), i, f"revision entry {i} is not an object"))
            continue
        records.append((i, rec))
    good_logs: list[tuple[int, Mapping[str, Any]]] = []
    for i, meta in enumerate(logs, start=1):
        if isinstance(meta, dict):
            good_logs.append((i, meta))
        else:
            bad.append(BadRow(str(path), i, f"logs entry {i} is not an object"))
    return _restore(store, path, records, bad, skip_bad=skip_bad, logs=good_logs)

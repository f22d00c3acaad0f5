"""The label store: hand-marked pipe positions, kept as append-only revisions in SQLite.

One SQLite file (standard library ``sqlite3``) in WAL mode with foreign keys on, a busy timeout
and short ``BEGIN IMMEDIATE`` transactions, so that several annotators can write to one store at
once. Its schema is a list of numbered migrations (:mod:`sonarlab.labels.schema`).

**Chains.** The labels of one scan in one label set form a chain of revisions: each revision
supersedes the one before it, and a retraction is a revision that leaves the scan unlabelled
until a later one labels it again. The current label of a scan is the newest revision of its
chain, unless that is a retraction. Nothing is ever updated or deleted.

**Which chain a new revision joins.** A scan is named by a time ``t_ns`` inside it; the bounds
``[t_start_ns, t_end_ns]`` of the scan as seen when labelling are stored with it. A new revision
of log ``L`` in label set ``S`` at time ``t`` supersedes the chain head (the newest revision,
label or retraction) of ``L`` and ``S`` that

1. has stored bounds containing ``t``, or has no bounds and the same ``t_ns``; or, when no head
   does,
2. has its ``t_ns`` inside the new revision's own bounds.

When no head matches, the revision starts a new chain; when several match, the store is asked
to merge two scans and refuses (:class:`~sonarlab.errors.LabelStoreError`). A revision given
without bounds that continues a chain inherits the bounds of the head it supersedes.
"""

from __future__ import annotations

import errno
import math
import os
import sqlite3
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, Final, Self

import numpy as np

from sonarlab.errors import LabelStoreError
from sonarlab.labels.revision import (
    HISTORY_COLUMNS,
    KINDS,
    LABEL_COLUMNS,
    REVISION_FIELDS,
    SECTOR_SLACK_RAD,
    SIDES,
    SOURCES,
    Kind,
    Revision,
    Side,
    Source,
    check_revision,
    clean_text,
    default_annotator,
    head_sha256,
    is_missing,
    revision_sha256,
    side_of,
)
from sonarlab.labels.schema import check_readable, migrate, now_iso

if TYPE_CHECKING:
    import pandas as pd

    from sonarlab.io.base import Log
    from sonarlab.labels.transfer import ImportReport
    from sonarlab.types import LogInfo

__all__ = [
    "HISTORY_COLUMNS",
    "KINDS",
    "LABEL_COLUMNS",
    "SIDES",
    "SOURCES",
    "Kind",
    "LabelStore",
    "Revision",
    "Side",
    "Source",
    "Verification",
    "default_annotator",
]

_INT_COLUMNS: Final = ("t_ns", "scan_index", "t_start_ns", "t_end_ns", "supersedes")
_FLOAT_COLUMNS: Final = ("pipe_angle_rad", "confidence")
_missing = is_missing  # the annotator imports it under this name
_HASHED_SCHEMA: Final = 4
"""The first schema whose revisions store their hash."""
__all__ += ["SECTOR_SLACK_RAD", "check_revision", "side_of"]  # defined in revision.py, kept here too


class LabelStore:
    """Labels of many logs, annotators and campaigns in one SQLite file; never loses one.

    Use it as a context manager; every write is a short transaction of its own unless it runs
    inside :meth:`atomic`. See the module docstring for how revisions form chains.

    Args:
        path: The store's file; created (with its schema) when it does not exist.
        timeout_s: How long a write waits for another process's transaction to finish.
        read_only: Open for reading only: the file is neither created nor migrated nor written
            (writes raise :class:`~sonarlab.errors.LabelStoreError`), and a store on a
            read-only file system or share opens too. A store of an older schema is read as it
            is.

    Raises:
        LabelStoreError: the file is not a label store, is damaged, or was written by a newer
            sonarlab.
        FileNotFoundError: ``read_only`` and the file does not exist.

    Example:
        >>> with LabelStore("labels.db") as store:  # doctest: +SKIP
        ...     store.add(log.sha256(), t_ns, pipe_angle_rad=0.12)
        ...     table = store.labels(log.sha256())
    """

    def __init__(
        self, path: str | os.PathLike[str], *, timeout_s: float = 30.0, read_only: bool = False
    ) -> None:
        self.path = Path(path)
        if self.path.is_dir():
            raise LabelStoreError("the label store path is a folder", path=self.path, hint="give a file name")
        self._depth = 0
        self.read_only = read_only
        if read_only:
            self._conn = _open_read_only(self.path, timeout_s)
            try:
                self.schema_version = check_readable(self._conn, str(self.path))
            except sqlite3.DatabaseError as err:
                self._conn.close()
                raise LabelStoreError(
                    f"cannot read the label store ({err})",
                    path=self.path,
                    hint="check that the file is a sonarlab label store",
                ) from err
            except BaseException:
                self._conn.close()
                raise
            return
        try:
            conn = sqlite3.connect(self.path, timeout=timeout_s, isolation_level=None)
        except sqlite3.Error as err:
            raise LabelStoreError(
                f"cannot open the label store ({err})", path=self.path, hint="check that its folder exists"
            ) from err
        self._conn = conn
        try:
            conn.row_factory = sqlite3.Row
            conn.execute(f"PRAGMA busy_timeout = {int(timeout_s * 1000)}")
            conn.execute("PRAGMA foreign_keys = ON")
            _use_wal(conn, self.path, timeout_s)
            # A committed label must survive a crash of the machine, not only of the process.
            conn.execute("PRAGMA synchronous = FULL")
            self.schema_version = migrate(conn, str(self.path))
        except sqlite3.DatabaseError as err:
            conn.close()
            locked = isinstance(err, sqlite3.OperationalError) and "locked" in str(err)
            raise LabelStoreError(
                f"cannot read the label store ({err})",
                path=self.path,
                hint="retry when the other program writing to it is done"
                if locked
                else "check that the file is a sonarlab label store",
            ) from err
        except BaseException:
            conn.close()
            raise

    # -- lifetime ------------------------------------------------------------------------------

    def close(self) -> None:
        """Close the store's connection (what is committed stays)."""
        self._conn.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"<LabelStore {str(self.path)!r}>"

    @contextmanager
    def atomic(self) -> Iterator[None]:
        """Run a block of reads and writes as one transaction (nested blocks are savepoints).

        The outermost block takes the write lock at once (``BEGIN IMMEDIATE``), waiting up to the
        store's timeout for other writers; an exception rolls the block back and propagates.
        Keep blocks short: other processes cannot write meanwhile.
        """
        conn = self._conn
        depth = self._depth
        if self.read_only:
            raise LabelStoreError(
                "the label store was opened read-only",
                path=self.path,
                hint="open it without read_only to write",
            )
        with self._translate():
            conn.execute("BEGIN IMMEDIATE" if depth == 0 else f"SAVEPOINT sp{depth}")
        self._depth = depth + 1
        try:
            yield
        except BaseException as err:
            self._depth = depth
            self._roll_back(depth)
            if isinstance(err, sqlite3.Error):
                raise self._error(err) from err
            raise
        self._depth = depth
        try:
            conn.execute("COMMIT" if depth == 0 else f"RELEASE sp{depth}")
        except sqlite3.Error as err:
            # A failed COMMIT (disk full, I/O error) can leave the transaction open: close it, so
            # the store stays usable, and nothing of the block is half written.
            self._roll_back(depth)
            raise self._error(err) from err

    def _roll_back(self, depth: int) -> None:
        conn = self._conn
        if not conn.in_transaction:
            return  # SQLite already rolled the transaction back
        if depth == 0:
            conn.execute("ROLLBACK")
        else:
            conn.execute(f"ROLLBACK TO sp{depth}")
            conn.execute(f"RELEASE sp{depth}")

    def _error(self, err: sqlite3.Error) -> LabelStoreError:
        return LabelStoreError(
            f"the label store refused the operation ({err}); nothing of it was written",
            path=self.path,
            hint="if another program holds the store, retry when it is done",
        )

    @contextmanager
    def _translate(self) -> Iterator[None]:
        try:
            yield
        except sqlite3.Error as err:
            raise LabelStoreError(
                f"the label store refused the operation ({err})",
                path=self.path,
                hint="if another program holds the store, retry when it is done",
            ) from err

    # -- logs ------------------------------------------------------------------------------------

    def _ensure_log(self, sha256: str) -> None:
        self._conn.execute(
            "INSERT OR IGNORE INTO logs (sha256, first_seen_at) VALUES (?, ?)", (sha256, now_iso())
        )

    def register_log(self, log: Log | LogInfo) -> str:
        """Record a log's metadata: size, format, topic and the first path it was seen at.

        Facts already recorded are kept (the first path stays the first); unknown ones are filled
        in. Reads no pings: the log's bytes are hashed, once.

        Args:
            log: An opened log (from :func:`sonarlab.open_log`) or its :class:`~sonarlab.LogInfo`.

        Returns:
            The log's SHA-256.
        """
        from sonarlab.types import LogInfo  # noqa: PLC0415 - cheap, but keeps the import graph flat

        if isinstance(log, LogInfo):
            sha, size, fmt, where = log.sha256, log.size_bytes, log.format, log.path
            topic = log.topics[0].name if len(log.topics) == 1 else None
        else:
            sha, fmt, topic, where = log.sha256(), log.format, log.topic, str(log.path)
            size = (
                log.path.stat().st_size
                if log.path.is_file()
                else sum(p.stat().st_size for p in log.path.rglob("*") if p.is_file())
            )
        with self.atomic():
            self.record_log(sha, size, fmt, topic, str(Path(where).resolve()), now_iso())
        return sha

    def record_log(
        self,
        sha256: str,
        size_bytes: int | None,
        fmt: str | None,
        topic: str | None,
        first_path: str | None,
        first_seen_at: str,
    ) -> None:
        """Record a log's metadata, keeping the facts already recorded (restoring an exported history).

        Args:
            sha256: The log's SHA-256 (hex, lowercase).
            size_bytes: Its size, if known.
            fmt: Its format name, if known.
            topic: The topic its pings were read from, if known.
            first_path: The first path it was seen at, if known.
            first_seen_at: When it was first seen (ISO 8601 UTC text).
        """
        with self.atomic():
            self._conn.execute(
                "INSERT INTO logs (sha256, size_bytes, format, topic, first_path, first_seen_at) "
                "VALUES (?, ?, ?, ?, ?, ?) ON CONFLICT (sha256) DO UPDATE SET "
                "size_bytes = coalesce(size_bytes, excluded.size_bytes), "
                "format = coalesce(format, excluded.format), "
                "topic = coalesce(topic, excluded.topic), "
                "first_path = coalesce(first_path, excluded.first_path)",
                (sha256, size_bytes, fmt, topic, first_path, first_seen_at),
            )

    def logs(self) -> pd.DataFrame:
        """The logs the store knows, one row each, in the order they were first seen.

        Columns: ``sha256``, ``size_bytes``, ``format``, ``topic``, ``first_path``,
        ``first_seen_at``.
        """
        import pandas as pd  # noqa: PLC0415

        rows = self._conn.execute(
            "SELECT sha256, size_bytes, format, topic, first_path, first_seen_at FROM logs "
            "ORDER BY first_seen_at, sha256"
        ).fetchall()
        columns = ["sha256", "size_bytes", "format", "topic", "first_path", "first_seen_at"]
        frame = pd.DataFrame([tuple(r) for r in rows], columns=columns, dtype=object)
        frame["size_bytes"] = pd.array(frame["size_bytes"].tolist(), dtype="Int64")
        return frame

    def known_log(self, sha256: str) -> bool:
        """Whether the store has seen the log with this SHA-256."""
        row = self._conn.execute("SELECT 1 FROM logs WHERE sha256 = ?", (sha256,)).fetchone()
        return row is not None

    # -- writing ---------------------------------------------------------------------------------

    def add(
        self,
        log_sha256: str,
        t_ns: int,
        *,
        kind: Kind | None = None,
        pipe_angle_rad: float | None = None,
        side: Side | None = None,
        annotator: str | None = None,
        label_set: str = "default",
        source: Source = "manual",
        confidence: float | None = None,
        note: str | None = None,
        scan_index: int | None = None,
        t_start_ns: int | None = None,
        t_end_ns: int | None = None,
        reason: str | None = None,
    ) -> int:
        """Label the scan of a log that holds ``t_ns``; the new revision supersedes its current one.

        Args:
            log_sha256: The log's SHA-256 (hex); a log seen for the first time is registered.
            t_ns: A time inside the scan (ns since the Unix epoch).
            kind: ``pipe_angle``, ``side_only``, ``absent`` or ``unusable``; inferred from
                ``pipe_angle_rad`` or ``side`` when None.
            pipe_angle_rad: The pipe centre's angle in the scan plane, radians in [-pi, pi],
                sonar-axis convention (0 = sonar axis, positive = starboard).
            side: ``left``, ``right`` or ``center``; for a ``pipe_angle`` label, taken from the
                angle's sign when None (> 0 right, < 0 left, 0 center).
            annotator: Who labelled it; default ``$USER`` or ``unknown``.
            label_set: The campaign or annotator pass the label belongs to.
            source: ``manual``, ``import``, ``simulator`` or ``model``.
            confidence: The annotator's confidence in [0, 1].
            note: Free text.
            scan_index: The scan's index as seen when labelling (for display only).
            t_start_ns: First ping time of the scan as seen when labelling.
            t_end_ns: Last ping time of the scan as seen when labelling.
            reason: Why a scan is ``unusable`` (or any label's justification).

        Returns:
            The new revision's id.

        Raises:
            LabelStoreError: a value is malformed or contradicts another, or ``t_ns`` matches
                the chains of two different scans.
        """
        revision = check_revision(
            log_sha256,
            t_ns,
            kind=kind,
            pipe_angle_rad=pipe_angle_rad,
            side=side,
            annotator=annotator,
            label_set=label_set,
            source=source,
            confidence=confidence,
            note=note,
            scan_index=scan_index,
            t_start_ns=t_start_ns,
            t_end_ns=t_end_ns,
            reason=reason,
        )
        with self.atomic():
            return self.append(revision)

    def retract(
        self,
        log_sha256: str,
        t_ns: int,
        *,
        label_set: str = "default",
        annotator: str | None = None,
        note: str | None = None,
    ) -> int:
        """Withdraw the current label of the scan holding ``t_ns``: the scan becomes unlabelled.

        The retraction is a revision of its own; the label stays in the history, and a later
        :meth:`add` labels the scan again.

        Returns:
            The retraction's revision id.

        Raises:
            LabelStoreError: the scan has no current label in ``label_set``.
        """
        probe = check_revision(log_sha256, t_ns, kind="absent", annotator=annotator, label_set=label_set)
        with self.atomic():
            head = self._head(probe.log_sha256, probe.label_set, probe.t_ns, None, None)
            if head is None or head["retracted"]:
                raise LabelStoreError(
                    f"no current label at t_ns = {probe.t_ns} in label set {probe.label_set!r} of log "
                    f"{probe.log_sha256[:12]}",
                    hint="see `sonarlab label list` for the labelled scans",
                )
            retraction = Revision(
                log_sha256=probe.log_sha256,
                label_set=probe.label_set,
                t_ns=int(head["t_ns"]),
                kind=None,
                pipe_angle_rad=None,
                side=None,
                confidence=None,
                annotator=probe.annotator,
                source="manual",
                note=clean_text("note", note, required=False),
                reason=None,
                scan_index=head["scan_index"],
                t_start_ns=head["t_start_ns"],
                t_end_ns=head["t_end_ns"],
                retracted=True,
            )
            return self._insert(retraction, supersedes=int(head["id"]))

    # -- the revision API (what imports of labels and histories build on) ------------------------

    def append(self, revision: Revision) -> int:
        """Add a checked revision at the head of its scan's chain, by the store's rule.

        :meth:`add` is this with the checks of :func:`check_revision`; an import checks its rows
        first, then appends them in one :meth:`atomic` block.

        Returns:
            The new revision's id.

        Raises:
            LabelStoreError: its time matches the chains of two different scans.
        """
        with self.atomic():
            return self._append(revision)

    def append_after(self, revision: Revision, supersedes: int | None) -> int:
        """Add a checked revision that supersedes a given revision (None: a new chain).

        For restoring an exported history, whose links are given, not found by time.

        Returns:
            The new revision's id.

        Raises:
            LabelStoreError: ``supersedes`` is not a revision of the store, or already superseded.
        """
        with self.atomic():
            self._ensure_log(revision.log_sha256)
            return self._insert(revision, supersedes=supersedes)

    def head_of(self, revision: Revision) -> dict[str, Any] | None:
        """The head (newest revision) of the chain that ``revision`` would join, or None.

        Returns:
            Its ``annotations`` columns, ``id`` among them.

        Raises:
            LabelStoreError: its time matches the chains of two different scans.
        """
        with self._translate():
            head = self._head_of(revision)
        return None if head is None else dict(head)

    def chain_head(self, revision_id: int) -> int:
        """The id of the newest revision of the chain through ``revision_id`` (itself if newest)."""
        rid = revision_id
        with self._translate():
            while True:
                row = self._conn.execute("SELECT id FROM annotations WHERE supersedes = ?", (rid,)).fetchone()
                if row is None:
                    return rid
                rid = int(row[0])

    def find_revision(self, revision: Revision) -> int | None:
        """The id of a stored revision equal to ``revision`` in every field (time and tool too)."""
        values = [getattr(revision, name) for name in REVISION_FIELDS]
        values[REVISION_FIELDS.index("retracted")] = int(revision.retracted)
        where = " AND ".join(f"{name} IS ?" for name in REVISION_FIELDS)
        query = f"SELECT id FROM annotations WHERE {where} ORDER BY id LIMIT 1"  # noqa: S608 - fixed names
        with self._translate():
            row = self._conn.execute(query, values).fetchone()
        return None if row is None else int(row[0])

    def _append(self, revision: Revision) -> int:
        """Insert a revision at the head of its scan's chain (call inside :meth:`atomic`)."""
        self._ensure_log(revision.log_sha256)
        head = self._head_of(revision)
        if head is None:
            return self._insert(revision, supersedes=None)
        if revision.t_start_ns is None and head["t_start_ns"] is not None:
            revision = replace(
                revision,
                scan_index=head["scan_index"] if revision.scan_index is None else revision.scan_index,
                t_start_ns=head["t_start_ns"],
                t_end_ns=head["t_end_ns"],
            )
        return self._insert(revision, supersedes=int(head["id"]))

    def _head_of(self, revision: Revision) -> sqlite3.Row | None:
        """The head of the chain ``revision`` joins, by its time and bounds."""
        return self._head(
            revision.log_sha256, revision.label_set, revision.t_ns, revision.t_start_ns, revision.t_end_ns
        )

    def _head(
        self, sha256: str, label_set: str, t_ns: int, t_start_ns: int | None, t_end_ns: int | None
    ) -> sqlite3.Row | None:
        """The head of the chain a revision at ``t_ns`` joins (see the module docstring)."""
        heads = (
            "SELECT * FROM annotations AS a WHERE a.log_sha256 = ? AND a.label_set = ? "
            "AND NOT EXISTS (SELECT 1 FROM annotations AS b WHERE b.supersedes = a.id) "
        )
        span = self._conn.execute(
            "SELECT max_span_ns FROM label_spans WHERE log_sha256 = ? AND label_set = ?", (sha256, label_set)
        ).fetchone()
        rows = self._conn.execute(
            heads + "AND a.t_start_ns IS NULL AND a.t_ns = ? ORDER BY a.id", (sha256, label_set, t_ns)
        ).fetchall()
        if span is not None:
            # Bounds that hold t_ns start at most the longest stored span before it.
            rows += self._conn.execute(
                heads + "AND a.t_start_ns BETWEEN ? AND ? AND a.t_end_ns >= ? ORDER BY a.id",
                (sha256, label_set, max(t_ns - int(span[0]), -(2**63)), t_ns, t_ns),
            ).fetchall()
        if not rows and t_start_ns is not None:
            rows = self._conn.execute(
                heads + "AND a.t_ns BETWEEN ? AND ? ORDER BY a.id", (sha256, label_set, t_start_ns, t_end_ns)
            ).fetchall()
        if len(rows) > 1:
            ids = ", ".join(str(r["id"]) for r in rows)
            raise LabelStoreError(
                f"t_ns = {t_ns} matches the labels of {len(rows)} different scans (revisions {ids}) "
                f"in label set {label_set!r}",
                hint="give a t_ns inside one scan only, or label into another label set",
            )
        return rows[0] if rows else None

    def _insert(self, revision: Revision, *, supersedes: int | None) -> int:
        values = [getattr(revision, name) for name in REVISION_FIELDS]
        row = dict(zip(REVISION_FIELDS, values, strict=True))
        row["retracted"] = int(revision.retracted)
        if row["created_at"] is None:
            row["created_at"] = now_iso()
        row["supersedes"] = supersedes
        if self.schema_version >= _HASHED_SCHEMA:
            previous = None
            if supersedes is not None:
                found = self._conn.execute(
                    "SELECT revision_sha256 FROM annotations AS a WHERE id = ? "
                    "AND NOT EXISTS (SELECT 1 FROM annotations AS b WHERE b.supersedes = a.id)",
                    (supersedes,),
                ).fetchone()
                if found is None:
                    raise LabelStoreError(
                        f"revision {supersedes} is not the newest of its chain, or not in the store",
                        path=self.path,
                        hint="a revision supersedes the head of its chain",
                    )
                previous = found[0]
            row["revision_sha256"] = revision_sha256(row, previous)
        names = list(row)
        cursor = self._conn.execute(
            # The column names are the dataclass's own fields; every value is bound with ?.
            f"INSERT INTO annotations ({', '.join(names)}) VALUES ({', '.join('?' * len(names))})",  # noqa: S608
            [row[n] for n in names],
        )
        assert cursor.lastrowid is not None
        return int(cursor.lastrowid)

    # -- reading ---------------------------------------------------------------------------------

    def _rows(self, where: str, params: Sequence[object], order: str = "a.id") -> list[dict[str, Any]]:
        # ``where`` and ``order`` are built here from fixed text; values are bound with ?.
        query = f"SELECT * FROM annotations AS a WHERE {where} ORDER BY {order}"  # noqa: S608
        with self._translate():
            return [dict(r) for r in self._conn.execute(query, params)]

    def labels(self, log_sha256: str | None, label_set: str | None = None) -> pd.DataFrame:
        """The current labels of a log, one row per labelled scan and label set.

        Args:
            log_sha256: The log's SHA-256; None for every log in the store.
            label_set: Only this label set; None for all of them (see the ``label_set`` column).

        Returns:
            A frame with the columns of :data:`LABEL_COLUMNS`: ``revision`` (int64),
            ``log_sha256``, ``t_ns`` (int64), ``scan_index``, ``t_start_ns``, ``t_end_ns``
            (nullable Int64), ``kind``, ``pipe_angle_rad`` (float, NaN when none), ``side`` (None
            when none), ``confidence`` (float, NaN when none), ``annotator``, ``label_set``,
            ``source``, ``created_at`` (ISO 8601 UTC text), ``note``, ``reason``; sorted by log,
            label set and time. Retracted scans have no row.
        """
        where = "a.retracted = 0 AND NOT EXISTS (SELECT 1 FROM annotations AS b WHERE b.supersedes = a.id)"
        params: list[object] = []
        if log_sha256 is not None:
            where += " AND a.log_sha256 = ?"
            params.append(log_sha256.lower())
        if label_set is not None:
            where += " AND a.label_set = ?"
            params.append(label_set)
        rows = self._rows(where, params, "a.log_sha256, a.label_set, a.t_ns, a.id")
        return _frame(rows, LABEL_COLUMNS)

    def label_sets(self, log_sha256: str | None = None) -> list[str]:
        """Names of the label sets that hold any revision (of one log, or of all), sorted."""
        if log_sha256 is None:
            cursor = self._conn.execute("SELECT DISTINCT label_set FROM annotations")
        else:
            cursor = self._conn.execute(
                "SELECT DISTINCT label_set FROM annotations WHERE log_sha256 = ?", (log_sha256.lower(),)
            )
        return sorted(str(r[0]) for r in cursor)

    def history(self, log_sha256: str, t_ns: int, label_set: str | None = None) -> pd.DataFrame:
        """Every revision of the chains of the scan holding ``t_ns``, oldest first.

        A chain belongs to the scan when any of its revisions matches ``t_ns`` (its stored bounds
        contain it, or, without bounds, its ``t_ns`` equals it).

        Returns:
            A frame with the columns of :data:`HISTORY_COLUMNS`: those of :meth:`labels` plus
            ``supersedes`` (nullable Int64), ``retracted`` (bool), ``tool``, ``tool_version``;
            sorted by label set, then revision.
        """
        where = "a.log_sha256 = ?"
        params: list[object] = [log_sha256.lower()]
        if label_set is not None:
            where += " AND a.label_set = ?"
            params.append(label_set)
        rows = self._rows(where, params, "a.label_set, a.id")
        chain_of = chains(rows)
        wanted = {
            chain_of[r["id"]]
            for r in rows
            if (r["t_start_ns"] is not None and r["t_start_ns"] <= t_ns <= r["t_end_ns"])
            or (r["t_start_ns"] is None and r["t_ns"] == t_ns)
        }
        picked = [r for r in rows if chain_of[r["id"]] in wanted]
        return _frame(picked, HISTORY_COLUMNS)

    def revisions(self) -> list[dict[str, Any]]:
        """Every revision in the store, oldest first, as dicts of the ``annotations`` columns."""
        return self._rows("1", ())

    def snapshot(self) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        """The logs and every revision as of one moment (one read transaction), oldest first."""
        conn = self._conn
        own = not conn.in_transaction  # inside atomic(), its transaction is the moment
        with self._translate():
            if own:
                conn.execute("BEGIN")
            try:
                logs = [dict(r) for r in conn.execute("SELECT * FROM logs ORDER BY first_seen_at, sha256")]
                revisions = [dict(r) for r in conn.execute("SELECT * FROM annotations ORDER BY id")]
            finally:
                if own:
                    conn.execute("COMMIT")
        return logs, revisions

    # -- integrity -------------------------------------------------------------------------------

    def head_sha256(self) -> str:
        """One hash of the whole history: it changes when any revision is added, rewritten or removed.

        Evaluations and reports record it, so a result can be traced to the exact state of the
        store it was computed from (see :func:`~sonarlab.labels.revision.head_sha256`). A store of
        a schema before revision hashes (opened read-only) is hashed as it would be migrated.
        """
        if self.schema_version >= _HASHED_SCHEMA:
            with self._translate():
                pairs = self._conn.execute(
                    "SELECT id, revision_sha256 FROM annotations ORDER BY id"
                ).fetchall()
            return head_sha256((int(rid), sha) for rid, sha in pairs)
        return head_sha256((int(r["id"]), sha) for r, sha, _ in _recomputed(self.revisions()))

    def verify(self) -> Verification:
        """Check every revision against its hash, every chain's links, and that none is missing.

        A revision rewritten in place (``INSERT OR REPLACE`` through any SQLite client) no longer
        matches its hash; one that was removed leaves a gap in the ids (they are never reused) or
        a revision superseding nothing. Reads only; a store opened read-only can be verified.

        Returns:
            What was checked, the store's head hash, and each revision that does not match, the
            first one first.
        """
        problems: list[tuple[int, str]] = []
        if self.schema_version < _HASHED_SCHEMA:
            raise LabelStoreError(
                f"the label store has schema version {self.schema_version}, from before revision hashes",
                path=self.path,
                hint="open it once for writing (`sonarlab label import`, or LabelStore(path)) to add them",
            )
        with self._translate():
            rows = self.revisions()
            sequence = self._conn.execute(
                "SELECT seq FROM sqlite_sequence WHERE name = 'annotations'"
            ).fetchone()
        ids = {int(r["id"]) for r in rows}
        for r, expected, parent_ok in _recomputed(rows):
            rid = int(r["id"])
            if not parent_ok:
                problems.append(
                    (rid, f"revision {rid} supersedes revision {r['supersedes']}, which is not in the store")
                )
            elif r.get("revision_sha256") != expected:
                problems.append(
                    (
                        rid,
                        (
                            f"revision {rid} does not match its hash: it, or the revision it "
                            "supersedes, was changed after it was written"
                        ),
                    )
                )
        last = max([int(sequence[0]) if sequence and sequence[0] is not None else 0, *ids], default=0)
        gone = sorted(set(range(1, last + 1)) - ids)
        for rid in gone:
            problems.append((rid, f"revision {rid} is missing: it was removed after it was written"))
        problems.sort()
        heads = {int(r["id"]) for r in rows} - {
            int(r["supersedes"]) for r in rows if r["supersedes"] is not None
        }
        return Verification(
            path=str(self.path),
            n_revisions=len(rows),
            n_chains=len(heads),
            head_sha256=head_sha256((int(r["id"]), r.get("revision_sha256")) for r in rows),
            problems=tuple(text for _, text in problems),
            first_bad=problems[0][0] if problems else None,
        )

    # -- import and export -----------------------------------------------------------------------

    def import_csv(
        self,
        path: str | os.PathLike[str],
        *,
        log: Log | None = None,
        label_set: str | None = None,
        skip_bad: bool = False,
        annotator: str | None = None,
        half_angle_rad: float | None = None,
    ) -> ImportReport:
        """Import labels from a CSV file: one row per scan, or a whole history from :meth:`export_csv`.

        See :func:`sonarlab.labels.transfer.import_csv` for the format, the arguments and the
        checks.
        """
        from sonarlab.labels.transfer import import_csv  # noqa: PLC0415

        return import_csv(
            self,
            path,
            log=log,
            label_set=label_set,
            skip_bad=skip_bad,
            annotator=annotator,
            half_angle_rad=half_angle_rad,
        )

    def export_csv(self, path: str | os.PathLike[str]) -> int:
        """Write every revision and the logs' metadata to CSV, losslessly; returns the rows written."""
        from sonarlab.labels.transfer import export_csv  # noqa: PLC0415

        return export_csv(self, path)

    def import_json(self, path: str | os.PathLike[str], *, skip_bad: bool = False) -> ImportReport:
        """Import a history written by :meth:`export_json` (logs, revisions and their links).

        See :func:`sonarlab.labels.transfer.import_json`; ``skip_bad`` imports the good entries
        and reports the bad ones instead of refusing the file.
        """
        from sonarlab.labels.transfer import import_json  # noqa: PLC0415

        return import_json(self, path, skip_bad=skip_bad)

    def export_json(self, path: str | os.PathLike[str]) -> int:
        """Write the logs and every revision to JSON, losslessly; returns the revisions written."""
        from sonarlab.labels.transfer import export_json  # noqa: PLC0415

        return export_json(self, path)


def _connect(uri: str, timeout_s: float) -> sqlite3.Connection:
    conn = sqlite3.connect(uri, uri=True, timeout=timeout_s, isolation_level=None)
    conn.row_factory = sqlite3.Row
    return conn


def _open_read_only(path: Path, timeout_s: float) -> sqlite3.Connection:
    """A read-only connection to a store, on a writable folder or a read-only one.

    ``mode=ro`` sees what concurrent writers commit, but a WAL database needs its ``-shm`` file,
    which a read-only file system cannot hold. There, no one can be writing, and the file is
    opened as immutable, unless a ``-wal`` file beside it holds committed labels not yet in the
    main file (a writer that crashed): those would be missed, so that is an error.
    """
    if not path.is_file():
        raise FileNotFoundError(errno.ENOENT, "no label store here", str(path))
    uri = path.resolve().as_uri()
    try:
        conn = _connect(f"{uri}?mode=ro", timeout_s)
        conn.execute("SELECT count(*) FROM sqlite_master").fetchone()
    except sqlite3.DatabaseError as err:
        if not (isinstance(err, sqlite3.OperationalError) and "unable to open" in str(err)):
            raise LabelStoreError(
                f"cannot read the label store ({err})",
                path=path,
                hint="check that the file is a sonarlab label store",
            ) from err
        wal = path.with_name(path.name + "-wal")
        if wal.is_file() and wal.stat().st_size > 0:
            raise LabelStoreError(
                f"cannot read the label store on a read-only folder: {wal.name} beside it holds "
                "labels not yet written into the store itself",
                path=path,
                hint="copy the store with its -wal file to a writable folder and open it there once",
            ) from err
        conn = _connect(f"{uri}?immutable=1", timeout_s)
    return conn


def _use_wal(conn: sqlite3.Connection, path: Path, timeout_s: float) -> None:
    """Switch the store to WAL, waiting for other processes' transactions like any write would.

    SQLite does not call the busy handler for a change of journal mode: while another process
    holds a write transaction (one creating or migrating the store, say) the pragma fails at once
    with "database is locked". It is retried here until ``timeout_s``.
    """
    deadline = time.monotonic() + timeout_s
    delay = 0.002
    while True:
        try:
            conn.execute("PRAGMA journal_mode = WAL")
        except sqlite3.OperationalError as err:
            if "locked" not in str(err) and "busy" not in str(err):
                raise
            if time.monotonic() >= deadline:
                raise LabelStoreError(
                    f"the label store stayed locked by another program for {timeout_s:g} s",
                    path=path,
                    hint="retry when the other program (an import, an annotator) is done",
                ) from err
            time.sleep(delay)
            delay = min(2 * delay, 0.1)
        else:
            return


@dataclass(frozen=True, slots=True)
class Verification:
    """What :meth:`LabelStore.verify` found.

    Attributes:
        path: The store.
        n_revisions: Revisions checked.
        n_chains: Chains (scans and label sets) they form.
        head_sha256: The store's head hash (:meth:`LabelStore.head_sha256`).
        problems: One sentence per revision that does not match, in id order.
        first_bad: The id of the first revision that does not match; None when all do.
    """

    path: str
    n_revisions: int
    n_chains: int
    head_sha256: str
    problems: tuple[str, ...]
    first_bad: int | None

    @property
    def ok(self) -> bool:
        """Whether every revision matches its hash and every chain is whole."""
        return self.first_bad is None


def _recomputed(rows: Sequence[Mapping[str, Any]]) -> Iterator[tuple[Mapping[str, Any], str, bool]]:
    """Each revision (in id order), the hash it should have, and whether its parent exists.

    The hash is computed from the revision's content and its parent's *stored* hash (a parent
    without one, in an old store, by its recomputed hash), so a rewritten revision is named
    itself, not every revision after it.
    """
    stored: dict[int, str | None] = {}
    for r in sorted(rows, key=lambda r: int(r["id"])):
        parent = r["supersedes"]
        parent_ok = parent is None or int(parent) in stored
        previous = None if parent is None else stored.get(int(parent))
        expected = revision_sha256(r, previous)
        stored[int(r["id"])] = r.get("revision_sha256") or expected
        yield r, expected, parent_ok


def chains(rows: Sequence[Mapping[str, Any]]) -> dict[int, int]:
    """Map each revision id to the id of its chain's first revision (links by ``supersedes``)."""
    root: dict[int, int] = {}
    for r in sorted(rows, key=lambda r: int(r["id"])):
        parent = r["supersedes"]
        root[int(r["id"])] = root.get(int(parent), int(parent)) if parent is not None else int(r["id"])
    return root


def _frame(rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> pd.DataFrame:
    """Revisions as a frame with the dtypes the store promises."""
    import pandas as pd  # noqa: PLC0415

    data: dict[str, Any] = {}
    for name in columns:
        key = "id" if name == "revision" else name
        values = [r.get(key) for r in rows]  # .get: a store of an older schema read as it is
        if name in ("revision", "t_ns"):
            data[name] = np.array(values, dtype=np.int64)
        elif name in _INT_COLUMNS:
            data[name] = pd.array(values, dtype="Int64")
        elif name in _FLOAT_COLUMNS:
            data[name] = np.array([math.nan if v is None else v for v in values], dtype=np.float64)
        elif name == "retracted":
            data[name] = np.array([bool(v) for v in values], dtype=bool)
        else:
            data[name] = pd.Series(values, dtype=object)
    frame = pd.DataFrame(data, columns=list(columns))
    if "side" in data and "kind" in data:
        # Stores of schema 1 may hold pipe_angle labels without a side: fill it from the sign.
        missing = frame["side"].isna() & (frame["kind"] == "pipe_angle")
        if missing.any():
            frame.loc[missing, "side"] = [side_of(a) for a in frame.loc[missing, "pipe_angle_rad"]]
    return frame

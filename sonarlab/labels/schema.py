"""The label store's SQLite schema, as numbered migrations recorded in the database.

A migration is applied once, in order, inside one transaction, and recorded in
``schema_migrations`` with the time and the sonarlab version that applied it. A migration is
never edited once released: a change of schema is a new migration at the end of
:data:`MIGRATIONS`. A store whose recorded version is newer than :data:`SCHEMA_VERSION` was
written by a newer sonarlab; it is refused with a clear error, never rewritten.

Version 1 holds the logs and the revisions of labels. Version 2 adds the ``reason`` of a label
and makes the revisions append-only in the database itself (triggers refuse ``UPDATE`` and
``DELETE``). Version 3 adds indexes, and a table of the longest scan per log and label set
(kept by a trigger), so that finding a scan's chain does not read every revision of the log.
Version 4 makes the history tamper-evident: each revision stores ``revision_sha256``, a hash of
its content and of the hash of the revision it supersedes
(:func:`~sonarlab.labels.revision.revision_sha256`); the migration fills it for the revisions
already stored, and a trigger refuses a new revision without one. The triggers of version 2 stop
``UPDATE`` and ``DELETE``, but not ``INSERT OR REPLACE`` from another SQLite client; a revision
rewritten that way no longer matches its hash, which ``sonarlab label verify`` finds.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Final

from sonarlab._version import __version__
from sonarlab.errors import LabelStoreError
from sonarlab.labels.revision import revision_sha256

__all__ = [
    "APPLICATION_ID",
    "MIGRATIONS",
    "SCHEMA_VERSION",
    "Migration",
    "check_readable",
    "migrate",
    "now_iso",
    "schema_version",
]

APPLICATION_ID: Final = 0x534F4E4C
"""``PRAGMA application_id`` of a sonarlab label store ("SONL")."""


@dataclass(frozen=True, slots=True)
class Migration:
    """One step of the schema.

    Attributes:
        version: The schema version the step leads to (1, 2, ...).
        name: What it does, recorded in the database.
        statements: SQL statements run in order, inside the migration's transaction.
        fill: Run after the statements, in the same transaction, for what SQL alone cannot do.
    """

    version: int
    name: str
    statements: tuple[str, ...]
    fill: Callable[[sqlite3.Connection], None] | None = None


_NO_UPDATE_TRIGGER: Final = """
CREATE TRIGGER annotations_no_update BEFORE UPDATE ON annotations
BEGIN
    SELECT RAISE(ABORT, 'label revisions are append-only: add a new revision instead');
END
"""


def _fill_revision_hashes(conn: sqlite3.Connection) -> None:
    """Hash the revisions already stored, oldest first (a revision's hash needs its parent's)."""
    conn.execute("DROP TRIGGER annotations_no_update")
    hashes: dict[int, str] = {}
    cursor = conn.execute("SELECT * FROM annotations ORDER BY id")
    names = [d[0] for d in cursor.description]
    for values in cursor.fetchall():
        row = dict(zip(names, values, strict=True))
        parent = row["supersedes"]
        sha = revision_sha256(row, None if parent is None else hashes.get(int(parent)))
        hashes[int(row["id"])] = sha
        conn.execute("UPDATE annotations SET revision_sha256 = ? WHERE id = ?", (sha, row["id"]))
    conn.execute(_NO_UPDATE_TRIGGER)


MIGRATIONS: Final[tuple[Migration, ...]] = (
    Migration(
        1,
        "logs and label revisions",
        (
            """
            CREATE TABLE logs (
                sha256 TEXT PRIMARY KEY CHECK (length(sha256) = 64),
                size_bytes INTEGER,
                format TEXT,
                topic TEXT,
                first_path TEXT,
                first_seen_at TEXT NOT NULL
            )
            """,
            """
            CREATE TABLE annotations (
                id INTEGER PRIMARY KEY AUTOINCREMENT,
                log_sha256 TEXT NOT NULL REFERENCES logs (sha256),
                label_set TEXT NOT NULL,
                t_ns INTEGER NOT NULL,
                scan_index INTEGER,
                t_start_ns INTEGER,
                t_end_ns INTEGER,
                kind TEXT CHECK (kind IN ('pipe_angle', 'side_only', 'absent', 'unusable')),
                pipe_angle_rad REAL,
                side TEXT CHECK (side IN ('left', 'right', 'center')),
                confidence REAL,
                annotator TEXT NOT NULL,
                source TEXT NOT NULL CHECK (source IN ('manual', 'import', 'simulator', 'model')),
                tool TEXT NOT NULL,
                tool_version TEXT NOT NULL,
                created_at TEXT NOT NULL,
                supersedes INTEGER UNIQUE REFERENCES annotations (id),
                retracted INTEGER NOT NULL DEFAULT 0 CHECK (retracted IN (0, 1)),
                note TEXT,
                CHECK (retracted = 1 OR kind IS NOT NULL)
            )
            """,
            "CREATE INDEX annotations_scan ON annotations (log_sha256, label_set, t_ns)",
        ),
    ),
    Migration(
        2,
        "reason of a label; revisions append-only",
        (
            "ALTER TABLE annotations ADD COLUMN reason TEXT",
            """
            CREATE TRIGGER annotations_no_update BEFORE UPDATE ON annotations
            BEGIN
                SELECT RAISE(ABORT, 'label revisions are append-only: add a new revision instead');
            END
            """,
            """
            CREATE TRIGGER annotations_no_delete BEFORE DELETE ON annotations
            BEGIN
                SELECT RAISE(ABORT, 'label revisions are append-only: retract the label instead');
            END
            """,
        ),
    ),
    Migration(
        3,
        "indexes for finding a scan's chain and a known revision",
        (
            "CREATE INDEX annotations_bounds ON annotations (log_sha256, label_set, t_start_ns)",
            "CREATE INDEX annotations_created ON annotations (created_at)",
            # The longest scan of each log and label set bounds the search for the chain holding
            # a time to a window of the index; a trigger keeps it as revisions arrive.
            """
            CREATE TABLE label_spans (
                log_sha256 TEXT NOT NULL,
                label_set TEXT NOT NULL,
                max_span_ns INTEGER NOT NULL,
                PRIMARY KEY (log_sha256, label_set)
            )
            """,
            """
            INSERT INTO label_spans (log_sha256, label_set, max_span_ns)
            SELECT log_sha256, label_set, max(t_end_ns - t_start_ns) FROM annotations
            WHERE t_start_ns IS NOT NULL GROUP BY log_sha256, label_set
            """,
            """
            CREATE TRIGGER annotations_span AFTER INSERT ON annotations
            WHEN NEW.t_start_ns IS NOT NULL
            BEGIN
                INSERT INTO label_spans (log_sha256, label_set, max_span_ns)
                VALUES (NEW.log_sha256, NEW.label_set, NEW.t_end_ns - NEW.t_start_ns)
                ON CONFLICT (log_sha256, label_set)
                DO UPDATE SET max_span_ns = max(max_span_ns, excluded.max_span_ns);
            END
            """,
        ),
    ),
    Migration(
        4,
        "revision hashes: tamper-evident history",
        (
            "ALTER TABLE annotations ADD COLUMN revision_sha256 TEXT",
            """
            CREATE TRIGGER annotations_hashed BEFORE INSERT ON annotations
            WHEN NEW.revision_sha256 IS NULL OR length(NEW.revision_sha256) != 64
            BEGIN
                SELECT RAISE(ABORT, 'a label revision needs its revision_sha256: write it with sonarlab');
            END
            """,
        ),
        _fill_revision_hashes,
    ),
)

SCHEMA_VERSION: Final = MIGRATIONS[-1].version
"""The schema version this sonarlab writes."""

_MIGRATIONS_TABLE = """
CREATE TABLE IF NOT EXISTS schema_migrations (
    version INTEGER PRIMARY KEY,
    name TEXT NOT NULL,
    applied_at TEXT NOT NULL,
    sonarlab_version TEXT NOT NULL
)
"""


def now_iso() -> str:
    """The current UTC time in ISO 8601 with microseconds and a ``Z``."""
    return datetime.now(UTC).isoformat(timespec="microseconds").replace("+00:00", "Z")


def _newer_schema(current: int, path: str) -> LabelStoreError:
    return LabelStoreError(
        f"the label store has schema version {current}, newer than this sonarlab's "
        f"{SCHEMA_VERSION} (sonarlab {__version__})",
        path=path,
        hint="upgrade sonarlab to open it; the store was left untouched",
    )


def schema_version(conn: sqlite3.Connection) -> int:
    """The schema version recorded in a store (0 for an empty database)."""
    row = conn.execute(
        "SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name = 'schema_migrations'"
    ).fetchone()
    if not row[0]:
        return 0
    found = conn.execute("SELECT max(version) FROM schema_migrations").fetchone()[0]
    return int(found or 0)


def check_readable(conn: sqlite3.Connection, path: str) -> int:
    """Check, without writing, that a database is a label store this sonarlab can read.

    Returns:
        Its schema version (older ones are read as they are).

    Raises:
        LabelStoreError: not a label store, or one of a newer schema.
    """
    app = conn.execute("PRAGMA application_id").fetchone()[0]
    current = schema_version(conn)
    if current == 0 or app != APPLICATION_ID:
        raise LabelStoreError(
            "the database is not a sonarlab label store",
            path=path,
            hint="give --store (--labels) an existing label store",
        )
    if current > SCHEMA_VERSION:
        raise _newer_schema(current, path)
    return current


def migrate(conn: sqlite3.Connection, path: str, *, upto: int = SCHEMA_VERSION) -> int:
    """Bring a store's schema to version ``upto``, applying the missing migrations in order.

    The connection must be in autocommit mode (``isolation_level=None``); the check and the
    migrations run in one ``BEGIN IMMEDIATE`` transaction, so two processes opening a new store
    at once migrate it once.

    Args:
        conn: An open connection to the store.
        path: The store's path, for messages.
        upto: The version to reach (tests build old stores with it).

    Returns:
        The schema version after migrating.

    Raises:
        LabelStoreError: the database belongs to another application, is not a label store, or
            was written by a newer sonarlab.
    """
    conn.execute("BEGIN IMMEDIATE")
    try:
        app = conn.execute("PRAGMA application_id").fetchone()[0]
        current = schema_version(conn)
        if current == 0:
            tables = conn.execute("SELECT count(*) FROM sqlite_master WHERE type = 'table'").fetchone()[0]
            if app not in (0, APPLICATION_ID) or tables:
                raise LabelStoreError(
                    "the database is not a sonarlab label store (it holds other tables)",
                    path=path,
                    hint="give --store a new file name or an existing label store",
                )
        elif app != APPLICATION_ID:
            raise LabelStoreError("the database is not a sonarlab label store", path=path)
        if current > SCHEMA_VERSION:
            raise _newer_schema(current, path)
        if current < upto:
            conn.execute(_MIGRATIONS_TABLE)
            conn.execute(f"PRAGMA application_id = {APPLICATION_ID}")
            for step in MIGRATIONS:
                if current < step.version <= upto:
                    for statement in step.statements:
                        conn.execute(statement)
                    if step.fill is not None:
                        step.fill(conn)
                    conn.execute(
                        "INSERT INTO schema_migrations (version, name, applied_at, sonarlab_version) "
                        "VALUES (?, ?, ?, ?)",
                        (step.version, step.name, now_iso(), __version__),
                    )
            current = upto
        conn.execute("COMMIT")
    except BaseException:
        conn.execute("ROLLBACK")
        raise
    return current

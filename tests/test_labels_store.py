from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
import signal
import sqlite3
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from sonarlab.errors import LabelStoreError
from sonarlab.labels import HISTORY_COLUMNS, LABEL_COLUMNS, LabelStore
from sonarlab.labels.schema import MIGRATIONS, SCHEMA_VERSION, migrate

SHA = "ab" * 32
OTHER = "cd" * 32


@pytest.fixture
def store(tmp_path: Path) -> Any:
    with LabelStore(tmp_path / "labels.db") as s:
        yield s


def integrity(path: Path) -> str:
    conn = sqlite3.connect(path)
    try:
        return str(conn.execute("PRAGMA integrity_check").fetchone()[0])
    finally:
        conn.close()


# -- adding and reading ------------------------------------------------------------------------


def test_labels_frame_has_the_promised_columns_and_dtypes(store: LabelStore) -> None:
    store.add(SHA, 1_000, pipe_angle_rad=0.25, annotator="ann", scan_index=3, t_start_ns=900, t_end_ns=1_100)
    store.add(SHA, 5_000, kind="absent", annotator="ann", confidence=0.5)
    frame = store.labels(SHA)
    assert tuple(frame.columns) == LABEL_COLUMNS
    assert frame["revision"].dtype == np.int64
    assert frame["t_ns"].dtype == np.int64
    for name in ("scan_index", "t_start_ns", "t_end_ns"):
        assert str(frame[name].dtype) == "Int64"
    assert frame["pipe_angle_rad"].dtype == np.float64
    assert frame["confidence"].dtype == np.float64
    first, second = frame.iloc[0], frame.iloc[1]
    assert first["kind"] == "pipe_angle"
    assert first["side"] == "right"
    assert first["scan_index"] == 3
    assert math.isnan(first["confidence"])
    assert second["kind"] == "absent"
    assert second["side"] is None
    assert pd.isna(second["scan_index"])
    assert math.isnan(second["pipe_angle_rad"])
    assert second["confidence"] == 0.5
    assert first["created_at"].endswith("Z")
    assert first["source"] == "manual"
    assert first["label_set"] == "default"


@pytest.mark.parametrize(
    ("given", "kind", "side"),
    [
        ({"pipe_angle_rad": -0.1}, "pipe_angle", "left"),
        ({"pipe_angle_rad": 0.0}, "pipe_angle", "center"),
        ({"pipe_angle_rad": 0.3, "side": "right"}, "pipe_angle", "right"),
        ({"side": "left"}, "side_only", "left"),
        ({"kind": "unusable", "reason": "bubbles"}, "unusable", None),
    ],
)
def test_kind_and_side_are_inferred(
    store: LabelStore, given: dict[str, Any], kind: str, side: str | None
) -> None:
    store.add(SHA, 10, **given)
    row = store.labels(SHA).iloc[0]
    assert row["kind"] == kind
    assert row["side"] == side


def test_default_annotator_is_the_user(store: LabelStore, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("USER", "marta")
    store.add(SHA, 1, side="left")
    monkeypatch.delenv("USER")
    monkeypatch.delenv("USERNAME", raising=False)
    store.add(OTHER, 1, side="left")
    assert store.labels(SHA)["annotator"].tolist() == ["marta"]
    assert store.labels(OTHER)["annotator"].tolist() == ["unknown"]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"log_sha256": "xyz"}, "64 hexadecimal digits"),
        ({}, "needs a kind, a pipe angle or a side"),
        ({"kind": "pipe"}, "kind must be one of"),
        ({"kind": "pipe_angle"}, "needs pipe_angle_rad"),
        ({"pipe_angle_rad": 4.0}, r"outside \[-pi, pi\]"),
        ({"pipe_angle_rad": math.inf}, "must be finite"),
        ({"pipe_angle_rad": 0.2, "side": "left"}, "contradicts"),
        ({"side": "up"}, "side must be one of"),
        ({"kind": "absent", "pipe_angle_rad": 0.1}, "takes no pipe angle"),
        ({"kind": "absent", "side": "left"}, "takes no side"),
        ({"kind": "side_only"}, "needs a side"),
        ({"side": "left", "confidence": 1.5}, r"confidence must lie in \[0, 1\]"),
        ({"side": "left", "source": "guess"}, "source must be one of"),
        ({"side": "left", "label_set": " "}, "label_set must not be empty"),
        ({"side": "left", "t_start_ns": 0}, "give both t_start_ns and t_end_ns"),
        ({"side": "left", "t_start_ns": 200, "t_end_ns": 300}, "outside its scan's bounds"),
        ({"side": "left", "scan_index": -1}, "must not be negative"),
        ({"side": "left", "t_ns": 1.5}, "t_ns must be an integer"),
        ({"side": "left", "note": "a\x00b"}, "must not hold NUL"),
        ({"side": "left", "annotator": 7}, "annotator must be text"),
    ],
)
def test_bad_labels_are_refused(store: LabelStore, kwargs: dict[str, Any], match: str) -> None:
    args = {"log_sha256": SHA, "t_ns": 100, **kwargs}
    with pytest.raises(LabelStoreError, match=match):
        store.add(args.pop("log_sha256"), args.pop("t_ns"), **args)
    assert store.labels(None).empty


# -- chains ------------------------------------------------------------------------------------


def test_a_new_label_inside_stored_bounds_supersedes_the_old_one(store: LabelStore) -> None:
    first = store.add(SHA, 1_000, pipe_angle_rad=0.1, t_start_ns=900, t_end_ns=1_100, scan_index=4)
    second = store.add(SHA, 1_050, pipe_angle_rad=-0.05)
    other_scan = store.add(SHA, 1_200, pipe_angle_rad=0.2)
    frame = store.labels(SHA)
    assert frame["revision"].tolist() == [second, other_scan]
    row = frame.iloc[0]
    # The correction inherits the scan's bounds, so the chain stays one scan.
    assert (row["t_start_ns"], row["t_end_ns"], row["scan_index"]) == (900, 1_100, 4)
    hist = store.history(SHA, 1_000)
    assert tuple(hist.columns) == HISTORY_COLUMNS
    assert hist["revision"].tolist() == [first, second]
    assert hist["supersedes"].tolist()[1] == first
    assert pd.isna(hist["supersedes"].iloc[0])


def test_without_bounds_only_the_same_time_is_the_same_scan(store: LabelStore) -> None:
    store.add(SHA, 500, side="left")
    store.add(SHA, 501, side="right")
    store.add(SHA, 500, side="right")
    assert store.labels(SHA)["t_ns"].tolist() == [500, 501]
    assert store.labels(SHA)["side"].tolist() == ["right", "right"]
    assert len(store.history(SHA, 500)) == 2


def test_a_label_with_bounds_joins_an_older_label_without_bounds(store: LabelStore) -> None:
    old = store.add(SHA, 1_000, side="left")
    new = store.add(SHA, 950, pipe_angle_rad=-0.3, t_start_ns=900, t_end_ns=1_100)
    assert store.labels(SHA)["revision"].tolist() == [new]
    assert store.history(SHA, 1_000)["revision"].tolist() == [old, new]


def test_a_label_matching_two_scans_is_refused(store: LabelStore) -> None:
    store.add(SHA, 1_000, side="left")
    store.add(SHA, 1_010, side="left")
    with pytest.raises(LabelStoreError, match="matches the labels of 2 different scans"):
        store.add(SHA, 1_005, side="right", t_start_ns=990, t_end_ns=1_020)


def test_label_sets_and_logs_keep_chains_apart(store: LabelStore) -> None:
    store.add(SHA, 100, side="left")
    store.add(SHA, 100, side="right", label_set="second pass")
    store.add(OTHER, 100, kind="absent")
    assert store.label_sets() == ["default", "second pass"]
    assert store.label_sets(OTHER) == ["default"]
    assert len(store.labels(SHA)) == 2
    assert store.labels(SHA, "second pass")["side"].tolist() == ["right"]
    assert len(store.labels(None)) == 3


def test_labels_are_sorted_by_log_label_set_and_time_history_by_label_set_and_revision(
    store: LabelStore,
) -> None:
    store.add(OTHER, 50, kind="absent", label_set="b")
    store.add(SHA, 300, side="left", label_set="b", t_start_ns=250, t_end_ns=350)
    store.add(SHA, 200, side="left", label_set="b")
    store.add(SHA, 300, side="right", label_set="a", t_start_ns=250, t_end_ns=350)
    store.add(SHA, 100, side="right", label_set="b")
    store.add(SHA, 310, side="right", label_set="b")
    table = store.labels(None)
    assert list(zip(table["log_sha256"], table["label_set"], table["t_ns"], strict=True)) == [
        (SHA, "a", 300),
        (SHA, "b", 100),
        (SHA, "b", 200),
        (SHA, "b", 310),
        (OTHER, "b", 50),
    ]
    past = store.history(SHA, 300)
    assert past["label_set"].tolist() == ["a", "b", "b"]
    assert past["revision"].tolist() == [4, 2, 6]


def test_retraction_leaves_the_scan_unlabelled_until_labelled_again(store: LabelStore) -> None:
    first = store.add(SHA, 1_000, pipe_angle_rad=0.1, t_start_ns=900, t_end_ns=1_100)
    gone = store.retract(SHA, 1_050, note="not a pipe")
    assert store.labels(SHA).empty
    with pytest.raises(LabelStoreError, match="no current label"):
        store.retract(SHA, 1_000)
    again = store.add(SHA, 1_010, kind="absent")
    hist = store.history(SHA, 1_000)
    assert hist["revision"].tolist() == [first, gone, again]
    assert hist["retracted"].tolist() == [False, True, False]
    assert hist["supersedes"].tolist()[1:] == [first, gone]
    assert store.labels(SHA)["kind"].tolist() == ["absent"]


def test_retract_needs_a_label(store: LabelStore) -> None:
    with pytest.raises(LabelStoreError, match="no current label at t_ns = 7"):
        store.retract(SHA, 7)


def test_history_is_never_rewritten(store: LabelStore, tmp_path: Path) -> None:
    store.add(SHA, 1, side="left")
    conn = sqlite3.connect(tmp_path / "labels.db")
    with pytest.raises(sqlite3.DatabaseError, match="append-only"):
        conn.execute("UPDATE annotations SET side = 'right'")
    with pytest.raises(sqlite3.DatabaseError, match="append-only"):
        conn.execute("DELETE FROM annotations")
    conn.close()
    assert store.labels(SHA)["side"].tolist() == ["left"]


# -- transactions ------------------------------------------------------------------------------


def _two_labels_then_fail(store: LabelStore) -> None:
    with store.atomic():
        store.add(SHA, 1, side="left")
        store.add(SHA, 2, side="left")
        raise RuntimeError


def test_atomic_rolls_back_everything_on_error(store: LabelStore) -> None:
    with pytest.raises(RuntimeError):
        _two_labels_then_fail(store)
    assert store.labels(SHA).empty


def _good_then_bad(store: LabelStore) -> None:
    with store.atomic():
        store.add(SHA, 2, side="left")
        store.add(SHA, 3, side="nowhere")  # type: ignore[arg-type]


def test_nested_atomic_is_a_savepoint(store: LabelStore) -> None:
    with store.atomic():
        store.add(SHA, 1, side="left")
        with pytest.raises(LabelStoreError):
            _good_then_bad(store)
    assert store.labels(SHA)["t_ns"].tolist() == [1]


class _FailingConnection:
    """A connection whose statements starting with ``fail_on`` raise, as a full disk would."""

    def __init__(self, conn: sqlite3.Connection, fail_on: str) -> None:
        self._conn = conn
        self.fail_on = fail_on

    def execute(self, sql: str, *args: Any) -> Any:
        if sql.lstrip().upper().startswith(self.fail_on):
            raise sqlite3.OperationalError("database or disk is full")
        return self._conn.execute(sql, *args)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._conn, name)


def _add_then_rewrite(store: LabelStore) -> None:
    with store.atomic():
        store.add(SHA, 2, side="left")
        store._conn.execute("UPDATE annotations SET side = 'right'")


def test_a_database_error_inside_a_write_is_a_label_store_error(store: LabelStore) -> None:
    store.add(SHA, 1, side="left")
    with pytest.raises(LabelStoreError, match=r"labels\.db: .*append-only.*nothing of it was written"):
        _add_then_rewrite(store)
    assert store.labels(SHA)["t_ns"].tolist() == [1]
    real = store._conn
    store._conn = _FailingConnection(real, "INSERT INTO ANNOTATIONS")  # type: ignore[assignment]
    with pytest.raises(LabelStoreError, match="disk is full"):
        store.add(SHA, 3, side="left")
    store._conn = real
    store.add(SHA, 4, side="right")  # the store is still usable
    assert store.labels(SHA)["t_ns"].tolist() == [1, 4]


def test_a_failed_commit_leaves_no_open_transaction(store: LabelStore) -> None:
    real = store._conn
    store._conn = _FailingConnection(real, "COMMIT")  # type: ignore[assignment]
    with pytest.raises(LabelStoreError, match=r"disk is full\); nothing of it was written"):
        store.add(SHA, 1, side="left")
    store._conn = real
    assert not real.in_transaction
    store.add(SHA, 2, side="right")  # would fail with "cannot start a transaction within a transaction"
    assert store.labels(SHA)["t_ns"].tolist() == [2]


def test_a_read_error_is_a_label_store_error(store: LabelStore) -> None:
    store.add(SHA, 1, side="left")
    real = store._conn
    store._conn = _FailingConnection(real, "SELECT * FROM ANNOTATIONS")  # type: ignore[assignment]
    with pytest.raises(LabelStoreError, match=r"labels\.db: the label store refused .*disk is full"):
        store.labels(SHA)
    store._conn = real


def test_the_store_uses_wal_and_foreign_keys(store: LabelStore) -> None:
    conn = store._conn
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert conn.execute("PRAGMA foreign_keys").fetchone()[0] == 1
    assert conn.execute("PRAGMA busy_timeout").fetchone()[0] >= 1000


def test_register_log_keeps_the_first_path(store: LabelStore, tmp_path: Path) -> None:
    from sonarlab.io import open_log
    from tests.conftest import DEMO

    copy = tmp_path / "copy.csv"
    copy.write_bytes(DEMO.read_bytes())
    sha = store.register_log(open_log(DEMO, progress=False))
    assert store.register_log(open_log(copy, progress=False)) == sha
    logs = store.logs()
    assert logs["sha256"].tolist() == [sha]
    assert logs["first_path"].iloc[0] == str(DEMO.resolve())
    assert logs["format"].iloc[0] == "csv"
    assert logs["size_bytes"].iloc[0] == DEMO.stat().st_size


# -- schema ------------------------------------------------------------------------------------


def test_a_newer_store_is_refused_and_left_untouched(tmp_path: Path) -> None:
    path = tmp_path / "new.db"
    with LabelStore(path) as s:
        s.add(SHA, 1, side="left")
    conn = sqlite3.connect(path)
    conn.execute(
        "INSERT INTO schema_migrations VALUES (?, 'from the future', '2030-01-01T00:00:00Z', '9.0')",
        (SCHEMA_VERSION + 1,),
    )
    conn.commit()
    conn.close()
    with pytest.raises(LabelStoreError, match=f"schema version {SCHEMA_VERSION + 1}, newer than"):
        LabelStore(path)
    conn = sqlite3.connect(path)
    assert conn.execute("SELECT count(*) FROM schema_migrations").fetchone()[0] == SCHEMA_VERSION + 1
    assert conn.execute("SELECT count(*) FROM annotations").fetchone()[0] == 1
    conn.close()


def test_other_databases_and_files_are_refused(tmp_path: Path) -> None:
    other = tmp_path / "other.db"
    conn = sqlite3.connect(other)
    conn.execute("CREATE TABLE things (x)")
    conn.commit()
    conn.close()
    with pytest.raises(LabelStoreError, match="not a sonarlab label store"):
        LabelStore(other)
    junk = tmp_path / "junk.db"
    junk.write_bytes(b"this is not sqlite at all" * 100)
    with pytest.raises(LabelStoreError, match=r"junk\.db: cannot read the label store"):
        LabelStore(junk)
    with pytest.raises(LabelStoreError, match="folder"):
        LabelStore(tmp_path)


def test_migration_from_schema_version_1(tmp_path: Path) -> None:
    path = tmp_path / "v1.db"
    conn = sqlite3.connect(path, isolation_level=None)
    assert migrate(conn, str(path), upto=1) == 1
    conn.execute("INSERT INTO logs (sha256, first_seen_at) VALUES (?, '2026-01-01T00:00:00Z')", (SHA,))
    cols = (
        "log_sha256, label_set, t_ns, kind, pipe_angle_rad, side, annotator, source, tool, tool_version, "
        "created_at, supersedes, retracted"
    )
    conn.execute(
        f"INSERT INTO annotations ({cols}) VALUES (?, 'default', 100, 'pipe_angle', -0.2, NULL, 'old', "
        "'manual', 'sonarlab', '0.0.1', '2026-01-01T00:00:01Z', NULL, 0)",
        (SHA,),
    )
    conn.execute(
        f"INSERT INTO annotations ({cols}) VALUES (?, 'default', 100, 'pipe_angle', 0.3, 'right', 'old', "
        "'manual', 'sonarlab', '0.0.1', '2026-01-01T00:00:02Z', 1, 0)",
        (SHA,),
    )
    conn.execute(
        f"INSERT INTO annotations ({cols}) VALUES (?, 'default', 200, 'pipe_angle', -0.1, NULL, 'old', "
        "'manual', 'sonarlab', '0.0.1', '2026-01-01T00:00:03Z', NULL, 0)",
        (SHA,),
    )
    conn.execute(
        "INSERT INTO annotations (log_sha256, label_set, t_ns, t_start_ns, t_end_ns, kind, side, annotator, "
        "source, tool, tool_version, created_at, retracted) VALUES (?, 'bounded', 5000, 1000, 9000, "
        "'side_only', 'left', 'old', 'manual', 'sonarlab', '0.0.1', '2026-01-01T00:00:04Z', 0)",
        (SHA,),
    )
    conn.close()
    with LabelStore(path) as s:
        assert s.schema_version == SCHEMA_VERSION
        # A label inside the bounds of a v1 revision continues its chain.
        s.add(SHA, 1_500, side="right", label_set="bounded")
        assert s.history(SHA, 8_000, "bounded")["revision"].tolist() == [4, 5]
        assert s.labels(SHA, "bounded")["t_start_ns"].tolist() == [1000]
        frame = s.labels(SHA, "default")
        assert frame["revision"].tolist() == [2, 3]
        assert frame["side"].tolist() == ["right", "left"]  # filled from the sign for v1 rows
        assert frame["reason"].tolist() == [None, None]
        assert s.history(SHA, 100)["revision"].tolist() == [1, 2]
        s.add(SHA, 100, kind="unusable", reason="bubbles")
        assert s.labels(SHA, "default")["reason"].tolist() == ["bubbles", None]
    conn = sqlite3.connect(path)
    applied = conn.execute("SELECT version, name FROM schema_migrations ORDER BY version").fetchall()
    assert applied == [(m.version, m.name) for m in MIGRATIONS]
    with pytest.raises(sqlite3.DatabaseError, match="append-only"):
        conn.execute("DELETE FROM annotations WHERE id = 1")
    conn.close()


def test_reopening_does_not_migrate_again(tmp_path: Path) -> None:
    path = tmp_path / "labels.db"
    LabelStore(path).close()
    LabelStore(path).close()
    conn = sqlite3.connect(path)
    assert conn.execute("SELECT count(*) FROM schema_migrations").fetchone()[0] == SCHEMA_VERSION
    conn.close()


# -- several processes ---------------------------------------------------------------------------


def _writer(path: str, worker: int, n: int) -> None:
    with LabelStore(path, timeout_s=60) as s:
        for i in range(n):
            t = 1_000_000 * i + worker
            s.add(SHA, t, pipe_angle_rad=0.001 * i * (1 if worker else -1), annotator=f"w{worker}")
            # Both workers also correct the same scans in a shared label set.
            s.add(
                SHA,
                1_000_000 * i,
                side="left" if worker else "right",
                label_set="shared",
                annotator=f"w{worker}",
            )


def test_two_writer_processes_lose_nothing(tmp_path: Path) -> None:
    path = tmp_path / "labels.db"
    LabelStore(path).close()
    ctx = mp.get_context("spawn")
    n = 150
    procs = [ctx.Process(target=_writer, args=(str(path), w, n)) for w in (0, 1)]
    for p in procs:
        p.start()
    for p in procs:
        p.join()
    assert [p.exitcode for p in procs] == [0, 0]
    assert integrity(path) == "ok"
    with LabelStore(path) as s:
        own = s.labels(SHA, "default")
        assert len(own) == 2 * n
        assert sorted(own["annotator"].value_counts().tolist()) == [n, n]
        shared = s.labels(SHA, "shared")
        # One current label per shared scan, each the head of a two-revision chain.
        assert len(shared) == n
        assert all(len(s.history(SHA, t, "shared")) == 2 for t in shared["t_ns"].tolist()[:10])
        assert len(s.revisions()) == 4 * n


def _killed_writer(path: str, committed: Any, in_transaction: Any, n: int) -> None:
    with LabelStore(path) as s:
        for i in range(n):
            s.add(SHA, i, pipe_angle_rad=0.01 * i)
        committed.set()
        # A tiny page cache makes the open transaction spill its pages into the WAL file.
        s._conn.execute("PRAGMA cache_size = 2")
        with s.atomic():
            for i in range(n, n + 5_000):
                s.add(SHA, i, kind="absent")
            in_transaction.set()
            signal.pause()  # wait here, mid-transaction, for the SIGKILL


def test_a_writer_killed_mid_transaction_leaves_the_committed_labels(tmp_path: Path) -> None:
    path = tmp_path / "labels.db"
    ctx = mp.get_context("spawn")
    committed, in_transaction = ctx.Event(), ctx.Event()
    n = 40
    proc = ctx.Process(target=_killed_writer, args=(str(path), committed, in_transaction, n))
    proc.start()
    assert in_transaction.wait(120), "the writer never reached its transaction"
    assert committed.is_set()
    wal = path.with_name(path.name + "-wal")
    assert wal.stat().st_size > 100_000  # uncommitted pages were on disk when the writer died
    assert proc.pid is not None
    os.kill(proc.pid, signal.SIGKILL)
    proc.join()
    assert proc.exitcode == -signal.SIGKILL
    assert integrity(path) == "ok"
    with LabelStore(path) as s:
        frame = s.labels(SHA)
        assert frame["t_ns"].tolist() == list(range(n))
        np.testing.assert_allclose(frame["pipe_angle_rad"].to_numpy(), 0.01 * np.arange(n))
        # The store takes writes again at once: the dead writer's lock is gone.
        s.add(SHA, 10_000, kind="absent")
        assert len(s.labels(SHA)) == n + 1
    assert integrity(path) == "ok"


def test_a_long_scan_is_found_among_short_ones(store: LabelStore) -> None:
    long_one = store.add(SHA, 10, side="left", t_start_ns=0, t_end_ns=10**12)
    for i in range(1, 50):
        store.add(
            SHA,
            2 * 10**12 + i * 100,
            side="left",
            t_start_ns=2 * 10**12 + i * 100,
            t_end_ns=2 * 10**12 + i * 100 + 50,
        )
    new = store.add(SHA, 10**12 - 1, side="right")
    assert store.history(SHA, 5 * 10**11)["revision"].tolist() == [long_one, new]
    assert len(store.labels(SHA)) == 50


def _opener(path: str, i: int, barrier: Any) -> None:
    barrier.wait()
    with LabelStore(path, timeout_s=60) as s:
        s.add(SHA, i, side="left")


def test_processes_creating_one_store_at_once_migrate_it_once(tmp_path: Path) -> None:
    ctx = mp.get_context("spawn")
    for trial in range(2):
        path = tmp_path / f"fresh{trial}.db"
        barrier = ctx.Barrier(4)
        procs = [ctx.Process(target=_opener, args=(str(path), i, barrier)) for i in range(4)]
        for p in procs:
            p.start()
        for p in procs:
            p.join()
        assert [p.exitcode for p in procs] == [0] * 4
        with LabelStore(path) as s:
            assert sorted(s.labels(SHA)["t_ns"].tolist()) == [0, 1, 2, 3]
        conn = sqlite3.connect(path)
        assert conn.execute("SELECT count(*) FROM schema_migrations").fetchone()[0] == SCHEMA_VERSION
        conn.close()


def test_a_store_in_a_missing_folder_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(LabelStoreError, match=r"cannot open the label store.*check that its folder exists"):
        LabelStore(tmp_path / "no" / "such" / "labels.db")


def test_values_taken_from_a_frame_are_accepted(store: LabelStore) -> None:
    frame = pd.DataFrame(
        {"t": pd.array([5], dtype="Int64"), "a": [np.float64(-0.1)], "c": pd.array([pd.NA], dtype="Float64")}
    )
    store.add(SHA, frame["t"].iloc[0], pipe_angle_rad=frame["a"].iloc[0], confidence=frame["c"].iloc[0])
    store.add(SHA, frame.iloc[0]["t"], side="left", note=float("nan"))  # type: ignore[arg-type]
    got = store.labels(SHA).iloc[0]
    assert (got["t_ns"], got["side"], got["note"], got["kind"]) == (5, "left", None, "side_only")
    assert math.isnan(got["confidence"])
    assert len(store.history(SHA, 5)) == 2
    with pytest.raises(LabelStoreError, match="t_ns must be an integer"):
        store.add(SHA, float(1_780_308_000_000_000_001), side="left")  # type: ignore[arg-type]


def test_opening_waits_for_another_process_creating_the_store(tmp_path: Path) -> None:
    import threading

    path = tmp_path / "fresh.db"
    other = sqlite3.connect(path, isolation_level=None)
    other.execute("BEGIN IMMEDIATE")  # as a process creating or migrating the store holds it
    # SQLite refuses a change of journal mode at once while the lock is held, busy timeout or not
    with pytest.raises(LabelStoreError, match=r"fresh\.db: the label store stayed locked .* for 0\.2 s"):
        LabelStore(path, timeout_s=0.2)
    opened: list[int] = []

    def open_it() -> None:
        with LabelStore(path, timeout_s=60) as s:
            opened.append(s.schema_version)

    thread = threading.Thread(target=open_it)
    thread.start()
    thread.join(0.3)
    assert opened == []  # still waiting for the lock
    other.execute("ROLLBACK")
    other.close()
    thread.join()
    assert opened == [SCHEMA_VERSION]


# -- read-only -----------------------------------------------------------------------------------


def _v1_store(path: Path) -> None:
    conn = sqlite3.connect(path, isolation_level=None)
    migrate(conn, str(path), upto=1)
    conn.execute("INSERT INTO logs (sha256, first_seen_at) VALUES (?, '2026-01-01T00:00:00Z')", (SHA,))
    conn.execute(
        "INSERT INTO annotations (log_sha256, label_set, t_ns, kind, pipe_angle_rad, annotator, source, "
        "tool, tool_version, created_at) VALUES (?, 'default', 100, 'pipe_angle', -0.2, 'old', 'manual', "
        "'sonarlab', '0.0.1', '2026-01-01T00:00:01Z')",
        (SHA,),
    )
    conn.close()


def test_read_only_reads_an_old_store_as_it_is_and_writes_nothing(tmp_path: Path) -> None:
    path = tmp_path / "v1.db"
    _v1_store(path)
    before = path.read_bytes()
    with LabelStore(path, read_only=True) as s:
        assert s.schema_version == 1
        frame = s.labels(SHA)
        assert frame["pipe_angle_rad"].tolist() == [-0.2]
        assert frame["side"].tolist() == ["left"]
        assert frame["reason"].tolist() == [None]  # a column v1 did not have
        assert len(s.history(SHA, 100)) == 1
        with pytest.raises(LabelStoreError, match="opened read-only"):
            s.add(SHA, 200, side="left")
        s.export_json(tmp_path / "h.json")  # a consistent snapshot without a write lock
    assert path.read_bytes() == before  # not migrated, not written
    assert json.loads((tmp_path / "h.json").read_text())["revisions"][0]["t_ns"] == 100
    with pytest.raises(FileNotFoundError):
        LabelStore(tmp_path / "missing.db", read_only=True)
    assert not (tmp_path / "missing.db").exists()


def test_read_only_refuses_what_is_not_a_store_or_is_newer(tmp_path: Path) -> None:
    (tmp_path / "text.db").write_text("hello")
    with pytest.raises(LabelStoreError, match=r"text\.db: cannot read the label store"):
        LabelStore(tmp_path / "text.db", read_only=True)
    other = sqlite3.connect(tmp_path / "other.db")
    other.execute("CREATE TABLE t (x)")
    other.close()
    with pytest.raises(LabelStoreError, match="not a sonarlab label store"):
        LabelStore(tmp_path / "other.db", read_only=True)
    with LabelStore(tmp_path / "new.db"):
        pass
    conn = sqlite3.connect(tmp_path / "new.db")
    conn.execute("INSERT INTO schema_migrations VALUES (99, 'future', 'now', '9.0')")
    conn.commit()
    conn.close()
    with pytest.raises(LabelStoreError, match="schema version 99, newer"):
        LabelStore(tmp_path / "new.db", read_only=True)


def test_read_only_on_a_read_only_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import sonarlab.labels.store as store_module

    path = tmp_path / "labels.db"
    with LabelStore(path) as s:
        s.add(SHA, 1, side="left")
    real = store_module._connect

    def no_shm(uri: str, timeout_s: float) -> sqlite3.Connection:
        # What SQLite says for a WAL store whose -shm file cannot be created (read-only mount).
        if uri.endswith("?mode=ro"):
            raise sqlite3.OperationalError("unable to open database file")
        return real(uri, timeout_s)

    monkeypatch.setattr(store_module, "_connect", no_shm)
    with LabelStore(path, read_only=True) as ro:
        assert ro.labels(SHA)["side"].tolist() == ["left"]
    # Committed labels still in a -wal file would be invisible to an immutable read: refused.
    (tmp_path / "labels.db-wal").write_bytes(b"\0" * 32)
    with pytest.raises(LabelStoreError, match=r"labels\.db-wal beside it holds labels not yet written"):
        LabelStore(path, read_only=True)

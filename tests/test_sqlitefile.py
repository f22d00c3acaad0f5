"""The page reader of ROS2 sqlite3 storage against SQLite itself, on files SQLite writes.

Every layout the reader claims to handle (page sizes, auto-vacuum, overflow pages, varints and
integers of every width, several topics, deleted rows, VACUUM) is written by ``sqlite3`` and read
both ways; damaged files must either give exactly what SQLite gives or raise
:class:`PageFormatError` (the caller then reads through SQLite).
"""

from __future__ import annotations

import random
import sqlite3
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sonarlab.io.sqlitefile import PageFormatError, SqliteFile, _integers, _varints
from tests.conftest import failing_on_call

SCHEMA = (
    "CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, "
    "timestamp INTEGER NOT NULL, data BLOB NOT NULL)"
)
Row = tuple[int, int, bytes]


def make_db(
    path: Path,
    rows: Sequence[tuple[int | None, int, int, bytes]],
    *,
    page_size: int = 4096,
    auto_vacuum: int = 0,
    delete: list[int] | None = None,
    refill: Sequence[tuple[int | None, int, int, bytes]] = (),
    vacuum: bool = False,
    index: bool = True,
    reserved: int = 0,
    shuffle: random.Random | None = None,
) -> int:
    """Write a ``messages`` table with SQLite; the root page of the table.

    ``reserved``: bytes reserved at the end of every page (no pragma sets it: byte 20 of the
    header of a fresh empty database is patched, with the free-space start of its page 1).
    ``shuffle``: the rows are inserted in a random order (their ids are given).
    """
    con = sqlite3.connect(path)
    con.execute(f"PRAGMA page_size = {page_size}")
    con.execute(f"PRAGMA auto_vacuum = {auto_vacuum}")
    if reserved:
        con.execute("PRAGMA user_version = 1")  # writes page 1
        con.commit()
        con.close()
        head = bytearray(path.read_bytes())
        assert len(head) == page_size and head[20] == 0
        head[20] = reserved
        head[105:107] = ((page_size - reserved) % 65536).to_bytes(2, "big")
        path.write_bytes(bytes(head))
        con = sqlite3.connect(path)
    con.execute(SCHEMA)
    if index:
        con.execute("CREATE INDEX timestamp_idx ON messages (timestamp ASC)")
    if shuffle is not None:
        rows = [(k + 1 if r[0] is None else r[0], *r[1:]) for k, r in enumerate(rows)]
        rows = shuffle.sample(rows, len(rows))
    con.executemany("INSERT INTO messages VALUES (?, ?, ?, ?)", rows)
    if delete:
        con.executemany("DELETE FROM messages WHERE id = ?", [(i,) for i in delete])
    con.commit()
    if refill:  # new rows in the freed pages: overflow chains that are not runs of pages
        con.executemany("INSERT INTO messages VALUES (?, ?, ?, ?)", refill)
        con.commit()
    if vacuum:
        con.execute("VACUUM")
    assert con.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
    assert path.read_bytes()[20] == reserved
    (root,) = con.execute("SELECT rootpage FROM sqlite_master WHERE name = 'messages'").fetchone()
    con.close()
    return int(root)


def one_value(path: Path, query: str) -> int:
    """The one integer an SQL query over ``path`` gives."""
    con = sqlite3.connect(path)
    try:
        (value,) = con.execute(query).fetchone()
    finally:
        con.close()
    return int(value)


def by_sqlite(path: Path, topic: int) -> list[Row]:
    con = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
    try:
        return con.execute(
            "SELECT id, timestamp, data FROM messages WHERE topic_id = ? ORDER BY id", (topic,)
        ).fetchall()
    finally:
        con.close()


def by_pages(path: Path, root: int, topic: int, batch: int = 64, *, fixed_stride: bool = False) -> list[Row]:
    out: list[Row] = []
    for b in SqliteFile(path).messages(root, topic, batch, fixed_stride=fixed_stride):
        if fixed_stride and b.ids.size > 1 and (b.ends - b.starts).min() == (b.ends - b.starts).max():
            assert (np.diff(b.starts) == b.ends[0] - b.starts[0]).all(), "one length, one stride"
        assert b.starts.dtype == b.ends.dtype == b.t_log.dtype == b.ids.dtype == np.int64
        assert (b.starts <= b.ends).all() and (b.ends <= b.buf.size).all()
        out += [
            (int(i), int(t), b.buf[s:e].tobytes())
            for i, t, s, e in zip(b.ids, b.t_log, b.starts, b.ends, strict=True)
        ]
    return out


def test_varints_of_every_length() -> None:
    values = [0, 1, 127, 128, 2**14 - 1, 2**14, 2**21, 2**28 - 1, 2**28, 2**35, 2**49, 2**56 - 1, 2**56]
    values += [2**63 - 1, -1, -(2**63)]
    enc = bytearray()
    starts = []
    for v in values:
        starts.append(len(enc))
        u = v % 2**64
        if u >= 2**56:  # nine bytes: eight of seven bits, then a whole byte
            enc += bytes(((u >> (8 + 7 * (7 - k))) & 0x7F) | 0x80 for k in range(8)) + bytes([u & 0xFF])
            continue
        groups = [u & 0x7F]
        u >>= 7
        while u:
            groups.append(u & 0x7F)
            u >>= 7
        enc += bytes([g | 0x80 for g in reversed(groups[1:])] + [groups[0]])
    got, lengths = _varints(np.frombuffer(bytes(enc), np.uint8), np.array(starts, np.int64))
    assert got.tolist() == values
    assert (np.diff(np.append(starts, len(enc))) == lengths).all()


@pytest.mark.parametrize(
    "value", [0, 1, -1, 127, -128, 300, -32768, 2**23 - 1, -(2**23), 2**31, -(2**47), 2**63 - 1]
)
def test_integers_of_every_serial_type(value: int) -> None:
    size = next(s for s in (1, 2, 3, 4, 6, 8) if -(2 ** (8 * s - 1)) <= value < 2 ** (8 * s - 1))
    serial = {1: 1, 2: 2, 3: 3, 4: 4, 6: 5, 8: 6}[size]
    raw = np.frombuffer(b"\xaa" + value.to_bytes(size, "big", signed=True) + b"\x55" * 8, np.uint8)
    assert _integers(raw, np.array([1]), np.array([serial])).tolist() == [value]
    assert _integers(raw, np.array([1, 1]), np.array([8, 9])).tolist() == [0, 1]


def test_a_bag_sized_table_reads_as_sqlite_does(tmp_path: Path) -> None:
    rng = random.Random(1)
    rows = [(None, 1 + i % 3, 1_700_000_000_000_000_000 + i * 1000, rng.randbytes(1300)) for i in range(3000)]
    db = tmp_path / "b.db3"
    root = make_db(db, rows)
    for topic in (1, 2, 3, 4):
        assert by_pages(db, root, topic, batch=500) == by_sqlite(db, topic)
        assert by_pages(db, root, topic, batch=500, fixed_stride=True) == by_sqlite(db, topic)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    page_size=st.sampled_from([512, 1024, 4096, 8192, 65536]),
    auto_vacuum=st.sampled_from([0, 1, 2]),
    sizes=st.lists(st.integers(0, 20_000) | st.integers(0, 40), min_size=0, max_size=60),
    topics=st.integers(1, 3),
    big_ids=st.booleans(),
    delete_every=st.sampled_from([0, 2, 3, 7]),
    vacuum=st.booleans(),
    reserved=st.sampled_from([0, 0, 1, 7, 32]),
    shuffle=st.booleans(),
    seed=st.integers(0, 2**32 - 1),
)
def test_any_layout_reads_as_sqlite_does(
    tmp_path_factory: pytest.TempPathFactory,
    page_size: int,
    auto_vacuum: int,
    sizes: list[int],
    topics: int,
    big_ids: bool,
    delete_every: int,
    vacuum: bool,
    reserved: int,
    shuffle: bool,
    seed: int,
) -> None:
    rng = random.Random(seed)
    stamps = [
        rng.choice([rng.randrange(-(2**63), 2**63), rng.randrange(-300, 300), rng.randrange(2**40)])
        for _ in sizes
    ]
    ids: list[int | None] = [None] * len(sizes)
    if big_ids:
        ids = [i - 2**61 for i in sorted(rng.sample(range(2**62), len(sizes)))]
    rows = [
        (i, rng.choice([0, 1, 2, 300, -5][: topics + 1]), t, rng.randbytes(n))
        for i, t, n in zip(ids, stamps, sizes, strict=True)
    ]
    db = tmp_path_factory.mktemp("db") / "x.db3"
    con_ids = [int(r[0]) for r in rows] if big_ids else list(range(1, len(rows) + 1))  # type: ignore[arg-type]
    delete = [i for k, i in enumerate(con_ids) if delete_every and k % delete_every == 0]
    refill = [] if big_ids or vacuum else [(None, r[1], r[2], r[3][::-1] + b"+") for r in rows[::2]]
    root = make_db(
        db,
        rows,
        page_size=page_size,
        auto_vacuum=auto_vacuum,
        delete=delete,
        refill=refill,
        vacuum=vacuum,
        reserved=reserved,
        shuffle=rng if shuffle else None,
    )
    for topic in (0, 1, 2, 300, -5):
        got = by_pages(db, root, topic, batch=rng.choice([1, 7, 100]), fixed_stride=rng.random() < 0.5)
        assert got == by_sqlite(db, topic)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    n=st.integers(1500, 4000),
    reserved=st.sampled_from([0, 32]),
    auto_vacuum=st.sampled_from([0, 1]),
    seed=st.integers(0, 2**32 - 1),
)
def test_a_deep_tree_of_tiny_pages_reads_as_sqlite_does(
    tmp_path_factory: pytest.TempPathFactory, n: int, reserved: int, auto_vacuum: int, seed: int
) -> None:
    """Small rows in 512-byte pages, inserted in a random order, some deleted: a tree of three
    or four levels whose interior pages are many and half full."""
    rng = random.Random(seed)
    ids = rng.sample(range(-(2**40), 2**40), n)
    rows = [
        (i, rng.choice([1, 2, 3]), rng.randrange(-(2**63), 2**63), rng.randbytes(rng.choice([0, 5, 60, 700])))
        for i in ids
    ]
    db = tmp_path_factory.mktemp("deep") / "d.db3"
    delete = rng.sample(ids, n // 3)
    root = make_db(
        db, rows, page_size=512, auto_vacuum=auto_vacuum, delete=delete, reserved=reserved, shuffle=rng
    )
    assert (
        one_value(db, "SELECT count(*) FROM dbstat WHERE name = 'messages' AND pagetype = 'internal'") >= 10
    )
    for topic in (1, 2, 3):
        got = by_pages(db, root, topic, batch=rng.choice([1, 50, 4096]), fixed_stride=rng.random() < 0.5)
        assert got == by_sqlite(db, topic)


def test_overflow_chains_that_are_not_runs_are_followed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    rng = random.Random(5)
    rows = [(None, 1, i, rng.randbytes(rng.choice([3000, 5000]))) for i in range(200)]
    refill = [(None, 1, 1000 + i, rng.randbytes(rng.choice([2500, 7000]))) for i in range(150)]
    db = tmp_path / "f.db3"
    root = make_db(db, rows, page_size=1024, delete=list(range(1, 201, 2)), refill=refill)
    followed = []
    real = SqliteFile._follow

    def spy(self: SqliteFile, fd: int, page: int, need: int) -> bytes:
        followed.append(page)
        return real(self, fd, page, need)

    monkeypatch.setattr(SqliteFile, "_follow", spy)
    assert by_pages(db, root, 1, batch=50) == by_sqlite(db, 1)
    assert followed, "some chains reuse freed pages out of order"
    equal = tmp_path / "e.db3"
    root = make_db(equal, [(None, 1, i, rng.randbytes(9000)) for i in range(300)], page_size=4096)
    followed.clear()
    for fixed in (False, True):
        assert by_pages(equal, root, 1, batch=64, fixed_stride=fixed) == by_sqlite(equal, 1)
    assert not followed, "a file written once has its chains as runs"


def test_blocks_hold_about_one_batch(tmp_path: Path) -> None:
    rows = [(None, 1, i, bytes(1000)) for i in range(5000)]
    db = tmp_path / "b.db3"
    root = make_db(db, rows)
    sizes = [b.ids.size for b in SqliteFile(db).messages(root, 1, 1000)]
    assert sum(sizes) == 5000
    assert all(s >= 1000 for s in sizes[1:-1])
    assert max(sizes) < 1100


def damaged_copies(db: Path, tmp: Path, n: int, seed: int) -> list[Path]:
    rng = random.Random(seed)
    data = db.read_bytes()
    out = []
    for k in range(n):
        bad = bytearray(data)
        for _ in range(rng.choice([1, 1, 2, 8])):
            at = rng.randrange(100, len(bad))
            bad[at] = rng.choice([0, 0xFF, bad[at] ^ (1 << rng.randrange(8))])
        path = tmp / f"bad{k}.db3"
        path.write_bytes(bytes(bad))
        out.append(path)
    return out


def test_damage_gives_what_sqlite_gives_or_an_error(tmp_path: Path) -> None:
    """A flipped byte either reads exactly as SQLite reads it, or stops the fast path."""
    rng = random.Random(7)
    rows = [(None, 1 + i % 2, 10**18 + i, rng.randbytes(rng.choice([50, 700, 5000]))) for i in range(400)]
    db = tmp_path / "good.db3"
    root = make_db(db, rows, page_size=1024)
    stopped = agreed = 0
    for path in damaged_copies(db, tmp_path, 150, seed=3):
        try:
            expected = by_sqlite(path, 1)
        except sqlite3.DatabaseError:
            expected = None
        try:
            got = by_pages(path, root, 1)
        except PageFormatError:
            stopped += 1
            continue
        # SQLite may refuse a page it cannot parse where the page reader found nothing wrong
        # with the rows it needs; where SQLite reads the rows, both give the same
        if expected is not None:
            assert got == expected, path
            agreed += 1
    assert stopped > 0 and agreed > 0


def test_files_it_does_not_read(tmp_path: Path) -> None:
    db = tmp_path / "x.db3"
    make_db(db, [(None, 1, 1, b"a")])
    (tmp_path / "x.db3-wal").write_bytes(b"\x01" * 32)
    with pytest.raises(PageFormatError, match="wal"):
        SqliteFile(db)
    (tmp_path / "x.db3-wal").unlink()
    SqliteFile(db)
    cut = tmp_path / "cut.db3"
    cut.write_bytes(db.read_bytes()[:-100])
    with pytest.raises(PageFormatError, match="whole number of pages"):
        SqliteFile(cut)
    text = tmp_path / "t.db3"
    text.write_bytes(b"not a database at all" * 50)
    with pytest.raises(PageFormatError, match="header"):
        SqliteFile(text)


def test_rows_that_are_not_a_bags(tmp_path: Path) -> None:
    """Text data, a real timestamp or an id kept in the record stop the fast path."""
    for value, what in [("text", "BLOB"), (1.5, "integer")]:
        db = tmp_path / f"{what}.db3"
        con = sqlite3.connect(db)
        con.execute("CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER, timestamp, data)")
        row = (1, 1, 5, value) if what == "BLOB" else (1, 1, value, b"x")
        con.execute("INSERT INTO messages VALUES (?, ?, ?, ?)", row)
        con.commit()
        (root,) = con.execute("SELECT rootpage FROM sqlite_master WHERE name = 'messages'").fetchone()
        con.close()
        with pytest.raises(PageFormatError, match=what):
            by_pages(db, root, 1)
    db = tmp_path / "noalias.db3"
    con = sqlite3.connect(db)
    con.execute("CREATE TABLE messages(id INT PRIMARY KEY, topic_id INTEGER, timestamp INTEGER, data BLOB)")
    con.execute("INSERT INTO messages VALUES (1, 1, 5, x'00')")
    con.commit()
    (root,) = con.execute("SELECT rootpage FROM sqlite_master WHERE name = 'messages'").fetchone()
    con.close()
    with pytest.raises(PageFormatError, match="row id"):
        by_pages(db, root, 1)


# -- pages written by hand: layouts SQLite reads but never writes ------------------------------


def varint(value: int, pad: int = 0) -> bytes:
    """A SQLite varint of ``value`` (< 2**56), with ``pad`` leading zero groups (SQLite reads them)."""
    groups = [value & 0x7F]
    value >>= 7
    while value:
        groups.append(value & 0x7F)
        value >>= 7
    groups += [0] * pad
    assert len(groups) <= 8
    return bytes([g | 0x80 for g in reversed(groups[1:])] + [groups[0]])


def local_size(payload: int, usable: int) -> int:
    """Bytes of a table leaf cell's payload kept in the cell (the rest spills)."""
    x, m = usable - 35, (usable - 12) * 32 // 255 - 23
    if payload <= x:
        return payload
    k = m + (payload - m) % (usable - 4)
    return k if k <= x else m


def write_leaf(path: Path, page_no: int, cells: Sequence[bytes], page_size: int) -> None:
    """Page ``page_no`` (not page 1) rewritten as a table leaf holding ``cells`` in this order."""
    page = bytearray(page_size)
    end = page_size
    pointers = b""
    for cell in cells:
        end -= len(cell)
        page[end : end + len(cell)] = cell
        pointers += end.to_bytes(2, "big")
    assert 8 + len(pointers) <= end
    page[:8] = bytes([0x0D, 0, 0]) + len(cells).to_bytes(2, "big") + end.to_bytes(2, "big") + b"\x00"
    page[8 : 8 + len(pointers)] = pointers
    with path.open("r+b") as f:
        f.seek((page_no - 1) * page_size)
        f.write(page)


def append_chain(path: Path, tail: bytes, page_size: int, *, backwards: bool = False) -> int:
    """``tail`` written to new overflow pages at the end of the file; the chain's first page.

    ``backwards``: the chain runs from the last new page down to the first (not a run).
    """
    data = bytearray(path.read_bytes())
    n = len(data) // page_size
    per = page_size - 4
    parts = [tail[i : i + per] for i in range(0, len(tail), per)]
    pages = list(range(n + 1, n + 1 + len(parts)))
    if backwards:
        pages.reverse()
    new = bytearray(len(parts) * page_size)
    for j, (page, part) in enumerate(zip(pages, parts, strict=True)):
        nxt = pages[j + 1] if j + 1 < len(pages) else 0
        at = (page - n - 1) * page_size
        new[at : at + 4 + len(part)] = nxt.to_bytes(4, "big") + part
    data += new
    data[28:32] = (n + len(parts)).to_bytes(4, "big")  # the page count, valid for this change
    path.write_bytes(bytes(data))
    return pages[0]


def leaf_cell(rowid: int, record: bytes, usable: int, overflow: int | None = None) -> tuple[bytes, bytes]:
    """A table leaf cell for ``record``, and the part of the record that must go to overflow pages."""
    local = local_size(len(record), usable)
    head = varint(len(record)) + varint(rowid) + record[:local]
    if local == len(record):
        return head, b""
    assert overflow is not None
    return head + overflow.to_bytes(4, "big"), record[local:]


def test_overflow_chains_sharing_pages_cannot_take_more_memory_than_the_file(tmp_path: Path) -> None:
    """Cells of one leaf all pointing at one chain that is not a run (damage SQLite reads
    without complaint): the chains of a block claim many times the file's pages, and the page
    reader must stop before reading them (it would hold every copy at once)."""
    import tracemalloc

    ps = 1024
    db = tmp_path / "shared.db3"
    root = make_db(db, [], page_size=ps, index=False)
    data = random.Random(3).randbytes(200_000)
    types = bytes([0, 1, 1]) + varint(12 + 2 * len(data))
    records = [varint(1 + len(types)) + types + bytes([1, k]) + data for k in range(8)]
    tail = leaf_cell(1, records[0], ps, 0)[1]
    first = append_chain(db, tail, ps, backwards=True)
    cells = [leaf_cell(k + 1, r, ps, first)[0] for k, r in enumerate(records)]
    assert all(leaf_cell(k + 1, r, ps, first)[1] == tail for k, r in enumerate(records))
    write_leaf(db, root, cells, ps)
    assert len(by_sqlite(db, 1)) == 8  # SQLite reads the shared chain for each row
    size = db.stat().st_size
    tracemalloc.start()
    try:
        with pytest.raises(PageFormatError, match="overflow"):
            by_pages(db, root, 1)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < size, (peak, size)


def test_a_topic_id_that_spills_to_an_overflow_page_is_not_misread(tmp_path: Path) -> None:
    """A record header padded with zero varint groups (SQLite reads it, never writes it) pushes
    the topic id past the cell's local bytes: the page reader must not read it from the cell."""
    ps = 512
    db = tmp_path / "padded.db3"
    root = make_db(db, [], page_size=ps, index=False)
    # header of 36 bytes: size 4, then id 8, topic 8, timestamp 8, data 8 (minimal: 6 bytes)
    length = 1460  # the payload 1505 keeps only M = 39 bytes in the cell: the topic id spills
    header = varint(36, 3) + varint(0, 7) + varint(6, 7) + varint(1, 7) + varint(12 + 2 * length, 6)
    assert len(header) == 36
    record = header + (1).to_bytes(8, "big") + bytes([7]) + bytes(range(256)) * 5 + bytes(length - 1280)
    assert local_size(len(record), ps) == 39
    first = append_chain(db, leaf_cell(1, record, ps, 0)[1], ps)
    write_leaf(db, root, [leaf_cell(1, record, ps, first)[0]], ps)
    expected = by_sqlite(db, 1)
    assert [(i, t, len(d)) for i, t, d in expected] == [(1, 7, length)]
    try:
        got = by_pages(db, root, 1)
    except PageFormatError:
        return
    assert got == expected


def test_blocks_of_large_messages_packed_in_their_pages_stay_bounded(tmp_path: Path) -> None:
    """Large messages of a length whose cells keep only M bytes on the page: eight of them per
    leaf page, so the first look at eight pages met 64 of them at once. A block holds about
    6 MiB of data, a page more at most."""
    usable, m = 4096, (4096 - 12) * 32 // 255 - 23
    length = next(
        n
        for n in range(150_000, 160_000)
        if local_size(len(varint(12 + 2 * n)) + 4 + 0 + 1 + n, usable) == m  # header, topic 1, stamp, data
    )
    db = tmp_path / "large.db3"
    rng = random.Random(2)
    root = make_db(db, [(None, 1, 5 + k % 100, rng.randbytes(length)) for k in range(120)], index=False)
    per_page = one_value(db, "SELECT max(ncell) FROM dbstat WHERE name = 'messages' AND pagetype = 'leaf'")
    assert per_page >= 7
    got = []
    for b in SqliteFile(db).messages(root, 1, 4096, fixed_stride=True):
        assert int((b.ends - b.starts).sum()) <= (6 << 20) + per_page * length
        got += [
            (int(i), int(t), b.buf[s:e].tobytes())
            for i, t, s, e in zip(b.ids, b.t_log, b.starts, b.ends, strict=True)
        ]
    assert got == by_sqlite(db, 1)


def test_the_read_ahead_thread_keeps_order_and_ends_with_the_reader(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A block that fails in the read-ahead thread fails after the blocks before it were given
    out, and a reader closed early, or failed, leaves no thread behind."""
    import threading
    import types

    db = tmp_path / "t.db3"
    root = make_db(db, [(None, 1, i, bytes(300)) for i in range(2000)])
    whole = [b.ids.tolist() for b in SqliteFile(db).messages(root, 1, 100)]
    assert len(whole) > 3

    def alive() -> list[threading.Thread]:
        return [t for t in threading.enumerate() if t.name.startswith("sonarlab-db3")]

    reader = SqliteFile(db).messages(root, 1, 100)
    assert next(reader).ids.tolist() == whole[0]
    assert isinstance(reader, types.GeneratorType)
    reader.close()
    assert not alive()
    monkeypatch.setattr(
        SqliteFile,
        "_rows",
        failing_on_call(SqliteFile._rows, 3, PageFormatError("damage in the third block")),
    )
    reader = SqliteFile(db).messages(root, 1, 100)
    assert [next(reader).ids.tolist(), next(reader).ids.tolist()] == whole[:2]
    with pytest.raises(PageFormatError, match="third"):
        next(reader)
    assert not alive()

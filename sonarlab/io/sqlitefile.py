"""The rows of a ROS2 bag's ``messages`` table read straight from the SQLite file, with numpy.

The standard ``sqlite3`` module builds a Python tuple, an int and a bytes object for every row,
and that alone takes about as long as rosbags' whole iteration over a bag. A bag's ``messages``
table is a plain table B-tree, and SQLite's file format is documented and stable
(https://www.sqlite.org/fileformat2.html). This module reads it directly: the interior pages are
walked (a few per thousand rows) to list the leaf pages in row id order, then leaf pages are read
a block at a time and every cell of the block is parsed at once with numpy. The message blobs
are left where they lie in the block, and the decoder reads them in place.

What it handles: any page size, reserved bytes at the end of pages, auto-vacuum files (their
pointer-map pages are never part of the tree), cells whose payload spills to overflow pages,
varints of any length, integers of every serial type, and several topics interleaved.

It is only a fast path. It checks every structure it reads (page types, cell bounds, record
headers that must add up to the payload exactly, increasing row ids, page numbers inside the
file, no cycles) and raises :class:`PageFormatError` on the first thing it does not expect; the
caller then reads the rest of the file through ``sqlite3``, which reports damage its own way.
It is not used for a file with a hot journal or a write-ahead log beside it (SQLite's view of
the rows would include them), for a file shorter than its header states, or for a table whose
columns are not ``id INTEGER PRIMARY KEY, topic_id, timestamp, data``.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import numpy.typing as npt

__all__ = ["MessageBlock", "PageFormatError", "SqliteFile"]

_MAGIC: Final = b"SQLite format 3\x00"
_LEAF: Final = 0x0D
_INTERIOR: Final = 0x05
_BLOCK_BYTES: Final = 8 << 20
_BLOCK_DATA: Final = 6 << 20
_MAX_DEPTH: Final = 64
_COLUMNS: Final = ("id", "topic_id", "timestamp", "data")

# Bytes in the record body of serial types 0..11 (10 and 11 are reserved: never valid).
_SIZES: Final = np.array([0, 1, 2, 3, 4, 6, 8, 8, 0, 0, -1, -1], dtype=np.int64)


class PageFormatError(Exception):
    """A structure of the file is not what the fast path expects (damaged, or an unusual layout)."""


@dataclass(frozen=True, slots=True)
class MessageBlock:
    """Rows of one topic of a ``messages`` table: row ``i``'s data is ``buf[starts[i]:ends[i]]``.

    The page reader yields them a block of leaf pages at a time; ``Rosbag2Log`` makes them of
    the rows it fetches through ``sqlite3`` too.
    """

    buf: npt.NDArray[np.uint8]
    starts: npt.NDArray[np.int64]
    ends: npt.NDArray[np.int64]
    t_log: npt.NDArray[np.int64]
    ids: npt.NDArray[np.int64]


def _u16(buf: npt.NDArray[np.uint8], pos: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    out: npt.NDArray[np.int64] = (buf[pos].astype(np.int64) << 8) | buf[pos + 1]
    return out


def _u32(buf: npt.NDArray[np.uint8], pos: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    out: npt.NDArray[np.int64] = buf[pos[:, None] + np.arange(4)].view(">u4")[:, 0].astype(np.int64)
    return out


def _varints(
    buf: npt.NDArray[np.uint8], pos: npt.NDArray[np.int64]
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """Values and byte lengths of the SQLite varints starting at ``pos`` (big-endian, 1 to 9 bytes).

    Each round reads one more byte of only the varints not yet ended. Bytes past the end of
    ``buf`` read as zero; the caller checks the lengths against its bounds.
    """
    last = buf.size - 1
    first = buf[np.minimum(pos, last)]
    value = (first & 0x7F).astype(np.uint64)
    length = np.ones(pos.size, np.int64)
    todo = np.flatnonzero(first >= 0x80)
    for k in range(1, 9):
        if todo.size == 0:
            break
        at = pos[todo] + k
        byte = np.where(at <= last, buf[np.minimum(at, last)], 0).astype(np.uint64)
        if k == 8:  # the ninth byte gives all its eight bits
            value[todo] = (value[todo] << np.uint64(8)) | byte
        else:
            value[todo] = (value[todo] << np.uint64(7)) | (byte & np.uint64(0x7F))
        length[todo] += 1
        todo = todo[byte >= 0x80] if k < 8 else todo[:0]
    return value.view(np.int64), length


def _integers(
    buf: npt.NDArray[np.uint8], pos: npt.NDArray[np.int64], types: npt.NDArray[np.int64]
) -> npt.NDArray[np.int64]:
    """Record integers of serial types 1..6, 8 and 9 at ``pos`` (big-endian two's complement)."""
    out = np.zeros(pos.size, np.int64)
    out[types == 9] = 1
    size = _SIZES[np.minimum(types, 11)]
    for s in np.unique(size[(types >= 1) & (types <= 6)]).tolist():
        sel = np.flatnonzero(size == s) if s != 8 or not (size == 8).all() else slice(None)
        raw = buf[pos[sel][:, None] + np.arange(s)]
        if s in (1, 2, 4, 8):
            out[sel] = raw.view(f">i{s}")[:, 0]
        else:  # 3 or 6 bytes: sign-extend through the top of an int64
            wide = np.zeros((raw.shape[0], 8), np.uint8)
            wide[:, 8 - s :] = raw
            out[sel] = wide.view(">i8")[:, 0] << (64 - 8 * s) >> (64 - 8 * s)
    return out


def _fixed_stride(block: MessageBlock) -> MessageBlock:
    """The block with its messages copied to a fixed stride, if they are of about one length.

    Rows read from pages lie between cell headers; at a fixed stride a decoder reads every
    field through strided views. One fancy index over a sliding window copies each message
    with one ``memcpy``.
    """
    lengths = block.ends - block.starts
    if lengths.size < 2:
        return block
    width = int(lengths.max())
    if width == 0:  # empty messages: all at one offset
        zero = np.zeros(lengths.size, np.int64)
        return MessageBlock(block.buf, zero, zero, block.t_log, block.ids)
    if width * lengths.size > 2 * int(lengths.sum()) + (1 << 16):
        return block
    starts = np.arange(lengths.size, dtype=np.int64) * width
    if (block.starts == starts).all():
        return block  # already so (rows gathered from overflow pages)
    buf = block.buf
    if int(block.starts.max()) + width > buf.size:
        buf = np.concatenate([buf, np.zeros(width, np.uint8)])
    rows = np.lib.stride_tricks.sliding_window_view(buf, width)[block.starts]
    return MessageBlock(rows.reshape(-1), starts, starts + lengths, block.t_log, block.ids)


class SqliteFile:
    """The table B-trees of one SQLite database file, read without SQLite.

    Args:
        path: The database file.

    Raises:
        PageFormatError: it is not a database this reader can read safely (see the module).
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        size = path.stat().st_size
        for side in ("-wal", "-journal"):
            other = path.with_name(path.name + side)
            if other.exists() and other.stat().st_size > 0:
                raise PageFormatError(f"{other.name} lies beside the database")
        with path.open("rb") as f:
            head = f.read(100)
        if len(head) < 100 or head[:16] != _MAGIC:
            raise PageFormatError("no SQLite header")
        page = int.from_bytes(head[16:18], "big")
        page = 65536 if page == 1 else page
        if page < 512 or page & (page - 1):
            raise PageFormatError(f"page size {page}")
        reserved = head[20]
        self.page_size = page
        self.usable = page - reserved
        if self.usable < 480:
            raise PageFormatError(f"usable page size {self.usable}")
        if size % page:
            raise PageFormatError("the file is not a whole number of pages")
        self.n_pages = size // page
        stated = int.from_bytes(head[28:32], "big")
        if head[24:28] == head[92:96] and stated and stated != self.n_pages:
            raise PageFormatError(f"the header states {stated} pages, the file holds {self.n_pages}")
        self._max_local = self.usable - 35
        self._min_local = (self.usable - 12) * 32 // 255 - 23

    # -- pages ------------------------------------------------------------------------------

    def _pages(self, fd: int, first: int, last: int) -> bytes:
        """Pages ``first`` to ``last`` (1-based, inclusive) as read from the file."""
        size = (last - first + 1) * self.page_size
        data = os.pread(fd, size, (first - 1) * self.page_size)
        if len(data) != size:
            raise PageFormatError("the file is shorter than it was")
        return data

    def _read_pages(
        self, fd: int, pages: npt.NDArray[np.int64]
    ) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.int64]]:
        """The given pages in one buffer, and the offset of each page in it.

        Pages that lie close together are read as one span (with the pages between them).
        """
        ps = self.page_size
        if pages.size == 0:
            return np.empty(0, np.uint8), np.empty(0, np.int64)
        if (pages < 1).any() or (pages > self.n_pages).any():
            raise PageFormatError("a page number outside the file")
        lo, hi = int(pages.min()), int(pages.max())
        if hi - lo + 1 <= 2 * pages.size + 16:
            data = self._pages(fd, lo, hi)
            return np.frombuffer(data, dtype=np.uint8), (pages - lo) * ps
        order = np.unique(pages)
        breaks = np.flatnonzero(np.diff(order) > 8) + 1
        parts: list[bytes] = []
        offsets = np.empty(order.size, np.int64)
        at = 0
        for run in np.split(order, breaks):
            first, last = int(run[0]), int(run[-1])
            data = self._pages(fd, first, last)
            offsets[np.searchsorted(order, run)] = at + (run - first) * ps
            parts.append(data)
            at += len(data)
        return np.frombuffer(b"".join(parts), dtype=np.uint8), offsets[np.searchsorted(order, pages)]

    def _cells(
        self, buf: npt.NDArray[np.uint8], base: npt.NDArray[np.int64], kind: int, header: int
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        """Offsets in ``buf`` of every cell of the pages at ``base``, and the page of each cell."""
        if (buf[base] != kind).any():
            bad = int(np.flatnonzero(buf[base] != kind)[0])
            raise PageFormatError(f"page type {int(buf[base[bad]])}, expected {kind}")
        ncell = _u16(buf, base + 3)
        if (header + 2 * ncell > self.usable).any():
            raise PageFormatError("a cell count larger than the page")
        total = int(ncell.sum())
        which = np.repeat(np.arange(base.size), ncell)
        first = np.cumsum(ncell) - ncell
        k = np.arange(total) - first[which]
        ptr = _u16(buf, base[which] + header + 2 * k)
        if ((ptr < header + 2 * ncell[which]) | (ptr >= self.usable)).any():
            raise PageFormatError("a cell pointer outside its page")
        return base[which] + ptr, which

    def leaves(self, root: int) -> npt.NDArray[np.int64]:
        """The leaf pages of the table B-tree at page ``root``, in row id order."""
        with self.path.open("rb") as f:
            fd = f.fileno()
            level = np.array([root], np.int64)
            seen = 0
            for _ in range(_MAX_DEPTH):
                # the tree is balanced: if the level's first page is a leaf, all are (which
                # reading them checks); else the level is read whole for its children
                if (level < 1).any() or (level > self.n_pages).any():
                    raise PageFormatError("a page number outside the file")
                if (level == 1).any():
                    raise PageFormatError("page 1 inside a table other than the schema")
                kind = os.pread(fd, 1, (int(level[0]) - 1) * self.page_size)
                if kind == bytes([_LEAF]):
                    return level
                buf, base = self._read_pages(fd, level)
                if not (buf[base] == _INTERIOR).all():
                    raise PageFormatError("a tree level mixing leaf and interior pages")
                cells, which = self._cells(buf, base, _INTERIOR, 12)
                if (cells + 4 > base[which] + self.usable).any():
                    raise PageFormatError("a cell running past its page")
                left = _u32(buf, cells)
                right = _u32(buf, base + 8)
                # each page's children: its cells' left pointers in order, then its right-most one
                ncell = np.bincount(which, minlength=base.size)
                at = np.cumsum(ncell + 1)
                children = np.empty(int(at[-1]), np.int64)
                slot = np.ones(children.size, bool)
                slot[at - 1] = False
                children[slot] = left
                children[at - 1] = right
                seen += level.size
                if seen + children.size > self.n_pages:
                    raise PageFormatError("the tree has more pages than the file (a cycle)")
                level = children
        raise PageFormatError("the tree is deeper than any real table")

    # -- rows -------------------------------------------------------------------------------

    def messages(
        self, root: int, topic_id: int, batch_rows: int, *, fixed_stride: bool = False
    ) -> Iterator[MessageBlock]:
        """The rows of ``topic_id`` in the ``messages`` table at page ``root``, in id order.

        Blocks of leaf pages are read so that each block holds about ``batch_rows`` rows of the
        topic, at most 8 MiB of leaf pages and about 6 MiB of message data at a time. With
        ``fixed_stride``, the messages of a block are copied to a fixed stride when they are of
        about one length (see :func:`_fixed_stride`).
        """
        leaves = self.leaves(root)
        last_id = None
        rows_seen, pages_seen, bytes_seen = 0, 0, 0
        max_pages = max(_BLOCK_BYTES // self.page_size, 1)
        i = 0

        def plan() -> npt.NDArray[np.int64]:
            nonlocal i
            if pages_seen:
                # a few pages more than the estimate, so one block is one batch (no joining);
                # rows that spill to overflow pages bound it by their bytes instead
                per_page = max(rows_seen / pages_seen, 0.05)
                by_bytes = _BLOCK_DATA / max(bytes_seen / pages_seen, 1.0)
                take = int(max(min(np.ceil(batch_rows / per_page) + 2, max_pages, by_bytes), 1))
            else:
                take = 8  # a first look at how many rows of the topic a page holds
            block = leaves[i : i + take]
            i += block.size
            return block

        def work(fd: int, pages: npt.NDArray[np.int64]) -> tuple[MessageBlock, int]:
            buf, base = self._read_pages(fd, pages)
            out, used = self._rows(fd, buf, base, topic_id)
            return (_fixed_stride(out) if fixed_stride else out), used

        # The next block is read and parsed in a thread while the caller decodes this one: pread
        # and the large copies let the GIL go.
        with self.path.open("rb") as f, ThreadPoolExecutor(1, thread_name_prefix="sonarlab-db3") as pool:
            fd = f.fileno()
            block = plan()
            pending = pool.submit(work, fd, block)
            while block.size:
                out, used = pending.result()
                i -= block.size - used  # pages past the data bound are read again in the next block
                if out.ids.size:
                    if last_id is not None and out.ids[0] <= last_id:
                        raise PageFormatError("row ids out of order between leaf pages")
                    last_id = int(out.ids[-1])
                rows_seen += out.ids.size
                pages_seen += used
                bytes_seen += int((out.ends - out.starts).sum())
                block = plan()
                if block.size:
                    pending = pool.submit(work, fd, block)
                yield out

    def _rows(
        self, fd: int, buf: npt.NDArray[np.uint8], base: npt.NDArray[np.int64], topic_id: int
    ) -> tuple[MessageBlock, int]:
        """The topic's rows of the leaf pages at ``base``, and how many of the pages they come from.

        The rows are those of the first pages that hold about 6 MiB of the topic's data (at
        least one page): a block planned from smaller messages before may meet large ones, and
        a leaf page may hold several cells that spill to megabytes of overflow pages each.
        """
        cells, which = self._cells(buf, base, _LEAF, 8)
        end_page = base[which] + self.usable
        payload, n1 = _varints(buf, cells)
        rowid, n2 = _varints(buf, cells + n1)
        start = cells + n1 + n2
        # SQLite keeps payload sizes as 32-bit values; a larger one is damage
        if (n1 == 0).any() or (payload < 0).any() or (payload >= 2**31).any() or (start > end_page).any():
            raise PageFormatError("a malformed cell")
        if rowid.size > 1 and (np.diff(rowid) <= 0).any():
            raise PageFormatError("row ids out of order in a leaf page")
        local = payload.copy()
        spill = payload > self._max_local
        if spill.any():
            u, m = self.usable, self._min_local
            k = m + (payload[spill] - m) % (u - 4)
            local[spill] = np.where(k <= self._max_local, k, m)
        if (start + local + 4 * spill > end_page).any():
            raise PageFormatError("a cell running past its page")
        hsize, t_id, t_topic, t_stamp, t_data = self._record_headers(buf, start, local)
        if (t_id != 0).any():
            raise PageFormatError("an id stored in the record (not the row id)")
        ints = (t_topic >= 1) & (t_topic <= 9) & (t_topic != 7)
        ints &= (t_stamp >= 1) & (t_stamp <= 9) & (t_stamp != 7)
        if not ints.all():
            raise PageFormatError("a topic id or timestamp that is not an integer")
        if ((t_data < 12) | (t_data % 2 == 1)).any():
            raise PageFormatError("data that is not a BLOB")
        s_topic, s_stamp = _SIZES[t_topic], _SIZES[t_stamp]
        length = (t_data - 12) // 2
        if (hsize + s_topic + s_stamp + length != payload).any():
            raise PageFormatError("a record whose columns do not add up to its payload")
        if (hsize + s_topic + s_stamp > local).any():  # only with padded varints in the header
            raise PageFormatError("a record whose topic id or timestamp spills to an overflow page")
        body = start + hsize
        keep = np.flatnonzero(_integers(buf, body, t_topic) == topic_id)
        used = base.size
        if keep.size == 0:
            return MessageBlock(np.empty(0, np.uint8), *(np.empty(0, np.int64),) * 4), used
        if used > 1 and int(length[keep].sum()) > _BLOCK_DATA:
            by_page = np.cumsum(np.bincount(which[keep], weights=length[keep], minlength=used))
            used = min(int(np.searchsorted(by_page, _BLOCK_DATA)) + 1, used)
            keep = keep[which[keep] < used]
        stamps = _integers(buf, body[keep] + s_topic[keep], t_stamp[keep])
        data_at = body[keep] + s_topic[keep] + s_stamp[keep]
        data_len = length[keep]
        ids = rowid[keep]
        spilled = np.flatnonzero(spill[keep])
        if spilled.size == 0:
            return MessageBlock(buf, data_at, data_at + data_len, stamps, ids), used
        rows = self._with_overflow(fd, buf, keep, spilled, start, local, data_at, data_len, stamps, ids)
        return rows, used

    @staticmethod
    def _record_headers(
        buf: npt.NDArray[np.uint8], start: npt.NDArray[np.int64], local: npt.NDArray[np.int64]
    ) -> tuple[npt.NDArray[np.int64], ...]:
        """Header size and the serial type of each column of the records at ``start``.

        Messages of one length have byte-identical record headers (the usual case): then one
        comparison replaces reading five varints per record.
        """
        n = start.size
        first = int(buf[start[0]]) if n else 0
        if 0 < first < 0x80 and (first <= local).all() and int(start.max()) + first <= buf.size:
            heads = buf[start[:, None] + np.arange(first)]
            if (heads == heads[0]).all():
                one = heads[0]
                t0, k0 = _varints(one, np.array([1], np.int64))
                offset, values = 1 + int(k0[0]), [int(t0[0])]
                for _ in _COLUMNS[1:]:
                    t1, k1 = _varints(one, np.array([offset], np.int64))
                    values.append(int(t1[0]))
                    offset += int(k1[0])
                if offset == first:
                    return (np.full(n, first, np.int64), *(np.full(n, v, np.int64) for v in values))
        hsize, n3 = _varints(buf, start)
        at = start + n3
        types: list[npt.NDArray[np.int64]] = []
        for _ in _COLUMNS:
            t, k = _varints(buf, at)
            types.append(t)
            at = at + k
        if ((at - start) != hsize).any() or (hsize > local).any():
            raise PageFormatError("a record header that does not fit its cell")
        return (hsize, *types)

    def _with_overflow(
        self,
        fd: int,
        buf: npt.NDArray[np.uint8],
        keep: npt.NDArray[np.int64],
        spilled: npt.NDArray[np.int64],
        start: npt.NDArray[np.int64],
        local: npt.NDArray[np.int64],
        data_at: npt.NDArray[np.int64],
        data_len: npt.NDArray[np.int64],
        stamps: npt.NDArray[np.int64],
        ids: npt.NDArray[np.int64],
    ) -> MessageBlock:
        """Rows of which some spill to overflow pages: those are gathered after the block."""
        cells = keep[spilled]
        local_end = start[cells] + local[cells]
        head_at = data_at[spilled]
        if (head_at > local_end).any():
            raise PageFormatError("a record header spilling to an overflow page")
        head_len = local_end - head_at
        need = data_len[spilled] - head_len
        first = _u32(buf, local_end)
        out, o_start = self._overflow_data(fd, buf, head_at, head_len, first, need)
        if spilled.size == keep.size:
            return MessageBlock(out, o_start, o_start + data_len, stamps, ids)
        starts, ends = data_at.copy(), data_at + data_len
        starts[spilled] = buf.size + o_start
        ends[spilled] = starts[spilled] + data_len[spilled]
        return MessageBlock(np.concatenate([buf, out]), starts, ends, stamps, ids)

    def _overflow_data(
        self,
        fd: int,
        buf: npt.NDArray[np.uint8],
        head_at: npt.NDArray[np.int64],
        head_len: npt.NDArray[np.int64],
        first: npt.NDArray[np.int64],
        need: npt.NDArray[np.int64],
    ) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.int64]]:
        """The whole data of spilling rows, one after another, and where each starts.

        A row's data is its part in the cell (``head_len`` bytes at ``head_at``), then ``need``
        bytes from its chain of overflow pages (a 4-byte next-page number, then content). SQLite
        allocates a chain's pages one after another in a file written once, so every chain is
        first read as that run of pages and checked through its next-page numbers; a chain that
        is not a run is followed page by page.
        """
        per = self.usable - 4
        n_pages = -(-need // per)
        if (need <= 0).any() or (first < 2).any() or (first > self.n_pages).any():
            raise PageFormatError("an overflow chain leaving the file")
        # a page belongs to one chain at most: more than the file's pages is damage (chains
        # sharing pages), checked before any is read, however they are followed
        if int(n_pages.sum()) > self.n_pages:
            raise PageFormatError("overflow chains longer than the file")
        # a chain whose run would pass the end of the file cannot be one: it is followed
        guess = np.where(first + n_pages - 1 <= self.n_pages, n_pages, 0)
        chain = np.repeat(np.arange(need.size), guess)
        k = np.arange(chain.size) - np.repeat(np.cumsum(guess) - guess, guess)
        pages = first[chain] + k
        pbuf, pbase = self._read_pages(fd, pages)
        nxt = _u32(pbuf, pbase)
        last = k == n_pages[chain] - 1
        runs = np.where(last, nxt == 0, nxt == pages + 1)
        broken = guess == 0
        np.logical_or.at(broken, chain, ~runs)
        window = np.lib.stride_tricks.sliding_window_view
        content = window(pbuf, per)[pbase + 4] if pages.size else np.empty((0, per), np.uint8)
        lengths = head_len + need
        o_start = np.cumsum(lengths) - lengths
        one = (lengths == lengths[0]).all() and (head_len == head_len[0]).all()
        if one and not broken.any():  # one length, every chain a run: two block copies
            h, width = int(head_len[0]), int(lengths[0])
            rows = np.empty((need.size, width), np.uint8)
            if h:
                rows[:, :h] = window(buf, h)[head_at]
            rows[:, h:] = content.reshape(need.size, -1)[:, : width - h]
            return rows.reshape(-1), o_start
        pieces: list[Any] = []
        row_first = np.cumsum(guess) - guess
        for j in range(need.size):
            a, h = int(head_at[j]), int(head_len[j])
            pieces.append(buf[a : a + h])
            if broken[j]:
                pieces.append(self._follow(fd, int(first[j]), int(need[j])))
            else:
                r = int(row_first[j])
                pieces.append(content[r : r + int(n_pages[j])].reshape(-1)[: int(need[j])])
        return np.frombuffer(b"".join(pieces), dtype=np.uint8), o_start

    def _follow(self, fd: int, page: int, need: int) -> bytes:
        """``need`` bytes of the overflow chain from ``page``, followed page by page."""
        parts = []
        hops = 0
        while need > 0:
            if not 2 <= page <= self.n_pages or hops > self.n_pages:
                raise PageFormatError("an overflow chain leaving the file")
            raw = self._pages(fd, page, page)
            part = raw[4 : 4 + min(need, self.usable - 4)]
            parts.append(part)
            need -= len(part)
            page = int.from_bytes(raw[:4], "big")
            hops += 1
        return b"".join(parts)

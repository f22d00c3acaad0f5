"""ROS1 bags (format 2.0) and ROS2 bags (sqlite3 or MCAP storage): readers and writers.

Reading needs no ROS install: the message definitions a bag embeds (ROS1 connection records,
the ``message_definitions`` table of a ROS2 sqlite3 bag, MCAP schemas) build the typestore, and
sonarlab's built-in sonar definitions fill in where a bag lacks them (older ROS2 sqlite3 bags).
The sonar topic is chosen as :func:`sonarlab.io.messages.choose_topic` says (the only topic with
a known type or one the mapping describes, else ``topic=``), and its messages are decoded in
batches by :class:`sonarlab.io.messages.MessageDecoder`, never one by one.

ROS1 bags (:class:`Rosbag1Log`)
    Read by sonarlab's own record reader, not ``rosbags.rosbag1.Reader``: it reads the index
    (connection and chunk-info records at ``index_pos``, and the index-data records after each
    chunk), takes each chunk's messages at their indexed offsets with numpy and hands them to the
    decoder in place (a :class:`~sonarlab.io.rosmsg.Packed` block: no per-message objects), which
    is several times faster than iterating rosbags' reader and keeps working when the index is
    missing or damaged.
    Without a usable index (a recording that was cut or never closed: rosbags refuses such bags)
    the file is walked record by record. Messages come in file order (the order they were
    recorded). Chunks compressed with ``bz2`` and ``lz4`` are read as well as plain ones.

ROS2 bags (:class:`Rosbag2Log`)
    A bag folder (with its ``metadata.yaml``, or without it: then every ``.db3`` or ``.mcap`` file
    in the folder is read, in natural name order), or one ``.db3`` file of such a folder. In sqlite3
    storage the rows of the ``messages`` table are read straight from the file's pages with numpy
    (:mod:`sonarlab.io.sqlitefile`; the standard ``sqlite3`` module is too slow per row), and
    through ``sqlite3`` (``SELECT id, timestamp, data FROM messages WHERE topic_id = ? ORDER BY
    id`` in ``fetchmany`` batches) from the first page the fast path does not expect on (damage,
    or a layout it does not read) and for files that were cut or have a journal beside them.
    Either way messages come in the order they were recorded (row order). A ``.db3`` file needs
    no ``metadata.yaml``: its
    ``topics`` table names the topics and types, and bags written by rosbags or ROS 2 Iron and
    newer hold message definitions and the bag metadata (with ``custom_data``) in the database
    too, so a missing ``metadata.yaml`` is not reported as a problem. The pings of MCAP storage
    files are read by sonarlab's MCAP reader (:class:`~sonarlab.io.mcap.McapLog`: they are MCAP
    files, and it reads chunks in place and salvages damaged ones), their topics and definitions
    by ``rosbags.rosbag2.Reader``. Bags compressed by rosbag2 (zstd ``file`` or ``message`` mode)
    are read through ``rosbags.rosbag2.Reader``.

Metadata that sonarlab writes
    Both writers record what a reader needs besides the messages, as text values under these keys:
    ``sonarlab_format`` (``1``), ``sonarlab_version``, ``message`` (``raw_sonar_image`` or
    ``sonar_echo``), ``raw_angle_unit`` (unit of the angles in the messages),
    ``source_raw_angle_unit`` (unit of the device angles of the pings written), ``speed_of_sound``
    (m/s), ``mounting`` (:meth:`Mounting.describe` text, always with an explicit unit) and any
    ``metadata`` the caller adds (for example ``source_sha256`` of the log converted).

    - ROS1: one ``std_msgs/msg/String`` message on the topic ``/sonarlab/metadata`` (written
      before the first ping, at its time) holding the keys as one JSON object. The reader
      reads it back and never offers that topic for pings.
    - ROS2: ``custom_data`` of ``metadata.yaml`` (and of the metadata the storage file keeps),
      each key prefixed ``sonarlab.`` (``sonarlab.mounting: zero=200,direction=1,unit=grad``).

    The readers apply the stored mounting when the caller gives none, and the stored speed of
    sound when the caller keeps the default 1500 m/s (a caller's other value wins).
    :meth:`Log.info` lists the stored keys (without prefix) in ``LogInfo.metadata``.

Damage (every case is a :class:`~sonarlab.types.Problem` in ``LogInfo.problems`` and a
:class:`~sonarlab.DataWarning`; byte offsets are file offsets)

- A ROS1 bag cut short (no index): every complete message before the cut is returned, those in
  the cut chunk too when its codec can recover a prefix (plain chunks; ``lz4`` frames block by
  block; ``bz2`` block by block), and a ``truncated`` problem says where reading stopped (the
  offset of the record the file ends in, or the file size when the file ends between records
  and only the index is missing).
- A ROS1 record or chunk that cannot be read (a length that runs past the end of the file while
  later chunks exist, a header that does not parse, data that does not decompress) is skipped
  and reported as ``corrupt`` at its offset; reading goes on at the next chunk (found through
  the index, or by searching for the next chunk header). Lengths are checked against the file
  and the chunk before anything is allocated, so a corrupt length cannot exhaust memory.
- A ROS1 file cut before its first complete message is a :class:`~sonarlab.LogFormatError`.
- A ROS2 sqlite3 database that is cut short or damaged: the rows sqlite can read are returned;
  the unreadable ranges are skipped and reported (``truncated`` when the file is shorter than
  its header says, else ``corrupt``). A row whose ``data`` is not a BLOB, or whose CDR does not
  decode, is a ``corrupt`` problem naming its row id.
- A message type that sonarlab has no adapter for, with no mapping: the
  :class:`~sonarlab.UnsupportedMessageError` of ``choose_topic``, listing the topics and types
  and showing a ``--map`` example.
"""

from __future__ import annotations

import bz2
import errno
import functools
import json
import re
import shutil
import sqlite3
import struct
import tempfile
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path, PurePath
from typing import IO, Any, Final, Literal

import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from sonarlab._version import __version__
from sonarlab.errors import ConfigError, LogFormatError, UnsupportedFormatError, UnsupportedMessageError
from sonarlab.io.base import DEFAULT_SPEED_OF_SOUND, Log
from sonarlab.io.extra import Extra, check_topics, dumps
from sonarlab.io.messages import (
    Adapter,
    Dialect,
    MessageDecoder,
    WriteType,
    adapter_for,
    choose_topic,
    encode_pings,
    make_typestore,
    normalize_type,
)
from sonarlab.io.rosmsg import Packed
from sonarlab.io.sqlitefile import MessageBlock, PageFormatError, SqliteFile
from sonarlab.io.suggest import SAMPLE_MESSAGES, MessageSample
from sonarlab.types import AngleUnit, FieldMapping, Mounting, PingBatch, ProblemKind, TimeSource, TopicInfo

__all__ = [
    "CUSTOM_DATA_PREFIX",
    "METADATA_TOPIC",
    "ROS1_MAGIC",
    "SQLITE_MAGIC",
    "Rosbag1Log",
    "Rosbag2Log",
    "is_rosbag2_folder",
    "sniff_rosbag1",
    "sniff_rosbag2",
    "write_rosbag1",
    "write_rosbag2",
]

ROS1_MAGIC: Final = b"#ROSBAG V2.0\n"
SQLITE_MAGIC: Final = b"SQLite format 3\x00"
METADATA_TOPIC: Final = "/sonarlab/metadata"
"""ROS1 topic of the one ``std_msgs/msg/String`` message holding sonarlab's metadata as JSON."""
METADATA_TYPE: Final = "std_msgs/msg/String"
CUSTOM_DATA_PREFIX: Final = "sonarlab."
"""Prefix of sonarlab's keys in a ROS2 bag's ``custom_data``."""
METADATA_FORMAT: Final = 1
DEFAULT_BATCH_MESSAGES: Final = 4096
_SAMPLE_READ_BYTES: Final = 64 << 20
"""Most bytes read from the start of a bag for the first messages of topics (choose_topic)."""
ROSBAG2_VERSION: Final = 8
"""metadata.yaml version written: the older of the two rosbags writes (ROS 2 Iron and newer)."""

Storage = Literal["sqlite3", "mcap"]
Compression = Literal["bz2", "lz4"]

_MSG_TYPES: Final[dict[tuple[str, str], str]] = {
    ("ros1", "raw_sonar_image"): "marine_acoustic_msgs/msg/RawSonarImage",
    ("ros1", "sonar_echo"): "ping360_sonar/msg/SonarEcho",
    ("ros2", "raw_sonar_image"): "marine_acoustic_msgs/msg/RawSonarImage",
    ("ros2", "sonar_echo"): "ping360_sonar_msgs/msg/SonarEcho",
}

# ROS1 record op codes (bag format 2.0).
_OP_MSGDATA: Final = 0x02
_OP_BAGHEADER: Final = 0x03
_OP_IDXDATA: Final = 0x04
_OP_CHUNK: Final = 0x05
_OP_CHUNK_INFO: Final = 0x06
_OP_CONNECTION: Final = 0x07
_KNOWN_OPS: Final = frozenset(
    {_OP_MSGDATA, _OP_BAGHEADER, _OP_IDXDATA, _OP_CHUNK, _OP_CHUNK_INFO, _OP_CONNECTION}
)
_CODECS: Final = ("none", "bz2", "lz4")
# A record header holds a few short fields, or a connection's message definition (tens of kB):
# anything longer is a corrupt length, refused before it is read.
_MAX_HEADER_BYTES: Final = 1 << 24
_MSG_OP_FIELD: Final = b"\x04\x00\x00\x00op=\x02"
_CHUNK_OP_FIELD: Final = b"\x04\x00\x00\x00op=\x05"
_RESYNC_BLOCK: Final = 1 << 20
# Rows fetched from SQLite at a time: small enough for the fetched blobs to stay in the CPU cache.
_FETCH_ROWS: Final = 512
_BATCH_BYTES: Final = 6 << 20
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_TIME = struct.Struct("<II")

# What SQLite raises on a damaged file; its messages quote the damaged bytes, which may not be UTF-8.
_SQLITE_ERRORS: Final = (sqlite3.DatabaseError, UnicodeDecodeError)

_FIX_CUT = "the recording or the copy was cut short: copy the bag again from its source"
_FIX_DB = (
    "the database is damaged where sonarlab cannot read around it; "
    "'sqlite3 bag.db3 .recover | sqlite3 fixed.db3' may salvage its rows"
)


def sniff_rosbag1(head: bytes) -> bool:
    """Whether the first bytes of a file are those of a ROS1 bag (format 2.0), or of one cut in its magic."""
    return head.startswith(ROS1_MAGIC) or (len(head) >= 5 and ROS1_MAGIC.startswith(head))


def sniff_rosbag2(head: bytes) -> bool:
    """Whether the first bytes of a file are those of an SQLite database (a ROS2 bag's ``.db3``)."""
    return head.startswith(SQLITE_MAGIC)


def is_rosbag2_folder(path: str | Path) -> bool:
    """Whether ``path`` is a folder holding a ROS2 bag: a ``metadata.yaml``, or ``.db3``/``.mcap`` files."""
    p = Path(path)
    if not p.is_dir():
        return False
    if (p / "metadata.yaml").is_file():
        return True
    return any(child.suffix in (".db3", ".mcap") and child.is_file() for child in p.iterdir())


def _natural_key(name: str) -> list[object]:
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", name)]


def _text_metadata(values: dict[str, Any]) -> dict[str, str]:
    return {str(k): v if isinstance(v, str) else json.dumps(v) for k, v in values.items()}


# -- shared reader behaviour -----------------------------------------------------------------


class _BagLog(Log):
    """What both bag readers share: stored metadata, the decoder and problem bookkeeping."""

    def __init__(
        self,
        path: str | Path,
        *,
        mounting: Mounting | None,
        mapping: FieldMapping | None,
        topic: str | None,
        speed_of_sound: float,
        progress: bool,
        batch_messages: int,
    ) -> None:
        super().__init__(
            path,
            mounting=mounting,
            mapping=mapping,
            topic=topic,
            speed_of_sound=speed_of_sound,
            progress=progress,
        )
        self.batch_messages = max(int(batch_messages), 1)
        self._stored: dict[str, str] = {}
        self._decoder: MessageDecoder | None = None
        self._adapter: Adapter | None = None
        self._topic_name = ""
        self._msgtype = ""

    def _apply_stored(self, stored: Mapping[str, str]) -> None:
        """Take the mounting and speed of sound a sonarlab-written bag records (see :class:`Log`)."""
        self._stored = dict(stored)
        super()._apply_stored(stored)

    def _choose(self, topics: Sequence[tuple[str, str]], typestore: Any) -> None:
        offered = [(t, ty) for t, ty in topics if t != METADATA_TOPIC]
        self._topic_name, self._msgtype, self._adapter = choose_topic(
            str(self.path),
            offered,
            typestore,
            requested=self.topic,
            mapping=self.mapping,
            sample=self._sample,
        )

    def _sample(self, topics: Sequence[str]) -> dict[str, MessageSample]:
        """The first messages of ``topics``, for choose_topic's ranking (see :mod:`sonarlab.io.suggest`)."""
        del topics
        return {}

    def _new_decoder(self, typestore: Any, encoding: Literal["ros1", "cdr"]) -> MessageDecoder:
        assert self._adapter is not None
        self._decoder = MessageDecoder(
            self._msgtype,
            typestore,
            encoding=encoding,
            adapter=self._adapter,
            mounting=self.mounting,
            speed_of_sound=self.speed_of_sound,
        )
        return self._decoder

    def _report_reasons(
        self, reasons: dict[int, str], where: Callable[[int], tuple[str, int | None]]
    ) -> None:
        """Messages that do not decode become ``corrupt`` problems, one per distinct reason."""
        by_reason: dict[str, list[int]] = {}
        for index, reason in reasons.items():
            by_reason.setdefault(reason, []).append(index)
        for reason, indices in by_reason.items():
            text, offset = where(min(indices))
            self._problem(
                "corrupt",
                f"{len(indices)} message(s) on {self._topic_name} do not decode as {self._msgtype} "
                f"({reason}), the first {text}; they are skipped",
                count=len(indices),
                offset=offset,
                topic=self._topic_name,
            )

    def _emit(self, pending: _Pending) -> None:
        self._problem(pending.kind, pending.message, count=pending.count, offset=pending.offset)

    def _adapter_name(self, topic: str, msgtype: str, typestore: Any) -> str | None:
        if topic == self._topic_name and self._adapter is not None:
            return self._adapter.name
        if topic == METADATA_TOPIC:
            return None
        adapter = adapter_for(msgtype, typestore, None)
        return None if adapter is None else adapter.name

    @property
    def time_source(self) -> TimeSource:
        """``header`` when every ping read so far took its header stamp, else ``log``."""
        return "log" if self._decoder is None else self._decoder.time_source

    @property
    def raw_angle_unit(self) -> AngleUnit:
        """The unit of the angle field of the chosen topic's messages."""
        assert self._adapter is not None
        return self._adapter.raw_angle_unit

    @property
    def chosen_topic(self) -> str:
        """The topic the pings are read from."""
        return self._topic_name

    def _metadata(self) -> dict[str, str]:
        assert self._adapter is not None
        return {
            **self._stored,
            "topic": self._topic_name,
            "message_type": self._msgtype,
            "adapter": self._adapter.name,
        }


# -- ROS1 records ----------------------------------------------------------------------------


class _Damaged(Exception):  # noqa: N818 - a signal inside the reader, never seen by users
    """A record cannot be read: the file ends inside it (``eof``), or its bytes are corrupt."""

    def __init__(self, reason: str, *, eof: bool) -> None:
        super().__init__(reason)
        self.reason = reason
        self.eof = eof


@dataclass(frozen=True, slots=True)
class _Record:
    pos: int
    op: int | None
    fields: dict[bytes, bytes]
    data_pos: int
    data_len: int

    @property
    def end(self) -> int:
        return self.data_pos + self.data_len


@dataclass(slots=True)
class _Connection:
    id: int
    topic: str
    msgtype: str
    msgdef: str


@dataclass(slots=True)
class _Chunk:
    pos: int
    data_pos: int
    data_len: int
    declared_len: int
    compression: str
    size: int
    complete: bool
    index: dict[int, tuple[int, int]] | None = None
    """Connection id -> (file offset of its index entries, entry count), when indexed."""
    scanned: bool = False
    """Whether the scan walked the chunk (and so reported its damage already)."""


@dataclass(frozen=True, slots=True)
class _Pending:
    """A problem found while scanning, reported by every pass when it reaches ``at``."""

    at: int
    kind: ProblemKind
    message: str
    count: int = 1
    offset: int | None = None


@dataclass(slots=True)
class _Walked:
    """The records of one decompressed chunk, found by walking it."""

    conn: list[int] = field(default_factory=list)
    time: list[int] = field(default_factory=list)
    start: list[int] = field(default_factory=list)
    end: list[int] = field(default_factory=list)
    record: list[int] = field(default_factory=list)
    connections: list[_Connection] = field(default_factory=list)
    stop: int | None = None
    reason: str = ""


def _parse_fields(buf: bytes, start: int, end: int) -> dict[bytes, bytes] | None:
    """``name=value`` fields of a record header, or None when they do not parse."""
    fields: dict[bytes, bytes] = {}
    pos = start
    while pos < end:
        if end - pos < 4:
            return None
        (n,) = _U32.unpack_from(buf, pos)
        pos += 4
        if n > end - pos:
            return None
        name, sep, value = buf[pos : pos + n].partition(b"=")
        if not sep:
            return None
        fields[bytes(name)] = bytes(value)
        pos += n
    return fields


def _field_u32(fields: dict[bytes, bytes], name: bytes) -> int:
    value = fields.get(name)
    if value is None or len(value) != 4:
        raise _Damaged(f"a record lacks its 4-byte {name.decode()!r} field", eof=False)
    return int(_U32.unpack(value)[0])


def _field_u64(fields: dict[bytes, bytes], name: bytes) -> int:
    value = fields.get(name)
    if value is None or len(value) != 8:
        raise _Damaged(f"a record lacks its 8-byte {name.decode()!r} field", eof=False)
    return int(_U64.unpack(value)[0])


def _field_time(fields: dict[bytes, bytes], name: bytes) -> int:
    value = fields.get(name)
    if value is None or len(value) != 8:
        raise _Damaged(f"a record lacks its 8-byte {name.decode()!r} time", eof=False)
    sec, nsec = _TIME.unpack(value)
    return int(sec) * 1_000_000_000 + int(nsec)


def _field_text(fields: dict[bytes, bytes], name: bytes) -> str:
    value = fields.get(name)
    if value is None:
        raise _Damaged(f"a record lacks its {name.decode()!r} field", eof=False)
    try:
        return value.decode()
    except UnicodeDecodeError:
        raise _Damaged(f"the {name.decode()!r} field of a record is not UTF-8 text", eof=False) from None


def _read_record(f: IO[bytes], pos: int, size: int) -> _Record:
    """The record at ``pos``: its header fields and where its data lies (not read).

    Raises:
        _Damaged: the header cannot be read. A data length running past the end of the file is
            not checked here (the caller decides between a cut and a corrupt length).
    """
    if size - pos < 4:
        raise _Damaged("the file ends inside a record's header length", eof=True)
    f.seek(pos)
    (hl,) = _U32.unpack(f.read(4))
    if hl > _MAX_HEADER_BYTES:
        raise _Damaged(f"a record header length of {hl} bytes is implausible", eof=False)
    if size - pos - 4 < hl:
        raise _Damaged(f"the file ends inside a record header of {hl} bytes", eof=True)
    raw = f.read(hl)
    fields = _parse_fields(raw, 0, hl)
    if fields is None:
        raise _Damaged("a record header does not parse into name=value fields", eof=False)
    after = pos + 4 + hl
    if size - after < 4:
        raise _Damaged("the file ends inside a record's data length", eof=True)
    (dl,) = _U32.unpack(f.read(4))
    op_field = fields.get(b"op")
    op = op_field[0] if op_field is not None and len(op_field) == 1 else None
    return _Record(pos, op, fields, after + 4, int(dl))


def _chunk_from(rec: _Record, size: int) -> _Chunk:
    compression = _field_text(rec.fields, b"compression")
    if compression not in _CODECS:
        raise _Damaged(f"chunk compression {compression!r} is not one of {', '.join(_CODECS)}", eof=False)
    stated = _field_u32(rec.fields, b"size")
    present = min(rec.data_len, max(size - rec.data_pos, 0))
    return _Chunk(
        pos=rec.pos,
        data_pos=rec.data_pos,
        data_len=present,
        declared_len=rec.data_len,
        compression=compression,
        size=stated,
        complete=rec.end <= size,
    )


def _connection_from(rec: _Record, data: bytes) -> _Connection:
    conn = _field_u32(rec.fields, b"conn")
    fields = _parse_fields(data, 0, len(data))
    if fields is None:
        raise _Damaged(f"the data of connection record {conn} does not parse", eof=False)
    topic = _field_text(fields, b"topic") if b"topic" in fields else _field_text(rec.fields, b"topic")
    msgtype = _field_text(fields, b"type")
    msgdef = _field_text(fields, b"message_definition") if b"message_definition" in fields else ""
    return _Connection(conn, topic, normalize_type(msgtype), msgdef)


def _index_from(rec: _Record, size: int) -> tuple[int, int, int]:
    """(connection id, entry count, file offset of the entries) of an index data record."""
    ver = _field_u32(rec.fields, b"ver")
    if ver != 1:
        raise _Damaged(f"index data version {ver} is not 1", eof=False)
    conn = _field_u32(rec.fields, b"conn")
    count = _field_u32(rec.fields, b"count")
    if rec.data_len != 12 * count:
        raise _Damaged(f"index data of {rec.data_len} bytes for {count} entries", eof=False)
    if rec.end > size:
        raise _Damaged("the file ends inside an index data record", eof=True)
    return conn, count, rec.data_pos


def _resync(f: IO[bytes], start: int, size: int) -> int | None:
    """Offset of the next readable chunk record at or after ``start``, or None."""
    pos = start
    while pos < size:
        f.seek(pos)
        block = f.read(_RESYNC_BLOCK + 64)
        i = block.find(_CHUNK_OP_FIELD)
        while i >= 0:
            q = pos + i
            # The op field is among the header's first fields (compression, op, size in some order).
            for p in range(q - 4, max(start, q - 72) - 1, -1):
                try:
                    rec = _read_record(f, p, size)
                    if rec.op == _OP_CHUNK and rec.data_pos > q:
                        _chunk_from(rec, size)
                        return p
                except _Damaged:
                    continue
            i = block.find(_CHUNK_OP_FIELD, i + 1)
        pos += _RESYNC_BLOCK
    return None


def _decompress(raw: bytes, chunk: _Chunk) -> bytes:
    """A chunk's records; for a cut chunk, the prefix its codec can recover.

    Raises:
        _Damaged: the data do not decompress, or not to the size the chunk header states.
    """
    if chunk.compression == "none":
        return raw
    try:
        if chunk.compression == "bz2":
            bzd = bz2.BZ2Decompressor()
            out: bytes = bzd.decompress(raw, max_length=chunk.size + 1)
            eof = bzd.eof
        else:
            import lz4.frame  # type: ignore[import-untyped]  # noqa: PLC0415 - only for lz4 chunks

            lzd = lz4.frame.LZ4FrameDecompressor()
            out = lzd.decompress(raw, max_length=chunk.size + 1)
            eof = bool(lzd.eof)
    except (OSError, ValueError, RuntimeError, EOFError) as err:
        raise _Damaged(f"its {chunk.compression} data do not decompress ({err})", eof=False) from None
    if chunk.complete and (not eof or len(out) != chunk.size):
        raise _Damaged(
            f"its {chunk.compression} data decompress to {len(out)} bytes, "
            f"not the {chunk.size} its header states",
            eof=False,
        )
    return out


def _walk_chunk(data: bytes) -> _Walked:
    """Find the message and connection records of a decompressed chunk, in order."""
    out = _Walked()
    pos = 0
    n = len(data)
    unpack = _U32.unpack_from
    while pos < n:
        if n - pos < 4:
            out.stop, out.reason = pos, "the chunk ends inside a record's header length"
            break
        (hl,) = unpack(data, pos)
        hs = pos + 4
        he = hs + hl
        if he + 4 > n:
            out.stop, out.reason = pos, f"a record header of {hl} bytes runs past the end of the chunk"
            break
        (dl,) = unpack(data, he)
        ds = he + 4
        de = ds + dl
        if de > n:
            out.stop, out.reason = pos, f"a record of {dl} data bytes runs past the end of the chunk"
            break
        fields = _parse_fields(data, hs, he)
        if fields is None:
            out.stop, out.reason = pos, "a record header does not parse into name=value fields"
            break
        op_field = fields.get(b"op", b"")
        op = op_field[0] if len(op_field) == 1 else None
        try:
            if op == _OP_MSGDATA:
                conn, stamp = _field_u32(fields, b"conn"), _field_time(fields, b"time")
                out.conn.append(conn)
                out.time.append(stamp)
                out.start.append(ds)
                out.end.append(de)
                out.record.append(pos)
            elif op == _OP_CONNECTION:
                rec = _Record(pos, op, fields, ds, dl)
                out.connections.append(_connection_from(rec, data[ds:de]))
        except _Damaged as err:
            out.stop, out.reason = pos, err.reason
            break
        pos = de
    return out


def _gather_u32(buf: npt.NDArray[np.uint8], pos: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    idx = pos[:, None] + np.arange(4)
    out: npt.NDArray[np.int64] = buf[idx].view("<u4").reshape(len(pos)).astype(np.int64)
    return out


def _locate_indexed(
    data: bytes, record: npt.NDArray[np.int64]
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]] | None:
    """Data start and end of the message records at ``record``, or None if the index does not fit."""
    n = len(data)
    if not len(record):
        return record, record
    if record.min() < 0 or record.max() + 8 > n:
        return None
    buf = np.frombuffer(data, np.uint8)
    hl = _gather_u32(buf, record)
    after = record + 4 + hl
    if (after + 4 > n).any():
        return None
    dl = _gather_u32(buf, after)
    start = after + 4
    end = start + dl
    if (end > n).any():
        return None
    # Each offset must be a message data record: its header holds op=0x02.
    find = data.find
    if not all(find(_MSG_OP_FIELD, s, e) >= 0 for s, e in zip(record.tolist(), after.tolist(), strict=True)):
        return None
    return start, end


@dataclass(slots=True)
class _Ros1Layout:
    """What a scan of a ROS1 bag found."""

    size: int
    connections: dict[int, _Connection] = field(default_factory=dict)
    chunks: list[_Chunk] = field(default_factory=list)
    counts: dict[int, int] = field(default_factory=dict)
    first_ns: dict[int, int] = field(default_factory=dict)
    last_ns: dict[int, int] = field(default_factory=dict)
    pending: list[_Pending] = field(default_factory=list)
    indexed: bool = False

    def note(self, conn: int, times: npt.NDArray[np.int64]) -> None:
        if not len(times):
            return
        self.counts[conn] = self.counts.get(conn, 0) + len(times)
        lo, hi = int(times.min()), int(times.max())
        self.first_ns[conn] = min(self.first_ns.get(conn, lo), lo)
        self.last_ns[conn] = max(self.last_ns.get(conn, hi), hi)


def _index_times(
    f: IO[bytes], entries_at: int, count: int
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """Times (ns) and chunk offsets of ``count`` index entries at ``entries_at``."""
    f.seek(entries_at)
    raw = f.read(12 * count)
    if len(raw) != 12 * count:
        raise _Damaged("the file ends inside index entries", eof=True)
    entries = np.frombuffer(raw, dtype="<u4").reshape(count, 3).astype(np.int64)
    return entries[:, 0] * 1_000_000_000 + entries[:, 1], entries[:, 2]


@dataclass(slots=True)
class _Located:
    """Messages of one chunk: their bytes and where they are."""

    data: bytes
    start: npt.NDArray[np.int64]
    end: npt.NDArray[np.int64]
    time: npt.NDArray[np.int64]
    record: npt.NDArray[np.int64]


class Rosbag1Log(_BagLog):
    """A ROS1 bag (format 2.0), read with sonarlab's own record reader; see the module docstring.

    Args:
        path: The ``.bag`` file.
        mounting: How device angles map to the scan convention; None takes the one a
            sonarlab-written bag stores, else zero 0, direction +1.
        mapping: Field paths for a message type without a built-in adapter.
        topic: The topic to read; needed when several topics hold sonar pings.
        speed_of_sound: m/s; the default 1500 gives way to the value a sonarlab-written bag stores.
        progress: Show a progress bar on stderr while reading.
        batch_messages: Messages decoded at once: whole chunks are gathered until there are at
            least this many.

    Raises:
        LogFormatError: the file is not a ROS1 bag 2.0, is encrypted, or ends (or is damaged)
            before its first complete message.
        UnsupportedMessageError: no topic holds a type sonarlab can read (the message lists them).
        ConfigError: the requested topic is not in the bag, or several sonar topics are.
    """

    format = "rosbag1"

    def __init__(
        self,
        path: str | Path,
        *,
        mounting: Mounting | None = None,
        mapping: FieldMapping | None = None,
        topic: str | None = None,
        speed_of_sound: float = DEFAULT_SPEED_OF_SOUND,
        progress: bool = False,
        batch_messages: int = DEFAULT_BATCH_MESSAGES,
    ) -> None:
        super().__init__(
            path,
            mounting=mounting,
            mapping=mapping,
            topic=topic,
            speed_of_sound=speed_of_sound,
            progress=progress,
            batch_messages=batch_messages,
        )
        self._layout = self._scan()
        conns = sorted(self._layout.connections.values(), key=lambda c: c.id)
        # std_msgs/String of the metadata topic is a standard type: its (possibly damaged) copy is not needed.
        definitions = {c.msgtype: c.msgdef for c in conns if c.msgdef and c.topic != METADATA_TOPIC}
        self._typestore = _typestore("ros1", tuple(sorted(definitions.items())))
        topics = list(dict.fromkeys((c.topic, c.msgtype) for c in conns))
        self._choose(topics, self._typestore)
        self._conn_ids = frozenset(
            c.id for c in conns if c.topic == self._topic_name and c.msgtype == self._msgtype
        )
        self._apply_stored(self._read_stored())

    def _sample(self, topics: Sequence[str]) -> dict[str, MessageSample]:
        """The first messages of ``topics`` from the bag's first chunks (at most 64 MiB of them)."""
        out: dict[str, MessageSample] = {}
        with self.path.open("rb") as f:
            for topic in topics:
                ids = frozenset(c.id for c in self._layout.connections.values() if c.topic == topic)
                raw: list[bytes] = []
                times: list[int] = []
                read = 0
                for chunk in self._layout.chunks:
                    found = self._locate(f, chunk, ids, report=False)
                    read += chunk.data_len
                    if found is not None:
                        for a, b, t in zip(
                            found.start.tolist(), found.end.tolist(), found.time.tolist(), strict=True
                        ):
                            raw.append(found.data[a:b])
                            times.append(t)
                    if len(raw) >= SAMPLE_MESSAGES or read >= _SAMPLE_READ_BYTES:
                        break
                if raw:
                    out[topic] = MessageSample(
                        raw[:SAMPLE_MESSAGES], np.asarray(times[:SAMPLE_MESSAGES]), "ros1"
                    )
        return out

    # -- the scan: where everything is ------------------------------------------------------

    def _scan(self) -> _Ros1Layout:
        size = self.path.stat().st_size
        lay = _Ros1Layout(size)
        with self.path.open("rb") as f:
            magic = f.read(len(ROS1_MAGIC))
            if magic != ROS1_MAGIC:
                if magic and ROS1_MAGIC.startswith(magic):
                    raise LogFormatError(
                        f"the file ends at byte {size}, inside the bag's magic line, before its first "
                        "complete message",
                        path=self.path,
                        offset=size,
                        hint=_FIX_CUT,
                    )
                raise UnsupportedFormatError(
                    f"this is not a ROS1 bag of format 2.0 (it starts with {magic!r})",
                    path=self.path,
                    offset=0,
                    hint="ROS1 bags start with '#ROSBAG V2.0'; migrate older bags with 'rosbag fix'",
                )
            start, index_pos, conn_count, chunk_count = self._bag_header(f, size)
            if 0 < index_pos < size:
                try:
                    self._scan_index(f, lay, index_pos, conn_count, chunk_count)
                    lay.indexed = True
                except _Damaged as err:
                    lay = _Ros1Layout(size)
                    lay.pending.append(
                        _Pending(
                            0,
                            "corrupt",
                            f"the bag's index at offset {index_pos} is damaged ({err.reason}); "
                            "the bag was read record by record instead",
                            offset=index_pos,
                        )
                    )
            if not lay.indexed:
                self._scan_records(f, lay, start, index_pos)
            self._complete_scan(f, lay)
        return lay

    def _bag_header(self, f: IO[bytes], size: int) -> tuple[int, int, int, int]:
        pos = len(ROS1_MAGIC)
        try:
            rec = _read_record(f, pos, size)
            if rec.op != _OP_BAGHEADER:
                raise _Damaged(
                    f"the first record has op {rec.op}, not the bag header's {_OP_BAGHEADER}", eof=False
                )
            index_pos = _field_u64(rec.fields, b"index_pos")
            conn_count = _field_u32(rec.fields, b"conn_count")
            chunk_count = _field_u32(rec.fields, b"chunk_count")
            if rec.end > size:
                raise _Damaged("the file ends inside the bag header record", eof=True)
        except _Damaged as err:
            if err.eof:
                raise LogFormatError(
                    f"the file ends at byte {size}, inside the bag header, before its first complete message",
                    path=self.path,
                    offset=pos,
                    hint=_FIX_CUT,
                ) from None
            raise LogFormatError(
                f"the bag header is damaged ({err.reason})",
                path=self.path,
                offset=pos,
                hint="the file is not a readable ROS1 bag; copy it again from its source",
            ) from None
        encryptor = rec.fields.get(b"encryptor")
        if encryptor:
            raise LogFormatError(
                f"the bag is encrypted ({encryptor.decode(errors='replace')})",
                path=self.path,
                offset=pos,
                hint="decrypt it first ('rosbag decrypt'); sonarlab reads unencrypted bags",
            )
        return rec.end, index_pos, conn_count, chunk_count

    def _scan_index(
        self, f: IO[bytes], lay: _Ros1Layout, index_pos: int, conn_count: int, chunk_count: int
    ) -> None:
        """Read the index section: connections, chunk infos, and each chunk's index records."""
        size = lay.size
        pos = index_pos
        for _ in range(conn_count):
            rec = _read_record(f, pos, size)
            if rec.op != _OP_CONNECTION or rec.end > size:
                raise _Damaged(f"the record at offset {pos} is not a connection record", eof=False)
            f.seek(rec.data_pos)
            conn = _connection_from(rec, f.read(rec.data_len))
            lay.connections[conn.id] = conn
            pos = rec.end
        infos: list[tuple[int, dict[int, int]]] = []
        for _ in range(chunk_count):
            rec = _read_record(f, pos, size)
            if rec.op != _OP_CHUNK_INFO or rec.end > size:
                raise _Damaged(f"the record at offset {pos} is not a chunk info record", eof=False)
            if _field_u32(rec.fields, b"ver") != 1:
                raise _Damaged(f"the chunk info at offset {pos} has an unknown version", eof=False)
            count = _field_u32(rec.fields, b"count")
            if rec.data_len != 8 * count:
                raise _Damaged(
                    f"the chunk info at offset {pos} has {rec.data_len} bytes for {count} entries", eof=False
                )
            f.seek(rec.data_pos)
            pairs = np.frombuffer(f.read(rec.data_len), dtype="<u4").reshape(count, 2)
            infos.append((_field_u64(rec.fields, b"chunk_pos"), {int(c): int(n) for c, n in pairs}))
            pos = rec.end
        for chunk_pos, counts in sorted(infos):
            try:
                rec = _read_record(f, chunk_pos, size)
                if rec.op != _OP_CHUNK:
                    raise _Damaged(f"the record there has op {rec.op}, not a chunk's", eof=False)
                if rec.end > size:
                    raise _Damaged(
                        f"its data length of {rec.data_len} bytes runs past the end of the file", eof=False
                    )
                chunk = _chunk_from(rec, size)
            except _Damaged as err:
                n = sum(counts.values())
                lay.pending.append(
                    _Pending(
                        chunk_pos,
                        "corrupt",
                        f"the chunk at offset {chunk_pos} cannot be read ({err.reason}); "
                        f"its {n} message(s) are skipped",
                        count=max(n, 1),
                        offset=chunk_pos,
                    )
                )
                continue
            lay.chunks.append(chunk)
            index: dict[int, tuple[int, int]] = {}
            at = rec.end
            try:
                for _ in range(len(counts)):
                    irec = _read_record(f, at, size)
                    if irec.op != _OP_IDXDATA:
                        raise _Damaged("an index data record was expected after the chunk", eof=False)
                    conn_id, n_entries, entries_at = _index_from(irec, size)
                    index[conn_id] = (entries_at, n_entries)
                    at = irec.end
            except _Damaged:
                continue  # the chunk is walked instead of trusting a partial index
            if all(index.get(c, (0, -1))[1] == n for c, n in counts.items()):
                chunk.index = index

    def _scan_records(self, f: IO[bytes], lay: _Ros1Layout, pos: int, index_pos: int) -> None:
        """Walk the top-level records of a bag without a usable index."""
        size = lay.size
        last: _Chunk | None = None  # the chunk whose index data records may follow
        broken: set[int] = set()  # chunks whose index data records cannot all be trusted
        stopped = False
        while pos < size:
            try:
                rec = _read_record(f, pos, size)
                if rec.op == _OP_CHUNK:
                    chunk = _chunk_from(rec, size)
                    if not chunk.complete:
                        if _resync(f, rec.data_pos, size) is not None:
                            raise _Damaged(
                                f"its data length of {rec.data_len} bytes runs past the end of the file",
                                eof=False,
                            )
                        lay.chunks.append(chunk)  # the file ends inside this chunk
                        stopped = True
                        break
                    lay.chunks.append(chunk)
                    last = chunk
                    pos = rec.end
                    continue
                if rec.end > size:
                    raise _Damaged(
                        f"a record's {rec.data_len} data bytes run past the end of the file", eof=True
                    )
            except _Damaged as err:
                if last is not None:
                    broken.add(last.pos)
                last = None
                resume = _resync(f, pos + 1, size)
                if resume is not None:
                    lay.pending.append(
                        _Pending(
                            pos,
                            "corrupt",
                            f"the record at offset {pos} cannot be read ({err.reason}); the {resume - pos} "
                            f"bytes up to the next chunk at offset {resume} are skipped",
                            offset=pos,
                        )
                    )
                    pos = resume
                    continue
                kind: ProblemKind = "truncated" if err.eof else "corrupt"
                lay.pending.append(
                    _Pending(
                        pos,
                        kind,
                        f"the record at offset {pos} cannot be read ({err.reason}) and no chunk follows: "
                        f"reading stopped there, {size - pos} bytes before the end of the file",
                        offset=pos,
                    )
                )
                stopped = True
                break
            if rec.op == _OP_IDXDATA and last is not None:
                try:
                    conn_id, n_entries, entries_at = _index_from(rec, size)
                    if last.index is None:
                        last.index = {}
                    last.index[conn_id] = (entries_at, n_entries)
                except _Damaged:
                    broken.add(last.pos)
            elif rec.op == _OP_CONNECTION:
                f.seek(rec.data_pos)
                try:
                    conn = _connection_from(rec, f.read(rec.data_len))
                    lay.connections.setdefault(conn.id, conn)
                except _Damaged as err:
                    lay.pending.append(
                        _Pending(
                            pos,
                            "corrupt",
                            f"the connection record at offset {pos} is damaged ({err.reason})",
                            offset=pos,
                        )
                    )
            elif rec.op == _OP_MSGDATA:
                lay.pending.append(
                    _Pending(
                        pos,
                        "skipped",
                        f"a message record outside any chunk, at offset {pos}, is skipped",
                        offset=pos,
                    )
                )
            elif rec.op not in _KNOWN_OPS:
                what = "no op field" if rec.op is None else f"the unknown op {rec.op}"
                lay.pending.append(
                    _Pending(
                        pos,
                        "corrupt",
                        f"a record with {what} ({rec.end - pos} bytes) at offset {pos} is skipped",
                        offset=pos,
                    )
                )
            if rec.op != _OP_IDXDATA:
                last = None
            pos = rec.end
        if not stopped and (index_pos == 0 or index_pos >= size):
            lay.pending.append(
                _Pending(
                    size,
                    "truncated",
                    f"the bag has no index (its header gives index_pos={index_pos}: the recording was not "
                    "closed, or the end of the file was cut off); every record up to the end was read "
                    "in order",
                    offset=size,
                )
            )
        # Index records are complete only when another record follows them: the file may end
        # among the index records of its last chunk.
        if last is not None:
            broken.add(last.pos)
        for chunk in lay.chunks:
            if chunk.pos in broken:
                chunk.index = None

    def _complete_scan(self, f: IO[bytes], lay: _Ros1Layout) -> None:
        """Count messages per connection; walk the chunks that have no index; find connections."""
        for chunk in lay.chunks:
            if chunk.index is not None and chunk.complete:
                try:
                    for conn_id, (entries_at, n_entries) in chunk.index.items():
                        times, _ = _index_times(f, entries_at, n_entries)
                        lay.note(conn_id, times)
                    continue
                except _Damaged:
                    chunk.index = None
            chunk.scanned = True
            f.seek(chunk.data_pos)
            try:
                data = _decompress(f.read(chunk.data_len), chunk)
            except _Damaged as err:
                if chunk.complete:
                    lay.pending.append(
                        _Pending(
                            chunk.pos,
                            "corrupt",
                            f"the chunk at offset {chunk.pos} is skipped: {err.reason}",
                            offset=chunk.pos,
                        )
                    )
                    continue
                data = b""
            walked = _walk_chunk(data)
            for conn in walked.connections:
                lay.connections.setdefault(conn.id, conn)
            conn_arr = np.asarray(walked.conn, np.int64)
            time_arr = np.asarray(walked.time, np.int64)
            for conn_id in np.unique(conn_arr).tolist():
                lay.note(int(conn_id), time_arr[conn_arr == conn_id])
            if not chunk.complete:
                lay.pending.append(
                    _Pending(
                        chunk.pos,
                        "truncated",
                        f"the file ends at byte {lay.size}, inside the chunk at offset {chunk.pos} "
                        f"({chunk.data_len} of its {chunk.declared_len} data bytes are there); "
                        f"{len(walked.conn)} complete message(s), of every topic, were recovered from it",
                        offset=chunk.pos,
                    )
                )
            elif walked.stop is not None:
                lay.pending.append(
                    _Pending(
                        chunk.pos,
                        "corrupt",
                        f"the chunk at offset {chunk.pos} is damaged at byte {walked.stop} of its records "
                        f"({walked.reason}); its records from there on are skipped",
                        offset=chunk.pos,
                    )
                )
        missing = set(lay.counts) - set(lay.connections)
        for chunk in lay.chunks:
            if not missing:
                break
            if chunk.scanned:
                continue
            f.seek(chunk.data_pos)
            try:
                walked = _walk_chunk(_decompress(f.read(chunk.data_len), chunk))
            except _Damaged:
                continue
            for conn in walked.connections:
                lay.connections.setdefault(conn.id, conn)
            missing -= set(lay.connections)
        if missing:
            n = sum(lay.counts.pop(c) for c in missing)
            lay.pending.append(
                _Pending(
                    0,
                    "corrupt",
                    f"{n} message(s) of connection(s) {sorted(missing)} are skipped: the bag holds no "
                    "connection record saying their topic and type",
                    count=n,
                    offset=None,
                )
            )
        if not lay.counts and any(p.kind != "skipped" for p in lay.pending):
            stop = max(lay.pending, key=lambda p: p.at)
            cut = stop.kind == "truncated"
            raise LogFormatError(
                f"the file ends at byte {lay.size}, before its first complete message"
                if cut
                else "no message of the bag can be read (" + "; ".join(p.message for p in lay.pending) + ")",
                path=self.path,
                offset=stop.offset,
                hint=_FIX_CUT if cut else "the bag is damaged throughout; copy it again from its source",
            )

    # -- reading chunks ---------------------------------------------------------------------

    def _locate(
        self, f: IO[bytes], chunk: _Chunk, wanted: frozenset[int], *, report: bool
    ) -> _Located | None:
        """The messages of the ``wanted`` connections in one chunk, in record order."""
        f.seek(chunk.data_pos)
        raw = f.read(chunk.data_len)
        indexed = chunk.index is not None and chunk.complete
        try:
            data = _decompress(raw, chunk)
        except _Damaged as err:
            if report and not chunk.scanned:
                n = sum(c for _, c in chunk.index.values()) if chunk.index else 1
                self._problem(
                    "corrupt",
                    f"the chunk at offset {chunk.pos} is skipped ({n} message(s)): {err.reason}",
                    count=max(n, 1),
                    offset=chunk.pos,
                )
            return None
        if indexed:
            assert chunk.index is not None
            parts = [_index_times(f, at, n) for conn, (at, n) in chunk.index.items() if conn in wanted]
            if not parts:
                return None
            times = np.concatenate([p[0] for p in parts])
            records = np.concatenate([p[1] for p in parts])
            order = np.argsort(records, kind="stable")
            times, records = times[order], records[order]
            found = _locate_indexed(data, records)
            if found is not None:
                return _Located(data, found[0], found[1], times, records)
        walked = _walk_chunk(data)
        if indexed and report:  # the index did not fit: say whether the records or the index are damaged
            if walked.stop is not None:
                self._problem(
                    "corrupt",
                    f"the chunk at offset {chunk.pos} is damaged at byte {walked.stop} of its records "
                    f"({walked.reason}); its records from there on are skipped",
                    offset=chunk.pos,
                )
            else:
                self._problem(
                    "corrupt",
                    f"the index of the chunk at offset {chunk.pos} does not match its records; "
                    "the chunk was read record by record",
                    offset=chunk.pos,
                )
        conn = np.asarray(walked.conn, np.int64)
        keep = np.isin(conn, np.fromiter(wanted, np.int64, len(wanted)))
        if not keep.any():
            return None
        return _Located(
            data,
            np.asarray(walked.start, np.int64)[keep],
            np.asarray(walked.end, np.int64)[keep],
            np.asarray(walked.time, np.int64)[keep],
            np.asarray(walked.record, np.int64)[keep],
        )

    def _read_stored(self) -> dict[str, str]:
        """The JSON object of the ``/sonarlab/metadata`` message, if the bag has one."""
        lay = self._layout
        wanted = frozenset(c.id for c in lay.connections.values() if c.topic == METADATA_TOPIC)
        if not wanted:
            return {}
        with self.path.open("rb") as f:
            for chunk in lay.chunks:
                found = self._locate(f, chunk, wanted, report=False)
                if found is None or not len(found.start):
                    continue
                payload = found.data[int(found.start[0]) : int(found.end[0])]
                try:
                    text = self._typestore.deserialize_ros1(payload, METADATA_TYPE).data
                    values = json.loads(text)
                    if not isinstance(values, dict):
                        raise TypeError("not a JSON object")
                except Exception as err:  # noqa: BLE001 - rosbags and json raise many kinds
                    lay.pending.append(
                        _Pending(
                            0,
                            "corrupt",
                            f"the sonarlab metadata message on {METADATA_TOPIC} cannot be read ({err}); "
                            "the stored mounting and speed of sound are not applied",
                            offset=chunk.pos,
                        )
                    )
                    return {}
                return _text_metadata(values)
        return {}

    def _read(self) -> Iterator[PingBatch]:
        lay = self._layout
        decoder = self._new_decoder(self._typestore, "ros1")
        pending = sorted(lay.pending, key=lambda p: p.at)
        k = 0
        found_in: list[tuple[_Chunk, _Located]] = []
        plain: dict[int, int] = {}  # chunk offset -> its data offset, for uncompressed chunks

        def flush() -> PingBatch:
            # The decoder reads the messages in place (one block, offsets into it): one chunk's
            # data as it is, or several chunks' data joined.
            if len(found_in) == 1:
                ((_, one),) = found_in
                raw = Packed(np.frombuffer(one.data, np.uint8), one.start, one.end)
            else:
                sizes = np.asarray([len(f.data) for _, f in found_in], np.int64)
                base = np.cumsum(sizes) - sizes
                raw = Packed(
                    np.frombuffer(b"".join(f.data for _, f in found_in), np.uint8),
                    np.concatenate([f.start + o for (_, f), o in zip(found_in, base.tolist(), strict=True)]),
                    np.concatenate([f.end + o for (_, f), o in zip(found_in, base.tolist(), strict=True)]),
                )
            t = np.concatenate([f.time for _, f in found_in])
            c = np.concatenate([np.full(len(f.start), ch.pos, np.int64) for ch, f in found_in])
            r = np.concatenate([f.record for _, f in found_in])

            def where(i: int) -> tuple[str, int | None]:
                cp, rp = int(c[i]), int(r[i])
                if cp in plain:
                    return f"at offset {plain[cp] + rp}", plain[cp] + rp
                return f"at byte {rp} of the chunk at offset {cp}", cp

            batch, reasons = decoder.decode(raw, t)
            self._report_reasons(reasons, where)
            found_in.clear()
            return batch

        with (
            self.path.open("rb") as f,
            tqdm(
                total=lay.size,
                unit="B",
                unit_scale=True,
                desc=self.path.name,
                disable=not self.progress,
                leave=False,
                delay=1.0,
            ) as bar,
        ):
            n_found = 0
            for chunk in lay.chunks:
                while k < len(pending) and pending[k].at <= chunk.pos:
                    self._emit(pending[k])
                    k += 1
                bar.update(chunk.data_len)
                found = self._locate(f, chunk, self._conn_ids, report=True)
                if found is None or not len(found.start):
                    continue
                if chunk.compression == "none":
                    plain[chunk.pos] = chunk.data_pos
                found_in.append((chunk, found))
                n_found += len(found.start)
                if n_found >= self.batch_messages:
                    yield flush()
                    n_found = 0
            if found_in:
                yield flush()
        for p in pending[k:]:
            self._emit(p)

    def _topics(self) -> tuple[TopicInfo, ...]:
        lay = self._layout
        out: list[TopicInfo] = []
        by_topic: dict[str, list[_Connection]] = {}
        for conn in sorted(lay.connections.values(), key=lambda c: c.id):
            by_topic.setdefault(conn.topic, []).append(conn)
        for name, conns in by_topic.items():
            ids = [c.id for c in conns]
            firsts = [lay.first_ns[i] for i in ids if i in lay.first_ns]
            lasts = [lay.last_ns[i] for i in ids if i in lay.last_ns]
            out.append(
                TopicInfo(
                    name=name,
                    message_type=conns[0].msgtype,
                    message_count=sum(lay.counts.get(i, 0) for i in ids),
                    t_start_ns=min(firsts) if firsts else None,
                    t_end_ns=max(lasts) if lasts else None,
                    adapter=self._adapter_name(name, conns[0].msgtype, self._typestore),
                )
            )
        return tuple(out)


# -- ROS2 bags -------------------------------------------------------------------------------


@dataclass(slots=True)
class _Ros2Topic:
    name: str
    msgtype: str
    serialization: str
    ids: dict[Path, int] = field(default_factory=dict)
    """Topic id in each sqlite3 storage file."""
    count: int | None = None


@dataclass(slots=True)
class _Ros2Layout:
    storage: Storage
    files: list[Path]
    rosbags_targets: list[Path]
    """What rosbags opens when the bag is read through it (the folder, or each file)."""
    via_rosbags: bool
    """Whether the bag's structure is read through rosbags (MCAP storage, compressed bags)."""
    compressed: bool = False
    """rosbag2 ``file`` or ``message`` compression: the messages are read through rosbags too."""
    custom: dict[str, str] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    pending: list[_Pending] = field(default_factory=list)


def _load_yaml(text: str) -> Any:
    from ruamel.yaml import YAML  # noqa: PLC0415 - only ROS2 bags need YAML

    return YAML(typ="safe", pure=True).load(text)


def _custom_from(info: Any) -> dict[str, str]:
    custom = info.get("custom_data") if isinstance(info, dict) else None
    if not isinstance(custom, dict):
        return {}
    return {str(k): str(v) for k, v in custom.items()}


def _db_header(db: Path) -> tuple[int, bool]:
    """Page size of an SQLite file, and whether the file is shorter than its header says (cut)."""
    size = db.stat().st_size
    with db.open("rb") as f:
        head = f.read(100)
    if len(head) < 100:
        return 4096, True
    (page_size,) = struct.unpack(">H", head[16:18])
    page_size = 65536 if page_size == 1 else max(page_size, 512)
    change, n_pages, valid_for = (
        struct.unpack(">I", head[24:28])[0],
        struct.unpack(">I", head[28:32])[0],
        struct.unpack(">I", head[92:96])[0],
    )
    # The page count in the header counts only when written by the same change (SQLite >= 3.7).
    return page_size, bool(n_pages and change == valid_for and page_size * n_pages > size)


def _db_is_short(db: Path) -> bool:
    """Whether an SQLite file is shorter than its header says (it was cut)."""
    return _db_header(db)[1]


def _lenient_text(raw: bytes) -> str:
    """TEXT values of a damaged database may not be UTF-8: never fail on them."""
    return raw.decode("utf-8", errors="replace")


class _Database(sqlite3.Connection):
    """A connection that may read a scratch copy of the file, removed when it closes."""

    scratch: tempfile.TemporaryDirectory[str] | None = None

    def close(self) -> None:
        super().close()
        if self.scratch is not None:
            self.scratch.cleanup()
            self.scratch = None


def _sqlite_batch(
    blocks: list[MessageBlock], db: Path
) -> tuple[Packed, npt.NDArray[np.int64], Callable[[int], tuple[str, int | None]]]:
    """Messages (in place in one buffer), log times and a locator of rows of blocks."""
    if len(blocks) == 1:
        b = blocks[0]
        buf, starts, ends = b.buf, b.starts, b.ends
    else:
        shift = np.cumsum([0] + [b.buf.size for b in blocks[:-1]])
        buf = np.concatenate([b.buf for b in blocks])
        starts = np.concatenate([b.starts + d for b, d in zip(blocks, shift, strict=True)])
        ends = np.concatenate([b.ends + d for b, d in zip(blocks, shift, strict=True)])
    ids = np.concatenate([b.ids for b in blocks])

    def where(i: int) -> tuple[str, int | None]:
        return f"in row id {int(ids[i])} of {db.name}", None

    return Packed(buf, starts, ends), np.concatenate([b.t_log for b in blocks]), where


def _page_reader(con: sqlite3.Connection, db: Path) -> tuple[SqliteFile, int] | None:
    """The file's pages and the root page of its ``messages`` table, if the fast path can read them."""
    if _db_is_short(db):
        return None
    try:
        columns = [
            (str(r[1]).lower(), str(r[2]).upper(), int(r[5]))
            for r in con.execute("PRAGMA table_info(messages)").fetchall()
        ]
        roots = con.execute(
            "SELECT rootpage FROM sqlite_master WHERE type = 'table' AND name = 'messages'"
        ).fetchall()
        expected = [("id", "INTEGER", 1), ("topic_id", "INTEGER", 0), ("timestamp", "INTEGER", 0)]
        if columns[:3] != expected or [c[0] for c in columns[3:]] != ["data"] or len(roots) != 1:
            return None
        return SqliteFile(db), int(roots[0][0])
    except (*_SQLITE_ERRORS, PageFormatError, OSError, IndexError, TypeError, ValueError):
        return None


@functools.lru_cache(maxsize=16)
def _typestore(dialect: Dialect, definitions: tuple[tuple[str, str], ...]) -> Any:
    """The typestore of a bag's definitions ``(type, .msg text)``; built once per set of them.

    Bags from one recorder share their definitions, and building a store (rosbags generates a
    class per type) costs as much as reading thousands of messages. The store is not changed
    after it is built.
    """
    return make_typestore(dialect, dict(definitions))


def _files_sha256(files: Sequence[Path]) -> tuple[str, int]:
    import hashlib  # noqa: PLC0415

    digest = hashlib.sha256()
    total = 0
    for path in files:
        with path.open("rb") as f:
            while block := f.read(1 << 20):
                digest.update(block)
                total += len(block)
    return digest.hexdigest(), total


class Rosbag2Log(_BagLog):
    """A ROS2 bag: its folder (sqlite3 or mcap storage), or one ``.db3`` file of it.

    See the module docstring for what is read and how damage is handled. The log's identity
    (``LogInfo.sha256``) is the SHA-256 of its storage files' bytes, in order, so a single-file bag
    has the same identity whether opened as a folder or as its ``.db3``.

    Args:
        path: The bag folder, or a ``.db3`` (or ``.mcap``) storage file.
        mounting: How device angles map to the scan convention; None takes the one a
            sonarlab-written bag stores, else zero 0, direction +1.
        mapping: Field paths for a message type without a built-in adapter.
        topic: The topic to read; needed when several topics hold sonar pings.
        speed_of_sound: m/s; the default 1500 gives way to the value a sonarlab-written bag stores.
        progress: Show a progress bar on stderr while reading.
        batch_messages: Messages fetched and decoded at once.

    Raises:
        UnsupportedFormatError: the path is neither a ROS2 bag folder nor a storage file of one.
        LogFormatError: ``metadata.yaml`` or the storage cannot be read at all.
        UnsupportedMessageError: no topic holds a type sonarlab can read (the message lists them),
            or the chosen topic is not CDR-serialized.
        ConfigError: the requested topic is not in the bag, or several sonar topics are.
    """

    format = "rosbag2"

    def __init__(
        self,
        path: str | Path,
        *,
        mounting: Mounting | None = None,
        mapping: FieldMapping | None = None,
        topic: str | None = None,
        speed_of_sound: float = DEFAULT_SPEED_OF_SOUND,
        progress: bool = False,
        batch_messages: int = DEFAULT_BATCH_MESSAGES,
    ) -> None:
        super().__init__(
            path,
            mounting=mounting,
            mapping=mapping,
            topic=topic,
            speed_of_sound=speed_of_sound,
            progress=progress,
            batch_messages=batch_messages,
        )
        self._layout = self._resolve()
        topics, definitions = self._read_topics()
        self._bag_topics = topics
        self._typestore = _typestore("ros2", tuple(sorted(definitions.items())))
        self._choose([(t.name, t.msgtype) for t in topics], self._typestore)
        chosen = next(t for t in topics if t.name == self._topic_name)
        if chosen.serialization != "cdr":
            raise UnsupportedMessageError(
                f"topic {chosen.name!r} is serialized as {chosen.serialization!r}, not CDR",
                path=self.path,
                hint="sonarlab reads CDR-serialized ROS2 topics; choose another with --topic",
            )
        self._chosen = chosen
        stored = {
            k[len(CUSTOM_DATA_PREFIX) :]: v
            for k, v in self._layout.custom.items()
            if k.startswith(CUSTOM_DATA_PREFIX)
        }
        self._apply_stored(stored)
        self._stats: dict[str, tuple[int, int | None, int | None]] | None = None
        self._pass: tuple[int, int | None, int | None] | None = None
        self._inner_time: TimeSource | None = None

    # -- layout -----------------------------------------------------------------------------

    def _resolve(self) -> _Ros2Layout:
        p = self.path
        if p.is_dir():
            meta = p / "metadata.yaml"
            if meta.is_file():
                return self._from_metadata(meta)
            db3 = sorted((c for c in p.iterdir() if c.suffix == ".db3"), key=lambda c: _natural_key(c.name))
            mcaps = sorted(
                (c for c in p.iterdir() if c.suffix == ".mcap"), key=lambda c: _natural_key(c.name)
            )
            if db3:
                lay = _Ros2Layout("sqlite3", db3, db3, via_rosbags=False)
            elif mcaps:
                lay = _Ros2Layout("mcap", mcaps, mcaps, via_rosbags=True)
            else:
                raise UnsupportedFormatError(
                    "this folder holds no metadata.yaml and no .db3 or .mcap file: it is no ROS2 bag",
                    path=p,
                    hint="point sonarlab at a ROS2 bag folder, or at a log file",
                )
        else:
            with p.open("rb") as f:
                head = f.read(16)
            if head.startswith(SQLITE_MAGIC):
                lay = _Ros2Layout("sqlite3", [p], [p], via_rosbags=False)
            elif head.startswith(b"\x89MCAP"):
                lay = _Ros2Layout("mcap", [p], [p], via_rosbags=True)
            elif head and SQLITE_MAGIC.startswith(head):
                raise LogFormatError(
                    f"the database ends at byte {len(head)}, before its first complete message",
                    path=p,
                    offset=len(head),
                    hint=_FIX_CUT,
                )
            else:
                raise UnsupportedFormatError(
                    f"this is neither a ROS2 bag folder nor a .db3 or .mcap file (it starts with {head!r})",
                    path=p,
                    offset=0,
                    hint="point sonarlab at the bag's folder or at its .db3 file",
                )
        lay.custom = self._stored_custom(lay)
        return lay

    def _from_metadata(self, meta: Path) -> _Ros2Layout:
        folder = meta.parent
        try:
            doc = _load_yaml(meta.read_text(encoding="utf-8"))
            info = doc["rosbag2_bagfile_information"]
            storage = str(info["storage_identifier"])
            names = [PurePath(str(x)).name for x in info.get("relative_file_paths") or []]
            mode = str(info.get("compression_mode") or "").lower()
            counts = {
                str(t["topic_metadata"]["name"]): int(t["message_count"])
                for t in info.get("topics_with_message_count") or []
            }
        except Exception as err:  # YAML parsers and bad shapes raise many kinds
            mark = getattr(err, "problem_mark", None)
            problem = getattr(err, "problem", None)
            what = problem if isinstance(problem, str) else " ".join(str(err).split())
            if isinstance(err, KeyError):
                what = f"it has no {err} entry"
            raise LogFormatError(
                f"metadata.yaml cannot be read ({what})",
                path=meta,
                line=None if mark is None else int(mark.line) + 1,
                hint="repair it, or move it away: sonarlab then reads the .db3 or .mcap files directly",
            ) from err
        if storage not in ("sqlite3", "mcap"):
            raise LogFormatError(
                f"the bag's storage is {storage!r}",
                path=meta,
                hint="sonarlab reads ROS2 bags with sqlite3 or mcap storage; "
                "convert it with 'ros2 bag convert'",
            )
        files = [folder / name for name in names]
        present = [f for f in files if f.exists()]
        lay = _Ros2Layout(
            "sqlite3" if storage == "sqlite3" else "mcap",
            present,
            [folder] if len(present) == len(files) else present,
            via_rosbags=storage == "mcap" or mode not in ("", "none"),
            compressed=mode not in ("", "none"),
            custom=_custom_from(info),
            counts=counts,
        )
        for missing in (f for f in files if not f.exists()):
            lay.pending.append(
                _Pending(
                    0,
                    "skipped",
                    f"the storage file {missing.name} that metadata.yaml lists is missing; "
                    "its messages are skipped",
                )
            )
        if not present:
            raise LogFormatError(
                "none of the storage files that metadata.yaml lists exists "
                f"({', '.join(names) or 'none listed'})",
                path=meta,
                hint="copy the bag folder again, with its .db3 or .mcap files",
            )
        if lay.via_rosbags and mode not in ("", "none") and len(present) != len(files):
            raise LogFormatError(
                "a compressed bag's storage files are missing",
                path=meta,
                hint="copy the bag folder again, with all its files",
            )
        return lay

    def _stored_custom(self, lay: _Ros2Layout) -> dict[str, str]:
        """``custom_data`` that a storage file keeps (without metadata.yaml)."""
        first = lay.files[0]
        try:
            if lay.storage == "sqlite3":
                con = self._connect(first)
                try:
                    tables = {
                        r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")
                    }
                    if "metadata" not in tables:
                        return {}
                    row = con.execute("SELECT metadata FROM metadata ORDER BY id DESC LIMIT 1").fetchone()
                finally:
                    con.close()
                return _custom_from(_load_yaml(row[0])) if row else {}
            from mcap.reader import make_reader  # noqa: PLC0415 - only MCAP storage needs it

            with first.open("rb") as f:
                for record in make_reader(f).iter_metadata():
                    if record.name == "rosbag2" and "serialized_metadata" in record.metadata:
                        return _custom_from(_load_yaml(record.metadata["serialized_metadata"]))
        except LogFormatError:
            raise
        except Exception as err:  # noqa: BLE001 - metadata is optional: a file without it is still read
            lay.pending.append(
                _Pending(
                    0,
                    "corrupt",
                    f"the bag metadata kept in {first.name} cannot be read ({type(err).__name__}: {err}); "
                    "a mounting or speed of sound stored there is not applied",
                )
            )
            return {}
        return {}

    def _connect(self, db: Path) -> _Database:
        """A read-only connection; a file shorter than its header says is opened leniently."""
        page, short = _db_header(db)
        source, scratch = db, None
        size = db.stat().st_size
        if short and size % page and size >= page:
            # SQLite reads a last, partial page as if its missing bytes were zeros, which would
            # invent data: read a copy of the whole pages instead (only for a file that was cut).
            scratch = tempfile.TemporaryDirectory(prefix="sonarlab-db3-")
            source = Path(scratch.name) / db.name
            with db.open("rb") as src, source.open("wb") as dst:
                left = size - size % page
                while left > 0 and (block := src.read(min(left, 1 << 20))):
                    dst.write(block)
                    left -= len(block)
        try:
            con = sqlite3.connect(f"{source.resolve().as_uri()}?mode=ro", uri=True, factory=_Database)
        except _SQLITE_ERRORS as err:
            if scratch is not None:
                scratch.cleanup()
            raise LogFormatError(f"the database cannot be opened ({err})", path=db, hint=_FIX_DB) from err
        con.scratch = scratch
        con.text_factory = _lenient_text
        try:
            if short:
                # Lets SQLite use the pages present instead of refusing the whole file.
                con.execute("PRAGMA writable_schema = ON")
            tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        except _SQLITE_ERRORS as err:
            con.close()
            raise LogFormatError(
                f"the database cannot be opened ({err}); it holds {size} bytes"
                + (
                    ", fewer than its header states: it was cut before its first complete message"
                    if short
                    else ""
                ),
                path=db,
                offset=size if short else None,
                hint=_FIX_CUT if short else _FIX_DB,
            ) from err
        if not {"messages", "topics"} <= tables:
            con.close()
            raise UnsupportedFormatError(
                "this SQLite database is no ROS2 bag: it has no 'messages' and 'topics' tables",
                path=db,
                hint="point sonarlab at a ROS2 bag folder or its .db3 file",
            )
        return con

    def _read_topics(self) -> tuple[list[_Ros2Topic], dict[str, str]]:
        lay = self._layout
        topics: dict[str, _Ros2Topic] = {}
        definitions: dict[str, str] = {}
        if not lay.via_rosbags:
            for db in lay.files:
                con = self._connect(db)
                try:
                    rows = con.execute(
                        "SELECT id, name, type, serialization_format FROM topics ORDER BY id"
                    ).fetchall()
                except _SQLITE_ERRORS as err:
                    con.close()
                    if _db_is_short(db):
                        size = db.stat().st_size
                        raise LogFormatError(
                            f"the database ends at byte {size}, before its first complete message "
                            f"(its table of topics cannot be read: {err})",
                            path=db,
                            offset=size,
                            hint=_FIX_CUT,
                        ) from err
                    raise LogFormatError(
                        f"the table of topics cannot be read ({err})", path=db, hint=_FIX_DB
                    ) from err
                defs: list[Any] = []
                try:
                    tables = {
                        r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")
                    }
                    if "message_definitions" in tables:
                        defs = con.execute(
                            "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions"
                        ).fetchall()
                except _SQLITE_ERRORS as err:
                    lay.pending.append(
                        _Pending(
                            0,
                            "corrupt",
                            f"the message definitions in {db.name} cannot be read ({err}); "
                            "sonarlab's built-in definitions are used",
                        )
                    )
                finally:
                    con.close()
                for tid, name, msgtype, ser in rows:
                    if type(tid) is not int or not isinstance(name, str) or not isinstance(msgtype, str):
                        lay.pending.append(
                            _Pending(
                                0, "corrupt", f"a malformed row of the topics table of {db.name} is skipped"
                            )
                        )
                        continue
                    entry = topics.setdefault(
                        str(name), _Ros2Topic(str(name), normalize_type(str(msgtype)), str(ser))
                    )
                    entry.ids[db] = int(tid)
                for msgtype, encoding, text in defs:
                    if encoding == "ros2msg" and text:
                        definitions.setdefault(normalize_type(str(msgtype)), str(text))
            for entry in topics.values():
                entry.count = lay.counts.get(entry.name)
            return list(topics.values()), definitions
        from rosbags.interfaces import MessageDefinitionFormat  # noqa: PLC0415
        from rosbags.rosbag2 import Reader  # noqa: PLC0415

        for target in lay.rosbags_targets:
            try:
                with Reader(target) as reader:
                    conns = list(reader.connections)
            except Exception as err:
                raise LogFormatError(
                    f"the bag cannot be opened ({type(err).__name__}: {err})",
                    path=target,
                    hint="for MCAP storage, 'sonarlab info <file>.mcap' reads the file itself and "
                    "salvages what it can; else copy the bag again",
                ) from err
            for c in conns:
                ser = getattr(c.ext, "serialization_format", "cdr")
                entry = topics.setdefault(
                    c.topic, _Ros2Topic(c.topic, normalize_type(c.msgtype), str(ser), count=0)
                )
                entry.count = (entry.count or 0) + int(c.msgcount)
                if c.msgdef.format == MessageDefinitionFormat.MSG and c.msgdef.data:
                    definitions.setdefault(normalize_type(c.msgtype), c.msgdef.data)
        return list(topics.values()), definitions

    def _sample(self, topics: Sequence[str]) -> dict[str, MessageSample]:
        """The first messages of ``topics``: rows of the first ``.db3``, or through rosbags."""
        lay = self._layout
        found: dict[str, tuple[list[bytes], list[int]]] = {}
        if not lay.via_rosbags:
            db = lay.files[0]
            con = self._connect(db)
            try:
                for t in self._bag_topics:
                    if t.name in topics and db in t.ids:
                        rows = con.execute(
                            "SELECT timestamp, data FROM messages WHERE topic_id = ? ORDER BY id LIMIT ?",
                            (t.ids[db], SAMPLE_MESSAGES),
                        ).fetchall()
                        good = [
                            (int(ts), bytes(d)) for ts, d in rows if type(ts) is int and isinstance(d, bytes)
                        ]
                        found[t.name] = ([d for _, d in good], [ts for ts, _ in good])
            finally:
                con.close()
        else:
            from rosbags.rosbag2 import Reader  # noqa: PLC0415

            with Reader(lay.rosbags_targets[0]) as reader:
                conns = [c for c in reader.connections if c.topic in topics]
                seen = 0
                for conn, stamp, data in reader.messages(connections=conns):
                    raw, times = found.setdefault(conn.topic, ([], []))
                    if len(raw) < SAMPLE_MESSAGES:
                        raw.append(bytes(data))
                        times.append(int(stamp))
                    seen += len(data)
                    full = all(len(found[t][0]) >= SAMPLE_MESSAGES for t in topics if t in found)
                    if seen >= _SAMPLE_READ_BYTES or (full and len(found) == len(conns)):
                        break
        return {t: MessageSample(r, np.asarray(ts, np.int64), "cdr") for t, (r, ts) in found.items() if r}

    # -- reading ----------------------------------------------------------------------------

    def _identity(self) -> tuple[str, int]:
        return _files_sha256(self._layout.files)

    def _read(self) -> Iterator[PingBatch]:
        decoder = self._new_decoder(self._typestore, "cdr")
        self._inner_time = None
        for p in self._layout.pending:
            self._emit(p)
        if self._layout.storage == "mcap" and not self._layout.compressed:
            yield from self._mcap_pings()
            return
        stats = [0, None, None]
        total = self._chosen.count
        with tqdm(
            total=total,
            unit="msg",
            unit_scale=True,
            desc=self.path.name,
            disable=not self.progress,
            leave=False,
            delay=1.0,
        ) as bar:
            source = self._rosbags_batches() if self._layout.via_rosbags else self._sqlite_batches()
            for raw, t_log, where in source:
                bar.update(len(raw))
                if not raw:
                    continue
                stats[0] = int(stats[0] or 0) + len(raw)
                lo, hi = int(t_log.min()), int(t_log.max())
                stats[1] = lo if stats[1] is None else min(int(stats[1]), lo)
                stats[2] = hi if stats[2] is None else max(int(stats[2]), hi)
                batch, reasons = decoder.decode(raw, t_log)
                self._report_reasons(reasons, where)
                yield batch
        read = int(stats[0] or 0)
        stated = self._chosen.count
        if stated is not None and read < stated and not self._problems:
            self._problem(
                "corrupt",
                f"the bag's metadata counts {stated} message(s) on {self._topic_name}, but its storage "
                f"holds {read} that can be read",
                count=stated - read,
                topic=self._topic_name,
            )
        self._pass = (read, stats[1], stats[2])

    def _mcap_pings(self) -> Iterator[PingBatch]:
        """The pings of MCAP storage files, read by sonarlab's MCAP reader (they are MCAP files)."""
        from sonarlab.io.mcap import McapLog  # noqa: PLC0415 - only MCAP storage needs it

        count, first, last = 0, None, None
        for path in self._layout.files:
            try:
                inner = McapLog(
                    path,
                    mounting=self.mounting,
                    mapping=self.mapping,
                    topic=self._topic_name,
                    speed_of_sound=self.speed_of_sound,
                    progress=self.progress,
                    batch_messages=self.batch_messages,
                )
            except ConfigError:
                continue  # a file of a split bag without the topic
            except (LogFormatError, UnsupportedMessageError) as err:
                self._problem(
                    "corrupt", f"the storage file {path.name} is skipped: {err}", topic=self._topic_name
                )
                continue
            try:
                for batch in inner.pings():
                    if batch.log_time_ns is not None and len(batch):
                        lo, hi = int(batch.log_time_ns.min()), int(batch.log_time_ns.max())
                        first = lo if first is None else min(first, lo)
                        last = hi if last is None else max(last, hi)
                    count += len(batch)
                    yield batch
            finally:
                self._problems.extend(inner.problems)  # the MCAP reader has warned about them
                if count:
                    self._inner_time = inner.time_source
        self._pass = (self._chosen.count or count, first, last)

    @property
    def time_source(self) -> TimeSource:
        """``header`` when every ping read so far took its header stamp, else ``log``."""
        if self._layout.storage == "mcap" and not self._layout.compressed:
            return self._inner_time or "log"
        return super().time_source

    def _sqlite_batches(
        self,
    ) -> Iterator[tuple[Packed, npt.NDArray[np.int64], Callable[[int], tuple[str, int | None]]]]:
        for db in self._layout.files:
            tid = self._chosen.ids.get(db)
            if tid is None:
                continue
            try:
                con = self._connect(db)
            except LogFormatError as err:
                self._problem(
                    "corrupt", f"the storage file {db.name} is skipped: {err}", topic=self._topic_name
                )
                continue
            reported = len(self._problems)
            try:
                pending: list[MessageBlock] = []
                n_pending = size = 0
                for block in self._blocks(con, db, tid):
                    if pending and size + block.buf.size > _BATCH_BYTES:
                        # a block of the page reader holds about as many bytes as a batch:
                        # joining two would copy both into a batch of twice the bytes
                        yield _sqlite_batch(pending, db)
                        pending, n_pending, size = [], 0, 0
                    pending.append(block)
                    n_pending += len(block.ids)
                    size += block.buf.size
                    # large messages (multibeam images) make a batch by their bytes
                    if n_pending >= self.batch_messages or size >= _BATCH_BYTES:
                        yield _sqlite_batch(pending, db)
                        pending, n_pending, size = [], 0, 0
                if pending:
                    yield _sqlite_batch(pending, db)
            finally:
                con.close()
            if _db_is_short(db) and not any(p.kind == "truncated" for p in self._problems[reported:]):
                # SQLite reads the pages present without complaint: the rows of the missing ones are lost.
                size = db.stat().st_size
                self._problem(
                    "truncated",
                    f"{db.name} is cut short: it ends at byte {size}, before the end its header states; "
                    "the rows of its missing pages are lost",
                    offset=size,
                    topic=self._topic_name,
                )

    def _blocks(self, con: sqlite3.Connection, db: Path, tid: int) -> Iterator[MessageBlock]:
        """The topic's rows of one storage file: from its pages, then through ``sqlite3``.

        ``sqlite3`` takes over from the first row the page reader does not expect (and reports
        it), or reads the whole file when the page reader cannot.
        """
        next_id = -(2**63)
        fast = _page_reader(con, db)
        if fast is not None:
            file, root = fast
            try:
                for b in file.messages(root, tid, self.batch_messages, fixed_stride=True):
                    if b.ids.size:
                        next_id = int(b.ids[-1]) + 1
                        yield b
            except (PageFormatError, OSError, IndexError, ValueError, OverflowError):
                # PageFormatError: what the page reader does not expect; the numpy errors are a
                # safety net, so that a flaw of the fast path costs speed, never the user's rows
                if next_id > 2**63 - 1:
                    return  # the last row read had the largest id there is: none can follow
            else:
                return
        for rows in self._rows(con, db, tid, next_id):
            yield self._row_block(rows, db)

    def _row_block(self, rows: list[Any], db: Path) -> MessageBlock:
        """One fetch of rows, their blobs joined; malformed rows become problems.

        Joining at once lets the rows go while they are still in the cache, and the decoder
        reads the block in place, with no object per message.
        """
        ids, stamps, raw = zip(*rows, strict=True)
        t_log: npt.NDArray[np.int64] | None = None
        if set(map(type, raw)) == {bytes} and set(map(type, stamps)) == {int}:
            try:
                t_log = np.array(stamps, dtype=np.int64)
            except OverflowError:
                t_log = None
        if t_log is None:
            good = self._good_rows(rows, db)
            ids, stamps, raw = zip(*good, strict=True) if good else ((), (), ())
            t_log = np.array(stamps, dtype=np.int64)
        lengths = np.fromiter(map(len, raw), dtype=np.int64, count=len(raw))
        ends = np.cumsum(lengths)
        starts = ends - lengths
        buf = np.frombuffer(b"".join(raw), dtype=np.uint8)
        return MessageBlock(buf, starts, ends, t_log, np.array(ids, dtype=np.int64))

    def _good_rows(self, rows: list[Any], db: Path) -> list[Any]:
        good = []
        for row in rows:
            rid, stamp, data = row
            if type(data) is not bytes:
                what = f"its data is {type(data).__name__}, not a BLOB"
            elif type(stamp) is not int or not -(2**63) <= stamp < 2**63:
                what = f"its timestamp is {stamp!r}, not a 64-bit integer"
            else:
                good.append(row)
                continue
            self._problem(
                "corrupt",
                f"row id {rid} of {db.name} on {self._topic_name} is skipped: {what}",
                topic=self._topic_name,
            )
        return good

    def _rows(
        self, con: sqlite3.Connection, db: Path, tid: int, next_id: int = -(2**63)
    ) -> Iterator[list[Any]]:
        """The topic's rows from id ``next_id`` on, in id order, in batches, reading around damaged pages."""
        query = "SELECT id, timestamp, data FROM messages WHERE topic_id = ? AND id >= ? ORDER BY id"
        fetch = min(_FETCH_ROWS, self.batch_messages)
        size = fetch
        cursor: sqlite3.Cursor | None = None
        good_singles = 0
        while True:
            try:
                if cursor is None:
                    cursor = con.execute(query, (tid, next_id))
                rows = cursor.fetchmany(size)
            except _SQLITE_ERRORS as err:
                cursor = None
                if size > 1:
                    size = 1  # the failed fetch lost its rows: read them again one by one
                    continue
                resume = self._skip_damage(con, query, tid, next_id)
                short = _db_is_short(db)
                kind: ProblemKind = "truncated" if short else "corrupt"
                if resume is not None:
                    rest = f"rows with ids {max(next_id, 0)} to {resume - 1} are skipped"
                elif next_id == -(2**63):
                    rest = "no row of the topic can be read"
                else:
                    rest = f"no row from id {next_id} on can be read"
                self._problem(
                    kind,
                    f"{db.name} is {'cut short' if short else 'damaged'} ({err}): {rest}",
                    count=max(1, (resume - next_id) if resume is not None else 1),
                    offset=db.stat().st_size if short else None,
                    topic=self._topic_name,
                )
                if resume is None:
                    return
                next_id = resume
                good_singles = 0
                size = fetch
                continue
            if not rows:
                return
            next_id = int(rows[-1][0]) + 1
            if size == 1:
                good_singles += 1
                if good_singles >= 2 * fetch:
                    size = fetch
            yield rows

    @staticmethod
    def _skip_damage(con: sqlite3.Connection, query: str, tid: int, bad: int) -> int | None:
        """The smallest id after ``bad`` from which the query runs again, or None."""

        def readable(start: int) -> bool:
            try:
                con.execute(query + " LIMIT 1", (tid, start)).fetchall()
            except _SQLITE_ERRORS:
                return False
            return True

        lo, step = bad, 1
        while not readable(bad + step):
            lo = bad + step
            step *= 2
            if bad + step >= 2**62:
                return None
        hi = bad + step
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if readable(mid):
                hi = mid
            else:
                lo = mid
        return hi

    def _rosbags_batches(
        self,
    ) -> Iterator[tuple[Sequence[bytes], npt.NDArray[np.int64], Callable[[int], tuple[str, int | None]]]]:
        from rosbags.rosbag2 import Reader  # noqa: PLC0415

        for target in self._layout.rosbags_targets:
            n = 0
            try:
                with Reader(target) as reader:
                    conns = [c for c in reader.connections if c.topic == self._topic_name]
                    if not conns:
                        continue
                    it = reader.messages(connections=conns)
                    while True:
                        raw: list[bytes] = []
                        times: list[int] = []
                        for _, stamp, data in it:
                            raw.append(data)
                            times.append(stamp)
                            if len(raw) >= self.batch_messages:
                                break
                        if not raw:
                            break
                        first = n
                        n += len(raw)

                        def where(
                            i: int, first: int = first, target: Path = target
                        ) -> tuple[str, int | None]:
                            return f"message {first + i} of {target.name}", None

                        yield raw, np.asarray(times, np.int64), where
            except Exception as err:  # noqa: BLE001 - rosbags raises many kinds on damaged bags
                self._problem(
                    "corrupt",
                    f"reading {target.name} stopped after {n} message(s) of {self._topic_name} "
                    f"({type(err).__name__}: {err}); the rest of it is skipped",
                    topic=self._topic_name,
                )

    def _topics(self) -> tuple[TopicInfo, ...]:
        stats = self._topic_stats()
        out = []
        for t in self._bag_topics:
            count, first, last = stats.get(t.name, (t.count or 0, None, None))
            out.append(
                TopicInfo(
                    name=t.name,
                    message_type=t.msgtype,
                    message_count=count,
                    t_start_ns=first,
                    t_end_ns=last,
                    adapter=self._adapter_name(t.name, t.msgtype, self._typestore),
                )
            )
        return tuple(out)

    def _topic_stats(self) -> dict[str, tuple[int, int | None, int | None]]:
        if self._stats is not None:
            return self._stats
        stats: dict[str, tuple[int, int | None, int | None]] = {}
        if not self._layout.via_rosbags:
            names = {(db, tid): t.name for t in self._bag_topics for db, tid in t.ids.items()}
            for db in self._layout.files:
                try:
                    con = self._connect(db)
                    try:
                        rows = con.execute(
                            "SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) "
                            "FROM messages GROUP BY topic_id"
                        ).fetchall()
                    finally:
                        con.close()
                except (*_SQLITE_ERRORS, LogFormatError):
                    continue
                for tid, count, lo, hi in rows:
                    name = names.get((db, tid)) if type(tid) is int else None
                    if name is None or type(lo) is not int or type(hi) is not int:
                        continue
                    old = stats.get(name, (0, None, None))
                    stats[name] = (
                        old[0] + int(count),
                        lo if old[1] is None else min(old[1], lo),
                        hi if old[2] is None else max(old[2], hi),
                    )
        if self._pass is not None and (self._layout.via_rosbags or self._topic_name not in stats):
            stats[self._topic_name] = self._pass
        self._stats = stats
        return stats


# -- writers ---------------------------------------------------------------------------------


def _provenance(
    *,
    message: WriteType,
    message_unit: AngleUnit,
    source_unit: AngleUnit | None,
    speed_of_sound: float,
    mounting: Mounting | None,
    metadata: dict[str, str] | None,
) -> dict[str, str]:
    out = {
        "sonarlab_format": str(METADATA_FORMAT),
        "sonarlab_version": __version__,
        "message": message,
        "raw_angle_unit": message_unit,
        "speed_of_sound": f"{speed_of_sound:g}",
    }
    if source_unit is not None:
        out["source_raw_angle_unit"] = source_unit
    if mounting is not None:
        # The messages may hold angles in another unit than the pings had: give the zero's unit.
        unit = mounting.unit or source_unit
        out["mounting"] = Mounting(mounting.zero, mounting.direction, unit).describe()
    out.update({str(k): str(v) for k, v in (metadata or {}).items()})
    return out


def _check_write(path: Path, message: str, dialect: Literal["ros1", "ros2"]) -> str:
    if message not in ("raw_sonar_image", "sonar_echo"):
        msg = f"message must be 'raw_sonar_image' or 'sonar_echo', got {message!r}"
        raise ValueError(msg)
    if path.exists():
        raise FileExistsError(
            errno.EEXIST, "the bag exists already, and sonarlab does not overwrite bags", str(path)
        )
    return _MSG_TYPES[(dialect, message)]


def _message_unit(message: WriteType, dialect: Literal["ros1", "ros2"]) -> AngleUnit:
    return "grad" if message == "sonar_echo" and dialect == "ros1" else "rad"


def write_rosbag1(
    path: str | Path,
    pings: Iterable[PingBatch],
    *,
    topic: str = "/sonar",
    message: WriteType = "raw_sonar_image",
    speed_of_sound: float = DEFAULT_SPEED_OF_SOUND,
    mounting: Mounting | None = None,
    metadata: dict[str, str] | None = None,
    compression: Compression | None = None,
    chunk_bytes: int = 1 << 20,
    extra: Extra | None = None,
) -> int:
    """Write pings as a ROS1 bag (format 2.0), one message per ping, with rosbags' writer.

    Each ping's log time is its ``t_ns``, and so is its header stamp. sonarlab's metadata (see
    the module docstring) is one JSON ``std_msgs/msg/String`` message on ``/sonarlab/metadata``.

    Args:
        path: The ``.bag`` file to create.
        pings: The batches to write (streamed: nothing is gathered).
        topic: Topic of the pings.
        message: ``raw_sonar_image`` (``marine_acoustic_msgs/msg/RawSonarImage``: every sample
            kept exactly in the narrowest image dtype; angle as device radians) or ``sonar_echo``
            (``ping360_sonar/msg/SonarEcho``: 8-bit samples, angle in gradians, range in whole metres).
        speed_of_sound: m/s, recorded in the messages and the metadata.
        mounting: Recorded; the reader applies it unless given another.
        metadata: More provenance, e.g. ``{"source_sha256": ...}``.
        compression: Chunk compression: None, ``bz2`` or ``lz4``.
        chunk_bytes: Uncompressed bytes per chunk (rosbags' default 1 MiB).
        extra: Streams of JSON records beside the pings, ``{topic: [(t_ns, record), ...]}``, one
            ``std_msgs/msg/String`` topic each (see :mod:`sonarlab.io.extra`).

    Returns:
        The number of pings written.

    Raises:
        FileExistsError: ``path`` exists (bags are never overwritten).
        ValueError: an unknown ``message`` or ``compression``, or pings that do not fit the type
            (samples other than 0..255 as ``sonar_echo``), or times before 1970.
    """
    from rosbags.rosbag1 import Writer  # noqa: PLC0415 - rosbags loads only when bags are written

    p = Path(path)
    msgtype = _check_write(p, message, "ros1")
    check_topics(extra, topic)
    if compression not in (None, "bz2", "lz4"):
        msg = f"compression must be None, 'bz2' or 'lz4', got {compression!r}"
        raise ValueError(msg)
    store = make_typestore("ros1")
    writer = Writer(p)
    if compression is not None:
        writer.set_compression(Writer.CompressionFormat[compression.upper()])
    writer.chunk_threshold = max(int(chunk_bytes), 1)
    written = 0
    source_unit: AngleUnit | None = None
    string_t = store.types[METADATA_TYPE]

    def meta_message() -> bytes:
        values = _provenance(
            message=message,
            message_unit=_message_unit(message, "ros1"),
            source_unit=source_unit,
            speed_of_sound=speed_of_sound,
            mounting=mounting,
            metadata=metadata,
        )
        return bytes(store.serialize_ros1(string_t(data=json.dumps(values, sort_keys=True)), METADATA_TYPE))

    try:
        with writer:
            meta_conn = writer.add_connection(METADATA_TOPIC, METADATA_TYPE, typestore=store)
            conn = writer.add_connection(topic, msgtype, typestore=store)
            for batch in pings:
                if not len(batch):
                    continue
                if int(batch.t_ns.min()) < 0:
                    msg = "ROS1 bags hold times from 1970 on; these pings have earlier times"
                    raise ValueError(msg)
                _, data = encode_pings(
                    batch, store, dialect="ros1", message=message, speed_of_sound=speed_of_sound
                )
                if source_unit is None:
                    source_unit = batch.raw_angle_unit
                    writer.write(meta_conn, int(batch.t_ns[0]), meta_message())
                for stamp, raw in zip(batch.t_ns.tolist(), data, strict=True):
                    writer.write(conn, stamp, raw)
                written += len(batch)
            if source_unit is None:
                writer.write(meta_conn, 0, meta_message())
            for extra_topic, records in (extra or {}).items():
                extra_conn = writer.add_connection(extra_topic, METADATA_TYPE, typestore=store)
                for t_ns, record in records:
                    text = string_t(data=dumps(record))
                    writer.write(extra_conn, int(t_ns), bytes(store.serialize_ros1(text, METADATA_TYPE)))
    except BaseException:
        p.unlink(missing_ok=True)  # no half-written bag is left behind
        raise
    return written


def write_rosbag2(
    path: str | Path,
    pings: Iterable[PingBatch],
    *,
    storage: Storage = "sqlite3",
    topic: str = "/sonar",
    message: WriteType = "raw_sonar_image",
    speed_of_sound: float = DEFAULT_SPEED_OF_SOUND,
    mounting: Mounting | None = None,
    metadata: dict[str, str] | None = None,
    extra: Extra | None = None,
) -> int:
    """Write pings as a ROS2 bag folder (metadata.yaml version 8), one CDR message per ping.

    Each ping's log time is its ``t_ns``, and so is its header stamp. sonarlab's metadata (see
    the module docstring) goes into ``custom_data``, keys prefixed ``sonarlab.``.

    Args:
        path: The bag folder to create.
        pings: The batches to write (streamed: nothing is gathered).
        storage: ``sqlite3`` (``<name>.db3``) or ``mcap`` (``<name>.mcap``).
        topic: Topic of the pings.
        message: ``raw_sonar_image`` (``marine_acoustic_msgs/msg/RawSonarImage``, every sample
            exact) or ``sonar_echo`` (``ping360_sonar_msgs/msg/SonarEcho``: 8-bit samples, angle in
            radians in [-pi, pi), range in whole metres).
        speed_of_sound: m/s, recorded in the messages and the metadata.
        mounting: Recorded; the reader applies it unless given another.
        metadata: More provenance, e.g. ``{"source_sha256": ...}``.
        extra: Streams of JSON records beside the pings, ``{topic: [(t_ns, record), ...]}``, one
            ``std_msgs/msg/String`` topic each (see :mod:`sonarlab.io.extra`).

    Returns:
        The number of pings written.

    Raises:
        FileExistsError: ``path`` exists (bags are never overwritten).
        ValueError: an unknown ``message`` or ``storage``, or pings that do not fit the type.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: PLC0415

    p = Path(path)
    msgtype = _check_write(p, message, "ros2")
    check_topics(extra, topic)
    if storage not in ("sqlite3", "mcap"):
        msg = f"storage must be 'sqlite3' or 'mcap', got {storage!r}"
        raise ValueError(msg)
    store = make_typestore("ros2")
    plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
    writer = Writer(p, version=ROSBAG2_VERSION, storage_plugin=plugin)
    written = 0
    source_unit: AngleUnit | None = None
    try:
        with writer:
            conn = writer.add_connection(topic, msgtype, typestore=store)
            for batch in pings:
                if not len(batch):
                    continue
                _, data = encode_pings(
                    batch, store, dialect="ros2", message=message, speed_of_sound=speed_of_sound
                )
                source_unit = source_unit or batch.raw_angle_unit
                for stamp, raw in zip(batch.t_ns.tolist(), data, strict=True):
                    writer.write(conn, stamp, raw)
                written += len(batch)
            string_t = store.types[METADATA_TYPE]
            for extra_topic, records in (extra or {}).items():
                extra_conn = writer.add_connection(extra_topic, METADATA_TYPE, typestore=store)
                for t_ns, record in records:
                    text = string_t(data=dumps(record))
                    writer.write(extra_conn, int(t_ns), bytes(store.serialize_cdr(text, METADATA_TYPE)))
            values = _provenance(
                message=message,
                message_unit=_message_unit(message, "ros2"),
                source_unit=source_unit,
                speed_of_sound=speed_of_sound,
                mounting=mounting,
                metadata=metadata,
            )
            for key, value in values.items():
                writer.set_custom_data(CUSTOM_DATA_PREFIX + key, value)
    except BaseException:
        shutil.rmtree(p, ignore_errors=True)  # no half-written bag is left behind
        raise
    return written

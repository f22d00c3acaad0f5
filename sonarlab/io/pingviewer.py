"""Ping Viewer sensor logs (``.bin``) of a Blue Robotics Ping360.

The Ping Viewer app writes a big-endian Qt data stream::

    QString     "PingViewer sensor log file"          the magic header
    uint32      version                                1 (the only one there is)
    QString x5  commit, date, tag, OS name, OS version  the app's build and its computer
    int32       sensor family, int32 sensor type       1 = ping family; type 1 Ping1D, 2 Ping360
    then records, to the end of the file:
    QString     time "hh:mm:ss.zzz" elapsed since logging started
    QByteArray  bytes as read from the device

A QString is a uint32 byte count and the text: UTF-16BE in logs written by the official app,
UTF-8 in logs written by some third-party loggers. Each string is decoded on its own, so both
(and a mixture) are read. A QByteArray is a uint32 byte count and the bytes. A count of
0xFFFFFFFF marks a null string or array.

Ping Viewer writes the time strings with the logging computer's digits: a Persian-locale
Windows writes Extended Arabic-Indic digits (U+06F0..U+06F9), a Hindi one Devanagari digits.
Any Unicode decimal digits (``str.isdecimal``, of any script, even mixed) are read, in UTF-16BE
and in UTF-8 (where such a digit takes 2 to 4 bytes, so the string is 12 to 39 bytes long; in
UTF-16BE 24, or up to 42 with digits outside the BMP). The separators ``:`` and ``.`` are ASCII.
The digits of the start time in the file name may be any decimal digits too.

The records' bytes form one continuous stream in the Blue Robotics ping protocol. A record may
hold part of a message or several messages. A message is ``'B' 'R'``, u16 payload length, u16
message id, u8 source and u8 destination device ids, the payload, and a u16 checksum (the sum of
all the preceding bytes of the message, modulo 65536), all little-endian. Pings are the Ping360's
``device_data`` (id 2300) and ``auto_device_data`` (id 2301) messages. These layouts were checked
against ``brping.definitions``. Other messages are counted and reported as ``skipped`` problems,
one per message id.

Times:
    A ping's time is that of the record in which its message starts. The absolute time is the
    logging start time plus the elapsed time. The start time comes from the file name. Ping
    Viewer names its logs ``YYYYMMDD-hhmmsszzz.bin``, and the pattern is found anywhere in the
    name. That time is the logging computer's local wall-clock time and is taken as UTC, unless
    the mapping gives ``utc_offset_h``: ``t_utc = t_local - utc_offset_h``. A mapping
    ``start_ns`` other than 0 overrides the file name; it is a UTC time, so ``utc_offset_h`` does
    not apply to it. (``FieldMapping.start_ns`` defaults to 0, so 0 means "not given".) Either
    way ``time_source`` is ``log``. When the name has no start time and no ``start_ns`` is given,
    times count from 0 and ``time_source`` is ``synthesized``. The elapsed time is a time of day
    that wraps after 24 hours. When it goes back by more than 12 hours, a day is added.

Ranges:
    The log does not record the speed of sound, so the reader's ``speed_of_sound`` ``c`` is used.
    Samples are ``sample_period`` ticks of 25 ns apart in two-way travel time, so
    ``range_step_m = c * sample_period * 25e-9 / 2`` and ``range_start_m = 0``. Angles are
    gradians (400 per turn), ``gain`` is ``gain_setting`` and ``frequency_hz`` is
    ``transmit_frequency * 1000``. A ping's ``n_samples`` is its count of data bytes
    (``data_length``). A ping with fewer samples than its neighbours is NaN-padded in its batch.

Damage:
    A message whose checksum fails is skipped, and the parser resynchronises on the next
    ``BR``. Each damaged stretch of the device stream is one ``corrupt`` problem at its file
    offset, the end of the stream included. A record whose length field points past the end of
    the file either has a corrupt length or is the cut-off last record. The reader looks for
    the next valid record header. When it finds one, the record's data is taken up to it
    (``corrupt``). When it does not, the record's bytes up to the end of the file are used
    (``truncated``). In neither case is memory allocated for the bogus length. A record with a
    malformed time string (not ``hh:mm:ss.zzz`` in decimal digits, or of a length no time string
    has) is skipped up to the next valid record header (``corrupt``; the message quotes the
    string). A log in which no record's time can be read is a :class:`LogFormatError` that says
    so, never a truncation. A file that ends inside a record or a message yields
    every complete message before the cut, plus one ``truncated`` problem at the offset where
    reading stopped (the start of the cut record or message). A file that holds no complete ping
    raises :class:`LogFormatError`, and so does a header that is not Ping Viewer's, is cut short
    or claims an unknown version. ``problems`` are listed in file order.

Limits:
    A record length that is too large but still inside the file cannot be told from a true one.
    Its data then takes in the following record headers, up to its declared end. Those headers
    are reported as ``corrupt`` device bytes, and the pings in that stretch take that record's
    time. The protocol's 16-bit additive checksum misses some multi-byte damage; brping's own
    parser accepts the same messages.

Performance:
    The file is read in blocks of ``chunk_bytes``. Records are chained with numpy: candidate
    record headers are found by their length bytes, each one points at the next record, and
    time strings are checked and decoded as arrays. An exact loop over records takes over only
    at damage or a block's end. Time strings in ASCII digits are checked as bytes; others are
    decoded to code points with numpy (a digit's value looked up once per distinct code point),
    so a Persian log is read on the same fast path. The records' device bytes are joined into
    one buffer per block, with a map from buffer offsets to record times and file offsets.
    Frame candidates (``BR``) and their lengths are found with numpy. The walk over them
    assumes every complete candidate is valid, then checks only the checksums of the messages it
    took (as rows of one strided view when they are alike). If one fails, all candidates are
    checked (``add.reduceat`` over their bounds) and the walk is redone. Ping fields and samples
    are then gathered with numpy.
    The undecided tail of the stream, at most one message long, carries over to the next block,
    so memory does not grow with the file's length.
"""

from __future__ import annotations

import calendar
import itertools
import math
import re
import struct
import time
import unicodedata
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Final, NoReturn

import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from sonarlab.angles import apply_mounting
from sonarlab.errors import ConfigError, LogFormatError
from sonarlab.io.base import DEFAULT_SPEED_OF_SOUND, Log
from sonarlab.types import AngleUnit, FieldMapping, Mounting, PingBatch, TimeSource, TopicInfo

__all__ = [
    "AUTO_DEVICE_DATA",
    "DEVICE_DATA",
    "MAGIC",
    "PingViewerHeader",
    "PingViewerLog",
    "sniff",
    "start_time_from_name",
]

MAGIC: Final = "PingViewer sensor log file"
"""The string every Ping Viewer sensor log starts with."""
HEADER_VERSION: Final = 1
"""The newest header version this reader knows (Ping Viewer accepts 1 to its own version)."""
DEVICE_DATA: Final = 2300
"""Ping360 ``device_data``: a ping the host asked for."""
AUTO_DEVICE_DATA: Final = 2301
"""Ping360 ``auto_device_data``: a ping sent in auto-transmit mode."""
DEFAULT_CHUNK_BYTES: Final = 4 << 20
PING360_ADAPTER: Final = "the Ping360's own ping messages (angle in gradians)"
"""What ``info()`` says the ``ping360`` stream is read as."""

QT_NULL: Final = 0xFFFFFFFF
_MAGIC_UTF16: Final = struct.pack(">I", 2 * len(MAGIC)) + MAGIC.encode("utf-16-be")
_MAGIC_UTF8: Final = struct.pack(">I", len(MAGIC)) + MAGIC.encode("utf-8")
_MAX_HEADER_STRING: Final = 4096  # build info and OS names are short; more is a corrupt length
_HEAD_BYTES: Final = 1 << 16  # holds the longest header those limits allow
_U32: Final = struct.Struct(">I")
_I32: Final = struct.Struct(">i")
_MS_PER_DAY: Final = 86_400_000
_HALF_DAY_MS: Final = _MS_PER_DAY // 2
_SEARCH_BYTES: Final = 1 << 20
_MAX_BATCH_VALUES: Final = 1 << 23  # samples per yielded batch (32 MiB of float32)
_HEADER_BYTES: Final = 8  # 'B' 'R' u16 length, u16 id, u8 src, u8 dst
_FRAME_OVERHEAD: Final = 10  # header and checksum
# Payload bytes before the samples: the fixed fields, ending with u16 data_length (brping).
_STATIC_PAYLOAD: Final = {DEVICE_DATA: 14, AUTO_DEVICE_DATA: 20}
_SENSOR_TYPES: Final = {0: "unknown sensor", 1: "Ping1D echosounder", 2: "Ping360"}

# A record's time string "hh:mm:ss.zzz" (12 characters) is written with the logging computer's
# digits: ASCII, or any other Unicode decimal digits (Extended Arabic-Indic on a Persian Windows,
# Devanagari, full-width...). Its byte count is 12 (ASCII UTF-8) to 42 (UTF-16BE, each digit a
# surrogate pair). The ASCII forms are matched with these byte patterns (the common case).
_TIME_UTF16 = rb"(?:\x00[0-9]){2}\x00:\x00[0-5]\x00[0-9]\x00:\x00[0-5]\x00[0-9]\x00\.(?:\x00[0-9]){3}"
_TIME_UTF8 = rb"[0-9]{2}:[0-5][0-9]:[0-5][0-9]\.[0-9]{3}"
_TIME_RE = re.compile(_TIME_UTF16 + b"|" + _TIME_UTF8)
_TIME_BYTES_MIN: Final = 12
_TIME_BYTES_MAX: Final = 42
# Where a record may start, on resync: a time string length, then a string with the separators of
# "hh:mm:ss.zzz" in place and any characters between them; :func:`_parse_time` decides. (A
# lookahead, so that a false start cannot hide a true one that overlaps it.)
_CHAR16 = rb"(?:[\xd8-\xdb].[\xdc-\xdf].|..)"
_CHAR8 = rb"(?:[\x80-\xff]{1,4}|[0-9])"
_SHAPE16 = rb"%s{2}\x00:%s{2}\x00:%s{2}\x00\.%s{3}" % ((_CHAR16,) * 4)
_SHAPE8 = rb"%s{2}:%s{2}:%s{2}\.%s{3}" % ((_CHAR8,) * 4)
_RECORD_RE = re.compile(rb"(?=\x00\x00\x00[\x0c-\x2a](?:" + _SHAPE16 + b"|" + _SHAPE8 + b"))", re.DOTALL)
_RECORD_HEAD_MAX: Final = 4 + _TIME_BYTES_MAX + 4
# Positions of the digits among the 12 characters of "hh:mm:ss.zzz", and their weights in ms.
_DIGIT_AT = np.array([0, 1, 3, 4, 6, 7, 9, 10, 11])
_DIGIT_MS = np.array([36_000_000, 3_600_000, 600_000, 60_000, 10_000, 1_000, 100, 10, 1])
_DIGIT_POSITIONS: Final = tuple(_DIGIT_AT.tolist())
_DIGIT_WEIGHTS: Final = tuple(_DIGIT_MS.tolist())
_SEPARATORS: Final = ((2, ":"), (5, ":"), (8, "."))

# The fast paths (numpy record chain; walk first, check the walk's checksums after) give the
# results of the exact paths they fall back to. The tests switch them off to check that.
_FAST = True

_NAME_TIME = re.compile(r"(?<!\d)(\d{8})-(\d{9})(?!\d)")  # \d: any decimal digits, as in the records

_FIX_CUT = "the log was cut short: copy it again from the recording computer if you can"

IntArray = npt.NDArray[np.int64]
ByteArray = npt.NDArray[np.uint8]
BoolArray = npt.NDArray[np.bool_]


def sniff(head: bytes) -> bool:
    """Whether the first bytes of a file are a Ping Viewer log header (in UTF-16BE or UTF-8).

    A file cut inside the magic string (8 bytes or more of it) is recognised too, so that the
    reader can say where it ends.
    """
    if head.startswith((_MAGIC_UTF16, _MAGIC_UTF8)):
        return True
    return len(head) >= 8 and (_MAGIC_UTF16.startswith(head) or _MAGIC_UTF8.startswith(head))


def start_time_from_name(name: str) -> int | None:
    """The logging start time that a Ping Viewer file name states, as local wall-clock ns.

    Ping Viewer names logs ``YYYYMMDD-hhmmsszzz.bin``; the pattern is found anywhere in the
    name's stem (``pingviewer-20260601-100000000.bin`` works too).

    Args:
        name: A file name or path.

    Returns:
        Nanoseconds since 1970-01-01 00:00 of the name's wall-clock time, reading it as UTC.
        Subtract the computer's UTC offset to get UTC. Returns None when the name states no
        valid time.
    """
    found = _NAME_TIME.search(Path(name).stem)
    if found is None:
        return None
    day, clock = ("".join(str(unicodedata.decimal(c)) for c in g) for g in found.groups())
    try:
        parsed = time.strptime(day + clock[:6], "%Y%m%d%H%M%S")
    except ValueError:
        return None
    return calendar.timegm(parsed) * 1_000_000_000 + int(clock[6:]) * 1_000_000


@dataclass(frozen=True, slots=True)
class PingViewerHeader:
    """What a Ping Viewer log's header says.

    Attributes:
        version: Header version (1).
        commit: Git hash of the Ping Viewer build that wrote the log.
        date: Date of that build.
        tag: Release tag of that build.
        os_name: Name of the logging computer's operating system.
        os_version: Its version.
        sensor_family: 1 for the Blue Robotics ping family, 0 when unknown.
        sensor_type: The device type: 1 Ping1D, 2 Ping360, 0 unknown.
        encoding: The encoding of the magic header string (``utf-16-be`` or ``utf-8``).
        end: File offset of the first record.
    """

    version: int
    commit: str
    date: str
    tag: str
    os_name: str
    os_version: str
    sensor_family: int
    sensor_type: int
    encoding: str
    end: int

    @property
    def sensor(self) -> str:
        """The sensor type as a name (``Ping360``, ``Ping1D echosounder``, ...)."""
        return _SENSOR_TYPES.get(self.sensor_type, f"sensor type {self.sensor_type}")


@dataclass(frozen=True, slots=True)
class _Segments:
    """Device bytes from consecutive records, and where each record's part of them starts."""

    data: ByteArray
    starts: IntArray  # offset in data where each (non-empty) record part starts, increasing
    ms: IntArray  # that record's elapsed time, ms (day wraps resolved)
    offsets: IntArray  # file offset of that part's first byte


def _decode_text(raw: bytes, prefer_utf16: bool) -> str:
    """Decode one QString's bytes, detecting UTF-16BE or UTF-8 for this string alone."""
    if not raw:
        return ""
    looks_utf16 = len(raw) % 2 == 0 and (b"\x00" in raw or prefer_utf16)
    order = ("utf-16-be", "utf-8") if looks_utf16 else ("utf-8", "utf-16-be")
    for encoding in order:
        try:
            return raw.decode(encoding)
        except UnicodeDecodeError:
            continue
    return raw.decode("utf-8", errors="replace")


def _u16(arr: ByteArray, at: IntArray) -> IntArray:
    """Little-endian u16 values at the byte offsets ``at``."""
    return arr[at].astype(np.int64) | (arr[at + 1].astype(np.int64) << 8)


class PingViewerLog(Log):
    """A Ping Viewer sensor log (``.bin``) of a Ping360; see the module docstring.

    Args:
        path: The ``.bin`` file.
        mounting: How device angles (gradians) map to the scan convention.
        mapping: Only ``start_ns`` (UTC, ns; 0 means not given) and ``utc_offset_h`` (hours to
            subtract from the file name's local time) are used. Other keys are ignored, so one
            mapping can serve a campaign of mixed logs.
        topic: Ignored: a Ping Viewer log holds one stream (named ``ping360`` in ``info()``).
        speed_of_sound: m/s, for the sample spacing; the log does not record it.
        progress: Show a progress bar on stderr while reading.
        chunk_bytes: Bytes read from the file at a time.

    Raises:
        FileNotFoundError: no such file.
        LogFormatError: the header is not a Ping Viewer header, is cut short or is corrupt.
        ConfigError: ``speed_of_sound`` is not a positive number.
    """

    format = "pingviewer"

    def __init__(
        self,
        path: str | Path,
        *,
        mounting: Mounting | None = None,
        mapping: FieldMapping | None = None,
        topic: str | None = None,
        speed_of_sound: float = DEFAULT_SPEED_OF_SOUND,
        progress: bool = False,
        chunk_bytes: int = DEFAULT_CHUNK_BYTES,
    ) -> None:
        super().__init__(
            path,
            mounting=mounting,
            mapping=mapping,
            topic=topic,
            speed_of_sound=speed_of_sound,
            progress=progress,
        )
        if not (math.isfinite(speed_of_sound) and speed_of_sound > 0):
            raise ConfigError(
                f"speed_of_sound must be a positive number of m/s, got {speed_of_sound!r}",
                hint="use about 1500 for sea water, 1480 for fresh water",
            )
        self.chunk_bytes = max(int(chunk_bytes), 1)
        self._size = self.path.stat().st_size
        with self.path.open("rb") as f:
            head = f.read(_HEAD_BYTES)
        self.header = self._parse_header(head)
        self.start_ns, self._time_source, self._start_from = self._resolve_start()
        self._type_counts: dict[int, int] = {}
        self._t_range: tuple[int, int] | None = None

    # -- header and start time --------------------------------------------------------------

    def _parse_header(self, head: bytes) -> PingViewerHeader:
        size = self._size
        if head.startswith(_MAGIC_UTF16):
            encoding, p = "utf-16-be", len(_MAGIC_UTF16)
        elif head.startswith(_MAGIC_UTF8):
            encoding, p = "utf-8", len(_MAGIC_UTF8)
        elif len(head) == size and (_MAGIC_UTF16.startswith(head) or _MAGIC_UTF8.startswith(head)):
            msg = "the file ends inside the Ping Viewer header string"
            raise LogFormatError(msg, path=self.path, offset=size, hint=_FIX_CUT)
        else:
            raise LogFormatError(
                f"not a Ping Viewer sensor log: it does not start with the header string {MAGIC!r} "
                f"(it starts with {head[:16]!r})",
                path=self.path,
                offset=0,
                hint="check that this is the .bin that Ping Viewer wrote, not an export of it",
            )

        def need(n: int, what: str) -> None:
            if p + n > size:
                raise LogFormatError(
                    f"the file ends inside the Ping Viewer header, in the {what} that starts at offset {p}",
                    path=self.path,
                    offset=size,
                    hint=_FIX_CUT,
                )

        need(4, "version")
        version = _U32.unpack_from(head, p)[0]
        if not 1 <= version <= HEADER_VERSION:
            raise LogFormatError(
                f"the Ping Viewer header has version {version}; this sonarlab reads version {HEADER_VERSION}",
                path=self.path,
                offset=p,
                hint="a newer Ping Viewer may have written it: upgrade sonarlab, or report the log",
            )
        p += 4
        texts: list[str] = []
        for what in ("build commit", "build date", "build tag", "OS name", "OS version"):
            need(4, what)
            n = _U32.unpack_from(head, p)[0]
            if n == QT_NULL:
                texts.append("")
                p += 4
                continue
            if n > _MAX_HEADER_STRING:
                raise LogFormatError(
                    f"the Ping Viewer header is corrupt: the {what} claims {n} bytes",
                    path=self.path,
                    offset=p,
                    hint="the file is damaged here; no log reader can recover its records",
                )
            need(4 + n, what)
            texts.append(_decode_text(head[p + 4 : p + 4 + n], encoding == "utf-16-be"))
            p += 4 + n
        need(8, "sensor family and type")
        family = _I32.unpack_from(head, p)[0]
        sensor_type = _I32.unpack_from(head, p + 4)[0]
        commit, date, tag, os_name, os_version = texts
        return PingViewerHeader(
            version, commit, date, tag, os_name, os_version, family, sensor_type, encoding, p + 8
        )

    def _resolve_start(self) -> tuple[int, TimeSource, str]:
        m = self.mapping
        if m is not None and m.start_ns != 0:
            return int(m.start_ns), "log", "mapping start_ns"
        local = start_time_from_name(self.path.name)
        if local is None:
            return 0, "synthesized", "none (times count from 0)"
        offset_h = 0.0 if m is None or m.utc_offset_h is None else float(m.utc_offset_h)
        return local - round(offset_h * 3_600_000_000_000), "log", "file name"

    # -- Log surface ------------------------------------------------------------------------

    @property
    def time_source(self) -> TimeSource:
        """``log`` when the start time is known (file name or ``start_ns``), else ``synthesized``."""
        return self._time_source

    @property
    def raw_angle_unit(self) -> AngleUnit:
        """Ping360 head angles are gradians."""
        return "grad"

    def _metadata(self) -> dict[str, str]:
        h = self.header
        return {
            "header_version": str(h.version),
            "commit": h.commit,
            "date": h.date,
            "tag": h.tag,
            "os_name": h.os_name,
            "os_version": h.os_version,
            "sensor_family": str(h.sensor_family),
            "sensor_type": str(h.sensor_type),
            "sensor": h.sensor,
            "string_encoding": h.encoding,
            "start_ns": str(self.start_ns),
            "start_time_from": self._start_from,
            "speed_of_sound_m_s": f"{self.speed_of_sound:g}",
        }

    def _topics(self) -> tuple[TopicInfo, ...]:
        counts = {k: v for k, v in self._type_counts.items() if v}
        if not counts:
            return ()
        names = {DEVICE_DATA: "ping360.device_data", AUTO_DEVICE_DATA: "ping360.auto_device_data"}
        lo, hi = self._t_range if self._t_range is not None else (None, None)
        return (
            TopicInfo(
                name="ping360",
                message_type=",".join(names[k] for k in sorted(counts)),
                message_count=sum(counts.values()),
                t_start_ns=lo,
                t_end_ns=hi,
                adapter=PING360_ADAPTER,
            ),
        )

    def _read(self) -> Iterator[PingBatch]:
        self._type_counts = {DEVICE_DATA: 0, AUTO_DEVICE_DATA: 0}
        self._t_range = None
        framer = _Framer(self)
        records = _RecordReader(self)
        with (
            self.path.open("rb") as f,
            tqdm(
                total=self._size,
                initial=self.header.end,
                unit="B",
                unit_scale=True,
                desc=self.path.name,
                disable=not self.progress,
                leave=False,
                delay=1.0,
            ) as bar,
        ):
            for segments in records.read(f, bar):
                yield from framer.feed(segments, final=False)
            yield from framer.feed(None, final=True)
        framer.finish(records.truncated, records.malformed)


class _RecordReader:
    """Walks the Qt record stream and hands over device bytes, a block at a time.

    Records are found with numpy (see :func:`_record_chain`). Where that stops short of the
    block's end, at a damaged or incomplete record, an exact loop over records takes over.
    """

    def __init__(self, log: PingViewerLog) -> None:
        self.log = log
        self.size = log._size
        self.truncated: tuple[int, str] | None = None
        self.malformed: tuple[int, str] | None = None  # the first record with a bad time string
        self._last_ms = 0
        self._day = 0

    def read(self, f: IO[bytes], bar: tqdm[NoReturn]) -> Iterator[_Segments]:
        """Yield the device bytes of the records, block by block, reporting damaged records."""
        size = self.size
        chunk = self.log.chunk_bytes
        unpack = _U32.unpack_from
        match = _TIME_RE.fullmatch
        pos = self.log.header.end  # file offset of buf[0]
        f.seek(pos)
        buf = b""
        pending = 0  # data bytes of a record that continue past the buffer
        pending_ms = 0
        while True:
            block = f.read(chunk) if pos + len(buf) < size else b""
            bar.update(max(0, min(pos + len(buf) + len(block), size) - bar.n))
            eof = not block
            buf = buf + block if buf else block
            n = len(buf)
            arr = np.frombuffer(buf, np.uint8)
            head = 0  # bytes at the start of buf that continue the pending record
            if pending:
                head = min(pending, n)
                pending -= head
            p = head
            fast_at = fast_end = fast_ms = np.empty(0, np.int64)
            if _FAST and not pending and p < n:
                fast_at, fast_end, fast_ms = _record_chain(arr, p, size - pos)
                if len(fast_at):
                    p = int(fast_end[-1])
                    if p > n:
                        pending, p = p - n, n
            bounds: list[int] = []  # start, end of each record the exact loop parsed, flat
            other_ms: list[int] = []  # their times when not in ASCII digits, else -1
            jump: int | None = None  # file offset to go on from, after a damaged record
            stop = False
            while not pending:
                if p + 4 > n:
                    break
                tl = unpack(buf, p)[0]
                if _TIME_BYTES_MIN <= tl <= _TIME_BYTES_MAX:
                    q = p + 4 + tl
                    if q + 4 > n:
                        break
                    parsed = -1 if match(buf, p + 4, q) is not None else _parse_time(buf[p + 4 : q])
                    good = parsed is not None  # -1: ASCII digits, whose time is read with numpy below
                    t_ms = -1 if parsed is None else parsed
                else:
                    good = False
                if not good:
                    shown = buf[p + 4 : p + 4 + tl] if _TIME_BYTES_MIN <= tl <= _TIME_BYTES_MAX else None
                    jump, stop = self._bad_time(f, pos + p, tl, shown)
                    break
                dl = unpack(buf, q)[0]
                e = q + 4 + dl
                if dl == QT_NULL:
                    e = q + 4
                elif pos + e > size:
                    e = q + 4 + self._bad_length(f, pos + p, pos + q + 4, dl)
                bounds.append(p)
                bounds.append(e)
                other_ms.append(t_ms)
                if e > n:
                    pending = e - n
                    p = n
                    break
                p = e
            slow = np.asarray(bounds, np.int64).reshape(-1, 2)
            rec_at = np.concatenate((fast_at, slow[:, 0]))
            rec_end = np.concatenate((fast_end, slow[:, 1]))
            slow_ms = np.asarray(other_ms, np.int64)
            in_ascii = slow_ms < 0
            if in_ascii.any():
                at = slow[in_ascii, 0]
                slow_ms[in_ascii] = _elapsed_of(_time_chars(arr, at, arr[at + 3] == 24)[0])
            ms = self._unwrap(np.concatenate((fast_ms, slow_ms)))
            segments, last_ms = self._segments(arr, pos, head, pending_ms, rec_at, rec_end, ms, min(p, n))
            if segments is not None:
                yield segments
            if pending:
                pending_ms = last_ms
            if stop:
                return
            if jump is not None:
                pos = jump
                f.seek(pos)
                buf = b""
                continue
            if eof:
                if pending:
                    self._cut(pos + n, f"the file ends inside the data of a record ({pending} bytes missing)")
                elif p < n:
                    self._cut(pos + p, f"the file ends inside the header of the record at offset {pos + p}")
                return
            buf = buf[p:]
            pos += p

    def _segments(
        self,
        arr: ByteArray,
        pos: int,
        head: int,
        head_ms: int,
        at: IntArray,
        end: IntArray,
        ms: IntArray,
        used: int,
    ) -> tuple[_Segments | None, int]:
        """The device bytes of ``arr[:used]``, and the time of its last record.

        ``arr[:head]`` continues a record of time ``head_ms``; records (header and data) start at
        ``at``, end at ``end`` (perhaps past ``used``, the buffer's end), one after another, and
        have times ``ms``.
        """
        header = 8 + arr[at + 3].astype(np.int64)  # the time string's length is its u32's low byte
        first = at + header
        stops = np.minimum(end, used)
        keep_head = head > 0
        last_ms = int(ms[-1]) if len(ms) else head_ms
        # Device bytes are all bytes but the record headers.
        starts_all = np.concatenate(([0], first)) if keep_head else first
        stops_all = np.concatenate(([head], stops)) if keep_head else stops
        times = np.concatenate(([head_ms], ms)) if keep_head else ms
        removed = np.concatenate(([0], np.cumsum(header))) if keep_head else np.cumsum(header)
        keep = stops_all > starts_all
        if not keep.any():
            return None, last_ms
        if len(at):
            # Keep or drop runs (head; then each record's header and data), one C pass.
            runs = np.empty(2 * len(at) + 1, np.int64)
            runs[0] = head
            runs[1::2] = first - at
            runs[2::2] = stops - first
            flags = np.zeros(len(runs), np.bool_)
            flags[0::2] = True
            data = arr[:used][np.repeat(flags, runs)]
        else:
            data = arr[:used].copy()
        starts = starts_all[keep]
        return (
            _Segments(
                data=data,
                starts=starts - removed[keep],
                ms=times[keep],
                offsets=pos + starts,
            ),
            last_ms,
        )

    def _cut(self, offset: int, message: str) -> None:
        if self.truncated is None:
            self.truncated = (offset, message)

    def _unwrap(self, ms: IntArray) -> IntArray:
        """Elapsed times of consecutive records, with the 24 h wraps of the time of day resolved."""
        if not len(ms):
            return ms
        prev = np.concatenate(([self._last_ms], ms[:-1]))
        day = self._day + np.cumsum(ms < prev - _HALF_DAY_MS)
        self._last_ms = int(ms[-1])
        self._day = int(day[-1])
        return np.asarray(ms + day * _MS_PER_DAY, np.int64)

    def _bad_time(self, f: IO[bytes], at: int, tl: int, raw: bytes | None) -> tuple[int | None, bool]:
        """Skip the record at ``at`` whose time string is malformed: (where to go on, stop?).

        ``raw``: the string's bytes, when its length is one a time string can have.
        """
        if raw is not None:
            what = f"malformed time string {_shown(raw)} (not hh:mm:ss.zzz, in any digits)"
        else:
            what = "null time string" if tl == QT_NULL else f"{tl}-byte time string"
        if self.malformed is None:
            self.malformed = (at, what)
        here = f.tell()
        nxt = self._find_record(f, at + 1)
        f.seek(here)
        if nxt is None:
            self.log._problem(
                "corrupt",
                f"the record at offset {at} has a {what}, and no valid record follows; "
                f"the last {self.size - at} bytes of the file were skipped",
                offset=at,
            )
            return None, True
        self.log._problem(
            "corrupt",
            f"the record at offset {at} has a {what}; {nxt - at} bytes were skipped to "
            f"the next valid record, at offset {nxt}",
            offset=at,
        )
        return nxt, False

    def _bad_length(self, f: IO[bytes], at: int, data_at: int, declared: int) -> int:
        """Data length to use for the record at ``at`` whose length points past the file's end."""
        left = self.size - data_at
        here = f.tell()
        nxt = self._find_record(f, data_at)
        f.seek(here)
        if nxt is None:
            self._cut(
                at,
                f"the file ends inside the record at offset {at}, which declares {declared} data "
                f"bytes of which {left} are present",
            )
            return left
        self.log._problem(
            "corrupt",
            f"the record at offset {at} declares {declared} data bytes, more than the {left} left in "
            f"the file; its data was read up to the next valid record, at offset {nxt}",
            offset=at,
        )
        return nxt - data_at

    def _find_record(self, f: IO[bytes], start: int) -> int | None:
        """File offset of the first valid record header at or after ``start``, streaming."""
        size = self.size
        f.seek(start)
        base = start  # file offset of data[0]
        data = b""
        while base + len(data) < size:
            block = f.read(_SEARCH_BYTES)
            if not block:
                break
            data += block
            at_end = base + len(data) >= size
            # A header found here must be complete (32 bytes at most) to be checked.
            limit = len(data) if at_end else len(data) - _RECORD_HEAD_MAX
            for found in _RECORD_RE.finditer(data):
                i = found.start()
                if i >= limit:
                    break
                tl = data[i + 3]
                if i + 8 + tl > len(data) or _parse_time(data[i + 4 : i + 4 + tl]) is None:
                    continue
                dl = _U32.unpack_from(data, i + 4 + tl)[0]
                if dl == QT_NULL or base + i + 8 + tl + dl <= size:
                    return base + i
            keep = max(limit, 0)
            base += keep
            data = data[keep:]
        return None


class _Framer:
    """Splits the device byte stream into ping-protocol messages and decodes the pings."""

    def __init__(self, log: PingViewerLog) -> None:
        self.log = log
        self.carry: ByteArray = np.empty(0, np.uint8)
        self.starts: IntArray = np.empty(0, np.int64)
        self.ms: IntArray = np.empty(0, np.int64)
        self.offsets: IntArray = np.empty(0, np.int64)
        self.gap_offset: int | None = None  # file offset where unreadable bytes began
        self.gap_bytes = 0
        self.tail: tuple[int, str] | None = None
        self.others: dict[int, list[int]] = {}  # message id -> [count, first file offset]
        self.malformed = 0
        self.malformed_offset = 0
        self.n_pings = 0

    # -- buffer-offset bookkeeping ----------------------------------------------------------

    def _where(self, pos: IntArray) -> tuple[IntArray, IntArray]:
        """Elapsed ms and file offset of the device bytes at buffer offsets ``pos``."""
        k = np.searchsorted(self.starts, pos, side="right") - 1
        return self.ms[k], self.offsets[k] + (pos - self.starts[k])

    def _offset(self, pos: int) -> int:
        return int(self._where(np.array([pos], np.int64))[1][0])

    def _skip(self, a: int, b: int) -> None:
        """Count the buffer bytes [a, b) as not part of any valid message."""
        if b > a:
            if self.gap_offset is None:
                self.gap_offset = self._offset(a)
            self.gap_bytes += b - a

    def _close_gap(self, resumed_at: int | None) -> None:
        if self.gap_offset is None:
            return
        after = (
            f"reading resumed at the next valid message, at offset {resumed_at}"
            if resumed_at is not None
            else "they run to the end of the device stream"
        )
        self.log._problem(
            "corrupt",
            f"{self.gap_bytes} bytes of device data from offset {self.gap_offset} are no valid "
            f"ping-protocol message (bad checksum, length or start bytes); {after}",
            offset=self.gap_offset,
        )
        self.gap_offset = None
        self.gap_bytes = 0

    # -- framing ----------------------------------------------------------------------------

    def feed(self, seg: _Segments | None, *, final: bool) -> Iterator[PingBatch]:
        """Frame the carried bytes plus ``seg``; yield the pings of the complete messages.

        Unless ``final``, a message that may still complete with the next bytes is carried over.
        """
        if seg is not None:
            shift = len(self.carry)
            arr = np.concatenate((self.carry, seg.data)) if shift else seg.data
            self.starts = np.concatenate((self.starts, seg.starts + shift))
            self.ms = np.concatenate((self.ms, seg.ms))
            self.offsets = np.concatenate((self.offsets, seg.offsets))
        else:
            arr = self.carry
        n = len(arr)
        if n == 0:
            if final:
                self._close_gap(None)  # unreadable bytes at the very end are reported too
            return
        cand, end, complete = _candidates(arr)
        starts_c, ends_c = cand[complete], end[complete]
        undecided = cand[~complete]  # messages that need more bytes than there are
        # Walk as if every complete candidate were valid, then check only the walk's messages:
        # when they all pass, the walk over the truly valid ones is the same (they are a subset
        # of the complete ones, so none lies between two that the walk took).
        walk = _chain(starts_c, ends_c, undecided, final=final) if _FAST else None
        if walk is None or not _chain_checksums_ok(arr, walk[0], walk[1]):
            ok = _checksums_ok(arr, starts_c, ends_c)
            walk = _chain(starts_c[ok], ends_c[ok], undecided, final=final)
        accepted, accepted_end, q, stop, gaps = walk
        if len(accepted) and (not gaps or gaps[0][1] != accepted[0]):
            self._close_gap(self._offset(int(accepted[0])))
        for a, v in gaps:
            self._skip(a, v)
            self._close_gap(self._offset(v))
        batches = self._decode(arr, accepted, accepted_end)
        if not final:
            cut = n if stop is None else stop
            self._skip(q, cut)
            self._carry_from(arr, cut)
        else:
            if stop is not None:
                self._skip(q, stop)
                self._close_gap(None)
                need = (
                    f" of the {_FRAME_OVERHEAD + _u16(arr, np.array([stop + 2]))[0]} it declares"
                    if stop + 4 <= n
                    else ""
                )
                self.tail = (
                    self._offset(stop),
                    f"the device stream ends inside a message ({n - stop} bytes{need}); it was left out",
                )
            else:
                self._skip(q, n)
                self._close_gap(None)
            self._carry_from(arr, n)
        yield from batches

    def _carry_from(self, arr: ByteArray, cut: int) -> None:
        """Keep the buffer bytes from ``cut`` on, and their part of the offset map."""
        self.carry = arr[cut:].copy()
        if not len(self.carry):
            self.starts = self.starts[:0]
            self.ms = self.ms[:0]
            self.offsets = self.offsets[:0]
            return
        k = int(np.searchsorted(self.starts, cut, side="right")) - 1
        first_offset = int(self.offsets[k]) + cut - int(self.starts[k])
        self.starts = np.concatenate(([0], self.starts[k + 1 :] - cut))
        self.ms = self.ms[k:].copy()
        self.offsets = np.concatenate(([first_offset], self.offsets[k + 1 :]))

    # -- decoding ---------------------------------------------------------------------------

    def _decode(self, arr: ByteArray, at: IntArray, end: IntArray) -> list[PingBatch]:
        """PingBatches of the ping messages among the accepted messages at ``at``."""
        if not len(at):
            return []
        ids = _u16(arr, at + 4)
        is_ping = (ids == DEVICE_DATA) | (ids == AUTO_DEVICE_DATA)
        if not is_ping.all():
            other_at = at[~is_ping]
            found, first_of, counts = np.unique(ids[~is_ping], return_index=True, return_counts=True)
            for mid, i, count in zip(found.tolist(), first_of.tolist(), counts.tolist(), strict=True):
                entry = self.others.get(mid)
                if entry is None:
                    self.others[mid] = [count, self._offset(int(other_at[i]))]
                else:
                    entry[0] += count
        at, end, ids = at[is_ping], end[is_ping], ids[is_ping]
        if not len(at):
            return []
        auto = ids == AUTO_DEVICE_DATA
        static = np.where(auto, _STATIC_PAYLOAD[AUTO_DEVICE_DATA], _STATIC_PAYLOAD[DEVICE_DATA])
        payload = at + _HEADER_BYTES
        n = end - at - _FRAME_OVERHEAD - static  # sample bytes: the rest of the payload (brping)
        fits = n >= 0
        data_length = np.full(len(at), -1, np.int64)
        data_length[fits] = _u16(arr, (payload + static - 2)[fits])
        good = data_length == n
        if not good.all():
            if self.malformed == 0:
                self.malformed_offset = self._offset(int(at[~good][0]))
            self.malformed += int((~good).sum())
            at, auto, payload, n, static = (x[good] for x in (at, auto, payload, n, static))
            if not len(at):
                return []
        log = self.log
        log._type_counts[DEVICE_DATA] += int((~auto).sum())
        log._type_counts[AUTO_DEVICE_DATA] += int(auto.sum())
        ms, _ = self._where(at)
        t_ns = log.start_ns + ms * 1_000_000
        lo, hi = int(t_ns.min()), int(t_ns.max())
        old = log._t_range
        log._t_range = (lo, hi) if old is None else (min(old[0], lo), max(old[1], hi))
        raw_angle = _u16(arr, payload + 2).astype(np.float64)
        sample_period = _u16(arr, payload + 6).astype(np.float64)
        frequency_hz = (_u16(arr, payload + 8) * 1000).astype(np.float32)
        gain = arr[payload + 1].astype(np.float32)
        # Two-way travel: c * sample_period * 25 ns / 2.
        step = (log.speed_of_sound * sample_period * 12.5e-9).astype(np.float32)
        angle = apply_mounting(raw_angle, "grad", log.mounting)
        first = payload + static
        self.n_pings += len(at)
        batches: list[PingBatch] = []
        for i0, i1 in _row_blocks(n):
            rows = slice(i0, i1)
            batches.append(
                PingBatch(
                    t_ns=t_ns[rows],
                    raw_angle=raw_angle[rows],
                    angle_rad=angle[rows],
                    range_start_m=np.zeros(i1 - i0, np.float32),
                    range_step_m=step[rows],
                    n_samples=n[rows].astype(np.int32),
                    intensities=_gather(arr, first[rows], n[rows]),
                    raw_angle_unit="grad",
                    gain=gain[rows],
                    frequency_hz=frequency_hz[rows],
                )
            )
        return batches

    # -- end of stream ----------------------------------------------------------------------

    def finish(self, record_cut: tuple[int, str] | None, malformed: tuple[int, str] | None = None) -> None:
        """Report what the pass skipped, or raise when it found no ping at all.

        ``malformed``: the first record skipped for its time string, as (offset, what it holds).
        """
        cuts = [c for c in (record_cut, self.tail) if c is not None]
        log = self.log
        if self.n_pings == 0:
            stopped = min((c[0] for c in cuts), default=log._size)
            seen = ", ".join(f"{c} with id {i}" for i, (c, _) in sorted(self.others.items()))
            held = f"; it holds only other ping-protocol messages ({seen})" if seen else ""
            if malformed is not None and log.header.sensor_type in (0, 2):
                # Not a cut: the records are there, but their times cannot be read.
                at, what = malformed
                raise LogFormatError(
                    f"no Ping360 ping could be read: the record at offset {at} has a {what}, and no "
                    f"record after it could be read either{held}",
                    path=log.path,
                    offset=at,
                    hint="Ping Viewer writes each record's time as hh:mm:ss.zzz (in the computer's "
                    "digits, which sonarlab reads in any script); if Ping Viewer wrote this log, "
                    "report it to sonarlab with the log attached",
                )
            if log.header.sensor_type not in (0, 2):
                hint = f"its header says the sensor is a {log.header.sensor}; sonarlab reads Ping360 logs"
            elif cuts:
                hint = _FIX_CUT
            else:
                hint = "the log may have been stopped before the first ping, or cut short: " + _FIX_CUT
            what = (
                "the file is cut before its first complete Ping360 ping"
                if cuts
                else "the file holds no Ping360 ping (device_data 2300 or auto_device_data 2301 message)"
            )
            raise LogFormatError(f"{what}{held}", path=log.path, offset=stopped, hint=hint)
        if self.malformed:
            log._problem(
                "corrupt",
                f"{self.malformed} ping message(s) have a data_length that disagrees with their "
                f"payload length (the first at offset {self.malformed_offset}); they were skipped",
                count=self.malformed,
                offset=self.malformed_offset,
            )
        if cuts:
            offset = min(c[0] for c in cuts)
            log._problem(
                "truncated",
                "; ".join(c[1] for c in cuts) + f"; every complete message before offset {offset} was read",
                offset=offset,
            )
        for mid, (count, first) in sorted(self.others.items()):
            log._problem(
                "skipped",
                f"{count} ping-protocol message(s) with id {mid} ({_message_name(mid)}) were skipped: "
                f"they are not Ping360 pings (the first at offset {first})",
                count=count,
                offset=first,
            )
        # In file order: as found, record damage is seen a block ahead of stream damage.
        log._problems.sort(key=lambda problem: -1 if problem.offset is None else problem.offset)


def _checksums_ok(arr: ByteArray, starts: IntArray, ends: IntArray) -> BoolArray:
    """Whether each message ``arr[start:end]`` ends with the right checksum.

    The checksum is the sum of the bytes before it, mod 65536. Prefix sums are only needed at
    each message's start and at its checksum: one ``add.reduceat`` over the sorted set of those
    points gives them all (overlapping candidates included), faster than a cumulative sum
    over the whole buffer.
    """
    if not len(starts):
        return np.zeros(0, np.bool_)
    points, where = np.unique(np.concatenate((starts, ends - 2)), return_inverse=True)
    prefix = np.zeros(len(points), np.uint32)  # sum of arr[points[0]:points[i]], wrapping
    np.cumsum(np.add.reduceat(arr, points, dtype=np.uint32)[:-1], dtype=np.uint32, out=prefix[1:])
    k = len(starts)
    total = (prefix[where[k:]] - prefix[where[:k]]) & 0xFFFF
    return np.asarray(total == _u16(arr, ends - 2))


def _time_chars(arr: ByteArray, at: IntArray, wide: BoolArray) -> tuple[ByteArray, BoolArray]:
    """The characters of the records' time strings, and whether their high bytes are all zero.

    Returns a (k, 12) array of characters, and for each string whether it has only zero high
    bytes (always True for UTF-8). A record's string starts at byte 4; character i is byte
    ``4 + i`` (UTF-8) or ``4 + 2 i + 1`` (UTF-16BE).
    """
    if wide.all():
        raw = arr[(at + 4)[:, None] + np.arange(24)[None, :]]
        return raw[:, 1::2], ~raw[:, 0::2].any(axis=1)
    chars = np.empty((len(at), 12), np.uint8)
    high_ok = np.ones(len(at), np.bool_)
    for is_wide in (True, False):
        rows = wide if is_wide else ~wide
        if rows.any():
            raw = arr[(at[rows] + 4)[:, None] + np.arange(24 if is_wide else 12)[None, :]]
            if is_wide:
                chars[rows] = raw[:, 1::2]
                high_ok[rows] = ~raw[:, 0::2].any(axis=1)
            else:
                chars[rows] = raw
    return chars, high_ok


# Each character of "hh:mm:ss.zzz" lies between these bounds (what _TIME_RE accepts).
_TIME_LOW = np.frombuffer(b"00:00:00.000", np.uint8)
_TIME_HIGH = np.frombuffer(b"99:59:59.999", np.uint8)


def _elapsed_of(chars: ByteArray) -> IntArray:
    """Milliseconds in validated ``hh:mm:ss.zzz`` strings, given as a (k, 12) character array."""
    return np.asarray((chars[:, _DIGIT_AT].astype(np.int64) - ord("0")) @ _DIGIT_MS, np.int64)


def _record_chain(arr: ByteArray, p0: int, limit: int) -> tuple[IntArray, IntArray, IntArray]:
    """The records that follow one another from ``arr[p0]``, found with numpy.

    Candidate headers are the offsets where the big-endian u32 byte count of the first record's
    time string (12 or 24) recurs. Each candidate with a whole header points at the next record: its start +
    8 + time bytes + data bytes. The chain is followed from ``p0`` (with no loop when the records
    tile the buffer). It stops before the first record whose time string is malformed, whose
    data would end past ``limit`` (the end of the file), or whose successor is not a candidate.
    The exact loop of :meth:`_RecordReader.read` goes on from there.

    Returns:
        The starts and ends (data end, perhaps past the buffer) of the chained records, and
        their elapsed times in ms (before any 24 h wrap is resolved).
    """
    n = len(arr)
    empty = np.empty(0, np.int64)
    if p0 + 4 > n or not _TIME_BYTES_MIN <= arr[p0 + 3] <= _TIME_BYTES_MAX:
        return empty, empty, empty  # the exact loop reads (and reports) any other length
    # The u32 is 00 00 00 18 (24: UTF-16BE) or 00 00 00 0c (12: UTF-8), or another count of up to
    # 42 for other digits, the same in every record of a file: find the first record's low byte,
    # then check the zeros. A record of another width ends the chain (the exact loop reads it).
    cand = np.flatnonzero(arr[p0 + 3 :] == arr[p0 + 3]) + p0
    cand = cand[(arr[cand] == 0) & (arr[cand + 1] == 0) & (arr[cand + 2] == 0)]
    if not len(cand) or cand[0] != p0:
        return empty, empty, empty
    tl = arr[cand + 3].astype(np.int64)
    header_end = cand + 8 + tl
    whole = header_end <= n
    cand, tl, header_end = cand[whole], tl[whole], header_end[whole]
    if not len(cand) or cand[0] != p0:
        return empty, empty, empty
    length_at = header_end - 4
    dl = (
        (arr[length_at].astype(np.int64) << 24)
        | (arr[length_at + 1].astype(np.int64) << 16)
        | (arr[length_at + 2].astype(np.int64) << 8)
        | arr[length_at + 3].astype(np.int64)
    )
    end = np.where(dl == QT_NULL, header_end, header_end + dl)
    nxt = np.searchsorted(cand, end)
    linked = nxt < len(cand)
    linked[linked] = cand[nxt[linked]] == end[linked]
    if len(cand) == 1 or (linked[:-1].all() and (nxt[:-1] == np.arange(1, len(cand))).all()):
        chain = np.arange(len(cand))
    else:
        links, targets = linked.tolist(), nxt.tolist()
        members = [0]
        while links[members[-1]]:
            members.append(targets[members[-1]])
        chain = np.asarray(members, np.int64)
    cand, end = cand[chain], end[chain]
    ms, ok = _chain_times(arr, cand, int(arr[p0 + 3]))
    ok &= end <= limit
    if not ok.all():
        k = int(np.argmin(ok))
        cand, end, ms = cand[:k], end[:k], ms[:k]
    return cand, end, ms


def _chain_times(arr: ByteArray, at: IntArray, tl: int) -> tuple[IntArray, BoolArray]:
    """Elapsed ms in the ``tl``-byte time strings of the records at ``at``, and which are valid.

    ASCII digits (the usual case) are checked as bytes. Other strings are decoded to code points
    with numpy where their layout is fixed: UTF-16BE without surrogates (24 bytes), and UTF-8
    whose digits all take ``w`` bytes (``3 + 9 w``: 21, 30 or 39 bytes). Any other string is not
    valid here; the exact loop reads it (:func:`_parse_time`).
    """
    if tl in (12, 24):
        chars, high_ok = _time_chars(arr, at, np.full(len(at), tl == 24))
        ok = ((chars >= _TIME_LOW) & (chars <= _TIME_HIGH)).all(axis=1) & high_ok
        if ok.all():
            return _elapsed_of(chars), ok
    codes = _code_points(arr, at, tl, chars if tl == 24 else None)
    if codes is None:
        return np.zeros(len(at), np.int64), np.zeros(len(at), np.bool_)
    ok = (codes[:, 2] == ord(":")) & (codes[:, 5] == ord(":")) & (codes[:, 8] == ord("."))
    digits = _decimal_values(codes[:, _DIGIT_AT])
    ok &= (digits >= 0).all(axis=1) & (digits[:, 2] <= 5) & (digits[:, 4] <= 5)
    return np.where(ok, digits @ _DIGIT_MS, 0).astype(np.int64), ok


# UTF-8 lead bytes of a w-byte sequence: (mask, value after masking, payload bits, smallest code).
_UTF8_LEAD: Final = {
    2: (0xE0, 0xC0, 0x1F, 0x80),
    3: (0xF0, 0xE0, 0x0F, 0x800),
    4: (0xF8, 0xF0, 0x07, 0x10000),
}


def _code_points(arr: ByteArray, at: IntArray, tl: int, low: ByteArray | None = None) -> IntArray | None:
    """The 12 code points of each ``tl``-byte time string at ``at + 4``, -1 where not decodable.

    None when ``tl`` is no fixed layout (see :func:`_chain_times`). ``low``: the low bytes of
    24-byte strings, when the caller has them already.
    """
    rows = (at + 4)[:, None]
    if tl == 24:  # UTF-16BE, one code unit per character
        if low is None:
            low = arr[rows + np.arange(1, 24, 2)]
        high = arr[rows + np.arange(0, 24, 2)].astype(np.int64)
        codes: IntArray = (high << 8) | low
        codes[(codes >= 0xD800) & (codes <= 0xDFFF)] = -1
        return codes
    if tl == 12:  # UTF-8 of ASCII characters only
        codes = arr[rows + np.arange(12)].astype(np.int64)
        codes[codes >= 0x80] = -1
        return codes
    width, rest = divmod(tl - 3, 9)
    if rest or width not in _UTF8_LEAD:
        return None
    sizes = np.array([width, width, 1] * 3 + [width] * 3)
    starts = np.concatenate(([0], np.cumsum(sizes)[:-1]))
    codes = arr[rows + starts].astype(np.int64)  # separators (ASCII) and the digits' lead bytes
    codes[codes >= 0x80] = -1
    digit_at = rows + starts[_DIGIT_AT]
    mask, lead, bits, smallest = _UTF8_LEAD[width]
    first = arr[digit_at].astype(np.int64)
    good = (first & mask) == lead
    code = first & bits
    for j in range(1, width):
        more = arr[digit_at + j].astype(np.int64)
        good &= (more & 0xC0) == 0x80
        code = (code << 6) | (more & 0x3F)
    good &= (code >= smallest) & (code <= 0x10FFFF) & ((code < 0xD800) | (code > 0xDFFF))
    codes[:, _DIGIT_AT] = np.where(good, code, -1)
    return codes


def _decimal_values(codes: IntArray) -> IntArray:
    """The decimal digit value of each code point (any script: ``str.isdecimal``), -1 for none."""
    if codes.size:
        # Usually all are digits of one script: Unicode assigns decimal digits in runs of ten,
        # 0 to 9 in order, so they lie within nine of that script's zero.
        first = int(codes.flat[0])
        zero = first - _digit_value(first)
        if zero <= first:
            values = codes - zero
            if ((values >= 0) & (values <= 9)).all():
                return values
    found, where = np.unique(codes, return_inverse=True)
    table = np.array([_digit_value(c) for c in found.tolist()], np.int64)
    return table[where].reshape(codes.shape)


def _digit_value(code: int) -> int:
    return unicodedata.decimal(chr(code), -1) if 0 <= code <= 0x10FFFF else -1


def _parse_time(raw: bytes) -> int | None:
    """Milliseconds in one record's time string ``hh:mm:ss.zzz``, or None when it is malformed.

    The string is UTF-16BE or UTF-8 (whichever reads as a time: no string reads as one in
    both), its digits any Unicode decimal digits, its separators ASCII.
    """
    for encoding in ("utf-16-be", "utf-8"):
        try:
            text = raw.decode(encoding)
        except UnicodeDecodeError:
            continue
        if len(text) != 12 or any(text[i] != sep for i, sep in _SEPARATORS):
            continue
        digits = [unicodedata.decimal(text[i], -1) for i in _DIGIT_POSITIONS]
        if min(digits) < 0 or digits[2] > 5 or digits[4] > 5:
            continue
        return int(sum(d * w for d, w in zip(digits, _DIGIT_WEIGHTS, strict=True)))
    return None


def _shown(raw: bytes) -> str:
    """A malformed time string for a message: as text where it decodes to printable text."""
    for encoding in ("utf-16-be", "utf-8"):
        try:
            text = raw.decode(encoding)
        except UnicodeDecodeError:
            continue
        if text.isprintable():
            return repr(text)
    return repr(raw)


def _candidates(arr: ByteArray) -> tuple[IntArray, IntArray, BoolArray]:
    """Possible message starts in ``arr``, where each would end, and whether it is all there.

    Candidates are every ``BR`` (found as little-endian u16 words at even and odd offsets) and
    a last ``B``, whose ``R`` may come with the next bytes.
    """
    n = len(arr)
    even = np.flatnonzero(np.frombuffer(arr, "<u2", count=n // 2) == 0x5242) * 2
    odd = np.flatnonzero(np.frombuffer(arr, "<u2", count=(n - 1) // 2, offset=1) == 0x5242) * 2 + 1
    cand = np.sort(np.concatenate((even, odd)))
    if arr[-1] == ord("B"):
        cand = np.append(cand, n - 1)
    known = cand + 4 <= n
    plen = np.zeros(len(cand), np.int64)
    plen[known] = _u16(arr, cand[known] + 2)
    end = cand + _FRAME_OVERHEAD + plen
    return cand, end, known & (end <= n)


def _chain(
    valid: IntArray, valid_end: IntArray, undecided: IntArray, *, final: bool
) -> tuple[IntArray, IntArray, int, int | None, list[tuple[int, int]]]:
    """Accept messages in stream order: at each point, the first valid message at or after it.

    Unless ``final``, an undecided message (one that needs more bytes) that is not inside an
    accepted one stops the walk, as it may yet be valid and cover what follows.

    Returns:
        The accepted starts and ends; the end of the last one; the first undecided message
        after it (None if there is none); and the skipped stretches ``(from, to)``, each ending
        at an accepted message.
    """
    m = len(valid)
    if m:
        succ = np.searchsorted(valid, valid_end)  # the first message at or after each one's end
        if (succ[:-1] == np.arange(1, m)).all():
            members = np.arange(m)  # none overlaps the next: the walk takes them all
        else:
            follow, taken, i = succ.tolist(), [], 0
            while i < m:
                taken.append(i)
                i = follow[i]
            members = np.asarray(taken, np.int64)
        at, end = valid[members], valid_end[members]
    else:
        at = end = np.empty(0, np.int64)
    before = np.concatenate(([0], end[:-1]))  # where the walk stands when it takes each one
    if not final and len(undecided) and len(at):
        waiting = np.searchsorted(undecided, at) > np.searchsorted(undecided, before)
        if waiting.any():  # an undecided message lies between the walk and the next message
            k = int(np.argmax(waiting))
            at, end, before = at[:k], end[:k], before[:k]
    q = int(end[-1]) if len(end) else 0
    ui = int(np.searchsorted(undecided, q))
    stop = int(undecided[ui]) if ui < len(undecided) else None
    skipped = np.flatnonzero(at > before)
    gaps = [(int(before[k]), int(at[k])) for k in skipped.tolist()]
    return at, end, q, stop, gaps


def _chain_checksums_ok(arr: ByteArray, at: IntArray, end: IntArray) -> bool:
    """Whether every message of a walk (sorted, not overlapping) has the right checksum.

    Messages of one length at a constant stride (the usual stream) are summed as rows of one
    strided view; others through ``add.reduceat`` over their (increasing) bounds.
    """
    if not len(at):
        return True
    length = end - at
    stride = np.diff(at)
    if (length == length[0]).all() and (stride == (stride[0] if len(stride) else 0)).all():
        view = np.lib.stride_tricks.as_strided(
            arr[int(at[0]) :],
            shape=(len(at), int(length[0]) - 2),
            strides=(int(stride[0]) if len(stride) else 1, 1),
            writeable=False,
        )
        sums = view.sum(axis=1, dtype=np.uint32)
    else:
        points = np.empty(2 * len(at), np.int64)
        points[0::2] = at
        points[1::2] = end - 2
        sums = np.add.reduceat(arr, points, dtype=np.uint32)[0::2]
    return bool(((sums & 0xFFFF) == _u16(arr, end - 2)).all())


def _gather(arr: ByteArray, first: IntArray, n: IntArray) -> npt.NDArray[np.float32]:
    """Samples ``arr[first[i] : first[i] + n[i]]`` as rows of float32, NaN-padded to the widest.

    Consecutive pings with the same sample count, at a constant stride in the buffer (the usual
    case: a Ping360 streaming one setting), are copied through one strided view per run.
    """
    rows = len(n)
    width = int(n.max())
    # A run breaks where the sample count or the stride changes.
    stride = np.diff(first)
    breaks = np.zeros(rows, np.bool_)
    breaks[0] = True
    breaks[1:] = n[1:] != n[:-1]
    breaks[2:] |= stride[1:] != stride[:-1]
    bounds = np.append(np.flatnonzero(breaks), rows).tolist()
    out = None if len(bounds) == 2 and n[0] == width else np.full((rows, width), np.nan, np.float32)
    for a, b in itertools.pairwise(bounds):
        count = int(n[a])
        step = int(stride[a]) if b - a > 1 else 1
        view = np.lib.stride_tricks.as_strided(
            arr[int(first[a]) :], shape=(b - a, count), strides=(step, 1), writeable=False
        )
        if out is None:
            return view.astype(np.float32)
        out[a:b, :count] = view
    assert out is not None
    return out


def _row_blocks(n: IntArray) -> list[tuple[int, int]]:
    """Split pings into runs whose NaN-padded intensity blocks stay under the batch limit."""
    rows = len(n)
    if rows * int(n.max(initial=0)) <= _MAX_BATCH_VALUES:
        return [(0, rows)]
    blocks: list[tuple[int, int]] = []
    i0, width = 0, 0
    for i, count in enumerate(n.tolist()):
        width_if = max(width, count)
        if i > i0 and (i + 1 - i0) * width_if > _MAX_BATCH_VALUES:
            blocks.append((i0, i))
            i0, width_if = i, count
        width = width_if
    blocks.append((i0, rows))
    return blocks


def _message_name(message_id: int) -> str:
    """The ping-protocol name of a message id, from brping's definitions."""
    try:
        from brping import definitions  # noqa: PLC0415 - brping is only needed to name ids
    except ImportError:  # pragma: no cover - brping is a dependency
        return "unknown"
    entry = definitions.payload_dict_all.get(message_id)
    return "unknown to brping" if entry is None else str(entry["name"])

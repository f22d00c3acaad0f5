"""The damage harness: damaged copies of valid logs in every format, and bad command lines.

Run from the repository root::

    python benchmarks/damage.py                 # the full run (a few thousand cases)
    python benchmarks/damage.py --subset        # the CI-sized run (a few hundred)
    python benchmarks/damage.py --formats csv,rosbag1 --seed 3 --jobs 2

It writes a valid log in every format sonarlab reads, with the format's own writers where the
format is a third party's (``mcap`` for MCAP, ``rosbags`` for ROS1 and ROS2 bags, ``brping`` for
the ping-protocol messages of a Ping Viewer log; sonarlab's own writer for its CSV and Parquet),
reads each back as the baseline, then makes damaged copies of it:

- **truncations** at 36 offsets spread over the file;
- **byte flips**: one to four random bytes each XORed with a random non-zero byte;
- **zeroed blocks**: an aligned 4 KiB block set to zeros;
- **length fields**: each length (and count or offset) field the harness finds by walking the
  format's records (MCAP records and their strings, maps and arrays; ROS1 bag records and header
  fields; CDR and ROS1 sequence lengths inside messages; the Qt container and ping-protocol
  lengths of a Ping Viewer log; a Parquet footer; the ``n_samples`` cells of a CSV) set to 0, 1,
  huge (2^31 - 1 in 4 bytes, 2^40 in 8) and all ones (2^64 - 1 where the field has 8 bytes).

The damage is deterministic for a ``--seed``. Each case runs in a worker process under a 2 GiB
address-space limit (``resource.setrlimit(RLIMIT_AS)``) with a timeout; a worker that hangs or
dies is killed and replaced. A case opens the damaged log with :func:`sonarlab.open_log` and
reads every ping, the way a user's script would, and is classified against the baseline:

========================  =====================================================================
clean read                every ping as in the baseline, nothing reported
value changed             as many pings or more, some values differ, nothing reported (a format
                          without checksums cannot tell; flips inside samples land here)
complete with warning     every ping (or more), and a problem reported
loss with warning         fewer pings, and a problem reported
clean error               a one-line ``SonarlabError``
**traceback**             any other exception (or the worker died)
**MemoryError**           the read asked for more than the 2 GiB limit
**hang**                  the read did not end within the timeout
**silent loss**           fewer pings and nothing reported
========================  =====================================================================

The harness also runs a set of bad command lines through ``sonarlab`` (the real click group, in
the worker process, under the same limits): each must end with a non-zero exit status and
exactly one line on stderr, never a traceback. It prints one table (cases per format x class)
and exits with status 1 when any case falls in one of the four bold classes, or a bad command
line prints more than one line or a traceback, unless the case is listed in
:data:`EXPECTED_FAILURES` with the issue that will fix it.

It uses sonarlab only through its public API (``open_log``, ``write_pings``, ``Log.pings``,
``Log.problems``, ``DataWarning``, ``SonarlabError``) and its command line, so it keeps working
while the readers are rebuilt. Run it on an otherwise idle machine for timings; the figures it
prints are counts, not speeds. Latest full table: docs/reliability.md.
"""

from __future__ import annotations

import argparse
import fnmatch
import hashlib
import json
import math
import os
import queue
import select
import shutil
import struct
import subprocess
import sys
import tempfile
import threading
import time
import traceback
import warnings
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

CLASSES = (
    "clean",
    "changed",
    "warn-complete",
    "warn-loss",
    "error",
    "traceback",
    "MemoryError",
    "hang",
    "silent-loss",
)
"""Result classes, in the table's order; the last four fail the run."""
FAILING = frozenset({"traceback", "MemoryError", "hang", "silent-loss"})

FORMATS = (
    "mcap-zstd",
    "mcap-none",
    "mcap-nocrc",
    "mcap-lz4",
    "rosbag1",
    "rosbag2-sqlite3",
    "rosbag2-mcap",
    "csv",
    "parquet",
    "pingviewer",
)

_MCAP_LENGTHS = "issue 15: an MCAP string or record length is passed to the mcap library unchecked"
EXPECTED_FAILURES: dict[str, str] = {
    "mcap-zstd/length/Channel.message_encoding_len#0=max": _MCAP_LENGTHS,
    "mcap-zstd/length/ChunkIndex.compression_len#0=max": _MCAP_LENGTHS,
    "mcap-none/length/Header.library_len#0=max": _MCAP_LENGTHS,
    "mcap-nocrc/length/Header.library_len#0=max": _MCAP_LENGTHS,
    "mcap-lz4/length/Channel.message_encoding_len#0=max": _MCAP_LENGTHS,
    "mcap-lz4/length/ChunkIndex.compression_len#0=max": _MCAP_LENGTHS,
    "rosbag2-mcap/length/Header.library_len#0=max": _MCAP_LENGTHS,
}
"""Cases the run may report as failing without failing, each with the issue that will fix it.

The key is the case name the harness prints (``format/kind/which``: names do not hold byte
offsets, so they stay the same when a writer's output shifts by a few bytes), the value the
issue. Prefer a fix; a listed case that passes is reported, so the list does not go stale."""

N_PINGS = 1200
N_SAMPLES = 200
T0_NS = 1_780_308_000_000_000_000  # 2026-06-01T10:00:00Z, as the Ping Viewer file name says
PERIOD_NS = 50_000_000
TOPIC = "/sonar/image"
MEMORY_LIMIT = 2 << 30

# -- message definitions (facts of the public marine_acoustic_msgs interface) ------------------

_PING_INFO = "float32 frequency\nfloat32 sound_speed\nfloat32[] tx_beamwidths\nfloat32[] rx_beamwidths\n"
_IMAGE_DATA = (
    "uint32 DTYPE_UINT8=0\nuint32 DTYPE_INT8=1\nuint32 DTYPE_UINT16=2\nuint32 DTYPE_INT16=3\n"
    "uint32 DTYPE_UINT32=4\nuint32 DTYPE_INT32=5\nuint32 DTYPE_UINT64=6\nuint32 DTYPE_INT64=7\n"
    "uint32 DTYPE_FLOAT32=8\nuint32 DTYPE_FLOAT64=9\n"
    "bool is_bigendian\nuint32 dtype\nuint32 beam_count\nuint8[] data\n"
)
_RAW_IMAGE_BODY = (
    "marine_acoustic_msgs/PingInfo ping_info\nfloat32 sample_rate\nuint32 samples_per_beam\n"
    "uint32 sample0\nfloat32[] tx_delays\nfloat32[] tx_angles\nfloat32[] rx_angles\n"
    "marine_acoustic_msgs/SonarImageData image\n"
)
RAW_IMAGE = "marine_acoustic_msgs/msg/RawSonarImage"


def _definitions(header: str) -> dict[str, str]:
    return {
        "marine_acoustic_msgs/msg/PingInfo": _PING_INFO,
        "marine_acoustic_msgs/msg/SonarImageData": _IMAGE_DATA,
        RAW_IMAGE: f"{header} header\n" + _RAW_IMAGE_BODY,
    }


def _ros2_msgdef() -> str:
    """The ``ros2msg`` schema text of RawSonarImage with its dependencies, as recorders embed it."""
    sep = "=" * 80
    parts = [f"std_msgs/Header header\n{_RAW_IMAGE_BODY}"]
    deps = {
        "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
        "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
        "marine_acoustic_msgs/PingInfo": _PING_INFO,
        "marine_acoustic_msgs/SonarImageData": _IMAGE_DATA,
    }
    parts += [f"{sep}\nMSG: {name}\n{text}" for name, text in deps.items()]
    return "".join(parts)


# -- the valid logs ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Pings:
    """The pings every log holds: a back-and-forth sector sweep over a seabed and a pipe."""

    t_ns: np.ndarray[Any, np.dtype[np.int64]]
    angle_grad: np.ndarray[Any, np.dtype[np.float64]]
    samples: np.ndarray[Any, np.dtype[np.uint8]]


def make_pings(seed: int) -> Pings:
    """Deterministic pings (``N_PINGS`` of ``N_SAMPLES`` uint8 samples) for a seed."""
    rng = np.random.default_rng(seed)
    up = np.arange(160.0, 241.0, 2.0)
    angle = np.resize(np.concatenate([up, up[-2:0:-1]]), N_PINGS)
    theta = np.radians((angle - 200.0) * 0.9)
    r = (np.arange(N_SAMPLES) + 0.5)[None, :] * 0.02
    bottom = 2.0 / np.cos(theta)[:, None]
    echo = 40.0 + 160.0 * np.exp(-(((r - bottom) / 0.08) ** 2)) + rng.gamma(2.0, 6.0, (N_PINGS, N_SAMPLES))
    samples = np.clip(np.rint(echo), 0, 255).astype(np.uint8)
    t = T0_NS + np.arange(N_PINGS, dtype=np.int64) * PERIOD_NS
    return Pings(t, angle, samples)


def _ros_message(typestore: Any, pings: Pings, i: int, *, ros1: bool) -> Any:
    types = typestore.types
    sec, nsec = divmod(int(pings.t_ns[i]), 1_000_000_000)
    stamp = types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
    if ros1:
        header = types["std_msgs/msg/Header"](seq=i, stamp=stamp, frame_id="sonar")
    else:
        header = types["std_msgs/msg/Header"](stamp=stamp, frame_id="sonar")
    f32 = np.float32
    info = types["marine_acoustic_msgs/msg/PingInfo"](
        frequency=f32(750e3),
        sound_speed=f32(1500.0),
        tx_beamwidths=np.array([0.035], dtype=f32),
        rx_beamwidths=np.array([0.035], dtype=f32),
    )
    image = types["marine_acoustic_msgs/msg/SonarImageData"](
        is_bigendian=False, dtype=0, beam_count=1, data=pings.samples[i].copy()
    )
    return types[RAW_IMAGE](
        header=header,
        ping_info=info,
        sample_rate=f32(37500.0),
        samples_per_beam=N_SAMPLES,
        sample0=0,
        tx_delays=np.zeros(1, dtype=f32),
        tx_angles=np.zeros(1, dtype=f32),
        rx_angles=np.array([math.radians((pings.angle_grad[i] - 200.0) * 0.9)], dtype=f32),
        image=image,
    )


def _typestore(ros1: bool) -> Any:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    header = "Header" if ros1 else "std_msgs/Header"
    for name, text in _definitions(header).items():
        store.register(get_types_from_msg(text, name))
    return store


def write_mcap(path: Path, pings: Pings, variant: str) -> None:
    """MCAP with ROS2 CDR messages, written by the ``mcap`` library as a recorder would."""
    from mcap.writer import CompressionType, Writer

    compression = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}.get(
        variant, CompressionType.NONE
    )
    store = _typestore(ros1=False)
    with path.open("wb") as f:
        writer = Writer(
            f,
            chunk_size=64 << 10,
            compression=compression,
            enable_crcs=variant != "nocrc",
            enable_data_crcs=True,
        )
        writer.start(profile="ros2", library="benchmarks/damage.py")
        schema = writer.register_schema(RAW_IMAGE, "ros2msg", _ros2_msgdef().encode())
        channel = writer.register_channel(TOPIC, "cdr", schema)
        for i in range(N_PINGS):
            data = bytes(store.serialize_cdr(_ros_message(store, pings, i, ros1=False), RAW_IMAGE))
            t = int(pings.t_ns[i])
            writer.add_message(channel, log_time=t, data=data, publish_time=t, sequence=i)
        writer.add_metadata("provenance", {"generator": "benchmarks/damage.py"})
        writer.finish()  # type: ignore[no-untyped-call]


def write_rosbag1(path: Path, pings: Pings) -> None:
    """A ROS1 bag (uncompressed chunks) written by ``rosbags``."""
    from rosbags.rosbag1 import Writer

    store = _typestore(ros1=True)
    with Writer(path) as writer:
        conn = writer.add_connection(TOPIC, RAW_IMAGE, typestore=store)
        for i in range(N_PINGS):
            data = store.serialize_ros1(_ros_message(store, pings, i, ros1=True), RAW_IMAGE)
            writer.write(conn, int(pings.t_ns[i]), bytes(data))


def write_rosbag2(path: Path, pings: Pings, storage: str) -> None:
    """A ROS2 bag (sqlite3 or mcap storage) written by ``rosbags``."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = _typestore(ros1=False)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        conn = writer.add_connection(TOPIC, RAW_IMAGE, typestore=store)
        for i in range(N_PINGS):
            data = store.serialize_cdr(_ros_message(store, pings, i, ros1=False), RAW_IMAGE)
            writer.write(conn, int(pings.t_ns[i]), bytes(data))


def _qstring(text: str) -> bytes:
    raw = text.encode("utf-16-be")
    return struct.pack(">I", len(raw)) + raw


def write_pingviewer(path: Path, pings: Pings) -> None:
    """A Ping Viewer log: its Qt container, and Ping360 ``device_data`` messages packed by brping."""
    from brping import definitions
    from brping.pingmessage import PingMessage

    out = bytearray(_qstring("PingViewer sensor log file") + struct.pack(">I", 1))
    for text in ("4f1d8c2", "Thu Jan 11 14:12:05 2024", "v2.4.1", "Debian", "13"):
        out += _qstring(text)
    out += struct.pack(">ii", 1, 2)
    for i in range(N_PINGS):
        message = PingMessage(definitions.PING360_DEVICE_DATA)
        data = bytearray(pings.samples[i].tobytes())
        for name, value in {
            "mode": 1,
            "gain_setting": 1,
            "angle": int(pings.angle_grad[i]),
            "transmit_duration": 40,
            "sample_period": 2222,
            "transmit_frequency": 750,
            "number_of_samples": len(data),
            "data_length": len(data),
            "data": data,
        }.items():
            setattr(message, name, value)
        ms = i * PERIOD_NS // 1_000_000
        h, rest = divmod(ms, 3_600_000)
        m, rest = divmod(rest, 60_000)
        s, z = divmod(rest, 1000)
        packed = bytes(message.pack_msg_data())
        out += _qstring(f"{h:02d}:{m:02d}:{s:02d}.{z:03d}") + struct.pack(">I", len(packed)) + packed
    path.write_bytes(bytes(out))


@dataclass(frozen=True)
class Sample:
    """A valid log of one format: what to open, and which file of it the damage goes to."""

    format: str
    path: Path  # what open_log is given (a file, or a ROS2 bag's folder)
    member: Path  # the file damaged (the path itself, or the bag's storage file)


def write_samples(root: Path, formats: Sequence[str], seed: int) -> dict[str, Sample]:
    """Write one valid log per format under ``root``."""
    import sonarlab as sl

    pings = make_pings(seed)
    out: dict[str, Sample] = {}
    base = root / "mcap-zstd.mcap"
    write_mcap(base, pings, "zstd")
    for fmt in formats:
        folder = root / fmt
        folder.mkdir()
        if fmt.startswith("mcap-"):
            path = folder / "log.mcap"
            write_mcap(path, pings, fmt.removeprefix("mcap-"))
            out[fmt] = Sample(fmt, path, path)
        elif fmt == "rosbag1":
            path = folder / "log.bag"
            write_rosbag1(path, pings)
            out[fmt] = Sample(fmt, path, path)
        elif fmt.startswith("rosbag2-"):
            path = folder / "bag"
            storage = fmt.removeprefix("rosbag2-")
            write_rosbag2(path, pings, storage)
            member = next(p for p in path.iterdir() if p.suffix in (".db3", ".mcap"))
            out[fmt] = Sample(fmt, path, member)
        elif fmt in ("csv", "parquet"):
            path = folder / f"log.{fmt}"
            with sl.open_log(base) as log:
                sl.write_pings(path, log.pings(), mounting=log.mounting)
            out[fmt] = Sample(fmt, path, path)
        elif fmt == "pingviewer":
            path = folder / "20260601-100000000.bin"
            write_pingviewer(path, pings)
            out[fmt] = Sample(fmt, path, path)
        else:
            raise SystemExit(f"unknown format {fmt!r}; choose from {', '.join(FORMATS)}")
    return out


# -- finding length fields -------------------------------------------------------------------------


@dataclass(frozen=True)
class Field:
    """A length, count or offset field: where it is, its width, byte order and what it is."""

    offset: int
    width: int
    kind: str
    big_endian: bool = False


def _u32(buf: bytes, at: int) -> int:
    return int.from_bytes(buf[at : at + 4], "little")


def _u64(buf: bytes, at: int) -> int:
    return int.from_bytes(buf[at : at + 8], "little")


def _cdr_fields(
    buf: bytes, start: int, end: int, kind: str, lengths: set[int], *, aligned: bool
) -> list[Field]:
    """The sequence and string lengths of a serialized message: u32 values among ``lengths``."""
    found = []
    step = 4 if aligned else 1
    first = start + 4 if aligned else start  # CDR: after the encapsulation header
    for at in range(first, end - 3, step):
        if _u32(buf, at) in lengths:
            found.append(Field(at, 4, f"{kind}.u32={_u32(buf, at)}@{at - start}"))
    return found


_MESSAGE_LENGTHS = {1, 6, N_SAMPLES}  # one beam; "sonar" + NUL; the samples


def mcap_fields(buf: bytes) -> list[Field]:
    """Every length, count and offset field of an MCAP file's records (and of uncompressed chunks)."""
    fields: list[Field] = []

    def strings(at: int, end: int, names: Sequence[str], op: str) -> int:
        for name in names:
            if at + 4 > end:
                return at
            fields.append(Field(at, 4, f"{op}.{name}_len"))
            at += 4 + _u32(buf, at)
        return at

    def walk(at: int, end: int, inner: bool) -> None:
        while at + 9 <= end:
            op = buf[at]
            length = _u64(buf, at + 1)
            name = _MCAP_OPS.get(op, f"op{op:#x}")
            fields.append(Field(at + 1, 8, f"{'chunk.' if inner else ''}{name}.record_len"))
            body = at + 9
            stop = min(body + length, end)
            if name == "Header":
                strings(body, stop, ("profile", "library"), name)
            elif name == "Schema":
                p = strings(body + 2, stop, ("name", "encoding"), name)
                fields.append(Field(p, 4, f"{name}.data_len"))
            elif name == "Channel":
                p = strings(body + 4, stop, ("topic", "message_encoding"), name)
                fields.append(Field(p, 4, f"{name}.metadata_len"))
            elif name == "Metadata":
                p = strings(body, stop, ("name",), name)
                fields.append(Field(p, 4, f"{name}.metadata_len"))
                if p + 8 <= stop:
                    fields.append(Field(p + 4, 4, f"{name}.key_len"))
            elif name == "Message":
                _cdr = _cdr_fields(buf, body + 22, stop, "Message.cdr", _MESSAGE_LENGTHS, aligned=True)
                fields.extend(_cdr)
            elif name == "Chunk":
                fields.append(Field(body + 16, 8, "Chunk.uncompressed_size"))
                p = strings(body + 28, stop, ("compression",), name)
                fields.append(Field(p, 8, "Chunk.records_len"))
                compression = buf[body + 32 : p].decode(errors="replace")
                if not compression and p + 8 <= stop:
                    walk(p + 8, min(p + 8 + _u64(buf, p), stop), True)
            elif name == "MessageIndex":
                fields.append(Field(body + 2, 4, f"{name}.records_len"))
                if body + 22 <= stop:
                    fields.append(Field(body + 14, 8, f"{name}.entry_offset"))
            elif name == "ChunkIndex":
                fields.append(Field(body + 16, 8, f"{name}.chunk_start_offset"))
                fields.append(Field(body + 24, 8, f"{name}.chunk_length"))
                fields.append(Field(body + 32, 4, f"{name}.message_index_offsets_len"))
                p = body + 36 + _u32(buf, body + 32)
                fields.append(Field(p, 8, f"{name}.message_index_length"))
                p = strings(p + 8, stop, ("compression",), name)
                fields.append(Field(p, 8, f"{name}.compressed_size"))
                fields.append(Field(p + 8, 8, f"{name}.uncompressed_size"))
            elif name == "Statistics":
                fields.append(Field(body, 8, f"{name}.message_count"))
                fields.append(Field(body + 30, 4, f"{name}.channel_message_counts_len"))
            elif name == "SummaryOffset":
                fields.append(Field(body + 1, 8, f"{name}.group_start"))
                fields.append(Field(body + 9, 8, f"{name}.group_length"))
            elif name == "Footer":
                fields.append(Field(body, 8, f"{name}.summary_start"))
                fields.append(Field(body + 8, 8, f"{name}.summary_offset_start"))
            if name == "Footer" and not inner:
                return
            at = body + length

    walk(8, len(buf), False)
    return [f for f in fields if f.offset + f.width <= len(buf)]


_MCAP_OPS = {
    0x01: "Header",
    0x02: "Footer",
    0x03: "Schema",
    0x04: "Channel",
    0x05: "Message",
    0x06: "Chunk",
    0x07: "MessageIndex",
    0x08: "ChunkIndex",
    0x09: "Attachment",
    0x0A: "AttachmentIndex",
    0x0B: "Statistics",
    0x0C: "Metadata",
    0x0D: "MetadataIndex",
    0x0E: "SummaryOffset",
    0x0F: "DataEnd",
}

_ROS1_OPS = {
    0x02: "Message",
    0x03: "BagHeader",
    0x04: "IndexData",
    0x05: "Chunk",
    0x06: "ChunkInfo",
    0x07: "Connection",
}
_ROS1_NUMBERS = {
    "index_pos": 8,
    "conn_count": 4,
    "chunk_count": 4,
    "chunk_pos": 8,
    "count": 4,
    "size": 4,
    "ver": 4,
}


def rosbag1_fields(buf: bytes) -> list[Field]:
    """Every record length, header field length and count/offset field of a ROS1 bag."""
    fields: list[Field] = []

    def walk(at: int, end: int, inner: bool) -> None:
        while at + 4 <= end:
            header_len = _u32(buf, at)
            h_end = at + 4 + header_len
            if h_end + 4 > end:
                return
            op_name = "record"
            p = at + 4
            header_fields = []
            while p + 4 <= h_end:
                n = _u32(buf, p)
                name, _, _ = buf[p + 4 : p + 4 + n].partition(b"=")
                header_fields.append((p, n, name.decode(errors="replace")))
                if name == b"op" and p + 9 <= h_end:
                    op_name = _ROS1_OPS.get(buf[p + 7], "record")
                p += 4 + n
            prefix = ("chunk." if inner else "") + op_name
            fields.append(Field(at, 4, f"{prefix}.header_len"))
            for fp, _n, fname in header_fields:
                fields.append(Field(fp, 4, f"{prefix}.field_len:{fname}"))
                width = _ROS1_NUMBERS.get(fname)
                if width is not None and fname != "op":
                    fields.append(Field(fp + 4 + len(fname) + 1, width, f"{prefix}.{fname}"))
            data_len = _u32(buf, h_end)
            fields.append(Field(h_end, 4, f"{prefix}.data_len"))
            data = h_end + 4
            if op_name == "Chunk":
                walk(data, min(data + data_len, end), True)
            elif op_name == "Message":
                fields.extend(
                    _cdr_fields(
                        buf,
                        data,
                        min(data + data_len, end),
                        f"{prefix}.ros1",
                        _MESSAGE_LENGTHS,
                        aligned=False,
                    )
                )
            at = data + data_len

    walk(13, len(buf), False)
    return [f for f in fields if f.offset + f.width <= len(buf)]


def rosbag2_sqlite_fields(buf: bytes, payloads: Sequence[bytes]) -> list[Field]:
    """The CDR lengths of messages found in a ``.db3`` (SQLite's own structure is left alone)."""
    fields: list[Field] = []
    for payload in payloads:
        at = buf.find(payload)
        if at >= 0:
            fields.extend(_cdr_fields(buf, at, at + len(payload), "row.cdr", _MESSAGE_LENGTHS, aligned=True))
    return fields


def pingviewer_fields(buf: bytes) -> list[Field]:
    """The Qt string and byte-array lengths and the ping-protocol lengths of a Ping Viewer log."""
    fields: list[Field] = []
    at = 0

    def qlen(at: int, kind: str) -> int:
        fields.append(Field(at, 4, kind, big_endian=True))
        n = int.from_bytes(buf[at : at + 4], "big")
        return at + 4 + (0 if n == 0xFFFFFFFF else n)

    at = qlen(at, "header.magic_len") + 4
    for name in ("commit", "date", "tag", "os_name", "os_version"):
        at = qlen(at, f"header.{name}_len")
    at += 8
    while at + 8 <= len(buf):
        at = qlen(at, "record.time_len")
        if at + 4 > len(buf):
            break
        body = at + 4
        at = qlen(at, "record.data_len")
        if buf[body : body + 2] == b"BR":
            fields.append(Field(body + 2, 2, "ping.payload_length"))
            fields.append(Field(body + 8 + 10, 2, "device_data.number_of_samples"))
            fields.append(Field(body + 8 + 12, 2, "device_data.data_length"))
    return [f for f in fields if f.offset + f.width <= len(buf)]


def parquet_fields(buf: bytes) -> list[Field]:
    """The footer length of a Parquet file (the thrift metadata inside is left alone)."""
    return [Field(len(buf) - 8, 4, "footer_len")]


def csv_cells(text: bytes) -> list[tuple[int, int, str]]:
    """The ``n_samples`` and ``t_ns`` cells of a sonarlab CSV: (offset, length, column)."""
    lines = text.split(b"\n")
    out: list[tuple[int, int, str]] = []
    pos = 0
    header: list[bytes] | None = None
    for line in lines:
        if header is None and not line.startswith(b"#") and line:
            header = line.rstrip(b"\r").split(b",")
        elif header is not None and line:
            cells = line.split(b",")
            p = pos
            for name, cell in zip(header, cells, strict=False):
                if name in (b"n_samples", b"t_ns"):
                    out.append((p, len(cell), name.decode()))
                p += len(cell) + 1
        pos += len(line) + 1
    return out


def pick(items: Sequence[Field], per_kind: int) -> list[Field]:
    """At most ``per_kind`` fields of each kind: the first, the last, and evenly between."""
    by_kind: dict[str, list[Field]] = {}
    for f in items:
        by_kind.setdefault(f.kind.split("@")[0], []).append(f)
    chosen: list[Field] = []
    for group in by_kind.values():
        if len(group) <= per_kind:
            chosen.extend(group)
        else:
            idx = np.unique(np.linspace(0, len(group) - 1, per_kind).round().astype(int))
            chosen.extend(group[i] for i in idx)
    return sorted(chosen, key=lambda f: f.offset)


# -- the cases ------------------------------------------------------------------------------------


@dataclass
class Case:
    """One damaged copy, or one command line; ``name`` is ``format/kind/detail``."""

    name: str
    format: str
    where: str = ""  # the bytes concerned, for the report (names stay stable across writers)
    truncate: int | None = None
    edits: list[tuple[int, str]] = field(default_factory=list)  # (offset, hex bytes)
    argv: list[str] | None = None

    def job(self, sample: Sample | None) -> dict[str, Any]:
        """What a worker is sent."""
        out: dict[str, Any] = {"name": self.name, "argv": self.argv}
        if sample is not None:
            out.update(
                path=str(sample.path),
                member=str(sample.member.relative_to(sample.path.parent)),
                root=str(sample.path.parent),
                truncate=self.truncate,
                edits=self.edits,
            )
        return out


@dataclass(frozen=True)
class Sizes:
    """How many of each kind of damage per format."""

    truncations: int
    flips: int
    zero_blocks: int
    fields_per_kind: int
    values: tuple[str, ...] = ("0", "1", "huge", "max")
    kinds: int | None = None  # at most this many kinds of length field (None: every kind)


FULL = Sizes(truncations=36, flips=120, zero_blocks=40, fields_per_kind=3)
SUBSET = Sizes(truncations=4, flips=4, zero_blocks=2, fields_per_kind=1, values=("max",), kinds=8)


def _value(width: int, which: str, big_endian: bool) -> bytes:
    number = {
        "0": 0,
        "1": 1,
        "huge": (1 << 31) - 1 if width == 4 else (1 << 40) if width == 8 else 0x7FFF,
    }.get(which, (1 << (8 * width)) - 1)
    return number.to_bytes(width, "big" if big_endian else "little")


def damage_cases(sample: Sample, sizes: Sizes, seed: int, payloads: Sequence[bytes]) -> list[Case]:
    """The damaged copies of one valid log, deterministic for ``seed``."""
    fmt = sample.format
    buf = sample.member.read_bytes()
    size = len(buf)
    rng = np.random.default_rng([seed, FORMATS.index(fmt)])
    cases: list[Case] = []
    for i in range(sizes.truncations):
        at = size * i // sizes.truncations
        cases.append(Case(f"{fmt}/truncate/{i}of{sizes.truncations}", fmt, f"at byte {at}", truncate=at))
    for i in range(sizes.flips):
        k = int(rng.integers(1, 5))
        where = sorted(int(x) for x in rng.choice(size, size=k, replace=False))
        edits = [(w, bytes([buf[w] ^ int(rng.integers(1, 256))]).hex()) for w in where]
        cases.append(Case(f"{fmt}/flip/{i}", fmt, "bytes " + ", ".join(map(str, where)), edits=edits))
    blocks = max(1, math.ceil(size / 4096))
    chosen = np.unique(np.linspace(0, blocks - 1, min(blocks, sizes.zero_blocks)).round().astype(int))
    for i, b in enumerate(chosen):
        start = int(b) * 4096
        n = min(4096, size - start)
        cases.append(
            Case(f"{fmt}/zero4k/{i}", fmt, f"bytes {start}..{start + n}", edits=[(start, bytes(n).hex())])
        )
    if fmt == "csv":
        cells = csv_cells(buf)
        picked = [c for name in ("n_samples", "t_ns") for c in _spread([c for c in cells if c[2] == name], 3)]
        texts = {"0": "0", "1": "1", "huge": "99999999999", "max": "18446744073709551615", "2^70": str(2**70)}
        ordinal: Counter[str] = Counter()
        for at, n, name in picked:
            k = ordinal[name]
            ordinal[name] += 1
            for which in (*sizes.values, "2^70") if name == "t_ns" else sizes.values:
                new = texts[which].encode()
                # The cell is replaced in place; a longer value shifts the rest of the line.
                cases.append(
                    Case(
                        f"{fmt}/cell/{name}#{k}={which}",
                        fmt,
                        f"at byte {at}",
                        edits=[(at, "splice:" + new.hex() + f":{n}")],
                    )
                )
        line_starts = [c[0] for c in cells if c[2] == "t_ns"]
        for k, at in enumerate(_spread(line_starts, 3)):
            cases.append(
                Case(f"{fmt}/non-utf8/{k}", fmt, f"at byte {at + 1}", edits=[(at + 1, b"\xff".hex())])
            )
        return cases
    if fmt.startswith("mcap-") or fmt == "rosbag2-mcap":
        found = mcap_fields(buf)
    elif fmt == "rosbag1":
        found = rosbag1_fields(buf)
    elif fmt == "rosbag2-sqlite3":
        found = rosbag2_sqlite_fields(buf, payloads)
    elif fmt == "pingviewer":
        found = pingviewer_fields(buf)
    else:
        found = parquet_fields(buf)
    seen: Counter[str] = Counter()
    chosen_fields = pick(found, sizes.fields_per_kind)
    if sizes.kinds is not None:
        kinds = _spread(sorted({f.kind.split("@")[0] for f in chosen_fields}), sizes.kinds)
        chosen_fields = [f for f in chosen_fields if f.kind.split("@")[0] in kinds]
    for f in chosen_fields:
        kind = f.kind.split("@")[0]
        k = seen[kind]
        seen[kind] += 1
        for which in sizes.values:
            new = _value(f.width, which, f.big_endian)
            name = f"{fmt}/length/{kind}#{k}={which}"
            cases.append(Case(name, fmt, f"at byte {f.offset}", edits=[(f.offset, new.hex())]))
    return cases


def _spread(items: Sequence[Any], n: int) -> list[Any]:
    if len(items) <= n:
        return list(items)
    return [items[i] for i in np.unique(np.linspace(0, len(items) - 1, n).round().astype(int))]


def payloads_of(pings: Pings, n: int) -> list[bytes]:
    """A few of the CDR messages the logs hold, to find them in a ``.db3``."""
    store = _typestore(ros1=False)
    picked = _spread(list(range(N_PINGS)), n)
    return [bytes(store.serialize_cdr(_ros_message(store, pings, i, ros1=False), RAW_IMAGE)) for i in picked]


# -- bad command lines ------------------------------------------------------------------------------


def command_cases(work: Path, log: Path) -> list[Case]:
    """Bad command lines: bad option values, missing and wrong files, nan/inf, huge numbers."""
    missing = str(work / "no-such-file.mcap")
    text = work / "notes.txt"
    text.write_text("not a log\n")
    folder = work / "a-folder"
    folder.mkdir(exist_ok=True)
    model = work / "bottom.json"
    store = work / "labels.db"
    badjson = work / "bad.json"
    badjson.write_text("{not json")
    badcsv = work / "marks.csv"
    badcsv.write_bytes(b"t_ns,pipe_angle_deg\n\xff\xfe,1\n")
    lg = str(log)
    report = ["report", lg, "--bottom", str(model), "--labels", str(store), "--out", str(work / "rep")]
    evaluate = ["evaluate", lg, "--bottom", str(model), "--labels", str(store)]
    fit = ["bottom", "fit", lg, "-o", str(model)]
    label_import = ["label", "import", str(badcsv), "--log", lg, "--store"]
    simulate = ["simulate", "straight", "-o", str(work / "s.mcap")]
    replay = ["replay", lg, "--bottom", str(model)]
    plot_scan = ["plot", "scan", lg, "--scan", "1"]
    lines: list[list[str]] = [
        [],
        ["no-such-command"],
        ["info"],
        ["info", missing],
        ["info", str(text)],
        ["info", str(folder)],
        ["info", str(badjson)],
        ["info", lg, "--map", "nokey"],
        ["info", lg, "--map", "unknown=1"],
        ["info", lg, "--mapping", missing],
        ["info", lg, "--mapping", str(badjson)],
        ["info", lg, "--config", str(badjson)],
        ["info", lg, "--mounting", "zero=abc"],
        ["info", lg, "--mounting", "zero=nan"],
        ["info", lg, "--mounting", "zero=inf"],
        ["info", lg, "--mounting", "direction=2"],
        ["info", lg, "--mounting", "unit=furlong"],
        ["info", lg, "--mounting", "zero=1e400"],
        ["info", lg, "--topic", "/nope"],
        ["info", lg, "--json", "--json"],
        ["info", lg, "--bogus"],
        ["pings", lg],
        ["pings", lg, "-o", str(work / "out.xyz")],
        ["pings", lg, "-o", str(folder)],
        ["pings", lg, "-o", str(work / "nodir" / "x.csv")],
        ["pings", lg, "-o", str(work / "p.csv"), "--start-ns", "abc"],
        ["pings", lg, "-o", str(work / "p.csv"), "--start-ns", "1e30"],
        ["pings", lg, "-o", str(work / "p.csv"), "--start-ns", str(2**70)],
        ["pings", lg, "-o", str(work / "p.csv"), "--stop-ns", "-" + str(2**70)],
        ["pings", missing, "-o", str(work / "p.csv")],
        ["convert", lg],
        ["convert", lg, str(work / "c.mcap"), "--format", "tar"],
        ["convert", lg, str(work / "c.mcap"), "--dialect", "ros3"],
        ["convert", lg, str(work / "c.mcap"), "--storage", "tape"],
        ["convert", lg, str(work / "c.mcap"), "--message", "pong"],
        ["convert", lg, str(work / "c.xyz")],
        ["convert", missing, str(work / "c.mcap")],
        ["convert", lg, str(work / "c.mcap"), "--start-ns", "x"],
        ["scans", lg, "--half-angle", "nan"],
        ["scans", lg, "--half-angle", "inf"],
        ["scans", lg, "--half-angle", "-5"],
        ["scans", lg, "--half-angle", "0"],
        ["scans", lg, "--half-angle", "1e308"],
        ["scans", lg, "--half-angle", "abc"],
        ["scans", lg, "--jitter", "nan"],
        ["scans", lg, "--jitter", "-1"],
        ["scans", lg, "--jitter", "inf"],
        ["scans", lg, "--max-gap", "nan"],
        ["scans", lg, "--max-gap", "inf"],
        ["scans", lg, "--max-gap", "-1"],
        ["scans", lg, "--max-gap", "0"],
        ["scans", lg, "--max-gap", "1e300"],
        ["scans", lg, "--format", "xml"],
        ["scans", missing],
        ["bottom"],
        ["bottom", "fit", lg],
        [*fit, "--symbols", "1000000"],
        [*fit, "--symbols", "0"],
        [*fit, "--symbols", "-3"],
        [*fit, "--symbols", "1"],
        [*fit, "--symbols", "nan"],
        [*fit, "--scans", "5:2"],
        [*fit, "--scans", "a:b"],
        [*fit, "--scans", "99999:100000"],
        [*fit, "--scans", f"0:{2**70}"],
        [*fit, "--quantizer", "magic"],
        [*fit, "--half-angle", "nan"],
        [*fit, "--seed", "-1"],
        [*fit, "--seed", str(2**70)],
        [*fit, "--start-ns", "1", "--stop-ns", "0"],
        ["bottom", "show", missing],
        ["bottom", "show", str(badjson)],
        ["bottom", "show", str(text)],
        ["bottom", "show", lg],
        ["replay", lg],
        ["replay", lg, "--bottom", missing],
        ["replay", lg, "--bottom", str(badjson)],
        [*replay, "--bootstrap", "1000000000000"],
        [*replay, "--bootstrap", "-1"],
        [*replay, "--bootstrap", "nan"],
        [*replay, "--divergence", "euclid"],
        [*replay, "--half-angle", "inf"],
        [*replay, "-o", str(work / "r.xyz")],
        [*replay, "-o", str(folder)],
        ["evaluate", lg],
        ["evaluate", lg, "--bottom", str(model)],
        ["evaluate", lg, "--bottom", str(model), "--labels", missing],
        ["evaluate", lg, "--bottom", str(model), "--labels", str(text)],
        [*evaluate, "--dead-band", "nan"],
        [*evaluate, "--dead-band", "-1"],
        [*evaluate, "--dead-band", "inf"],
        [*evaluate, "--label-set", "nope"],
        [*evaluate, "--json", str(folder)],
        ["plot"],
        ["plot", "eps-angle", lg],
        ["plot", "scan", lg, "--scan", "-1", "-o", str(work / "s.png")],
        ["plot", "scan", lg, "--scan", "100000", "-o", str(work / "s.png")],
        ["plot", "scan", lg, "--scan", str(2**70), "-o", str(work / "s.png")],
        [*plot_scan, "-o", str(work / "s.xyz")],
        [*plot_scan, "--pipe-angle", "nan", "-o", str(work / "s.png")],
        [*plot_scan, "--pipe-angle", "1e300", "-o", str(work / "s.png")],
        ["plot", "profiles", lg, "--scan", "1", "--pipe-angle", "inf", "-o", str(work / "p.png")],
        ["plot", "hist", lg, "--scan", "1", "--bottom", missing, "-o", str(work / "h.png")],
        ["plot", "track", lg, "-o", str(work / "t.png")],
        ["plot", "track", lg, "--pipe", missing, "-o", str(work / "t.png")],
        [*report, "--jobs", "0"],
        [*report, "--jobs", "100000"],
        [*report[:-1], str(text)],
        [*report, "--max-miss-images", "-1"],
        [*report, "--max-miss-images", "1000000000"],
        [*report, "--scheduler", "nonsense"],
        ["label"],
        [*label_import, str(store)],
        ["label", "import", missing, "--log", lg, "--store", str(store)],
        ["label", "import", str(text), "--log", lg, "--store", str(store)],
        ["label", "import", str(badjson), "--store", str(store)],
        ["label", "import", str(badcsv), "--log", missing, "--store", str(store)],
        [*label_import, str(folder)],
        [*label_import, str(text)],
        [*label_import, str(store), "--half-angle", "nan"],
        ["label", "list", lg, "--store", missing],
        ["label", "list", lg, "--store", str(text)],
        ["label", "list", lg, "--store", str(store), "--format", "yaml"],
        ["label", "history", lg, "--store", str(store), "--t-ns", "abc"],
        ["label", "history", lg, "--store", str(store), "--t-ns", str(2**70)],
        ["label", "history", lg, "--store", str(store)],
        ["label", "stats", "--store", missing],
        ["label", "stats", "--store", str(store), "--compare", "a"],
        ["label", "stats", "--store", str(store), "--log", "nothex"],
        ["label", "export", "--store", str(store), "-o", str(work / "e.xyz")],
        ["label", "export", "--store", missing, "-o", str(work / "e.csv")],
        ["label", "verify", "--store", missing],
        ["label", "verify", "--store", str(text)],
        ["simulate"],
        ["simulate", "nowhere", "-o", str(work / "s.mcap")],
        [*simulate, "--set", "duration_s=1e9"],
        [*simulate, "--set", "duration_s=nan"],
        [*simulate, "--set", "duration_s=inf"],
        [*simulate, "--set", "duration_s=-5"],
        [*simulate, "--set", "nokey=1"],
        [*simulate, "--set", "novalue"],
        ["simulate", "straight", "-o", str(work / "s.xyz")],
        [*simulate, "--seed", "-1"],
        [*simulate, "--seed", str(2**70)],
        ["demo", "--out", str(text)],
    ]

    def name(i: int, argv: list[str]) -> str:
        return f"cli/{i}:" + " ".join(Path(a).name if "/" in a else a for a in argv)

    return [Case(name(i, a), "cli", argv=a) for i, a in enumerate(lines)]


def prepare_cli(work: Path, log: Path) -> None:
    """The good files the bad command lines refer to: a bottom model and a label store."""
    model = work / "bottom.json"
    store = work / "labels.db"
    _sonarlab(["bottom", "fit", str(log), "-o", str(model)])
    import sonarlab as sl

    with sl.open_log(log) as opened, sl.LabelStore(store) as labels:
        labels.add(opened.sha256(), T0_NS + PERIOD_NS * 10, pipe_angle_rad=0.1)


def _sonarlab(argv: list[str]) -> subprocess.CompletedProcess[str]:
    done = subprocess.run(
        [sys.executable, "-m", "sonarlab", "-q", *argv],
        capture_output=True,
        text=True,
        check=False,
        timeout=600,
    )
    if done.returncode:
        raise SystemExit(f"setting up failed: sonarlab {' '.join(argv)}: {done.stderr.strip()}")
    return done


# -- the worker ---------------------------------------------------------------------------------------


def _digests(batch: Any) -> Iterator[tuple[int, str]]:
    t = np.asarray(batch.t_ns)
    rows = np.ascontiguousarray(np.asarray(batch.intensities, dtype=np.float32))
    angle = np.asarray(batch.angle_rad, dtype=np.float64)
    for i in range(len(t)):
        h = hashlib.blake2b(rows[i].tobytes() + angle[i].tobytes(), digest_size=8).hexdigest()
        yield int(t[i]), h


def _damaged_copy(job: dict[str, Any], scratch: Path) -> Path:
    source = Path(job["path"])
    root = Path(job["root"])
    target_root = scratch / "case"
    if target_root.exists():
        shutil.rmtree(target_root)
    target_root.mkdir()
    if source.is_dir():
        shutil.copytree(source, target_root / source.name)
    else:
        shutil.copy2(source, target_root / source.name)
    member = target_root / Path(job["member"])
    assert member.resolve().is_relative_to(target_root.resolve()), root
    data = bytearray(member.read_bytes())
    if job["truncate"] is not None:
        del data[job["truncate"] :]
    for at, text in job["edits"]:
        if text.startswith("splice:"):
            _, new, old = text.split(":")
            data[at : at + int(old)] = bytes.fromhex(new)
        else:
            new = bytes.fromhex(text)
            data[at : at + len(new)] = new
    member.write_bytes(bytes(data))
    return target_root / source.name


def _read(path: Path) -> dict[str, Any]:
    import sonarlab as sl

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            with sl.open_log(path) as log:
                digests = [d for batch in log.pings() for d in _digests(batch)]
                problems = len(log.problems)
        except MemoryError:
            return {"class": "MemoryError", "detail": traceback.format_exc(limit=-3).strip().splitlines()[-1]}
        except sl.SonarlabError as err:
            text = str(err)
            return {"class": "error", "detail": text, "multiline": "\n" in text}
        except Exception as err:  # noqa: BLE001 - what the harness is here to find
            return {"class": "traceback", "detail": f"{type(err).__name__}: {err}"[:300], "where": _where()}
    data = sum(issubclass(w.category, sl.DataWarning) for w in caught)
    other = sorted(
        {
            f"{w.category.__name__}: {w.message}"[:200]
            for w in caught
            if not issubclass(w.category, sl.DataWarning)
        }
    )
    return {"class": "read", "digests": digests, "problems": problems, "warnings": data, "stray": other}


def _where() -> str:
    frames = traceback.extract_tb(sys.exc_info()[2])
    own = [f for f in frames if "sonarlab" in f.filename]
    f = (own or frames)[-1]
    return f"{Path(f.filename).name}:{f.lineno} {f.name}"


def _run_cli(argv: list[str]) -> dict[str, Any]:
    from click.testing import CliRunner

    from sonarlab.cli import main

    result = CliRunner().invoke(main, ["-q", *argv])
    if isinstance(result.exception, MemoryError):
        return {"class": "MemoryError", "detail": "MemoryError"}
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        detail = "".join(traceback.format_exception_only(result.exception)).strip()[:300]
        where = ""
        if result.exc_info is not None:
            frames = traceback.extract_tb(result.exc_info[2])
            own = [f for f in frames if "sonarlab" in f.filename] or frames
            where = f"{Path(own[-1].filename).name}:{own[-1].lineno}"
        return {"class": "traceback", "detail": detail, "where": where}
    err_lines = [line for line in result.stderr.splitlines() if line.strip()]
    shown_help = "Commands:" in result.output and "Options:" in result.output
    return {
        "class": "cli",
        "exit": result.exit_code,
        "stderr": err_lines[:6],
        "n_err": len(err_lines),
        "help": shown_help,
    }


def worker() -> None:
    """Run jobs read as JSON lines from stdin, one JSON line of result each, under the memory limit."""
    import resource

    limit = int(os.environ.get("DAMAGE_LIMIT_BYTES", MEMORY_LIMIT))
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    os.environ["MPLBACKEND"] = "Agg"
    import sonarlab  # noqa: F401 - imported once, before the first case's clock starts

    with tempfile.TemporaryDirectory(prefix="damage-") as tmp:
        scratch = Path(tmp)
        for line in sys.stdin:
            job = json.loads(line)
            try:
                if job["argv"] is not None:
                    cwd = Path.cwd()
                    os.chdir(scratch)
                    try:
                        result = _run_cli(job["argv"])
                    finally:
                        os.chdir(cwd)
                else:
                    path = Path(job["path"]) if job.get("baseline") else _damaged_copy(job, scratch)
                    result = _read(path)
            except MemoryError:
                result = {"class": "MemoryError", "detail": "MemoryError outside the read"}
            sys.stdout.write(json.dumps(result) + "\n")
            sys.stdout.flush()  # a MemoryError is raised before anything is allocated: go on


class Worker:
    """A worker process; restarted after a hang, a crash or a MemoryError."""

    def __init__(self) -> None:
        self.proc: subprocess.Popen[str] | None = None

    def _start(self) -> subprocess.Popen[str]:
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        return subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), "--worker"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
            env=env,
            cwd=ROOT,
        )

    def run(self, job: dict[str, Any], timeout_s: float) -> dict[str, Any]:
        """Run one job; a hang or a dead worker is a result too."""
        if self.proc is None or self.proc.poll() is not None:
            self.proc = self._start()
        proc = self.proc
        assert proc.stdin is not None
        assert proc.stdout is not None
        try:
            proc.stdin.write(json.dumps(job) + "\n")
            proc.stdin.flush()
        except BrokenPipeError:
            self.proc = None
            return {"class": "traceback", "detail": "the worker died before the case"}
        ready, _, _ = select.select([proc.stdout], [], [], timeout_s)
        if not ready:
            self.kill()
            return {"class": "hang", "detail": f"no answer in {timeout_s:g} s"}
        line = proc.stdout.readline()
        if not line:
            code = proc.wait()
            self.proc = None
            return {"class": "traceback", "detail": f"the worker died (exit status {code})"}
        return dict(json.loads(line))

    def kill(self) -> None:
        """End the worker process (it is ours)."""
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()
            self.proc = None


# -- classification -----------------------------------------------------------------------------------


def classify(result: dict[str, Any], baseline: dict[str, Any] | None) -> tuple[str, str]:  # noqa: PLR0911
    """The class of one result against its baseline, and a short detail."""
    kind = result["class"]
    if kind == "cli":
        if result["exit"] == 0:
            return "accepted", ""
        if result["stderr"] and result["stderr"][0].startswith("Usage:") and result.get("help"):
            return "help", "a group given no command shows its help"
        if result["n_err"] != 1 or not result["stderr"][0].startswith("Error: "):
            return "multiline", " | ".join(result["stderr"])
        return "error", result["stderr"][0]
    if kind != "read":
        return kind, str(result.get("detail", "")) + (f" ({result['where']})" if result.get("where") else "")
    assert baseline is not None
    base = Counter(tuple(d) for d in baseline["digests"])
    got = Counter(tuple(d) for d in result["digests"])
    warned = result["problems"] > 0 or result["warnings"] > 0
    n_base, n_got = sum(base.values()), sum(got.values())
    missing = sum((base - got).values())
    detail = f"{n_got}/{n_base} pings, {missing} missing or changed"
    if n_got < n_base:
        return ("warn-loss" if warned else "silent-loss"), detail
    if not warned:
        return ("clean" if missing == 0 and n_got == n_base else "changed"), detail
    return "warn-complete", detail


# -- the run --------------------------------------------------------------------------------------------


def run_cases(
    jobs: list[dict[str, Any]], n_workers: int, timeout_s: float, progress: bool
) -> list[dict[str, Any]]:
    """Run every job in ``n_workers`` worker processes; results in job order."""
    results: list[dict[str, Any] | None] = [None] * len(jobs)
    todo: queue.Queue[int] = queue.Queue()
    for i in range(len(jobs)):
        todo.put(i)
    done = [0]
    lock = threading.Lock()

    def loop() -> None:
        w = Worker()
        try:
            while True:
                try:
                    i = todo.get_nowait()
                except queue.Empty:
                    return
                results[i] = w.run(jobs[i], timeout_s)
                with lock:
                    done[0] += 1
                    if progress and done[0] % 100 == 0:
                        print(f"  {done[0]}/{len(jobs)} cases", file=sys.stderr, flush=True)
        finally:
            w.kill()

    threads = [threading.Thread(target=loop) for _ in range(max(1, n_workers))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return [r for r in results if r is not None]


GROUPS = {
    "mcap-zstd": "MCAP zstd",
    "mcap-none": "MCAP none",
    "mcap-nocrc": "MCAP no CRC",
    "mcap-lz4": "MCAP lz4",
    "rosbag1": "ROS1 bag",
    "rosbag2-sqlite3": "ROS2 bag, sqlite3",
    "rosbag2-mcap": "ROS2 bag, mcap storage",
    "csv": "sonarlab CSV",
    "parquet": "Parquet",
    "pingviewer": "Ping Viewer .bin",
}


def table(rows: dict[str, Counter[str]], cli: Counter[str]) -> str:
    """The Markdown table of cases per format and class."""
    head = ["", "cases", *CLASSES]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    total: Counter[str] = Counter()
    for fmt, counts in rows.items():
        total.update(counts)
        cells = [GROUPS.get(fmt, fmt), str(sum(counts.values()))]
        cells += [f"**{counts[c]}**" if c in FAILING and counts[c] else str(counts[c]) for c in CLASSES]
        lines.append("| " + " | ".join(cells) + " |")
    cells = ["all", str(sum(total.values()))] + [str(total[c]) for c in CLASSES]
    lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(
        f"Bad command lines: {sum(cli.values())}; one-line error {cli['error']}, help shown {cli['help']}, "
        f"accepted (exit 0) "
        f"{cli['accepted']}, more than one line {cli['multiline']}, traceback {cli['traceback']}, "
        f"MemoryError {cli['MemoryError']}, hang {cli['hang']}."
    )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Parse the options, write the logs, run the cases, print the table; 1 on a failing case."""
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], epilog="Example: python benchmarks/damage.py --subset"
    )
    parser.add_argument("--subset", action="store_true", help="the CI-sized run: a few hundred cases")
    parser.add_argument("--seed", type=int, default=0, help="seed of the logs and the damage (default 0)")
    parser.add_argument(
        "--formats", default=",".join(FORMATS), help=f"comma-separated, of {','.join(FORMATS)}"
    )
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument(
        "--timeout", type=float, default=30.0, help="seconds before a case is a hang (default 30)"
    )
    parser.add_argument("--no-cli", action="store_true", help="skip the bad command lines")
    parser.add_argument("--list", metavar="FILE", help="write every case and its class as JSON lines")
    parser.add_argument(
        "--only", metavar="GLOB", help="run only the cases whose name matches, e.g. 'rosbag1/*'"
    )
    parser.add_argument("--keep", metavar="DIR", help="also save each damaged copy run, to look at, in DIR")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        worker()
        return 0
    formats = [f.strip() for f in args.formats.split(",") if f.strip()]
    unknown = sorted(set(formats) - set(FORMATS))
    if unknown:
        parser.error(f"unknown format {', '.join(unknown)}; choose from {', '.join(FORMATS)}")
    sizes = SUBSET if args.subset else FULL
    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="damage-logs-") as tmp:
        work = Path(tmp)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            samples = write_samples(work, formats, args.seed)
        pings = make_pings(args.seed)
        payloads = payloads_of(pings, 3 if args.subset else 5)
        cases: list[Case] = []
        for fmt in formats:
            cases += damage_cases(samples[fmt], sizes, args.seed, payloads)
        if not args.no_cli:
            cli_work = work / "cli"
            cli_work.mkdir()
            cli_log = samples.get("mcap-zstd", next(iter(samples.values()))).path
            prepare_cli(cli_work, cli_log)
            cli_cases = command_cases(cli_work, cli_log)
            cases += cli_cases[::3] if args.subset else cli_cases
        if args.only:
            cases = [c for c in cases if fnmatch.fnmatchcase(c.name, args.only)]
        if args.keep:
            for c in cases:
                if c.format != "cli":
                    folder = Path(args.keep) / c.name.replace("/", "_")
                    folder.mkdir(parents=True, exist_ok=True)
                    kept = _damaged_copy(c.job(samples[c.format]), folder)
                    print(f"kept {c.name} as {kept}", file=sys.stderr)
        base_jobs = [
            {"name": f"{f}/baseline", "argv": None, "path": str(s.path), "baseline": True}
            for f, s in samples.items()
        ]
        print(
            f"{len(cases)} cases over {len(formats)} formats (seed {args.seed}, {args.jobs} workers)",
            file=sys.stderr,
        )
        baselines = dict(zip(samples, run_cases(base_jobs, args.jobs, 600.0, progress=False), strict=True))
        for fmt, b in baselines.items():
            if b["class"] != "read" or len(b["digests"]) != N_PINGS or b["problems"] or b["warnings"]:
                print(f"the undamaged {fmt} log does not read back whole: {str(b)[:300]}", file=sys.stderr)
                return 2
        results = run_cases(
            [c.job(samples.get(c.format)) for c in cases], args.jobs, args.timeout, progress=True
        )
    rows: dict[str, Counter[str]] = {fmt: Counter() for fmt in formats}
    cli: Counter[str] = Counter()
    failures: list[str] = []
    stray_cases: list[str] = []
    accepted: list[str] = []
    records = []
    for case, result in zip(cases, results, strict=True):
        cls, detail = classify(result, baselines.get(case.format))
        (cli if case.format == "cli" else rows[case.format])[cls] += 1
        records.append(
            {
                "case": case.name,
                "where": case.where,
                "class": cls,
                "detail": detail,
                "argv": case.argv,
                "stray": result.get("stray", []),
            }
        )
        if result.get("stray"):
            stray_cases.append(f"{case.name} ({case.where}): {'; '.join(result['stray'])}")
        if cls == "accepted":
            accepted.append(" ".join(Path(a).name if "/" in a else a for a in case.argv or []))
        if cls in FAILING or cls == "multiline":
            text = f"{case.name}: {cls}: {detail}" + (f" ({case.where})" if case.where else "")
            failures.append(text + (f" [argv: {' '.join(case.argv)}]" if case.argv else ""))
    if args.list:
        Path(args.list).write_text("".join(json.dumps(r) + "\n" for r in records))
    print(table(rows, cli))
    if stray_cases:
        print("\nWarnings other than DataWarning that reached the reader's caller:")
        for text in stray_cases:
            print(f"  {text}")
    if accepted:
        print("\nBad command lines that ran to the end (exit status 0), to judge by eye:")
        for text in accepted:
            print(f"  sonarlab {text}")
    expected = [f for f in failures if f.split(": ")[0] in EXPECTED_FAILURES]
    unexpected = [f for f in failures if f not in expected]
    failed = {f.split(": ")[0] for f in failures}
    stale = [name for name in EXPECTED_FAILURES if name in {c.name for c in cases} and name not in failed]
    if stale:
        print(f"\n{len(stale)} cases listed in EXPECTED_FAILURES pass now; take them off the list:")
        for name in stale:
            print(f"  {name}")
    if failures:
        print(f"\n{len(failures)} failing cases ({len(expected)} expected to fail):")
        for f in failures:
            mark = f"  expected to fail, {EXPECTED_FAILURES[f.split(': ')[0]]}: " if f in expected else "  "
            print(mark + f)
    print(f"\n{len(cases)} cases in {time.monotonic() - started:.0f} s", file=sys.stderr)
    return 1 if unexpected else 0


if __name__ == "__main__":
    sys.exit(main())

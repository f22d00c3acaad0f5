"""Ping Viewer .bin logs: the committed fixtures, times, ranges, and damaged files byte by byte.

Expected values come from two independent sources: the generator's golden facts, and a reference
parse made here with brping's own byte-at-a-time ``PingParser`` over the record stream, walked
with plain ``struct``.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import shutil
import struct
import tracemalloc
import unicodedata
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest
from brping.pingmessage import PingParser
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import sonarlab as sl
from data_fixtures import gen_pingviewer as gen
from sonarlab.angles import apply_mounting
from sonarlab.io import pingviewer as pv
from tests.conftest import ROOT, run_cli

GOLDEN: dict[str, dict[str, object]] = json.loads(
    (ROOT / "data_fixtures" / "pingviewer-golden.json").read_text(encoding="utf-8")
)
OFFICIAL = ROOT / gen.OFFICIAL
THIRD_PARTY = ROOT / gen.THIRD_PARTY
PERSIAN = ROOT / gen.PERSIAN
FIXTURES = [gen.OFFICIAL, gen.THIRD_PARTY, gen.PERSIAN, gen.PERSIAN_UTF8]
"""The fixtures every reader test runs over (damage, truncation, block sizes...)."""
ALL_FIXTURES = [*FIXTURES, gen.RESECTORED]
"""And those read against their golden facts and brping's parser only."""
T0_OFFICIAL = 1_780_308_000_000_000_000  # 2026-06-01T10:00:00 (the name's local time, read as UTC)


# -- an independent reference parse -------------------------------------------------------------


@dataclass(frozen=True)
class Record:
    start: int  # file offset of the record
    data_start: int  # file offset of its first data byte
    end: int  # file offset after its data
    ms: int


@dataclass(frozen=True)
class Message:
    message_id: int
    offsets: tuple[int, ...]  # file offset of each of its bytes (a split message is not contiguous)
    ms: int  # time of the record holding its first byte
    angle: int | None = None
    samples: bytes = b""

    @property
    def start(self) -> int:
        return self.offsets[0]

    @property
    def end(self) -> int:
        """File offset just after its last byte."""
        return self.offsets[-1] + 1

    @property
    def is_ping(self) -> bool:
        return self.message_id in (pv.DEVICE_DATA, pv.AUTO_DEVICE_DATA)


@dataclass(frozen=True)
class Reference:
    header_end: int
    records: tuple[Record, ...]
    messages: tuple[Message, ...]

    @property
    def pings(self) -> tuple[Message, ...]:
        return tuple(m for m in self.messages if m.is_ping)


def _qstring_end(blob: bytes, p: int) -> int:
    (n,) = struct.unpack_from(">I", blob, p)
    return p + 4 + (0 if n == 0xFFFFFFFF else n)


def reference(blob: bytes) -> Reference:
    """Parse an intact log with struct and brping's PingParser (byte by byte: slow, but plain)."""
    p = _qstring_end(blob, 0) + 4
    for _ in range(5):
        p = _qstring_end(blob, p)
    header_end = p + 8
    records: list[Record] = []
    device: list[int] = []
    where: list[int] = []
    owner: list[int] = []
    p = header_end
    while p < len(blob):
        (tl,) = struct.unpack_from(">I", blob, p)
        raw = blob[p + 4 : p + 4 + tl]
        text = raw.decode("utf-16-be") if tl == 24 else raw.decode("utf-8")
        h, m, rest = text.split(":")
        s, z = rest.split(".")
        ms = ((int(h) * 60 + int(m)) * 60 + int(s)) * 1000 + int(z)
        (dl,) = struct.unpack_from(">I", blob, p + 4 + tl)
        data_start = p + 8 + tl
        end = data_start + (0 if dl == 0xFFFFFFFF else dl)
        records.append(Record(p, data_start, end, ms))
        device += blob[data_start:end]
        where += range(data_start, end)
        owner += [len(records) - 1] * (end - data_start)
        p = end
    parser = PingParser()
    messages: list[Message] = []
    first = 0
    for i, byte in enumerate(device):
        before = parser.state
        state = parser.parse_byte(byte)
        if before == PingParser.WAIT_START and state == PingParser.WAIT_HEADER:
            first = i
        if state == PingParser.NEW_MESSAGE:
            msg = parser.rx_msg
            ping = msg.message_id in (pv.DEVICE_DATA, pv.AUTO_DEVICE_DATA)
            messages.append(
                Message(
                    message_id=int(msg.message_id),
                    offsets=tuple(where[first : i + 1]),
                    ms=records[owner[first]].ms,
                    angle=int(msg.angle) if ping else None,
                    samples=bytes(msg.data) if ping else b"",
                )
            )
    return Reference(header_end, tuple(records), tuple(messages))


REFERENCES = {name: reference((ROOT / name).read_bytes()) for name in ALL_FIXTURES}


# -- helpers ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Read:
    pings: sl.PingBatch
    problems: tuple[sl.Problem, ...]
    info: sl.LogInfo


def read(
    path: Path,
    *,
    mapping: Mapping[str, float] | None = None,
    mounting: sl.Mounting | None = None,
    speed_of_sound: float = 1500.0,
) -> Read:
    """Read every ping through open_log; every problem must also have been warned about."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", sl.DataWarning)
        log = sl.open_log(path, mapping=mapping, mounting=mounting, speed_of_sound=speed_of_sound)
        info = log.info()
        batches = list(log.pings())
    warned = [w for w in caught if issubclass(w.category, sl.DataWarning)]
    problems = log.problems
    assert len(warned) == 2 * len(problems)  # info() and pings() each warn once per problem
    assert problems == info.problems
    for problem in problems:
        where = f"{path}@{problem.offset}: " if problem.offset is not None else f"{path}: "
        assert any(str(w.message) == where + problem.message for w in warned)
    batch = sl.PingBatch.concat(batches) if batches else sl.PingBatch.empty("grad")
    return Read(batch, problems, info)


def read_quietly(
    path: Path, chunk_bytes: int = pv.DEFAULT_CHUNK_BYTES
) -> tuple[sl.PingBatch, tuple[sl.Problem, ...]]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", sl.DataWarning)
        log = pv.PingViewerLog(path, chunk_bytes=chunk_bytes)
        batches = list(log.pings())
    batch = sl.PingBatch.concat(batches) if batches else sl.PingBatch.empty("grad")
    return batch, log.problems


def samples_of(batch: sl.PingBatch) -> list[bytes]:
    return [batch.intensities[i, : batch.n_samples[i]].astype(np.uint8).tobytes() for i in range(len(batch))]


def assert_same_pings(got: sl.PingBatch, want: sl.PingBatch) -> None:
    np.testing.assert_array_equal(got.t_ns, want.t_ns)
    np.testing.assert_array_equal(got.raw_angle, want.raw_angle)
    np.testing.assert_array_equal(got.angle_rad, want.angle_rad)
    np.testing.assert_array_equal(got.n_samples, want.n_samples)
    np.testing.assert_array_equal(got.range_step_m, want.range_step_m)
    assert got.gain is not None and want.gain is not None
    np.testing.assert_array_equal(got.gain, want.gain)
    assert samples_of(got) == samples_of(want)


def kinds(problems: tuple[sl.Problem, ...]) -> list[str]:
    return [p.kind for p in problems]


def skipped_counts(problems: tuple[sl.Problem, ...]) -> dict[str, int]:
    return {p.message.split(" with id ")[1].split(" ")[0]: p.count for p in problems if p.kind == "skipped"}


def expected_skips(ref: Reference, upto: int | None = None) -> dict[str, int]:
    out: dict[str, int] = {}
    for m in ref.messages:
        if not m.is_ping and (upto is None or m.end <= upto):
            out[str(m.message_id)] = out.get(str(m.message_id), 0) + 1
    return out


FULL = {name: read_quietly(ROOT / name)[0] for name in ALL_FIXTURES}


def golden_list(name: str, key: str) -> list[int]:
    value = GOLDEN[name][key]
    assert isinstance(value, list)
    return [int(v) for v in value]


def golden_int(name: str, key: str) -> int:
    value = GOLDEN[name][key]
    assert isinstance(value, int)
    return value


# -- the committed fixtures ---------------------------------------------------------------------


def test_fixtures_are_not_stale(tmp_path: Path) -> None:
    fresh = gen.generate(tmp_path)
    assert fresh == GOLDEN, "pingviewer-golden.json is stale: run python data_fixtures/gen_pingviewer.py"
    for name in GOLDEN:
        assert (tmp_path / name).read_bytes() == (ROOT / name).read_bytes(), (
            f"{name} is stale: run python data_fixtures/gen_pingviewer.py"
        )


def test_fixture_names_follow_the_convention() -> None:
    for name in ALL_FIXTURES:
        assert Path(name).name.startswith("pingviewer-")
        assert pv.start_time_from_name(name) is not None


@pytest.mark.parametrize("name", ALL_FIXTURES)
def test_fixture_reads_as_its_golden_facts(name: str) -> None:
    facts = GOLDEN[name]
    got = read(ROOT / name)
    batch = got.pings
    t0 = pv.start_time_from_name(name)
    assert t0 is not None
    assert len(batch) == facts["n_pings"]
    assert batch.t_ns.tolist() == [t0 + ms * 1_000_000 for ms in golden_list(name, "elapsed_ms")]
    assert got.info.t_start_ns == facts["t_start_ns"]
    assert got.info.t_end_ns == facts["t_end_ns"]
    assert batch.raw_angle.tolist() == facts["raw_angle"]
    assert batch.n_samples.tolist() == facts["n_samples"]
    assert batch.gain is not None and batch.frequency_hz is not None
    assert batch.gain.tolist() == facts["gain"]
    assert batch.frequency_hz.tolist() == facts["frequency_hz"]
    steps = facts["range_step_m_at_1500"]
    assert isinstance(steps, list)
    np.testing.assert_array_equal(batch.range_step_m, np.asarray(steps, np.float32))
    assert (batch.range_start_m == 0).all()
    valid = np.arange(batch.max_samples)[None, :] < batch.n_samples[:, None]
    assert np.isnan(batch.intensities[~valid]).all()  # padding is NaN, never invented
    digest = hashlib.sha256(batch.intensities[valid].astype(np.uint8).tobytes()).hexdigest()
    assert digest == facts["samples_sha256"]
    np.testing.assert_array_equal(batch.angle_rad, apply_mounting(batch.raw_angle, "grad", sl.Mounting()))
    # The non-ping messages are counted and skipped, one problem per message id, nothing else.
    assert set(kinds(got.problems)) <= {"skipped"}
    assert skipped_counts(got.problems) == facts["skipped"]
    info = got.info
    assert info.format == "pingviewer"
    assert info.time_source == "log"
    assert info.raw_angle_unit == "grad"
    assert info.n_pings == facts["n_pings"]
    assert info.n_samples_min == min(golden_list(name, "n_samples"))
    assert info.n_samples_max == max(golden_list(name, "n_samples"))
    assert info.size_bytes == facts["size_bytes"]
    header = facts["header"]
    assert isinstance(header, dict)
    for key in ("commit", "date", "tag", "os_name", "os_version"):
        assert info.metadata[key] == header[key]
    assert info.metadata["sensor_family"] == str(header["sensor_family"])
    assert info.metadata["sensor_type"] == str(header["sensor_type"])
    assert info.metadata["sensor"] == "Ping360"
    assert info.metadata["string_encoding"] == facts["string_encoding"]
    assert info.metadata["start_time_from"] == "file name"
    assert info.metadata["header_version"] == "1"
    (topic,) = info.topics
    assert topic.name == "ping360"
    types = facts["message_type"]
    assert isinstance(types, list)
    assert topic.message_type == ",".join(types)
    assert topic.message_count == facts["n_pings"]
    assert (topic.t_start_ns, topic.t_end_ns) == (facts["t_start_ns"], facts["t_end_ns"])
    assert topic.adapter == pv.PING360_ADAPTER


def test_info_calls_the_ping_stream_sonar() -> None:
    out = run_cli("info", str(PERSIAN))
    (line,) = [ln for ln in out.splitlines() if ln.startswith("topic")]
    assert "ping360" in line
    assert "not sonar" not in line
    assert f"(read as {pv.PING360_ADAPTER})" in line
    assert "pings        48" in out


@pytest.mark.parametrize("name", ALL_FIXTURES)
def test_fixture_agrees_with_brpings_own_parser(name: str) -> None:
    ref = REFERENCES[name]
    batch, problems = read_quietly(ROOT / name)
    t0 = pv.start_time_from_name(name)
    assert t0 is not None
    assert batch.t_ns.tolist() == [t0 + m.ms * 1_000_000 for m in ref.pings]
    assert batch.raw_angle.tolist() == [m.angle for m in ref.pings]
    assert samples_of(batch) == [m.samples for m in ref.pings]
    firsts = {str(m.message_id): m.start for m in reversed(ref.messages) if not m.is_ping}
    assert {p.message.split(" with id ")[1].split(" ")[0]: p.offset for p in problems} == firsts


@pytest.mark.parametrize("name", FIXTURES)
def test_fixtures_hold_the_awkward_cases(name: str) -> None:
    """Split pings, packed records and empty records are really there (else the tests prove less)."""
    facts = GOLDEN[name]
    ref = REFERENCES[name]
    records_of = [
        {next(i for i, r in enumerate(ref.records) if r.data_start <= o < r.end) for o in m.offsets}
        for m in ref.pings
    ]
    assert sum(len(s) > 1 for s in records_of) == golden_int(name, "n_split_pings") >= 10
    assert sum(r.end == r.data_start for r in ref.records) == golden_int(name, "n_empty_records") >= 1
    starts = [m.start for m in ref.messages]
    packed = sum(sum(r.data_start <= s < r.end for s in starts) >= 2 for r in ref.records)
    assert packed == golden_int(name, "n_records_with_several_messages") >= 2
    assert len(ref.records) == golden_int(name, "n_records")
    del facts


def test_a_short_ping_keeps_its_true_sample_count() -> None:
    batch = FULL[gen.OFFICIAL]
    short = int(np.argmin(batch.n_samples))
    assert batch.n_samples[short] == 6
    assert batch.max_samples == 200
    assert np.isfinite(batch.intensities[short, :6]).all()
    assert np.isnan(batch.intensities[short, 6:]).all()
    # Its neighbours are unaffected.
    assert batch.n_samples[short - 1] > 6 and batch.n_samples[short + 1] > 6


def test_utf16_and_utf8_logs_are_told_apart() -> None:
    assert OFFICIAL.read_bytes().startswith(b"\x00\x00\x00\x34\x00P\x00i")  # 52 bytes of UTF-16BE
    assert THIRD_PARTY.read_bytes().startswith(b"\x00\x00\x00\x1aPingViewer")  # 26 bytes of UTF-8
    assert pv.PingViewerLog(OFFICIAL).header.encoding == "utf-16-be"
    third = pv.PingViewerLog(THIRD_PARTY).header
    assert third.encoding == "utf-8"
    assert third.tag == "pvlog 0.3 (é)"
    assert (third.commit, third.date) == ("", "")  # null QStrings


def test_mixed_string_encodings_are_decoded_one_by_one(tmp_path: Path) -> None:
    ping = gen.device_data(200, np.arange(50, dtype=np.uint8))
    blob = (
        gen.qstring(gen.MAGIC, "utf-8")
        + struct.pack(">I", 1)
        + gen.qstring("abc1234", "utf-16-be")
        + gen.qstring("2024-01-11", "utf-8")
        + gen.qstring("v2.4.1", "utf-16-be")
        + gen.qstring("Ubuntu ☃", "utf-16-be")
        + gen.qstring("22.04", "utf-8")
        + struct.pack(">ii", 1, 2)
        + gen.record(10, ping[:30], "utf-16-be")
        + gen.record(11, ping[30:], "utf-8")
        + gen.record(20, ping, "utf-8")
    )
    path = tmp_path / "mixed-20260601-100000000.bin"
    path.write_bytes(blob)
    log = pv.PingViewerLog(path)
    assert (log.header.commit, log.header.date, log.header.tag) == ("abc1234", "2024-01-11", "v2.4.1")
    assert (log.header.os_name, log.header.os_version) == ("Ubuntu ☃", "22.04")
    batch, problems = read_quietly(path)
    assert problems == ()
    assert batch.t_ns.tolist() == [T0_OFFICIAL + 10_000_000, T0_OFFICIAL + 20_000_000]
    assert samples_of(batch) == [bytes(range(50))] * 2


# -- time strings in the logging computer's digits -----------------------------------------------

# The digit zero of scripts whose locales write their own digits (each block holds 0..9 in order).
LOCALE_ZEROS = {
    "arabic-indic": "\u0660",
    "extended-arabic-indic": "\u06f0",  # Persian, Urdu
    "devanagari": "\u0966",  # Hindi, Marathi, Nepali
    "bengali": "\u09e6",
    "thai": "\u0e50",
    "myanmar": "\u1040",
    "full-width": "\uff10",
    "adlam": "\U0001e950",  # outside the BMP: a surrogate pair in UTF-16, 4 bytes in UTF-8
}


@pytest.mark.parametrize("name", [gen.PERSIAN, gen.PERSIAN_UTF8])
def test_persian_fixtures_carry_extended_arabic_indic_digits(name: str) -> None:
    """The fixtures really have the trait (else the golden-facts tests prove nothing about it)."""
    blob = (ROOT / name).read_bytes()
    encoding = GOLDEN[name]["string_encoding"]
    assert isinstance(encoding, str)
    texts = [blob[r.start + 4 : r.data_start - 4].decode(encoding) for r in REFERENCES[name].records]
    assert len(texts) == golden_int(name, "n_records")
    digits = {c for t in texts for c in t if c not in ":."}
    assert digits == {chr(0x06F0 + d) for d in range(10)}  # every digit occurs, and only those
    assert GOLDEN[name]["time_digits"] == "U+06F0"
    widths = {r.data_start - 4 - r.start - 4 for r in REFERENCES[name].records}
    assert widths == ({24} if encoding == "utf-16-be" else {21})  # 2-byte digits in UTF-8


def locale_log(tmp_path: Path, zero: str, encoding: str, stamps: list[int], name: str = "x") -> Path:
    """A small log of one ping per record, with times written in the digits of ``zero``."""
    pings = [gen.device_data(150 + 3 * i, np.full(60, i, np.uint8)) for i in range(len(stamps))]
    blob = gen.header(encoding, gen.Build()) + b"".join(
        gen.record(ms, ping, encoding, zero) for ms, ping in zip(stamps, pings, strict=True)
    )
    path = tmp_path / f"{name}-20260601-100000000.bin"
    path.write_bytes(blob)
    return path


STAMPS = [0, 1, 3_599_999, 3_723_456, 45_296_789, 86_399_999, 3_000]  # the last wraps past 24 h


@pytest.mark.parametrize("zero", LOCALE_ZEROS.values(), ids=LOCALE_ZEROS.keys())
@pytest.mark.parametrize("encoding", ["utf-16-be", "utf-8"])
@pytest.mark.parametrize("fast", [True, False])
def test_time_strings_in_any_decimal_digits_are_read(
    tmp_path: Path, zero: str, encoding: str, fast: bool
) -> None:
    ascii_log = locale_log(tmp_path, "0", encoding, STAMPS, "ascii")
    local_log = locale_log(tmp_path, zero, encoding, STAMPS, "local")
    before = pv._FAST
    pv._FAST = fast
    try:
        want, _ = read_quietly(ascii_log)
        got, problems = read_quietly(local_log, chunk_bytes=257)
    finally:
        pv._FAST = before
    assert problems == ()
    elapsed = [*STAMPS[:-1], 86_400_000 + STAMPS[-1]]
    assert ((got.t_ns - T0_OFFICIAL) // 1_000_000).tolist() == elapsed
    assert_same_pings(got, want)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    digits=st.lists(
        st.characters(categories=["Nd"]), min_size=9, max_size=9
    ),  # any decimal digits, of any scripts, mixed
    utf8=st.booleans(),
    chunk=st.integers(40, 600),
)
def test_any_mixture_of_decimal_digits_reads_alike_by_both_paths(
    tmp_path: Path, digits: list[str], utf8: bool, chunk: int
) -> None:
    value = [unicodedata.decimal(c) for c in digits]
    value[2] %= 6  # tens of minutes and of seconds
    value[4] %= 6
    chars = [chr(ord(c) - unicodedata.decimal(c) + v) for c, v in zip(digits, value, strict=True)]
    hh, mm, ss, zzz = ("".join(chars[a:b]) for a, b in ((0, 2), (2, 4), (4, 6), (6, 9)))
    text = f"{hh}:{mm}:{ss}.{zzz}"
    ms = int(text[0:2]) * 3_600_000 + int(text[3:5]) * 60_000 + int(text[6:8]) * 1000 + int(text[9:12])
    encoding = "utf-8" if utf8 else "utf-16-be"
    ping = gen.device_data(7, np.arange(55, dtype=np.uint8))
    record = gen.qstring(text, encoding) + gen.qbytes(ping)
    path = tmp_path / "mixed-digits-20260601-100000000.bin"
    path.write_bytes(gen.header(encoding, gen.Build()) + record * 3)
    fast, exact = outcome(path, chunk, fast=True), outcome(path, chunk, fast=False)
    assert not isinstance(fast, str) and not isinstance(exact, str)
    assert_same_pings(fast[0], exact[0])
    assert fast[1] == exact[1] == ()
    assert ((fast[0].t_ns - T0_OFFICIAL) // 1_000_000).tolist() == [ms] * 3


def test_a_start_time_in_local_digits_in_the_file_name_is_read() -> None:
    persian = "".join(chr(0x06F0 + int(c)) if c.isdigit() else c for c in "20260601-100000123.bin")
    assert pv.start_time_from_name(persian) == T0_OFFICIAL + 123_000_000


@pytest.mark.parametrize("fast", [True, False])
@pytest.mark.parametrize(
    "bad",
    [
        "\u06f0\u06f1:\u06f6\u06f0:\u06f0\u06f0.\u06f0\u06f0\u06f0",  # 60 minutes
        "\u06f0\u06f1:\u06f2x:\u06f0\u06f0.\u06f0\u06f0\u06f0",  # a letter for a digit
        "\u2160\u2161:\u06f2\u06f0:\u06f0\u06f0.\u06f0\u06f0\u06f0",  # Roman numerals: not decimal
        "\u06f0\u06f1\u066b\u06f2\u06f0:\u06f0\u06f0.\u06f0\u06f0\u06f0"[:12],  # another separator
    ],
)
def test_a_malformed_time_string_is_reported_as_such_never_as_a_cut(
    tmp_path: Path, bad: str, fast: bool
) -> None:
    ping = gen.device_data(9, np.arange(60, dtype=np.uint8))
    good = gen.record(100, ping, "utf-16-be", gen.PERSIAN_ZERO)
    broken = gen.qstring(bad, "utf-16-be") + gen.qbytes(ping)
    head = gen.header("utf-16-be", gen.Build())
    before = pv._FAST
    pv._FAST = fast
    try:
        # Amid good records: that record alone is skipped, named with what it holds.
        path = tmp_path / "one-20260601-100000000.bin"
        path.write_bytes(head + good + broken + good)
        got = read(path)
        assert len(got.pings) == 2
        (corrupt,) = got.problems
        assert corrupt.kind == "corrupt"
        assert corrupt.offset == len(head) + len(good)
        assert f"has a malformed time string {bad!r}" in corrupt.message
        # In every record: an error that says so, not that the log was cut.
        path = tmp_path / "all-20260601-100000000.bin"
        path.write_bytes(head + broken * 4)
        with pytest.raises(sl.LogFormatError) as caught:
            read(path)
    finally:
        pv._FAST = before
    text = str(caught.value)
    assert f"@{len(head)}: no Ping360 ping could be read: the record at offset {len(head)} has a " in text
    assert f"malformed time string {bad!r}" in text
    assert "cut" not in text


# -- times and ranges ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("20260601-100000000.bin", T0_OFFICIAL),
        ("pingviewer-20260601-100000000.bin", T0_OFFICIAL),
        ("dive3-20260601-100000123-port.bin", T0_OFFICIAL + 123_000_000),
        ("/some/dir/20251231-235959999.bin", 1_767_225_599_999_000_000),
        ("20261301-100000000.bin", None),  # month 13
        ("20260601-250000000.bin", None),  # hour 25
        ("120260601-100000000.bin", None),  # more digits than the pattern
        ("20260601-1000000001.bin", None),
        ("20260601_100000000.bin", None),
        ("ping360.bin", None),
    ],
)
def test_start_time_from_name(name: str, expected: int | None) -> None:
    assert pv.start_time_from_name(name) == expected


def test_times_come_from_the_file_name_and_elapsed_times() -> None:
    batch = FULL[gen.OFFICIAL]
    assert datetime.fromtimestamp(int(batch.t_ns[0]) // 10**9, UTC) == datetime(2026, 6, 1, 10, tzinfo=UTC)
    ref = REFERENCES[gen.OFFICIAL]
    assert batch.t_ns.tolist() == [T0_OFFICIAL + m.ms * 1_000_000 for m in ref.pings]


def test_the_third_party_log_crosses_midnight_into_the_new_year() -> None:
    batch = FULL[gen.THIRD_PARTY]
    first = datetime.fromtimestamp(int(batch.t_ns[0]) / 1e9, UTC)
    last = datetime.fromtimestamp(int(batch.t_ns[-1]) / 1e9, UTC)
    assert (first.year, first.month, first.day, first.hour) == (2025, 12, 31, 23)
    assert (last.year, last.month, last.day, last.hour) == (2026, 1, 1, 0)
    assert (np.diff(batch.t_ns) >= 0).all()  # pings packed in one record share its time


def test_utc_offset_is_subtracted_from_the_local_file_name_time() -> None:
    got = read(OFFICIAL, mapping={"utc_offset_h": 2})
    np.testing.assert_array_equal(got.pings.t_ns, FULL[gen.OFFICIAL].t_ns - 2 * 3_600_000_000_000)
    half = read(OFFICIAL, mapping={"utc_offset_h": -5.5}).pings
    np.testing.assert_array_equal(half.t_ns, FULL[gen.OFFICIAL].t_ns + 19_800_000_000_000)
    assert got.info.time_source == "log"


def test_start_ns_overrides_the_file_name() -> None:
    start = 1_700_000_000_123_456_789
    ref = REFERENCES[gen.OFFICIAL]
    for mapping in ({"start_ns": start}, {"start_ns": start, "utc_offset_h": 3}):
        got = read(OFFICIAL, mapping=mapping)
        assert got.pings.t_ns.tolist() == [start + m.ms * 1_000_000 for m in ref.pings]
        assert got.info.time_source == "log"
        assert got.info.metadata["start_time_from"] == "mapping start_ns"
    # start_ns = 0 is FieldMapping's default, so it means "not given": the file name counts.
    np.testing.assert_array_equal(read(OFFICIAL, mapping={"start_ns": 0}).pings.t_ns, FULL[gen.OFFICIAL].t_ns)


def test_without_a_start_time_times_count_from_zero(tmp_path: Path) -> None:
    renamed = tmp_path / "x.dat"
    shutil.copy(OFFICIAL, renamed)
    got = read(renamed)
    assert got.info.format == "pingviewer"  # sniffed by content, not by suffix
    assert got.info.time_source == "synthesized"
    assert got.pings.t_ns.tolist() == [m.ms * 1_000_000 for m in REFERENCES[gen.OFFICIAL].pings]
    given_start = read(renamed, mapping={"start_ns": 5 * 10**18})
    assert given_start.info.time_source == "log"
    assert given_start.pings.t_ns[0] == 5 * 10**18 + got.pings.t_ns[0]


def test_elapsed_times_that_wrap_past_24_hours_go_on_counting(tmp_path: Path) -> None:
    ping = gen.device_data(100, np.full(20, 7, np.uint8))
    day = 86_400_000
    stamps = [day - 20, day - 10, 5, 15, day - 1, 3]  # Ping Viewer writes the time of day
    blob = gen.header("utf-16-be", gen.Build()) + b"".join(gen.record(ms, ping, "utf-16-be") for ms in stamps)
    path = tmp_path / "long-20260601-100000000.bin"
    path.write_bytes(blob)
    batch, problems = read_quietly(path)
    assert problems == ()
    elapsed = (batch.t_ns - T0_OFFICIAL) // 1_000_000
    assert elapsed.tolist() == [day - 20, day - 10, day + 5, day + 15, 2 * day - 1, 2 * day + 3]


def test_range_step_follows_speed_of_sound_and_sample_period() -> None:
    base = read(OFFICIAL).pings
    slow = read(OFFICIAL, speed_of_sound=1480.0).pings
    periods = np.asarray(golden_list(gen.OFFICIAL, "sample_period"), np.float64)
    np.testing.assert_array_equal(base.range_step_m, (1500.0 * periods * 25e-9 / 2).astype(np.float32))
    np.testing.assert_array_equal(slow.range_step_m, (1480.0 * periods * 25e-9 / 2).astype(np.float32))
    assert len(set(periods.tolist())) == 2  # the fixture changes range half-way
    np.testing.assert_allclose(slow.range_step_m / base.range_step_m, 1480 / 1500, rtol=1e-6)
    assert math.isclose(float(base.range_step_m[0]), 1500 * 2222 * 12.5e-9, rel_tol=1e-6)


@pytest.mark.parametrize("bad", [0.0, -1500.0, float("nan"), float("inf")])
def test_a_bad_speed_of_sound_is_refused(bad: float) -> None:
    with pytest.raises(sl.ConfigError, match="speed_of_sound must be a positive number"):
        sl.open_log(OFFICIAL, speed_of_sound=bad)


def test_the_mounting_is_applied_to_gradians() -> None:
    mounting = sl.Mounting(zero=200, direction=-1, unit="grad")
    batch = read(OFFICIAL, mounting=mounting).pings
    np.testing.assert_array_equal(batch.angle_rad, apply_mounting(batch.raw_angle, "grad", mounting))
    assert np.abs(batch.angle_rad).max() < math.radians(30 * 0.9 + 1e-9)  # 170..230 grad around 200


def test_time_filtering_works_through_the_shared_surface() -> None:
    full = FULL[gen.OFFICIAL]
    lo, hi = int(full.t_ns[10]), int(full.t_ns[20])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", sl.DataWarning)
        part = sl.PingBatch.concat(list(sl.open_log(OFFICIAL).pings(lo, hi)))
    assert part.t_ns.tolist() == full.t_ns[(full.t_ns >= lo) & (full.t_ns < hi)].tolist()


# -- streaming ----------------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(name=st.sampled_from(FIXTURES), chunk=st.integers(1, 3000), fast=st.booleans())
def test_block_size_and_fast_paths_change_nothing(name: str, chunk: int, fast: bool) -> None:
    before = pv._FAST
    pv._FAST = fast
    try:
        batch, problems = read_quietly(ROOT / name, chunk_bytes=chunk)
    finally:
        pv._FAST = before
    assert_same_pings(batch, FULL[name])
    assert skipped_counts(problems) == GOLDEN[name]["skipped"]
    assert set(kinds(problems)) == {"skipped"}


def test_small_blocks_really_stream() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", sl.DataWarning)
        batches = list(pv.PingViewerLog(OFFICIAL, chunk_bytes=500).pings())
    assert len(batches) > 10
    assert_same_pings(sl.PingBatch.concat(batches), FULL[gen.OFFICIAL])


def device_stream(ref: Reference, blob: bytes) -> tuple[bytes, list[int]]:
    """The log's device bytes, and where each message starts in them."""
    data = b"".join(blob[r.data_start : r.end] for r in ref.records)
    position = {o: i for i, o in enumerate(o for r in ref.records for o in range(r.data_start, r.end))}
    return data, [position[m.start] for m in ref.messages]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cuts=st.lists(st.integers(1, 20_000), max_size=120), utf8=st.booleans())
def test_messages_split_anywhere_across_records(tmp_path: Path, cuts: list[int], utf8: bool) -> None:
    """Re-cut the device stream at arbitrary points: same pings, each at its first record's time."""
    blob = OFFICIAL.read_bytes()
    ref = REFERENCES[gen.OFFICIAL]
    data, starts = device_stream(ref, blob)
    bounds = sorted({0, len(data), *(c % len(data) for c in cuts)})
    encoding = "utf-8" if utf8 else "utf-16-be"
    records = [gen.record(10 * k, data[a:b], encoding) for k, (a, b) in enumerate(itertools.pairwise(bounds))]
    path = tmp_path / "recut-20260601-100000000.bin"
    path.write_bytes(gen.header(encoding, gen.Build()) + b"".join(records))
    batch, problems = read_quietly(path)
    record_of = [
        int(np.searchsorted(bounds, s, side="right")) - 1
        for s, m in zip(starts, ref.messages, strict=True)
        if m.is_ping
    ]
    assert batch.t_ns.tolist() == [T0_OFFICIAL + 10_000_000 * k for k in record_of]
    assert samples_of(batch) == [m.samples for m in ref.pings]
    assert set(kinds(problems)) == {"skipped"}


def test_memory_stays_bounded_on_a_long_log(tmp_path: Path) -> None:
    ping = gen.device_data(200, np.arange(1200, dtype=np.uint64).astype(np.uint8))
    record = gen.record(5, ping, "utf-16-be")
    path = tmp_path / "long-20260601-100000000.bin"
    with path.open("wb") as f:
        f.write(gen.header("utf-16-be", gen.Build()))
        f.write(record * 20_000)  # 25 MB
    tracemalloc.start()
    try:
        n = 0
        for batch in pv.PingViewerLog(path, chunk_bytes=1 << 20).pings():
            n += len(batch)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert n == 20_000
    assert peak < 40 << 20  # a few 1 MiB blocks and their float32 batches, not the 25 MB file


# -- damage -------------------------------------------------------------------------------------


def record_bounds(ref: Reference) -> set[int]:
    return {ref.header_end} | {r.end for r in ref.records}


def expected_cut(ref: Reference, k: int) -> int | None:
    """Where a reader must say it stopped, for a file cut after ``k`` bytes (None: no truncation)."""
    inside = [r.start for r in ref.records if r.start < k < r.end]
    straddle = [m.start for m in ref.messages if m.start < k < m.end]
    return min(inside + straddle, default=None)


def check_cut(name: str, k: int, tmp_path: Path) -> None:
    blob = (ROOT / name).read_bytes()
    ref = REFERENCES[name]
    path = tmp_path / Path(name).name  # the same name, so the same start time
    path.write_bytes(blob[:k])
    complete = [m for m in ref.pings if m.end <= k]
    if k < 8:  # too short for open_log to tell what it is (see the header tests); the reader can
        with pytest.raises(
            sl.LogFormatError, match=rf"{path.name}@{k}: the file ends inside the Ping Viewer header"
        ):
            pv.PingViewerLog(path)
        return
    if k < ref.header_end:
        with pytest.raises(
            sl.LogFormatError, match=rf"{path.name}@{k}: the file ends inside the Ping Viewer header"
        ):
            read(path)
        return
    if not complete:
        stopped = expected_cut(ref, k)
        what = (
            "cut before its first complete Ping360 ping" if stopped is not None else "holds no Ping360 ping"
        )
        with pytest.raises(
            sl.LogFormatError, match=rf"{path.name}@{stopped if stopped is not None else k}: .*{what}"
        ):
            read(path)
        return
    got = read(path)
    assert_same_pings(got.pings, FULL[name].take(slice(0, len(complete))))
    stopped = expected_cut(ref, k)
    truncated = [p for p in got.problems if p.kind == "truncated"]
    if stopped is None:
        assert k in record_bounds(ref)
        assert truncated == []
    else:
        assert len(truncated) == 1
        assert truncated[0].offset == stopped
    assert skipped_counts(got.problems) == expected_skips(ref, k)
    assert set(kinds(got.problems)) <= {"truncated", "skipped"}


def sweep_offsets(name: str) -> list[int]:
    ref = REFERENCES[name]
    size = len((ROOT / name).read_bytes())
    marks = set(range(0, size + 1, 37))
    for r in ref.records:
        marks |= {
            r.start - 1,
            r.start,
            r.start + 1,
            r.start + 5,
            r.data_start - 1,
            r.data_start,
            r.data_start + 1,
        }
    for m in ref.messages:
        marks |= {m.start, m.start + 1, m.start + 2, m.start + 9, m.end - 2, m.end - 1, m.end, m.end + 1}
    return sorted(k for k in marks if 0 <= k <= size)


@pytest.mark.parametrize("name", FIXTURES)
def test_truncation_at_many_offsets(name: str, tmp_path: Path) -> None:
    offsets = sweep_offsets(name)
    assert len(offsets) > 500
    for k in offsets:
        check_cut(name, k, tmp_path)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(name=st.sampled_from(FIXTURES), fraction=st.floats(0, 1))
def test_truncation_anywhere(tmp_path: Path, name: str, fraction: float) -> None:
    size = len((ROOT / name).read_bytes())
    check_cut(name, round(fraction * size), tmp_path)


def test_a_cut_exactly_at_a_record_end_between_messages_reports_nothing(tmp_path: Path) -> None:
    ref = REFERENCES[gen.OFFICIAL]
    clean = [r.end for r in ref.records if expected_cut(ref, r.end) is None and r.end < ref.records[-1].end]
    split = [r.end for r in ref.records if expected_cut(ref, r.end) is not None]
    assert clean and split  # both kinds of record end exist in the fixture
    path = tmp_path / OFFICIAL.name
    path.write_bytes(OFFICIAL.read_bytes()[: clean[len(clean) // 2]])
    assert "truncated" not in kinds(read(path).problems)
    path.write_bytes(OFFICIAL.read_bytes()[: split[len(split) // 2]])  # a message continues past it
    (cut,) = [p for p in read(path).problems if p.kind == "truncated"]
    assert "inside a message" in cut.message


@pytest.mark.parametrize("k", [0, 1, 5, 8, 30, 55, 57, 100, 207])
def test_a_cut_inside_the_header_names_file_and_offset(tmp_path: Path, k: int) -> None:
    path = tmp_path / "cut-20260601-100000000.bin"
    path.write_bytes(OFFICIAL.read_bytes()[:k])
    if k == 0:
        with pytest.raises(sl.UnsupportedFormatError, match=r"cut-.*\.bin: the file is empty"):
            sl.open_log(path)
        return
    if k < 8:  # too little to recognise: no reader claims it
        with pytest.raises(
            sl.UnsupportedFormatError, match=r"cut-20260601-100000000\.bin@0: not a sonar log"
        ):
            sl.open_log(path)
        with pytest.raises(
            sl.LogFormatError, match=rf"cut-20260601-100000000\.bin@{k}: the file ends inside"
        ):
            pv.PingViewerLog(path)
        return
    with pytest.raises(
        sl.LogFormatError,
        match=rf"cut-20260601-100000000\.bin@{k}: the file ends inside the Ping Viewer header.*copy it again",
    ):
        sl.open_log(path)


def test_something_else_is_not_a_ping_viewer_log(tmp_path: Path) -> None:
    path = tmp_path / "other.bin"
    path.write_bytes(b"\x00\x00\x00\x10" + "Something else!!".encode("utf-16-be")[:16] + bytes(40))
    assert not pv.sniff(path.read_bytes())
    with pytest.raises(
        sl.LogFormatError, match=r"other\.bin@0: not a Ping Viewer sensor log: it does not start"
    ):
        pv.PingViewerLog(path)


def test_sniff() -> None:
    assert pv.sniff(OFFICIAL.read_bytes()[:64])
    assert pv.sniff(THIRD_PARTY.read_bytes()[:64])
    assert pv.sniff(OFFICIAL.read_bytes()[:9])  # cut inside the magic: still claimed, to say so
    assert not pv.sniff(OFFICIAL.read_bytes()[:7])
    assert not pv.sniff(b"")
    assert not pv.sniff(b"t_ns,angle_grad,s0\n1,2,3\n")
    assert not pv.sniff(gen.device_data(1, np.zeros(5, np.uint8)))  # a raw ping-protocol stream
    assert sl.open_log(OFFICIAL).format == "pingviewer"


def header_with(*, version: int = 1, sensor_type: int = 2) -> bytes:
    return gen.header("utf-16-be", gen.Build(version=version, sensor_type=sensor_type))


def test_a_newer_header_version_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "v2-20260601-100000000.bin"
    path.write_bytes(header_with(version=2) + OFFICIAL.read_bytes()[REFERENCES[gen.OFFICIAL].header_end :])
    with pytest.raises(
        sl.LogFormatError, match=r"@56: the Ping Viewer header has version 2.*upgrade sonarlab"
    ):
        sl.open_log(path)


def test_a_corrupt_header_string_length_is_refused(tmp_path: Path) -> None:
    blob = bytearray(OFFICIAL.read_bytes())
    blob[60:64] = struct.pack(">I", 0x7FFFFFF0)  # the commit string's length
    path = tmp_path / "bad-20260601-100000000.bin"
    path.write_bytes(bytes(blob))
    with pytest.raises(
        sl.LogFormatError, match=r"@60: the Ping Viewer header is corrupt: the build commit claims"
    ):
        sl.open_log(path)


def test_a_log_without_pings_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "empty-20260601-100000000.bin"
    stream = gen.device_information() + gen.protocol_version() + gen.device_information()
    path.write_bytes(header_with() + gen.record(1, stream, "utf-16-be"))
    with pytest.raises(
        sl.LogFormatError, match=r"@\d+: the file holds no Ping360 ping.*2 with id 4, 1 with id 5"
    ):
        read(path)
    ping1d = tmp_path / "echo-20260601-100000000.bin"
    ping1d.write_bytes(header_with(sensor_type=1) + gen.record(1, gen.protocol_version(), "utf-16-be"))
    with pytest.raises(
        sl.LogFormatError, match=r"the sensor is a Ping1D echosounder; sonarlab reads Ping360"
    ):
        read(ping1d)


def with_byte(blob: bytes, offset: int, xor: int) -> bytes:
    out = bytearray(blob)
    out[offset] ^= xor
    return bytes(out)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    name=st.sampled_from(FIXTURES),
    which=st.integers(0, 10**6),
    at=st.integers(0, 10**6),
    xor=st.integers(1, 255),
)
def test_a_flipped_byte_loses_exactly_that_ping(
    tmp_path: Path, name: str, which: int, at: int, xor: int
) -> None:
    ref = REFERENCES[name]
    index = which % len(ref.pings)
    victim = ref.pings[index]
    # Any byte but the length field (bytes 2-3), whose damage may also read as a cut-off message.
    positions = [o for i, o in enumerate(victim.offsets) if i not in (2, 3)]
    path = tmp_path / Path(name).name
    path.write_bytes(with_byte((ROOT / name).read_bytes(), positions[at % len(positions)], xor))
    got = read(path)
    keep = np.arange(len(FULL[name])) != index
    assert_same_pings(got.pings, FULL[name].take(keep))
    (corrupt,) = [p for p in got.problems if p.kind == "corrupt"]
    assert corrupt.offset == victim.start
    assert (
        f"bytes of device data from offset {victim.start} are no valid ping-protocol message"
        in corrupt.message
    )
    assert skipped_counts(got.problems) == GOLDEN[name]["skipped"]
    assert set(kinds(got.problems)) == {"corrupt", "skipped"}


@pytest.mark.parametrize("name", FIXTURES)
@pytest.mark.parametrize("at", [0, 1, 9, -1])
def test_damage_in_the_last_message_is_reported_too(tmp_path: Path, name: str, at: int) -> None:
    """Unreadable bytes at the very end of the stream are reported, not dropped silently."""
    victim = REFERENCES[name].messages[-1]
    assert victim.is_ping
    path = tmp_path / Path(name).name
    path.write_bytes(with_byte((ROOT / name).read_bytes(), victim.offsets[at], 1))
    got = read(path)
    assert_same_pings(got.pings, FULL[name].take(slice(0, len(FULL[name]) - 1)))
    (corrupt,) = [p for p in got.problems if p.kind == "corrupt"]
    assert corrupt.offset == victim.start
    assert "they run to the end of the device stream" in corrupt.message


@pytest.mark.parametrize("value", [0, 1, 40, 0xFFFF])
def test_a_damaged_length_field_loses_that_ping_only(tmp_path: Path, value: int) -> None:
    ref = REFERENCES[gen.OFFICIAL]
    index = 30
    victim = ref.pings[index]
    blob = bytearray(OFFICIAL.read_bytes())
    blob[victim.offsets[2]] = value & 0xFF
    blob[victim.offsets[3]] = value >> 8
    path = tmp_path / OFFICIAL.name
    path.write_bytes(bytes(blob))
    got = read(path)
    keep = np.arange(len(FULL[gen.OFFICIAL])) != index
    assert_same_pings(got.pings, FULL[gen.OFFICIAL].take(keep))
    (corrupt,) = [p for p in got.problems if p.kind == "corrupt"]
    assert corrupt.offset == victim.start


def test_garbage_between_messages_is_skipped_and_reported(tmp_path: Path) -> None:
    ref = REFERENCES[gen.OFFICIAL]
    blob = OFFICIAL.read_bytes()
    # After a record that ends where a message ends, add a record of noise (with a stray "BR").
    at = next(r for r in ref.records[10:] if any(m.end == r.end for m in ref.messages))
    junk = bytes(range(1, 60)) + b"BR\x05\x00" + bytes(range(60, 90))
    path = tmp_path / OFFICIAL.name
    path.write_bytes(blob[: at.end] + gen.record(at.ms, junk, "utf-16-be") + blob[at.end :])
    got = read(path)
    assert_same_pings(got.pings, FULL[gen.OFFICIAL])
    (corrupt,) = [p for p in got.problems if p.kind == "corrupt"]
    assert corrupt.offset == at.end + 32  # the junk's first byte, after its record header
    assert corrupt.message.startswith(f"{len(junk)} bytes of device data from offset {at.end + 32}")


def test_a_huge_record_length_allocates_nothing_and_is_reported(tmp_path: Path) -> None:
    ref = REFERENCES[gen.OFFICIAL]
    blob = bytearray(OFFICIAL.read_bytes())
    middle = ref.records[len(ref.records) // 2]
    blob[middle.data_start - 4 : middle.data_start] = struct.pack(">I", 0x7FFFFFF0)
    path = tmp_path / OFFICIAL.name
    path.write_bytes(bytes(blob))
    tracemalloc.start()
    try:
        got = read(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 20 << 20
    # The data runs to the next valid record header, so nothing is lost.
    assert_same_pings(got.pings, FULL[gen.OFFICIAL])
    (corrupt,) = [p for p in got.problems if p.kind == "corrupt"]
    assert corrupt.offset == middle.start
    assert f"declares {0x7FFFFFF0} data bytes" in corrupt.message
    assert f"next valid record, at offset {middle.end}" in corrupt.message


def test_a_huge_length_in_the_last_record_is_a_truncation(tmp_path: Path) -> None:
    ref = REFERENCES[gen.OFFICIAL]
    blob = bytearray(OFFICIAL.read_bytes())
    last = ref.records[-1]
    blob[last.data_start - 4 : last.data_start] = struct.pack(">I", 0xFFFFFFF0)
    path = tmp_path / OFFICIAL.name
    path.write_bytes(bytes(blob))
    got = read(path)
    assert_same_pings(got.pings, FULL[gen.OFFICIAL])
    (cut,) = [p for p in got.problems if p.kind == "truncated"]
    assert cut.offset == last.start
    assert "which declares 4294967280 data bytes" in cut.message


def test_a_length_too_large_but_inside_the_file_is_reported(tmp_path: Path) -> None:
    """The documented limit: swallowed record headers are reported; the pings keep their samples."""
    ref = REFERENCES[gen.OFFICIAL]
    blob = bytearray(OFFICIAL.read_bytes())
    record = ref.records[20]
    swallowed = ref.records[21:24]
    blob[record.data_start - 4 : record.data_start] = struct.pack(">I", swallowed[-1].end - record.data_start)
    path = tmp_path / OFFICIAL.name
    path.write_bytes(bytes(blob))
    got = read(path)
    corrupt = [p for p in got.problems if p.kind == "corrupt"]
    assert corrupt
    touching = [m.start for m in ref.messages if m.end > record.data_start and m.start < swallowed[-1].end]
    assert {p.offset for p in corrupt} <= set(range(min(touching), swallowed[-1].end))

    def straddles(m: Message) -> bool:  # a swallowed header lands inside it
        return any(m.start < s.start and m.end > s.data_start for s in swallowed)

    assert samples_of(got.pings) == [m.samples for m in ref.pings if not straddles(m)]
    assert any(straddles(m) for m in ref.pings)  # the damage does break a ping here


def test_a_corrupt_time_string_skips_that_record(tmp_path: Path) -> None:
    ref = REFERENCES[gen.OFFICIAL]
    blob = bytearray(OFFICIAL.read_bytes())
    starts = {m.start for m in ref.messages}
    ends = {m.end for m in ref.messages}
    # A record that holds whole pings only: exactly those are lost.
    victim = next(
        r
        for r in ref.records[5:]
        if r.data_start in starts
        and r.end in ends
        and any(r.data_start <= m.start < r.end for m in ref.pings)
    )
    lost = [i for i, m in enumerate(ref.pings) if victim.data_start <= m.start < victim.end]
    for damage in (b"\x7f\xff\xff\xff", b"\xff\xff\xff\xff"):
        blob[victim.start : victim.start + 4] = damage
        path = tmp_path / OFFICIAL.name
        path.write_bytes(bytes(blob))
        got = read(path)
        keep = ~np.isin(np.arange(len(ref.pings)), lost)
        assert_same_pings(got.pings, FULL[gen.OFFICIAL].take(keep))
        (corrupt,) = [p for p in got.problems if p.kind == "corrupt"]
        assert corrupt.offset == victim.start
        assert f"skipped to the next valid record, at offset {victim.end}" in corrupt.message
    blob[victim.start : victim.start + 4] = struct.pack(">I", 24)
    blob[victim.start + 4 + 2 * 3 + 1] = ord("x")  # "00:x0:..."
    path.write_bytes(bytes(blob))
    (corrupt,) = [p for p in read(path).problems if p.kind == "corrupt"]
    assert "malformed time string" in corrupt.message


def test_zero_length_and_null_records_change_nothing(tmp_path: Path) -> None:
    ref = REFERENCES[gen.OFFICIAL]
    blob = OFFICIAL.read_bytes()
    # Between the two parts of a split ping, and between two records elsewhere.
    second, _ = next(
        (r, m) for m in ref.pings for r in ref.records if m.start < r.data_start < m.end
    )  # the record that holds a split ping's second part
    other = ref.records[3]
    empty = gen.record(second.ms, b"", "utf-16-be") + gen.record(second.ms, None, "utf-16-be")
    for at in sorted((second.start, other.end), reverse=True):
        blob = blob[:at] + empty + blob[at:]
    path = tmp_path / OFFICIAL.name
    path.write_bytes(blob)
    got = read(path)
    assert_same_pings(got.pings, FULL[gen.OFFICIAL])
    assert set(kinds(got.problems)) == {"skipped"}


def raw_message(message_id: int, payload: bytes) -> bytes:
    body = struct.pack("<2sHHBB", b"BR", len(payload), message_id, 0, 0) + payload
    return body + struct.pack("<H", sum(body) & 0xFFFF)


def test_a_ping_whose_data_length_disagrees_is_skipped(tmp_path: Path) -> None:
    good = gen.device_data(100, np.full(30, 9, np.uint8))
    fields = struct.pack("<BBHHHHHH", 1, 1, 101, 40, 2222, 750, 30, 29)  # data_length 29, 30 bytes follow
    bad = raw_message(pv.DEVICE_DATA, fields + bytes(30))
    path = tmp_path / "dl-20260601-100000000.bin"
    path.write_bytes(header_with() + gen.record(1, good + bad + good, "utf-16-be"))
    got = read(path)
    assert got.pings.raw_angle.tolist() == [100, 100]
    (corrupt,) = got.problems
    assert corrupt.kind == "corrupt"
    assert "1 ping message(s) have a data_length that disagrees" in corrupt.message
    assert corrupt.offset == len(header_with()) + 32 + len(good)


def test_a_ping_without_samples_is_kept(tmp_path: Path) -> None:
    fields = struct.pack("<BBHHHHHH", 1, 2, 7, 40, 2222, 750, 1200, 0)  # brping cannot pack this
    empty = raw_message(pv.DEVICE_DATA, fields)
    full = gen.device_data(8, np.arange(4, dtype=np.uint8))
    path = tmp_path / "zero-20260601-100000000.bin"
    path.write_bytes(header_with() + gen.record(1, empty + full, "utf-16-be"))
    got = read(path)
    assert got.pings.n_samples.tolist() == [0, 4]
    assert np.isnan(got.pings.intensities[0]).all()
    assert got.pings.intensities[1].tolist() == [0, 1, 2, 3]
    assert got.problems == ()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    name=st.sampled_from(FIXTURES),
    edits=st.lists(
        st.tuples(st.floats(0, 1), st.integers(0, 255), st.integers(0, 3)), min_size=1, max_size=6
    ),
    chunk=st.integers(16, 4096),
)
def test_fast_and_exact_paths_agree_on_damaged_files(
    tmp_path: Path, name: str, edits: list[tuple[float, int, int]], chunk: int
) -> None:
    """Random overwrites, insertions and deletions: both paths read the same, whatever it is."""
    blob = bytearray((ROOT / name).read_bytes())
    start = REFERENCES[name].header_end
    for where, value, how in edits:
        i = start + round(where * (len(blob) - start - 1))
        if how == 0:
            blob[i] = value
        elif how == 1:
            blob[i:i] = bytes([value]) * 3
        elif how == 2:
            del blob[i : i + value]
        else:
            blob[i : i + 4] = struct.pack(">I", value << 20)
    path = tmp_path / Path(name).name
    path.write_bytes(bytes(blob))
    fast, exact = outcome(path, chunk, fast=True), outcome(path, chunk, fast=False)
    if isinstance(fast, str) or isinstance(exact, str):
        assert fast == exact
        return
    assert_same_pings(fast[0], exact[0])
    assert fast[1] == exact[1]


def outcome(path: Path, chunk: int, *, fast: bool) -> tuple[sl.PingBatch, tuple[sl.Problem, ...]] | str:
    before = pv._FAST
    pv._FAST = fast
    try:
        return read_quietly(path, chunk_bytes=chunk)
    except sl.LogFormatError as err:
        return str(err)
    finally:
        pv._FAST = before


@pytest.mark.parametrize("name", FIXTURES)
@pytest.mark.parametrize("which", [0, 7])
@pytest.mark.parametrize("length", [0, 5, 13, 23, 25, 0x0100000C])
def test_a_bad_time_string_length_is_read_alike_by_both_paths(
    tmp_path: Path, name: str, which: int, length: int
) -> None:
    """A record whose time string length is off (its time string intact) is skipped, not misread."""
    ref = REFERENCES[name]
    victim = ref.records[which]
    blob = bytearray((ROOT / name).read_bytes())
    blob[victim.start : victim.start + 4] = struct.pack(">I", length)
    path = tmp_path / Path(name).name
    path.write_bytes(bytes(blob))
    fast, exact = outcome(path, 1 << 20, fast=True), outcome(path, 1 << 20, fast=False)
    assert not isinstance(fast, str)
    assert not isinstance(exact, str)
    assert_same_pings(fast[0], exact[0])
    assert fast[1] == exact[1]
    (bad_record,) = [p for p in fast[1] if p.kind == "corrupt" and "time string" in p.message]
    assert bad_record.offset == victim.start
    assert f"skipped to the next valid record, at offset {victim.end}" in bad_record.message
    lost = {i for i, m in enumerate(ref.pings) if any(victim.data_start <= o < victim.end for o in m.offsets)}
    assert len(fast[0]) == len(ref.pings) - len(lost)


def test_gather_pads_rows_of_different_widths() -> None:
    arr: npt.NDArray[np.uint8] = np.arange(100, dtype=np.uint8)
    first = np.array([0, 10, 20, 40, 60], np.int64)
    n = np.array([3, 3, 5, 5, 2], np.int64)
    out = pv._gather(arr, first, n)
    assert out.shape == (5, 5)
    for i in range(5):
        assert out[i, : n[i]].tolist() == list(range(int(first[i]), int(first[i] + n[i])))
        assert np.isnan(out[i, n[i] :]).all()


def test_batches_stay_under_the_size_limit() -> None:
    n = np.array([10] * 50 + [60_000] + [10] * 50, np.int64)
    blocks = pv._row_blocks(n)
    assert blocks[0][0] == 0 and blocks[-1][1] == len(n)
    assert all(a == b for (_, a), (b, _) in itertools.pairwise(blocks))
    assert all((b - a) * int(n[a:b].max()) <= pv._MAX_BATCH_VALUES for a, b in blocks)

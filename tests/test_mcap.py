"""MCAP reading and writing: fixtures against golden facts, round trips, a slow reference, damage."""

from __future__ import annotations

import importlib.util
import itertools
import json
import shutil
import struct
import tempfile
import threading
import warnings
import zlib
from collections.abc import Generator, Iterator
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

import sonarlab as sl
from sonarlab.angles import apply_mounting
from sonarlab.config import parse_mapping, parse_mounting
from sonarlab.io.mcap import MAGIC, McapLog, sniff, write_mcap
from sonarlab.io.messages import (
    MessageDecoder,
    adapter_for,
    encode_pings,
    make_typestore,
    message_definition,
)
from sonarlab.io.rosmsg import Packed
from sonarlab.types import ProfileBatch
from tests.conftest import ROOT, make_batch, read_pings

FIXTURES = ROOT / "data_fixtures"
GOLDEN: dict[str, dict[str, Any]] = json.loads((FIXTURES / "mcap-golden.json").read_text())
SINGLE = sorted(k for k, v in GOLDEN.items() if "topics" not in v)
ECHO = ROOT / "data_fixtures" / "mcap-ros2-sonarecho.mcap"  # zstd, 4 KiB chunks
BINS = ROOT / "data_fixtures" / "mcap-ros2-custom-bins.mcap"  # uncompressed chunks
TWO = ROOT / "data_fixtures" / "mcap-two-sonars.mcap"
AXIS = sl.Mounting(zero=200.0, direction=1, unit="grad")


# -- helpers ---------------------------------------------------------------------------------


def open_fixture(name: str | Path, *, like: Path | None = None, **kw: Any) -> McapLog:
    """Open a fixture (or a copy of one, ``like`` it) with the mounting and mapping it needs."""
    key = f"data_fixtures/{Path(like or name).name}"
    facts = GOLDEN.get(key, {})
    mounting = facts.get("mounting")
    return McapLog(
        ROOT / key if not Path(name).is_absolute() else name,
        mounting=None if mounting is None else parse_mounting(mounting),
        mapping=parse_mapping(facts.get("mapping")),
        **kw,
    )


def assert_same_pings(got: sl.PingBatch, want: sl.PingBatch) -> None:
    assert len(got) == len(want)
    np.testing.assert_array_equal(got.t_ns, want.t_ns)
    np.testing.assert_array_equal(got.raw_angle, want.raw_angle)
    np.testing.assert_array_equal(got.angle_rad, want.angle_rad)
    np.testing.assert_array_equal(got.n_samples, want.n_samples)
    np.testing.assert_array_equal(got.range_start_m, want.range_start_m)
    np.testing.assert_array_equal(got.range_step_m, want.range_step_m)
    width = max(got.max_samples, want.max_samples)
    pad = np.full((len(got), width), np.nan, np.float32)
    a, b = pad.copy(), pad.copy()
    a[:, : got.max_samples] = got.intensities
    b[:, : want.max_samples] = want.intensities
    np.testing.assert_array_equal(a, b)
    assert got.raw_angle_unit == want.raw_angle_unit
    for name in ("gain", "frequency_hz", "log_time_ns"):
        x, y = getattr(got, name), getattr(want, name)
        assert (x is None) == (y is None), name
        if x is not None:
            np.testing.assert_array_equal(x, y)


def quiet_read(path: Path, **kw: Any) -> sl.PingBatch:
    """Read a log that must raise no DataWarning (pyproject makes them errors)."""
    return read_pings(open_fixture(path, **kw))


def damaged_read(path: Path, **kw: Any) -> tuple[sl.PingBatch, tuple[sl.Problem, ...]]:
    """Read a damaged log, which must warn."""
    log = open_fixture(path, **kw)
    with pytest.warns(sl.DataWarning):
        got = read_pings(log)
    assert log.problems, "a damaged log must report what it skipped"
    return got, log.problems


def top_records(data: bytes) -> Iterator[tuple[int, int, int]]:
    """(opcode, start, end) of the top-level records of a whole MCAP file (an independent walk)."""
    pos = len(MAGIC)
    while pos + 9 <= len(data) - len(MAGIC):
        op, length = struct.unpack_from("<BQ", data, pos)
        yield op, pos, pos + 9 + length
        if op == 0x02:
            return
        pos += 9 + length


def without_summary(data: bytes) -> bytes:
    """The same file with a footer that points to no summary (a valid MCAP without indexes)."""
    footer = len(data) - len(MAGIC) - 29
    assert data[footer] == 0x02
    return data[:footer] + struct.pack("<BQQQI", 0x02, 20, 0, 0, 0) + MAGIC


def chunk_spans(data: bytes) -> list[tuple[int, int]]:
    return [(s, e) for op, s, e in top_records(data) if op == 0x06]


def payload_spans(path: Path) -> list[tuple[int, int]]:
    """File offsets of each message payload, in log order (findable in uncompressed chunks only)."""
    data = path.read_bytes()
    out = []
    with path.open("rb") as f:
        for _schema, _channel, message in make_reader(f).iter_messages():
            at = data.find(message.data)
            assert at > 0
            out.append((at, at + len(message.data)))
    return out


def payload_ends(path: Path) -> list[int]:
    return [end for _, end in payload_spans(path)]


def flip(data: bytes, at: int, mask: int = 0xFF) -> bytes:
    out = bytearray(data)
    out[at] ^= mask
    return bytes(out)


def write(tmp: Path, name: str, data: bytes) -> Path:
    path = tmp / name
    path.write_bytes(data)
    return path


def reference_pings(path: Path, log: McapLog, *, fast: bool) -> sl.PingBatch:
    """The same pings through mcap's own iter_messages and one MessageDecoder call."""
    with path.open("rb") as f:
        reader = make_reader(f)
        items = list(reader.iter_messages(topics=[log.topic_read]))
    schema = items[0][0]
    assert schema is not None
    dialect: Literal["ros1", "ros2"] = "ros1" if schema.encoding == "ros1msg" else "ros2"
    store = make_typestore(dialect, {schema.name: schema.data.decode()})
    adapter = adapter_for(schema.name, store, log.mapping)
    assert adapter is not None
    decoder = MessageDecoder(
        schema.name,
        store,
        encoding="ros1" if dialect == "ros1" else "cdr",
        adapter=adapter,
        mounting=log.mounting,
        speed_of_sound=log.speed_of_sound,
    )
    decoder.fast = fast
    batch, reasons = decoder.decode(
        [m.data for _, _, m in items], np.array([m.log_time for _, _, m in items], np.int64)
    )
    assert not reasons
    assert decoder.fast is fast, "the vectorized decoder must not have fallen back"
    return batch


# -- fixtures against their golden facts -------------------------------------------------------


@pytest.mark.parametrize("name", SINGLE)
def test_fixture_matches_its_golden_facts(name: str) -> None:
    facts = GOLDEN[name]
    log = open_fixture(name)
    got = read_pings(log)
    assert len(got) == facts["n_pings"]
    assert int(got.t_ns[0]) == facts["t_start_ns"]
    assert int(got.t_ns[-1]) == facts["t_end_ns"]
    assert int(got.n_samples.max()) == facts["n_samples"]
    assert float(np.nansum(got.intensities, dtype=np.float64)) == facts["intensity_sum"]
    assert np.degrees(got.angle_rad.min()) == pytest.approx(facts["angle_min_deg"], abs=1e-4)
    assert np.degrees(got.angle_rad.max()) == pytest.approx(facts["angle_max_deg"], abs=1e-4)
    assert bool((np.diff(got.t_ns) >= 0).all())
    assert log.time_source == facts["time_source"]
    assert log.topic_read == facts["topic"]
    if "range_step_m" in facts:
        np.testing.assert_allclose(got.range_step_m, facts["range_step_m"], rtol=1e-6)
    assert got.log_time_ns is not None
    info = log.info()
    assert info.format == "mcap"
    assert info.n_pings == facts["n_pings"]
    assert info.problems == ()
    (topic,) = [t for t in info.topics if t.name == facts["topic"]]
    assert topic.message_count == facts["n_messages"]
    assert topic.adapter is not None
    assert topic.t_start_ns is not None and topic.t_start_ns >= facts["t_start_ns"]


def test_rawsonarimage_fixture_keeps_16_bit_samples_and_its_stored_mounting() -> None:
    facts = GOLDEN["data_fixtures/mcap-ros2-rawsonarimage.mcap"]
    log = open_fixture("mcap-ros2-rawsonarimage.mcap")
    got = read_pings(log)
    assert log.mounting == AXIS  # stored by write_mcap, applied with no mounting given
    assert float(np.nanmax(got.intensities)) == facts["max_intensity"] > 255
    assert log.info().metadata["generator"] == "data_fixtures/gen_mcap.py"


def test_two_sonar_topics_need_a_topic() -> None:
    with pytest.raises(sl.ConfigError, match=r"2 sonar topics.*/sonar/port.*/sonar/starboard.*--topic"):
        sl.open_log(TWO)
    for topic, facts in GOLDEN["data_fixtures/mcap-two-sonars.mcap"]["topics"].items():
        log = sl.open_log(TWO, topic=topic)
        got = read_pings(log)
        assert len(got) == facts["n_pings"]
        assert int(got.t_ns[0]) == facts["t_start_ns"]
        assert int(got.t_ns[-1]) == facts["t_end_ns"]
        assert float(np.nansum(got.intensities)) == facts["intensity_sum"]
        topics = {t.name: t for t in log.info().topics}
        assert set(topics) == {"/sonar/port", "/sonar/starboard"}
        assert topics[topic].t_start_ns == facts["t_start_ns"]  # from the message indexes
        assert topics[topic].t_end_ns == facts["t_end_ns"]
        assert topics[topic].message_count == facts["n_messages"]


def test_a_topic_not_in_the_log_lists_the_topics() -> None:
    with pytest.raises(sl.ConfigError, match=r"'/nope' is not in the log.*/sonar/port"):
        sl.open_log(TWO, topic="/nope")


def test_committed_fixtures_are_not_stale(tmp_path: Path) -> None:
    spec = importlib.util.spec_from_file_location("gen_mcap", FIXTURES / "gen_mcap.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    golden = module.generate(tmp_path)
    assert golden == GOLDEN, "mcap-golden.json is stale: run python data_fixtures/gen_mcap.py"
    # Decoded pings, not bytes, are compared: the writers embed their library versions and may
    # lay records out differently after an upgrade of mcap, and neither changes a ping.
    for name, facts in GOLDEN.items():
        topics = list(facts["topics"]) if "topics" in facts else [None]
        for topic in topics:
            fresh = read_pings(open_fixture(tmp_path / name, topic=topic))
            committed = read_pings(open_fixture(name, topic=topic))
            assert_same_pings(fresh, committed)


# -- the fast path against a slow reference ----------------------------------------------------


@pytest.mark.parametrize("name", SINGLE)
@pytest.mark.parametrize("fast", [True, False])
def test_chunk_reader_matches_mcap_iter_messages(name: str, fast: bool) -> None:
    log = open_fixture(name)
    got = read_pings(open_fixture(name, batch_messages=7))
    want = reference_pings(ROOT / name, log, fast=fast)
    assert_same_pings(got, want)
    assert_same_pings(read_pings(log), want)


# -- writing and reading back ------------------------------------------------------------------


@pytest.mark.parametrize("dialect", ["ros2", "ros1"])
@pytest.mark.parametrize("message", ["raw_sonar_image", "sonar_echo"])
@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_round_trip(tmp_path: Path, dialect: str, message: str, compression: str) -> None:
    want = make_batch(60, 12)
    path = tmp_path / "out.mcap"
    n = write_mcap(
        path,
        [want.take(slice(0, 25)), want.take(slice(25, None))],
        dialect=dialect,  # type: ignore[arg-type]
        message=message,  # type: ignore[arg-type]
        compression=compression,  # type: ignore[arg-type]
        mounting=AXIS,
        chunk_size=2000,
    )
    assert n == 60
    log = sl.open_log(path)
    assert isinstance(log, McapLog)
    got = read_pings(log)
    assert log.mounting == AXIS
    np.testing.assert_array_equal(got.t_ns, want.t_ns)
    np.testing.assert_array_equal(got.n_samples, want.n_samples)
    np.testing.assert_array_equal(got.intensities[:, : want.max_samples], want.intensities)
    expected = apply_mounting(want.raw_angle, "grad", AXIS)
    np.testing.assert_allclose(got.angle_rad, expected, atol=1e-6)
    assert log.time_source == "header"
    if message == "sonar_echo":
        assert got.raw_angle_unit == ("grad" if dialect == "ros1" else "rad")
        assert got.gain is not None
        np.testing.assert_array_equal(got.gain, want.gain)
    else:
        assert got.raw_angle_unit == "rad"
        np.testing.assert_allclose(got.range_step_m, want.range_step_m, rtol=1e-6)
        np.testing.assert_allclose(got.range_start_m, want.range_start_m, atol=1e-6)
        assert got.frequency_hz is not None
        np.testing.assert_array_equal(got.frequency_hz, want.frequency_hz)
    assert_same_pings(got, reference_pings(path, log, fast=False))


@settings(max_examples=25, deadline=None)
@given(
    n=st.integers(1, 30),
    width=st.integers(1, 40),
    kind=st.sampled_from(["u8", "u16", "i16", "f32"]),
    seed=st.integers(0, 2**16),
    dialect=st.sampled_from(["ros1", "ros2"]),
)
def test_raw_sonar_image_keeps_every_sample_exactly(
    n: int, width: int, kind: str, seed: int, dialect: str
) -> None:
    rng = np.random.default_rng(seed)
    want = make_batch(n, width, seed=seed)
    values = {
        "u8": rng.integers(0, 256, (n, width)),
        "u16": rng.integers(0, 65536, (n, width)),
        "i16": rng.integers(-32768, 32768, (n, width)),
        "f32": rng.normal(0, 1e3, (n, width)),
    }[kind].astype(np.float32)
    values[np.isnan(want.intensities)] = np.nan
    want = sl.PingBatch(
        t_ns=want.t_ns,
        raw_angle=want.raw_angle,
        angle_rad=want.angle_rad,
        range_start_m=want.range_start_m,
        range_step_m=want.range_step_m,
        n_samples=want.n_samples,
        intensities=values,
        raw_angle_unit="grad",
    )
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "x.mcap"
        write_mcap(path, [want], dialect=dialect)  # type: ignore[arg-type]
        got = read_pings(sl.open_log(path))
    np.testing.assert_array_equal(got.n_samples, want.n_samples)
    np.testing.assert_array_equal(got.intensities[:, :width], want.intensities)


def test_writer_stores_what_the_reader_needs(tmp_path: Path) -> None:
    want = make_batch(20, 8)
    path = tmp_path / "meta.mcap"
    write_mcap(
        path,
        [want],
        speed_of_sound=1480.0,
        mounting=sl.Mounting(zero=200.0, direction=-1),  # unit None: the source's (grad)
        metadata={"source_sha256": "ab" * 32},
    )
    log = sl.open_log(path)
    assert log.speed_of_sound == 1480.0  # the default was kept, so the stored value is used
    assert log.mounting == sl.Mounting(zero=200.0, direction=-1, unit="grad")
    meta = log.info().metadata
    assert meta["source_sha256"] == "ab" * 32
    assert meta["raw_angle_unit"] == "grad"
    assert meta["sonarlab_version"] == sl.__version__
    assert meta["mounting"] == "zero=200,direction=-1,unit=grad"
    np.testing.assert_allclose(
        read_pings(log).angle_rad, apply_mounting(want.raw_angle, "grad", log.mounting), atol=1e-6
    )
    given = sl.open_log(path, mounting="zero=0,direction=1,unit=deg", speed_of_sound=1490.0)
    assert given.mounting == sl.Mounting(zero=0.0, direction=1, unit="deg")
    assert given.speed_of_sound == 1490.0


@pytest.mark.parametrize("dialect", ["ros2", "ros1"])
def test_written_files_open_in_the_ros_tools(tmp_path: Path, dialect: str) -> None:
    from mcap_ros1.decoder import DecoderFactory as Ros1Decoder
    from mcap_ros2.decoder import DecoderFactory as Ros2Decoder

    want = make_batch(5, 6)
    path = tmp_path / "tool.mcap"
    write_mcap(path, [want], dialect=dialect, message="sonar_echo")  # type: ignore[arg-type]
    factory = Ros1Decoder() if dialect == "ros1" else Ros2Decoder()
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[factory])
        assert reader.get_header().profile == dialect
        decoded = list(reader.iter_decoded_messages())
    schema, channel = decoded[0].schema, decoded[0].channel
    assert schema is not None
    assert schema.encoding == ("ros1msg" if dialect == "ros1" else "ros2msg")
    assert schema.name == (
        "ping360_sonar/SonarEcho" if dialect == "ros1" else "ping360_sonar_msgs/msg/SonarEcho"
    )
    assert channel.message_encoding == ("ros1" if dialect == "ros1" else "cdr")
    assert len(decoded) == 5
    first = decoded[0].decoded_message
    assert list(bytes(first.intensities)) == want.intensities[0, : want.n_samples[0]].astype(int).tolist()


def test_writer_keeps_log_times_beside_header_stamps(tmp_path: Path) -> None:
    base = make_batch(10, 4)
    want = sl.PingBatch(
        t_ns=base.t_ns,
        raw_angle=base.raw_angle,
        angle_rad=base.angle_rad,
        range_start_m=base.range_start_m,
        range_step_m=base.range_step_m,
        n_samples=base.n_samples,
        intensities=base.intensities,
        raw_angle_unit="grad",
        log_time_ns=base.t_ns + 7_000,
    )
    path = tmp_path / "times.mcap"
    write_mcap(path, [want])
    got = read_pings(sl.open_log(path))
    np.testing.assert_array_equal(got.t_ns, want.t_ns)
    assert got.log_time_ns is not None
    np.testing.assert_array_equal(got.log_time_ns, base.t_ns + 7_000)


def test_writer_refuses_bad_options(tmp_path: Path) -> None:
    batch = make_batch(3, 4)
    with pytest.raises(ValueError, match="message must be"):
        write_mcap(tmp_path / "a.mcap", [batch], message="echo")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="dialect must be"):
        write_mcap(tmp_path / "a.mcap", [batch], dialect="ros3")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="compression must be"):
        write_mcap(tmp_path / "a.mcap", [batch], compression="gzip")  # type: ignore[arg-type]
    loud = make_batch(3, 4)
    loud.intensities[0, 0] = 300.0
    with pytest.raises(ValueError, match="8-bit"):
        write_mcap(tmp_path / "b.mcap", [loud], message="sonar_echo")


def test_a_log_with_no_pings(tmp_path: Path) -> None:
    path = tmp_path / "empty.mcap"
    assert write_mcap(path, []) == 0
    log = sl.open_log(path)
    assert len(read_pings(log)) == 0
    assert log.info().n_pings == 0


def test_sniffs_the_content_not_the_name(tmp_path: Path) -> None:
    renamed = tmp_path / "dive.dat"
    shutil.copy(ECHO, renamed)
    log = sl.open_log(renamed)
    assert isinstance(log, McapLog)
    assert len(read_pings(log)) == GOLDEN["data_fixtures/mcap-ros2-sonarecho.mcap"]["n_pings"]
    assert sniff(MAGIC + b"\x01")
    assert sniff(MAGIC[:6])  # a cut file is still recognised, to say it was cut
    assert not sniff(b"\x89PNG\r\n\x1a\n")
    assert not sniff(b"#ROSBAG V2.0\n")


def test_batches_do_not_change_the_pings() -> None:
    full = quiet_read(ECHO)
    for size in (1, 5, 64, 100_000):
        assert_same_pings(quiet_read(ECHO, batch_messages=size), full)
    parts = list(open_fixture(ECHO, batch_messages=16).pings())
    assert max(len(b) for b in parts) <= 16 + 15


def test_time_interval(tmp_path: Path) -> None:
    full = quiet_read(ECHO)
    lo, hi = int(full.t_ns[17]), int(full.t_ns[63])
    got = read_pings(open_fixture(ECHO), lo, hi)
    assert_same_pings(got, full.take(slice(17, 63)))


# -- order ---------------------------------------------------------------------------------------


def test_overlapping_chunks_come_out_in_log_time_order(tmp_path: Path) -> None:
    store = make_typestore("ros2")
    want = make_batch(300, 5, unit="rad")
    name, payloads = encode_pings(want, store, dialect="ros2", message="sonar_echo")
    rng = np.random.default_rng(3)
    # Arrival order differs from log-time order by up to 40 pings: chunks overlap in time.
    order = np.argsort(np.arange(300) + rng.uniform(0, 40, 300), kind="stable")
    path = tmp_path / "overlap.mcap"
    with path.open("wb") as f:
        writer: Any = Writer(f, chunk_size=600, compression=CompressionType.ZSTD)
        writer.start("ros2", "test")
        sid = writer.register_schema(name, "ros2msg", message_definition(name, "ros2").encode())
        cid = writer.register_channel("/sonar", "cdr", sid)
        for i in order.tolist():
            t = int(want.t_ns[i])
            writer.add_message(cid, log_time=t, data=payloads[i], publish_time=t)
        writer.finish()
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
        assert summary is not None
        spans = sorted((c.message_start_time, c.message_end_time) for c in summary.chunk_indexes)
    assert any(b[0] < a[1] for a, b in itertools.pairwise(spans)), "the chunks must overlap"
    for data in (path.read_bytes(), without_summary(path.read_bytes())):
        got = read_pings(sl.open_log(write(tmp_path, "x.mcap", data)))
        np.testing.assert_array_equal(got.t_ns, want.t_ns)
        np.testing.assert_array_equal(got.intensities, want.intensities)


# -- damage ----------------------------------------------------------------------------------------


def test_a_file_without_summary_is_walked(tmp_path: Path) -> None:
    full = quiet_read(ECHO)
    path = write(tmp_path, "nosummary.mcap", without_summary(ECHO.read_bytes()))
    log = open_fixture(path)
    assert_same_pings(read_pings(log), full)  # no warning: a valid file without indexes
    (topic,) = log.info().topics
    assert topic.message_count == len(full)
    assert topic.t_start_ns == int(full.log_time_ns[0])  # type: ignore[index]


def test_a_cut_summary_loses_no_ping(tmp_path: Path) -> None:
    data = ECHO.read_bytes()
    data_end = next(s for op, s, _ in top_records(data) if op == 0x0F)
    full = quiet_read(ECHO)
    for cut in (data_end + 13, len(data) - 5):
        got, problems = damaged_read(write(tmp_path, f"cut{cut}.mcap", data[:cut]))
        assert_same_pings(got, full)
        assert [p.kind for p in problems] == ["truncated"]
        assert problems[0].offset is not None


def test_a_damaged_summary_is_reported_and_walked_around(tmp_path: Path) -> None:
    data = bytearray(ECHO.read_bytes())
    footer = len(data) - len(MAGIC) - 29
    summary_start = struct.unpack_from("<Q", data, footer + 9)[0]
    data[summary_start] = 0x55  # an unknown opcode...
    data[summary_start + 1 : summary_start + 9] = struct.pack("<Q", 2**40)  # ... of absurd length
    got, problems = damaged_read(write(tmp_path, "badsummary.mcap", bytes(data)))
    assert_same_pings(got, quiet_read(ECHO))
    assert [p.kind for p in problems] == ["corrupt"]
    assert "summary" in problems[0].message


def expected_after_cut(path: Path, cut: int) -> int:
    """Pings whose whole payload lies before ``cut`` (uncompressed chunks: all of them are read)."""
    return sum(end <= cut for end in payload_ends(path))


def check_cut(tmp: Path, source: Path, cut: int, full: sl.PingBatch) -> int | None:
    """Read ``source`` cut at ``cut``; check the outcome; return the pings read (None: refused)."""
    path = write(tmp, f"cut-{cut}.mcap", source.read_bytes()[:cut])
    refused: sl.LogFormatError | None = None
    try:
        log = open_fixture(path, like=source)
    except sl.LogFormatError as err:
        refused = err
    if refused is not None:
        assert "before its first complete message" in str(refused)
        assert f"{path}@" in str(refused)
        assert "copy the file again" in str(refused)
        return None
    with pytest.warns(sl.DataWarning, match="cut"):
        got = read_pings(log)
    kinds = [p.kind for p in log.problems]
    assert "truncated" in kinds
    (truncated,) = [p for p in log.problems if p.kind == "truncated"]
    assert truncated.offset is not None and 0 < truncated.offset <= cut
    assert len(got) < len(full) or cut > chunk_spans(source.read_bytes())[-1][1]
    assert_same_pings(got, full.take(slice(0, len(got))))
    return len(got)


def test_truncation_sweep_over_a_zstd_file(tmp_path: Path) -> None:
    data = ECHO.read_bytes()
    full = quiet_read(ECHO)
    spans = chunk_spans(data)
    assert len(spans) >= 4
    with ECHO.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    ends = sorted((c.chunk_start_offset + c.chunk_length, c.message_end_time) for c in summary.chunk_indexes)
    log_times = full.log_time_ns
    assert log_times is not None
    previous = 0
    for cut in [*range(len(MAGIC), len(data), 53), len(data) - 1]:
        n = check_cut(tmp_path, ECHO, cut, full)
        whole = [t for end, t in ends if end <= cut]
        at_least = int((log_times <= whole[-1]).sum()) if whole else 0
        if n is None:
            assert cut < spans[0][1], "only a cut inside the first chunk leaves nothing to read"
            continue
        assert n >= at_least, "every message of a whole chunk before the cut is read"
        assert n >= previous, "a longer prefix never yields fewer pings"
        previous = n
    assert previous == len(full)


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_a_cut_compressed_chunk_gives_back_its_first_messages(tmp_path: Path, compression: str) -> None:
    # Streaming decoders give back whole blocks (zstd: up to 128 KiB, lz4 frames: 64 KiB), so
    # the chunks here are large enough to hold several.
    want = make_batch(3000, 400)
    source = tmp_path / f"{compression}.mcap"
    write_mcap(source, [want], compression=compression, chunk_size=400_000)  # type: ignore[arg-type]
    full = read_pings(sl.open_log(source))
    start, end = chunk_spans(source.read_bytes())[1]
    before = check_cut(tmp_path, source, start, full)
    inside = check_cut(tmp_path, source, start + (end - start) * 3 // 4, full)
    assert before is not None and inside is not None
    assert inside > before


@settings(max_examples=40, deadline=None)
@given(fraction=st.floats(0.0, 1.0))
def test_truncation_anywhere_in_an_uncompressed_file(fraction: float) -> None:
    size = BINS.stat().st_size
    cut = len(MAGIC) + round(fraction * (size - 1 - len(MAGIC)))
    full = quiet_read(BINS)
    with tempfile.TemporaryDirectory() as tmp:
        n = check_cut(Path(tmp), BINS, cut, full)
    expected = expected_after_cut(BINS, cut)
    assert (n if n is not None else 0) == expected
    assert (n is None) == (expected == 0)


def test_a_cut_inside_the_magic_or_header(tmp_path: Path) -> None:
    data = ECHO.read_bytes()
    for cut in (6, 8, 12, 30):
        path = write(tmp_path, f"tiny{cut}.mcap", data[:cut])
        with pytest.raises(sl.LogFormatError, match=r"@\d+: .*before its first complete message"):
            sl.open_log(path)
    with pytest.raises(sl.UnsupportedFormatError):
        sl.open_log(write(tmp_path, "three.mcap", data[:3]))


def test_a_corrupt_chunk_is_skipped_and_the_rest_read(tmp_path: Path) -> None:
    data = ECHO.read_bytes()
    full = quiet_read(ECHO)
    with ECHO.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    index = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)[2]
    log_times = full.log_time_ns
    assert log_times is not None
    lost = (log_times >= index.message_start_time) & (log_times <= index.message_end_time)
    assert 0 < lost.sum() < len(full)
    middle = index.chunk_start_offset + index.chunk_length // 2
    for variant, blob in (("indexed", flip(data, middle)), ("walked", without_summary(flip(data, middle)))):
        got, problems = damaged_read(write(tmp_path, f"{variant}.mcap", blob))
        assert_same_pings(got, full.take(~lost))
        assert [p.kind for p in problems] == ["corrupt"], variant
        assert problems[0].offset == index.chunk_start_offset
        assert f"chunk at byte {index.chunk_start_offset}" in problems[0].message


def uncompressed_echo(tmp: Path, *, crc: bool) -> Path:
    """A ROS2 SonarEcho log in uncompressed chunks, with or without chunk CRCs."""
    want = make_batch(40, 10)
    want.intensities[:, :] = np.nan_to_num(want.intensities, nan=0.0)
    want = sl.PingBatch(
        t_ns=want.t_ns,
        raw_angle=want.raw_angle,
        angle_rad=want.angle_rad,
        range_start_m=want.range_start_m,
        range_step_m=want.range_step_m,
        n_samples=np.full(40, 10),
        intensities=want.intensities,
        raw_angle_unit="grad",
    )
    path = tmp / ("crc.mcap" if crc else "nocrc.mcap")
    write_mcap(path, [want], message="sonar_echo", compression="none", chunk_size=500)
    if crc:
        return path
    data = bytearray(path.read_bytes())
    for start, _end in chunk_spans(bytes(data)):
        data[start + 33 : start + 37] = bytes(4)  # uncompressed_crc = 0: "not computed"
    path.write_bytes(bytes(data))
    return path


def test_a_flipped_sample_in_a_crc_checked_chunk_drops_that_chunk(tmp_path: Path) -> None:
    path = uncompressed_echo(tmp_path, crc=True)
    full = quiet_read(path)
    ends = payload_ends(path)
    got, problems = damaged_read(write(tmp_path, "flip.mcap", flip(path.read_bytes(), ends[20] - 3)))
    assert 0 < len(full) - len(got) < len(full) // 2
    assert [p.kind for p in problems] == ["corrupt"]
    assert "CRC" in problems[0].message
    assert int(full.t_ns[20]) not in set(got.t_ns.tolist())


def test_a_damaged_ping_in_an_uncompressed_chunk_costs_only_that_ping(tmp_path: Path) -> None:
    path = uncompressed_echo(tmp_path, crc=False)
    full = quiet_read(path)
    ends = payload_ends(path)
    data = path.read_bytes()
    # The sample count of ping 20 sits just before its 10 samples: make it huge.
    count_at = ends[20] - 10 - 4
    assert struct.unpack_from("<I", data, count_at)[0] == 10
    got, problems = damaged_read(write(tmp_path, "count.mcap", flip(data, count_at + 3)))
    keep = np.arange(len(full)) != 20
    assert_same_pings(got, full.take(keep))
    assert [p.kind for p in problems] == ["corrupt"]
    payload_start = payload_spans(path)[20][0]
    assert problems[0].offset == payload_start - 31  # the message record: 9 + 22 header bytes
    assert "was skipped" in problems[0].message
    # A flipped sample value cannot be detected without a CRC: every ping is still there.
    sample = read_pings(open_fixture(write(tmp_path, "sample.mcap", flip(data, ends[20] - 2, 0x01))))
    assert len(sample) == len(full)
    differs = np.flatnonzero((sample.intensities != full.intensities).any(axis=1))
    assert differs.tolist() == [20]


def test_a_zero_length_record_is_harmless(tmp_path: Path) -> None:
    full = quiet_read(ECHO)
    data = without_summary(ECHO.read_bytes())
    first_chunk_end = chunk_spans(data)[0][1]
    unknown = struct.pack("<BQ", 0x80, 0)  # an opcode from the future, with no body
    blob = data[:first_chunk_end] + unknown + data[first_chunk_end:]
    assert_same_pings(quiet_read(write(tmp_path, "zero.mcap", blob)), full)


def test_a_zero_length_message_record_inside_a_chunk_is_skipped(tmp_path: Path) -> None:
    path = uncompressed_echo(tmp_path, crc=False)
    full = quiet_read(path)
    data = without_summary(path.read_bytes())
    start, end = chunk_spans(data)[1]
    clen = struct.unpack_from("<I", data, start + 37)[0]
    records_at = start + 41 + clen + 8
    records = data[records_at:end] + struct.pack("<BQ", 0x05, 0)
    head = bytearray(data[start:records_at])
    head[1:9] = struct.pack("<Q", len(head) - 9 + len(records))
    head[25:33] = struct.pack("<Q", len(records))
    head[41 + clen : 49 + clen] = struct.pack("<Q", len(records))
    blob = data[:start] + bytes(head) + records + data[end:]
    got, problems = damaged_read(write(tmp_path, "zeromsg.mcap", blob))
    assert_same_pings(got, full)
    assert [p.kind for p in problems] == ["corrupt"]
    assert "shorter than its header" in problems[0].message


def test_a_huge_chunk_length_field_neither_exhausts_memory_nor_loses_the_rest(tmp_path: Path) -> None:
    full = quiet_read(ECHO)
    data = bytearray(without_summary(ECHO.read_bytes()))
    start, _end = chunk_spans(bytes(data))[1]
    data[start + 1 : start + 9] = struct.pack("<Q", 2**63 - 1)
    got, problems = damaged_read(write(tmp_path, "huge.mcap", bytes(data)))
    assert_same_pings(got, full)
    assert [p.kind for p in problems] == ["corrupt"]
    assert problems[0].offset == start


def test_a_huge_message_length_inside_a_chunk_drops_the_rest_of_that_chunk(tmp_path: Path) -> None:
    path = uncompressed_echo(tmp_path, crc=False)
    full = quiet_read(path)
    spans = payload_spans(path)
    data = bytearray(path.read_bytes())
    record = spans[20][0] - 31  # the message record of ping 20
    assert data[record] == 0x05
    data[record + 1 : record + 9] = struct.pack("<Q", 2**62)
    got, problems = damaged_read(write(tmp_path, "hugemsg.mcap", bytes(data)))
    chunk = next((s, e) for s, e in chunk_spans(bytes(data)) if s < record < e)
    lost = np.array([record < start < chunk[1] for start, _ in spans])
    assert lost.sum() >= 1
    assert_same_pings(got, full.take(~lost))
    assert [p.kind for p in problems] == ["corrupt"]
    assert problems[0].offset == record
    assert len(got) > 20  # later chunks were read


def test_a_huge_uncompressed_size_is_refused_without_allocating(tmp_path: Path) -> None:
    full = quiet_read(ECHO)
    data = bytearray(ECHO.read_bytes())
    start, _end = chunk_spans(bytes(data))[1]
    data[start + 25 : start + 33] = struct.pack("<Q", 2**50)
    got, problems = damaged_read(write(tmp_path, "usize.mcap", bytes(data)))
    assert 0 < len(got) < len(full)
    assert [p.kind for p in problems] == ["corrupt"]
    assert problems[0].offset == start


# -- types the reader cannot read --------------------------------------------------------------


def test_an_unknown_type_needs_a_mapping() -> None:
    with pytest.raises(sl.UnsupportedMessageError) as err:
        sl.open_log(BINS)
    text = str(err.value)
    assert "/lab_sonar/echo" in text
    assert "lab_sonar/msg/Echo" in text
    assert "--map type=lab_sonar/msg/Echo" in text
    assert str(BINS) in text


def test_a_mapping_to_a_missing_field_says_so() -> None:
    log = sl.open_log(
        BINS, mapping={"type": "lab_sonar/msg/Echo", "angle": "heading", "intensities": "bins[].intensity"}
    )
    with pytest.raises(sl.UnsupportedMessageError, match=r"mcap-ros2-custom-bins.mcap: .*no field 'heading'"):
        read_pings(log)


def test_channels_sonarlab_cannot_decode_are_listed(tmp_path: Path) -> None:
    path = tmp_path / "json.mcap"
    with path.open("wb") as f:
        writer: Any = Writer(f)
        writer.start("", "test")
        sid = writer.register_schema("Log", "jsonschema", b"{}")
        cid = writer.register_channel("/log", "json", sid)
        writer.add_message(cid, log_time=1, data=b"{}", publish_time=1)
        writer.finish()
    with pytest.raises(sl.UnsupportedMessageError, match=r"/log \(Log, json\)"):
        sl.open_log(path)


def test_other_channels_are_left_alone(tmp_path: Path) -> None:
    want = make_batch(30, 6, unit="rad")
    store = make_typestore("ros2")
    name, payloads = encode_pings(want, store, dialect="ros2", message="sonar_echo")
    path = tmp_path / "mixed.mcap"
    with path.open("wb") as f:
        writer: Any = Writer(f, chunk_size=400)
        writer.start("ros2", "test")
        sid = writer.register_schema(name, "ros2msg", message_definition(name, "ros2").encode())
        jid = writer.register_schema("Note", "jsonschema", b"{}")
        sonar = writer.register_channel("/sonar", "cdr", sid)
        notes = writer.register_channel("/notes", "json", jid)
        for i, t in enumerate(want.t_ns.tolist()):
            writer.add_message(notes, log_time=t, data=b'{"i": %d}' % i, publish_time=t)
            writer.add_message(sonar, log_time=t, data=payloads[i], publish_time=t)
        writer.finish()
    for data in (path.read_bytes(), without_summary(path.read_bytes())):
        log = sl.open_log(write(tmp_path, "m.mcap", data))
        got = read_pings(log)
        np.testing.assert_array_equal(got.t_ns, want.t_ns)
        np.testing.assert_array_equal(got.intensities, want.intensities)
        topics = {t.name: t for t in log.info().topics}
        assert topics["/notes"].adapter is None
        assert topics["/notes"].message_count == 30


def test_no_warning_on_good_fixtures() -> None:
    for name in SINGLE:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            read_pings(open_fixture(name))


def test_crc_helper_matches_the_format(tmp_path: Path) -> None:
    # Guards the byte positions used above: the chunk CRC is zlib's CRC-32 of the records.
    data = uncompressed_echo(tmp_path, crc=True).read_bytes()
    start, end = chunk_spans(data)[0]
    clen = struct.unpack_from("<I", data, start + 37)[0]
    records = data[start + 41 + clen + 8 : end]
    assert struct.unpack_from("<I", data, start + 33)[0] == zlib.crc32(records)


def test_a_ros2idl_schema_is_read(tmp_path: Path) -> None:
    from rosbags.typesys import get_types_from_idl

    idl = (
        "// generated from rosidl_adapter/resource/msg.idl.em\n"
        '#include "std_msgs/msg/Header.idl"\n\n'
        "module lab_sonar {\n  module msg {\n    struct Ping {\n"
        "      std_msgs::msg::Header header;\n      float angle;\n      sequence<uint8> intensities;\n"
        "    };\n  };\n};\n"
    )
    dep = "\n".join(["=" * 80, "IDL: std_msgs/msg/Header", "module std_msgs { module msg { struct Header {"])
    dep += " builtin_interfaces::msg::Time stamp; string frame_id; }; }; };\n"
    store = make_typestore("ros2")
    store.register(get_types_from_idl(idl.replace('#include "std_msgs/msg/Header.idl"', "")))
    ping_t, header_t = store.types["lab_sonar/msg/Ping"], store.types["std_msgs/msg/Header"]
    time_t = store.types["builtin_interfaces/msg/Time"]
    want = make_batch(12, 6, unit="deg")
    path = tmp_path / "idl.mcap"
    with path.open("wb") as f:
        writer: Any = Writer(f)
        writer.start("ros2", "test")
        sid = writer.register_schema("lab_sonar/msg/Ping", "ros2idl", (idl + dep).encode())
        cid = writer.register_channel("/ping", "cdr", sid)
        for i, t in enumerate(want.t_ns.tolist()):
            n = int(want.n_samples[i])
            msg = ping_t(
                header=header_t(stamp=time_t(sec=t // 10**9, nanosec=t % 10**9), frame_id="s"),
                angle=np.float32(want.raw_angle[i]),
                intensities=want.intensities[i, :n].astype(np.uint8),
            )
            writer.add_message(
                cid, log_time=t, data=bytes(store.serialize_cdr(msg, "lab_sonar/msg/Ping")), publish_time=t
            )
        writer.finish()
    mapping = {
        "type": "lab_sonar/msg/Ping",
        "angle": "angle",
        "angle_unit": "deg",
        "intensities": "intensities",
    }
    got = read_pings(sl.open_log(path, mapping=mapping))
    np.testing.assert_array_equal(got.t_ns, want.t_ns)
    np.testing.assert_array_equal(got.intensities[:, :6], want.intensities)
    np.testing.assert_array_equal(got.raw_angle, want.raw_angle.astype(np.float32))


def test_ros1_and_ros2_channels_in_one_file(tmp_path: Path) -> None:
    want = make_batch(20, 5, unit="rad")
    path = tmp_path / "both.mcap"
    with path.open("wb") as f:
        writer: Any = Writer(f, chunk_size=300)
        writer.start("", "test")
        for k, dialect in enumerate(("ros1", "ros2")):
            store = make_typestore(dialect)  # type: ignore[arg-type]
            name, payloads = encode_pings(want, store, dialect=dialect, message="sonar_echo")  # type: ignore[arg-type]
            logged = name.replace("/msg/", "/") if dialect == "ros1" else name
            text = message_definition(name, dialect).encode()  # type: ignore[arg-type]
            sid = writer.register_schema(logged, f"{dialect}msg", text)
            cid = writer.register_channel(f"/{dialect}", "ros1" if dialect == "ros1" else "cdr", sid)
            for t, data in zip(want.t_ns.tolist(), payloads, strict=True):
                writer.add_message(cid, log_time=t + k, data=data, publish_time=t)
        writer.finish()
    with pytest.raises(sl.ConfigError, match=r"2 sonar topics: /ros1 .*/ros2 "):
        sl.open_log(path)
    ros1, ros2 = read_pings(sl.open_log(path, topic="/ros1")), read_pings(sl.open_log(path, topic="/ros2"))
    assert ros1.raw_angle_unit == "grad" and ros2.raw_angle_unit == "rad"
    for got in (ros1, ros2):
        np.testing.assert_array_equal(got.t_ns, want.t_ns)
        np.testing.assert_array_equal(got.intensities, want.intensities)
        np.testing.assert_allclose(
            got.angle_rad, apply_mounting(want.raw_angle, "rad", sl.Mounting()), atol=1e-6
        )


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**16),
    gaps=st.lists(st.integers(0, 9), min_size=1, max_size=8),
    cut=st.integers(0, 3),
    dialect=st.sampled_from(["ros1", "ros2"]),
)
def test_packed_messages_decode_like_a_list(seed: int, gaps: list[int], cut: int, dialect: str) -> None:
    # The chunk reader hands the decoder its messages in place (rosmsg.Packed); the decoder must
    # give what it gives for the same messages as separate byte strings, damaged ones included.
    batch = make_batch(12, 9, seed=seed, unit="rad")
    store = make_typestore(dialect)  # type: ignore[arg-type]
    name, payloads = encode_pings(batch, store, dialect=dialect, message="sonar_echo")  # type: ignore[arg-type]
    payloads[cut] = payloads[cut][: len(payloads[cut]) // 2]  # one message cut short
    block, starts, ends = bytearray(), [], []
    for i, payload in enumerate(payloads):
        block += bytes(gaps[i % len(gaps)])
        starts.append(len(block))
        block += payload
        ends.append(len(block))
    packed = Packed(np.frombuffer(bytes(block), np.uint8), starts, ends)
    assert [bytes(m) for m in packed] == payloads
    adapter = adapter_for(name, store)
    assert adapter is not None
    results = []
    for raw in (packed, payloads):
        decoder = MessageDecoder(
            name,
            store,
            encoding="ros1" if dialect == "ros1" else "cdr",
            adapter=adapter,
            mounting=sl.Mounting(),
            speed_of_sound=1500.0,
        )
        results.append(decoder.decode(raw, batch.t_ns))
    (a, bad_a), (b, bad_b) = results
    assert bad_a == bad_b and cut in bad_a
    assert_same_pings(a, b)
    assert len(a) == len(batch) - 1


def test_messages_outside_chunks(tmp_path: Path) -> None:
    want = make_batch(40, 7, unit="rad")
    store = make_typestore("ros2")
    name, payloads = encode_pings(want, store, dialect="ros2", message="sonar_echo")
    path = tmp_path / "unchunked.mcap"
    with path.open("wb") as f:
        writer: Any = Writer(f, use_chunking=False)
        writer.start("ros2", "test")
        sid = writer.register_schema(name, "ros2msg", message_definition(name, "ros2").encode())
        cid = writer.register_channel("/sonar", "cdr", sid)
        for t, data in zip(want.t_ns.tolist(), payloads, strict=True):
            writer.add_message(cid, log_time=t, data=data, publish_time=t)
        writer.finish()
    assert not chunk_spans(path.read_bytes())
    got = read_pings(sl.open_log(path))
    np.testing.assert_array_equal(got.t_ns, want.t_ns)
    np.testing.assert_array_equal(got.intensities, want.intensities)
    ends = payload_ends(path)
    cut = (ends[24] + ends[25]) // 2
    short = write(tmp_path, "cut.mcap", path.read_bytes()[:cut])
    log = sl.open_log(short)
    with pytest.warns(sl.DataWarning, match="cut"):
        part = read_pings(log)
    assert len(part) == 25
    np.testing.assert_array_equal(part.intensities, want.intensities[:25])
    (problem,) = log.problems
    assert problem.kind == "truncated"
    assert problem.offset == ends[24]


def test_reading_ahead_in_a_thread_changes_nothing(tmp_path: Path) -> None:
    data = ECHO.read_bytes()
    start, end = chunk_spans(data)[2]
    damaged = flip(data[: len(data) * 3 // 4], (start + end) // 2)  # a corrupt chunk, then a cut
    path = write(tmp_path, "damaged.mcap", damaged)
    outcomes = []
    for prefetch in (False, True):
        log = open_fixture(path, like=ECHO, prefetch=prefetch)
        with pytest.warns(sl.DataWarning):
            got = read_pings(log)
        outcomes.append((got, log.problems))
    (a, problems_a), (b, problems_b) = outcomes
    assert_same_pings(a, b)
    assert problems_a == problems_b
    assert sorted(p.kind for p in problems_a) == ["corrupt", "truncated"]
    # Stopping early leaves no thread behind.
    pings = open_fixture(ECHO, batch_messages=4).pings()
    assert isinstance(pings, Generator)
    next(pings)
    pings.close()
    assert not [t for t in threading.enumerate() if t.name.startswith("sonarlab-mcap")]


@settings(max_examples=40, deadline=None)
@given(sizes=st.lists(st.sampled_from([1, 10_000, 700_000, 1_500_000, 3_000_000, 9_000_000]), max_size=40))
def test_the_read_ahead_holds_two_units_and_up_to_4_mib_of_them(sizes: list[int]) -> None:
    # Every unit given out in order; when each is given out, the units submitted beyond it (the
    # worker's queue before it was taken) are at least two (or all that are left), at most 16,
    # and hold at most 4 MiB unless they are two; and no more would fit.
    from concurrent.futures import ThreadPoolExecutor

    import sonarlab.io.mcap as mcap_mod

    units = [
        mcap_mod._Unit(offset=i, length=n, start_ns=i, end_ns=i, chunk=True) for i, n in enumerate(sizes)
    ]
    submitted: list[int] = []

    class Counting(ThreadPoolExecutor):
        def submit(self, fn: Any, /, *args: Any, **kwargs: Any) -> Any:
            submitted.append(args[1].offset)
            return super().submit(fn, *args, **kwargs)

    log = open_fixture(ECHO)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(mcap_mod, "ThreadPoolExecutor", Counting)
        mp.setattr(log, "_fetch", lambda _f, unit: unit)
        given_out: list[object] = []
        for i, unit in enumerate(log._fetch_all(None, units)):  # type: ignore[arg-type]
            given_out.append(unit)
            if len(units) < 2:
                continue  # read in the calling thread
            queued = units[i : len(submitted)]  # what was ahead when unit i was taken
            n_left = len(units) - i
            assert len(queued) >= min(2, n_left)
            assert len(queued) <= 16
            assert len(queued) <= 2 or sum(u.length for u in queued) <= 4 << 20
            if len(submitted) < len(units):  # the queue was full
                full = len(queued) == 16 or sum(u.length for u in units[i : len(submitted) + 1]) > 4 << 20
                assert len(queued) >= 2 and full
    assert given_out == units
    if len(units) >= 2:
        assert submitted == list(range(len(units)))


def test_extra_json_channels_carry_truth_beside_the_pings(tmp_path: Path) -> None:
    from sonarlab.io.mcap import read_json_channel, write_mcap
    from tests.conftest import make_batch

    batch = make_batch(6, 4)
    truth = [(int(t), {"pipe_angle_rad": 0.1 * i, "side": "right"}) for i, t in enumerate(batch.t_ns)]
    path = tmp_path / "with-truth.mcap"
    write_mcap(
        path, [batch], extra={"/truth": truth, "/results": [(int(batch.t_ns[0]), {"eps": float("nan")})]}
    )
    log = sl.open_log(path)
    assert sum(len(b) for b in log.pings()) == 6  # the extra channels are not pings
    got = read_json_channel(path, "/truth")
    assert got == truth
    ((t0, rec),) = read_json_channel(path, "/results")
    assert t0 == batch.t_ns[0]
    assert rec["eps"] is None  # standard JSON has no NaN, so other tools can parse the channel
    with pytest.raises(
        sl.ConfigError, match=r"no JSON channel '/nope' .*its JSON channels are: /results, /truth"
    ):
        read_json_channel(path, "/nope")
    with pytest.raises(ValueError, match="has the pings' topic"):
        write_mcap(tmp_path / "x.mcap", [batch], extra={"/sonar": truth})


# -- the profile path of replay ------------------------------------------------------------------


def as_pings_intensities(batch: ProfileBatch) -> npt.NDArray[np.float32]:
    """A profile batch's samples as a PingBatch holds them: float32, NaN past n_samples."""
    out = batch.intensities.astype(np.float32)
    out[np.arange(out.shape[1])[None, :] >= batch.n_samples[:, None]] = np.nan
    return out


def assert_same_profiles(got: list[ProfileBatch], want: list[sl.PingBatch]) -> None:
    assert [len(b) for b in got] == [len(b) for b in want]
    for g, w in zip(got, want, strict=True):
        for name in ("t_ns", "angle_rad", "range_start_m", "range_step_m", "n_samples"):
            np.testing.assert_array_equal(getattr(g, name), getattr(w, name), err_msg=name)
            assert getattr(g, name).dtype == getattr(w, name).dtype, name
        assert g.raw_angle_unit == w.raw_angle_unit
        if g.intensities.dtype.kind == "u":
            past = np.arange(g.intensities.shape[1])[None, :] >= g.n_samples[:, None]
            assert not g.intensities[past].any(), "0 past each ping's samples"
        else:
            assert g.intensities.dtype == np.float32
        np.testing.assert_array_equal(as_pings_intensities(g), w.intensities)


@pytest.mark.parametrize("name", SINGLE)
def test_profile_batches_hold_the_pings_of_pings(name: str) -> None:
    log = open_fixture(name)
    want = list(log.pings())
    got = list(log.profile_batches())
    assert_same_profiles(got, want)
    # Messages with a uint8 sample array keep it; image types (built by their hooks) are float32.
    image = "image" in name or "projected" in name
    assert {b.intensities.dtype for b in got} == {np.dtype(np.float32 if image else np.uint8)}


def test_profile_batches_keep_uint8_samples_and_the_time_interval() -> None:
    log = open_fixture(ECHO, batch_messages=16)
    got = list(log.profile_batches())
    assert {b.intensities.dtype for b in got} == {np.dtype(np.uint8)}
    full = quiet_read(ECHO)
    lo, hi = int(full.t_ns[17]), int(full.t_ns[63])
    assert_same_profiles(list(log.profile_batches(lo, hi)), list(log.pings(lo, hi)))


def test_profile_batches_report_the_same_problems(tmp_path: Path) -> None:
    data = ECHO.read_bytes()
    with ECHO.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    index = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)[2]
    path = write(tmp_path, "flipped.mcap", flip(data, index.chunk_start_offset + index.chunk_length // 2))
    log = open_fixture(path, like=ECHO)
    with pytest.warns(sl.DataWarning):
        want = list(log.pings())
    problems = log.problems
    with pytest.warns(sl.DataWarning):
        got = list(log.profile_batches())
    assert_same_profiles(got, want)
    assert log.problems == problems
    assert [p.kind for p in problems] == ["corrupt"]

"""Adapters from the sonar message types that real drivers publish to PingBatch, and back."""

from __future__ import annotations

import math
import shlex
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

import sonarlab as sl
from sonarlab.io.messages import (
    MessageDecoder,
    adapter_for,
    choose_topic,
    encode_pings,
    make_typestore,
    message_definition,
)
from sonarlab.io.rosmsg import Encoding
from tests.conftest import ROOT, make_batch

RAW_PING_DEF = """uint8 mode
uint8 gain_setting
uint16 angle
uint16 transmit_duration
uint16 sample_period
uint16 transmit_frequency
uint16 number_of_samples
uint16 data_length
uint8[] data
"""
BINS_DEF = """std_msgs/Header header
float32 angle
float32 bin_distance_step
Bin[] bins
================================================================================
MSG: my_sonar/Bin
float32 distance
uint8 intensity
"""


def stamp(ts: Any, sec: int, nsec: int, dialect: str) -> Any:
    t = ts.types
    head: dict[str, Any] = {"stamp": t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), "frame_id": "s"}
    if dialect == "ros1":
        head["seq"] = 0
    return t["std_msgs/msg/Header"](**head)


def serialize(msgs: list[Any], msgtype: str, ts: Any, encoding: Encoding) -> list[bytes]:
    ser = ts.serialize_cdr if encoding == "cdr" else ts.serialize_ros1
    return [bytes(ser(m, msgtype)) for m in msgs]


def log_times(n: int) -> npt.NDArray[np.int64]:
    return np.arange(n, dtype=np.int64) + 10**18


def decode(
    msgs: list[Any],
    msgtype: str,
    ts: Any,
    encoding: Encoding,
    *,
    mapping: sl.FieldMapping | None = None,
    fast: bool = True,
    c: float = 1500.0,
) -> tuple[sl.PingBatch, MessageDecoder]:
    raw = serialize(msgs, msgtype, ts, encoding)
    adapter = adapter_for(msgtype, ts, mapping)
    assert adapter is not None
    dec = MessageDecoder(
        msgtype, ts, encoding=encoding, adapter=adapter, mounting=sl.Mounting(), speed_of_sound=c
    )
    dec.fast = fast
    batch, bad = dec.decode(raw, log_times(len(raw)))
    assert not bad
    return batch, dec


@pytest.mark.parametrize("fast", [True, False])
def test_ros1_ping360_echo_angle_is_in_gradians(fast: bool) -> None:
    ts = make_typestore("ros1")
    echo = ts.types["ping360_sonar/msg/SonarEcho"]
    msgs = [
        echo(
            header=stamp(ts, 100, 5, "ros1"),
            angle=np.float32(a),
            gain=1,
            number_of_samples=4,
            transmit_frequency=740,
            speed_of_sound=1500,
            range=2,
            intensities=np.array([1, 2, 3, 4], np.uint8),
        )
        for a in (0.0, 100.0, 399.0)
    ]
    batch, dec = decode(msgs, "ping360_sonar/msg/SonarEcho", ts, "ros1", fast=fast)
    assert batch.raw_angle_unit == "grad"
    np.testing.assert_allclose(batch.raw_angle, [0, 100, 399])
    np.testing.assert_allclose(batch.angle_rad, [0, math.pi / 2, -2 * math.pi / 400], atol=1e-12)
    np.testing.assert_allclose(batch.range_step_m, 0.5)  # range / number_of_samples
    assert batch.frequency_hz is not None
    np.testing.assert_allclose(batch.frequency_hz, 740_000)
    assert batch.t_ns.tolist() == [100_000_000_005] * 3
    assert batch.log_time_ns is not None and batch.log_time_ns[0] == 10**18
    assert dec.time_source == "header"


def test_ros2_ping360_echo_angle_is_in_radians_and_samples_are_true_count() -> None:
    ts = make_typestore("ros2")
    echo = ts.types["ping360_sonar_msgs/msg/SonarEcho"]
    msgs = [
        echo(
            header=stamp(ts, 1, 0, "ros2"),
            angle=np.float32(-0.5),
            gain=2,
            number_of_samples=1200,
            transmit_frequency=750,
            speed_of_sound=1500,
            range=6,
            intensities=np.arange(n, dtype=np.uint8),
        )
        for n in (10, 3)
    ]
    batch, _ = decode(msgs, "ping360_sonar_msgs/msg/SonarEcho", ts, "cdr")
    assert batch.raw_angle_unit == "rad"
    np.testing.assert_allclose(batch.angle_rad, -0.5)
    assert batch.n_samples.tolist() == [10, 3]  # the samples present, not number_of_samples
    assert np.isnan(batch.intensities[1, 3:]).all()
    np.testing.assert_allclose(batch.range_step_m, 6 / 1200)


def test_raw_ping_protocol_mirror_is_recognised_by_its_fields() -> None:
    ts = make_typestore("ros2", {"some_driver/msg/Ping360Data": RAW_PING_DEF})
    t = ts.types["some_driver/msg/Ping360Data"]
    msgs = [
        t(
            mode=1,
            gain_setting=0,
            angle=200,
            transmit_duration=10,
            sample_period=80,
            transmit_frequency=750,
            number_of_samples=5,
            data_length=5,
            data=np.arange(5, dtype=np.uint8),
        )
    ]
    batch, dec = decode(msgs, "some_driver/msg/Ping360Data", ts, "cdr", c=1480.0)
    assert batch.raw_angle_unit == "grad"
    np.testing.assert_allclose(batch.range_step_m, 1480 * 80 * 12.5e-9, rtol=1e-6)
    assert dec.time_source == "log"  # no header: the log time
    assert batch.t_ns.tolist() == [10**18]


@pytest.mark.parametrize("fast", [True, False])
def test_raw_sonar_image_one_ping_per_beam(fast: bool) -> None:
    ts = make_typestore("ros2")
    t = ts.types
    data = np.arange(3 * 4, dtype=np.uint16) * 1000
    msg = t["marine_acoustic_msgs/msg/RawSonarImage"](
        header=stamp(ts, 5, 0, "ros2"),
        ping_info=t["marine_acoustic_msgs/msg/PingInfo"](
            frequency=np.float32(1.2e6),
            sound_speed=np.float32(0),
            tx_beamwidths=np.zeros(0, np.float32),
            rx_beamwidths=np.zeros(0, np.float32),
        ),
        sample_rate=np.float32(10000),
        samples_per_beam=4,
        sample0=2,
        tx_delays=np.zeros(3, np.float32),
        tx_angles=np.zeros(3, np.float32),
        rx_angles=np.array([-0.1, 0.0, 0.1], np.float32),
        image=t["marine_acoustic_msgs/msg/SonarImageData"](
            is_bigendian=False, dtype=2, beam_count=3, data=data.view(np.uint8)
        ),
    )
    batch, _ = decode([msg], "marine_acoustic_msgs/msg/RawSonarImage", ts, "cdr", fast=fast, c=1500.0)
    assert len(batch) == 3
    np.testing.assert_allclose(batch.angle_rad, [-0.1, 0.0, 0.1], rtol=1e-6)
    np.testing.assert_array_equal(batch.intensities, data.reshape(3, 4))
    step = 1500 / (2 * 10000)  # sound_speed 0 in the message: the parameter
    np.testing.assert_allclose(batch.range_step_m, step)
    np.testing.assert_allclose(batch.range_start_m, 2 * step)
    assert batch.frequency_hz is not None
    np.testing.assert_allclose(batch.frequency_hz, 1.2e6)


def test_projected_sonar_image_angles_are_rotations_about_x() -> None:
    ts = make_typestore("ros2")
    t = ts.types
    vec = t["geometry_msgs/msg/Vector3"]
    dirs = [vec(x=0.0, y=math.sin(a), z=math.cos(a)) for a in (-0.3, 0.2)]
    # Two beams, three ranges: one row of beam values per range.
    data = np.array([[1, 2], [3, 4], [5, 6]], np.uint8)
    msg = t["marine_acoustic_msgs/msg/ProjectedSonarImage"](
        header=stamp(ts, 5, 0, "ros2"),
        ping_info=t["marine_acoustic_msgs/msg/PingInfo"](
            frequency=np.float32(9e5),
            sound_speed=np.float32(1500),
            tx_beamwidths=np.zeros(0, np.float32),
            rx_beamwidths=np.zeros(0, np.float32),
        ),
        beam_directions=dirs,
        ranges=np.array([1.0, 1.5, 2.0], np.float32),
        image=t["marine_acoustic_msgs/msg/SonarImageData"](
            is_bigendian=False, dtype=0, beam_count=2, data=data.reshape(-1)
        ),
    )
    batch, _ = decode([msg], "marine_acoustic_msgs/msg/ProjectedSonarImage", ts, "cdr")
    np.testing.assert_allclose(batch.angle_rad, [-0.3, 0.2], rtol=1e-9)
    np.testing.assert_array_equal(batch.intensities, [[1, 3, 5], [2, 4, 6]])
    np.testing.assert_allclose(batch.range_start_m, 1.0)
    np.testing.assert_allclose(batch.range_step_m, 0.5)


@pytest.mark.parametrize(("dialect", "encoding"), [("ros2", "cdr"), ("ros1", "ros1")])
@pytest.mark.parametrize("fast", [True, False])
def test_custom_type_through_a_mapping(dialect: str, encoding: Encoding, fast: bool) -> None:
    ts = make_typestore(dialect, {"my_sonar/msg/Echo": BINS_DEF})  # type: ignore[arg-type]
    t = ts.types
    msgs = [
        t["my_sonar/msg/Echo"](
            header=stamp(ts, 7, i, dialect),
            angle=np.float32(10.0 * i),
            bin_distance_step=np.float32(0.05),
            bins=[
                t["my_sonar/msg/Bin"](distance=np.float32(j * 0.05), intensity=j + i) for j in range(3 + i)
            ],
        )
        for i in range(3)
    ]
    mapping = sl.FieldMapping(
        type="my_sonar/Echo",
        angle="angle",
        angle_unit="deg",
        intensities="bins[].intensity",
        range_step_m="bin_distance_step",
    )
    batch, _ = decode(msgs, "my_sonar/msg/Echo", ts, encoding, mapping=mapping, fast=fast)
    np.testing.assert_allclose(np.degrees(batch.angle_rad), [0, 10, 20], atol=1e-9)
    assert batch.n_samples.tolist() == [3, 4, 5]
    np.testing.assert_array_equal(batch.intensities[2, :5], [2, 3, 4, 5, 6])
    np.testing.assert_allclose(batch.range_step_m, 0.05)
    assert batch.t_ns.tolist() == [7_000_000_000, 7_000_000_001, 7_000_000_002]


def test_zero_header_stamp_falls_back_to_log_time() -> None:
    ts = make_typestore("ros2")
    echo = ts.types["ping360_sonar_msgs/msg/SonarEcho"]
    msg = echo(
        header=stamp(ts, 0, 0, "ros2"),
        angle=np.float32(0),
        gain=0,
        number_of_samples=1,
        transmit_frequency=0,
        speed_of_sound=0,
        range=1,
        intensities=np.ones(1, np.uint8),
    )
    batch, dec = decode([msg], "ping360_sonar_msgs/msg/SonarEcho", ts, "cdr")
    assert batch.t_ns.tolist() == [10**18]
    assert dec.time_source == "log"


def test_mapping_naming_a_missing_field_is_a_clear_error() -> None:
    ts = make_typestore("ros2", {"my_sonar/msg/Echo": BINS_DEF})
    t = ts.types
    msg = t["my_sonar/msg/Echo"](
        header=stamp(ts, 1, 0, "ros2"), angle=np.float32(0), bin_distance_step=np.float32(0.1), bins=[]
    )
    mapping = sl.FieldMapping(angle="angle", angle_unit="deg", intensities="bins[].strength")
    with pytest.raises(
        sl.UnsupportedMessageError, match=r"has no field 'bins\[\]\.strength'; fix the mapping"
    ):
        decode([msg], "my_sonar/msg/Echo", ts, "cdr", mapping=mapping)


@pytest.mark.parametrize("dialect", ["ros2", "ros1"])
def test_raw_sonar_image_round_trip_keeps_samples_exactly(dialect: str) -> None:
    ts = make_typestore(dialect)  # type: ignore[arg-type]
    encoding: Encoding = "cdr" if dialect == "ros2" else "ros1"
    for scale, offset in ((1.0, 0.0), (300.0, 0.0), (0.25, -3.5)):  # uint8, uint16, float32 samples
        b = make_batch(12, 6, seed=5)
        b = sl.PingBatch(
            b.t_ns,
            b.raw_angle,
            b.angle_rad,
            b.range_start_m,
            b.range_step_m,
            b.n_samples,
            (b.intensities * scale + offset).astype(np.float32),
            raw_angle_unit="grad",
            frequency_hz=b.frequency_hz,
        )
        name, raw = encode_pings(b, ts, dialect=dialect, message="raw_sonar_image")  # type: ignore[arg-type]
        adapter = adapter_for(name, ts)
        assert adapter is not None
        dec = MessageDecoder(
            name, ts, encoding=encoding, adapter=adapter, mounting=sl.Mounting(), speed_of_sound=1500.0
        )
        got, bad = dec.decode(raw, b.t_ns)
        assert not bad
        np.testing.assert_array_equal(got.n_samples, b.n_samples)
        np.testing.assert_array_equal(got.intensities[:, :6], b.intensities)
        np.testing.assert_array_equal(got.t_ns, b.t_ns)
        np.testing.assert_allclose(got.range_step_m, b.range_step_m, rtol=1e-6)
        np.testing.assert_allclose(got.range_start_m, b.range_start_m, rtol=1e-5)
        np.testing.assert_allclose(got.raw_angle, np.radians(b.raw_angle * 0.9), rtol=1e-6)


def test_sonar_echo_refuses_samples_it_cannot_hold() -> None:
    ts = make_typestore("ros2")
    b = make_batch(3, 4)
    wide = sl.PingBatch(
        b.t_ns,
        b.raw_angle,
        b.angle_rad,
        b.range_start_m,
        b.range_step_m,
        b.n_samples,
        b.intensities * 2 + 256,
        raw_angle_unit="grad",
    )
    with pytest.raises(ValueError, match="SonarEcho holds 8-bit samples"):
        encode_pings(wide, ts, dialect="ros2", message="sonar_echo")


def test_message_definitions_embed_their_dependencies() -> None:
    text = message_definition("marine_acoustic_msgs/msg/RawSonarImage", "ros2")
    assert "MSG: marine_acoustic_msgs/PingInfo" in text
    assert "MSG: marine_acoustic_msgs/SonarImageData" in text
    ros1 = message_definition("ping360_sonar/msg/SonarEcho", "ros1")
    assert "uint8[] intensities" in ros1 and "MSG: std_msgs/Header" in ros1


def test_choose_topic() -> None:
    ts = make_typestore("ros2", {"my_sonar/msg/Echo": BINS_DEF})
    topics = [("/imu", "sensor_msgs/msg/Imu"), ("/sonar", "ping360_sonar_msgs/msg/SonarEcho")]
    topic, msgtype, adapter = choose_topic("x.mcap", topics, ts, requested=None, mapping=None)
    assert (topic, msgtype) == ("/sonar", "ping360_sonar_msgs/msg/SonarEcho")
    assert "ROS2 Ping360" in adapter.name
    two = [*topics, ("/sonar2", "marine_acoustic_msgs/msg/RawSonarImage")]
    with pytest.raises(
        sl.ConfigError, match=r"x\.mcap: the log has 2 sonar topics: /sonar .*/sonar2 .*--topic"
    ):
        choose_topic("x.mcap", two, ts, requested=None, mapping=None)
    assert choose_topic("x.mcap", two, ts, requested="/sonar2", mapping=None)[0] == "/sonar2"
    with pytest.raises(sl.ConfigError, match=r"topic '/nope' is not in the log; its topics are: /imu"):
        choose_topic("x.mcap", two, ts, requested="/nope", mapping=None)
    custom = [("/imu", "sensor_msgs/msg/Imu"), ("/echo", "my_sonar/msg/Echo")]
    with pytest.raises(
        sl.UnsupportedMessageError,
        match=r"no topic holds a sonar message type .*/echo \(my_sonar/msg/Echo\).*--map type=",
    ):
        choose_topic("x.mcap", custom, ts, requested=None, mapping=None)
    mapped = sl.FieldMapping(type="my_sonar/Echo", angle="angle", intensities="bins[].intensity")
    assert choose_topic("x.mcap", custom, ts, requested=None, mapping=mapped)[0] == "/echo"


def test_the_suggested_mapping_for_a_custom_type_reads_it() -> None:
    path = ROOT / "data_fixtures" / "mcap-ros2-custom-bins.mcap"
    with pytest.raises(sl.UnsupportedMessageError) as caught:
        sl.open_log(path).info()
    hint = str(caught.value).split("e.g. ", 1)[1]
    assert "intensities=bins[].intensity" in hint
    assert "range_step_m=bin_distance_step" in hint
    words = shlex.split(hint.split(" (", 1)[0])  # the --map options, before the note after them
    assert words[0::2] == ["--map"] * (len(words) // 2)
    mapping = dict(w.split("=", 1) for w in words[1::2])
    log = sl.open_log(path, mapping=mapping)
    assert log.info().n_pings > 0
    assert np.isfinite(next(iter(log.pings())).range_step_m).all()


@pytest.mark.parametrize("fast", [True, False])
def test_decode_profiles_keeps_the_logged_samples_of_decode(fast: bool) -> None:
    # replay's path: the same pings as decode(), uint8 samples left as logged, 0 past each ping's.
    ts = make_typestore("ros2")
    echo = ts.types["ping360_sonar_msgs/msg/SonarEcho"]
    msgs = [
        echo(
            header=stamp(ts, 1, k, "ros2"),
            angle=np.float32(0.1 * k),
            gain=2,
            number_of_samples=1200,
            transmit_frequency=750,
            speed_of_sound=1500,
            range=6,
            intensities=(np.arange(n) * 37 % 256).astype(np.uint8),
        )
        for k, n in enumerate((10, 3, 0, 10))
    ]
    want, dec = decode(msgs, "ping360_sonar_msgs/msg/SonarEcho", ts, "cdr", fast=fast)
    raw = serialize(msgs, "ping360_sonar_msgs/msg/SonarEcho", ts, "cdr")
    got, bad = dec.decode_profiles(raw, log_times(len(raw)))
    assert not bad
    assert got.intensities.dtype == np.uint8
    for name in ("t_ns", "angle_rad", "range_start_m", "range_step_m", "n_samples"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
    assert got.raw_angle_unit == want.raw_angle_unit
    filled = ~np.isnan(want.intensities)
    np.testing.assert_array_equal(got.intensities[filled], want.intensities[filled])
    assert not got.intensities[~filled].any()


@pytest.mark.parametrize(
    ("logged", "kept"), [("uint16", np.uint16), ("uint8", np.uint8), ("int16", None), ("float32", None)]
)
def test_decode_profiles_keeps_only_unsigned_samples_as_logged(logged: str, kept: type | None) -> None:
    # uint8 and uint16 stay as logged (0 past each ping's samples); other types are decode()'s
    # float32 with NaN.
    ts = make_typestore("ros2", {"my_sonar/msg/Samples": f"float32 angle\n{logged}[] samples\n"})
    kind = ts.types["my_sonar/msg/Samples"]
    msgs = [
        kind(angle=np.float32(k), samples=(np.arange(n) * 997 % 300).astype(logged))
        for k, n in enumerate((6, 2, 0))
    ]
    mapping = sl.FieldMapping(angle="angle", angle_unit="deg", intensities="samples", range_step_m=0.1)
    want, dec = decode(msgs, "my_sonar/msg/Samples", ts, "cdr", mapping=mapping)
    got, bad = dec.decode_profiles(serialize(msgs, "my_sonar/msg/Samples", ts, "cdr"), log_times(len(msgs)))
    assert not bad
    for name in ("t_ns", "angle_rad", "range_start_m", "range_step_m", "n_samples"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
    filled = ~np.isnan(want.intensities)
    if kept is None:
        assert got.intensities.dtype == np.float32
        np.testing.assert_array_equal(got.intensities, want.intensities)
    else:
        assert got.intensities.dtype == kept
        np.testing.assert_array_equal(got.intensities[filled], want.intensities[filled])
        assert not got.intensities[~filled].any()

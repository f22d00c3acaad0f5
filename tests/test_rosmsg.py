"""The vectorized decoder gives what rosbags' own deserializer gives, and survives damage."""

from __future__ import annotations

import struct
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from sonarlab.io.rosmsg import Encoding, Unsupported, columns_from_objects, decode_columns, normalize_type

DEFS = """std_msgs/Header header
float32 angle
uint8 gain
uint16 number_of_samples
float64 x
int8 tilt
uint8[] intensities
Bin[] bins
float64[] dd
int16[3] fixed
geometry_msgs/Vector3[] directions
================================================================================
MSG: custom_sonar/Bin
float32 distance
uint8 intensity
"""
TYPE = "custom_sonar/msg/Echo"
PATHS = [
    "header.stamp.sec",
    "header.stamp.nanosec",
    "angle",
    "gain",
    "number_of_samples",
    "x",
    "tilt",
    "intensities",
    "bins[].distance",
    "bins[].intensity",
    "dd",
    "fixed",
    "directions[].y",
    "directions[].z",
]


def store(encoding: Encoding) -> Any:
    ts = get_typestore(Stores.ROS2_HUMBLE if encoding == "cdr" else Stores.ROS1_NOETIC)
    ts.register(get_types_from_msg(DEFS, TYPE))
    return ts


STORES = {"cdr": store("cdr"), "ros1": store("ros1")}

message_specs = st.lists(
    st.tuples(
        st.integers(0, 2**31 - 1),
        st.text(max_size=7),
        st.integers(0, 12),
        st.integers(0, 4),
        st.integers(0, 3),
        st.integers(0, 3),
    ),
    min_size=1,
    max_size=12,
)


def build(
    encoding: Encoding, specs: list[tuple[int, str, int, int, int, int]]
) -> tuple[list[Any], list[bytes]]:
    ts = STORES[encoding]
    t = ts.types
    msgs = []
    for i, (sec, frame, n, nb, nd, nv) in enumerate(specs):
        head: dict[str, Any] = {
            "stamp": t["builtin_interfaces/msg/Time"](sec=sec, nanosec=i * 7),
            "frame_id": frame,
        }
        if encoding == "ros1":
            head["seq"] = i
        msgs.append(
            t[TYPE](
                header=t["std_msgs/msg/Header"](**head),
                angle=np.float32(i * 1.25 - 3),
                gain=i % 256,
                number_of_samples=n,
                x=i / 3.0,
                tilt=-i % 100,
                intensities=np.arange(n, dtype=np.uint8) * 3,
                bins=[
                    t["custom_sonar/msg/Bin"](distance=np.float32(j / 8), intensity=j + i) for j in range(nb)
                ],
                dd=np.arange(nd, dtype=np.float64) - 0.5,
                fixed=np.array([i, -i, 7], dtype=np.int16),
                directions=[t["geometry_msgs/msg/Vector3"](x=0.0, y=float(j), z=1.0 + i) for j in range(nv)],
            )
        )
    ser = ts.serialize_cdr if encoding == "cdr" else ts.serialize_ros1
    return msgs, [bytes(ser(m, TYPE)) for m in msgs]


@pytest.mark.parametrize("encoding", ["cdr", "ros1"])
@settings(max_examples=60, deadline=None)
@given(specs=message_specs)
def test_decoder_matches_rosbags(
    encoding: Encoding, specs: list[tuple[int, str, int, int, int, int]]
) -> None:
    msgs, raw = build(encoding, specs)
    fast = decode_columns(raw, TYPE, STORES[encoding], encoding=encoding, paths=PATHS)
    slow = columns_from_objects(msgs, PATHS)
    assert not fast.bad.any(), fast.reasons
    assert set(fast.columns) == set(slow) == set(PATHS)
    for path in PATHS:
        a, b = fast.columns[path], slow[path]
        assert a.ragged == b.ragged, path
        if a.counts is not None:
            assert b.counts is not None
            np.testing.assert_array_equal(a.counts, b.counts, err_msg=path)
            w = int(a.counts.max()) if len(a.counts) else 0
            valid = np.arange(w)[None, :] < a.counts[:, None]
            np.testing.assert_array_equal(a.values[:, :w][valid], b.values[:, :w][valid], err_msg=path)
        else:
            np.testing.assert_array_equal(a.values, b.values, err_msg=path)


@pytest.mark.parametrize("encoding", ["cdr", "ros1"])
def test_truncated_message_is_marked_bad_and_others_decode(encoding: Encoding) -> None:
    _, raw = build(encoding, [(1, "a", 5, 2, 1, 1), (2, "bb", 9, 3, 2, 0), (3, "", 4, 0, 0, 2)])
    raw[1] = raw[1][:-5]
    got = decode_columns(raw, TYPE, STORES[encoding], encoding=encoding, paths=PATHS)
    assert got.bad.tolist() == [False, True, False]
    assert "past the end" in got.reasons[1] or "ends" in got.reasons[1]
    np.testing.assert_array_equal(got.columns["header.stamp.sec"].values[[0, 2]], [1, 3])


@pytest.mark.parametrize("encoding", ["cdr", "ros1"])
def test_huge_length_field_allocates_nothing_big(encoding: Encoding) -> None:
    _, raw = build(encoding, [(1, "abc", 5, 1, 0, 0), (2, "abc", 6, 1, 0, 0)])
    b = bytearray(raw[0])
    # The frame_id length sits right after the stamp: CDR header 4 + 8, ROS1 seq 4 + stamp 8.
    b[12:16] = struct.pack("<I", 0xFFFFFFF0)
    raw[0] = bytes(b)
    got = decode_columns(raw, TYPE, STORES[encoding], encoding=encoding, paths=PATHS)
    assert got.bad.tolist() == [True, False]
    assert got.columns["intensities"].values.shape[1] == 6  # sized by the good message only


def test_empty_and_short_cdr_messages() -> None:
    got = decode_columns([b"", b"\x00\x01"], TYPE, STORES["cdr"], encoding="cdr", paths=["angle"])
    assert got.bad.all()
    assert "shorter than its CDR header" in got.reasons[0]


def test_big_endian_cdr_falls_back() -> None:
    with pytest.raises(Unsupported):
        decode_columns(
            [b"\x00\x00\x00\x00" + bytes(60)], TYPE, STORES["cdr"], encoding="cdr", paths=["angle"]
        )


def test_sequences_of_variable_structs_fall_back() -> None:
    ts = get_typestore(Stores.ROS2_HUMBLE)
    ts.register(get_types_from_msg("std_msgs/String[] names\n", "x/msg/Names"))
    raw = bytes(
        ts.serialize_cdr(
            ts.types["x/msg/Names"](names=[ts.types["std_msgs/msg/String"](data="a")]), "x/msg/Names"
        )
    )
    with pytest.raises(Unsupported):
        decode_columns([raw], "x/msg/Names", ts, encoding="cdr", paths=["names[].data"])


def test_normalize_type() -> None:
    assert normalize_type("ping360_sonar/SonarEcho") == "ping360_sonar/msg/SonarEcho"
    assert normalize_type("ping360_sonar_msgs/msg/SonarEcho") == "ping360_sonar_msgs/msg/SonarEcho"


def assert_same_columns(a: dict[str, Any], b: dict[str, Any]) -> None:
    """Same values, and arrays of the same kind: dtype with its byte order, shape, whether
    they may be written to (a read-only column is a view of the messages' buffer)."""
    assert set(a) == set(b)
    for path, col in a.items():
        assert col.values.dtype.str == b[path].values.dtype.str, path
        assert col.values.shape == b[path].values.shape, path
        assert col.values.flags.writeable == b[path].values.flags.writeable, path
        np.testing.assert_array_equal(col.values, b[path].values, err_msg=path)
        if col.counts is None:
            assert b[path].counts is None, path
        else:
            assert col.counts.dtype == b[path].counts.dtype == np.int64, path
            np.testing.assert_array_equal(col.counts, b[path].counts, err_msg=path)


@pytest.mark.parametrize("encoding", ["cdr", "ros1"])
@settings(max_examples=40, deadline=None)
@given(
    layout=st.tuples(
        st.text(max_size=7), st.integers(0, 12), st.integers(0, 4), st.integers(0, 3), st.integers(0, 3)
    ),
    secs=st.lists(st.integers(0, 2**31 - 1), min_size=2, max_size=9),
    gap=st.integers(0, 9),
)
def test_messages_of_one_layout_are_walked_once_with_the_same_columns(
    encoding: Encoding,
    layout: tuple[str, int, int, int, int],
    secs: list[int],
    gap: int,
) -> None:
    """Messages that share every count are read at one offset; the columns are those of the walk
    with one position per message, and those of rosbags. Also in place in one block, with
    ``gap`` bytes between messages (record headers in an MCAP chunk, say)."""
    from sonarlab.io import rosmsg
    from sonarlab.io.rosmsg import Packed

    msgs, raw = build(encoding, [(sec, *layout) for sec in secs])
    assert len({len(r) for r in raw}) == 1
    size = len(raw[0])
    starts = (size + gap) * np.arange(len(raw)) + 5
    block = np.frombuffer(b"\xee" * 5 + b"".join(r + b"\xaa" * gap for r in raw), np.uint8)

    def per_message(*args: Any) -> Any:
        raise AssertionError("one layout, walked one position per message")

    for messages in (raw, Packed(block, starts, starts + size)):
        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(rosmsg, "_Walker", per_message)
            once = decode_columns(messages, TYPE, STORES[encoding], encoding=encoding, paths=PATHS)
        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(rosmsg, "UNIFORM_LAYOUTS", False)
            each = decode_columns(messages, TYPE, STORES[encoding], encoding=encoding, paths=PATHS)
        assert not once.bad.any() and not each.bad.any()
        assert_same_columns(once.columns, each.columns)
    slow = columns_from_objects(msgs, PATHS)
    for path in PATHS:
        np.testing.assert_array_equal(once.columns[path].values, slow[path].values, err_msg=path)


@pytest.mark.parametrize("encoding", ["cdr", "ros1"])
def test_messages_of_one_length_but_two_layouts_are_walked_one_by_one(encoding: Encoding) -> None:
    """A longer frame id and fewer samples: the same length, other offsets."""
    by_length: dict[int, tuple[int, str, int, int, int, int]] = {}
    specs = []
    for k in range(9):
        for n in range(13):
            spec = (k, "f" * k, n, 1, 0, 0)
            length = len(build(encoding, [spec])[1][0])
            if length in by_length and by_length[length][2] != n:
                specs = [by_length[length], spec]
                break
            by_length[length] = spec
        if specs:
            break
    msgs, raw = build(encoding, specs)
    assert len(raw[0]) == len(raw[1]) and specs[0][2] != specs[1][2]
    fast = decode_columns(raw * 3, TYPE, STORES[encoding], encoding=encoding, paths=PATHS)
    slow = columns_from_objects(msgs * 3, PATHS)
    assert not fast.bad.any()
    for path in PATHS:
        a, b = fast.columns[path], slow[path]
        if a.counts is not None:
            np.testing.assert_array_equal(a.counts, b.counts, err_msg=path)
            w = int(a.counts.max())
            valid = np.arange(w)[None, :] < a.counts[:, None]
            np.testing.assert_array_equal(a.values[:, :w][valid], b.values[:, :w][valid], err_msg=path)
        else:
            np.testing.assert_array_equal(a.values, b.values, err_msg=path)


@pytest.mark.parametrize("encoding", ["cdr", "ros1"])
def test_messages_of_one_layout_cut_short_are_found_bad(encoding: Encoding) -> None:
    """Every message cut at the same byte: the one-offset walk gives up, the per-message walk
    marks each one bad with its reason."""
    _, raw = build(encoding, [(s, "ab", 6, 2, 1, 1) for s in range(4)])
    cut = [r[:-3] for r in raw]
    out = decode_columns(cut, TYPE, STORES[encoding], encoding=encoding, paths=PATHS)
    assert out.bad.all()
    assert set(out.reasons) == {0, 1, 2, 3}


@pytest.mark.parametrize("encoding", ["cdr", "ros1"])
@pytest.mark.parametrize("gap", [0, 3])
def test_one_layout_of_arrays_of_one_field_structs_gives_arrays_of_their_own(
    encoding: Encoding, gap: int
) -> None:
    """ROS1 messages of only ``std_msgs/Float64[2]`` lie back to back with no gap: the elements
    of every message then form one contiguous block, and the one-offset walk must still copy
    them (as the per-message walk does), not hand out a read-only view of the buffer."""
    from sonarlab.io import rosmsg
    from sonarlab.io.rosmsg import Packed

    ts = get_typestore(Stores.ROS2_HUMBLE if encoding == "cdr" else Stores.ROS1_NOETIC)
    ts.register(get_types_from_msg("std_msgs/Float64[2] a\n", "t/msg/Pairs"))
    f64, pairs = ts.types["std_msgs/msg/Float64"], ts.types["t/msg/Pairs"]
    ser = ts.serialize_cdr if encoding == "cdr" else ts.serialize_ros1
    raw = [bytes(ser(pairs(a=[f64(data=i), f64(data=-i)]), "t/msg/Pairs")) for i in range(5)]
    size = len(raw[0])
    buf = np.frombuffer(b"".join(r + b"\xaa" * gap for r in raw), np.uint8)
    starts = np.arange(len(raw)) * (size + gap)
    paths = ["a[].data"]
    for messages in (raw, Packed(buf, starts, starts + size)):
        once = decode_columns(messages, "t/msg/Pairs", ts, encoding=encoding, paths=paths)
        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(rosmsg, "UNIFORM_LAYOUTS", False)
            each = decode_columns(messages, "t/msg/Pairs", ts, encoding=encoding, paths=paths)
        assert_same_columns(once.columns, each.columns)
        np.testing.assert_array_equal(once.columns["a[].data"].values, [[i, -i] for i in range(5)])
        for path in paths:
            assert not np.shares_memory(once.columns[path].values, buf), path


@pytest.mark.parametrize("encoding", ["cdr", "ros1"])
def test_a_packed_block_that_is_a_strided_view_reads_its_own_bytes(encoding: Encoding) -> None:
    """The walks read fields through views of one byte stride: a block given as a strided view
    (every other byte of a larger array) must give the columns of the same bytes made contiguous."""
    from sonarlab.io.rosmsg import Packed

    _, raw = build(encoding, [(s, "ab", 5, 2, 1, 1) for s in range(6)] + [(9, "abc", 1, 0, 0, 2)])
    ends = np.cumsum([len(r) for r in raw])
    starts = ends - [len(r) for r in raw]
    flat = np.frombuffer(b"".join(raw), np.uint8)
    wide = np.zeros(2 * flat.size, np.uint8)
    wide[::2] = flat
    for n in (6, 7):  # one layout, then two
        want = decode_columns(
            Packed(flat, starts[:n], ends[:n]), TYPE, STORES[encoding], encoding=encoding, paths=PATHS
        )
        got = decode_columns(
            Packed(wide[::2], starts[:n], ends[:n]),
            TYPE,
            STORES[encoding],
            encoding=encoding,
            paths=PATHS,
        )
        assert_same_columns(got.columns, want.columns)

"""Reading a custom message type through a mapping, against rosbags deserializing each message.

Usage: ``python benchmarks/bench_mapped.py [--pings 20000] [--samples 1200] [--repeat 3]
[--containers ros1 ros2-sqlite3 ros2-mcap]``

The type is the one of the fixtures (``data_fixtures/gen_rosbag.py``): ``lab_sonar/msg/BinnedEcho``
= ``Header header``, ``float32 angle`` (degrees), ``float32 bin_distance_step``, ``Bin[] bins``
with each ``Bin`` = ``float32 distance``, ``uint8 intensity``; sonarlab reads it with the
fixtures' ``CUSTOM_MAPPING`` (``"intensities": "bins[].intensity"``, ...). One bag per container
(ROS1 bag, uncompressed; ROS2 bag with sqlite3 storage; ROS2 bag with mcap storage, the type's
definitions embedded) holds ``--pings`` messages of ``--samples`` bins. Then, in the same run,
best of ``--repeat``:

- rosbags, bare: ``reader.messages(connections=...)`` over the topic, the raw bytes only (for
  scale: what iterating costs before any decoding);
- rosbags, the reference of issue 3: the same iteration, each message deserialized with
  ``typestore.deserialize_ros1`` / ``deserialize_cdr`` and its intensities copied into a numpy
  array (``np.fromiter`` over ``msg.bins``), its angle appended to a list: the cheapest honest
  "deserialize each message and copy";
- sonarlab: ``open_log(path, mapping=CUSTOM_MAPPING).pings()``, every ping decoded into
  ``PingBatch`` columns;

and prints MB, pings/s and the ratio sonarlab / rosbags-deserialize (the target is >= 1.0), the
bag's opening counted in both. Before timing, sonarlab's first batch is compared with what
rosbags deserializes from the same messages (intensities, angles, sample counts), so the figures
cannot come from a wrong decode; both must read ``--pings`` pings.

The bags are written fast: one message is serialized with rosbags; the byte offsets of its
stamp, angle and intensities are found by serializing variants and diffing; it is tiled with
numpy, those bytes patched per message (angles sweeping back and forth over +-36 degrees, random
intensities), and rosbags' writers write the raw bytes.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

T0_NS = 1_780_308_000_000_000_000
PERIOD_NS = 50_000_000
TOPIC = "/lab/sonar_bins"
_BLOCK = 5000


def _fixture_constants() -> Any:
    """``data_fixtures/gen_rosbag.py`` loaded as a module, as ``tests/test_rosbag.py`` loads it."""
    spec = importlib.util.spec_from_file_location("gen_rosbag", ROOT / "data_fixtures" / "gen_rosbag.py")
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


GEN = _fixture_constants()
CUSTOM_TYPE: str = GEN.CUSTOM_TYPE
CUSTOM_BIN_TYPE: str = GEN.CUSTOM_BIN_TYPE
CUSTOM_DEFINITIONS: dict[str, str] = GEN.CUSTOM_DEFINITIONS
CUSTOM_MAPPING: dict[str, object] = GEN.CUSTOM_MAPPING


def typestore(dialect: str) -> Any:
    """sonarlab's rosbags typestore for ``dialect`` with ``BinnedEcho`` and ``Bin`` registered."""
    from rosbags.typesys import get_types_from_msg

    from sonarlab.io.messages import make_typestore

    store = make_typestore(dialect)  # type: ignore[arg-type]
    types: dict[str, Any] = {}
    for name, text in CUSTOM_DEFINITIONS.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


def _serialize(store: Any, dialect: str, t_ns: int, angle: float, intensity: npt.NDArray[np.uint8]) -> bytes:
    """One ``BinnedEcho`` serialized by rosbags (ROS1 or CDR)."""
    echo_t = store.types[CUSTOM_TYPE]
    bin_t = store.types[CUSTOM_BIN_TYPE]
    header_t = store.types["std_msgs/msg/Header"]
    time_t = store.types["builtin_interfaces/msg/Time"]
    stamp = time_t(sec=t_ns // 10**9, nanosec=t_ns % 10**9)
    header = (
        header_t(seq=7, stamp=stamp, frame_id="sonar")
        if dialect == "ros1"
        else header_t(stamp=stamp, frame_id="sonar")
    )
    step = 0.025
    bins = [
        bin_t(distance=np.float32((k + 0.5) * step), intensity=int(v))
        for k, v in enumerate(intensity.tolist())
    ]
    msg = echo_t(header=header, angle=np.float32(angle), bin_distance_step=np.float32(step), bins=bins)
    if dialect == "ros1":
        return bytes(store.serialize_ros1(msg, CUSTOM_TYPE))
    return bytes(store.serialize_cdr(msg, CUSTOM_TYPE))


def _diff(a: bytes, b: bytes) -> npt.NDArray[np.intp]:
    assert len(a) == len(b), (len(a), len(b))
    return np.flatnonzero(np.frombuffer(a, np.uint8) != np.frombuffer(b, np.uint8))


def template(dialect: str, n_bins: int) -> tuple[bytes, dict[str, npt.NDArray[np.intp]]]:
    """One serialized message and the byte offsets of its stamp, angle and intensities.

    Each part is found by serializing a variant in which every byte of that part differs (0 against
    values without a zero byte) and diffing; the stamp's 8 bytes and the angle's 4 must be
    contiguous, and there must be one intensity byte per bin, in order.
    """
    store = typestore(dialect)
    zeros = np.zeros(n_bins, np.uint8)
    base = _serialize(store, dialect, 0, 0.0, zeros)
    # 0x11111111 s + 0x11111111 ns: no zero byte in either (nanosec < 1e9 holds: 286331153)
    t_var = 0x11111111 * 10**9 + 0x11111111
    angle_var = float(np.frombuffer(b"\x11\x11\x11\x41", "<f4")[0])  # about 9.07, no zero byte
    where = {
        "stamp": _diff(base, _serialize(store, dialect, t_var, 0.0, zeros)),
        "angle": _diff(base, _serialize(store, dialect, 0, angle_var, zeros)),
        "intensity": _diff(base, _serialize(store, dialect, 0, 0.0, np.full(n_bins, 0xFF, np.uint8))),
    }
    for part, size in (("stamp", 8), ("angle", 4)):
        assert len(where[part]) == size, (part, where[part])
        assert np.all(np.diff(where[part]) == 1), (part, where[part])
    assert len(where["intensity"]) == n_bins, len(where["intensity"])
    assert np.all(np.diff(where["intensity"]) > 0)
    return base, where


def message_blocks(
    dialect: str, n_pings: int, n_bins: int
) -> Iterator[tuple[npt.NDArray[np.int64], npt.NDArray[np.uint8]]]:
    """Blocks of (log times, serialized messages as rows of bytes)."""
    data, where = template(dialect, n_bins)
    rng = np.random.default_rng(0)
    row = np.frombuffer(data, np.uint8)
    s, a, k = where["stamp"][0], where["angle"][0], where["intensity"]
    for first in range(0, n_pings, _BLOCK):
        n = min(_BLOCK, n_pings - first)
        idx = np.arange(first, first + n, dtype=np.int64)
        t = T0_NS + idx * PERIOD_NS
        rows = np.tile(row, (n, 1))
        stamp = np.stack([t // 10**9, t % 10**9], axis=1).astype("<u4")
        rows[:, s : s + 8] = stamp.view(np.uint8).reshape(n, 8)
        deg = (np.abs((idx % 80) - 40) * 2 - 40) * 0.9  # -36..36 degrees and back, 1.8 degree steps
        rows[:, a : a + 4] = deg.astype("<f4")[:, None].view(np.uint8)
        rows[:, k] = rng.integers(0, 256, (n, n_bins), dtype=np.uint8)
        yield t, rows


def write_bag(path: Path, container: str, n_pings: int, n_bins: int) -> None:
    """``n_pings`` ``BinnedEcho`` messages on :data:`TOPIC` in ``container``."""
    if container == "ros1":
        from rosbags.rosbag1 import Writer as Writer1

        writer: Any = Writer1(path)  # uncompressed chunks
        dialect = "ros1"
    else:
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2 import Writer as Writer2

        plugin = StoragePlugin.SQLITE3 if container == "ros2-sqlite3" else StoragePlugin.MCAP
        writer = Writer2(path, version=8, storage_plugin=plugin)
        dialect = "ros2"
    with writer:
        conn = writer.add_connection(TOPIC, CUSTOM_TYPE, typestore=typestore(dialect))
        for t, rows in message_blocks(dialect, n_pings, n_bins):
            for stamp, raw in zip(t.tolist(), rows, strict=True):
                writer.write(conn, stamp, raw.tobytes())


def _reader(path: Path, ros1: bool) -> Any:
    from rosbags.rosbag1 import Reader as Reader1
    from rosbags.rosbag2 import Reader as Reader2

    return Reader1(path) if ros1 else Reader2(path)


def rosbags_bare(path: Path, ros1: bool) -> int:
    """Messages of the topic iterated, not deserialized."""
    n = 0
    with _reader(path, ros1) as reader:
        conns = [c for c in reader.connections if c.topic == TOPIC]
        for _ in reader.messages(connections=conns):
            n += 1
    return n


def rosbags_decoded(
    path: Path, ros1: bool, store: Any, limit: int | None = None
) -> tuple[list[npt.NDArray[np.uint8]], list[float]]:
    """Every message deserialized by rosbags, its intensities copied to numpy, its angle to a list."""
    deserialize = store.deserialize_ros1 if ros1 else store.deserialize_cdr
    intensities: list[npt.NDArray[np.uint8]] = []
    angles: list[float] = []
    with _reader(path, ros1) as reader:
        conns = [c for c in reader.connections if c.topic == TOPIC]
        for _, _, raw in reader.messages(connections=conns):
            msg = deserialize(raw, CUSTOM_TYPE)
            intensities.append(np.fromiter((b.intensity for b in msg.bins), np.uint8, len(msg.bins)))
            angles.append(float(msg.angle))
            if limit is not None and len(angles) == limit:
                break
    return intensities, angles


def sonarlab_count(path: Path) -> int:
    import sonarlab as sl

    n = 0
    for batch in sl.open_log(path, mapping=CUSTOM_MAPPING).pings():
        n += len(batch)
    return n


def check_first_batch(path: Path, ros1: bool, store: Any) -> int:
    """Sonarlab's first batch against rosbags' deserialization of the same messages; its length."""
    import sonarlab as sl

    batch = next(iter(sl.open_log(path, mapping=CUSTOM_MAPPING).pings()))
    ref, angles = rosbags_decoded(path, ros1, store, limit=len(batch))
    assert len(ref) == len(batch), (len(ref), len(batch))
    n_bins = np.array([len(r) for r in ref])
    assert np.array_equal(np.asarray(batch.n_samples), n_bins), "sample counts differ"
    got = np.asarray(batch.intensities)[:, : n_bins.max()]
    assert np.array_equal(got, np.stack(ref).astype(got.dtype)), "intensities differ from rosbags'"
    assert np.allclose(np.asarray(batch.raw_angle), angles, atol=1e-5), "angles differ from rosbags'"
    return len(batch)


def best(fn: Callable[[], int], repeat: int) -> tuple[int, float]:
    times = []
    n = 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        n = fn()
        times.append(time.perf_counter() - t0)
    return n, min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--pings", type=int, default=20_000)
    parser.add_argument("--samples", type=int, default=1200, help="bins per message")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--containers", nargs="+", default=["ros1", "ros2-sqlite3", "ros2-mcap"])
    args = parser.parse_args()
    load = os.getloadavg()
    print(f"{args.pings} pings x {args.samples} bins, {CUSTOM_TYPE} via mapping; best of {args.repeat}")
    print(f"load average before: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    print(
        f"{'container':<14} {'MB':>7} {'bare pings/s':>13} {'rosbags deser':>14} {'sonarlab':>10} "
        f"{'ratio':>6}  first batch"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.containers:
            ros1 = name == "ros1"
            path = Path(tmp) / (f"{name}.bag" if ros1 else name)
            t0 = time.perf_counter()
            write_bag(path, name, args.pings, args.samples)
            write_s = time.perf_counter() - t0
            size = path.stat().st_size if path.is_file() else sum(f.stat().st_size for f in path.iterdir())
            store = typestore("ros1" if ros1 else "ros2")
            checked = check_first_batch(path, ros1, store)
            n_bare, t_bare = best(lambda p=path, r=ros1: rosbags_bare(p, r), args.repeat)
            n_ref, t_ref = best(
                lambda p=path, r=ros1, s=store: len(rosbags_decoded(p, r, s)[1]),
                args.repeat,
            )
            n_sl, t_sl = best(lambda p=path: sonarlab_count(p), args.repeat)
            assert n_bare == n_ref == n_sl == args.pings, (n_bare, n_ref, n_sl)
            print(
                f"{name:<14} {size / 1e6:7.1f} {n_bare / t_bare:13,.0f} {n_ref / t_ref:14,.0f} "
                f"{n_sl / t_sl:10,.0f} {t_ref / t_sl:6.2f}  {checked} pings equal"
                f"   (written in {write_s:.1f} s)"
            )
    load = os.getloadavg()
    print(f"load average after: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")


if __name__ == "__main__":
    main()

"""ROS1/ROS2 bag reading speed against rosbags' own iteration, and memory over two lengths.

Usage: ``python benchmarks/bench_rosbag.py [--pings 100000] [--samples 1200] [--message raw_sonar_image]``

Writes one bag per container (ROS1 bag; ROS2 bag with sqlite3 storage; ROS2 bag with mcap
storage) holding ``--pings`` messages of ``--samples`` 8-bit samples, then measures in the same
run, best of ``--repeat``:

- rosbags: ``reader.messages(connections=...)`` over the sonar topic, no deserialization (the
  raw bytes only);
- sonarlab: ``open_log(path).pings()``, every ping decoded into ``PingBatch`` columns;

in alternating rounds (so that a change of load on a shared machine falls on both alike). It
prints pings/s and the ratio sonarlab / rosbags (the target is >= 1.0), both with the opening of
the bag counted (``Reader(path)`` / ``open_log(path)``, as a user runs them) and, in the last
column, with it left out (rosbags' opening counts the messages of every topic with one SQL query,
which takes about a third of its time on sqlite3 storage). Last, it reads a bag
of ``--pings`` and one of a quarter of that in fresh processes and prints their peak RSS
(``ru_maxrss``): streaming keeps it about the same.

The bags are written fast: one message is serialized with sonarlab's encoder and copied with
numpy, its stamp, angle and samples patched per ping; rosbags' writers write the bytes.
"""

from __future__ import annotations

import argparse
import resource
import subprocess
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
TOPIC = "/sonar"
_BLOCK = 5000


def _template(dialect: str, message: str, n_samples: int) -> tuple[str, bytes, dict[str, int]]:
    """One serialized message and the byte offsets of its stamp, angle and samples."""
    from sonarlab.io.messages import encode_pings, make_typestore
    from sonarlab.types import PingBatch

    marker = (np.arange(n_samples) % 251 + 3).astype(np.float32)
    t = 1_700_000_123_987_654_321
    raw_angle = 123.456 if message == "raw_sonar_image" else 1.2345
    batch = PingBatch(
        t_ns=[t],
        raw_angle=[raw_angle],
        angle_rad=[0.0],
        range_start_m=[0.0],
        range_step_m=[0.01],
        n_samples=[n_samples],
        intensities=marker[None, :],
        raw_angle_unit="grad" if dialect == "ros1" and message == "sonar_echo" else "rad",
        gain=[1.0],
        frequency_hz=[750_000.0],
    )
    store = make_typestore(dialect)  # type: ignore[arg-type]
    name, msgs = encode_pings(batch, store, dialect=dialect, message=message)  # type: ignore[arg-type]
    data = msgs[0]
    stamp = np.array([t // 10**9, t % 10**9], "<u4").tobytes()
    angle = np.float32(raw_angle).tobytes()
    samples = marker.astype(np.uint8).tobytes()
    where = {"stamp": data.find(stamp), "angle": data.find(angle), "samples": data.find(samples)}
    assert all(v >= 0 for v in where.values()), where
    return name, data, where


def message_blocks(
    dialect: str, message: str, n_pings: int, n_samples: int
) -> tuple[str, Iterator[tuple[npt.NDArray[np.int64], npt.NDArray[np.uint8]]]]:
    """The message type and blocks of (log times, serialized messages as rows of bytes)."""
    name, data, where = _template(dialect, message, n_samples)
    rng = np.random.default_rng(0)
    width = len(data)

    def blocks() -> Iterator[tuple[npt.NDArray[np.int64], npt.NDArray[np.uint8]]]:
        for first in range(0, n_pings, _BLOCK):
            n = min(_BLOCK, n_pings - first)
            idx = np.arange(first, first + n, dtype=np.int64)
            t = T0_NS + idx * 50_000_000
            rows = np.tile(np.frombuffer(data, np.uint8), (n, 1))
            stamp = np.stack([t // 10**9, t % 10**9], axis=1).astype("<u4")
            rows[:, where["stamp"] : where["stamp"] + 8] = stamp.view(np.uint8).reshape(n, 8)
            grad = 160.0 + np.abs((idx % 160) - 80)
            angle = (
                grad if dialect == "ros1" and message == "sonar_echo" else np.radians(grad * 0.9)
            ).astype("<f4")
            rows[:, where["angle"] : where["angle"] + 4] = angle[:, None].view(np.uint8)
            s = where["samples"]
            rows[:, s : s + n_samples] = rng.integers(0, 256, (n, n_samples), dtype=np.uint8)
            assert rows.shape[1] == width
            yield t, rows

    return name, blocks()


def write_ros1(path: Path, message: str, n_pings: int, n_samples: int) -> None:
    from rosbags.rosbag1 import Writer

    from sonarlab.io.messages import make_typestore

    name, blocks = message_blocks("ros1", message, n_pings, n_samples)
    with Writer(path) as writer:
        conn = writer.add_connection(TOPIC, name, typestore=make_typestore("ros1"))
        for t, rows in blocks:
            for stamp, row in zip(t.tolist(), rows, strict=True):
                writer.write(conn, stamp, row.tobytes())


def write_ros2(path: Path, message: str, n_pings: int, n_samples: int, storage: str) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    from sonarlab.io.messages import make_typestore

    name, blocks = message_blocks("ros2", message, n_pings, n_samples)
    plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
    with Writer(path, version=8, storage_plugin=plugin) as writer:
        conn = writer.add_connection(TOPIC, name, typestore=make_typestore("ros2"))
        for t, rows in blocks:
            for stamp, row in zip(t.tolist(), rows, strict=True):
                writer.write(conn, stamp, row.tobytes())


def rosbags_count(path: Path, ros1: bool) -> int:
    from rosbags.rosbag1 import Reader as Reader1
    from rosbags.rosbag2 import Reader as Reader2

    reader: Any = Reader1(path) if ros1 else Reader2(path)
    n = 0
    with reader:
        conns = [c for c in reader.connections if c.topic == TOPIC]
        for _ in reader.messages(connections=conns):
            n += 1
    return n


def rosbags_open(path: Path, ros1: bool) -> int:
    from rosbags.rosbag1 import Reader as Reader1
    from rosbags.rosbag2 import Reader as Reader2

    reader: Any = Reader1(path) if ros1 else Reader2(path)
    with reader:
        return len(reader.connections)


def sonarlab_open(path: Path) -> int:
    import sonarlab as sl

    return len(sl.open_log(path).path.name)


def sonarlab_count(path: Path) -> int:
    import sonarlab as sl

    n = 0
    for batch in sl.open_log(path).pings():
        n += len(batch)
    return n


def best(fns: list[Callable[[], int]], repeat: int) -> list[tuple[int, float]]:
    """Count and best time of each job, the jobs run in alternating rounds (so that a change of
    load on a shared machine falls on all of them alike)."""
    times: list[list[float]] = [[] for _ in fns]
    counts = [0] * len(fns)
    for _ in range(repeat):
        for k, fn in enumerate(fns):
            t0 = time.perf_counter()
            counts[k] = fn()
            times[k].append(time.perf_counter() - t0)
    return [(n, min(t)) for n, t in zip(counts, times, strict=True)]


def child(path: str) -> None:
    t0 = time.perf_counter()
    n = sonarlab_count(Path(path))
    dt = time.perf_counter() - t0
    print(f"{n} {dt} {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--pings", type=int, default=100_000)
    parser.add_argument("--samples", type=int, default=1200)
    parser.add_argument("--message", choices=["raw_sonar_image", "sonar_echo"], default="raw_sonar_image")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--containers", nargs="+", default=["ros1", "ros2-sqlite3", "ros2-mcap"])
    parser.add_argument("--child")
    args = parser.parse_args()
    if args.child:
        child(args.child)
        return
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        print(f"{args.pings} pings x {args.samples} samples, {args.message}; best of {args.repeat}")
        print(
            f"{'container':<14} {'MB':>7} {'rosbags pings/s':>16} {'sonarlab pings/s':>17} {'ratio':>6} "
            f"{'without opening':>16}"
        )
        paths: dict[str, Path] = {}
        for name in args.containers:
            path = folder / (f"{name}.bag" if name == "ros1" else name)
            t0 = time.perf_counter()
            if name == "ros1":
                write_ros1(path, args.message, args.pings, args.samples)
            else:
                write_ros2(path, args.message, args.pings, args.samples, name.split("-")[1])
            write_s = time.perf_counter() - t0
            paths[name] = path
            size = path.stat().st_size if path.is_file() else sum(f.stat().st_size for f in path.iterdir())
            ros1 = name == "ros1"
            (n_ref, t_ref), (n_sl, t_sl), (_, o_ref), (_, o_sl) = best(
                [
                    lambda p=path, r=ros1: rosbags_count(p, r),
                    lambda p=path: sonarlab_count(p),
                    lambda p=path, r=ros1: rosbags_open(p, r),
                    lambda p=path: sonarlab_open(p),
                ],
                args.repeat,
            )
            assert n_ref == n_sl == args.pings, (n_ref, n_sl)
            print(
                f"{name:<14} {size / 1e6:7.1f} {n_ref / t_ref:16,.0f} {n_sl / t_sl:17,.0f} "
                f"{t_ref / t_sl:6.2f} {(t_ref - o_ref) / max(t_sl - o_sl, 1e-9):16.2f}"
                f"   (written in {write_s:.1f} s)"
            )
        print("\npeak RSS of a sonarlab read in a fresh process")
        print(f"{'container':<14} {'pings':>8} {'s':>7} {'peak RSS MB':>12}")
        for name in args.containers:
            short = folder / (f"short-{name}.bag" if name == "ros1" else f"short-{name}")
            quarter = max(args.pings // 4, 1)
            if name == "ros1":
                write_ros1(short, args.message, quarter, args.samples)
            else:
                write_ros2(short, args.message, quarter, args.samples, name.split("-")[1])
            for path in (short, paths[name]):
                out = subprocess.run(
                    [sys.executable, __file__, "--child", str(path)],
                    capture_output=True,
                    text=True,
                    check=True,
                )
                n, dt, rss = out.stdout.split()
                print(f"{name:<14} {int(n):8d} {float(dt):7.2f} {float(rss):12.1f}")


if __name__ == "__main__":
    main()

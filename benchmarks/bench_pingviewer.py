"""Ping Viewer .bin reading throughput and memory: does memory stay flat as the log grows?

Usage: ``python benchmarks/bench_pingviewer.py [--samples 1200] [--pings 25000 100000]
[--records-per-ping 1]``

Writes Ping Viewer logs (UTF-16BE, like the official app) of Ping360 ``device_data`` pings into a
temporary folder. Then it reads each one in a fresh process, so that the peak resident set size
is that read's own, and prints pings/s, MB/s and peak RSS (of the fastest of ``--repeat``
reads). Streaming means the peak RSS stays about the same when the log is four times longer.

The logs are built fast with numpy. One message is packed by brping. It is tiled, and each copy's
angle, samples and checksum are patched. Every message takes one record, or k records of equal
size with ``--records-per-ping k``, as serial reads split them.
"""

from __future__ import annotations

import argparse
import itertools
import os
import resource
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import numpy.typing as npt

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

BLOCK = 10_000


def time_strings(ms: npt.NDArray[np.int64]) -> npt.NDArray[np.uint8]:
    """``hh:mm:ss.zzz`` in UTF-16BE for each elapsed ms, as an (n, 24) byte array."""
    h, rest = np.divmod(ms, 3_600_000)
    m, rest = np.divmod(rest, 60_000)
    s, z = np.divmod(rest, 1000)
    digits = [h // 10 % 10, h % 10, m // 10, m % 10, s // 10, s % 10, z // 100, z // 10 % 10, z % 10]
    text = np.full((len(ms), 12), ord(":"), np.uint8)
    text[:, 8] = ord(".")
    for col, d in zip((0, 1, 3, 4, 6, 7, 9, 10, 11), digits, strict=True):
        text[:, col] = ord("0") + d
    wide = np.zeros((len(ms), 24), np.uint8)
    wide[:, 1::2] = text
    return wide


def make_log(path: Path, n_pings: int, n_samples: int, records_per_ping: int) -> None:
    from data_fixtures.gen_pingviewer import Build, device_data, header

    template = np.frombuffer(device_data(200, np.zeros(n_samples, np.uint8)), np.uint8)
    size = template.size
    rng = np.random.default_rng(0)
    cuts = [size * k // records_per_ping for k in range(records_per_ping + 1)]
    parts = list(itertools.pairwise(cuts))
    with path.open("wb") as f:
        f.write(header("utf-16-be", Build()))
        for start in range(0, n_pings, BLOCK):
            n = min(BLOCK, n_pings - start)
            idx = np.arange(start, start + n)
            msgs = np.tile(template, (n, 1))
            angle = (160 + np.abs((idx % 160) - 80)).astype(np.uint16)
            msgs[:, 10] = angle & 0xFF
            msgs[:, 11] = angle >> 8
            msgs[:, 22 : 22 + n_samples] = rng.integers(0, 256, (n, n_samples), dtype=np.uint8)
            checksum = msgs[:, : size - 2].sum(axis=1, dtype=np.uint32) & 0xFFFF
            msgs[:, size - 2] = checksum & 0xFF
            msgs[:, size - 1] = checksum >> 8
            ms = 100 + idx * 25
            columns: list[npt.NDArray[np.uint8]] = []
            for k, (a, b) in enumerate(parts):
                columns.append(np.tile(np.frombuffer(struct.pack(">I", 24), np.uint8), (n, 1)))
                columns.append(time_strings(ms + k))
                columns.append(np.tile(np.frombuffer(struct.pack(">I", b - a), np.uint8), (n, 1)))
                columns.append(msgs[:, a:b])
            f.write(np.ascontiguousarray(np.hstack(columns)).tobytes())


def child(path: str) -> None:
    import sonarlab as sl

    t0 = time.perf_counter()
    n = 0
    for batch in sl.open_log(path).pings():
        n += len(batch)
    dt = time.perf_counter() - t0
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"{n} {dt} {rss_mb}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--samples", type=int, default=1200)
    parser.add_argument("--pings", type=int, nargs="+", default=[25_000, 100_000])
    parser.add_argument("--records-per-ping", type=int, default=1)
    parser.add_argument("--repeat", type=int, default=3, help="reads per log; the fastest is shown")
    parser.add_argument("--child")
    args = parser.parse_args()
    if args.child:
        child(args.child)
        return
    with tempfile.TemporaryDirectory() as tmp:
        print(
            f"{'pings':>8} {'samples':>8} {'rec/ping':>8} {'MB':>8} {'make s':>7} {'read s':>7} "
            f"{'pings/s':>9} {'MB/s':>7} {'peak RSS MB':>12}"
        )
        for n_pings in args.pings:
            path = Path(tmp) / f"bench-20260601-100000000-{n_pings}.bin"
            t0 = time.perf_counter()
            make_log(path, n_pings, args.samples, args.records_per_ping)
            made = time.perf_counter() - t0
            os.sync()  # so that write-back of the new file does not slow the reads down
            size_mb = path.stat().st_size / 1e6
            runs = []
            for _ in range(args.repeat):
                out = subprocess.run(
                    [sys.executable, __file__, "--child", str(path)],
                    check=True,
                    capture_output=True,
                    text=True,
                ).stdout.split()
                runs.append((float(out[1]), int(out[0]), float(out[2])))
            dt, n, rss = min(runs)
            assert n == n_pings, f"read {n} pings of {n_pings}"
            print(
                f"{n:>8} {args.samples:>8} {args.records_per_ping:>8} {size_mb:>8.1f} {made:>7.2f} "
                f"{dt:>7.2f} {n / dt:>9.0f} {size_mb / dt:>7.1f} {rss:>12.0f}"
            )
            path.unlink()


if __name__ == "__main__":
    main()

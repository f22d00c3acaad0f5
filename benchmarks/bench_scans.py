"""Scan assembly throughput and memory: does memory stay flat as the log grows?

Usage: ``python benchmarks/bench_scans.py [--pings 50000 200000] [--batch 500] [--width 8]``

Builds synthetic sector-scanning pings on the fly (+-30 degrees at 0.9 degrees per ping, 20 Hz,
with angular jitter, a dwell at each end, a time gap and a few settings changes), in batches of
``--batch``, and runs :func:`sonarlab.assemble_scans` over them, keeping no scan, and
:func:`sonarlab.scans.scan_spans` (what replay runs: the same scans as positions, no pings
gathered). For each length and each it prints the throughput (a run without tracing) and the
peak of memory allocated while assembling (a second run under ``tracemalloc``; the generator
makes each batch when asked, so the peak is the assembler's buffer plus one batch and one scan).
Streaming means the peak stays about the same when the log is four times longer.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import tracemalloc
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from sonarlab.scans import assemble_scans, scan_spans  # noqa: E402
from sonarlab.types import PingBatch  # noqa: E402

if TYPE_CHECKING:
    from collections.abc import Iterator

T0 = 1_780_308_000_000_000_000
DT = 50_000_000


def sector_degrees(index: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Triangle wave over +-30 degrees at 0.9 degrees per ping, two pings of dwell at each end."""
    period = 2 * (67 + 2)  # 67 steps of 0.9 degrees per sweep, plus the dwell
    phase = index % period
    up = np.minimum(phase, 67)
    down = np.clip(phase - 69, 0, 67)
    deg = -30.0 + 0.9 * (up - down)
    return deg + rng.normal(0.0, 0.3, index.shape[0])


def batches(n_pings: int, batch: int, width: int) -> Iterator[PingBatch]:
    rng = np.random.default_rng(0)
    for start in range(0, n_pings, batch):
        idx = np.arange(start, min(start + batch, n_pings))
        n = idx.shape[0]
        t = T0 + idx * DT
        t[idx >= n_pings // 2] += 5_000_000_000  # one 5 s pause half-way
        n_samples = np.where((idx // 20_000) % 2 == 0, width, width - 2).astype(np.int32)
        n_samples[idx % 5000 == 17] = 1  # a transient odd ping now and then
        inten = rng.integers(0, 256, (n, width)).astype(np.float32)
        inten[np.arange(width)[None, :] >= n_samples[:, None]] = np.nan
        deg = sector_degrees(idx, rng)
        yield PingBatch(
            t_ns=t,
            raw_angle=deg,
            angle_rad=np.radians(deg),
            range_start_m=np.zeros(n, np.float32),
            range_step_m=np.full(n, 0.05, np.float32),
            n_samples=n_samples,
            intensities=inten,
            raw_angle_unit="deg",
        )


def run(n_pings: int, batch: int, width: int, *, spans: bool = False) -> tuple[int, int, int]:
    assemble = scan_spans if spans else assemble_scans
    n_scans = n_complete = n_seen = 0
    for scan in assemble(batches(n_pings, batch, width), math.radians(30)):
        n_scans += 1
        n_complete += scan.complete
        n_seen += scan.n_pings
    return n_scans, n_complete, n_seen


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pings", type=int, nargs="+", default=[50_000, 200_000])
    parser.add_argument("--batch", type=int, default=500)
    parser.add_argument("--width", type=int, default=8)
    args = parser.parse_args()
    print(f"sector +-30 deg at 0.9 deg/ping, batches of {args.batch}, {args.width} samples/ping")
    print(f"{'':>6} {'pings':>8} {'scans':>6} {'complete':>8} {'s':>7} {'pings/s':>10} {'peak MiB':>9}")
    for n in args.pings:
        # Time only the assembly: the same batches are made (and timed) without it.
        t0 = time.perf_counter()
        for _ in batches(n, args.batch, args.width):
            pass
        t_make = time.perf_counter() - t0
        for name, spans in (("scans", False), ("spans", True)):
            t0 = time.perf_counter()
            n_scans, n_complete, _ = run(n, args.batch, args.width, spans=spans)
            elapsed = time.perf_counter() - t0 - t_make
            tracemalloc.start()
            run(n, args.batch, args.width, spans=spans)
            _, peak = tracemalloc.get_traced_memory()
            tracemalloc.stop()
            print(
                f"{name:>6} {n:>8} {n_scans:>6} {n_complete:>8} {elapsed:>7.2f} {n / elapsed:>10,.0f} "
                f"{peak / 2**20:>9.2f}"
            )


if __name__ == "__main__":
    main()

"""CSV reading throughput and memory: does memory stay flat as the log grows?

Usage: ``python benchmarks/bench_csv.py [--samples 600] [--pings 10000 40000]``

Writes sonarlab-CSV logs of each length into a temporary folder, then reads each one in a fresh
process (so the peak resident set size is that read's own) and prints pings/s, MB/s and peak RSS.
Streaming means the peak RSS stays about the same when the log is four times longer.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_mcap import peak_rss_mb  # noqa: E402 - VmHWM: a fresh child's own peak, not its parent's


def make_log(path: Path, n_pings: int, n_samples: int) -> None:
    from sonarlab.io.csv import write_csv
    from sonarlab.types import PingBatch

    rng = np.random.default_rng(0)

    def batches():
        for start in range(0, n_pings, 2000):
            n = min(2000, n_pings - start)
            idx = np.arange(start, start + n)
            yield PingBatch(
                t_ns=1_780_308_000_000_000_000 + idx * 50_000_000,
                raw_angle=(160 + np.abs((idx % 160) - 80)).astype(float),
                angle_rad=np.zeros(n),
                range_start_m=np.zeros(n),
                range_step_m=np.full(n, 0.01),
                n_samples=np.full(n, n_samples),
                intensities=rng.integers(0, 256, (n, n_samples)).astype(np.float32),
                raw_angle_unit="grad",
            )

    write_csv(path, batches(), max_samples=n_samples)


def child(path: str) -> None:
    import sonarlab as sl

    t0 = time.perf_counter()
    n = 0
    for batch in sl.open_log(path).pings():
        n += len(batch)
    dt = time.perf_counter() - t0
    rss_mb = peak_rss_mb()
    print(f"{n} {dt} {rss_mb}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--samples", type=int, default=600)
    parser.add_argument("--pings", type=int, nargs="+", default=[10_000, 40_000])
    parser.add_argument("--child")
    args = parser.parse_args()
    if args.child:
        child(args.child)
        return
    with tempfile.TemporaryDirectory() as tmp:
        print(
            f"{'pings':>8} {'samples':>8} {'MB':>8} {'s':>7} {'pings/s':>9} {'MB/s':>7} {'peak RSS MB':>12}"
        )
        for n_pings in args.pings:
            path = Path(tmp) / f"log-{n_pings}.csv"
            make_log(path, n_pings, args.samples)
            size_mb = path.stat().st_size / 1e6
            out = subprocess.run(
                [sys.executable, __file__, "--child", str(path)],
                check=True,
                capture_output=True,
                text=True,
            ).stdout.split()
            n, dt, rss = int(out[0]), float(out[1]), float(out[2])
            print(
                f"{n:>8} {args.samples:>8} {size_mb:>8.1f} {dt:>7.2f} "
                f"{n / dt:>9.0f} {size_mb / dt:>7.1f} {rss:>12.0f}"
            )


if __name__ == "__main__":
    main()

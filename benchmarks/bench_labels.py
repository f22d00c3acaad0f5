"""Label store speed: single adds, bulk adds and corrections, reading, export and restore.

Usage: ``python benchmarks/bench_labels.py [--labels 1000 20000]``

For each size N, in a fresh store in a temporary folder: 200 adds each in its own transaction
(the annotator's case: every click is committed at once), N new labels in one transaction, N
corrections of those labels (each supersedes a chain head), ``labels()``, ``export_csv`` and the
restore of that export into an empty store. Prints seconds; growth should be linear in N.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import pandas  # noqa: E402, F401 - loaded before timing, so labels() is timed without its import

from sonarlab.labels import LabelStore  # noqa: E402

SHA = "ab" * 32
SCAN_NS = 10_000


def bench(n: int, folder: Path) -> None:
    with LabelStore(folder / f"b{n}.db") as store:
        t = time.perf_counter()
        for i in range(200):
            lo = i * SCAN_NS
            store.add(SHA, lo, pipe_angle_rad=0.01, t_start_ns=lo, t_end_ns=lo + SCAN_NS - 1, label_set="one")
        single = (time.perf_counter() - t) / 200
        t = time.perf_counter()
        with store.atomic():
            for i in range(n):
                lo = i * SCAN_NS
                store.add(SHA, lo + 5, pipe_angle_rad=0.02, t_start_ns=lo, t_end_ns=lo + SCAN_NS - 1)
        bulk = time.perf_counter() - t
        t = time.perf_counter()
        with store.atomic():
            for i in range(n):
                store.add(SHA, i * SCAN_NS + 7, pipe_angle_rad=0.03)
        corrections = time.perf_counter() - t
        t = time.perf_counter()
        rows = len(store.labels(SHA))
        read = time.perf_counter() - t
        t = time.perf_counter()
        store.export_csv(folder / f"b{n}.csv")
        export = time.perf_counter() - t
    with LabelStore(folder / f"r{n}.db") as fresh:
        t = time.perf_counter()
        fresh.import_csv(folder / f"b{n}.csv")
        restore = time.perf_counter() - t
    print(f"N = {n:,}")
    print(f"  one add in its own transaction   {single * 1e3:8.2f} ms")
    print(f"  N new labels, one transaction    {bulk:8.2f} s")
    print(f"  N corrections, one transaction   {corrections:8.2f} s")
    print(f"  labels() ({rows:,} rows)          {read:8.3f} s")
    print(f"  export_csv                       {export:8.2f} s")
    print(f"  restore {2 * n + 200:,} revisions          {restore:8.2f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--labels", type=int, nargs="+", default=[1000, 20000])
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.labels:
            bench(n, Path(tmp))


if __name__ == "__main__":
    main()

"""Replay speed: read + assemble + features + quantize + eps, against bare MCAP iteration.

Usage: ``python benchmarks/bench_replay.py [--pings 100000] [--samples 1200] [--repeat 5]``

Writes the MCAP benchmark log of ``bench_mcap.py`` (ROS2 SonarEcho, zstd chunks), fits a bottom
model on its first scans, then in the same run times, in alternating rounds, (a) ``mcap``
``iter_messages()`` without decoding, (b) sonarlab's decoded ping stream, (c) ``sonarlab.replay``
over the whole log, and prints pings/s and the ratios (c)/(a) (target >= 2) and (c)/(b) (what
the criterion adds to sonarlab's own reading; >= 0.67 means it adds less than 50%), by wall time
and by CPU time (best of ``--repeat`` rounds each), the ratios of each round, and the machine's
load average before and after (on a busy machine the reader's worker thread and the SHA-256
thread of replay compete with other processes for the cores, and wall time approaches CPU time).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_mcap import bare, decoded, make_log, timed  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--pings", type=int, default=100_000)
    parser.add_argument("--samples", type=int, default=1200)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()

    import sonarlab as sl

    load_before = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "replay.mcap"
        make_log(path, args.pings, args.samples, "sonar_echo")
        log = sl.open_log(path)
        model = sl.fit_bottom(log, scans=(0, 20))

        def run_replay() -> int:
            return int(sl.replay(sl.open_log(path), model)["n_pings"].sum())

        # Rounds of (a), (b), (c) in turn, so that a change in the machine's load hits all three,
        # after one untimed run of each (the first replay imports pandas for its table).
        jobs = ((bare, (path,)), (decoded, (path,)), (run_replay, ()))
        for fn, fargs in jobs:
            fn(*fargs)
        runs = [[timed(fn, 1, *fargs) for fn, fargs in jobs] for _ in range(args.repeat)]
        (n_bare, t_bare, c_bare), (n_read, t_read, c_read), (n_replay, t_replay, c_replay) = (
            (runs[0][k][0], min(r[k][1] for r in runs), min(r[k][2] for r in runs)) for k in range(3)
        )
        print(f"{args.pings:,} pings x {args.samples} samples, {path.stat().st_size / 1e6:.0f} MB")
        print(f"{'bare mcap iter_messages':<28} {n_bare / t_bare:>10,.0f} pings/s")
        print(f"{'sonarlab pings()':<28} {n_read / t_read:>10,.0f} pings/s")
        print(f"{'sonarlab replay':<28} {n_replay / t_replay:>10,.0f} pings/s")
        print(f"replay / bare mcap      {t_bare / t_replay * n_replay / n_bare:.2f}  (target >= 2)")
        print(f"replay / sonarlab read  {t_read / t_replay * n_replay / n_read:.2f}  (>= 0.67: adds < 50%)")
        rounds = [(r[0][1] / r[2][1], r[1][1] / r[2][1]) for r in runs]
        print("per round (wall): " + ", ".join(f"{a:.2f}/{b:.2f}" for a, b in rounds))
        # CPU seconds of this process, all threads (sonarlab reads ahead and hashes in threads,
        # which wall time rewards and this does not): steadier on a busy machine.
        print(f"by CPU time: replay / bare {c_bare / c_replay * n_replay / n_bare:.2f}, ", end="")
        print(f"replay / read {c_read / c_replay * n_replay / n_read:.2f}")
    load_after = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"1-minute load average: {load_before:.2f} before, {load_after:.2f} after ({os.cpu_count()} CPUs)")


if __name__ == "__main__":
    main()

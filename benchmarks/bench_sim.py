"""Simulator speed: ten minutes of sonar at 20 Hz (12,000 pings x 1,000 samples) in under 10 s.

Usage: ``python benchmarks/bench_sim.py [--scenario survey] [--minutes 10] [--samples 1000]
[--repeat 3]``

Times :func:`sonarlab.sim.simulate` (geometry, echo synthesis, speckle, noise, quantization and
the truth table; open loop for ``survey`` and ``bottom-only``) and, for comparison, one
closed-loop ``straight`` run of the same length, which adds a bottom-only pass, scan-by-scan
synthesis and the criterion per scan. Prints wall and CPU seconds (best of ``--repeat``) and
pings per second.

``--agreement`` instead measures what the default criterion sees in simulated data: for each seed,
a bottom model fitted (``BottomModel.fit`` defaults) on a default ``bottom-only`` run of that seed
and ``sonarlab.replay.replay`` over a default ``survey`` run of seed + 100; the sign of eps is
compared with the truth side (scans with the pipe in view and off the axis). Prints the
agreement per seed and pooled, overall and for ``|pipe angle| >= 5`` degrees.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


T = TypeVar("T")


def timed(fn: Callable[[], T], repeat: int) -> tuple[float, float, T]:
    """Best wall and CPU seconds of ``repeat`` calls (at least one), and the last call's result."""
    best_wall, best_cpu = float("inf"), float("inf")
    for _ in range(max(1, repeat)):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        best_wall = min(best_wall, time.perf_counter() - w0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return best_wall, best_cpu, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--scenario", default="survey")
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--agreement", action="store_true", help="measure sign agreement instead")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--set", dest="settings", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    if args.agreement:
        agreement(args.seeds, args.settings)
        return

    from sonarlab.sim import simulate

    duration = 60.0 * args.minutes
    wall, cpu, run = timed(
        lambda: simulate(args.scenario, 0, duration_s=duration, n_samples=args.samples), args.repeat
    )
    n = len(run.pings)
    print(f"{args.scenario}: {n:,} pings x {args.samples:,} samples")
    print(f"  wall {wall:6.2f} s   cpu {cpu:6.2f} s   {n / wall:,.0f} pings/s   (target: < 10 s)")
    wall, cpu, run = timed(lambda: simulate("straight", 0, duration_s=duration, n_samples=args.samples), 1)
    n = len(run.pings)
    print(f"straight (closed loop, incl. a 120 s bottom-only pass): {n:,} pings")
    print(f"  wall {wall:6.2f} s   cpu {cpu:6.2f} s   {n / wall:,.0f} pings/s", end="   ")
    print(f"final |e_traj| {run.final_error_m:.3f} m")


def agreement(seeds: int, settings: list[str]) -> None:
    import math

    import numpy as np

    import sonarlab as sl
    from sonarlab.replay import replay
    from sonarlab.sim import parse_params, simulate

    params = parse_params("survey", dict(item.split("=", 1) for item in settings))
    print(f"survey and bottom-only with {params or 'the defaults'}")
    total = hits = far_total = far_hits = 0
    for seed in range(seeds):
        bottom = simulate("bottom-only", seed, **params)
        model = sl.BottomModel.fit(sl.assemble_scans(iter([bottom.pings])))
        run = simulate("survey", seed + 100, **params)
        res = replay(sl.assemble_scans(iter([run.pings])), model)
        joined = res.merge(run.truth, on="scan_index")
        sided = joined[joined["side"].isin(["left", "right"]) & joined["eps"].notna()]
        good = np.sign(sided["eps"].to_numpy()) == np.where(sided["side"] == "right", 1.0, -1.0)
        far = np.abs(sided["pipe_angle_rad"].to_numpy()) >= math.radians(5.0)
        total += len(sided)
        hits += int(good.sum())
        far_total += int(far.sum())
        far_hits += int(good[far].sum())
        print(f"seed {seed}: {int(good.sum())}/{len(sided)} = {good.mean():.3f}", end="  ")
        print(f"(|angle| >= 5 deg: {good[far].mean():.3f})")
    print(f"pooled: {hits}/{total} = {hits / total:.3f}", end="; ")
    print(f"|angle| >= 5 deg: {far_hits}/{far_total} = {far_hits / far_total:.3f}")


if __name__ == "__main__":
    main()

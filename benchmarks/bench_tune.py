"""Tuning speed: ``sonarlab.tune`` over 5 logs of 2,000 scans each, 200 configurations.

Usage: ``python benchmarks/bench_tune.py [--logs 5] [--scans 2000] [--budget 200] [--repeat 2]
[--data DIR]``

Simulates (once; kept in ``--data``, by default a folder in the system's temporary directory)
a bottom-only pass and ``--logs`` survey passes of ``--scans`` scans each (sonarlab's simulator,
the default sonar: a +-20 degree sector at 1 degree per ping, 40 pings per scan, 500 samples per
ping), every scan labelled with the simulator's truth. Then times, in rounds, the whole search
``sl.tune`` (the default space, ``--budget`` configurations): reading every log once with all
seven features of every ping, fitting each configuration's bottom model, eps for every scan and
configuration, and the scoring (folds by log, the board, nested cross-validation), and prints
each phase's wall and CPU time, the best round, and the machine's load average (the machine is
shared: the load says how much of it the benchmark had). For scale it also replays the logs
the plain way (``sl.fit_bottom`` + ``sl.replay`` per configuration) for ``--naive`` of the
configurations and extrapolates that to the budget.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd


def load() -> float:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


def make_data(folder: Path, n_logs: int, n_scans: int) -> tuple[Path, list[Path]]:
    import sonarlab as sl

    folder.mkdir(parents=True, exist_ok=True)
    bottom = folder / "bottom.mcap"
    if not bottom.exists():
        sl.sim.simulate("bottom-only", seed=1000, duration_s=120.0).write(bottom)
    logs = []
    for k in range(n_logs):
        path = folder / f"survey-{n_scans}-{k}.mcap"
        if not path.exists():
            t = time.perf_counter()
            # 2 s per scan at the default 20 pings/s and 40 steps per sweep
            run = sl.sim.simulate("survey", seed=k, duration_s=2.0 * n_scans + 0.05)
            run.write(path)
            print(f"simulated {path.name}: {len(run.pings):,} pings in {time.perf_counter() - t:.0f} s")
        logs.append(path)
    return bottom, logs


def truth(paths: list[Path]) -> pd.DataFrame:
    import sonarlab as sl

    frames = []
    for path in paths:
        t = sl.sim.truth_labels(path)
        t = t[t["kind"] == "pipe_angle"]
        frames.append(
            t.assign(
                log_sha256=sl.open_log(path).sha256(),
                side=np.where(t["pipe_angle_rad"] > 0, "right", "left"),
            )
        )
    out = pd.concat(frames, ignore_index=True)
    return out.assign(revision=np.arange(1, len(out) + 1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--logs", type=int, default=5)
    parser.add_argument("--scans", type=int, default=2000)
    parser.add_argument("--budget", type=int, default=200)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--naive", type=int, default=3, help="configurations replayed the plain way")
    parser.add_argument("--data", type=Path, default=Path(tempfile.gettempdir()) / "sonarlab-bench-tune")
    args = parser.parse_args()

    import sonarlab as sl
    from sonarlab.tune import candidates, select

    bottom_path, paths = make_data(args.data, args.logs, args.scans)
    labels = truth(paths)
    n_pings = sum(sl.open_log(p).info().n_pings for p in paths)
    print(f"{len(paths)} logs, {len(labels):,} labelled scans, {n_pings:,} pings x 500 samples")
    rounds = []
    for r in range(args.repeat):
        before = load()
        logs = [sl.open_log(p) for p in paths]
        t0, c0 = time.perf_counter(), time.process_time()
        cands = candidates(logs, sl.open_log(bottom_path), budget=args.budget)
        t1, c1 = time.perf_counter(), time.process_time()
        result = select(cands, labels)
        t2, c2 = time.perf_counter(), time.process_time()
        rounds.append((t1 - t0, c1 - c0, t2 - t1, c2 - c1, before, load()))
        print(
            f"round {r + 1}: candidates {t1 - t0:.1f} s wall ({c1 - c0:.1f} s CPU), "
            f"select {t2 - t1:.1f} s wall ({c2 - c1:.1f} s CPU), total {t2 - t0:.1f} s; "
            f"load {before:.2f} -> {load():.2f}"
        )
    best = min(rounds, key=lambda x: x[0] + x[2])
    print(
        f"{len(result.board)} configurations of {cands.space_size} in the space, "
        f"{len({(c.features, c.quantizer, c.n_symbols, c.half_angle_deg) for c in cands.configurations})} "
        f"bottom models"
    )
    print(f"best round: {best[0] + best[2]:.1f} s wall, {best[1] + best[3]:.1f} s CPU  (target < 120 s)")
    print(result.headline())

    # The plain way, for scale: fit_bottom + replay of every log, configuration by configuration.
    t0 = time.perf_counter()
    for c in cands.configurations[: args.naive]:
        model = sl.fit_bottom(
            sl.open_log(bottom_path),
            half_angle_rad=c.half_angle_rad,
            features=sl.FeatureSpec.from_dict({**cands.bottom["features"], "names": list(c.features)}),
            quantizer=c.quantizer,
            n_symbols=c.n_symbols,
            options=sl.CriterionOptions(divergence=c.divergence),
        )
        for p in paths:
            sl.replay(sl.open_log(p), model, half_angle_rad=c.half_angle_rad)
    per = (time.perf_counter() - t0) / max(1, args.naive)
    print(
        f"plain fit_bottom + replay: {per:.1f} s per configuration, ~{per * len(result.board) / 60:.0f} min "
        f"for {len(result.board)} (extrapolated from {args.naive})"
    )
    print(f"1-minute load average now {load():.2f} ({os.cpu_count()} CPUs, shared machine)")


if __name__ == "__main__":
    main()

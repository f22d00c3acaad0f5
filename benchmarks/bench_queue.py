"""Labels needed to tune: the committee order of ``label queue`` against a random order.

Usage: ``python benchmarks/bench_queue.py [--seeds 5] [--logs 3] [--scans 150] [--budget 100]
[--batch 10] [--start 10]``

For each seed, simulates a bottom-only pass and ``--logs`` survey passes of ``--scans`` scans
(sonarlab's simulator, the survey scenario: sway, fully developed speckle) made harder than the
scenario's defaults (``HARDER``: the pipe 60% buried, its echo weaker and more like the
seabed's, more noise), where the configurations differ widely (the script prints, per seed, the
best, median and default configuration's agreement), and whose per-scan truth is the oracle
annotator. The candidates (``--budget`` configurations of the default space, drawn with the
seed) are fitted and replayed once; the **best** is the configuration with the highest
agreement on every scan's truth, and a choice is good when its agreement on every scan is
within 2 points of the best's.

Two annotators then label ``--batch`` scans at a time, and after each batch ``tune`` chooses on
the labels so far:

- **random**: the evaluation order (``sonarlab label queue --purpose evaluation``: seeded,
  uniform, stratified over time) over all the logs;
- **committee**: the first ``--start`` scans of that same random order, then each batch the top
  of the tuning queue (``sonarlab label queue --tuned``: the committee of the current board's 5
  leading configurations, then the bootstrap interval of the chosen model's eps) over the scans
  not yet labelled.

A scan costs one label whatever its truth (a scan without the pipe in view is labelled
``absent`` and scores nothing). The figure per seed and order is the number of labels from which
``tune``'s choice stays good up to the last batch; the script prints them, their median, and the
saving. The machine's load is printed too (the timing is not the point, but it is shared).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path
from tempfile import TemporaryDirectory

import numpy as np
import pandas as pd

HARDER = {"burial": 0.6, "pipe_reflectivity": 110.0, "pipe_decay_m": 0.06, "noise_level": 4.0}
"""Survey parameters of the benchmark (the default survey is easy: there 10 random labels do)."""


def truth_frame(paths: list[Path]) -> pd.DataFrame:
    import sonarlab as sl

    frames = []
    for path in paths:
        t = sl.sim.truth_labels(path)
        frames.append(
            t.assign(
                log_sha256=sl.open_log(path).sha256(),
                side=[None if pd.isna(a) else ("right" if a > 0 else "left") for a in t["pipe_angle_rad"]],
            )
        )
    out = pd.concat(frames, ignore_index=True)
    return out.assign(revision=np.arange(1, len(out) + 1))


def pick(truth: pd.DataFrame, rows: pd.DataFrame) -> pd.Index:
    """Index of the truth labels of the queue rows (by log and the scan's bounds)."""
    found = []
    for sha, group in rows.groupby("log_sha256", sort=False):
        mine = truth[truth["log_sha256"] == sha]
        t = mine["t_ns"].to_numpy(np.int64)
        for start, end in zip(group["t_start_ns"], group["t_end_ns"], strict=True):
            hit = np.flatnonzero((t >= start) & (t <= end))
            if hit.size:
                found.append(mine.index[hit[0]])
    return pd.Index(found)


def run_seed(seed: int, args: argparse.Namespace, tmp: Path) -> tuple[int | None, int | None, int]:
    import sonarlab as sl
    from sonarlab.errors import ConfigError
    from sonarlab.labels.queue import evaluation_queue, tuning_queue
    from sonarlab.tune import candidates, select

    bottom = tmp / f"bottom-{seed}.mcap"
    sl.sim.simulate(
        "bottom-only", seed=1000 + seed, duration_s=90.0, noise_level=HARDER["noise_level"]
    ).write(bottom)
    paths = []
    for k in range(args.logs):
        path = tmp / f"survey-{seed}-{k}.mcap"
        sl.sim.simulate("survey", seed=100 * seed + k, duration_s=2.0 * args.scans + 0.05, **HARDER).write(
            path
        )
        paths.append(path)
    logs = [sl.open_log(p) for p in paths]
    truth = truth_frame(paths)
    cands = candidates(logs, sl.open_log(bottom), budget=args.budget, seed=seed)
    board = select(cands, truth).board
    oracle = board.set_index("configuration")["agreement"]
    best = float(oracle.max())
    default = board.loc[board["default"], "agreement"]
    print(
        f"seed {seed}: on every scan, best {100 * best:.1f}%, median {100 * oracle.median():.1f}%, default "
        f"{100 * float(default.iloc[0]) if len(default) else float('nan'):.1f}%; "
        f"{int((oracle >= best - 0.02).sum())} of {len(oracle)} within 2 points of the best",
        flush=True,
    )

    def good(labels: pd.DataFrame) -> bool:
        try:
            chosen = select(cands, labels).chosen.name
        except ConfigError:  # too few labels with a side yet
            return False
        return bool(oracle[chosen] >= best - 0.02)

    order = evaluation_queue(logs, seed=seed)
    random_rows = pick(truth, order)
    total = len(random_rows)
    steps = list(range(args.batch, total + 1, args.batch))
    if steps[-1] != total:
        steps.append(total)

    random_good = [good(truth.loc[random_rows[:n]]) for n in steps]

    labelled = list(random_rows[: args.start])
    taken = set(labelled)
    committee_good = []
    for n in steps:
        while len(labelled) < n:
            labels = truth.loc[labelled]
            try:
                result = select(cands, labels)
            except ConfigError:  # too few labels with a side for a board: go on at random
                result = None
            nxt: list[int] = []
            if result is not None:
                queue = tuning_queue(
                    logs,
                    result.model,
                    committee=result.committee,
                    half_angle_rad=result.chosen.half_angle_rad,
                    labels=labels,
                    bootstrap=100,
                    seed=seed,
                )
                nxt = [i for i in pick(truth, queue) if i not in taken]
            if not nxt:
                nxt = [i for i in random_rows if i not in taken]
            for i in nxt[: n - len(labelled)]:
                labelled.append(i)
                taken.add(i)
        committee_good.append(good(truth.loc[labelled[:n]]))

    def needed(flags: list[bool]) -> int | None:
        # the fewest labels from which the choice stays good
        for i in range(len(flags)):
            if all(flags[i:]):
                return steps[i]
        return None

    return needed(random_good), needed(committee_good), total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--logs", type=int, default=3)
    parser.add_argument("--scans", type=int, default=150)
    parser.add_argument("--budget", type=int, default=100)
    parser.add_argument("--batch", type=int, default=10)
    parser.add_argument("--start", type=int, default=10)
    args = parser.parse_args()
    before = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    t0 = time.perf_counter()
    rows = []
    with TemporaryDirectory() as tmp:
        for seed in range(args.seeds):
            r, c, total = run_seed(seed, args, Path(tmp))
            rows.append((seed, r, c, total))
            print(f"seed {seed}: labels needed  random {r}  committee {c}  (of {total} scans)", flush=True)
    rand = [r for _, r, _, t in rows]
    comm = [c for _, _, c, t in rows]
    total = rows[0][3]

    def med(values: list[int | None]) -> float:
        return float(np.median([total if v is None else v for v in values]))

    print(f"median labels needed: random {med(rand):.0f}, committee {med(comm):.0f} (of {total} scans)")
    if med(rand) > 0:
        print(f"saving of the committee order: {100 * (1 - med(comm) / med(rand)):.0f}% of the labels")
    after = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"{time.perf_counter() - t0:.0f} s; 1-minute load average {before:.2f} before, {after:.2f} after "
        f"({os.cpu_count()} CPUs, shared machine)"
    )


if __name__ == "__main__":
    main()

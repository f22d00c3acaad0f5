"""The annotator: how close the snap comes to the truth, and the memory of a long session.

Usage::

    python benchmarks/bench_annotate.py snap              # the demo survey (sonarlab demo's)
    python benchmarks/bench_annotate.py memory --scans 1000

``snap``: the demo's survey pass (``simulate("survey", seed=1)``, as ``sonarlab demo`` makes it,
written as MCAP and read back through the annotator's :class:`ScanIndex`). In every scan where
the simulator says the pipe is in view, clicks are placed at the true pipe centre's angle plus
offsets of -1.5 .. +1.5 degrees, at the range of the pipe's top (from the truth: the vehicle's
altitude and the pipe's lateral offset) plus or minus 5 cm, and snapped as the annotator snaps
them. A click counts when the snapped angle lies within one ping's angular step (the scan's
median) of the true centre. Prints, for each offset, the share of scans where it does, and the
same for the clicks left where they were placed (no snap).

``memory``: a survey of ``--scans`` scans (the demo's settings, longer), written as MCAP; then,
each in a fresh process, the peak resident memory of (a) holding every scan in memory, as the
annotator did before (``list(assemble_scans(log.pings()))``), and (b) the annotator's index
(:meth:`ScanIndex.build`) with a session walking every scan (or the first ``--walk`` of them)
through the window (drawn with Agg, redrawn for each scan) in random order. Prints the peak RSS
above the process's RSS after imports, and the times. The machine is shared: repeat the run and
compare within one run.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

OFFSETS_DEG = (-1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5)
RANGE_OFFSETS_M = (-0.05, 0.05)


def pipe_top_range(run: object, row: object) -> float:
    """Range from the sonar to the top of the pipe at the scan's middle (flat seabed), m."""
    import numpy as np

    params = run.params  # type: ignore[attr-defined]
    track = run.track  # type: ignore[attr-defined]
    radius = float(params["pipe_diameter_m"]) / 2
    axis_height = radius * (1 - 2 * float(params["burial"]))
    middle = (int(row["t_start_ns"]) + int(row["t_end_ns"])) // 2  # type: ignore[index]
    altitude = float(track["altitude_m"].iloc[int(np.searchsorted(track["t_ns"], middle))])
    return math.hypot(float(row["lateral_offset_m"]), altitude - axis_height) - radius  # type: ignore[index]


def bench_snap(folder: Path) -> None:
    from sonarlab.demo import DEMO_SEEDS
    from sonarlab.io import open_log
    from sonarlab.labels.echo import snap
    from sonarlab.labels.scanindex import ScanIndex
    from sonarlab.sim import simulate

    run = simulate("survey", seed=DEMO_SEEDS["survey"])
    path = folder / "survey.mcap"
    run.write(path)
    truth = run.truth
    hits = dict.fromkeys(OFFSETS_DEG, 0)
    plain = dict.fromkeys(OFFSETS_DEG, 0)
    clicks_ok = clicks = 0
    n = 0
    t_snap = 0.0
    with ScanIndex.build(open_log(path)) as index:
        assert len(index) == len(truth), "the scans the annotator finds are the simulator's"
        for k, row in truth.iterrows():
            if not row["pipe_visible"]:
                continue
            n += 1
            scan, step = index[int(k)], index.summaries[int(k)].angle_step_rad  # type: ignore[call-overload]
            true = float(row["pipe_angle_rad"])
            r = pipe_top_range(run, row)
            for off in OFFSETS_DEG:
                click = true + math.radians(off)
                all_ok = True
                for dr in RANGE_OFFSETS_M:
                    t = time.perf_counter()
                    snapped = snap(scan, click, r + dr)
                    t_snap += time.perf_counter() - t
                    ok = snapped is not None and abs(snapped.angle_rad - true) <= step
                    clicks += 1
                    clicks_ok += ok
                    all_ok &= ok
                hits[off] += all_ok
                plain[off] += abs(click - true) <= step + 1e-12  # exactly one step counts
    seed = DEMO_SEEDS["survey"]
    print(f"demo survey (simulate('survey', seed={seed})): {len(truth)} scans, pipe in view in {n}")
    print("click offset from the true centre   snapped within one step   placed as clicked")
    for off in OFFSETS_DEG:
        print(f"  {off:+5.1f} deg{'':26}{hits[off] / n:6.1%}{'':18}{plain[off] / n:6.1%}")
    worst = min(hits.values()) / n
    print(f"every click (offsets x ranges {RANGE_OFFSETS_M} m): {clicks_ok / clicks:.1%} of {clicks}")
    print(f"worst offset: {worst:.1%} of the scans (needed: 80%)")
    print(f"snap: {t_snap / clicks * 1e3:.2f} ms per click")


def measure(mode: str, path: Path, walk: int | None = None) -> dict[str, float]:
    """Run in a fresh process: peak RSS (MiB) above the RSS after imports, and seconds."""
    import resource

    import matplotlib as mpl

    mpl.use("Agg")
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from sonarlab.io import open_log
    from sonarlab.labels import LabelStore
    from sonarlab.labels.annotate import Annotator
    from sonarlab.labels.order import scan_order
    from sonarlab.labels.scanindex import ScanIndex
    from sonarlab.labels.window import AnnotatorWindow
    from sonarlab.scans import assemble_scans

    def rss_mib() -> float:
        with Path("/proc/self/status").open() as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
        return math.nan

    base = rss_mib()
    log = open_log(path)
    t = time.perf_counter()
    out: dict[str, float] = {}
    if mode == "in-memory":
        scans = list(assemble_scans(log.pings()))
        out["load_s"] = time.perf_counter() - t
        out["n_scans"] = len(scans)
        total = 0.0
        for scan in scans:
            total += float(np.nanmax(scan.pings.intensities))
        out["held_mib"] = sum(s.pings.intensities.nbytes for s in scans) / 2**20
    else:
        index = ScanIndex.build(log)
        out["load_s"] = time.perf_counter() - t
        out["n_scans"] = len(index)
        spill = index.spill_path
        out["spill_mib"] = (spill.stat().st_size if spill else 0) / 2**20
        order = scan_order(index, "random", seed=0).positions[:walk]
        with tempfile.TemporaryDirectory() as folder, LabelStore(Path(folder) / "labels.db") as store:
            ann = Annotator(store, index, log.sha256(), order=order)
            fig = Figure(figsize=(14, 10), dpi=100)
            FigureCanvasAgg(fig)
            window = AnnotatorWindow(ann, figure=fig)
            t = time.perf_counter()
            out["walked"] = len(order)
            for i in range(len(order)):
                ann.position = i
                window.redraw()
                if i % 100 == 0:
                    fig.canvas.draw()  # a real draw now and then: the renderer's memory counts
                if i % 10 == 0:
                    ann.key("a")  # marks too: the labels the session reads grow
            out["walk_s"] = time.perf_counter() - t
        index.close()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    out["peak_above_imports_mib"] = peak - base
    return out


def bench_memory(folder: Path, n_scans: int, walk: int | None) -> None:
    from sonarlab.demo import DEMO_SEEDS
    from sonarlab.sim import simulate

    path = folder / f"survey-{n_scans}.mcap"
    run = simulate("survey", seed=DEMO_SEEDS["survey"], duration_s=2.0 * n_scans)
    run.write(path)
    size = path.stat().st_size / 2**20
    print(
        f"survey of {len(run.truth)} scans ({len(run.pings):,} pings of 500 samples) -> {size:.1f} MiB MCAP"
    )
    for mode in ("in-memory", "index"):
        command = [sys.executable, __file__, "_measure", mode, str(path)]
        if walk is not None:
            command += ["--walk", str(walk)]
        result = subprocess.run(command, capture_output=True, text=True, check=True)
        figures = json.loads(result.stdout.strip().splitlines()[-1])
        what = {
            "in-memory": "every scan held (before)",
            "index": "ScanIndex + a session walking every scan",
        }[mode]
        extra = (
            f"held intensities {figures['held_mib']:.0f} MiB"
            if mode == "in-memory"
            else f"spill file {figures['spill_mib']:.0f} MiB, walk of {figures['walked']:.0f} scans "
            f"{figures['walk_s']:.1f} s ({figures['walk_s'] / figures['walked'] * 1e3:.0f} ms a scan)"
        )
        print(
            f"  {what:<42} peak RSS +{figures['peak_above_imports_mib']:6.0f} MiB"
            f"  load {figures['load_s']:5.1f} s  {extra}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="what", required=True)
    sub.add_parser("snap")
    mem = sub.add_parser("memory")
    mem.add_argument("--scans", type=int, default=1000)
    mem.add_argument("--walk", type=int, help="Scans the session walks through (default: all).")
    inner = sub.add_parser("_measure")
    inner.add_argument("mode")
    inner.add_argument("path", type=Path)
    inner.add_argument("--walk", type=int)
    args = parser.parse_args()
    if args.what == "_measure":
        print(json.dumps(measure(args.mode, args.path, args.walk)))
        return
    with tempfile.TemporaryDirectory() as folder:
        if args.what == "snap":
            bench_snap(Path(folder))
        else:
            bench_memory(Path(folder), args.scans, args.walk)


if __name__ == "__main__":
    main()

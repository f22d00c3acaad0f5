"""MCAP reading throughput against the mcap library's own iteration, and memory as logs grow.

Usage: ``python benchmarks/bench_mcap.py [--pings 100000] [--samples 1200] [--repeat 3]``

Writes a ROS2 ``ping360_sonar_msgs/msg/SonarEcho`` MCAP (zstd chunks, by
:func:`sonarlab.io.mcap.write_mcap`) into a temporary folder, then in the same run times

(a) ``mcap.reader.make_reader(f).iter_messages()`` with no decoding at all,
(b) ``sonarlab.open_log(path).pings()``: the decoded PingBatch stream,
(c) for reference, ``mcap_ros2`` decoding message by message (on the first 10,000 messages),

and prints pings/s for each and the ratio (b)/(a), whose target is 3.0 or more. The same is done
for ``marine_acoustic_msgs/msg/RawSonarImage`` unless ``--no-raw-image``. Finally each of two
log lengths is read in a fresh process and its peak resident set size printed (``VmHWM``, see
:func:`peak_rss_mb`): streaming means it stays about flat when the log is four times longer.
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

T0_NS = 1_780_308_000_000_000_000


def pings(n_pings: int, n_samples: int, block: int = 5000) -> Iterator[object]:
    """A Ping360-like sector sweep with echo-shaped 8-bit profiles (compressible like real ones)."""
    from sonarlab.types import PingBatch

    rng = np.random.default_rng(0)
    r = np.arange(n_samples)
    for start in range(0, n_pings, block):
        n = min(block, n_pings - start)
        idx = np.arange(start, start + n)
        raw = (160 + np.abs((idx % 160) - 80)).astype(float)
        bottom = 400 + 200 * np.cos(np.radians((raw - 200) * 0.9))[:, None]
        profile = 200 * np.exp(-(((r[None, :] - bottom) / 40) ** 2)) + rng.exponential(6, (n, n_samples))
        yield PingBatch(
            t_ns=T0_NS + idx * 20_000_000,
            raw_angle=raw,
            angle_rad=np.zeros(n),
            range_start_m=np.zeros(n, np.float32),
            range_step_m=np.full(n, 50.0 / n_samples, np.float32),
            n_samples=np.full(n, n_samples, np.int32),
            intensities=np.clip(np.round(profile), 0, 255).astype(np.float32),
            raw_angle_unit="grad",
            gain=np.ones(n, np.float32),
            frequency_hz=np.full(n, 750_000.0, np.float32),
        )


def make_log(path: Path, n_pings: int, n_samples: int, message: str) -> None:
    from sonarlab.io.mcap import write_mcap

    write_mcap(path, pings(n_pings, n_samples), message=message, compression="zstd")  # type: ignore[arg-type]


def bare(path: Path) -> int:
    from mcap.reader import make_reader

    n = 0
    with path.open("rb") as f:
        for _ in make_reader(f).iter_messages():
            n += 1
    return n


def decoded(path: Path) -> int:
    import sonarlab as sl

    n = 0
    for batch in sl.open_log(path).pings():
        n += len(batch)
    return n


def ros2_decoded(path: Path, limit: int) -> int:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    n = 0
    with path.open("rb") as f:
        for _ in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            n += 1
            if n >= limit:
                break
    return n


def best(fn: object, repeat: int, *args: object) -> tuple[int, float]:
    count, wall, _cpu = timed(fn, repeat, *args)
    return count, wall


def timed(fn: object, repeat: int, *args: object) -> tuple[int, float, float]:
    """Count returned, and the best wall-clock and CPU (this process) seconds of ``repeat`` runs."""
    walls, cpus, count = [], [], 0
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        count = fn(*args)  # type: ignore[operator]
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return count, min(walls), min(cpus)


def peak_rss_mb() -> float:
    """This process's peak resident set size in MB.

    ``VmHWM`` from ``/proc/self/status`` where there is one: Linux carries ``ru_maxrss`` over an
    ``exec`` from the parent (here the benchmark, holding a large log), so a fresh child's
    ``ru_maxrss`` can report its parent's peak; ``VmHWM`` belongs to the new process alone.
    """
    status = Path("/proc/self/status")
    if status.exists():
        for line in status.read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def child(path: str) -> None:
    import mcap.reader  # noqa: F401 - imported before the baseline, as a read needs it
    import rosbags.typesys  # noqa: F401

    import sonarlab  # noqa: F401

    base_mb = peak_rss_mb()
    t0 = time.perf_counter()
    n = decoded(Path(path))
    dt = time.perf_counter() - t0
    print(f"{n} {dt} {peak_rss_mb()} {base_mb}")


def compare(tmp: Path, n_pings: int, n_samples: int, message: str, repeat: int) -> None:
    path = tmp / f"{message}-{n_pings}.mcap"
    t0 = time.perf_counter()
    make_log(path, n_pings, n_samples, message)
    print(
        f"\n{message}: {n_pings} pings x {n_samples} samples, {path.stat().st_size / 1e6:.0f} MB "
        f"(written in {time.perf_counter() - t0:.1f} s)"
    )
    # (a) and (b) alternate, so that a busy machine slows both alike; the best of each is kept.
    t_bare, t_ours, c_bare, c_ours, ratios = [], [], [], [], []
    for _ in range(repeat):
        n_bare, dt_bare, cpu_bare = timed(bare, 1, path)
        n_ours, dt_ours, cpu_ours = timed(decoded, 1, path)
        assert n_bare == n_ours == n_pings, (n_bare, n_ours)
        t_bare.append(dt_bare)
        t_ours.append(dt_ours)
        c_bare.append(cpu_bare)
        c_ours.append(cpu_ours)
        ratios.append(dt_bare / dt_ours)
    limit = min(10_000, n_pings)
    n_ros2, t_ros2 = best(ros2_decoded, 1, path, limit)
    rate_bare, rate_ours, rate_ros2 = n_pings / min(t_bare), n_pings / min(t_ours), n_ros2 / t_ros2
    print(f"  (a) mcap iter_messages, no decoding : {rate_bare:>10,.0f} pings/s ({min(t_bare):.2f} s)")
    print(f"  (b) sonarlab pings(), decoded       : {rate_ours:>10,.0f} pings/s ({min(t_ours):.2f} s)")
    print(f"  (c) mcap_ros2 decoding per message  : {rate_ros2:>10,.0f} pings/s (first {n_ros2})")
    ratio, reference = rate_ours / rate_bare, rate_ros2 / rate_bare
    rounds = ", ".join(f"{r:.2f}" for r in ratios)
    print(f"  ratio (b)/(a) = {ratio:.2f} (target >= 3.0); per round: {rounds};  (c)/(a) = {reference:.2f}")
    # CPU seconds of this process: less disturbed than wall-clock time on a shared machine.
    print(
        f"  ratio by CPU time = {min(c_bare) / min(c_ours):.2f} ({min(c_bare):.2f} s / {min(c_ours):.2f} s)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--pings", type=int, default=100_000)
    parser.add_argument("--samples", type=int, default=1200)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--rss-pings", type=int, nargs=2, default=[25_000, 100_000])
    parser.add_argument("--no-raw-image", action="store_true")
    parser.add_argument("--child")
    args = parser.parse_args()
    if args.child:
        child(args.child)
        return
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        compare(tmp, args.pings, args.samples, "sonar_echo", args.repeat)
        if not args.no_raw_image:
            compare(tmp, args.pings, args.samples, "raw_sonar_image", args.repeat)
        print(f"\npeak RSS of a sonarlab read in a fresh process (sonar_echo, {args.samples} samples):")
        print(f"{'pings':>8} {'MB':>7} {'s':>6} {'pings/s':>10} {'peak RSS MB':>12} {'after imports':>14}")
        for n_pings in args.rss_pings:
            path = tmp / f"sonar_echo-{n_pings}.mcap"
            if not path.exists():
                make_log(path, n_pings, args.samples, "sonar_echo")
            out = subprocess.run(
                [sys.executable, __file__, "--child", str(path)],
                check=True,
                capture_output=True,
                text=True,
            )
            n, dt, rss, base = out.stdout.split()
            print(
                f"{int(n):>8} {path.stat().st_size / 1e6:>7.0f} {float(dt):>6.2f} "
                f"{int(n) / float(dt):>10,.0f} {float(rss):>12.0f} {float(base):>14.0f}"
            )


if __name__ == "__main__":
    main()

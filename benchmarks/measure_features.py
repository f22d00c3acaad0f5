"""Measure profile features, smoothing, quantizers and L for the tracking criterion.

Usage: ``python benchmarks/measure_features.py [--scans 500] [--seed 7] [--timing-pings 100000]``
(``--quick`` for a fast smoke run with fewer scans; ``--no-timing`` to skip the timing lines,
``--timing-only`` for them alone).

Prints the figures quoted in ``docs/criterion.md``, from two synthetic echo models that owe
nothing to ``sonarlab.sim``:

- ``fixture``: the echo model of ``data_fixtures/make_fixtures.py`` (a 0.2 m pipe proud on a flat
  seabed 2 m below; Rayleigh speckle; 200 samples of 3.5 cm). Pipe peaks are stronger than
  seabed peaks there.
- ``buried``: written here: a 0.3 m pipe one third buried, 2.5 m below; pipe and seabed echo
  amplitudes log-normal with *overlapping* distributions (the seabed median is brighter below
  the sonar than the pipe's), saturation at 255 (flat tops), gamma speckle correlated over
  three samples, a near-field ringdown, a grazing-angle broadening of the seabed echo and a
  wall echo 6 cm behind the pipe's front; 500 samples of 1 cm.

For each model the bottom model is fitted on 40 seabed-only scans of 80 pings (pipe far away),
then evaluated on ``--scans`` scans whose pipe lies at an angle drawn uniformly in +-20 degrees
(sector +-30 degrees, ``n`` pings per half-scan). *Sign agreement* is the share of scans where
the sign of eps equals the known pipe side (a NaN eps counts as a miss).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "data_fixtures"))

from make_fixtures import ALTITUDE_M, PIPE_RADIUS_M, echoes  # noqa: E402

from sonarlab.criterion import BottomModel, CriterionOptions, divergence  # noqa: E402
from sonarlab.features import FEATURE_NAMES, FeatureSpec, compute_features  # noqa: E402
from sonarlab.quantize import Quantizer, VectorQuantizer, make_quantizer  # noqa: E402
from sonarlab.types import PingBatch, Scan  # noqa: E402

FloatArray = npt.NDArray[np.float64]
HALF_SECTOR = math.radians(30.0)
PIPE_SPREAD = math.radians(20.0)
TRAIN_SCANS, TRAIN_HALF = 40, 40


# -- echo models -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Shape:
    """Echo parameters of the ``buried`` family of models (lengths in metres)."""

    pipe_rise: float = 0.006
    pipe_decay: float = 0.015
    wall: float = 0.35  # relative amplitude of the pipe's back-wall echo, 6 cm behind its front
    bed_rise: float = 0.03
    bed_decay: float = 0.18
    pipe_amp: float = 130.0  # median amplitudes (log-normal, sigma 0.5)
    bed_amp: float = 150.0


@dataclass(frozen=True)
class Model:
    name: str
    n_samples: int
    step_m: float
    altitude_m: float
    shape: Shape | None = None  # None: the fixture model

    def pings(
        self, angle: FloatArray, pipe_y: FloatArray, rng: np.random.Generator
    ) -> tuple[PingBatch, FloatArray]:
        if self.shape is None:
            inten = echoes(angle, pipe_y, self.n_samples, self.step_m, rng)
            on_pipe = _hits(angle, pipe_y, ALTITUDE_M - PIPE_RADIUS_M, PIPE_RADIUS_M, ALTITUDE_M)
        else:
            inten, on_pipe = buried_echoes(angle, pipe_y, self.n_samples, self.step_m, rng, self.shape)
        n = angle.shape[0]
        batch = PingBatch(
            t_ns=np.arange(n, dtype=np.int64) * 50_000_000,
            raw_angle=angle,
            angle_rad=angle,
            range_start_m=np.zeros(n, np.float32),
            range_step_m=np.full(n, self.step_m, np.float32),
            n_samples=np.full(n, self.n_samples, np.int32),
            intensities=inten,
        )
        return batch, on_pipe.astype(np.float64)


MODELS = (
    Model("fixture", 200, 7.0 / 200, ALTITUDE_M),
    Model("buried", 500, 0.01, 2.5, Shape()),
    # A harder case: a coated pipe whose echo is only a little sharper than the seabed's.
    Model("subtle", 500, 0.01, 2.5, Shape(pipe_rise=0.015, pipe_decay=0.06, wall=0.0, bed_decay=0.12)),
)

BURIED_R, BURIED_H, BURIED_SINK = 0.15, 2.5, 0.05


def _hits(
    angle: FloatArray, y: FloatArray, cz: float, radius: float, altitude: float
) -> npt.NDArray[np.bool_]:
    """Rays that meet the pipe's circle (centre (y, cz) below the sonar) before the seabed."""
    down, side = np.cos(angle), np.sin(angle)
    b = side * y + down * cz
    disc = b**2 - (y**2 + cz**2 - radius**2)
    r_pipe = b - np.sqrt(np.maximum(disc, 0.0))
    r_bed = altitude / np.maximum(down, 0.05)
    return (disc >= 0) & (down > 0.05) & (r_pipe < r_bed)


def buried_echoes(
    angle: FloatArray,
    pipe_y: FloatArray,
    n_samples: int,
    step_m: float,
    rng: np.random.Generator,
    shape: Shape,
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.bool_]]:
    """The ``buried`` family: 8-bit profiles and whether each ray returns from the pipe."""
    n = angle.shape[0]
    r = ((np.arange(n_samples) + 0.5) * step_m)[None, :]
    down = np.cos(angle)
    on_pipe = _hits(angle, pipe_y, BURIED_H + BURIED_SINK, BURIED_R, BURIED_H)
    side = np.sin(angle)
    cz = BURIED_H + BURIED_SINK
    b = side * pipe_y + down * cz
    r_pipe = b - np.sqrt(np.maximum(b**2 - (pipe_y**2 + cz**2 - BURIED_R**2), 0.0))
    r_bed = BURIED_H / np.maximum(down, 0.05)
    r0 = np.where(on_pipe, r_pipe, r_bed)[:, None]
    amp_pipe = np.exp(rng.normal(math.log(shape.pipe_amp), 0.5, n))
    amp_bed = np.exp(rng.normal(math.log(shape.bed_amp), 0.5, n)) * down**3
    amp = np.where(on_pipe, amp_pipe, amp_bed)[:, None]
    rise = np.where(on_pipe, shape.pipe_rise, shape.bed_rise / np.maximum(down, 0.3))[:, None]
    dr = r - r0
    pipe_shape = np.where(dr < 0, np.exp(-0.5 * (dr / rise) ** 2), np.exp(-dr / shape.pipe_decay))
    pipe_shape += shape.wall * np.exp(-0.5 * ((dr - 0.06) / 0.01) ** 2)
    bed_shape = np.where(dr < 0, np.exp(-0.5 * (dr / rise) ** 2), np.exp(-dr / shape.bed_decay))
    profile = np.where(on_pipe[:, None], pipe_shape, bed_shape)
    speckle = rng.gamma(1.5, 1 / 1.5, size=(n, n_samples + 2))
    speckle = 0.25 * speckle[:, :-2] + 0.5 * speckle[:, 1:-1] + 0.25 * speckle[:, 2:]
    ringdown = 220.0 * np.exp(-r / 0.07)
    noise = rng.gamma(2.0, 2.5, size=(n, n_samples))
    values = amp * profile * speckle + ringdown + noise
    return np.clip(np.round(values), 0, 255).astype(np.float32), on_pipe


# -- scenario ---------------------------------------------------------------------------------


def half_angles(n_half: int) -> FloatArray:
    """A sweep of the +-30 degree sector with ``n_half`` pings per half (none on the axis)."""
    return (np.arange(2 * n_half) - n_half + 0.5) * HALF_SECTOR / n_half


@dataclass
class Data:
    batch: PingBatch
    on_pipe: FloatArray
    scan_id: npt.NDArray[np.int64]
    side: FloatArray  # per scan: +1 / -1, the known pipe side
    pipe_angle: FloatArray  # per scan


def make_data(model: Model, n_scans: int, n_half: int, rng: np.random.Generator, *, pipe: bool) -> Data:
    a = half_angles(n_half)
    phi = rng.uniform(-PIPE_SPREAD, PIPE_SPREAD, n_scans) if pipe else np.full(n_scans, math.pi / 3)
    y = model.altitude_m * np.tan(phi) if pipe else np.full(n_scans, 1e3)
    angle = np.tile(a, n_scans)
    pipe_y = np.repeat(y, a.size)
    batch, on_pipe = model.pings(angle, pipe_y, rng)
    return Data(batch, on_pipe, np.repeat(np.arange(n_scans), a.size), np.sign(phi), phi)


def as_scans(data: Data) -> list[Scan]:
    scans = []
    for k in range(int(data.scan_id.max()) + 1):
        idx = np.flatnonzero(data.scan_id == k)
        pings = data.batch.take(idx)
        scans.append(Scan(k, int(pings.t_ns[0]), int(pings.t_ns[-1]), pings, 1, True))
    return scans


def eps_per_scan(symbols: npt.NDArray[np.int64], data: Data, p1: FloatArray, n_symbols: int) -> FloatArray:
    """eps (eq. 6, KL) of every scan at once: counts by (scan, half, symbol), then D."""
    n_scans = int(data.scan_id.max()) + 1
    pos = data.batch.angle_rad > 0
    key = (data.scan_id * 2 + pos) * n_symbols + symbols
    counts = np.bincount(key, minlength=n_scans * 2 * n_symbols).reshape(n_scans, 2, n_symbols)
    v = counts / counts.sum(axis=2, keepdims=True)
    d = divergence(v, p1, "kl")
    return d[:, 1] - d[:, 0]


def agreement(eps: FloatArray, data: Data, min_angle: float = 0.0) -> float:
    keep = np.abs(data.pipe_angle) >= min_angle
    return float(np.mean(np.sign(eps[keep]) == data.side[keep]))


# -- experiments ------------------------------------------------------------------------------


SMOOTHINGS: dict[str, FeatureSpec] = {
    "none": FeatureSpec(names=FEATURE_NAMES),
    "gauss 1cm": FeatureSpec(names=FEATURE_NAMES, smoothing="gaussian", smoothing_m=0.01),
    "gauss 2cm": FeatureSpec(names=FEATURE_NAMES, smoothing="gaussian", smoothing_m=0.02),
    "boxcar 5cm": FeatureSpec(names=FEATURE_NAMES, smoothing="boxcar", smoothing_m=0.05),
}
WINDOWS_M = (0.25, 0.5, 1.0)
FEATURE_SETS: dict[str, tuple[str, ...]] = {
    "peak": ("peak",),
    "energy": ("energy",),
    "ewidth": ("ewidth",),
    "kurtosis": ("kurtosis",),
    "width,decay,kurtosis": ("width", "decay", "kurtosis"),
    "width,decay,centroid": ("width", "decay", "centroid"),
    "ewidth,kurtosis": ("ewidth", "kurtosis"),
    "ewidth,decay,kurtosis": ("ewidth", "decay", "kurtosis"),
    "5 shape (no peak)": ("width", "energy", "decay", "centroid", "kurtosis"),
    "all 7": FEATURE_NAMES,
}


def _vq(outlier: float | None) -> Callable[[int], Quantizer]:
    return lambda k: VectorQuantizer(k, seed=0, outlier_quantile=outlier)


QUANTIZERS: dict[str, Callable[[int], Quantizer]] = {
    "uniform": lambda k: make_quantizer("uniform", k),
    "quantile": lambda k: make_quantizer("quantile", k),
    "vq (k-means)": _vq(None),
    "vq + outlier 0.995": _vq(0.995),
}
OUTLIER_QUANTILES = (None, 0.95, 0.98, 0.99, 0.995, 0.998)
DEFAULT_NAMES = FeatureSpec().names
DEFAULT_L = VectorQuantizer().n_symbols
DEFAULT_Q = "vq + outlier 0.995"
HALVES = (10, 20, 40)


def auc(score: FloatArray, label: FloatArray) -> float:
    """P(score of a pipe ping > score of a seabed ping) (Mann-Whitney, ties count half)."""
    order = np.argsort(score, kind="stable")
    s = score[order]
    ranks = np.empty(s.size)
    # average ranks over ties
    _, start, counts = np.unique(s, return_index=True, return_counts=True)
    avg = start + (counts - 1) / 2.0 + 1.0
    ranks[order] = np.repeat(avg, counts)
    pos = label > 0.5
    n_pos, n_neg = int(pos.sum()), int((~pos).sum())
    return float((ranks[pos].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


@dataclass
class Prepared:
    train_x: dict[str, FloatArray]  # by variant (smoothing or window)
    test: dict[int, tuple[Data, dict[str, FloatArray]]]  # by n_half: data, features by variant


def variants() -> dict[str, FeatureSpec]:
    out = dict(SMOOTHINGS)
    for w in WINDOWS_M:
        out[f"window {w:g} m"] = FeatureSpec(names=FEATURE_NAMES, window_m=w)
    return out


def prepare(model: Model, n_scans: int, seed: int) -> Prepared:
    rng = np.random.default_rng(seed)
    train = make_data(model, TRAIN_SCANS, TRAIN_HALF, rng, pipe=False)
    specs = {k: s.resolve(train.batch) for k, s in variants().items()}
    train_x = {k: compute_features(train.batch, s) for k, s in specs.items()}
    test = {}
    for n_half in HALVES:
        data = make_data(model, n_scans, n_half, rng, pipe=True)
        test[n_half] = (data, {k: compute_features(data.batch, s) for k, s in specs.items()})
    return Prepared(train_x, test)


def run_config(
    prep: Prepared,
    variant: str,
    names: tuple[str, ...],
    quantizer: Callable[[int], Quantizer],
    n_symbols: int,
    n_half: int,
) -> tuple[float, float]:
    """Sign agreement (all scans, scans with |pipe angle| >= 5 degrees) of one configuration."""
    cols = [FEATURE_NAMES.index(n) for n in names]  # type: ignore[arg-type]
    q = quantizer(n_symbols)
    train_sym = q.fit_transform(prep.train_x[variant][:, cols])
    counts = np.bincount(train_sym, minlength=n_symbols)
    p1 = (counts + 0.5) / (counts.sum() + 0.5 * n_symbols)
    data, feats = prep.test[n_half]
    eps = eps_per_scan(q.transform(feats[variant][:, cols]), data, p1, n_symbols)
    return agreement(eps, data), agreement(eps, data, math.radians(5.0))


def check_against_library(model: Model, seed: int) -> None:
    """The fast path above equals BottomModel.fit + evaluate_scan (checked on a few scans)."""
    rng = np.random.default_rng(seed)
    train = make_data(model, 10, TRAIN_HALF, rng, pipe=False)
    test = make_data(model, 20, 20, rng, pipe=True)
    bm = BottomModel.fit(as_scans(train))
    eps_lib = np.array([bm.evaluate_scan(s, CriterionOptions(min_pings=1)).eps for s in as_scans(test)])
    x = compute_features(test.batch, bm.features)
    eps_fast = eps_per_scan(bm.quantizer.transform(x), test, bm.p1, bm.n_symbols)
    assert np.allclose(eps_lib, eps_fast, rtol=0, atol=1e-12), (eps_lib, eps_fast)


def sharp_vs_broad(seed: int) -> list[str]:
    """Sharp and broad echoes with the *same* peak distribution: do the symbols differ?"""
    rng = np.random.default_rng(seed)
    n, width, step = 4000, 400, 0.01
    r = (np.arange(width) + 0.5) * step
    r0 = rng.uniform(1.5, 2.5, (2 * n, 1))
    peak = rng.uniform(60.0, 255.0, (2 * n, 1))
    sharp = np.exp(-0.5 * ((r - r0) / 0.006) ** 2)
    broad = np.where(r < r0, np.exp(-0.5 * ((r - r0) / 0.04) ** 2), np.exp(-(r - r0) / 0.15))
    shape = np.concatenate([sharp[:n], broad[n:]])
    speckle = rng.rayleigh(1 / np.sqrt(np.pi / 2), size=shape.shape)
    prof = np.clip(np.round(peak * shape * speckle + rng.normal(4, 2, shape.shape)), 0, 255)
    batch = PingBatch(
        t_ns=np.arange(2 * n),
        raw_angle=np.zeros(2 * n),
        angle_rad=np.zeros(2 * n),
        range_start_m=np.zeros(2 * n),
        range_step_m=np.full(2 * n, step),
        n_samples=np.full(2 * n, width),
        intensities=prof,
    )
    spec = FeatureSpec(names=FEATURE_NAMES, blanking_m=0.0, blanking_samples=0)
    x = compute_features(batch, spec)
    label = np.r_[np.ones(n), np.zeros(n)]
    lines = ["| feature | AUC sharp vs broad |", "|---|---|"]
    lines += [f"| {name} | {auc(x[:, j], label):.3f} |" for j, name in enumerate(FEATURE_NAMES)]
    cols = [FEATURE_NAMES.index(c) for c in DEFAULT_NAMES]
    q = VectorQuantizer(DEFAULT_L, seed=0).fit(x[n:, cols])  # a codebook of broad ("seabed") echoes
    s = q.transform(x[:, cols])
    v_sharp = np.bincount(s[:n], minlength=DEFAULT_L) / n
    v_broad = np.bincount(s[n:], minlength=DEFAULT_L) / n
    lines.append(
        f"\ndefault features and quantizer (codebook fitted on the broad echoes): total variation "
        f"between the symbol distributions of sharp and broad echoes "
        f"{0.5 * np.abs(v_sharp - v_broad).sum():.3f}; "
        f"share of sharp echoes on the outlier symbol {v_sharp[-1]:.3f} (broad: {v_broad[-1]:.3f})"
    )
    return lines


def narrow_echo_check() -> list[str]:
    """A 1- and a 2-sample echo on a broad one, before and after each smoothing."""
    lines = []
    for step in (0.005, 0.01, 0.035):
        n = 400
        prof = np.full((2, n), 4.0, np.float32)
        prof[0, 200] = 200.0
        prof[1, 200:202] = 200.0
        batch = PingBatch(
            t_ns=np.arange(2),
            raw_angle=np.zeros(2),
            angle_rad=np.zeros(2),
            range_start_m=np.zeros(2),
            range_step_m=np.full(2, step),
            n_samples=np.full(2, n),
            intensities=prof,
        )
        for name, spec in SMOOTHINGS.items():
            fixed = FeatureSpec(
                names=("peak", "width"),
                smoothing=spec.smoothing,
                smoothing_m=spec.smoothing_m,
                blanking_m=0.0,
                blanking_samples=0,
            )
            f = compute_features(batch, fixed)
            one = f"{f[0, 0]:.0f} / {f[0, 1] / step:.2f}"
            two = f"{f[1, 0]:.0f} / {f[1, 1] / step:.2f}"
            lines.append(f"| {step * 100:.1f} cm | {name} | {one} | {two} |")
    return lines


def timing(n_pings: int, width: int, batch: int) -> list[str]:
    rng = np.random.default_rng(0)
    block = rng.integers(0, 256, (batch, width)).astype(np.float32)
    pings = PingBatch(
        t_ns=np.arange(batch),
        raw_angle=np.zeros(batch),
        angle_rad=np.zeros(batch),
        range_start_m=np.zeros(batch),
        range_step_m=np.full(batch, 6.0 / width),
        n_samples=np.full(batch, width),
        intensities=block,
    )
    lines = []
    for label, spec in (
        ("default (no smoothing)", FeatureSpec(blanking_m=0.05)),
        ("all 7 features", FeatureSpec(names=FEATURE_NAMES, blanking_m=0.05)),
        ("gaussian 1 cm (2 samples)", FeatureSpec(smoothing="gaussian", smoothing_m=0.01, blanking_m=0.05)),
    ):
        fixed = spec.resolve(pings)
        compute_features(pings, fixed)
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(n_pings // batch):
            compute_features(pings, fixed)
        dt, cpu = time.perf_counter() - t0, time.process_time() - c0
        lines.append(
            f"compute_features, {label}: {n_pings} pings x {width} samples in batches of {batch}: "
            f"{dt:.2f} s wall, {cpu:.2f} s CPU ({cpu / n_pings * 1e6:.1f} us/ping CPU)"
        )
    # The whole criterion per scan: features + quantizer + histograms + eps (eq. 6).
    scan_pings = 80
    scans = [
        Scan(k, 0, 1, pings.take(np.arange(k * scan_pings, (k + 1) * scan_pings) % batch), 1, True)
        for k in range(n_pings // scan_pings)
    ]
    for s in scans:
        s.pings.angle_rad[:] = np.linspace(-0.5, 0.5, scan_pings)
    model = BottomModel.fit(scans[:20], features=FeatureSpec(blanking_m=0.05))
    t0, c0 = time.perf_counter(), time.process_time()
    for s in scans:
        model.evaluate_scan(s)
    dt, cpu = time.perf_counter() - t0, time.process_time() - c0
    lines.append(
        f"BottomModel.evaluate_scan (defaults): {len(scans)} scans of {scan_pings} pings x {width} samples: "
        f"{dt:.2f} s wall, {cpu:.2f} s CPU ({cpu / n_pings * 1e6:.1f} us/ping CPU)"
    )
    return lines


def cells3(values: list[float]) -> str:
    return " / ".join(f"{v:.3f}" for v in values)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scans", type=int, default=500)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--timing-pings", type=int, default=100_000)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--no-timing", action="store_true")
    parser.add_argument("--timing-only", action="store_true")
    args = parser.parse_args()
    if args.timing_only:
        for line in timing(args.timing_pings, 1200, 1000):
            print(line)
        return
    n_scans = 60 if args.quick else args.scans
    names = " / ".join(m.name for m in MODELS)
    print(f"# measure_features: {n_scans} test scans per case, seed {args.seed}")
    print(f"defaults: features {','.join(DEFAULT_NAMES)}, {DEFAULT_Q}, L = {DEFAULT_L}, no smoothing\n")

    for model in MODELS:
        check_against_library(model, args.seed)
    print("fast evaluation path checked against BottomModel.fit + evaluate_scan: equal\n")
    preps = {m.name: prepare(m, n_scans, args.seed) for m in MODELS}

    print("## 1. Separation of pipe and seabed pings per feature (AUC; 0.5 = none, 0 or 1 = perfect)\n")
    print("| feature | " + " | ".join(m.name for m in MODELS) + " |")
    print("|---|" + "---|" * len(MODELS))
    for j, fname in enumerate(FEATURE_NAMES):
        cells = []
        for m in MODELS:
            data, feats = preps[m.name].test[40]
            cells.append(f"{auc(feats['none'][:, j], data.on_pipe):.3f}")
        print(f"| {fname} | " + " | ".join(cells) + " |")
    print()
    for m in MODELS:
        data, feats = preps[m.name].test[40]
        peak = feats["none"][:, 0]
        pipe, bed = peak[data.on_pipe > 0], peak[data.on_pipe == 0]
        lo, hi = np.quantile(bed, [0.05, 0.95])
        inside = float(np.mean((pipe >= lo) & (pipe <= hi)))
        print(
            f"- {m.name}: median peak pipe {np.median(pipe):.0f}, seabed {np.median(bed):.0f}; "
            f"{inside:.0%} of pipe peaks lie within the seabed's 5-95% range"
        )

    print(f"\n## 2. Sign agreement: features x quantizer (L = {DEFAULT_L}, 20 pings/half, no smoothing)\n")
    print(f"Each cell: {names}.\n")
    print("| features | " + " | ".join(QUANTIZERS) + " |")
    print("|---|" + "---|" * len(QUANTIZERS))
    for fname, fset in FEATURE_SETS.items():
        cells = [
            cells3([run_config(preps[m.name], "none", fset, qf, DEFAULT_L, 20)[0] for m in MODELS])
            for qf in QUANTIZERS.values()
        ]
        print(f"| {fname} | " + " | ".join(cells) + " |")

    print("\n## 3. Outlier quantile x L (default features, no smoothing)\n")
    print("Each cell: mean over the 3 models x 10/20/40 pings per half-scan (worst of the 9).\n")
    sizes = (4, 8, 16, 32)
    print("| outlier quantile | " + " | ".join(f"L={k}" for k in sizes) + " |")
    print("|---|" + "---|" * len(sizes))
    for oq in OUTLIER_QUANTILES:
        cells = []
        for k in sizes:
            vals = [
                run_config(preps[m.name], "none", DEFAULT_NAMES, _vq(oq), k, n)[0]
                for m in MODELS
                for n in HALVES
            ]
            cells.append(f"{np.mean(vals):.3f} ({min(vals):.3f})")
        label = "none (plain k-means)" if oq is None else f"{oq:g}"
        print(f"| {label} | " + " | ".join(cells) + " |")

    print("\n## 4. Defaults: sign agreement vs L and pings per half-scan\n")
    print("Each cell: all scans / scans with |pipe angle| >= 5 degrees.")
    sizes = (4, 8, 16, 32, 64)
    for m in MODELS:
        print(f"\n{m.name}:\n")
        print("| pings/half | " + " | ".join(f"L={k}" for k in sizes) + " |")
        print("|---|" + "---|" * len(sizes))
        for n_half in HALVES:
            cells = []
            for k in sizes:
                a, b = run_config(preps[m.name], "none", DEFAULT_NAMES, QUANTIZERS[DEFAULT_Q], k, n_half)
                cells.append(f"{a:.3f} / {b:.3f}")
            print(f"| {n_half} | " + " | ".join(cells) + " |")

    print(f"\n## 5. Smoothing and window (default features and quantizer, L = {DEFAULT_L})\n")
    print(f"Each cell: {names}.\n")
    print("| profile | " + " | ".join(f"{n} pings/half" for n in HALVES) + " |")
    print("|---|" + "---|" * len(HALVES))
    for variant in variants():
        cells = [
            cells3(
                [
                    run_config(preps[m.name], variant, DEFAULT_NAMES, QUANTIZERS[DEFAULT_Q], DEFAULT_L, n)[0]
                    for m in MODELS
                ]
            )
            for n in HALVES
        ]
        print(f"| {variant} | " + " | ".join(cells) + " |")

    print("\n## 6. Narrow echoes after smoothing (peak / width in samples)\n")
    print("| step | smoothing | 1-sample echo | 2-sample echo |")
    print("|---|---|---|---|")
    for line in narrow_echo_check():
        print(line)

    print(
        "\n## 7. Sharp vs broad echoes with the same peak distribution (uniform 60..255, Rayleigh speckle)\n"
    )
    for line in sharp_vs_broad(args.seed):
        print(line)

    if not args.no_timing:
        print("\n## 8. Timing\n")
        for line in timing(args.timing_pings, 1200, 1000):
            print(line)


if __name__ == "__main__":
    main()

"""Synthetic logs whose pipe echo differs from the seabed echo in one known feature only.

Every echo is a core of five samples around its peak (``CORE``) plus tails: seabed tails are
symmetric (``SEABED_TAILS``), the pipe's are lopsided (``PIPE_TAILS``) with the same total, the
same first, second and fourth moments about the peak, all below half the peak. So ``peak``,
``energy``, ``width``, ``ewidth``, ``centroid`` (0) and ``kurtosis`` are the same for both, echo
for echo, and only ``decay`` (the share of the window's energy after the peak) tells them apart
(``decay_of`` gives it). The amplitude and the tails' weight are drawn per ping, alike for both,
and every sample gets the same noise, so the other features vary but carry nothing about the
pipe. Scans sweep ``[-HALF_ANGLE_DEG, HALF_ANGLE_DEG]`` back and forth at 1 degree per ping, the
pipe centre sways from side to side, and ``labels`` gives its angle per scan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
import numpy.typing as npt
import pandas as pd

from sonarlab.io.writers import write_pings
from sonarlab.types import PingBatch

T0: Final = 1_780_308_000_000_000_000
PING_NS: Final = 50_000_000
HALF_ANGLE_DEG: Final = 30
STEP_M: Final = 0.02
N_SAMPLES: Final = 160
PIPE_HALF_WIDTH_DEG: Final = 6.0

CORE: Final = {-2: 0.2, -1: 0.55, 0: 1.0, 1: 0.55, 2: 0.2}
SEABED_TAILS: Final = {-7: 0.5, -3: 0.5, 3: 0.5, 7: 0.5}


def _lopsided(offsets: tuple[int, ...], post_share: float) -> dict[int, float]:
    """Weights at ``offsets`` with the total, mean, second and fourth moment of ``SEABED_TAILS``."""
    o = np.array(offsets, dtype=np.float64)
    seabed = np.array(list(SEABED_TAILS), dtype=np.float64)
    sw = np.array(list(SEABED_TAILS.values()))
    want = [sw.sum(), 0.0, (sw * seabed**2).sum(), (sw * seabed**4).sum(), post_share * sw.sum()]
    w = np.linalg.solve(np.stack([np.ones_like(o), o, o**2, o**4, (o > 0).astype(np.float64)]), want)
    assert (w > 0).all()
    return {int(k): float(v) for k, v in zip(offsets, w, strict=True)}


PIPE_TAILS: Final = _lopsided((-8, -5, -3, 7, 8), 0.35)
"""Lopsided tails with the moments of ``SEABED_TAILS``: 35% of their weight after the peak."""


def _moments(tails: dict[int, float]) -> tuple[float, ...]:
    o = np.array(list(tails), dtype=np.float64)
    w = np.array(list(tails.values()))
    return tuple(float(v) for v in (w.sum(), (w * o).sum(), (w * o**2).sum(), (w * o**4).sum()))


def decay_of(tails: dict[int, float], weight: float) -> float:
    """The ``decay`` feature of a noise-free echo with these tails (times ``weight``)."""
    pre = sum(v for o, v in CORE.items() if o < 0) + weight * sum(v for o, v in tails.items() if o < 0)
    post = sum(v for o, v in CORE.items() if o > 0) + weight * sum(v for o, v in tails.items() if o > 0)
    return post / (pre + post)


@dataclass(frozen=True)
class SyntheticLog:
    """A synthetic log: its pings and the pipe angle of each scan."""

    pings: PingBatch
    pipe_angle_rad: npt.NDArray[np.float64]
    scan_t_ns: npt.NDArray[np.int64]  # a time inside each scan (its middle ping)

    def write(self, path: Path) -> Path:
        write_pings(path, [self.pings])
        return path

    def labels(self, *, shuffle: np.random.Generator | None = None) -> pd.DataFrame:
        """A labels CSV frame (``t_ns``, ``pipe_angle_deg``), the angles shuffled if asked."""
        angles = self.pipe_angle_rad.copy()
        if shuffle is not None:
            angles = angles * shuffle.choice([-1.0, 1.0], size=angles.size)
        return pd.DataFrame({"t_ns": self.scan_t_ns, "pipe_angle_deg": np.degrees(angles)})


def synthetic_log(
    n_scans: int,
    *,
    seed: int,
    pipe: bool = True,
    t0: int = T0,
    sway_deg: float = 14.0,
    sway_period_scans: float = 37.0,
) -> SyntheticLog:
    """``n_scans`` back-and-forth sweeps over a pipe swaying across the sector (or seabed only)."""
    rng = np.random.default_rng(seed)
    per_sweep = 2 * HALF_ANGLE_DEG
    sweep = np.arange(-HALF_ANGLE_DEG, HALF_ANGLE_DEG, dtype=np.float64)
    deg = np.concatenate([sweep if k % 2 == 0 else -sweep - 1 for k in range(n_scans)])
    n = deg.size
    scan_of = np.repeat(np.arange(n_scans), per_sweep)
    phase = rng.uniform(0, 2 * math.pi)
    centre = sway_deg * np.sin(2 * math.pi * np.arange(n_scans) / sway_period_scans + phase)
    centre = centre + rng.normal(0.0, 2.0, n_scans)
    on_pipe = pipe & (np.abs(deg - centre[scan_of]) < PIPE_HALF_WIDTH_DEG)
    angle = np.radians(deg)
    # Seabed 2 m below, the pipe's top 0.2 m above it; the peak at a whole sample.
    rng_m = np.where(on_pipe, 1.8, 2.0) / np.cos(angle)
    peak_at = np.rint(rng_m / STEP_M).astype(np.int64)
    amplitude = 100.0 * rng.lognormal(0.0, 0.3, n)
    weight = rng.uniform(0.2, 0.5, n)
    x = np.abs(rng.normal(0.0, 1.0, (n, N_SAMPLES)))  # the same noise everywhere
    rows = np.arange(n)
    for off, v in CORE.items():
        x[rows, peak_at + off] += amplitude * v
    for tails, mask in ((SEABED_TAILS, ~on_pipe), (PIPE_TAILS, on_pipe)):
        for off, v in tails.items():
            x[rows[mask], peak_at[mask] + off] += amplitude[mask] * weight[mask] * v
    pings = PingBatch(
        t_ns=t0 + np.arange(n, dtype=np.int64) * PING_NS,
        raw_angle=angle,
        angle_rad=angle.copy(),
        range_start_m=np.zeros(n, np.float32),
        range_step_m=np.full(n, STEP_M, np.float32),
        n_samples=np.full(n, N_SAMPLES, np.int32),
        intensities=x.astype(np.float32),
        raw_angle_unit="rad",
    )
    middle = t0 + (np.arange(n_scans, dtype=np.int64) * per_sweep + per_sweep // 2) * PING_NS
    return SyntheticLog(pings, np.radians(centre), middle)


assert np.allclose(_moments(PIPE_TAILS), _moments(SEABED_TAILS)), "the tails' moments differ"

"""Generate sonarlab's committed fixtures and their golden JSON.

Run from the repository root: ``python data_fixtures/make_fixtures.py``. The test suite
regenerates them into a temporary folder and fails when the committed files are stale.

The echoes come from a deliberately simple model written for the fixtures alone (the simulator of
``sonarlab.sim`` is independent of it): a flat seabed at 2 m below the sonar and a 0.2 m pipe lying
on it. A ray that hits the pipe gives a strong, narrow echo with a fast decay and a shadow behind
it; the seabed gives a weaker, broader echo with a slow decay. Speckle is multiplicative
(Rayleigh), noise additive, and values are rounded to 8 bits as a Ping360 reports them.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import numpy.typing as npt

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from sonarlab.angles import apply_mounting, to_rad  # noqa: E402
from sonarlab.io.csv import write_csv  # noqa: E402
from sonarlab.types import Mounting, PingBatch  # noqa: E402

ALTITUDE_M = 2.0
PIPE_RADIUS_M = 0.1
T0_NS = 1_780_308_000_000_000_000  # 2026-06-01T10:00:00Z


def echoes(
    angle_rad: npt.NDArray[np.float64],
    pipe_y_m: npt.NDArray[np.float64],
    n_samples: int,
    step_m: float,
    rng: np.random.Generator,
) -> npt.NDArray[np.float32]:
    """8-bit echo profiles for rays at ``angle_rad`` (0 = down, + = starboard), one per ping."""
    r = (np.arange(n_samples) + 0.5)[None, :] * step_m
    down = np.cos(angle_rad)
    side = np.sin(angle_rad)
    looking_down = down > 0.05
    r_bed = np.where(looking_down, ALTITUDE_M / np.maximum(down, 0.05), np.inf)
    # Ray-circle intersection with the pipe's cross-section (centre at y, depth h - a).
    cy, cz = pipe_y_m, ALTITUDE_M - PIPE_RADIUS_M
    b = side * cy + down * cz
    disc = b**2 - (cy**2 + cz**2 - PIPE_RADIUS_M**2)
    r_pipe = np.where(disc >= 0, b - np.sqrt(np.maximum(disc, 0)), np.inf)
    on_pipe = np.isfinite(r_pipe) & looking_down
    r0 = np.where(on_pipe, r_pipe, r_bed)[:, None]
    amp = np.where(on_pipe, 210.0, 95.0 * np.clip(down, 0, 1) ** 2)[:, None]
    width = np.where(on_pipe, 0.025, 0.10)[:, None]
    decay = np.where(on_pipe, 0.03, 0.35)[:, None]
    rise = np.exp(-(((r - r0) / width) ** 2))
    fall = np.exp(-(r - r0) / decay)
    shape = np.where(r < r0, rise, fall)
    shape = np.where(np.isfinite(r0), shape, 0.0)
    speckle = rng.rayleigh(scale=1 / np.sqrt(np.pi / 2), size=shape.shape)
    noise = rng.normal(4.0, 2.0, size=shape.shape)
    return np.clip(np.round(amp * shape * speckle + noise), 0, 255).astype(np.float32)


def demo_ping360(rng: np.random.Generator) -> tuple[PingBatch, Mounting]:
    """A Ping360 sector scan over a pipe: device angles 160..240 grad around the axis at 200."""
    mounting = Mounting(zero=200.0, direction=1, unit="grad")
    up = np.arange(160, 241, 1.0)
    sweep = np.concatenate([up, up[-2:0:-1]])
    raw = np.concatenate([np.arange(185, 241, 1.0), up[-2:0:-1], np.tile(sweep, 4), up[:31]])
    n = raw.size
    t = T0_NS + np.arange(n, dtype=np.int64) * 50_000_000
    angle = apply_mounting(raw, "grad", mounting)
    pipe_y = 0.35 * np.sin(2 * np.pi * (t - T0_NS) / 1e9 / 40.0)
    n_samples, step = 200, 7.0 / 200
    batch = PingBatch(
        t_ns=t,
        raw_angle=raw,
        angle_rad=angle,
        range_start_m=np.zeros(n),
        range_step_m=np.full(n, step),
        n_samples=np.full(n, n_samples),
        intensities=echoes(angle, pipe_y, n_samples, step, rng),
        raw_angle_unit="grad",
        gain=np.ones(n),
        frequency_hz=np.full(n, 750_000.0),
    )
    return batch, mounting


def ping360_export(path: Path, rng: np.random.Generator) -> dict[str, object]:
    """A Ping Viewer style CSV export: ``Angle (gradian),Intensity Value 1..N``, no time column.

    The head turns continuously (0..399 grad in steps of 4) for two and a half turns; the sonar
    axis (straight down) is at device angle 200.
    """
    raw = np.arange(0, 1000, 4.0) % 400
    angle = np.asarray(to_rad(raw - 200.0, "grad"))
    n_samples = 120
    prof = echoes(angle, np.full(raw.size, -0.2), n_samples, 7.0 / n_samples, rng)
    header = ["Angle (gradian)", *(f"Intensity Value {i}" for i in range(1, n_samples + 1))]
    rows = [",".join([f"{a:g}", *(f"{v:.0f}" for v in p)]) for a, p in zip(raw, prof, strict=True)]
    path.write_text(",".join(header) + "\n" + "\n".join(rows) + "\n", encoding="utf-8")
    return {"n_pings": int(raw.size), "n_samples": n_samples, "n_scans": 3, "n_complete": 1}


def generate(root: Path) -> dict[str, dict[str, object]]:
    """Write every fixture under ``root`` (a repository root) and return the golden facts."""
    rng = np.random.default_rng(20261214)
    golden: dict[str, dict[str, object]] = {}
    demo = root / "sonarlab" / "data" / "demo-ping360.csv"
    demo.parent.mkdir(parents=True, exist_ok=True)
    batch, mounting = demo_ping360(rng)
    write_csv(
        demo,
        [batch],
        time_source="header",
        mounting=mounting,
        metadata={"generator": "data_fixtures/make_fixtures.py", "sonar": "Ping360 (synthetic)"},
    )
    golden["sonarlab/data/demo-ping360.csv"] = {
        "n_pings": len(batch),
        "t_start_ns": int(batch.t_ns[0]),
        "t_end_ns": int(batch.t_ns[-1]),
        "n_samples": 200,
        "angle_min_deg": -36.0,
        "angle_max_deg": 36.0,
        "n_scans": 11,
        "n_complete": 9,
    }
    export = root / "data_fixtures" / "ping360-export.csv"
    golden["data_fixtures/ping360-export.csv"] = ping360_export(export, rng)
    (root / "data_fixtures" / "golden.json").write_text(json.dumps(golden, indent=2) + "\n", encoding="utf-8")
    return golden


def generate_all(root: Path) -> None:
    """Every fixture of every format: CSV here, the containers in their gen_* modules."""
    from data_fixtures import gen_custom, gen_mcap, gen_pingviewer, gen_rosbag  # noqa: PLC0415

    for name, fact in generate(root).items():
        print(f"{name}: {fact}")
    viewer = gen_pingviewer.generate(root)
    (root / "data_fixtures" / "pingviewer-golden.json").write_text(
        json.dumps(viewer, indent=1, ensure_ascii=False) + "\n", encoding="utf-8"
    )
    for facts in (viewer, gen_mcap.generate(root), gen_rosbag.generate(root), gen_custom.generate(root)):
        for name, fact in facts.items():
            print(f"{name}: {fact.get('n_pings')} pings")


if __name__ == "__main__":
    generate_all(ROOT)

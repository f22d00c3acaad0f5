"""Generate the ROS1 and ROS2 bag fixtures and their golden facts (``rosbag-golden.json``).

Run from the repository root: ``python data_fixtures/gen_rosbag.py`` (``make_fixtures.py`` calls
:func:`generate` too). The bags are written with the real rosbags writers, from a deterministic
ping sequence: a sector scan of a Ping360-like head (device angles 160..240 gradians, sonar axis
at 200) over a flat seabed 2 m down and a pipe drifting across it. Echo values come from a small
model with seeded speckle, rounded to integers as the devices report them.

The golden facts are computed from the pings written, not from reading the bags back, so the
tests compare the readers with an independent truth. Bag bytes are not stable across library
versions (rosbags writes its version into MCAP headers; SQLite page layout and free space differ
between runs), so the staleness test compares the *decoded pings* of fresh and committed bags.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from sonarlab.angles import apply_mounting, to_rad  # noqa: E402
from sonarlab.io.messages import make_typestore  # noqa: E402
from sonarlab.io.rosbag import write_rosbag1, write_rosbag2  # noqa: E402
from sonarlab.types import Mounting, PingBatch  # noqa: E402

T0_NS = 1_780_308_000_000_000_000  # 2026-06-01T10:00:00Z
PERIOD_NS = 50_000_000
MOUNTING = Mounting(zero=200.0, direction=1, unit="grad")
GENERATOR = {"generator": "data_fixtures/gen_rosbag.py"}

CUSTOM_TYPE = "lab_sonar/msg/BinnedEcho"
CUSTOM_BIN_TYPE = "lab_sonar/msg/Bin"
CUSTOM_TOPIC = "/lab/sonar_bins"
CUSTOM_DEFINITIONS = {
    CUSTOM_BIN_TYPE: "float32 distance\nuint8 intensity\n",
    # angle in degrees, 0 on the sonar axis, positive to starboard
    CUSTOM_TYPE: "Header header\nfloat32 angle\nfloat32 bin_distance_step\nBin[] bins\n",
}
CUSTOM_MAPPING: dict[str, object] = {
    "type": CUSTOM_TYPE,
    "angle": "angle",
    "angle_unit": "deg",
    "intensities": "bins[].intensity",
    "range_step_m": "bin_distance_step",
}

NAMES = (
    "rosbag1-sonarecho.bag",
    "rosbag1-rawsonarimage-lz4.bag",
    "rosbag1-custom-bins.bag",
    "rosbag2-sonarecho-sqlite3",
    "rosbag2-rawsonarimage-mcap",
)


def sweep_angles(n: int) -> npt.NDArray[np.float64]:
    """Device angles in gradians: back and forth over 160..240 in steps of 2."""
    up = np.arange(160.0, 241.0, 2.0)
    period = np.concatenate([up, up[-2:0:-1]])
    return np.resize(period, n)


def echoes(
    angle_rad: npt.NDArray[np.float64],
    t_s: npt.NDArray[np.float64],
    n_samples: int,
    step_m: float,
    rng: np.random.Generator,
) -> npt.NDArray[np.float64]:
    """Echo profiles (0..255, not yet rounded) for rays at ``angle_rad`` (0 down, + starboard)."""
    r = (np.arange(n_samples) + 0.5)[None, :] * step_m
    down = np.cos(angle_rad)[:, None]
    bed = 2.0 / np.maximum(down, 0.2)
    pipe_angle = (0.25 * np.sin(2 * np.pi * t_s / 30.0))[:, None]
    on_pipe = np.abs(angle_rad[:, None] - pipe_angle) < 0.06
    pipe = np.where(on_pipe, 200.0 * np.exp(-(((r - 1.9 / np.maximum(down, 0.2)) / 0.04) ** 2)), 0.0)
    seabed = 110.0 * down**2 * np.where(r < bed, np.exp(-(((r - bed) / 0.08) ** 2)), np.exp(-(r - bed) / 0.4))
    speckle = rng.rayleigh(scale=1 / np.sqrt(np.pi / 2), size=(len(angle_rad), n_samples))
    noise = rng.normal(4.0, 2.0, size=(len(angle_rad), n_samples))
    return np.clip((pipe + seabed) * speckle + noise, 0, 255)


def pings(n: int, n_samples: int, step_m: float, rng: np.random.Generator, *, scale: int = 1) -> PingBatch:
    """``n`` pings of the sector scan, in gradians; samples are integers up to ``255 * scale``."""
    raw = sweep_angles(n)
    t = T0_NS + np.arange(n, dtype=np.int64) * PERIOD_NS
    angle = apply_mounting(raw, "grad", MOUNTING)
    values = echoes(angle, (t - T0_NS) / 1e9, n_samples, step_m, rng)
    intensities = np.round(values * scale).astype(np.float32)
    return PingBatch(
        t_ns=t,
        raw_angle=raw,
        angle_rad=angle,
        range_start_m=np.zeros(n, np.float32),
        range_step_m=np.full(n, step_m, np.float32),
        n_samples=np.full(n, n_samples),
        intensities=intensities,
        raw_angle_unit="grad",
        gain=np.ones(n, np.float32),
        frequency_hz=np.full(n, 750_000.0, np.float32),
    )


def facts(
    batch: PingBatch, angle_rad: npt.NDArray[np.float64], *, topic: str, message_type: str, unit: str
) -> dict[str, object]:
    """Golden facts of the pings written (``angle_rad`` under the mounting the reader applies)."""
    return {
        "n_pings": len(batch),
        "t_start_ns": int(batch.t_ns[0]),
        "t_end_ns": int(batch.t_ns[-1]),
        "n_samples": int(batch.n_samples.max()),
        "intensity_sum": float(np.nansum(batch.intensities, dtype=np.float64)),
        "angle_min_deg": round(float(np.degrees(angle_rad.min())), 6),
        "angle_max_deg": round(float(np.degrees(angle_rad.max())), 6),
        "raw_angle_unit": unit,
        "message_type": message_type,
        "topic": topic,
    }


def write_custom_bins(path: Path, batch: PingBatch) -> dict[str, object]:
    """A third-party lab's bag: its own ``BinnedEcho`` type (angle in degrees), bz2 chunks."""
    from rosbags.rosbag1 import Writer  # noqa: PLC0415 - rosbags loads only when fixtures are made
    from rosbags.typesys import get_types_from_msg  # noqa: PLC0415

    store = make_typestore("ros1")
    types: dict[str, Any] = {}
    for name, text in CUSTOM_DEFINITIONS.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    echo_t = store.types[CUSTOM_TYPE]
    bin_t = store.types[CUSTOM_BIN_TYPE]
    header_t = store.types["std_msgs/msg/Header"]
    time_t = store.types["builtin_interfaces/msg/Time"]
    float_t = store.types["std_msgs/msg/Float32"]
    deg = (batch.raw_angle - 200.0) * 0.9
    step = float(batch.range_step_m[0])
    writer = Writer(path)
    writer.set_compression(Writer.CompressionFormat.BZ2)
    writer.chunk_threshold = 4096
    with writer:
        conn = writer.add_connection(CUSTOM_TOPIC, CUSTOM_TYPE, typestore=store)
        depth = writer.add_connection("/lab/depth", "std_msgs/msg/Float32", typestore=store)
        for i in range(len(batch)):
            t = int(batch.t_ns[i])
            n = int(batch.n_samples[i])
            bins = [
                bin_t(distance=np.float32((k + 0.5) * step), intensity=int(v))
                for k, v in enumerate(batch.intensities[i, :n].astype(np.uint8).tolist())
            ]
            msg = echo_t(
                header=header_t(seq=i, stamp=time_t(sec=t // 10**9, nanosec=t % 10**9), frame_id="sonar"),
                angle=np.float32(deg[i]),
                bin_distance_step=np.float32(step),
                bins=bins,
            )
            writer.write(conn, t, bytes(store.serialize_ros1(msg, CUSTOM_TYPE)))
            if i % 6 == 0:
                value = float_t(data=np.float32(2.0 + 0.01 * i))
                writer.write(depth, t, bytes(store.serialize_ros1(value, "std_msgs/msg/Float32")))
    return facts(
        batch,
        np.asarray(to_rad(deg.astype(np.float32), "deg")),
        topic=CUSTOM_TOPIC,
        message_type=CUSTOM_TYPE,
        unit="deg",
    )


def generate(root: Path) -> dict[str, dict[str, object]]:
    """Write the bag fixtures under ``root/data_fixtures`` and return their golden facts.

    Also writes ``root/data_fixtures/rosbag-golden.json``. Existing fixtures of these names are
    replaced (the rosbags writers never overwrite).
    """
    out = root / "data_fixtures"
    out.mkdir(parents=True, exist_ok=True)
    for name in NAMES:
        target = out / name
        if target.is_dir():
            shutil.rmtree(target)
        elif target.exists():
            target.unlink()
    rng = np.random.default_rng(20261215)
    golden: dict[str, dict[str, object]] = {}
    # The angles the readers report: the stored mounting applied to the angle the message holds.
    echo1 = pings(120, 100, 0.05, rng)
    write_rosbag1(
        out / NAMES[0], [echo1], message="sonar_echo", mounting=MOUNTING, metadata=GENERATOR, chunk_bytes=4096
    )
    golden[f"data_fixtures/{NAMES[0]}"] = facts(
        echo1, echo1.angle_rad, topic="/sonar", message_type="ping360_sonar/msg/SonarEcho", unit="grad"
    )
    image1 = pings(90, 150, 0.04, rng)
    write_rosbag1(
        out / NAMES[1],
        [image1.take(slice(0, 40)), image1.take(slice(40, None))],
        compression="lz4",
        mounting=MOUNTING,
        metadata=GENERATOR,
        chunk_bytes=8192,
    )
    golden[f"data_fixtures/{NAMES[1]}"] = facts(
        image1,
        image1.angle_rad,
        topic="/sonar",
        message_type="marine_acoustic_msgs/msg/RawSonarImage",
        unit="rad",
    )
    bins = pings(100, 80, 0.06, rng)
    golden[f"data_fixtures/{NAMES[2]}"] = write_custom_bins(out / NAMES[2], bins)
    echo2 = pings(140, 100, 0.05, rng)
    write_rosbag2(out / NAMES[3], [echo2], message="sonar_echo", mounting=MOUNTING, metadata=GENERATOR)
    golden[f"data_fixtures/{NAMES[3]}"] = facts(
        echo2, echo2.angle_rad, topic="/sonar", message_type="ping360_sonar_msgs/msg/SonarEcho", unit="rad"
    )
    image2 = pings(60, 200, 0.03, rng, scale=64)  # 14-bit samples: written as uint16
    write_rosbag2(out / NAMES[4], [image2], storage="mcap", mounting=MOUNTING, metadata=GENERATOR)
    golden[f"data_fixtures/{NAMES[4]}"] = facts(
        image2,
        image2.angle_rad,
        topic="/sonar",
        message_type="marine_acoustic_msgs/msg/RawSonarImage",
        unit="rad",
    )
    (out / "rosbag-golden.json").write_text(json.dumps(golden, indent=2) + "\n", encoding="utf-8")
    return golden


if __name__ == "__main__":
    for name, fact in generate(ROOT).items():
        print(f"{name}: {fact}")

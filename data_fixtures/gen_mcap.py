"""Generate sonarlab's MCAP fixtures and their golden facts.

Run from the repository root: ``python data_fixtures/gen_mcap.py`` (``make_fixtures.py`` calls
:func:`generate` too). Every file is written with the real MCAP writers the field uses: the
``mcap`` library's ``Writer``, ``mcap_ros2.writer.Writer`` (as a ROS2 recorder would) and
``mcap_ros1.writer.Writer`` with genpy message classes (as a ROS1 recorder would), and sonarlab's
own :func:`~sonarlab.io.mcap.write_mcap`. Names say what each file exercises:

- ``mcap-ros2-sonarecho.mcap``: ROS2 Ping360 driver ``SonarEcho`` (radians around device 0), zstd,
  small chunks, log times 3 ms after the header stamps.
- ``mcap-ros2-rawsonarimage.mcap``: sonarlab's writer, ``RawSonarImage`` with uint16 samples,
  lz4, a stored mounting (device axis at 200 grad).
- ``mcap-ros1-sonarecho.mcap``: ROS1 Ping360 driver ``SonarEcho`` (angle in gradians).
- ``mcap-ros2-rawping.mcap``: a custom type mirroring the raw ping protocol, recognised by fields.
- ``mcap-ros2-custom-bins.mcap``: a custom type read through a mapping
  (``bins[].intensity``), uncompressed chunks.
- ``mcap-ros2-projected.mcap``: ``ProjectedSonarImage`` with two beams per message.
- ``mcap-two-sonars.mcap``: two sonar topics, so the reader asks for ``--topic``.

The golden facts come from the generated pings themselves (the truth), not from reading the
files back. The echoes: a flat seabed 2 m below the sonar and a 0.2 m pipe on it, 8-bit values.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_ros1._vendor import genpy
from mcap_ros1._vendor.genpy import dynamic
from mcap_ros1.writer import Writer as Ros1Writer
from mcap_ros2.writer import Writer as Ros2Writer

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from sonarlab.angles import apply_mounting, to_rad, wrap  # noqa: E402
from sonarlab.io.mcap import write_mcap  # noqa: E402
from sonarlab.io.messages import encode_pings, make_typestore, message_definition  # noqa: E402
from sonarlab.types import Mounting, PingBatch  # noqa: E402

T0_NS = 1_780_308_000_000_000_000  # 2026-06-01T10:00:00Z
PING_NS = 50_000_000
LOG_DELAY_NS = 3_000_000
AXIS = Mounting(zero=200.0, direction=1, unit="grad")
CUSTOM_BINS_MAPPING: dict[str, object] = {
    "type": "lab_sonar/msg/Echo",
    "angle": "angle",
    "angle_unit": "deg",
    "intensities": "bins[].intensity",
    "range_step_m": "bin_distance_step",
}
_BIN_DEF = "float32 distance\nuint8 intensity\n"
_ECHO_DEF = "std_msgs/Header header\nfloat32 angle\nfloat32 bin_distance_step\nlab_sonar/Bin[] bins\n"
_RAW_PING_DEF = (
    "std_msgs/Header header\nuint8 mode\nuint8 gain_setting\nuint16 angle\nuint16 transmit_duration\n"
    "uint16 sample_period\nuint16 transmit_frequency\nuint16 number_of_samples\nuint16 data_length\n"
    "uint8[] data\n"
)
_SEP = "=" * 80


def sweep_grad(n: int, lo: float = 164.0, hi: float = 236.0, step: float = 2.0) -> npt.NDArray[np.float64]:
    """Device angles (gradians) of a back-and-forth sector scan around the axis at 200."""
    up = np.arange(lo, hi + step / 2, step)
    cycle = np.concatenate([up, up[-2:0:-1]])
    return np.resize(cycle, n).astype(np.float64)


def echoes(
    angle_rad: npt.NDArray[np.float64], n_samples: int, step_m: float, rng: np.random.Generator
) -> Any:
    """8-bit profiles for rays at ``angle_rad`` (0 = down, + = starboard): seabed and pipe."""
    r = (np.arange(n_samples) + 0.5)[None, :] * step_m
    down = np.cos(angle_rad)[:, None]
    side = np.sin(angle_rad)[:, None]
    r_bed = 2.0 / np.maximum(down, 0.05)
    cy, cz, radius = 0.3, 1.9, 0.1
    b = side * cy + down * cz
    disc = b**2 - (cy**2 + cz**2 - radius**2)
    r_pipe = np.where(disc >= 0, b - np.sqrt(np.maximum(disc, 0)), np.inf)
    on_pipe = np.isfinite(r_pipe)
    r0 = np.where(on_pipe, r_pipe, r_bed)
    amp = np.where(on_pipe, 220.0, 100.0 * down**2)
    shape = np.where(
        r < r0, np.exp(-(((r - r0) / 0.05) ** 2)), np.exp(-(r - r0) / np.where(on_pipe, 0.05, 0.4))
    )
    noise = rng.normal(5.0, 2.0, size=shape.shape)
    return np.clip(np.round(amp * shape * rng.rayleigh(0.8, shape.shape) + noise), 0, 255)


def ping_sequence(n: int, n_samples: int, rng: np.random.Generator, *, scale: float = 1.0) -> PingBatch:
    """A deterministic sector sweep over the pipe; ``raw_angle`` in gradians (axis at 200)."""
    raw = sweep_grad(n)
    angle = apply_mounting(raw, "grad", AXIS)
    step = 6.0 / n_samples
    inten = (echoes(angle, n_samples, step, rng) * scale).astype(np.float32)
    return PingBatch(
        t_ns=T0_NS + np.arange(n, dtype=np.int64) * PING_NS,
        raw_angle=raw,
        angle_rad=angle,
        range_start_m=np.zeros(n, np.float32),
        range_step_m=np.full(n, step, np.float32),
        n_samples=np.full(n, n_samples, np.int32),
        intensities=inten,
        raw_angle_unit="grad",
        gain=np.ones(n, np.float32),
        frequency_hz=np.full(n, 750_000.0, np.float32),
    )


def _stamp(t_ns: int) -> dict[str, int]:
    return {"sec": t_ns // 1_000_000_000, "nanosec": t_ns % 1_000_000_000}


def _facts(
    batch: PingBatch,
    angle_rad: npt.NDArray[np.float64],
    *,
    topic: str,
    message_type: str,
    time_source: str = "header",
    **extra: object,
) -> dict[str, object]:
    return {
        "topic": topic,
        "message_type": message_type,
        "n_pings": len(batch),
        "t_start_ns": int(batch.t_ns.min()),
        "t_end_ns": int(batch.t_ns.max()),
        "n_samples": int(batch.n_samples.max()),
        "intensity_sum": float(np.nansum(batch.intensities, dtype=np.float64)),
        "angle_min_deg": round(float(np.degrees(angle_rad.min())), 6),
        "angle_max_deg": round(float(np.degrees(angle_rad.max())), 6),
        "time_source": time_source,
        **extra,
    }


def ros2_sonarecho(path: Path, rng: np.random.Generator) -> dict[str, object]:
    """As the ROS2 Ping360 driver publishes and ``ros2 bag record -s mcap`` stores it."""

    batch = ping_sequence(120, 100, rng)
    name = "ping360_sonar_msgs/msg/SonarEcho"
    # The ROS2 driver reports radians around device angle 0, in [-pi, pi).
    angle = np.asarray(wrap(to_rad(batch.raw_angle - 200.0, "grad")), np.float32).astype(np.float64)
    with path.open("wb") as f:
        writer: Any = Ros2Writer(f, chunk_size=4096, compression=CompressionType.ZSTD)
        schema = writer.register_msgdef(name, message_definition(name, "ros2"))
        for i in range(len(batch)):
            t = int(batch.t_ns[i])
            writer.write_message(
                "/ping360_node/sonar/data",
                schema,
                {
                    "header": {"stamp": _stamp(t), "frame_id": "sonar"},
                    "angle": float(angle[i]),
                    "gain": 1,
                    "number_of_samples": 100,
                    "transmit_frequency": 750,
                    "speed_of_sound": 1500,
                    "range": 6,
                    "intensities": batch.intensities[i].astype(np.uint8).tobytes(),
                },
                log_time=t + LOG_DELAY_NS,
                publish_time=t + LOG_DELAY_NS,
                sequence=i,
            )
        writer.finish()
    return _facts(batch, angle, topic="/ping360_node/sonar/data", message_type=name, n_messages=len(batch))


def ros2_rawsonarimage(path: Path, rng: np.random.Generator) -> dict[str, object]:
    """sonarlab's own writer: RawSonarImage keeps 16-bit samples exactly; the mounting is stored."""
    batch = ping_sequence(100, 80, rng, scale=200.0)
    write_mcap(
        path,
        [batch.take(slice(0, 40)), batch.take(slice(40, None))],
        topic="/sonar",
        message="raw_sonar_image",
        mounting=AXIS,
        metadata={"generator": "data_fixtures/gen_mcap.py"},
        chunk_size=8192,
        compression="lz4",
    )
    return _facts(
        batch,
        batch.angle_rad,
        topic="/sonar",
        message_type="marine_acoustic_msgs/msg/RawSonarImage",
        n_messages=len(batch),
        max_intensity=float(np.nanmax(batch.intensities)),
    )


def ros1_sonarecho(path: Path, rng: np.random.Generator) -> dict[str, object]:
    """As the ROS1 Ping360 driver publishes (angle in gradians) and a ROS1 MCAP recorder stores it."""

    batch = ping_sequence(90, 120, rng)
    text = message_definition("ping360_sonar/msg/SonarEcho", "ros1")
    generated: Any = dynamic.generate_dynamic
    echo_t = generated("ping360_sonar/SonarEcho", text)["ping360_sonar/SonarEcho"]
    ros_time: Any = genpy.Time
    angle = np.asarray(batch.raw_angle, np.float32).astype(np.float64)
    with path.open("wb") as f:
        writer: Any = Ros1Writer(f, chunk_size=4096, compression=CompressionType.ZSTD)
        for i in range(len(batch)):
            t = int(batch.t_ns[i])
            msg = echo_t()
            msg.header.seq = i
            msg.header.stamp = ros_time(t // 1_000_000_000, t % 1_000_000_000)
            msg.header.frame_id = "sonar"
            msg.angle = float(angle[i])
            msg.gain = 1
            msg.number_of_samples = 120
            msg.transmit_frequency = 750
            msg.speed_of_sound = 1500
            msg.range = 6
            msg.intensities = batch.intensities[i].astype(np.uint8).tobytes()
            writer.write_message("/ping360_node/sonar/data", msg, log_time=t + LOG_DELAY_NS, sequence=i)
        writer.finish()
    return _facts(
        batch,
        apply_mounting(angle, "grad", AXIS),
        topic="/ping360_node/sonar/data",
        message_type="ping360_sonar/SonarEcho",
        mounting=AXIS.describe(),
        n_messages=len(batch),
    )


def ros2_rawping(path: Path, rng: np.random.Generator) -> dict[str, object]:
    """A lab's own message mirroring the ping protocol's device_data, recognised by its fields."""

    batch = ping_sequence(80, 150, rng)
    name = "lab_ping/msg/DeviceData"
    text = f"{_RAW_PING_DEF}{_SEP}\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
    with path.open("wb") as f:
        writer: Any = Ros2Writer(f, chunk_size=4096, compression=CompressionType.ZSTD)
        schema = writer.register_msgdef(name, text)
        for i in range(len(batch)):
            t = int(batch.t_ns[i])
            data = batch.intensities[i].astype(np.uint8).tobytes()
            writer.write_message(
                "/ping360/device_data",
                schema,
                {
                    "header": {"stamp": _stamp(t), "frame_id": "sonar"},
                    "mode": 1,
                    "gain_setting": 1,
                    "angle": int(batch.raw_angle[i]),
                    "transmit_duration": 20,
                    "sample_period": 80,
                    "transmit_frequency": 750,
                    "number_of_samples": 150,
                    "data_length": 150,
                    "data": data,
                },
                log_time=t + LOG_DELAY_NS,
                sequence=i,
            )
        writer.finish()
    return _facts(
        batch,
        batch.angle_rad,
        topic="/ping360/device_data",
        message_type=name,
        mounting=AXIS.describe(),
        n_messages=len(batch),
        range_step_m=1500.0 * 80 * 12.5e-9,
    )


def ros2_custom_bins(path: Path, rng: np.random.Generator) -> dict[str, object]:
    """A custom type with an array of bin structs, read through a mapping; uncompressed chunks."""

    batch = ping_sequence(60, 64, rng)
    name = "lab_sonar/msg/Echo"
    text = (
        f"{_ECHO_DEF}{_SEP}\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
        f"{_SEP}\nMSG: lab_sonar/Bin\n{_BIN_DEF}"
    )
    degrees = np.asarray(np.degrees(batch.angle_rad), np.float32).astype(np.float64)
    step = np.float32(6.0 / 64)
    with path.open("wb") as f:
        writer: Any = Ros2Writer(f, chunk_size=4096, compression=CompressionType.NONE)
        schema = writer.register_msgdef(name, text)
        for i in range(len(batch)):
            t = int(batch.t_ns[i])
            bins = [
                {"distance": float((k + 0.5) * step), "intensity": int(v)}
                for k, v in enumerate(batch.intensities[i].astype(np.uint8))
            ]
            writer.write_message(
                "/lab_sonar/echo",
                schema,
                {
                    "header": {"stamp": _stamp(t), "frame_id": "sonar"},
                    "angle": float(degrees[i]),
                    "bin_distance_step": float(step),
                    "bins": bins,
                },
                log_time=t + LOG_DELAY_NS,
                sequence=i,
            )
        writer.finish()
    return _facts(
        batch,
        np.radians(degrees),
        topic="/lab_sonar/echo",
        message_type=name,
        mapping=CUSTOM_BINS_MAPPING,
        n_messages=len(batch),
        range_step_m=float(step),
    )


def ros2_projected(path: Path, rng: np.random.Generator) -> dict[str, object]:
    """ProjectedSonarImage with two beams (two consecutive head angles) per message."""

    batch = ping_sequence(100, 90, rng)
    name = "marine_acoustic_msgs/msg/ProjectedSonarImage"
    n_ranges = 90
    ranges = ((np.arange(n_ranges) + 0.5) * (6.0 / n_ranges)).astype(np.float32)
    pairs = len(batch) // 2
    # Both beams of a message share its stamp: the second ping takes the first one's time.
    times = np.repeat(batch.t_ns[0::2], 2)
    with path.open("wb") as f:
        writer: Any = Ros2Writer(f, chunk_size=4096, compression=CompressionType.ZSTD)
        schema = writer.register_msgdef(name, message_definition(name, "ros2"))
        for m in range(pairs):
            a = batch.angle_rad[2 * m : 2 * m + 2]
            image = batch.intensities[2 * m : 2 * m + 2].astype(np.uint8).T  # [range][beam]
            t = int(times[2 * m])
            writer.write_message(
                "/sonar/projected",
                schema,
                {
                    "header": {"stamp": _stamp(t), "frame_id": "sonar"},
                    "ping_info": {
                        "frequency": 750000.0,
                        "sound_speed": 1500.0,
                        "tx_beamwidths": [0.03, 0.03],
                        "rx_beamwidths": [0.03, 0.03],
                    },
                    "beam_directions": [{"x": 0.0, "y": float(np.sin(v)), "z": float(np.cos(v))} for v in a],
                    "ranges": ranges.tolist(),
                    "image": {"is_bigendian": False, "dtype": 0, "beam_count": 2, "data": image.tobytes()},
                },
                log_time=t + LOG_DELAY_NS,
                sequence=m,
            )
        writer.finish()
    truth = PingBatch(
        t_ns=times,
        raw_angle=batch.angle_rad,
        angle_rad=batch.angle_rad,
        range_start_m=np.full(len(batch), ranges[0]),
        range_step_m=np.full(len(batch), ranges[1] - ranges[0]),
        n_samples=batch.n_samples,
        intensities=batch.intensities,
    )
    return _facts(truth, batch.angle_rad, topic="/sonar/projected", message_type=name, n_messages=pairs)


def two_sonars(path: Path, rng: np.random.Generator) -> dict[str, object]:
    """Two Ping360 heads on one vehicle, one topic each: the reader must be told which to read."""

    store = make_typestore("ros2")
    name = "ping360_sonar_msgs/msg/SonarEcho"
    facts: dict[str, object] = {}
    streams = []
    for k, topic in enumerate(("/sonar/port", "/sonar/starboard")):
        batch = ping_sequence(50, 60, rng)
        shifted = PingBatch(
            t_ns=batch.t_ns + k * 10_000_000,
            raw_angle=np.asarray(wrap(to_rad(batch.raw_angle - 200.0, "grad"))),
            angle_rad=batch.angle_rad,
            range_start_m=batch.range_start_m,
            range_step_m=batch.range_step_m,
            n_samples=batch.n_samples,
            intensities=batch.intensities,
            raw_angle_unit="rad",
        )
        _name, payloads = encode_pings(shifted, store, dialect="ros2", message="sonar_echo")
        streams.append((topic, shifted, payloads))
        angle = np.asarray(shifted.raw_angle, np.float32).astype(np.float64)
        facts[topic] = _facts(shifted, angle, topic=topic, message_type=name, n_messages=len(shifted))
    with path.open("wb") as f:
        writer: Any = McapWriter(f, chunk_size=4096, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library="data_fixtures/gen_mcap.py")
        schema_id = writer.register_schema(name, "ros2msg", message_definition(name, "ros2").encode())
        events = []
        for topic, batch, payloads in streams:
            channel = writer.register_channel(topic, "cdr", schema_id)
            events += [(int(t), channel, p) for t, p in zip(batch.t_ns.tolist(), payloads, strict=True)]
        for t, channel, payload in sorted(events, key=lambda e: (e[0], e[1])):
            writer.add_message(channel, log_time=t, data=payload, publish_time=t)
        writer.finish()
    return {"topics": facts}


FIXTURES = (
    ("mcap-ros2-sonarecho.mcap", ros2_sonarecho),
    ("mcap-ros2-rawsonarimage.mcap", ros2_rawsonarimage),
    ("mcap-ros1-sonarecho.mcap", ros1_sonarecho),
    ("mcap-ros2-rawping.mcap", ros2_rawping),
    ("mcap-ros2-custom-bins.mcap", ros2_custom_bins),
    ("mcap-ros2-projected.mcap", ros2_projected),
    ("mcap-two-sonars.mcap", two_sonars),
)


def generate(root: Path) -> dict[str, dict[str, object]]:
    """Write every MCAP fixture under ``root/data_fixtures`` and return their golden facts.

    The facts are also written to ``root/data_fixtures/mcap-golden.json``, keyed like
    ``golden.json`` by the path from the repository root.
    """
    out = root / "data_fixtures"
    out.mkdir(parents=True, exist_ok=True)
    golden: dict[str, dict[str, object]] = {}
    for k, (name, make) in enumerate(FIXTURES):
        rng = np.random.default_rng(20261214 + k)
        golden[f"data_fixtures/{name}"] = make(out / name, rng)
    (out / "mcap-golden.json").write_text(json.dumps(golden, indent=2) + "\n", encoding="utf-8")
    return golden


if __name__ == "__main__":
    facts = generate(ROOT)
    for path, fact in facts.items():
        size = (ROOT / path).stat().st_size
        print(f"{path} ({size} bytes): {fact}")

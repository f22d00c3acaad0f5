"""Generate logs as the field records them: many topics, and sonars of types sonarlab has no adapter for.

Run from the repository root: ``python data_fixtures/gen_custom.py`` (``make_fixtures.py`` calls
:func:`generate` too). It writes these files and ``data_fixtures/custom-golden.json``:

- ``rosbag1-26-topics.bag``: a ROS1 bag of a vehicle's dive, written with rosbags' ROS1
  ``Writer`` and its Noetic typestore: ``/rosout``, ``/tf``, an IMU, odometry, diagnostics, a
  camera (``CameraInfo`` and small ``Image`` messages), a laser scan (an array of ranges, and an
  ``angle_min`` that never changes), a GPS fix, a battery... 26 topics, and one sonar: a Tritech
  MiniKing-like ``tritech_miniking/msg/ScanLine`` (a custom type registered with
  ``get_types_from_msg``) whose ``bearing`` counts Tritech steps (6400 a turn) over a sector
  of 2400..4000, with a ``range_resolution`` in metres and ``uint8[] bins``.
- ``rosbag2-ping360-custom-sqlite3``: a ROS2 bag (sqlite3, rosbags' ``Writer``, metadata
  version 9 with the message definitions) of a net-pen survey: a custom
  ``sensors/msg/Ping360`` with ``angle_ping360`` in gradians turning 0..398, an ``angle_step``
  (gradians between pings: not a range step), a ``range_m`` setting and ``uint8[] data``, beside
  ``/imu`` and ``/depth``.
- ``mcap-custom-imagenex.mcap``: an MCAP file written with the ``mcap`` library's own ``Writer``
  (a ``ros2msg`` schema, CDR messages serialized by rosbags): a custom
  ``imagenex_881a/msg/Scan`` with ``head_position`` in radians sweeping +-1.2, ``bin_size`` and
  ``uint16[] echoes``, beside ``/imu`` and ``/rosout``.

The golden facts come from the generated values (the truth): each file's sonar topic, type,
ping count, raw angles and the SHA-256 of its samples, the mapping and mounting a correct
suggestion gives, and the topics.
"""

from __future__ import annotations

import hashlib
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

T0_NS = 1_780_308_000_000_000_000  # 2026-06-01T10:00:00Z
BAG1 = "data_fixtures/rosbag1-26-topics.bag"
BAG2 = "data_fixtures/rosbag2-ping360-custom-sqlite3"
MCAP = "data_fixtures/mcap-custom-imagenex.mcap"

MINIKING = "tritech_miniking/msg/ScanLine"
MINIKING_DEF = """Header header
uint16 bearing
float32 range_resolution
float32 range
uint8 gain
uint8[] bins
"""
PING360 = "sensors/msg/Ping360"
PING360_DEF = """std_msgs/Header header
uint16 angle_ping360
uint16 angle_step
float32 range_m
uint16 transmit_frequency
uint8 gain
uint8[] data
"""
IMAGENEX = "imagenex_881a/msg/Scan"
IMAGENEX_DEF = """std_msgs/Header header
float64 head_position
float32 bin_size
uint16[] echoes
"""

# Base types: the zero a default message holds.
_ZEROS = {"string": "", "bool": False, "float32": 0.0, "float64": 0.0}


def default_message(store: Any, name: str, /, **values: Any) -> Any:
    """A message of type ``name`` with every field zero or empty, but ``values``.

    Nested fields are given as dicts (``header={"frame_id": "base"}``), built recursively.
    """
    fields = store.fielddefs[name][1]
    kwargs: dict[str, Any] = {}
    for fname, (node, desc) in fields:
        given = values.pop(fname, None)
        kind = int(node)
        if kind == 1:  # BASE
            kwargs[fname] = given if given is not None else _ZEROS.get(str(desc[0]), 0)
        elif kind == 2:  # NAME
            nested = given if isinstance(given, dict) else {}
            kwargs[fname] = (
                given
                if given is not None and not isinstance(given, dict)
                else default_message(store, str(desc), **nested)
            )
        else:  # ARRAY or SEQUENCE
            (enode, edesc), length = desc
            if given is not None:
                kwargs[fname] = given
            elif int(enode) == 1 and str(edesc[0]) != "string":
                dtype = {"float32": np.float32, "float64": np.float64, "bool": np.bool_}.get(
                    str(edesc[0]), np.dtype(str(edesc[0]).replace("byte", "uint8").replace("char", "uint8"))
                )
                kwargs[fname] = np.zeros(length if kind == 3 else 0, dtype=dtype)
            elif int(enode) == 2 and kind == 3:
                kwargs[fname] = [default_message(store, str(edesc)) for _ in range(length)]
            else:
                kwargs[fname] = [""] * length if kind == 3 else []
    if values:
        msg = f"{name} has no fields {sorted(values)}"
        raise TypeError(msg)
    return store.types[name](**kwargs)


def stamp(t_ns: int) -> dict[str, int]:
    return {"sec": t_ns // 1_000_000_000, "nanosec": t_ns % 1_000_000_000}


def profiles(
    n: int, width: int, rng: np.random.Generator, *, peak_at: float = 0.55, top: int = 255
) -> npt.NDArray[np.int64]:
    """Echo profiles: noise and a seabed echo near ``peak_at`` of the range."""
    r = np.arange(width)[None, :]
    bed = (peak_at * width + 4 * np.sin(np.arange(n) / 9.0))[:, None]
    echo = 0.7 * top * np.exp(-(((r - bed) / 3.0) ** 2))
    noise = rng.integers(0, max(2, top // 12), (n, width))
    return np.clip(np.round(echo + noise), 0, top).astype(np.int64)


def sweep(lo: int, hi: int, step: int, n: int) -> npt.NDArray[np.int64]:
    """``n`` angles back and forth between ``lo`` and ``hi``."""
    up = np.arange(lo, hi + 1, step)
    period = np.concatenate([up, up[-2:0:-1]])
    return np.resize(period, n).astype(np.int64)


def digest(samples: npt.NDArray[np.int64], dtype: type[np.generic]) -> str:
    return hashlib.sha256(samples.astype(dtype).tobytes()).hexdigest()


def _remove(target: Path) -> None:
    if target.is_dir():
        shutil.rmtree(target)
    elif target.exists():
        target.unlink()


# -- the ROS1 bag of 26 topics ------------------------------------------------------------------


def _other_topics_ros1(store: Any, n_s: float) -> list[tuple[str, str, float, Any]]:
    """(topic, type, rate in Hz, message maker taking (i, t_ns)) of the vehicle's other topics."""

    def header(t: int, frame: str = "base_link") -> dict[str, Any]:
        return {"stamp": stamp(t), "frame_id": frame}

    log = "rosgraph_msgs/msg/Log"
    ranges = 2.0 + 0.5 * np.cos(np.linspace(-1.5, 1.5, 120)).astype(np.float32)
    makers: list[tuple[str, str, float, Any]] = [
        (
            "/rosout",
            log,
            3.0,
            lambda i, t: default_message(
                store,
                log,
                header=header(t),
                level=2,
                name="/pilot",
                msg=f"waypoint {i} reached",
                file="pilot.py",
                function="step",
                line=80 + i,
            ),
        ),
        (
            "/rosout_agg",
            log,
            1.0,
            lambda i, t: default_message(
                store, log, header=header(t), level=2, name="/pilot", msg=f"heartbeat {i}"
            ),
        ),
        (
            "/tf",
            "tf2_msgs/msg/TFMessage",
            20.0,
            lambda i, t: default_message(
                store,
                "tf2_msgs/msg/TFMessage",
                transforms=[
                    default_message(
                        store,
                        "geometry_msgs/msg/TransformStamped",
                        header=header(t, "odom"),
                        child_frame_id="base_link",
                        transform={"translation": {"x": 0.1 * i}, "rotation": {"w": 1.0}},
                    )
                ],
            ),
        ),
        (
            "/tf_static",
            "tf2_msgs/msg/TFMessage",
            0.2,
            lambda i, t: default_message(
                store,
                "tf2_msgs/msg/TFMessage",
                transforms=[
                    default_message(
                        store,
                        "geometry_msgs/msg/TransformStamped",
                        header=header(t),
                        child_frame_id="sonar",
                        transform={"translation": {"z": -0.3}, "rotation": {"w": 1.0}},
                    )
                ],
            ),
        ),
        (
            "/imu/data",
            "sensor_msgs/msg/Imu",
            10.0,
            lambda i, t: default_message(
                store,
                "sensor_msgs/msg/Imu",
                header=header(t, "imu"),
                orientation={"z": 0.01 * np.sin(i / 10), "w": 1.0},
                angular_velocity={"z": 0.02},
                linear_acceleration={"z": 9.81},
            ),
        ),
        (
            "/imu/mag",
            "sensor_msgs/msg/MagneticField",
            20.0,
            lambda i, t: default_message(
                store,
                "sensor_msgs/msg/MagneticField",
                header=header(t, "imu"),
                magnetic_field={"x": 2.1e-5, "z": -4.3e-5},
            ),
        ),
        (
            "/odometry/filtered",
            "nav_msgs/msg/Odometry",
            5.0,
            lambda i, t: default_message(
                store,
                "nav_msgs/msg/Odometry",
                header=header(t, "odom"),
                child_frame_id="base_link",
                pose={"pose": {"position": {"x": 0.05 * i}, "orientation": {"w": 1.0}}},
            ),
        ),
        (
            "/diagnostics",
            "diagnostic_msgs/msg/DiagnosticArray",
            1.0,
            lambda i, t: default_message(
                store,
                "diagnostic_msgs/msg/DiagnosticArray",
                header=header(t),
                status=[
                    default_message(
                        store,
                        "diagnostic_msgs/msg/DiagnosticStatus",
                        level=0,
                        name="thrusters",
                        message="OK",
                        hardware_id="t200",
                    )
                ],
            ),
        ),
        (
            "/camera/camera_info",
            "sensor_msgs/msg/CameraInfo",
            2.0,
            lambda i, t: default_message(
                store,
                "sensor_msgs/msg/CameraInfo",
                header=header(t, "camera"),
                height=12,
                width=16,
                distortion_model="plumb_bob",
                D=np.array([0.1, -0.02, 0.0, 0.0, 0.0]),
                K=np.array([20.0, 0, 8, 0, 20.0, 6, 0, 0, 1]),
            ),
        ),
        (
            "/camera/image_raw",
            "sensor_msgs/msg/Image",
            2.0,
            lambda i, t: default_message(
                store,
                "sensor_msgs/msg/Image",
                header=header(t, "camera"),
                height=12,
                width=16,
                encoding="mono8",
                step=16,
                data=((np.arange(192) + 3 * i) % 256).astype(np.uint8),
            ),
        ),
        (
            "/scan",
            "sensor_msgs/msg/LaserScan",
            5.0,
            lambda i, t: default_message(
                store,
                "sensor_msgs/msg/LaserScan",
                header=header(t, "laser"),
                angle_min=np.float32(-1.5),
                angle_max=np.float32(1.5),
                angle_increment=np.float32(3.0 / 119),
                range_min=np.float32(0.1),
                range_max=np.float32(10.0),
                ranges=ranges + np.float32(0.01 * i),
                intensities=np.full(120, 100.0, np.float32),
            ),
        ),
        (
            "/altimeter",
            "sensor_msgs/msg/Range",
            10.0,
            lambda i, t: default_message(
                store,
                "sensor_msgs/msg/Range",
                header=header(t, "altimeter"),
                radiation_type=0,
                field_of_view=np.float32(0.1),
                min_range=np.float32(0.3),
                max_range=np.float32(30.0),
                range=np.float32(2.0 + 0.01 * i),
            ),
        ),
        (
            "/depth",
            "std_msgs/msg/Float64",
            10.0,
            lambda i, t: default_message(store, "std_msgs/msg/Float64", data=12.0 + 0.01 * i),
        ),
        (
            "/heading",
            "std_msgs/msg/Float64",
            10.0,
            lambda i, t: default_message(store, "std_msgs/msg/Float64", data=87.0 + 0.1 * i),
        ),
        (
            "/pressure",
            "sensor_msgs/msg/FluidPressure",
            5.0,
            lambda i, t: default_message(
                store, "sensor_msgs/msg/FluidPressure", header=header(t), fluid_pressure=221_000.0 + i
            ),
        ),
        (
            "/water_temperature",
            "sensor_msgs/msg/Temperature",
            1.0,
            lambda i, t: default_message(
                store, "sensor_msgs/msg/Temperature", header=header(t), temperature=11.5
            ),
        ),
        (
            "/gps/fix",
            "sensor_msgs/msg/NavSatFix",
            1.0,
            lambda i, t: default_message(
                store,
                "sensor_msgs/msg/NavSatFix",
                header=header(t, "gps"),
                latitude=43.1,
                longitude=5.9,
                position_covariance=np.full(9, 0.5),
            ),
        ),
        (
            "/battery",
            "sensor_msgs/msg/BatteryState",
            1.0,
            lambda i, t: default_message(
                store,
                "sensor_msgs/msg/BatteryState",
                header=header(t),
                voltage=np.float32(15.9),
                cell_voltage=np.full(4, 3.97, np.float32),
                location="hull",
                serial_number="B-17",
            ),
        ),
        (
            "/joint_states",
            "sensor_msgs/msg/JointState",
            10.0,
            lambda i, t: default_message(
                store,
                "sensor_msgs/msg/JointState",
                header=header(t),
                name=["tilt", "pan"],
                position=np.array([0.1, 0.01 * i]),
                velocity=np.zeros(2),
                effort=np.zeros(2),
            ),
        ),
        (
            "/cmd_vel",
            "geometry_msgs/msg/Twist",
            10.0,
            lambda i, t: default_message(
                store, "geometry_msgs/msg/Twist", linear={"x": 0.4}, angular={"z": 0.01}
            ),
        ),
        (
            "/thrusters/command",
            "std_msgs/msg/Float32MultiArray",
            10.0,
            lambda i, t: default_message(
                store, "std_msgs/msg/Float32MultiArray", data=np.full(6, 0.2, np.float32)
            ),
        ),
        (
            "/leak",
            "std_msgs/msg/Bool",
            0.5,
            lambda i, t: default_message(store, "std_msgs/msg/Bool", data=False),
        ),
        (
            "/mission/state",
            "std_msgs/msg/String",
            0.5,
            lambda i, t: default_message(store, "std_msgs/msg/String", data="SURVEY"),
        ),
        (
            "/clock",
            "rosgraph_msgs/msg/Clock",
            10.0,
            lambda i, t: default_message(store, "rosgraph_msgs/msg/Clock", clock=stamp(t)),
        ),
        (
            "/lights",
            "std_msgs/msg/UInt8",
            0.5,
            lambda i, t: default_message(store, "std_msgs/msg/UInt8", data=40),
        ),
    ]
    del n_s
    return makers


def rosbag1_26_topics(path: Path, rng: np.random.Generator) -> dict[str, object]:
    """The ROS1 bag of a dive with 26 topics, one of them a MiniKing-like sonar (see the module docstring)."""
    from rosbags.rosbag1 import Writer  # noqa: PLC0415
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: PLC0415

    store = get_typestore(Stores.ROS1_NOETIC)
    store.register(get_types_from_msg(MINIKING_DEF, MINIKING))
    # tf2_msgs is not among rosbags' Noetic types: registered as the bag's recorder knew it.
    store.register(
        get_types_from_msg("geometry_msgs/TransformStamped[] transforms\n", "tf2_msgs/msg/TFMessage")
    )
    n, width, period_ns = 200, 160, 40_000_000  # 25 Hz
    bearing = sweep(2400, 4000, 32, n)
    samples = profiles(n, width, rng)
    t = T0_NS + np.arange(n, dtype=np.int64) * period_ns
    duration_s = n * period_ns / 1e9
    events: list[tuple[int, int, str, Any]] = []  # (t_ns, order, topic, message)
    for i in range(n):
        msg = default_message(
            store,
            MINIKING,
            header={"seq": i, "stamp": stamp(int(t[i])), "frame_id": "sonar"},
            bearing=int(bearing[i]),
            range_resolution=np.float32(0.05),
            range=np.float32(0.05 * width),
            gain=40,
            bins=samples[i].astype(np.uint8),
        )
        events.append((int(t[i]) + 2_000_000, 0, "/sonar/miniking", msg))
    types: dict[str, str] = {}
    for k, (topic, msgtype, rate, make) in enumerate(_other_topics_ros1(store, duration_s), start=1):
        if k == 12:  # the sonar's connection comes twelfth, after /rosout and the others
            types["/sonar/miniking"] = MINIKING
        types[topic] = msgtype
        count = max(1, int(duration_s * rate))
        for i in range(count):
            tt = T0_NS + int(i * 1e9 / rate) + 1_000_000 * k
            events.append((tt, k, topic, make(i, tt)))
    writer = Writer(path)
    writer.set_compression(Writer.CompressionFormat.LZ4)
    writer.chunk_threshold = 64 * 1024
    with writer:
        conns = {
            topic: writer.add_connection(topic, msgtype, typestore=store) for topic, msgtype in types.items()
        }
        for tt, _, topic, msg in sorted(events, key=lambda e: (e[0], e[1])):
            writer.write(conns[topic], tt, bytes(store.serialize_ros1(msg, types[topic])))
    return {
        "topics": types,
        "n_topics": len(types),
        "sonar_topic": "/sonar/miniking",
        "message_type": MINIKING,
        "n_pings": n,
        "n_samples": width,
        "raw_angle": bearing.tolist(),
        "t_start_ns": int(t[0]),
        "samples_sha256": digest(samples, np.uint8),
        "mapping": {
            "type": MINIKING,
            "angle": "bearing",
            "angle_unit": "tritech",
            "intensities": "bins",
            "range_step_m": "range_resolution",
        },
        "range_step_m": 0.05,
        "mounting": {"zero": 3200.0, "direction": 1, "unit": "tritech"},
    }


# -- the ROS2 bag of a custom Ping360 type -------------------------------------------------------


def rosbag2_ping360(path: Path, rng: np.random.Generator) -> dict[str, object]:
    """The ROS2 bag of a net-pen survey with a custom Ping360 type (see the module docstring)."""
    from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: PLC0415
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: PLC0415

    store = get_typestore(Stores.ROS2_HUMBLE)
    store.register(get_types_from_msg(PING360_DEF, PING360))
    n, width, period_ns = 240, 300, 35_000_000
    angle = (np.arange(n, dtype=np.int64) * 2) % 400  # a continuous rotation, 2 gradians a ping
    samples = profiles(n, width, rng, peak_at=0.3)
    t = T0_NS + np.arange(n, dtype=np.int64) * period_ns
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3)
    with writer:
        sonar = writer.add_connection("/ping360/data", PING360, typestore=store)
        imu = writer.add_connection("/imu", "sensor_msgs/msg/Imu", typestore=store)
        depth = writer.add_connection("/depth", "std_msgs/msg/Float32", typestore=store)
        for i in range(n):
            tt = int(t[i])
            msg = default_message(
                store,
                PING360,
                header={"stamp": stamp(tt), "frame_id": "ping360"},
                angle_ping360=int(angle[i]),
                angle_step=2,
                range_m=np.float32(15.0),
                transmit_frequency=750,
                gain=1,
                data=samples[i].astype(np.uint8),
            )
            writer.write(sonar, tt + 1_500_000, bytes(store.serialize_cdr(msg, PING360)))
            if i % 2 == 0:
                imu_msg = default_message(
                    store,
                    "sensor_msgs/msg/Imu",
                    header={"stamp": stamp(tt), "frame_id": "imu"},
                    orientation={"w": 1.0},
                )
                writer.write(imu, tt, bytes(store.serialize_cdr(imu_msg, "sensor_msgs/msg/Imu")))
            if i % 7 == 0:
                d = default_message(store, "std_msgs/msg/Float32", data=np.float32(6.0 + 0.01 * i))
                writer.write(depth, tt, bytes(store.serialize_cdr(d, "std_msgs/msg/Float32")))
    return {
        "topics": {"/ping360/data": PING360, "/imu": "sensor_msgs/msg/Imu", "/depth": "std_msgs/msg/Float32"},
        "sonar_topic": "/ping360/data",
        "message_type": PING360,
        "n_pings": n,
        "n_samples": width,
        "raw_angle": angle.tolist(),
        "t_start_ns": int(t[0]),
        "samples_sha256": digest(samples, np.uint8),
        "mapping": {
            "type": PING360,
            "angle": "angle_ping360",
            "angle_unit": "grad",
            "intensities": "data",
            "range_step_m": 15.0 / width,
        },
        "range_step_m": 15.0 / width,
        "mounting": {"zero": 200.0, "direction": 1, "unit": "grad"},
    }


# -- the MCAP file of a custom Imagenex type ------------------------------------------------------


def mcap_imagenex(path: Path, rng: np.random.Generator) -> dict[str, object]:
    """The MCAP file written with the ``mcap`` library's Writer (see the module docstring)."""
    from mcap.writer import CompressionType  # noqa: PLC0415
    from mcap.writer import Writer as McapWriter  # noqa: PLC0415
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: PLC0415

    store = get_typestore(Stores.ROS2_HUMBLE)
    store.register(get_types_from_msg(IMAGENEX_DEF, IMAGENEX))
    n, width, period_ns = 150, 250, 50_000_000
    steps = np.round(np.linspace(-1.2, 1.2, 41), 6)
    head = np.resize(np.concatenate([steps, steps[-2:0:-1]]), n)
    samples = profiles(n, width, rng, peak_at=0.4, top=4095)  # 12-bit echoes
    t = T0_NS + np.arange(n, dtype=np.int64) * period_ns
    sep = "=" * 80
    header_def = "builtin_interfaces/Time stamp\nstring frame_id\n"
    schema_text = (
        f"{IMAGENEX_DEF}{sep}\nMSG: std_msgs/Header\n{header_def}{sep}\nMSG: builtin_interfaces/Time\n"
        "int32 sec\nuint32 nanosec\n"
    )
    with path.open("wb") as f:
        writer: Any = McapWriter(f, chunk_size=16 * 1024, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library="data_fixtures/gen_custom.py")
        scan_schema = writer.register_schema(IMAGENEX, "ros2msg", schema_text.encode())
        imu_text = store.generate_msgdef("sensor_msgs/msg/Imu", ros_version=2)[0]
        imu_schema = writer.register_schema("sensor_msgs/msg/Imu", "ros2msg", imu_text.encode())
        scan = writer.register_channel("/imagenex/scan", "cdr", scan_schema)
        imu = writer.register_channel("/imu", "cdr", imu_schema)
        for i in range(n):
            tt = int(t[i])
            msg = default_message(
                store,
                IMAGENEX,
                header={"stamp": stamp(tt), "frame_id": "imagenex"},
                head_position=float(head[i]),
                bin_size=np.float32(0.02),
                echoes=samples[i].astype(np.uint16),
            )
            data = bytes(store.serialize_cdr(msg, IMAGENEX))
            writer.add_message(scan, log_time=tt + 1_000_000, data=data, publish_time=tt, sequence=i)
            if i % 3 == 0:
                imu_msg = default_message(
                    store, "sensor_msgs/msg/Imu", header={"stamp": stamp(tt)}, orientation={"w": 1.0}
                )
                raw = bytes(store.serialize_cdr(imu_msg, "sensor_msgs/msg/Imu"))
                writer.add_message(imu, log_time=tt, data=raw, publish_time=tt, sequence=i)
        writer.finish()
    return {
        "topics": {"/imagenex/scan": IMAGENEX, "/imu": "sensor_msgs/msg/Imu"},
        "sonar_topic": "/imagenex/scan",
        "message_type": IMAGENEX,
        "n_pings": n,
        "n_samples": width,
        "raw_angle": head.tolist(),
        "t_start_ns": int(t[0]),
        "samples_sha256": digest(samples, np.uint16),
        "mapping": {
            "type": IMAGENEX,
            "angle": "head_position",
            "angle_unit": "rad",
            "intensities": "echoes",
            "range_step_m": "bin_size",
        },
        "range_step_m": float(np.float32(0.02)),
        "mounting": {"zero": 0.0, "direction": 1, "unit": "rad"},
    }


FIXTURES = ((BAG1, rosbag1_26_topics), (BAG2, rosbag2_ping360), (MCAP, mcap_imagenex))


def generate(root: Path) -> dict[str, dict[str, object]]:
    """Write the fixtures under ``root/data_fixtures`` and return their golden facts.

    Also writes ``root/data_fixtures/custom-golden.json``. Existing fixtures of these names are
    replaced (rosbags' writers never overwrite).
    """
    (root / "data_fixtures").mkdir(parents=True, exist_ok=True)
    golden: dict[str, dict[str, object]] = {}
    for k, (name, make) in enumerate(FIXTURES):
        target = root / name
        _remove(target)
        golden[name] = make(target, np.random.default_rng(20261218 + k))
    (root / "data_fixtures" / "custom-golden.json").write_text(
        json.dumps(golden, indent=1) + "\n", encoding="utf-8"
    )
    return golden


if __name__ == "__main__":
    for name, fact in generate(ROOT).items():
        print(f"{name}: {fact['n_pings']} pings on {fact['sonar_topic']} ({fact['message_type']})")

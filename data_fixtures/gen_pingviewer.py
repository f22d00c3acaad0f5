"""Generate the Ping Viewer ``.bin`` fixtures and their golden facts.

Run from the repository root: ``python data_fixtures/gen_pingviewer.py``. It writes
``data_fixtures/pingviewer-*.bin`` and ``data_fixtures/pingviewer-golden.json``. ``generate(root)``
is what ``make_fixtures.py`` (and the staleness test) calls: it writes the logs under
``root / "data_fixtures"`` and returns the golden facts, keyed by path relative to ``root``.

The ping-protocol messages (payload layout and checksum) are packed by brping's ``PingMessage``,
except ``ascii_text``, which brping 0.2.5 cannot pack (see :func:`ascii_text`).
The Qt container around them is written here with ``struct``, as Ping Viewer writes it: the
header, then records of a time string and a byte array. The record cuts are deterministic (a
seeded generator). Some messages are split across two or three records, at awkward places too:
after the ``B``, inside the 8-byte header, before the last checksum byte. Some records hold
several messages, and empty and null byte arrays occur.

- ``pingviewer-20260601-100000000.bin``: written like the official app (UTF-16BE strings). It
  holds 60 Ping360 ``device_data`` pings of a back-and-forth sector sweep with 50 to 200 samples,
  one of which carries only 6 samples. Device information, protocol version and text messages
  are mixed in; these are to be skipped.
- ``pingviewer-utf8-20251231-235959500.bin``: written like a third-party logger (UTF-8 strings,
  null build strings). It holds 30 ``auto_device_data`` pings of a continuous rotation that
  wraps past 399 gradians, and the log starts just before midnight on New Year's Eve.
"""

from __future__ import annotations

import calendar
import hashlib
import json
import struct
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
from brping import definitions
from brping.pingmessage import PingMessage, PingParser

ROOT = Path(__file__).resolve().parent.parent
MAGIC = "PingViewer sensor log file"
QT_NULL = 0xFFFFFFFF
SPEED_OF_SOUND = 1500.0

OFFICIAL = "data_fixtures/pingviewer-20260601-100000000.bin"
THIRD_PARTY = "data_fixtures/pingviewer-utf8-20251231-235959500.bin"
PERSIAN = "data_fixtures/pingviewer-fa-20260612-143015250.bin"
PERSIAN_UTF8 = "data_fixtures/pingviewer-fa-utf8-20260612-150000000.bin"
PERSIAN_ZERO = "\u06f0"  # EXTENDED ARABIC-INDIC DIGIT ZERO: the digits of a Persian-locale Windows
RESECTORED = "data_fixtures/pingviewer-resectored-20260614-091500000.bin"


# -- the Qt container --------------------------------------------------------------------------


def qstring(text: str | None, encoding: str) -> bytes:
    """A QString in a QDataStream: u32 byte count (0xFFFFFFFF for null), then the text."""
    if text is None:
        return struct.pack(">I", QT_NULL)
    raw = text.encode(encoding)
    return struct.pack(">I", len(raw)) + raw


def qbytes(data: bytes | None) -> bytes:
    """A QByteArray in a QDataStream: u32 byte count (0xFFFFFFFF for null), then the bytes."""
    if data is None:
        return struct.pack(">I", QT_NULL)
    return struct.pack(">I", len(data)) + data


def elapsed_text(ms: int, zero: str = "0") -> str:
    """Elapsed milliseconds as Ping Viewer writes them: ``hh:mm:ss.zzz``, a time of day.

    ``zero`` is the digit zero of the logging computer's locale: Ping Viewer writes the time with
    the system's digits, ``"\u06f0"`` (Extended Arabic-Indic) on a Persian Windows, for example.
    The separators stay ASCII.
    """
    h, rest = divmod(ms, 3_600_000)
    m, rest = divmod(rest, 60_000)
    s, z = divmod(rest, 1000)
    text = f"{h % 24:02d}:{m:02d}:{s:02d}.{z:03d}"
    return text if zero == "0" else text.translate({ord("0") + d: chr(ord(zero) + d) for d in range(10)})


@dataclass(frozen=True)
class Build:
    """The header's build and sensor fields."""

    commit: str | None = "4f1d8c2"
    date: str | None = "Thu Jan 11 14:12:05 2024"
    tag: str | None = "v2.4.1"
    os_name: str | None = "Ubuntu 22.04.4 LTS"
    os_version: str | None = "22.04"
    version: int = 1
    family: int = 1
    sensor_type: int = 2


def header(encoding: str, build: Build) -> bytes:
    """The log header: magic, version, five build strings, sensor family and type."""
    out = qstring(MAGIC, encoding) + struct.pack(">I", build.version)
    for text in (build.commit, build.date, build.tag, build.os_name, build.os_version):
        out += qstring(text, encoding)
    return out + struct.pack(">ii", build.family, build.sensor_type)


def record(ms: int, data: bytes | None, encoding: str, zero: str = "0") -> bytes:
    """One log record: the elapsed time string (in the digits of ``zero``) and the device bytes."""
    return qstring(elapsed_text(ms, zero), encoding) + qbytes(data)


# -- ping-protocol messages, packed by brping ---------------------------------------------------


def pack(message_id: int, **fields: object) -> bytes:
    """A whole ping-protocol message (header, payload, checksum) packed by brping."""
    message = PingMessage(message_id)
    for name, value in fields.items():
        setattr(message, name, value)
    return bytes(message.pack_msg_data())


def device_data(
    angle: int,
    samples: npt.NDArray[np.uint8],
    *,
    number_of_samples: int | None = None,
    sample_period: int = 2222,
    transmit_frequency: int = 750,
    gain_setting: int = 1,
    transmit_duration: int = 40,
) -> bytes:
    """A Ping360 ``device_data`` (2300) message; ``number_of_samples`` is the setting."""
    data = bytearray(samples.astype(np.uint8).tobytes())
    return pack(
        definitions.PING360_DEVICE_DATA,
        mode=1,
        gain_setting=gain_setting,
        angle=angle,
        transmit_duration=transmit_duration,
        sample_period=sample_period,
        transmit_frequency=transmit_frequency,
        number_of_samples=len(data) if number_of_samples is None else number_of_samples,
        data_length=len(data),
        data=data,
    )


def auto_device_data(
    angle: int,
    samples: npt.NDArray[np.uint8],
    *,
    start_angle: int = 0,
    stop_angle: int = 399,
    num_steps: int = 1,
    delay: int = 0,
    sample_period: int = 1111,
    transmit_frequency: int = 800,
    gain_setting: int = 0,
    transmit_duration: int = 20,
) -> bytes:
    """A Ping360 ``auto_device_data`` (2301) message."""
    data = bytearray(samples.astype(np.uint8).tobytes())
    return pack(
        definitions.PING360_AUTO_DEVICE_DATA,
        mode=1,
        gain_setting=gain_setting,
        angle=angle,
        transmit_duration=transmit_duration,
        sample_period=sample_period,
        transmit_frequency=transmit_frequency,
        start_angle=start_angle,
        stop_angle=stop_angle,
        num_steps=num_steps,
        delay=delay,
        number_of_samples=len(data),
        data_length=len(data),
        data=data,
    )


def device_information() -> bytes:
    """A common ``device_information`` (4) reply from a Ping360."""
    return pack(
        definitions.COMMON_DEVICE_INFORMATION,
        device_type=2,
        device_revision=1,
        firmware_version_major=3,
        firmware_version_minor=3,
        firmware_version_patch=4,
        reserved=0,
    )


def protocol_version() -> bytes:
    """A common ``protocol_version`` (5) reply."""
    return pack(
        definitions.COMMON_PROTOCOL_VERSION, version_major=1, version_minor=0, version_patch=0, reserved=0
    )


def ascii_text(text: str) -> bytes:
    """A common ``ascii_text`` (3) message, packed here: brping 0.2.5 cannot build one.

    (``PingMessage(COMMON_ASCII_TEXT)`` fails in its constructor: it gives the variable-length
    field an initial value only for the messages of its ``variable_msgs``, not ``asciiMsgs``.)
    The bytes are checked against brping's own parser, which does read ascii_text.
    """
    payload = text.encode("ascii")
    head = struct.pack("<2sHHBB", b"BR", len(payload), definitions.COMMON_ASCII_TEXT, 0, 0)
    body = head + payload
    out = body + struct.pack("<H", sum(body) & 0xFFFF)
    parser = PingParser()
    states = [parser.parse_byte(b) for b in out]
    assert states[-1] == PingParser.NEW_MESSAGE
    assert parser.rx_msg.ascii_message == payload
    return out


# -- logs ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Message:
    """A message of the device stream and when it arrived (ms since logging started)."""

    data: bytes
    ms: int
    ping: dict[str, object] | None = None


def echoes(angle_grad: int, n: int, rng: np.random.Generator) -> npt.NDArray[np.uint8]:
    """A plausible 8-bit profile: noise, a seabed echo whose range grows off the vertical."""
    off_axis = np.radians((angle_grad - 200) * 0.9)
    bed = 0.55 * n / max(np.cos(off_axis), 0.3)
    r = np.arange(n)
    peak = 180.0 * np.exp(-(((r - bed) / 4.0) ** 2))
    tail = 60.0 * np.exp(-np.maximum(r - bed, 0) / 12.0) * (r > bed)
    return np.asarray(np.clip(peak + tail + rng.integers(0, 25, n), 0, 255), np.uint8)


def cut_records(
    messages: list[Message],
    rng: np.random.Generator,
    *,
    p_split: float,
    p_join: float,
    forced_splits: dict[int, list[int]],
    empty_after: dict[int, bytes | None],
) -> tuple[list[tuple[int, bytes | None]], list[int]]:
    """Cut the device stream into records; return them and each message's start record time.

    ``forced_splits`` maps a message index to cuts inside it (byte offsets from its start);
    ``empty_after`` maps a record index to an empty (``b""``) or null (None) record after it.
    """
    stream = b"".join(m.data for m in messages)
    starts = np.cumsum([0] + [len(m.data) for m in messages])
    cuts: set[int] = set()
    for i, m in enumerate(messages):
        if i == 0 or rng.random() >= p_join:
            cuts.add(int(starts[i]))
        inside = list(forced_splits.get(i, []))
        if rng.random() < p_split:
            inside += sorted(rng.choice(np.arange(1, len(m.data)), size=rng.integers(1, 3), replace=False))
        cuts.update(int(starts[i]) + int(c) for c in inside)
    bounds = [*sorted(cuts), len(stream)]
    records: list[tuple[int, bytes | None]] = []
    record_ms: list[int] = []
    for k in range(len(bounds) - 1):
        a, b = bounds[k], bounds[k + 1]
        i = int(np.searchsorted(starts, a, side="right")) - 1  # the message holding byte a
        ms = messages[i].ms if a == starts[i] else messages[i].ms + 1 + (a - int(starts[i])) % 3
        records.append((ms, stream[a:b]))
        record_ms.append(ms)
        if k in empty_after:
            records.append((ms, empty_after[k]))
    start_ms = [record_ms[int(np.searchsorted(bounds, s, side="right")) - 1] for s in starts[:-1]]
    return records, start_ms


def local_ns(stamp: str) -> int:
    """``YYYYMMDD-hhmmsszzz`` read as UTC, in ns since the epoch."""
    t = calendar.timegm(time.strptime(stamp[:15], "%Y%m%d-%H%M%S"))
    return t * 1_000_000_000 + int(stamp[15:]) * 1_000_000


def facts(
    path: Path,
    messages: list[Message],
    start_ms: list[int],
    records: list[tuple[int, bytes | None]],
    t0_ns: int,
    encoding: str,
    build: Build,
    zero: str = "0",
) -> dict[str, object]:
    """What a correct reader must find in the log, from what the generator put there."""
    pings = [(m.ping, ms) for m, ms in zip(messages, start_ms, strict=True) if m.ping is not None]
    skipped: dict[str, int] = {}
    for m in messages:
        if m.ping is None:
            key = str(struct.unpack_from("<H", m.data, 4)[0])
            skipped[key] = skipped.get(key, 0) + 1

    def column(name: str) -> list[int]:
        return [int(str(p[name])) for p, _ in pings]

    # Which record holds each message's first and last byte: split pings, packed records.
    sizes = [len(m.data) for m in messages]
    first_byte = np.cumsum([0, *sizes])[:-1]
    last_byte = first_byte + np.asarray(sizes) - 1
    record_ends = np.cumsum([len(d) for _, d in records if d])
    first_record = np.searchsorted(record_ends, first_byte, side="right")
    last_record = np.searchsorted(record_ends, last_byte, side="right")
    is_ping = np.array([m.ping is not None for m in messages])
    starts_per_record = np.bincount(first_record, minlength=len(record_ends))
    periods = column("sample_period")
    t = [t0_ns + ms * 1_000_000 for _, ms in pings]
    return {
        "size_bytes": path.stat().st_size,
        "string_encoding": encoding,
        "time_digits": f"U+{ord(zero):04X}",
        "header": {
            "commit": build.commit or "",
            "date": build.date or "",
            "tag": build.tag or "",
            "os_name": build.os_name or "",
            "os_version": build.os_version or "",
            "sensor_family": build.family,
            "sensor_type": build.sensor_type,
        },
        "n_records": len(records),
        "n_empty_records": sum(1 for _, d in records if not d),
        "n_records_with_several_messages": int((starts_per_record >= 2).sum()),
        "n_split_pings": int((is_ping & (last_record > first_record)).sum()),
        "n_pings": len(pings),
        "t_start_ns": min(t),
        "t_end_ns": max(t),
        "elapsed_ms": [ms for _, ms in pings],
        "message_type": sorted({str(p["type"]) for p, _ in pings}),
        "raw_angle": column("angle"),
        "n_samples": column("n_samples"),
        "gain": column("gain_setting"),
        "frequency_hz": [f * 1000 for f in column("transmit_frequency")],
        "sample_period": periods,
        "range_step_m_at_1500": [SPEED_OF_SOUND * sp * 12.5e-9 for sp in periods],
        "samples_sha256": hashlib.sha256(b"".join(bytes(p["samples"]) for p, _ in pings)).hexdigest(),  # type: ignore[call-overload]
        "skipped": skipped,
    }


def official_log(path: Path, rng: np.random.Generator) -> dict[str, object]:
    """The UTF-16BE log with device_data pings (see the module docstring)."""
    sweep = np.concatenate([np.arange(170, 231, 4), np.arange(226, 169, -4)])
    angles = np.resize(sweep, 60)
    counts = np.where(np.arange(60) % 7 == 3, 200, 120)
    counts[[10, 41]] = 50
    counts[25] = 6  # a ping that carries far fewer samples than its neighbours
    messages = [Message(device_information(), 12), Message(protocol_version(), 13)]
    ms = 60
    for i, (angle, n) in enumerate(zip(angles.tolist(), counts.tolist(), strict=True)):
        samples = echoes(angle, n, rng)
        period = 2222 if i < 40 else 1111  # the range changes after ping 40
        messages.append(
            Message(
                device_data(angle, samples, number_of_samples=120 if n == 6 else n, sample_period=period),
                ms,
                {
                    "type": "ping360.device_data",
                    "angle": angle,
                    "n_samples": n,
                    "samples": samples.tobytes(),
                    "gain_setting": 1,
                    "transmit_frequency": 750,
                    "sample_period": period,
                },
            )
        )
        ms += 38 + int(rng.integers(0, 5))
        if i == 29:
            messages.append(Message(ascii_text("sector scan 170-230"), ms))
            messages.append(Message(device_information(), ms + 5))
            ms += 10
    forced = {2: [1], 5: [5], 8: [3, 130], 12: [124], 30: [7]}  # after 'B', in the header, ...
    records, start_ms = cut_records(
        messages, rng, p_split=0.25, p_join=0.2, forced_splits=forced, empty_after={4: b"", 9: None, 20: b""}
    )
    build = Build()
    blob = header("utf-16-be", build) + b"".join(record(t, d, "utf-16-be") for t, d in records)
    path.write_bytes(blob)
    return facts(path, messages, start_ms, records, local_ns(path.stem[-18:]), "utf-16-be", build)


def third_party_log(path: Path, rng: np.random.Generator) -> dict[str, object]:
    """The UTF-8 log with auto_device_data pings (see the module docstring)."""
    messages = [Message(protocol_version(), 40)]
    ms = 120
    for i in range(30):
        angle = (16 * i + 300) % 400
        samples = echoes(angle, 100, rng)
        messages.append(
            Message(
                auto_device_data(angle, samples, num_steps=16),
                ms,
                {
                    "type": "ping360.auto_device_data",
                    "angle": angle,
                    "n_samples": 100,
                    "samples": samples.tobytes(),
                    "gain_setting": 0,
                    "transmit_frequency": 800,
                    "sample_period": 1111,
                },
            )
        )
        ms += 25
    records, start_ms = cut_records(
        messages, rng, p_split=0.2, p_join=0.3, forced_splits={3: [2], 17: [110]}, empty_after={6: None}
    )
    build = Build(
        commit=None, date=None, tag="pvlog 0.3 (é)", os_name="Raspbian GNU/Linux 11", os_version="11"
    )
    blob = header("utf-8", build) + b"".join(record(t, d, "utf-8") for t, d in records)
    path.write_bytes(blob)
    return facts(path, messages, start_ms, records, local_ns(path.stem[-18:]), "utf-8", build)


def persian_log(path: Path, rng: np.random.Generator, encoding: str) -> dict[str, object]:
    """A log from a Persian-locale computer: its time strings carry Extended Arabic-Indic digits.

    UTF-16BE (the official app on Windows): ``device_data`` pings of a sector sweep. UTF-8 (a
    third-party logger): ``auto_device_data`` pings of a continuous rotation, and each digit is
    two bytes, so the time strings are 21 bytes long. The elapsed times start near two hours
    and cross 02:00:00, so that every digit occurs.
    """
    auto = encoding == "utf-8"
    messages = [Message(device_information(), 7_198_400)]
    ms = 7_198_470  # 01:59:58.470 since logging started
    sweep = np.concatenate([np.arange(150, 251, 5), np.arange(245, 150, -5)])
    for i in range(36 if auto else 48):
        angle = int((12 * i + 100) % 400) if auto else int(sweep[i % len(sweep)])
        n = 90 if auto else 110
        samples = echoes(angle, n, rng)
        period = 1111 if auto else 2222
        message = auto_device_data(angle, samples, num_steps=12) if auto else device_data(angle, samples)
        ping: dict[str, object] = {
            "type": "ping360.auto_device_data" if auto else "ping360.device_data",
            "angle": angle,
            "n_samples": n,
            "samples": samples.tobytes(),
            "gain_setting": 0 if auto else 1,
            "transmit_frequency": 800 if auto else 750,
            "sample_period": period,
        }
        messages.append(Message(message, ms, ping))
        ms += 37 + int(rng.integers(0, 7))
    records, start_ms = cut_records(
        messages,
        rng,
        p_split=0.25,
        p_join=0.35 if auto else 0.2,
        forced_splits={4: [1], 9: [6]},
        empty_after={3: b"", 11: None},
    )
    build = (
        Build(commit=None, date=None, tag="pvlog 0.3", os_name="Raspbian GNU/Linux 12", os_version="12")
        if auto
        else Build(os_name="Windows 10 Version 22H2", os_version="10.0.19045")
    )
    blob = header(encoding, build) + b"".join(record(t, d, encoding, PERSIAN_ZERO) for t, d in records)
    path.write_bytes(blob)
    return facts(path, messages, start_ms, records, local_ns(path.stem[-18:]), encoding, build, PERSIAN_ZERO)


def sweep(*ends: int, step: int) -> list[int]:
    """Gradians from ``ends[0]`` through each of the others in turn, ``step`` apart, mod 400."""
    out = [ends[0]]
    for end in ends[1:]:
        sign = 1 if end > out[-1] else -1
        out += list(range(out[-1] + sign * step, end + sign, sign * step))
    return [a % 400 for a in out]


def resectored_log(path: Path, rng: np.random.Generator) -> dict[str, object]:
    """An operator re-commands the sector twice, the second time to a sector behind the head.

    Sector 240..285 (step 3), then at once 200..260 (the head jumps from 285 to 200), then
    383..417 gradians, i.e. across the device's 0 (step 1, 35 pings a sweep): with the sonar
    axis at 200 (``zero=200,direction=1,unit=grad``) that sector straddles the +-180 degree
    seam of the scan convention. The golden facts list each sweep (first and last angle, pings)
    and where the head jumped.
    """
    legs = [
        sweep(240, 285, 240, 285, step=3),
        sweep(200, 260, 200, 260, step=3),
        sweep(383, 417, 383, 417, 383, step=1),
    ]
    angles = [a for leg in legs for a in leg]
    jumps = [len(legs[0]), len(legs[0]) + len(legs[1])]
    messages: list[Message] = []
    ms = 40
    for angle in angles:
        samples = echoes(angle, 80, rng)
        ping = {
            "type": "ping360.device_data",
            "angle": angle,
            "n_samples": 80,
            "samples": samples.tobytes(),
            "gain_setting": 1,
            "transmit_frequency": 750,
            "sample_period": 2222,
        }
        messages.append(Message(device_data(angle, samples), ms, ping))
        ms += 25 + int(rng.integers(0, 3))
    records, start_ms = cut_records(
        messages, rng, p_split=0.15, p_join=0.2, forced_splits={6: [3]}, empty_after={2: b""}
    )
    build = Build(os_name="Windows 11 Version 23H2", os_version="10.0.22631")
    blob = header("utf-16-be", build) + b"".join(record(t, d, "utf-16-be") for t, d in records)
    path.write_bytes(blob)
    out = facts(path, messages, start_ms, records, local_ns(path.stem[-18:]), "utf-16-be", build)
    out["mounting"] = "zero=200,direction=1,unit=grad"
    out["jumps_at_ping"] = jumps
    return out


def generate(root: Path) -> dict[str, dict[str, object]]:
    """Write the Ping Viewer fixtures under ``root / "data_fixtures"``; return their golden facts."""
    rng = np.random.default_rng(20260601)
    folder = root / "data_fixtures"
    folder.mkdir(parents=True, exist_ok=True)
    return {
        OFFICIAL: official_log(root / OFFICIAL, rng),
        THIRD_PARTY: third_party_log(root / THIRD_PARTY, rng),
        PERSIAN: persian_log(root / PERSIAN, rng, "utf-16-be"),
        PERSIAN_UTF8: persian_log(root / PERSIAN_UTF8, rng, "utf-8"),
        RESECTORED: resectored_log(root / RESECTORED, rng),
    }


if __name__ == "__main__":
    golden = generate(ROOT)
    (ROOT / "data_fixtures" / "pingviewer-golden.json").write_text(
        json.dumps(golden, indent=1, ensure_ascii=False) + "\n", encoding="utf-8"
    )
    for name, fact in golden.items():
        print(f"{name}: {fact['n_pings']} pings, {fact['size_bytes']} bytes", file=sys.stdout)

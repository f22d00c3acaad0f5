"""Which topic of a log is the sonar, and a mapping that reads it, with the evidence for both.

A log of a real dive holds many topics (``/rosout``, ``/tf``, an IMU, odometry, a camera...) and
its sonar may be of a type no driver of sonarlab's knows (``sensors/msg/Ping360``). This module
ranks the topics by how much they look like a mechanically scanning sonar, and suggests the
mapping (:class:`~sonarlab.types.FieldMapping`) and mounting that read the best one. It works
on message definitions (field names and types, from a rosbags typestore) and on the decoded
columns of the first messages of each topic (numpy arrays, as
:func:`sonarlab.io.rosmsg.decode_columns` gives them: :func:`topic_data` decodes the serialized
messages a reader hands over), never on a container format, and loops over fields and topics,
never over messages. :func:`sonarlab.io.messages.choose_topic` calls it when no topic of a log
has a built-in adapter, and for ``mapping="auto"``; ``sonarlab map`` shows its evidence.

What looks like a sonar (each adds to a topic's score):

- an array of at least :data:`MIN_SAMPLES` numeric samples per message (the echo profile);
- an angle-like numeric scalar (``angle``, ``bearing``, ``heading``, ...) whose value changes
  from message to message (the head turning; a laser scan's constant ``angle_min`` does not);
- a steady message rate (most intervals within half the median of each other);
- a topic or type name that says sonar (``sonar``, ``ping``, ``echo``...), a little.

The angle unit is inferred from the field's name first (``*grad*``, ``*deg*``, ``*rad*``), then
from the values of the first messages: whole numbers beyond 400 and below 6400 are Tritech steps,
beyond 360 gradians; a full turn whose span plus step is 400 is gradians, 360 degrees; values
that are not whole numbers within +-pi (or 0..2 pi) are radians; anything else within 360 is
taken as degrees, and the evidence says that gradians would look the same. The range step is a
scalar whose name speaks of range or bins (``range_resolution``, ``bin_size``,
``bin_distance_step``...), never one whose name speaks of angles or a bare ``*step*``
(``angle_step`` is the head's step, not the range's); failing that, the first messages' range
over their sample count, as a number; failing that, unknown.

Every suggestion carries its evidence: the first values it rests on, the unit and why, the rate.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Final, Literal, Protocol, cast

import numpy as np
import numpy.typing as npt

from sonarlab.io.rosmsg import Column, Unsupported, columns_from_objects, decode_columns
from sonarlab.io.rosmsg import normalize_type as _normalize
from sonarlab.types import AngleUnit, FieldMapping, Mounting

__all__ = [
    "MIN_SAMPLES",
    "SAMPLE_BYTES",
    "SAMPLE_MESSAGES",
    "Candidate",
    "Evidence",
    "FieldInfo",
    "MessageSample",
    "Suggestion",
    "TopicData",
    "infer_angle_unit",
    "looks_like_angle",
    "message_fields",
    "rank_topics",
    "sampled_topics",
    "suggest",
    "suggest_mounting",
    "topic_data",
]

MIN_SAMPLES: Final = 50
"""Fewest samples per message for an array to look like an echo profile."""
SAMPLE_MESSAGES: Final = 200
"""Messages of each topic whose values the ranking and the suggestion look at."""
SAMPLE_BYTES: Final = 4 << 20
"""At most this many bytes of them (a camera's images are large)."""

_NUMERIC: Final = {
    "int8": "i1",
    "uint8": "u1",
    "byte": "u1",
    "char": "u1",
    "int16": "i2",
    "uint16": "u2",
    "int32": "i4",
    "uint32": "u4",
    "int64": "i8",
    "uint64": "u8",
    "float32": "f4",
    "float64": "f8",
}
# rosbags node types (rosbags.interfaces.Nodetype): BASE=1, NAME=2, ARRAY=3, SEQUENCE=4.
_BASE, _NAME, _ARRAY, _SEQUENCE = 1, 2, 3, 4
_MAX_DEPTH: Final = 5

_ANGLE_WORDS: Final = ("angle", "bearing", "heading", "azimuth", "theta", "rotation", "head", "grad", "yaw")
_NOT_AN_ANGLE: Final = ("step", "increment", "min", "max", "rate", "speed", "velocity", "width", "size")
_STEP_WORDS: Final = ("resolution", "bin_size", "binsize", "bin_length", "spacing", "bin_dist", "meters_per")
_RANGE_WORDS: Final = ("range", "dist", "bin", "sample")
_MAX_RANGE_NAMES: Final = ("range", "range_m", "max_range", "range_max", "ping_range", "range_setting")
_SAMPLE_WORDS: Final = ("intens", "data", "bins", "echo", "sample", "amplitude", "beam", "profile", "return")
_SONAR_WORDS: Final = (
    "sonar",
    "ping",
    "echo",
    "sounder",
    "profil",
    "micron",
    "miniking",
    "tritech",
    "imagenex",
)
_TURN: Final[dict[str, float]] = {"rad": 2 * math.pi, "deg": 360.0, "grad": 400.0, "tritech": 6400.0}


class ColumnLike(Protocol):
    """What the ranking reads of a decoded column (:class:`sonarlab.io.rosmsg.Column` is one)."""

    @property
    def values(self) -> npt.NDArray[Any]:
        """``(n,)`` for a scalar, ``(n, width)`` zero-padded for an array."""

    @property
    def counts(self) -> npt.NDArray[np.int64] | None:
        """Values per message of an array (None for a scalar)."""


@dataclass(frozen=True, slots=True)
class FieldInfo:
    """A numeric leaf of a message definition.

    Attributes:
        path: Its field path (dots into messages, ``[]`` into sequences of messages), as a
            mapping names it: ``angle``, ``bins[].intensity``, ``header.stamp.sec``.
        dtype: Its numpy type code (``u1``, ``f4``...).
        array: Whether a message holds several values of it (a sequence or fixed array, or a
            field of the messages of a sequence).
    """

    path: str
    dtype: str
    array: bool


@dataclass(frozen=True, slots=True)
class MessageSample:
    """The first messages of a topic as a reader has them: serialized, with their log times.

    Attributes:
        raw: Serialized messages, in log order.
        log_time_ns: Their log (receive) times, int64 ns.
        encoding: ``cdr`` (ROS2) or ``ros1``.
    """

    raw: Sequence[bytes | memoryview]
    log_time_ns: npt.NDArray[np.int64]
    encoding: Literal["cdr", "ros1"]


@dataclass(frozen=True, slots=True)
class TopicData:
    """What the ranking knows of one topic.

    Attributes:
        topic: Its name.
        message_type: Its type (``pkg/msg/Type``).
        fields: The numeric leaves of its definition (:func:`message_fields`).
        columns: Decoded values of those fields in its first messages, by path (None when no
            message could be read).
        log_time_ns: The log times of those messages.
    """

    topic: str
    message_type: str
    fields: tuple[FieldInfo, ...]
    columns: Mapping[str, ColumnLike] | None = None
    log_time_ns: npt.NDArray[np.int64] | None = None

    @property
    def n_messages(self) -> int:
        """Messages whose values are known."""
        return 0 if self.log_time_ns is None else int(self.log_time_ns.shape[0])


@dataclass(frozen=True, slots=True)
class Candidate:
    """One topic, ranked by how much it looks like a sonar.

    Attributes:
        topic: The topic.
        message_type: Its type.
        score: Higher looks more like a sonar (see the module docstring).
        sonar_like: Whether it has both an echo-like array and a turning angle-like scalar (or,
            with no values to go by, fields named so).
        intensities: The array field taken as the samples, if any.
        samples: Samples per message of it in the first messages, ``(min, max)``.
        angle: The angle-like scalar taken as the head angle, if any.
        angle_values: Its first values (up to 8).
        rate_hz: Messages per second in the first messages (median interval).
        steady: Whether that rate is steady.
        notes: What was found, in words, for the ranking's display.
    """

    topic: str
    message_type: str
    score: float
    sonar_like: bool
    intensities: str | None = None
    samples: tuple[int, int] | None = None
    angle: str | None = None
    angle_values: tuple[float, ...] = ()
    rate_hz: float | None = None
    steady: bool | None = None
    notes: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class Evidence:
    """A value a suggestion rests on.

    Attributes:
        key: The mapping or mounting key (``angle_unit``, ``zero``...), or ``topic``, ``rate``.
        value: The value suggested, as text.
        why: What in the log says so.
    """

    key: str
    value: str
    why: str


@dataclass(frozen=True, slots=True)
class Suggestion:
    """A mapping and a mounting that would read a topic, and why.

    Attributes:
        topic: The topic.
        message_type: Its type.
        mapping: The mapping (``type``, ``angle``, ``angle_unit``, ``intensities``,
            ``range_step_m`` when known).
        mounting: The mounting (``zero``, ``direction``, ``unit``).
        evidence: What each value rests on, in the order of the keys.
        ranking: Every topic of the log, best first.
        builtin: The built-in adapter that reads the topic without any mapping, if one does.
    """

    topic: str
    message_type: str
    mapping: FieldMapping
    mounting: Mounting
    evidence: tuple[Evidence, ...]
    ranking: tuple[Candidate, ...] = field(default=())
    builtin: str | None = None

    def map_options(self) -> str:
        """The mapping as ``--map key=value`` options (values with spaces quoted)."""
        parts = []
        for key, value in self.mapping.as_dict().items():
            if key in ("start_ns", "on_bad_rows"):
                continue
            text = f"{value:g}" if isinstance(value, float) else str(value)
            parts.append(f"--map {key}={_quoted(text)}")
        return " ".join(parts)

    def toml(self) -> str:
        """A ``sonarlab.toml`` with the mapping and mounting, the evidence as comments.

        ``--config FILE`` (and :func:`sonarlab.config.load_settings`) reads it back to this
        mapping and mounting.
        """
        lines = [f"# written by `sonarlab map`: topic {self.topic} ({self.message_type})"]
        lines += [f"# {e.key}: {e.value} -- {e.why}" for e in self.evidence]
        lines += ["", "[mapping]"]
        if self.builtin is None:
            for key, value in self.mapping.as_dict().items():
                if key not in ("start_ns", "on_bad_rows"):
                    lines.append(f"{key} = {_toml_value(value)}")
        else:
            lines.append(f"# none needed: {self.builtin}")
        m = self.mounting
        lines += ["", "[mounting]", f"zero = {_toml_value(m.zero)}", f"direction = {m.direction}"]
        if m.unit is not None:
            lines.append(f"unit = {_toml_value(m.unit)}")
        return "\n".join(lines) + "\n"


def _quoted(text: str) -> str:
    return f"'{text}'" if re.search(r"[\s*'\"]", text) else text


def _toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(float(f"{value:.9g}"))
    return json.dumps(str(value), ensure_ascii=False)  # a TOML basic string


# -- definitions --------------------------------------------------------------------------------


def message_fields(msgtype: str, typestore: Any) -> tuple[FieldInfo, ...]:
    """The numeric leaves of a message type, from a rosbags typestore's definitions.

    Strings, and arrays inside sequences of messages, are left out (they are no sonar samples
    and cannot be mapped). Nested messages are followed a few levels deep.
    """
    out: list[FieldInfo] = []

    def walk(name: str, prefix: str, in_seq: bool, depth: int) -> None:
        defs = typestore.fielddefs.get(name)
        if defs is None or depth > _MAX_DEPTH:
            return
        for fname, (node, desc) in defs[1]:
            path = f"{prefix}{fname}"
            kind = int(node)
            if kind == _BASE:
                dtype = _NUMERIC.get(str(desc[0]))
                if dtype is not None:
                    out.append(FieldInfo(path, dtype, in_seq))
            elif kind == _NAME:
                walk(str(desc), f"{path}.", in_seq, depth + 1)
            elif kind in (_ARRAY, _SEQUENCE) and not in_seq:
                (enode, edesc), _ = desc
                if int(enode) == _BASE:
                    dtype = _NUMERIC.get(str(edesc[0]))
                    if dtype is not None:
                        out.append(FieldInfo(path, dtype, True))
                elif int(enode) == _NAME and kind == _SEQUENCE:
                    walk(str(edesc), f"{path}[].", True, depth + 1)

    walk(msgtype, "", False, 0)
    return tuple(out)


def _words(path: str) -> str:
    """The last component of a path, lower case, camelCase split with underscores."""
    last = path.rsplit(".", 1)[-1].replace("[]", "")
    return re.sub(r"(?<=[a-z0-9])(?=[A-Z])", "_", last).lower()


def looks_like_angle(path: str) -> bool:
    """Whether a field's name says it is an angle (``angle``, ``bearing``; not ``angle_step``)."""
    words = _words(path)
    return any(w in words for w in _ANGLE_WORDS) and not any(w in words for w in _NOT_AN_ANGLE)


def _is_step_name(path: str) -> bool:
    words = _words(path)
    if any(w in words for w in _ANGLE_WORDS):
        return False  # angle_step, heading_resolution: the head's, not the range's
    if any(w in words for w in _STEP_WORDS):
        return True
    return "step" in words and any(w in words for w in _RANGE_WORDS)  # range_step, bin_distance_step


# -- ranking ------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _Array:
    path: str
    dtype: str
    samples: tuple[int, int] | None  # min, max per message; None without values


@dataclass(frozen=True, slots=True)
class _Angle:
    path: str
    values: npt.NDArray[np.float64] | None
    distinct: int  # distinct values among the first messages (0 without values)


def _arrays(data: TopicData) -> list[_Array]:
    out = []
    for f in data.fields:
        if not f.array:
            continue
        col = None if data.columns is None else data.columns.get(f.path)
        samples = None
        if col is not None and col.counts is not None and col.counts.shape[0]:
            samples = (int(col.counts.min()), int(col.counts.max()))
        out.append(_Array(f.path, f.dtype, samples))
    return out


def _angles(data: TopicData) -> list[_Angle]:
    out = []
    for f in data.fields:
        if f.array or not looks_like_angle(f.path):
            continue
        col = None if data.columns is None else data.columns.get(f.path)
        if col is None or col.counts is not None:
            out.append(_Angle(f.path, None, 0))
            continue
        values = np.asarray(col.values, np.float64)
        values = values[np.isfinite(values)]
        out.append(_Angle(f.path, values, int(np.unique(values).shape[0])))
    return out


def _best_array(arrays: list[_Array], have_values: bool) -> _Array | None:
    def key(a: _Array) -> tuple[int, int, int]:
        enough = a.samples is not None and a.samples[0] >= MIN_SAMPLES
        named = any(w in _words(a.path) for w in _SAMPLE_WORDS)
        width = a.samples[1] if a.samples is not None else 0
        return (int(enough), int(named), width)

    usable = [a for a in arrays if not have_values or (a.samples is not None and a.samples[1] > 0)]
    return max(usable, key=key, default=None)


def _best_angle(angles: list[_Angle]) -> _Angle | None:
    def key(a: _Angle) -> tuple[int, int, int]:
        words = _words(a.path)
        exact = int(words in ("angle", "bearing", "head_angle", "head_position"))
        return (a.distinct, exact, -len(a.path))

    return max(angles, key=key, default=None)


def _rate(t_ns: npt.NDArray[np.int64] | None) -> tuple[float | None, bool | None, str]:
    if t_ns is None or t_ns.shape[0] < 3:
        return None, None, "too few messages for a rate"
    dt = np.diff(np.sort(t_ns)).astype(np.float64)
    median = float(np.median(dt))
    if median <= 0:
        return None, False, "messages share their log times"
    near = float(np.mean(np.abs(dt - median) <= 0.5 * median))
    steady = near >= 0.8
    text = (
        f"{1e9 / median:.1f} Hz, {'steady' if steady else 'irregular'} ({100 * near:.0f}% of "
        f"{dt.shape[0]} intervals within half of the median, {median / 1e6:.1f} ms)"
    )
    return 1e9 / median, steady, text


def _candidate(data: TopicData) -> Candidate:
    have_values = data.columns is not None and data.n_messages > 0
    array = _best_array(_arrays(data), have_values)
    angle = _best_angle(_angles(data))
    rate_hz, steady, rate_text = _rate(data.log_time_ns)
    score = 0.0
    notes: list[str] = []
    echo = turning = False
    if array is not None:
        if array.samples is None:
            score += 1.0
            notes.append(f"array {array.path} ({array.dtype})")
            echo = not have_values
        elif array.samples[0] >= MIN_SAMPLES:
            score += 3.0
            notes.append(f"{array.samples[0]}..{array.samples[1]} samples in {array.path}")
            echo = True
        else:
            notes.append(f"only {array.samples[1]} values in {array.path}")
    if angle is None:
        notes.append("no angle-like field")
    elif angle.values is None:
        score += 1.0
        notes.append(f"angle-like {angle.path}")
        turning = not have_values
    elif angle.distinct > 1:
        score += 3.0
        notes.append(f"{angle.path} turns ({angle.distinct} values)")
        turning = True
    else:
        score += 0.5
        notes.append(f"{angle.path} constant")
    if steady:
        score += 1.0
    if rate_hz is not None:
        notes.append(rate_text.split(" (")[0])
    names = f"{data.topic} {data.message_type}".lower()
    if any(w in names for w in _SONAR_WORDS):
        score += 0.5
    values = () if angle is None or angle.values is None else tuple(float(v) for v in angle.values[:8])
    return Candidate(
        topic=data.topic,
        message_type=data.message_type,
        score=score,
        sonar_like=echo and turning,
        intensities=None if array is None else array.path,
        samples=None if array is None else array.samples,
        angle=None if angle is None else angle.path,
        angle_values=values,
        rate_hz=rate_hz,
        steady=steady,
        notes=tuple(notes),
    )


def rank_topics(topics: Sequence[TopicData]) -> tuple[Candidate, ...]:
    """Every topic as a :class:`Candidate`, the most sonar-like first (ties keep log order)."""
    found = [_candidate(t) for t in topics]
    order = sorted(range(len(found)), key=lambda i: (-found[i].sonar_like, -found[i].score, i))
    return tuple(found[i] for i in order)


# -- units, range step, mounting ----------------------------------------------------------------


def infer_angle_unit(name: str, values: npt.ArrayLike, message_type: str = "") -> tuple[AngleUnit, str]:
    """The unit of a head angle field, and why: from its name, else from its first values.

    Args:
        name: The field's path (``angle_grad``, ``bearing``...).
        values: Its values in the first messages.
        message_type: The message's type, as a last hint (a ``Ping360`` type counts gradians).

    Returns:
        ``(unit, reason)``; the reason quotes the values it rests on.
    """
    named = _unit_from_name(name)
    if named is not None:
        return named
    v = np.asarray(values, np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return "deg", "no values to go by: degrees assumed (check)"
    return _unit_from_values(v, "ping360" in f"{name} {message_type}".lower())


def _unit_from_name(name: str) -> tuple[AngleUnit, str] | None:
    words = _words(name)
    for pattern, unit, said in (
        (r"grad", "grad", "gradians"),
        (r"(^|_)deg", "deg", "degrees"),
        (r"(^|_)rad(ians?)?($|_)", "rad", "radians"),
    ):
        if re.search(pattern, words):
            return cast("AngleUnit", unit), f"the field's name ({name}) says {said}"
    return None


def _unit_from_values(v: npt.NDArray[np.float64], ping360: bool) -> tuple[AngleUnit, str]:
    lo, hi = float(v.min()), float(v.max())
    steps = np.abs(np.diff(v))
    steps = steps[steps > 1e-9]
    step = float(np.median(steps)) if steps.size else 0.0
    whole = bool(np.all(np.abs(v - np.round(v)) < 1e-6))
    seen = f"the first {v.size} values run {lo:g} .. {hi:g}" + (f" in steps of {step:g}" if step else "")
    turn = hi - lo + step if step and lo >= 0 else math.nan
    rules: list[tuple[bool, AngleUnit, str]] = [
        (
            not whole and lo >= -math.pi - 1e-6 and hi <= 2 * math.pi + 1e-6,
            "rad",
            f"not whole numbers, within {'+-pi' if lo < 0 else '0 .. 2 pi'}: radians",
        ),
        (400 <= hi < 6400 and lo >= 0, "tritech", "beyond 400 and below 6400: Tritech steps (6400 a turn)"),
        (hi >= 400, "deg", "no unit has such values; degrees assumed (check)"),
        (hi >= 360, "grad", "beyond 360 and below 400: gradians (400 a turn, the Ping360's unit)"),
        (abs(turn - 400) <= step, "grad", "a full turn of 400: gradians"),
        (abs(turn - 360) <= step, "deg", "a full turn of 360: degrees"),
        (ping360, "grad", "and a Ping360 counts gradians"),
        (lo < 0, "deg", "signed values within +-180: degrees"),
    ]
    for applies, unit, why in rules:
        if applies:
            return unit, f"{seen}: {why}"
    return "deg", f"{seen}: within 0 .. 360: degrees (a sector in gradians would look the same: check)"


def _range_step(data: TopicData, intensities: str | None) -> tuple[str | float | None, str]:
    cols = data.columns
    scalars = [f for f in data.fields if not f.array]
    for f in scalars:
        if not _is_step_name(f.path):
            continue
        col = None if cols is None else cols.get(f.path)
        if col is None:
            return f.path, f"the field's name ({f.path}) says it is the spacing of the samples"
        v = np.asarray(col.values, np.float64)
        v = v[np.isfinite(v)]
        if v.size and 1e-5 <= float(np.median(v)) <= 10.0:
            return (
                f.path,
                f"{f.path} is {float(np.median(v)):g} in the first messages: metres between samples",
            )
    counts = None if cols is None or intensities is None else cols[intensities].counts
    for f in scalars:
        if _words(f.path) not in _MAX_RANGE_NAMES or cols is None or f.path not in cols or counts is None:
            continue
        v = np.asarray(cols[f.path].values, np.float64)
        n = float(np.median(counts)) if counts.size else 0.0
        if v.size and n > 0 and 0.1 <= float(np.median(v)) <= 2000.0:
            rng = float(np.median(v))
            same = bool(np.all(v == v[0]))
            step = float(f"{rng / n:.6g}")
            return step, (
                f"no field gives the spacing: {f.path} = {rng:g} m over {n:g} samples"
                + ("" if same else " (it changes in the first messages: check)")
            )
    return None, "no field gives the spacing of the samples or the range: give range_step_m"


def suggest_mounting(
    values: npt.ArrayLike | None, unit: AngleUnit, names: str = ""
) -> tuple[Mounting, list[Evidence]]:
    """A mounting for device angles in ``unit``, from the head angles of the first pings.

    A sector scan is taken to be centred on the sonar axis (``zero`` is the middle of the sector
    swept); a head that turns full circles says nothing of its axis (``zero`` 0, or 200 for a
    Ping360, named so in ``names``, mounted looking down). The direction is never in the data.

    Returns:
        The mounting, and the evidence for ``zero`` and ``direction``.
    """
    turn = _TURN[unit]
    direction = Evidence(
        "direction", "1", "not in the data: +1 if device angles grow to starboard (check with a known target)"
    )
    v = None if values is None else np.asarray(values, np.float64)
    if v is None or v.size == 0:
        return Mounting(0.0, 1, unit), [Evidence("zero", "0", "no angles to go by (check)"), direction]
    u = np.unwrap(v, period=turn)
    lo, hi = float(u.min()), float(u.max())
    if hi - lo >= 0.9 * turn:
        ping360 = unit == "grad" and "ping360" in names.lower()
        zero = 200.0 if ping360 else 0.0
        why = "the head turns a full circle, so the sonar axis is not in the data: " + (
            "200 gradians is a Ping360's axis when it is mounted looking down (check)"
            if ping360
            else "set zero to the device angle that points down"
        )
        return Mounting(zero, 1, unit), [Evidence("zero", f"{zero:g}", why), direction]
    resolution = 0.001 if unit == "rad" else 1.0
    signed = bool(v.min() < 0)  # the device's own convention: +-half a turn, or 0 .. a turn
    zero = _on_circle(round((lo + hi) / 2 / resolution) * resolution, unit, signed)
    shown = f"{_on_circle(lo, unit, signed):g} .. {_on_circle(hi, unit, signed):g} {unit}"
    why = f"the middle of the sector swept ({shown}): sector scans are usually centred on the sonar axis"
    why += " (check)"
    return Mounting(zero, 1, unit), [Evidence("zero", f"{zero:g}", why), direction]


def _on_circle(x: float, unit: AngleUnit, signed: bool) -> float:
    """An angle on the circle: in [-half a turn, half a turn) when ``signed``, else [0, a turn)."""
    turn = _TURN[unit]
    half = turn / 2 if signed else 0.0
    value = float(f"{(x + half) % turn - half:.6g}")
    return value - turn if value >= turn - half else value


def suggest(data: TopicData, ranking: Sequence[Candidate] = (), *, builtin: str | None = None) -> Suggestion:
    """The mapping and mounting that would read a topic, with the evidence.

    Args:
        data: The topic, with the values of its first messages when a reader could give them.
        ranking: The log's ranking (:func:`rank_topics`), kept in the suggestion for display.
        builtin: The name of the built-in adapter that reads this type, if one does: the mapping
            is then shown, but none is needed.
    """
    cand = _candidate(data)
    evidence = [Evidence("topic", data.topic, _why_topic(cand, ranking))]
    keys: dict[str, Any] = {"type": data.message_type}
    if cand.intensities is not None:
        keys["intensities"] = cand.intensities
        dtype = next((f.dtype for f in data.fields if f.path == cand.intensities), "?")
        counted = (
            f"{cand.samples[0]} .. {cand.samples[1]} samples per message"
            if cand.samples is not None
            else "an array (no message read)"
        )
        evidence.append(Evidence("intensities", cand.intensities, f"{counted} ({_dtype_name(dtype)})"))
    else:
        evidence.append(Evidence("intensities", "?", "no numeric array in the message: give intensities"))
    unit: AngleUnit = "deg"
    values: npt.NDArray[np.float64] | None = None
    if cand.angle is not None:
        keys["angle"] = cand.angle
        col = None if data.columns is None else data.columns.get(cand.angle)
        values = None if col is None else np.asarray(col.values, np.float64)
        shown = ", ".join(f"{v:g}" for v in cand.angle_values) if cand.angle_values else "no message read"
        evidence.append(Evidence("angle", cand.angle, f"first values {shown}"))
        unit, why = infer_angle_unit(cand.angle, [] if values is None else values, data.message_type)
        keys["angle_unit"] = unit
        evidence.append(Evidence("angle_unit", unit, why))
    else:
        evidence.append(Evidence("angle", "?", "no angle-like numeric field: give angle and angle_unit"))
    step, why = _range_step(data, cand.intensities)
    if step is not None:
        keys["range_step_m"] = step
    evidence.append(Evidence("range_step_m", "unknown" if step is None else f"{step}", why))
    _, _, rate_text = _rate(data.log_time_ns)
    evidence.append(Evidence("rate", "" if cand.rate_hz is None else f"{cand.rate_hz:.1f} Hz", rate_text))
    mounting, mount_evidence = suggest_mounting(values, unit, f"{data.topic} {data.message_type}")
    evidence += mount_evidence
    evidence.append(Evidence("unit", unit, "the unit of the angle field"))
    return Suggestion(
        topic=data.topic,
        message_type=data.message_type,
        mapping=FieldMapping(**keys),
        mounting=mounting,
        evidence=tuple(evidence),
        ranking=tuple(ranking),
        builtin=builtin,
    )


def _why_topic(cand: Candidate, ranking: Sequence[Candidate]) -> str:
    sonar = [c for c in ranking if c.sonar_like]
    what = "; ".join(cand.notes) or "nothing sonar-like found"
    if not ranking:
        return what
    if len(sonar) == 1 and sonar[0].topic == cand.topic:
        return f"the only one of {len(ranking)} topics that looks like a sonar: {what}"
    if cand.sonar_like:
        return f"one of {len(sonar)} topics that look like a sonar: {what}"
    return f"does not look like a sonar: {what}"


def _dtype_name(code: str) -> str:
    names = {v: k for k, v in reversed(list(_NUMERIC.items()))}
    return names.get(code, code)


# -- the values of the first messages ---------------------------------------------------------


def topic_data(topic: str, msgtype: str, typestore: Any, sample: MessageSample | None) -> TopicData:
    """A topic's definition and the decoded values of its first messages, for the ranking.

    The values are decoded like pings are (vectorized, else message by message with rosbags);
    messages that do not decode are left out.
    """
    name = _normalize(msgtype)
    fields = message_fields(name, typestore)
    if sample is None or not len(sample.raw):
        return TopicData(topic, name, fields)
    paths = [f.path for f in fields]
    try:
        decoded = decode_columns(sample.raw, name, typestore, encoding=sample.encoding, paths=paths)
        cols, bad = decoded.columns, decoded.bad
    except Unsupported:
        deser = typestore.deserialize_cdr if sample.encoding == "cdr" else typestore.deserialize_ros1
        objects, keep = [], []
        for i, r in enumerate(sample.raw):
            try:
                objects.append(deser(bytes(r), name))
                keep.append(i)
            except Exception:  # noqa: BLE001, S112 - a message that does not decode tells nothing
                continue
        cols = columns_from_objects(objects, paths)
        bad = ~np.isin(np.arange(len(sample.raw)), keep)
    good = np.flatnonzero(~bad)
    if not len(good):
        return TopicData(topic, name, fields)
    if len(good) < len(sample.raw):
        cols = {
            k: Column(c.values[good], None if c.counts is None else c.counts[good]) for k, c in cols.items()
        }
    return TopicData(topic, name, fields, cols, np.asarray(sample.log_time_ns, np.int64)[good])


def sampled_topics(
    path: str,
    topics: Sequence[tuple[str, str]],
    typestore: Any,
    sample: Callable[[Sequence[str]], Mapping[str, MessageSample]] | None,
) -> list[TopicData]:
    """The topics with the values of their first messages, for those that might be a sonar.

    Only topics with a numeric array and an angle-like field are read (through ``sample``, a
    reader's); the others are ranked on their definitions. A sampler that fails gives none.

    Args:
        path: The log (unused: for the reader's messages, if it ever needs them).
        topics: ``(topic, message type)``.
        typestore: A rosbags typestore that knows the types.
        sample: Gives the first messages of the topics asked for.
    """
    del path
    fields = {t: message_fields(_normalize(ty), typestore) for t, ty in topics}
    wanted = [
        t
        for t, _ in topics
        if any(f.array for f in fields[t])
        and any(not f.array and looks_like_angle(f.path) for f in fields[t])
    ]
    got: Mapping[str, MessageSample] = {}
    if sample is not None and wanted:
        try:
            got = sample(wanted)
        except Exception:  # noqa: BLE001 - a sample is a hint: a reader that fails gives none
            got = {}
    return [topic_data(t, ty, typestore, got.get(t)) for t, ty in topics]

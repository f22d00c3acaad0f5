"""Adapters from ROS sonar messages to :class:`~sonarlab.types.PingBatch`, and back.

One mechanism serves every type: an :class:`Adapter` is a :class:`~sonarlab.types.FieldMapping`
of field paths (``header.stamp``, ``angle``, ``bins[].intensity``) plus, for the built-in driver
types, a small hook that derives what the message states indirectly (sample spacing from
``range / number_of_samples``, kHz to Hz, one ping per beam). A custom type is read by a mapping
alone::

    {"type": "my_sonar/Echo", "angle": "angle", "angle_unit": "deg",
     "intensities": "bins[].intensity", "range_step_m": "bin_distance_step"}

Built in, recognised by type name (``pkg/Type`` and ``pkg/msg/Type`` alike):

- ``ping360_sonar/SonarEcho`` (ROS1 Ping360 driver): the head angle is in **gradians** (0..399)
  in ``angle`` although the field's comment says radians; spacing ``range / number_of_samples``.
- ``ping360_sonar_msgs/msg/SonarEcho`` (ROS2 driver): ``angle`` in radians in [-pi, pi), the
  sector centred on device angle 0.
- Messages mirroring the raw ping protocol (fields ``mode``, ``gain_setting``, ``angle`` in
  gradians, ``transmit_duration``, ``sample_period`` in 25 ns ticks, ``transmit_frequency``,
  ``number_of_samples``, ``data_length``, ``data``), recognised by their fields whatever their
  name: spacing ``c * sample_period * 12.5e-9`` m.
- ``marine_acoustic_msgs/RawSonarImage`` and ``acoustic_msgs/RawSonarImage``: one ping per beam
  at angle ``rx_angles[i]``; sample ``k`` at range ``c * k / (2 * sample_rate)``.
- ``marine_acoustic_msgs/ProjectedSonarImage`` (and ``acoustic_msgs``): one ping per beam, its
  angle the rotation about X of its direction, ``atan2(y, z)``; ranges as given.

Times: ``t_ns`` is the header stamp when present and plausible (not zero), else the log time;
both are kept (``PingBatch.log_time_ns``).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from sonarlab.angles import apply_mounting, from_rad, to_rad, wrap
from sonarlab.config import AutoMapping
from sonarlab.errors import UnsupportedMessageError
from sonarlab.io.rosmsg import Column, Decoded, Encoding, Unsupported, columns_from_objects, decode_columns
from sonarlab.io.rosmsg import normalize_type as _normalize
from sonarlab.io.suggest import MessageSample, Suggestion, rank_topics, sampled_topics, suggest, topic_data
from sonarlab.types import AngleUnit, FieldMapping, Mounting, PingBatch, ProfileBatch

__all__ = [
    "BUILTIN_TYPES",
    "Adapter",
    "Dialect",
    "MessageDecoder",
    "adapter_for",
    "encode_pings",
    "make_typestore",
    "message_definition",
    "normalize_type",
]

Dialect = Literal["ros1", "ros2"]
WriteType = Literal["raw_sonar_image", "sonar_echo"]

normalize_type = _normalize

_HEADER_ROS2 = "std_msgs/Header header"
_ECHO_FIELDS = """float32 angle
uint8 gain
uint16 number_of_samples
uint16 transmit_frequency
uint16 speed_of_sound
uint8 range
uint8[] intensities
"""
_PING_INFO = """float32 frequency
float32 sound_speed
float32[] tx_beamwidths
float32[] rx_beamwidths
"""
_IMAGE_DATA = """uint32 DTYPE_UINT8=0
uint32 DTYPE_INT8=1
uint32 DTYPE_UINT16=2
uint32 DTYPE_INT16=3
uint32 DTYPE_UINT32=4
uint32 DTYPE_INT32=5
uint32 DTYPE_UINT64=6
uint32 DTYPE_INT64=7
uint32 DTYPE_FLOAT32=8
uint32 DTYPE_FLOAT64=9
bool is_bigendian
uint32 dtype
uint32 beam_count
uint8[] data
"""

# Message definitions (facts of the public interfaces), for logs that do not embed them and for
# the writers. Keys are pkg/msg/Type; values are (own fields, dependencies).
_DEFINITIONS: dict[str, tuple[str, tuple[str, ...]]] = {
    "ping360_sonar/msg/SonarEcho": ("Header header\n" + _ECHO_FIELDS, ()),
    "ping360_sonar_msgs/msg/SonarEcho": (_HEADER_ROS2 + "\n" + _ECHO_FIELDS, ()),
    "marine_acoustic_msgs/msg/PingInfo": (_PING_INFO, ()),
    "marine_acoustic_msgs/msg/SonarImageData": (_IMAGE_DATA, ()),
    "marine_acoustic_msgs/msg/RawSonarImage": (
        _HEADER_ROS2
        + "\nmarine_acoustic_msgs/PingInfo ping_info\nfloat32 sample_rate\nuint32 samples_per_beam\n"
        "uint32 sample0\nfloat32[] tx_delays\nfloat32[] tx_angles\nfloat32[] rx_angles\n"
        "marine_acoustic_msgs/SonarImageData image\n",
        ("marine_acoustic_msgs/msg/PingInfo", "marine_acoustic_msgs/msg/SonarImageData"),
    ),
    "marine_acoustic_msgs/msg/ProjectedSonarImage": (
        _HEADER_ROS2 + "\nmarine_acoustic_msgs/PingInfo ping_info\ngeometry_msgs/Vector3[] beam_directions\n"
        "float32[] ranges\nmarine_acoustic_msgs/SonarImageData image\n",
        ("marine_acoustic_msgs/msg/PingInfo", "marine_acoustic_msgs/msg/SonarImageData"),
    ),
}
for _old, _new in (
    ("acoustic_msgs/msg/PingInfo", "marine_acoustic_msgs/msg/PingInfo"),
    ("acoustic_msgs/msg/SonarImageData", "marine_acoustic_msgs/msg/SonarImageData"),
):
    _DEFINITIONS[_old] = _DEFINITIONS[_new]
for _kind in ("RawSonarImage", "ProjectedSonarImage"):
    _text, _deps = _DEFINITIONS[f"marine_acoustic_msgs/msg/{_kind}"]
    _DEFINITIONS[f"acoustic_msgs/msg/{_kind}"] = (
        _text.replace("marine_acoustic_msgs/", "acoustic_msgs/"),
        tuple(d.replace("marine_acoustic_msgs/", "acoustic_msgs/") for d in _deps),
    )

BUILTIN_TYPES: tuple[str, ...] = (
    "ping360_sonar/msg/SonarEcho",
    "ping360_sonar_msgs/msg/SonarEcho",
    "marine_acoustic_msgs/msg/RawSonarImage",
    "marine_acoustic_msgs/msg/ProjectedSonarImage",
    "acoustic_msgs/msg/RawSonarImage",
    "acoustic_msgs/msg/ProjectedSonarImage",
)
"""Types read with no mapping (besides the raw-ping-protocol mirrors, recognised by fields)."""

_RAW_PING_FIELDS = frozenset(
    {"mode", "gain_setting", "angle", "transmit_duration", "sample_period", "transmit_frequency"}
    | {"number_of_samples", "data_length", "data"}
)


def make_typestore(dialect: Dialect, definitions: dict[str, str] | None = None) -> Any:
    """A rosbags typestore with the standard types, sonarlab's built-in sonar types and ``definitions``.

    Args:
        dialect: ``ros1`` (Noetic types) or ``ros2`` (Humble types).
        definitions: Message definitions found in the log, ``{type name: .msg text}`` (the text
            may hold dependencies after ``MSG:`` separators, as bags and MCAP schemas store
            them). They win over the built-in ones.

    Raises:
        UnsupportedMessageError: an embedded definition does not parse.
    """
    from rosbags.typesys import Stores, get_typestore  # noqa: PLC0415

    store = get_typestore(Stores.ROS1_NOETIC if dialect == "ros1" else Stores.ROS2_HUMBLE)
    standard = set(store.fielddefs)
    embedded: dict[str, Any] = {}
    for name, text in (definitions or {}).items():
        try:
            types = _parsed(text, normalize_type(name))
        except Exception as err:  # rosbags raises several parser errors
            msg = f"the embedded definition of {name} does not parse ({err})"
            raise UnsupportedMessageError(msg, hint="the log's schema is damaged or not a ROS .msg") from err
        for key, value in types:
            embedded.setdefault(key, value)
    builtin: dict[str, Any] = {}
    for name, (text, _deps) in _DEFINITIONS.items():
        builtin.update(_parsed(text, name))
    # The log's own definitions (and their dependencies) replace sonarlab's built-in ones, e.g. a
    # driver version with one more field; the distribution's standard types stay unless the log
    # names one as a message type.
    store.register({k: v for k, v in builtin.items() if k not in standard and k not in embedded})
    mains = {normalize_type(name) for name in definitions or {}}
    try:
        store.register({k: v for k, v in embedded.items() if k not in standard or k in mains})
    except Exception as err:  # rosbags' TypesysError: a standard type defined otherwise
        msg = f"the log's message definitions conflict with the standard ones ({err})"
        raise UnsupportedMessageError(
            msg, hint="the log's schema is damaged or from another ROS version"
        ) from err
    return store


@functools.lru_cache(maxsize=256)
def _parsed(text: str, name: str) -> tuple[tuple[str, Any], ...]:
    """The types a ``.msg`` text defines, parsed once per process.

    Opening a log parses the same built-in and embedded definitions again and again, and
    rosbags' parser is slow.
    """
    from rosbags.typesys import get_types_from_msg  # noqa: PLC0415

    return tuple(get_types_from_msg(text, name).items())


def message_definition(typename: str, dialect: Dialect) -> str:
    """The full ``.msg`` text of a built-in type with its dependencies, as logs embed it."""
    store = make_typestore(dialect)
    text, _md5 = store.generate_msgdef(normalize_type(typename), ros_version=1 if dialect == "ros1" else 2)
    return str(text)


# -- adapters ------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Context:
    """What a hook needs besides the columns."""

    speed_of_sound: float
    mounting: Mounting


Hook = Callable[[dict[str, Column], "_Pings", Context], "_Pings"]


_PROFILE_DTYPES: tuple[np.dtype[Any], ...] = (np.dtype(np.uint8), np.dtype("<u2"))
"""Sample types that :meth:`MessageDecoder.decode_profiles` keeps as logged (exact in float32)."""


@dataclass(slots=True)
class _Pings:
    """Per-ping arrays under construction."""

    msg_index: npt.NDArray[np.int64]
    raw_angle: npt.NDArray[np.float64]
    samples: npt.NDArray[Any]  # float32 with NaN past n_samples; see _simple_pings's convert
    n_samples: npt.NDArray[np.int32]
    range_start_m: npt.NDArray[np.float32]
    range_step_m: npt.NDArray[np.float32]
    gain: npt.NDArray[np.float32] | None
    frequency_hz: npt.NDArray[np.float32] | None


@dataclass(frozen=True, slots=True)
class Adapter:
    """How to read one message type: a mapping of field paths and an optional hook.

    Attributes:
        name: What the adapter reads, for messages and ``sonarlab info``.
        mapping: Field paths; ``time`` defaults to ``header.stamp``.
        frequency_scale: Factor from the message's frequency field to Hz.
        hook: Derives fields the message states indirectly, or expands beams into pings.
        extra_paths: Paths the hook needs besides the mapping's.
    """

    name: str
    mapping: FieldMapping
    frequency_scale: float = 1.0
    hook: Hook | None = None
    extra_paths: tuple[str, ...] = ()

    @property
    def raw_angle_unit(self) -> AngleUnit:
        """The unit of the angle field."""
        return self.mapping.angle_unit or "rad"

    def paths(self) -> tuple[str, ...]:
        """Every field path to decode."""
        m = self.mapping
        time = m.time or "header.stamp"
        out = [time, f"{time}.sec", f"{time}.nanosec"]
        for value in (m.angle, m.intensities, m.range_step_m, m.range_start_m, m.gain, m.frequency_hz):
            if isinstance(value, str):
                out.append(value)
        return tuple(dict.fromkeys([*out, *self.extra_paths]))


def _echo_hook(cols: dict[str, Column], p: _Pings, ctx: Context) -> _Pings:
    del ctx
    n = cols["number_of_samples"].values[p.msg_index].astype(np.float64)
    rng = cols["range"].values[p.msg_index].astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        step = np.where(n > 0, rng / n, np.nan)
    p.range_step_m = step.astype(np.float32)
    p.range_start_m = np.zeros(len(step), np.float32)
    return p


def _raw_ping_hook(cols: dict[str, Column], p: _Pings, ctx: Context) -> _Pings:
    period = cols["sample_period"].values[p.msg_index].astype(np.float64)
    p.range_step_m = (ctx.speed_of_sound * period * 12.5e-9).astype(np.float32)
    p.range_start_m = np.zeros(len(period), np.float32)
    return p


_DTYPES: dict[int, str] = {
    0: "u1",
    1: "i1",
    2: "u2",
    3: "i2",
    4: "u4",
    5: "i4",
    6: "u8",
    7: "i8",
    8: "f4",
    9: "f8",
}


def _image_beams(cols: dict[str, Column], samples_per_beam: npt.NDArray[np.int64]) -> list[npt.NDArray[Any]]:
    """Each message's image as a (beams, samples) array of its own dtype."""
    data = cols["image.data"]
    assert data.counts is not None
    dtypes = cols["image.dtype"].values
    big = cols["image.is_bigendian"].values
    beams = cols["image.beam_count"].values
    out: list[npt.NDArray[Any]] = []
    for i in range(len(dtypes)):
        code = int(dtypes[i])
        if code not in _DTYPES:
            msg = f"image dtype code {code} is not one of 0..9"
            raise UnsupportedMessageError(msg, hint="the message is damaged or from a newer interface")
        dt = np.dtype((">" if big[i] else "<") + _DTYPES[code])
        raw = data.values[i, : data.counts[i]].tobytes()
        values = np.frombuffer(raw[: len(raw) // dt.itemsize * dt.itemsize], dtype=dt)
        b = max(int(beams[i]), 1)
        s = int(samples_per_beam[i]) if samples_per_beam[i] else values.size // b
        out.append(values[: b * s].reshape(b, s) if b * s <= values.size else values.reshape(1, -1))
    return out


def _expand(
    cols: dict[str, Column], rows: list[npt.NDArray[Any]], angles: list[npt.NDArray[np.float64]]
) -> _Pings:
    msg_index = np.concatenate(
        [np.full(r.shape[0], i, np.int64) for i, r in enumerate(rows)] or [np.zeros(0, np.int64)]
    )
    width = max((r.shape[1] for r in rows), default=0)
    samples = np.full((len(msg_index), width), np.nan, np.float32)
    k = 0
    for r in rows:
        samples[k : k + r.shape[0], : r.shape[1]] = r
        k += r.shape[0]
    counts = np.concatenate(
        [np.full(r.shape[0], r.shape[1], np.int32) for r in rows] or [np.zeros(0, np.int32)]
    )
    del cols
    return _Pings(
        msg_index=msg_index,
        raw_angle=np.concatenate(angles) if angles else np.zeros(0),
        samples=samples,
        n_samples=counts,
        range_start_m=np.full(len(msg_index), np.nan, np.float32),
        range_step_m=np.full(len(msg_index), np.nan, np.float32),
        gain=None,
        frequency_hz=None,
    )


def _sound_speed(cols: dict[str, Column], ctx: Context) -> npt.NDArray[np.float64]:
    c = cols["ping_info.sound_speed"].values.astype(np.float64)
    return np.where(np.isfinite(c) & (c > 0), c, ctx.speed_of_sound)


def _single_beams(cols: dict[str, Column], spb: npt.NDArray[np.int64]) -> _Pings | None:
    """The common case without a loop: one beam per message, one dtype, one length for all."""
    data, rx = cols["image.data"], cols["rx_angles"]
    codes = cols["image.dtype"].values
    if data.counts is None or rx.counts is None or not len(codes):
        return None
    code = int(codes[0])
    big = cols["image.is_bigendian"].values
    same = (codes == code).all() and (big == big[0]).all() and (spb == spb[0]).all()
    if (
        not same
        or code not in _DTYPES
        or not (cols["image.beam_count"].values == 1).all()
        or (rx.counts < 1).any()
    ):
        return None
    dt = np.dtype((">" if big[0] else "<") + _DTYPES[code])
    n = int(spb[0])
    if not (data.counts == n * dt.itemsize).all() or data.values.shape[1] != n * dt.itemsize:
        return None
    m = len(codes)
    # One pass from the (strided) bytes to float32: the view needs only the rows' bytes contiguous.
    raw = data.values if data.values.strides[-1] == 1 else np.ascontiguousarray(data.values)
    samples = raw.view(dt).reshape(m, n).astype(np.float32)
    return _Pings(
        msg_index=np.arange(m),
        raw_angle=rx.values[:, 0].astype(np.float64),
        samples=samples,
        n_samples=np.full(m, n, np.int32),
        range_start_m=np.full(m, np.nan, np.float32),
        range_step_m=np.full(m, np.nan, np.float32),
        gain=None,
        frequency_hz=None,
    )


def _raw_image_hook(cols: dict[str, Column], p: _Pings, ctx: Context) -> _Pings:
    del p
    spb = cols["samples_per_beam"].values.astype(np.int64)
    fast = _single_beams(cols, spb)
    if fast is not None:
        out = fast
    else:
        rows = _image_beams(cols, spb)
        rx = cols["rx_angles"]
        assert rx.counts is not None
        angles = []
        for i, r in enumerate(rows):
            a = rx.values[i, : rx.counts[i]].astype(np.float64)
            angles.append(a[: r.shape[0]] if a.size >= r.shape[0] else np.full(r.shape[0], np.nan))
        out = _expand(cols, rows, angles)
    c = _sound_speed(cols, ctx)[out.msg_index]
    fs = cols["sample_rate"].values.astype(np.float64)[out.msg_index]
    s0 = cols["sample0"].values.astype(np.float64)[out.msg_index]
    with np.errstate(divide="ignore", invalid="ignore"):
        step = np.where(fs > 0, c / (2 * fs), np.nan)
    out.range_step_m = step.astype(np.float32)
    out.range_start_m = (s0 * step).astype(np.float32)
    out.frequency_hz = cols["ping_info.frequency"].values.astype(np.float32)[out.msg_index]
    return out


def _projected_hook(cols: dict[str, Column], p: _Pings, ctx: Context) -> _Pings:
    del p, ctx
    rngs = cols["ranges"]
    assert rngs.counts is not None
    n_ranges = rngs.counts
    rows_in = _image_beams(cols, n_ranges)
    ys, zs = cols["beam_directions[].y"], cols["beam_directions[].z"]
    assert ys.counts is not None
    rows, angles = [], []
    for i, r in enumerate(rows_in):
        b = int(ys.counts[i])
        # The image holds one row of beam_count values per range; a ping is one beam.
        flat = r.reshape(-1)
        per_range = flat[: (flat.size // max(b, 1)) * max(b, 1)].reshape(-1, max(b, 1))
        rows.append(per_range.T)
        angles.append(np.arctan2(ys.values[i, :b].astype(np.float64), zs.values[i, :b].astype(np.float64)))
    out = _expand(cols, rows, angles)
    start = np.where(n_ranges > 0, rngs.values[:, 0], np.nan)
    second = np.where(n_ranges > 1, rngs.values[:, 1] if rngs.values.shape[1] > 1 else np.nan, np.nan)
    out.range_start_m = start.astype(np.float32)[out.msg_index]
    out.range_step_m = (second - start).astype(np.float32)[out.msg_index]
    out.frequency_hz = cols["ping_info.frequency"].values.astype(np.float32)[out.msg_index]
    return out


_IMAGE_PATHS = ("image.is_bigendian", "image.dtype", "image.beam_count", "image.data")
_ADAPTERS: dict[str, Adapter] = {
    "ping360_sonar/msg/SonarEcho": Adapter(
        "ping360_sonar/SonarEcho (ROS1 Ping360 driver; angle in gradians)",
        FieldMapping(
            angle="angle",
            angle_unit="grad",
            intensities="intensities",
            gain="gain",
            frequency_hz="transmit_frequency",
        ),
        frequency_scale=1000.0,
        hook=_echo_hook,
        extra_paths=("number_of_samples", "range"),
    ),
    "ping360_sonar_msgs/msg/SonarEcho": Adapter(
        "ping360_sonar_msgs/SonarEcho (ROS2 Ping360 driver; angle in radians)",
        FieldMapping(
            angle="angle",
            angle_unit="rad",
            intensities="intensities",
            gain="gain",
            frequency_hz="transmit_frequency",
        ),
        frequency_scale=1000.0,
        hook=_echo_hook,
        extra_paths=("number_of_samples", "range"),
    ),
}
for _pkg in ("marine_acoustic_msgs", "acoustic_msgs"):
    _ADAPTERS[f"{_pkg}/msg/RawSonarImage"] = Adapter(
        f"{_pkg}/RawSonarImage (one ping per beam)",
        FieldMapping(angle_unit="rad"),
        hook=_raw_image_hook,
        extra_paths=(
            "ping_info.frequency",
            "ping_info.sound_speed",
            "sample_rate",
            "samples_per_beam",
            "sample0",
            "rx_angles",
            *_IMAGE_PATHS,
        ),
    )
    _ADAPTERS[f"{_pkg}/msg/ProjectedSonarImage"] = Adapter(
        f"{_pkg}/ProjectedSonarImage (one ping per beam)",
        FieldMapping(angle_unit="rad"),
        hook=_projected_hook,
        extra_paths=(
            "ping_info.frequency",
            "beam_directions[].y",
            "beam_directions[].z",
            "ranges",
            *_IMAGE_PATHS,
        ),
    )
_RAW_PING_ADAPTER = Adapter(
    "raw ping protocol device_data (angle in gradians)",
    FieldMapping(
        angle="angle",
        angle_unit="grad",
        intensities="data",
        gain="gain_setting",
        frequency_hz="transmit_frequency",
    ),
    frequency_scale=1000.0,
    hook=_raw_ping_hook,
    extra_paths=("sample_period",),
)


def adapter_for(msgtype: str, typestore: Any, mapping: FieldMapping | None = None) -> Adapter | None:
    """The adapter that reads ``msgtype``, or None.

    A mapping whose ``type`` names this type (or that gives no type) wins over a built-in
    adapter; then the built-in types; then the raw-ping-protocol mirrors, recognised by fields.
    An :class:`~sonarlab.config.AutoMapping` is no mapping here: its keys complete a suggestion
    (:func:`choose_topic`).
    """
    name = normalize_type(msgtype)
    if (
        mapping is not None
        and not isinstance(mapping, AutoMapping)
        and mapping.intensities
        and (mapping.type is None or normalize_type(mapping.type) == name)
    ):
        return Adapter(f"{msgtype} (through the mapping)", mapping)
    if name in _ADAPTERS:
        return _ADAPTERS[name]
    fields = {f for f, _ in typestore.fielddefs.get(name, ([], []))[1]}
    if fields >= _RAW_PING_FIELDS:
        return _RAW_PING_ADAPTER
    return None


def mapping_example(msgtype: str, typestore: Any, sample: MessageSample | None = None) -> str:
    """A mapping that would read ``msgtype``, as ``--map`` options, for error messages.

    It is the mapping :func:`sonarlab.io.suggest.suggest` suggests: from the type's fields, and
    from the values of its first messages when ``sample`` gives them (the angle unit is then
    inferred from the values). A field named like an angle or a bare step is never suggested as
    the range step.
    """
    data = topic_data("", msgtype, typestore, sample)
    return suggest(data).map_options()


class MessageDecoder:
    """Turns batches of serialized messages of one type (one topic) into :class:`PingBatch`.

    The vectorized decoder of :mod:`sonarlab.io.rosmsg` is used where the layout allows, else each
    message is deserialized with rosbags; both give the same pings.
    """

    def __init__(
        self,
        msgtype: str,
        typestore: Any,
        *,
        encoding: Encoding,
        adapter: Adapter,
        mounting: Mounting,
        speed_of_sound: float,
    ) -> None:
        self.msgtype = normalize_type(msgtype)
        self.typestore = typestore
        self.encoding: Encoding = encoding
        self.adapter = adapter
        self.ctx = Context(speed_of_sound=speed_of_sound, mounting=mounting)
        self.fast = True
        self.header_pings = 0
        self.log_time_pings = 0

    def _columns(self, raw: Sequence[bytes | memoryview]) -> Decoded:
        paths = self.adapter.paths()
        if self.fast:
            try:
                return decode_columns(raw, self.msgtype, self.typestore, encoding=self.encoding, paths=paths)
            except Unsupported:
                self.fast = False
        deser = self.typestore.deserialize_cdr if self.encoding == "cdr" else self.typestore.deserialize_ros1
        objects: list[object] = []
        bad = np.zeros(len(raw), dtype=bool)
        reasons: dict[int, str] = {}
        for i, r in enumerate(raw):
            try:
                objects.append(deser(bytes(r), self.msgtype))
            except Exception as err:  # noqa: BLE001 - any decoding failure marks the message bad
                bad[i] = True
                reasons[i] = f"cannot be deserialized ({type(err).__name__}: {err})"
        cols = columns_from_objects(objects, paths)
        if bad.any():
            keep = np.flatnonzero(~bad)
            cols = {k: _scatter(c, keep, len(raw)) for k, c in cols.items()}
        return Decoded(cols, bad, reasons)

    def decode(
        self, raw: Sequence[bytes | memoryview], log_time_ns: npt.NDArray[np.int64]
    ) -> tuple[PingBatch, dict[int, str]]:
        """Decode one batch of messages.

        Args:
            raw: Serialized messages, in log order.
            log_time_ns: Their log (receive) times.

        Returns:
            The pings of the good messages, and ``{message index: reason}`` for the bad ones.

        Raises:
            UnsupportedMessageError: the type lacks a field the adapter needs.
        """
        parts, reasons = self._decode(raw, log_time_ns, convert=True)
        if parts is None:  # every message is bad: no columns to check or read
            return PingBatch.empty(self.adapter.raw_angle_unit), reasons
        p, t, t_log = parts
        unit = self.adapter.raw_angle_unit
        batch = PingBatch(
            t_ns=t,
            raw_angle=p.raw_angle,
            angle_rad=apply_mounting(p.raw_angle, unit, self.ctx.mounting),
            range_start_m=p.range_start_m,
            range_step_m=p.range_step_m,
            n_samples=p.n_samples,
            intensities=p.samples,
            raw_angle_unit=unit,
            gain=p.gain,
            frequency_hz=p.frequency_hz,
            log_time_ns=t_log,
        )
        return batch, reasons

    def decode_profiles(
        self, raw: Sequence[bytes | memoryview], log_time_ns: npt.NDArray[np.int64]
    ) -> tuple[ProfileBatch, dict[int, str]]:
        """Like :meth:`decode`, for replay: the columns of a :class:`ProfileBatch` only.

        The same pings, times and columns as :meth:`decode` gives, but intensities logged as
        uint8 or uint16 stay in that type (0 past each ping's samples) instead of being
        converted to float32 with NaN; other sample types are converted as by :meth:`decode`.
        """
        parts, reasons = self._decode(raw, log_time_ns, convert=False)
        unit = self.adapter.raw_angle_unit
        if parts is None:
            return ProfileBatch.of(PingBatch.empty(unit)), reasons
        p, t, _t_log = parts
        batch = ProfileBatch(
            t_ns=np.asarray(t, np.int64),
            angle_rad=np.asarray(apply_mounting(p.raw_angle, unit, self.ctx.mounting), np.float64),
            range_start_m=np.asarray(p.range_start_m, np.float32),
            range_step_m=np.asarray(p.range_step_m, np.float32),
            n_samples=np.asarray(p.n_samples, np.int32),
            intensities=p.samples,
            raw_angle_unit=unit,
        )
        return batch, reasons

    def _decode(
        self, raw: Sequence[bytes | memoryview], log_time_ns: npt.NDArray[np.int64], *, convert: bool
    ) -> tuple[tuple[_Pings, npt.NDArray[np.int64], npt.NDArray[np.int64]] | None, dict[int, str]]:
        """The pings' arrays, times and log times (None: no good message); the bad ones' reasons.

        ``convert``: samples as float32 (else as :meth:`decode_profiles` says).
        """
        decoded = self._columns(raw)
        good = np.flatnonzero(~decoded.bad)
        if not len(good):
            return None, decoded.reasons
        cols = decoded.columns
        if len(good) < len(raw):
            cols = {k: _take(c, good) for k, c in cols.items()}
        a = self.adapter
        m = a.mapping
        for path in (m.angle, m.intensities):
            if path is not None and path not in cols and len(good):
                msg = f"{self.msgtype} has no field {path!r}"
                raise UnsupportedMessageError(
                    msg, hint="fix the mapping's field path (dots into messages, [] into arrays)"
                )
        for path in a.extra_paths:  # what the hook reads: a log may define the type otherwise
            if path not in cols:
                msg = f"{self.msgtype} as the log defines it has no field {path!r}, which {a.name} reads"
                raise UnsupportedMessageError(
                    msg,
                    hint="describe the type with a mapping (--map type=.. angle=.. intensities=..)",
                )
        n = len(good)
        if m.intensities is not None:
            p = self._simple_pings(cols, n, convert=convert)
        else:
            p = _Pings(
                msg_index=np.arange(n),
                raw_angle=np.zeros(n),
                samples=np.zeros((n, 0), np.float32),
                n_samples=np.zeros(n, np.int32),
                range_start_m=np.full(n, np.nan, np.float32),
                range_step_m=np.full(n, np.nan, np.float32),
                gain=None,
                frequency_hz=None,
            )
        if a.hook is not None and n:
            p = a.hook(cols, p, self.ctx)
        t_log = np.asarray(log_time_ns, dtype=np.int64)[good][p.msg_index]
        stamp = _stamp_ns(cols, m.time or "header.stamp", m) if n else None
        if stamp is not None:
            s = stamp[p.msg_index]
            plausible = s > 0
            t = np.where(plausible, s, t_log)
            self.header_pings += int(plausible.sum())
            self.log_time_pings += int((~plausible).sum())
        else:
            t = t_log
            self.log_time_pings += len(t)
        return (p, t, t_log), decoded.reasons

    def _simple_pings(self, cols: dict[str, Column], n: int, *, convert: bool = True) -> _Pings:
        m = self.adapter.mapping
        assert m.angle is not None
        assert m.intensities is not None
        inten = cols[m.intensities]
        if inten.counts is None:
            msg = f"{self.msgtype} field {m.intensities!r} is not an array"
            raise UnsupportedMessageError(
                msg, hint="map intensities to an array field, e.g. intensities or bins[].intensity"
            )
        width = inten.values.shape[1]
        samples: npt.NDArray[Any]
        if not convert and inten.values.dtype in _PROFILE_DTYPES:
            samples = inten.values  # as logged, 0 past each ping's samples (decode_profiles)
        else:
            # One conversion pass; NaN is written past each ping's samples only where a ping is short.
            samples = inten.values.astype(np.float32)
            if not (inten.counts == width).all():
                samples[np.arange(width)[None, :] >= inten.counts[:, None]] = np.nan

        def per_msg(value: str | float | None, scale: float = 1.0) -> npt.NDArray[np.float32] | None:
            if value is None:
                return None
            if isinstance(value, str):
                if value not in cols:
                    msg = f"{self.msgtype} has no field {value!r}"
                    raise UnsupportedMessageError(msg, hint="fix the mapping's field path")
                return (cols[value].values.astype(np.float64) * scale).astype(np.float32)
            return np.full(n, value, np.float32)

        nan = np.full(n, np.nan, np.float32)
        step = per_msg(m.range_step_m)
        start = per_msg(m.range_start_m)
        return _Pings(
            msg_index=np.arange(n),
            raw_angle=cols[m.angle].values.astype(np.float64),
            samples=samples,
            n_samples=inten.counts.astype(np.int32),
            range_start_m=nan if start is None else start,
            range_step_m=nan if step is None else step,
            gain=per_msg(m.gain),
            frequency_hz=per_msg(m.frequency_hz, self.adapter.frequency_scale),
        )

    @property
    def time_source(self) -> Literal["header", "log"]:
        """``header`` when every ping so far took its header stamp, else ``log``."""
        return "header" if self.header_pings and not self.log_time_pings else "log"


def _stamp_ns(cols: dict[str, Column], path: str, m: FieldMapping) -> npt.NDArray[np.int64] | None:
    if f"{path}.sec" in cols and f"{path}.nanosec" in cols:
        sec = cols[f"{path}.sec"].values.astype(np.int64)
        nsec = cols[f"{path}.nanosec"].values.astype(np.int64)
        return sec * 1_000_000_000 + nsec
    if path in cols and cols[path].counts is None:
        unit = m.time_unit or "ns"
        values = cols[path].values
        scale = {"ns": 1, "us": 1_000, "ms": 1_000_000, "s": 1_000_000_000}.get(unit, 1)
        if np.issubdtype(values.dtype, np.integer):
            return values.astype(np.int64) * scale
        return np.round(values.astype(np.float64) * scale).astype(np.int64)
    return None


def _take(c: Column, idx: npt.NDArray[np.int64]) -> Column:
    return Column(c.values[idx], None if c.counts is None else c.counts[idx])


def _scatter(c: Column, keep: npt.NDArray[np.int64], n: int) -> Column:
    values = np.zeros((n, *c.values.shape[1:]), dtype=c.values.dtype)
    values[keep] = c.values
    counts = None
    if c.counts is not None:
        counts = np.zeros(n, np.int64)
        counts[keep] = c.counts
    return Column(values, counts)


# -- writing -------------------------------------------------------------------------------


def _sample_dtype(values: npt.NDArray[np.float32]) -> tuple[int, str]:
    """The narrowest image dtype code that holds every value exactly (NaN and inf need float32)."""
    finite = values[np.isfinite(values)]
    if finite.size < values.size:
        return 8, "f4"
    if finite.size == 0 or np.all(finite == np.round(finite)):
        lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 0.0)
        for code, (dt, a, b) in {
            0: ("u1", 0, 255),
            2: ("u2", 0, 65535),
            3: ("i2", -32768, 32767),
            5: ("i4", -(2**31), 2**31 - 1),
        }.items():
            if a <= lo and hi <= b:
                return code, dt
    return 8, "f4"


def encode_pings(
    batch: PingBatch,
    typestore: Any,
    *,
    dialect: Dialect,
    message: WriteType = "raw_sonar_image",
    speed_of_sound: float = 1500.0,
    frame_id: str = "sonar",
) -> tuple[str, list[bytes]]:
    """Serialize each ping as one message (one beam per message), for the writers.

    ``raw_sonar_image`` (``marine_acoustic_msgs/RawSonarImage``) keeps every sample exactly, in
    the narrowest image dtype that holds them; its ``rx_angles`` holds the device angle in radians
    (the mounting travels in the log's metadata). ``sonar_echo`` writes the Ping360 driver's
    ``SonarEcho`` of the dialect (ROS1: angle in gradians; ROS2: radians in [-pi, pi)).

    Returns:
        The message type name (``pkg/msg/Type``) and one serialized message per ping.

    Raises:
        ValueError: the pings do not fit the chosen type (e.g. samples above 255 as SonarEcho).
    """
    ser = typestore.serialize_cdr if dialect == "ros2" else typestore.serialize_ros1
    types = typestore.types
    time_t = types["builtin_interfaces/msg/Time"]
    header_t = types["std_msgs/msg/Header"]
    sec = batch.t_ns // 1_000_000_000
    nsec = batch.t_ns % 1_000_000_000
    device_rad = to_rad(batch.raw_angle, batch.raw_angle_unit)
    out: list[bytes] = []

    def header(i: int) -> Any:
        kw: dict[str, Any] = {"stamp": time_t(sec=int(sec[i]), nanosec=int(nsec[i])), "frame_id": frame_id}
        if dialect == "ros1":
            kw["seq"] = i
        return header_t(**kw)

    if message == "sonar_echo":
        name = "ping360_sonar/msg/SonarEcho" if dialect == "ros1" else "ping360_sonar_msgs/msg/SonarEcho"
        echo_t = types[name]
        finite = batch.intensities[np.isfinite(batch.intensities)]
        if finite.size and (finite.min() < 0 or finite.max() > 255 or np.any(finite != np.round(finite))):
            msg = "SonarEcho holds 8-bit samples; these pings have others: write raw_sonar_image instead"
            raise ValueError(msg)
        angle = np.mod(from_rad(device_rad, "grad"), 400.0) if dialect == "ros1" else wrap(device_rad)
        for i in range(len(batch)):
            n = int(batch.n_samples[i])
            step = float(batch.range_step_m[i])
            freq = float(batch.frequency_hz[i]) if batch.frequency_hz is not None else math.nan
            msg_obj = echo_t(
                header=header(i),
                angle=np.float32(angle[i]),
                gain=int(batch.gain[i]) if batch.gain is not None and np.isfinite(batch.gain[i]) else 0,
                number_of_samples=n,
                transmit_frequency=round(freq / 1000) if math.isfinite(freq) else 0,
                speed_of_sound=round(speed_of_sound),
                range=min(255, round(step * n)) if math.isfinite(step) else 0,
                intensities=batch.intensities[i, :n].astype(np.uint8),
            )
            out.append(bytes(ser(msg_obj, name)))
        return name, out

    name = "marine_acoustic_msgs/msg/RawSonarImage"
    image_t = types[name]
    info_t = types["marine_acoustic_msgs/msg/PingInfo"]
    data_t = types["marine_acoustic_msgs/msg/SonarImageData"]
    # Only the samples each ping holds: the NaN past its n_samples is padding, not data.
    held = np.arange(batch.max_samples)[None, :] < batch.n_samples[:, None]
    code, dt = _sample_dtype(batch.intensities[held])
    empty = np.zeros(0, np.float32)
    for i in range(len(batch)):
        n = int(batch.n_samples[i])
        step = float(batch.range_step_m[i])
        start = float(batch.range_start_m[i])
        fs = speed_of_sound / (2 * step) if math.isfinite(step) and step > 0 else 0.0
        sample0 = round(start / step) if fs and math.isfinite(start) else 0
        freq = float(batch.frequency_hz[i]) if batch.frequency_hz is not None else 0.0
        msg_obj = image_t(
            header=header(i),
            ping_info=info_t(
                frequency=np.float32(freq if math.isfinite(freq) else 0.0),
                sound_speed=np.float32(speed_of_sound),
                tx_beamwidths=empty,
                rx_beamwidths=empty,
            ),
            sample_rate=np.float32(fs),
            samples_per_beam=n,
            sample0=sample0,
            tx_delays=np.zeros(1, np.float32),
            tx_angles=np.zeros(1, np.float32),
            rx_angles=np.asarray([device_rad[i]], np.float32),
            image=data_t(
                is_bigendian=False,
                dtype=code,
                beam_count=1,
                data=batch.intensities[i, :n].astype(dt).view(np.uint8),
            ),
        )
        out.append(bytes(ser(msg_obj, name)))
    return name, out


# -- choosing the topic --------------------------------------------------------------------


Sampler = Callable[[Sequence[str]], Mapping[str, MessageSample]]
"""What a reader gives :func:`choose_topic`: the first messages of each of the topics asked for
(up to :data:`~sonarlab.io.suggest.SAMPLE_MESSAGES` and :data:`~sonarlab.io.suggest.SAMPLE_BYTES`
each); topics it cannot read are left out."""


def choose_topic(
    path: str,
    topics: Sequence[tuple[str, str]],
    typestore: Any,
    *,
    requested: str | None,
    mapping: FieldMapping | None,
    sample: Sampler | None = None,
) -> tuple[str, str, Adapter]:
    """Pick the sonar topic to read and its adapter.

    A topic with a built-in adapter, or one the mapping describes, is read. When none is, the
    topics are ranked by how much they look like a sonar (:func:`sonarlab.io.suggest.rank_topics`,
    on their definitions and the values of their first messages): with an
    :class:`~sonarlab.config.AutoMapping` (``mapping="auto"``) the one sonar-looking topic is read
    through the suggested mapping; without one, the error suggests the mapping for the best one.

    Args:
        path: The log, for messages.
        topics: ``(topic, message type)`` of every topic in the log.
        typestore: A typestore that knows the log's types.
        requested: The topic the user asked for, if any.
        mapping: The user's mapping, if any.
        sample: Gives the first messages of topics, for the ranking and the suggestion; without
            it, they rest on the definitions alone.

    Returns:
        ``(topic, message type, adapter)``.

    Raises:
        ConfigError: the requested topic is not in the log, or several sonar topics are and none
            was requested (the message lists them).
        UnsupportedMessageError: no topic can be read; the message lists the topics and types
            and shows the mapping that would read the most sonar-like one.
    """
    from sonarlab.errors import ConfigError  # noqa: PLC0415 - kept local: errors is tiny anyway

    auto = mapping if isinstance(mapping, AutoMapping) else None
    given = None if auto is not None else mapping
    listing = ", ".join(f"{t} ({ty})" for t, ty in topics) or "none"
    if requested is not None:
        match = [(t, ty) for t, ty in topics if t == requested]
        if not match:
            msg = f"topic {requested!r} is not in the log"
            raise ConfigError(msg, path=path, hint=f"its topics are: {listing}")
        topic, msgtype = match[0]
        adapter = adapter_for(msgtype, typestore, given)
        if adapter is None or auto is not None:
            data = sampled_topics(path, [(topic, msgtype)], typestore, sample)[0]
            suggestion = suggest(data, rank_topics([data]), builtin=None if adapter is None else adapter.name)
            _tell(auto, suggestion)
            if adapter is None and auto is not None:
                return topic, msgtype, _suggested(path, suggestion, auto)
        if adapter is None:
            raise UnsupportedMessageError(
                f"topic {topic!r} holds {msgtype}, which sonarlab has no adapter for",
                path=path,
                hint=f"describe it with a mapping, e.g. {suggestion.map_options()} (`sonarlab map "
                f"{path}` shows what it rests on; --map auto reads the topic with it)",
            )
        return topic, msgtype, adapter
    readable = [(t, ty, a) for t, ty in topics if (a := adapter_for(ty, typestore, given)) is not None]
    if len(readable) > 1:
        names = ", ".join(f"{t} ({ty})" for t, ty, _ in readable)
        msg = f"the log has {len(readable)} sonar topics: {names}"
        raise ConfigError(msg, path=path, hint="choose one with --topic (Python: open_log(..., topic=...))")
    if len(readable) == 1 and (auto is None or auto.on_suggestion is None):
        return readable[0]
    datas = sampled_topics(path, topics, typestore, sample)
    ranking = rank_topics(datas)
    by_topic = {d.topic: d for d in datas}
    if readable:  # sonarlab map on a log a built-in adapter reads: the evidence, for the mounting
        topic, msgtype, adapter = readable[0]
        _tell(auto, suggest(by_topic[topic], ranking, builtin=adapter.name))
        return readable[0]
    sonar = [c for c in ranking if c.sonar_like]
    if auto is not None:
        if len(sonar) > 1:
            names = ", ".join(f"{c.topic} ({c.message_type})" for c in sonar)
            msg = f"{len(sonar)} topics look like a sonar: {names}"
            raise ConfigError(
                msg, path=path, hint="choose one with --topic; `sonarlab map` shows the ranking"
            )
        if sonar:
            suggestion = suggest(by_topic[sonar[0].topic], ranking)
            _tell(auto, suggestion)
            return suggestion.topic, suggestion.message_type, _suggested(path, suggestion, auto)
    if not ranking:
        raise UnsupportedMessageError(
            "the log has no topics", path=path, hint="check that the recording holds messages"
        )
    best = ranking[0]
    suggestion = suggest(by_topic[best.topic], ranking)
    _tell(auto, suggestion)
    what = (
        "looks most like a sonar"
        if best.sonar_like
        else "is the nearest to a sonar, though it does not look like one"
    )
    raise UnsupportedMessageError(
        f"no topic holds a sonar message type sonarlab knows (topics: {listing})",
        path=path,
        hint=f"{best.topic} ({best.message_type}) {what}; describe it with a mapping, e.g. "
        f"{suggestion.map_options()} (`sonarlab map {path}` shows what it rests on"
        + ("; --map auto reads it so)" if best.sonar_like else ")"),
    )


def _tell(auto: AutoMapping | None, suggestion: Suggestion) -> None:
    if auto is not None and auto.on_suggestion is not None:
        auto.on_suggestion(suggestion)


def _suggested(path: str, suggestion: Suggestion, auto: AutoMapping) -> Adapter:
    """The adapter of a suggested mapping, with the keys given beside ``auto`` winning."""
    from dataclasses import replace  # noqa: PLC0415

    mapping = replace(suggestion.mapping, **auto.given())
    if mapping.angle is None or mapping.intensities is None:
        missing = " and ".join(k for k in ("angle", "intensities") if getattr(mapping, k) is None)
        raise UnsupportedMessageError(
            f"{suggestion.topic} ({suggestion.message_type}) has no field that could be the {missing}",
            path=path,
            hint=f"give it beside auto: --map auto --map {missing.split()[0]}=<field>",
        )
    return Adapter(f"{suggestion.message_type} (through the suggested mapping: sonarlab map)", mapping)

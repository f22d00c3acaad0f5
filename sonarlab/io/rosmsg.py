"""Vectorized decoding of serialized ROS messages (CDR and ROS1) into columns of numpy arrays.

Readers hand over many raw messages of one type at once; :func:`decode_columns` walks the type's
field definitions (from a ``rosbags`` typestore, built from the definitions embedded in the log)
once for all messages, keeping one read position per message in an int64 array. A primitive is
read for every message with one numpy gather; a string or a sequence moves each message's
position by its own length. Only the fields asked for are kept, as :class:`Column` values.

The walk follows the serializers exactly: ROS1 packs fields with no padding; CDR (ROS2, after its
4-byte encapsulation header) aligns each primitive to its size (at most 8) relative to the start
of the data, aligns sequence elements only when the sequence is not empty, and aligns each
struct element to its first field. Sequences of structs are vectorized when the struct holds only
fixed-size fields laid out the same way in every element; anything else (strings or sequences
inside sequence elements, big-endian CDR) raises :class:`Unsupported` and the caller falls back
to :func:`columns_from_objects` over messages deserialized by rosbags.

A message whose lengths run past its end is marked bad (``Decoded.bad``) and contributes no
values; a corrupt length can never make the decoder allocate more than the batch's own bytes.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, overload

import numpy as np
import numpy.typing as npt

__all__ = [
    "Column",
    "Decoded",
    "Encoding",
    "Packed",
    "Unsupported",
    "columns_from_objects",
    "decode_columns",
    "normalize_type",
]

Encoding = Literal["cdr", "ros1"]

_PRIMITIVES: dict[str, str] = {
    "bool": "u1",
    "byte": "u1",
    "char": "u1",
    "int8": "i1",
    "uint8": "u1",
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

UNIFORM_LAYOUTS = True
"""Walk batches whose messages share one layout with one position (tests turn it off to compare)."""


class Unsupported(Exception):  # noqa: N818 - a signal to fall back, not an error a user sees
    """The fast decoder cannot handle this layout; deserialize message by message instead."""


def normalize_type(name: str) -> str:
    """``pkg/Type`` or ``pkg/msg/Type`` as ``pkg/msg/Type`` (the rosbags spelling)."""
    parts = name.strip().split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return name.strip()


@dataclass(frozen=True, slots=True)
class Column:
    """Values of one field path for every message of a batch.

    A scalar field gives ``values`` of shape ``(n,)``. A sequence (or fixed array) gives ``values``
    of shape ``(n, width)`` padded with zeros past each message's ``counts``.
    """

    values: npt.NDArray[Any]
    counts: npt.NDArray[np.int64] | None = None

    @property
    def ragged(self) -> bool:
        """Whether the column holds a sequence per message."""
        return self.counts is not None


@dataclass(slots=True)
class Decoded:
    """Columns for the requested paths and the messages that could not be decoded."""

    columns: dict[str, Column]
    bad: npt.NDArray[np.bool_]
    reasons: dict[int, str] = field(default_factory=dict)


def _fielddefs(typestore: Any, name: str) -> list[tuple[str, Any]]:
    try:
        return list(typestore.fielddefs[name][1])
    except KeyError:
        msg = f"no definition for {name}"
        raise Unsupported(msg) from None


def _strided_field(
    buf: npt.NDArray[np.uint8], at: int, n: int, step: int, dt: np.dtype[Any]
) -> npt.NDArray[Any]:
    """``n`` values of ``dt`` from byte ``at`` of ``buf``, ``step`` bytes apart, as an array of their own.

    A 1-D view of the field itself: numpy copies it element by element, several times faster
    than an ``(n, size)`` block of bytes row by row. ``buf`` is contiguous (``decode_columns``
    and :class:`Packed` see to it).
    """
    view: npt.NDArray[Any] = np.ndarray(shape=(n,), dtype=dt, buffer=buf, offset=at, strides=(step,))
    return view.copy()


class _Walker:
    """One pass over the fields of a message type for a batch of messages."""

    def __init__(
        self,
        buf: npt.NDArray[np.uint8],
        starts: npt.NDArray[np.int64],
        ends: npt.NDArray[np.int64],
        encoding: Encoding,
        typestore: Any,
        wanted: set[str],
    ) -> None:
        self.buf = buf
        self.ends = ends
        self.cdr = encoding == "cdr"
        self.origin = starts + 4 if self.cdr else starts.copy()
        self.pos = self.origin.copy()
        self.typestore = typestore
        self.wanted = wanted
        self.bad = np.zeros(len(starts), dtype=bool)
        self.columns: dict[str, Column] = {}
        self.reasons: dict[int, str] = {}

    # -- primitives -------------------------------------------------------------------------

    def _align(self, size: int) -> None:
        if self.cdr and size > 1:
            a = min(size, 8)
            rel = self.pos - self.origin
            self.pos = self.origin + ((rel + a - 1) // a) * a

    def _mark(self, where: npt.NDArray[np.bool_], reason: str) -> None:
        for i in np.flatnonzero(where & ~self.bad):
            self.reasons[int(i)] = reason
        self.bad |= where

    def _gather(self, pos: npt.NDArray[np.int64], dtype: str) -> npt.NDArray[Any]:
        dt = np.dtype("<" + dtype)
        size = dt.itemsize
        over = pos + size > self.ends
        if over.any():
            self._mark(over, "message ends inside a field")
        n = len(pos)
        if n > 1 and not self.bad.any():
            # Messages of one layout lie at a fixed stride (the usual case): read the field
            # through a strided view, with no index array.
            step = int(pos[1] - pos[0])
            if (
                step >= size
                and int(pos[-1]) == int(pos[0]) + (n - 1) * step
                and bool((np.diff(pos) == step).all())
            ):
                return _strided_field(self.buf, int(pos[0]), n, step, dt)
        safe = np.where(self.bad, 0, pos)
        idx = safe[:, None] + np.arange(size)
        raw = self.buf[idx]
        return raw.view(dt).reshape(n)

    def _primitive(self, path: str, dtype: str) -> None:
        size = np.dtype(dtype).itemsize
        self._align(size)
        if path in self.wanted:
            values = self._gather(self.pos, dtype)
            self.columns[path] = Column(np.where(self.bad, 0, values).astype(values.dtype))
        else:
            over = self.pos + size > self.ends
            if over.any():
                self._mark(over, "message ends inside a field")
        self.pos = self.pos + size

    def _count(self) -> npt.NDArray[np.int64]:
        self._align(4)
        count = self._gather(self.pos, "u4").astype(np.int64)
        self.pos = self.pos + 4
        count[self.bad] = 0
        return count

    def _string(self) -> None:
        length = self._count()
        too_long = self.pos + length > self.ends
        if too_long.any():
            self._mark(too_long, "a string runs past the end of the message")
        self.pos = self.pos + np.where(self.bad, 0, length)

    # -- composites -------------------------------------------------------------------------

    def walk(self, typename: str, prefix: str) -> None:
        for name, desc in _fielddefs(self.typestore, typename):
            path = f"{prefix}{name}"
            kind = int(desc[0])
            if kind == _BASE:
                base = desc[1][0]
                if base == "string":
                    self._string()
                elif base in _PRIMITIVES:
                    self._primitive(path, _PRIMITIVES[base])
                else:
                    msg = f"primitive {base}"
                    raise Unsupported(msg)
            elif kind == _NAME:
                self.walk(desc[1], f"{path}.")
            elif kind in (_ARRAY, _SEQUENCE):
                sub, fixed = desc[1]
                count = self._count() if kind == _SEQUENCE else self._fixed(int(fixed))
                if int(sub[0]) == _BASE:
                    self._primitive_sequence(path, sub[1][0], count)
                else:
                    self._struct_sequence(path, sub[1], count)
            else:  # pragma: no cover - rosbags knows no other node types
                msg = f"node type {kind}"
                raise Unsupported(msg)

    def _fixed(self, count: int) -> npt.NDArray[np.int64]:
        return np.full(len(self.pos), count, np.int64)

    def _primitive_sequence(self, path: str, base: str, count: npt.NDArray[np.int64]) -> None:
        if base == "string":
            if (count[~self.bad] > 0).any():
                raise Unsupported("sequences of strings")
            return
        if base not in _PRIMITIVES:
            msg = f"sequence of {base}"
            raise Unsupported(msg)
        dtype = _PRIMITIVES[base]
        size = np.dtype(dtype).itemsize
        if self.cdr and size > 1:
            aligned = self.origin + ((self.pos - self.origin + min(size, 8) - 1) // min(size, 8)) * min(
                size, 8
            )
            self.pos = np.where(count > 0, aligned, self.pos)
        nbytes = count * size
        over = self.pos + nbytes > self.ends
        if over.any():
            self._mark(over, "a sequence runs past the end of the message")
            count = np.where(self.bad, 0, count)
            nbytes = count * size
        if path in self.wanted:
            width = int(count.max()) if len(count) else 0
            if width:
                values = _rows(self.buf, self.pos, count, width, np.dtype("<" + dtype))
            else:
                values = np.zeros((len(count), 0), dtype=np.dtype("<" + dtype))
            self.columns[path] = Column(values, count.copy())
        self.pos = self.pos + nbytes

    def _struct_layout(self, typename: str) -> tuple[list[tuple[str, str, int]], int, int]:
        """Field (path, dtype, offset) list, element stride and alignment of a fixed struct."""
        out: list[tuple[str, str, int]] = []
        off = 0
        first_align = 0
        max_align = 1

        def visit(tname: str, prefix: str) -> None:
            nonlocal off, first_align, max_align
            for name, desc in _fielddefs(self.typestore, tname):
                kind = int(desc[0])
                if kind == _NAME:
                    visit(desc[1], f"{prefix}{name}.")
                    continue
                if kind != _BASE or desc[1][0] not in _PRIMITIVES:
                    raise Unsupported("a sequence of structs with variable-size fields")
                dtype = _PRIMITIVES[desc[1][0]]
                size = np.dtype(dtype).itemsize
                a = min(size, 8) if self.cdr else 1
                off = (off + a - 1) // a * a
                first_align = first_align or a
                max_align = max(max_align, a)
                out.append((f"{prefix}{name}", dtype, off))
                off += size

        visit(typename, "")
        if self.cdr and first_align != max_align:
            raise Unsupported("a struct whose first field is not its most aligned")
        stride = (off + max_align - 1) // max_align * max_align
        return out, stride, max_align

    def _struct_sequence(self, path: str, typename: str, count: npt.NDArray[np.int64]) -> None:
        layout, stride, align = self._struct_layout(typename)
        if self.cdr and align > 1:
            aligned = self.origin + ((self.pos - self.origin + align - 1) // align) * align
            self.pos = np.where(count > 0, aligned, self.pos)
        # The last element need not be padded to the stride.
        last = layout[-1][2] + np.dtype(layout[-1][1]).itemsize if layout else 0
        nbytes = np.where(count > 0, (count - 1) * stride + last, 0)
        over = self.pos + nbytes > self.ends
        if over.any():
            self._mark(over, "a sequence runs past the end of the message")
            count = np.where(self.bad, 0, count)
            nbytes = np.where(count > 0, (count - 1) * stride + last, 0)
        width = int(count.max()) if len(count) else 0
        j = np.arange(width)
        valid = j[None, :] < count[:, None]
        for sub, dtype, off in layout:
            full = f"{path}[].{sub}"
            if full not in self.wanted:
                continue
            size = np.dtype(dtype).itemsize
            if width:
                byte_idx = self.pos[:, None, None] + (j[:, None] * stride + off + np.arange(size))[None, :, :]
                byte_idx = np.where(valid[:, :, None], byte_idx, 0)
                values = self.buf[byte_idx].view(np.dtype("<" + dtype)).reshape(len(count), width)
                values = np.where(valid, values, 0).astype(values.dtype)
            else:
                values = np.zeros((len(count), 0), dtype=np.dtype("<" + dtype))
            self.columns[full] = Column(values, count.copy())
        self.pos = self.pos + nbytes


class _NotUniform(Exception):  # noqa: N818 - a signal to walk message by message position
    """The messages of a batch do not all share one layout."""


class _UniformWalker(_Walker):
    """The walk for messages that all share one layout: one position for all of them.

    Messages of one length at a fixed stride, whose every sequence count and string length is
    the same, have every field at the same offset: the walk follows one offset (Python ints)
    and reads each count once for all messages to check that it is the same, and each wanted
    field is one strided view. Anything else (a count that differs, a field past the end)
    raises :class:`_NotUniform`, and the batch is walked with one position per message, which
    gives the same columns and finds the bad messages.
    """

    def __init__(
        self,
        buf: npt.NDArray[np.uint8],
        starts: npt.NDArray[np.int64],
        length: int,
        step: int,
        encoding: Encoding,
        typestore: Any,
        wanted: set[str],
    ) -> None:
        n = len(starts)
        super().__init__(buf, starts[:1], starts[:1] + length, encoding, typestore, wanted)
        self.n = n
        self.step = step
        self.first = int(self.origin[0])
        self.rel = 0
        self.room = length - (4 if self.cdr else 0)
        self.bad = np.zeros(n, dtype=bool)

    def _align(self, size: int) -> None:
        if self.cdr and size > 1:
            a = min(size, 8)
            self.rel = (self.rel + a - 1) // a * a

    def _need(self, nbytes: int) -> None:
        if self.rel + nbytes > self.room:
            raise _NotUniform

    def _field(self, offset: int, dtype: str) -> npt.NDArray[Any]:
        return _strided_field(self.buf, self.first + offset, self.n, self.step, np.dtype("<" + dtype))

    def _primitive(self, path: str, dtype: str) -> None:
        size = np.dtype(dtype).itemsize
        self._align(size)
        self._need(size)
        if path in self.wanted:
            self.columns[path] = Column(self._field(self.rel, dtype))
        self.rel += size

    def _count(self) -> int:  # type: ignore[override]
        self._align(4)
        self._need(4)
        counts = self._field(self.rel, "u4")
        value = int(counts[0])
        if (counts != value).any():
            raise _NotUniform
        self.rel += 4
        return value

    def _string(self) -> None:
        length = self._count()
        self._need(length)
        self.rel += length

    def _fixed(self, count: int) -> int:  # type: ignore[override]
        return count

    def _primitive_sequence(self, path: str, base: str, count: int) -> None:  # type: ignore[override]
        if base == "string":
            if count > 0:
                raise Unsupported("sequences of strings")
            return
        if base not in _PRIMITIVES:
            msg = f"sequence of {base}"
            raise Unsupported(msg)
        dt = np.dtype("<" + _PRIMITIVES[base])
        if count > 0:
            self._align(dt.itemsize)
        self._need(count * dt.itemsize)
        if path in self.wanted:
            if count:
                pos = self.first + self.rel + self.step * np.arange(self.n, dtype=np.int64)
                values = _rows(self.buf, pos, np.full(self.n, count, np.int64), count, dt)
            else:
                values = np.zeros((self.n, 0), dtype=dt)
            self.columns[path] = Column(values, np.full(self.n, count, np.int64))
        self.rel += count * dt.itemsize

    def _struct_sequence(self, path: str, typename: str, count: int) -> None:  # type: ignore[override]
        layout, stride, align = self._struct_layout(typename)
        if self.cdr and align > 1 and count > 0:
            self.rel = (self.rel + align - 1) // align * align
        last = layout[-1][2] + np.dtype(layout[-1][1]).itemsize if layout else 0
        nbytes = (count - 1) * stride + last if count > 0 else 0
        self._need(nbytes)
        for sub, dtype, off in layout:
            full = f"{path}[].{sub}"
            if full not in self.wanted:
                continue
            dt = np.dtype("<" + dtype)
            if count:
                raw = np.lib.stride_tricks.as_strided(
                    self.buf[self.first + self.rel + off :],
                    shape=(self.n, count, dt.itemsize),
                    strides=(self.step, stride, 1),
                    writeable=False,
                )
                # a copy even where the view is contiguous (ROS1 messages of only this array
                # of one-field structs, back to back), as the per-message walk gives
                values = raw.copy().view(dt).reshape(self.n, count)
            else:
                values = np.zeros((self.n, 0), dtype=dt)
            self.columns[full] = Column(values, np.full(self.n, count, np.int64))
        self.rel += nbytes


def _uniform_step(starts: npt.NDArray[np.int64], lengths: npt.NDArray[np.int64]) -> int | None:
    """The stride between messages of one length at a fixed stride, else None."""
    n = len(starts)
    if n < 2 or not (lengths == lengths[0]).all():
        return None
    step = int(starts[1] - starts[0])
    if step < 0 or not (np.diff(starts) == step).all():
        return None
    return step


def _rows(
    buf: npt.NDArray[np.uint8],
    pos: npt.NDArray[np.int64],
    count: npt.NDArray[np.int64],
    width: int,
    dt: np.dtype[Any],
) -> npt.NDArray[Any]:
    """Each message's ``count`` values of ``dt`` from ``pos``, as an ``(n, width)`` block padded with zeros.

    When every message holds ``width`` values at a fixed stride (messages of one length, the
    usual case), the block is a read-only strided view of ``buf``: no index arrays, no copy.
    Otherwise the valid bytes are gathered in row order with one flat index (a byte each) and
    scattered into the block.
    """
    n = len(pos)
    size = dt.itemsize
    if (count == width).all():
        step = int(pos[1] - pos[0]) if n > 1 else 0
        if step >= 0 and (n == 1 or bool((np.diff(pos) == step).all())):
            first = int(pos[0])
            view = np.lib.stride_tricks.as_strided(
                buf[first:], shape=(n, width * size), strides=(step, 1), writeable=False
            )
            return view.view(dt)
    nbytes = count * size
    row_first = np.cumsum(nbytes) - nbytes
    flat = np.repeat(pos - row_first, nbytes) + np.arange(int(nbytes.sum()))
    values = np.zeros((n, width), dtype=dt)
    values[np.arange(width)[None, :] < count[:, None]] = buf[flat].view(dt)
    return values


class Packed(Sequence[memoryview]):
    """Serialized messages lying in one buffer: message ``i`` is ``buf[starts[i]:ends[i]]``.

    A reader that holds many messages in one block (an MCAP chunk) passes this instead of a list
    of slices, and :func:`decode_columns` reads the block in place: no per-message objects and
    no copy. Indexing gives a ``memoryview`` of one message (for the message-by-message
    fallback), slicing a ``Packed`` of the selection.

    Args:
        buf: The block, uint8.
        starts: int64 offset of each message's first byte in ``buf``.
        ends: int64 offset just past each message's last byte; ``starts <= ends <= len(buf)``.

    Raises:
        ValueError: the offsets do not fit ``buf``.
    """

    __slots__ = ("buf", "ends", "starts")

    def __init__(self, buf: npt.NDArray[np.uint8], starts: npt.ArrayLike, ends: npt.ArrayLike) -> None:
        # contiguous: the walks read fields through views of a one-byte stride
        self.buf = np.ascontiguousarray(np.asarray(buf, dtype=np.uint8).reshape(-1))
        self.starts: npt.NDArray[np.int64] = np.asarray(starts, dtype=np.int64).reshape(-1)
        self.ends: npt.NDArray[np.int64] = np.asarray(ends, dtype=np.int64).reshape(-1)
        if self.starts.shape != self.ends.shape:
            msg = f"Packed has {self.starts.size} starts for {self.ends.size} ends"
            raise ValueError(msg)
        if self.starts.size and (
            (self.starts < 0).any() or (self.ends < self.starts).any() or self.ends.max() > self.buf.size
        ):
            msg = f"Packed offsets must satisfy 0 <= starts <= ends <= {self.buf.size}"
            raise ValueError(msg)

    def __len__(self) -> int:
        return int(self.starts.size)

    @overload
    def __getitem__(self, index: int) -> memoryview: ...

    @overload
    def __getitem__(self, index: slice) -> Packed: ...

    def __getitem__(self, index: int | slice) -> memoryview | Packed:
        if isinstance(index, slice):
            return Packed(self.buf, self.starts[index], self.ends[index])
        return self.buf.data[int(self.starts[index]) : int(self.ends[index])]

    def __iter__(self) -> Iterator[memoryview]:
        view = self.buf.data
        for s, e in zip(self.starts.tolist(), self.ends.tolist(), strict=True):
            yield view[s:e]


def decode_columns(
    raw: Sequence[bytes | memoryview],
    msgtype: str,
    typestore: Any,
    *,
    encoding: Encoding,
    paths: Sequence[str],
) -> Decoded:
    """Decode the given field paths of many serialized messages of one type at once.

    Args:
        raw: Serialized messages (CDR with its 4-byte header, or ROS1): a sequence of byte
            strings, or a :class:`Packed` block read in place.
        msgtype: The type, ``pkg/msg/Type``.
        typestore: A rosbags typestore that knows the type and its dependencies.
        encoding: ``cdr`` or ``ros1``.
        paths: Field paths: dots into nested messages, ``name[].field`` into sequences of structs.

    Returns:
        The columns (paths that the type does not have are absent) and a mask of bad messages.

    Raises:
        Unsupported: the layout needs the message-by-message decoder.
    """
    n = len(raw)
    if isinstance(raw, Packed):
        # Read in place: no per-message objects, no copy (but for padding a tiny buffer).
        starts, ends = raw.starts, raw.ends
        lengths = ends - starts
        buf = raw.buf if raw.buf.size >= 16 else np.concatenate([raw.buf, np.zeros(16, np.uint8)])
    else:
        lengths = np.fromiter((len(r) for r in raw), dtype=np.int64, count=n)
        ends = np.cumsum(lengths)
        starts = ends - lengths
        # Padding keeps the gathers of bad messages (redirected to offset 0) in bounds.
        buf = np.frombuffer(b"".join([*raw, bytes(16)]), dtype=np.uint8)
    step = _uniform_step(starts, lengths) if UNIFORM_LAYOUTS else None
    if step is not None and (encoding != "cdr" or (lengths[0] >= 4 and (buf[starts + 1] == 1).all())):
        uniform = _UniformWalker(buf, starts, int(lengths[0]), step, encoding, typestore, set(paths))
        try:
            uniform.walk(normalize_type(msgtype), "")
        except _NotUniform:
            pass
        else:
            return Decoded(uniform.columns, uniform.bad, {})
    walker = _Walker(buf, starts, ends, encoding, typestore, set(paths))
    if encoding == "cdr":
        short = lengths < 4
        walker._mark(short, "message shorter than its CDR header")
        if n and not short.all():
            kind = buf[np.where(short, 0, starts) + 1]
            if ((kind != 1) & ~short).any():  # 0x00 0x01: little-endian CDR
                raise Unsupported("big-endian or XCDR2 encapsulation")
    walker.walk(normalize_type(msgtype), "")
    over = walker.pos > ends
    if over.any():
        walker._mark(over, "message ends before its last field")
    return Decoded(walker.columns, walker.bad, walker.reasons)


def columns_from_objects(messages: Sequence[object], paths: Sequence[str]) -> dict[str, Column]:
    """The same columns as :func:`decode_columns`, from deserialized message objects.

    The fallback for layouts the vectorized decoder does not handle. Attribute access per message
    and field; arrays are converted with numpy. Paths a message type lacks are absent.
    """
    out: dict[str, Column] = {}
    if not messages:
        return out
    for path in paths:
        head, sep, tail = path.partition("[].")
        try:
            first = _get(messages[0], head)
        except AttributeError:
            continue
        if sep:
            rows = [np.asarray([_get(e, tail) for e in _get(m, head)]) for m in messages]
        elif isinstance(first, np.ndarray | list | tuple | bytes | bytearray):
            rows = [_as_array(_get(m, head)) for m in messages]
        else:
            out[path] = Column(np.asarray([_get(m, head) for m in messages]))
            continue
        counts = np.asarray([r.shape[0] for r in rows], dtype=np.int64)
        width = int(counts.max()) if len(counts) else 0
        dtype = next((r.dtype for r in rows if r.size), np.dtype(np.float64))
        values = np.zeros((len(rows), width), dtype=dtype)
        for i, r in enumerate(rows):
            values[i, : r.shape[0]] = r
        out[path] = Column(values, counts)
    return out


def _as_array(value: object) -> npt.NDArray[Any]:
    if isinstance(value, bytes | bytearray):
        return np.frombuffer(value, dtype=np.uint8)
    return np.asarray(value)


def _get(obj: object, path: str) -> Any:
    for part in path.split("."):
        obj = getattr(obj, part)
    return obj

"""Sweep segmentation: a stream of :class:`~sonarlab.types.PingBatch` into a stream of scans.

A mechanically scanning sonar sweeps its head back and forth over a sector (sector scanning) or
round and round (continuous scanning). :func:`assemble_scans` cuts the time-ordered ping stream
into :class:`~sonarlab.types.Scan` objects, one sweep each. It streams: it holds the pings since
the last emitted boundary plus a bounded look-ahead, never the whole log, and its result depends
only on the ping sequence, never on how the stream was split into batches.

Rules, with ``J = jitter_rad`` and ``Theta = half_angle_rad``:

1. **Angles.** ``angle_rad`` is wrapped into [-pi, pi) and unwrapped with an integer turn count
   ``k`` (``u = angle + 2 pi k``; ``k`` steps by one when consecutive angles jump by more than half
   a turn, as :func:`numpy.unwrap` does). ``angle_rad`` is an affine function (``direction *
   (raw - zero)``) of the raw device angle modulo a turn, so the reversals of ``u`` are exactly
   those of the raw angle sequence: sector assembly does not depend on the mounting.
2. **Reversals** (sector scanning). Within a piece (the pings between two time gaps) the sweep
   direction is tracked with hysteresis: the direction is established once the angle has spanned
   more than ``J``; while moving one way the running extreme is kept (the *last* ping holding it,
   so repeated angles at the end of a sweep stay with that sweep); a reversal is confirmed when
   the angle has come back from that extreme by more than ``J``. Back-steps of ``J`` or less,
   repeated angles and jitter are therefore never reversals. The extreme ping is the last ping of
   the ending scan; the next scan starts with the following ping. Reason ``"reversal"``.
3. **Wraps** (continuous scanning). In a direction segment (the pings from one reversal ping to
   the next, or to the end of the piece) that spans at least a full turn, a scan ends once per
   turn, where ``angle_rad`` crosses +-pi, the direction opposite the sonar axis: a scan starts
   at each ping where the turn count of the segment's running extreme (running max of ``k``
   moving to starboard, running min moving to port) changes, so jitter at the crossing cannot
   make two boundaries. The last ping before the crossing ends the scan. Reason ``"wrap"``.
   Segments spanning less than a turn are sector sweeps and never wrap, whatever the mounting.
4. **Time gaps.** A gap between consecutive pings longer than ``max_gap_ns`` ends a scan (reason
   ``"gap"``) and starts a new piece: direction tracking starts afresh after it. The default is
   ``max(1 s, 10 x the median ping interval of the first min(1000, n) pings)``, fixed once from
   the start of the stream (which is looked ahead for) so that it does not depend on batching.
   **Jumps.** A step ``|u[i] - u[i-1]|`` larger than ``2 J + 4 s``, where ``s`` is the largest
   of the (up to 8) steps before it, is a jump of the head, not a sweep: an operator who
   re-commands the sector mid-log (a Ping360 going from 285 to 200 gradians at once). It ends
   the scan before ping ``i`` (reason ``"jump"``) and starts a new piece at ``i``, as a gap does.
   A step with no step before it (into the stream's second ping), or only steps of zero (a
   head at rest, whose sweep step is not known), is never a jump.
   (``2 J``: noise within the jitter cannot make a jump; ``4 s``: missed pings, or a head that
   repeats each angle, cannot either.)
5. **Settings.** A lasting change of the pair (``n_samples``, ``range_step_m``; NaN equals NaN)
   ends a scan (reason ``"settings"``). A run of equal settings shorter than
   ``settings_min_pings`` pings is transient and never splits a scan; a boundary is placed at the
   first ping of a non-transient run whose settings differ from those of the previous
   non-transient run.
6. **Reasons and completeness.** The first scan starts with reason ``"log"`` and the last ends
   with ``"log"``. Where several boundaries fall on the same ping, the reason is the first of
   gap, jump, reversal, wrap, settings. Without ``Theta``, a scan is complete when it starts and
   ends at a reversal or a wrap. With ``Theta``, each scan keeps only its pings with
   ``|angle_rad| <= Theta`` (plus 1e-9 rad of slack), scans left empty are dropped, and a scan is
   complete when its kept pings reach ``-Theta + J`` and ``Theta - J``. Either way a scan of one
   or two (kept) pings is never complete: it is no sweep.
7. **Direction.** +1 when ``u`` of the scan's last (kept) ping is not below that of its first,
   else -1; a single-ping scan takes the direction of its segment when that direction was
   established by that ping, else +1.
8. **Index** counts emitted scans from 0; ``t_start_ns``/``t_end_ns`` are the times of the first
   and last (kept) pings. ``Scan.pings`` is as wide as the scan needs: intensity columns beyond
   every ping's ``n_samples`` that hold only NaN padding are dropped, so the pings too are the
   same whatever the batching.
9. **Look-ahead bound.** If no boundary after the start ``s`` of the current scan is settled
   by the time the pings ``s .. s + max_lookahead_pings - 1`` are in (a head resting still, or
   creeping within the jitter, for a long time), those pings are emitted as one scan ending with
   reason ``"log"``, and the next scan starts with reason ``"log"``: an incomplete scan, never an
   error, and memory stays bounded. Boundaries settled later that fall inside the emitted pings
   are ignored.
10. **Time order.** Ping times must never decrease; :class:`~sonarlab.errors.LogFormatError`
    is raised where they do.

The work is vectorized over the buffered pings with numpy; Python loops run over boundaries,
settings runs and batches, never over pings.
"""

from __future__ import annotations

import bisect
import math
import operator
from collections import deque
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Final, Generic, Literal, TypeVar, cast

import numpy as np
import numpy.typing as npt

from sonarlab.angles import wrap
from sonarlab.errors import ConfigError, LogFormatError
from sonarlab.scantable import scan_table, scanning_mode
from sonarlab.types import PingBatch, ProfileBatch, Scan

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Iterator

    from sonarlab.types import AngleUnit, BoundaryReason

__all__ = ["ScanSpan", "assemble_scans", "scan_spans", "scan_table", "scanning_mode"]

_TWO_PI: Final = 2.0 * math.pi
_ANGLE_SLACK_RAD: Final = 1e-9
"""Slack on the half-angle crop, so that a ping logged exactly at +-Theta is kept."""
_GAP_FLOOR_NS: Final = 1_000_000_000
_GAP_SAMPLE_PINGS: Final = 1000
_GAP_FACTOR: Final = 10
_WINDOW_PINGS: Final = 128
"""First window of the search for the next reversal; it doubles while nothing is found."""
_STEP_PINGS = 64
"""Pings to gather before running the detectors again (amortizes their per-call overhead)."""
_PRIORITY: Final[dict[BoundaryReason, int]] = {"gap": 5, "jump": 4, "reversal": 3, "wrap": 2, "settings": 1}
_JUMP_WINDOW: Final = 8
"""Steps before a step that set its jump threshold (rule 4)."""
_JUMP_STEPS: Final = 4.0
_MIN_COMPLETE_PINGS: Final = 3
_SWEEP_REASONS: Final[frozenset[BoundaryReason]] = frozenset({"reversal", "wrap"})

_NO_SPAN: Final = (math.inf, -math.inf)
"""A ``span`` for :meth:`_Segment.take` that leaves the segment's angle span as it is."""
_MAX: Final = np.maximum.reduce
_MIN: Final = np.minimum.reduce
"""The ufunc reductions, called directly: the detectors call them on short arrays, often."""

_T = TypeVar("_T", bound=np.generic)
FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True, eq=False)
class ScanSpan:
    """Where a scan lies in the ping stream: a :class:`~sonarlab.types.Scan` without its pings.

    For consumers that keep the per-ping values they need themselves (replay keeps symbols and
    angles) and so need not have every scan's intensities gathered and copied.

    Attributes:
        index: ``Scan.index``.
        first: Position in the stream (0-based, over all pings passed in) of the scan's first
            ping before any half-angle crop.
        last: Position of its last ping, likewise (``first <= last``).
        keep: With a half-angle, int64 positions of the pings the scan keeps (ascending, within
            ``first .. last``); None: all of ``first .. last``.
        t_start_ns: ``Scan.t_start_ns``.
        t_end_ns: ``Scan.t_end_ns``.
        direction: ``Scan.direction``.
        complete: ``Scan.complete``.
        start_reason: ``Scan.start_reason``.
        end_reason: ``Scan.end_reason``.
    """

    index: int
    first: int
    last: int
    keep: npt.NDArray[np.int64] | None
    t_start_ns: int
    t_end_ns: int
    direction: Literal[1, -1]
    complete: bool
    start_reason: BoundaryReason
    end_reason: BoundaryReason

    @property
    def n_pings(self) -> int:
        """Pings in the scan (after the crop): ``Scan.n_pings``."""
        return self.last + 1 - self.first if self.keep is None else int(self.keep.shape[0])


def assemble_scans(
    pings: Iterable[PingBatch],
    half_angle_rad: float | None = None,
    *,
    jitter_rad: float = math.radians(2.0),
    max_gap_ns: int | None = None,
    settings_min_pings: int = 3,
    max_lookahead_pings: int = 100_000,
) -> Iterator[Scan]:
    """Cut a time-ordered stream of pings into scans, one sweep each.

    The rules (reversals, wraps, gaps, settings changes, completeness) are those of the module
    docstring of :mod:`sonarlab.scans`. The result depends only on the sequence of pings, not on
    how it is split into batches; batches may be empty, hold a single ping, or have different
    intensity widths.

    Args:
        pings: Batches of pings in time order, as from ``Log.pings()``.
        half_angle_rad: Half-width ``Theta`` of the sector of interest, in radians, in (0, pi].
            When given, each scan keeps only its pings with ``|angle_rad| <= Theta``, scans left
            empty are dropped, and completeness means covering the sector; when None, scans keep
            all their pings and are complete when they start and end at a reversal or a wrap.
        jitter_rad: Hysteresis of the reversal detection, in radians, in [0, pi): a back-step of
            at most this much is jitter, not a reversal. Also the tolerance of the coverage test.
        max_gap_ns: A time step longer than this, in ns, ends a scan. None: ``max(1 s, 10 x the
            median ping interval of the first min(1000, n) pings)``.
        settings_min_pings: Shortest run of pings with new settings (``n_samples``,
            ``range_step_m``) that counts as a settings change; shorter runs are transient.
        max_lookahead_pings: Most pings held for one scan while waiting for its end to be
            settled; past that, they are emitted as an incomplete scan ending with reason
            ``"log"``. Memory is about this many pings plus one batch (and, when
            ``max_gap_ns`` is None, at least the first min(1000, n) pings at the start).

    Returns:
        An iterator of :class:`~sonarlab.types.Scan`, in time order, indexed from 0. Nothing is
        read from ``pings`` until the iterator is advanced.

    Raises:
        ConfigError: if an option is out of range (raised at the call, before any ping is read).
        LogFormatError: while iterating, if ping times go backwards, an ``angle_rad`` is not
            finite, or the raw angle unit changes within the stream.

    Example:
        >>> for scan in assemble_scans(log.pings(), math.radians(60)):  # doctest: +SKIP
        ...     print(scan.index, scan.direction, scan.complete, scan.n_pings)
    """
    assembler = _assembler(
        half_angle_rad, jitter_rad, max_gap_ns, settings_min_pings, max_lookahead_pings, gather=True
    )
    return assembler.run(pings)


def scan_spans(
    pings: Iterable[PingBatch] | Iterable[ProfileBatch],
    half_angle_rad: float | None = None,
    *,
    jitter_rad: float = math.radians(2.0),
    max_gap_ns: int | None = None,
    settings_min_pings: int = 3,
    max_lookahead_pings: int = 100_000,
) -> Iterator[ScanSpan]:
    """The scans of :func:`assemble_scans`, as positions in the ping stream instead of pings.

    Exactly the scans ``assemble_scans`` gives for the same arguments, in the same order, but no
    scan's pings are gathered: the batches are not held, so memory is the look-ahead's columns
    only. The pings of span ``s`` are those at stream positions ``s.first .. s.last`` (or
    ``s.keep``), counting every ping of ``pings`` from 0. The batches may also be sonarlab's
    internal :class:`~sonarlab.types.ProfileBatch` (only their per-ping columns are read).

    Args and raises: as for :func:`assemble_scans`.
    """
    assembler = _assembler(
        half_angle_rad, jitter_rad, max_gap_ns, settings_min_pings, max_lookahead_pings, gather=False
    )
    return assembler.spans(pings)


def _assembler(
    half_angle_rad: float | None,
    jitter_rad: float,
    max_gap_ns: int | None,
    settings_min_pings: int,
    max_lookahead_pings: int,
    *,
    gather: bool,
) -> _Assembler:
    """Check the options of :func:`assemble_scans` (raising ConfigError) and build the driver."""
    if half_angle_rad is not None:
        half_angle_rad = float(half_angle_rad)
        if not 0.0 < half_angle_rad <= math.pi:
            msg = f"half_angle_rad must lie in (0, pi], got {half_angle_rad!r}"
            raise ConfigError(msg, hint="give the sector's half-width in radians, e.g. math.radians(60)")
    jitter_rad = float(jitter_rad)
    if not 0.0 <= jitter_rad < math.pi:
        msg = f"jitter_rad must lie in [0, pi), got {jitter_rad!r}"
        raise ConfigError(msg, hint="give the head's angular jitter in radians, e.g. math.radians(2)")
    if max_gap_ns is not None:
        max_gap_ns = operator.index(max_gap_ns)
        if max_gap_ns <= 0:
            msg = f"max_gap_ns must be a positive number of nanoseconds, got {max_gap_ns}"
            raise ConfigError(msg, hint="pass None to derive it from the ping rate")
    settings_min_pings = operator.index(settings_min_pings)
    if settings_min_pings < 1:
        msg = f"settings_min_pings must be at least 1, got {settings_min_pings}"
        raise ConfigError(msg)
    max_lookahead_pings = operator.index(max_lookahead_pings)
    if max_lookahead_pings < 1:
        msg = f"max_lookahead_pings must be at least 1, got {max_lookahead_pings}"
        raise ConfigError(msg)
    return _Assembler(
        half_angle_rad=half_angle_rad,
        jitter_rad=jitter_rad,
        max_gap_ns=max_gap_ns,
        settings_min_pings=settings_min_pings,
        max_lookahead_pings=max_lookahead_pings,
        gather=gather,
    )


class _Grow(Generic[_T]):
    """A growable 1-D array (amortized appends, cheap removal from the front)."""

    __slots__ = ("_data", "_n")

    def __init__(self, dtype: type[_T]) -> None:
        self._data: npt.NDArray[_T] = np.empty(1024, dtype)
        self._n = 0

    @property
    def used(self) -> npt.NDArray[_T]:
        """The stored values (a view, invalidated by the next change)."""
        return self._data[: self._n]

    def extend(self, new: npt.NDArray[_T]) -> None:
        """Append ``new``."""
        need = self._n + new.shape[0]
        if need > self._data.shape[0]:
            grown: npt.NDArray[_T] = np.empty(max(need, 2 * self._data.shape[0]), self._data.dtype)
            grown[: self._n] = self._data[: self._n]
            self._data = grown
        self._data[self._n : need] = new
        self._n = need

    def drop_front(self, m: int) -> None:
        """Remove the first ``m`` values."""
        rest = self._n - m
        self._data[:rest] = self._data[m : self._n]
        self._n = rest


class _Columns:
    """The per-ping columns the detectors need, for a window of global ping indices.

    Row 0 holds the ping of global index ``base``. ``u`` is the unwrapped angle and ``k`` its
    integer turn count (``u = a + 2 pi k``).
    """

    __slots__ = ("a", "base", "k", "ns", "rs", "t", "u")

    def __init__(self) -> None:
        self.base = 0
        self.t = _Grow(np.int64)
        self.a = _Grow(np.float64)
        self.u = _Grow(np.float64)
        self.k = _Grow(np.int64)
        self.ns = _Grow(np.int32)
        self.rs = _Grow(np.float32)

    def __len__(self) -> int:
        return int(self.t.used.shape[0])

    def trim(self, keep_from: int) -> None:
        """Forget pings before global index ``keep_from`` (lazily: at least half must go)."""
        m = keep_from - self.base
        if m < 256 or 2 * m < len(self):
            return
        for column in (self.t, self.a, self.u, self.k, self.ns, self.rs):
            column.drop_front(m)
        self.base = keep_from


def _same_settings(n1: int, r1: float, n2: int, r2: float) -> bool:
    return n1 == n2 and (r1 == r2 or (math.isnan(r1) and math.isnan(r2)))


class _Settings:
    """Rule 5: runs of equal (n_samples, range_step_m), transient when short."""

    __slots__ = ("_add", "_cols", "_counted", "_last", "_min", "_run", "_run_len", "_run_start")

    def __init__(self, cols: _Columns, min_pings: int, add: Callable[[int, BoundaryReason], None]) -> None:
        self._cols = cols
        self._min = min_pings
        self._add = add
        self._last: tuple[int, float] | None = None  # settings of the last non-transient run
        self._run: tuple[int, float] = (0, math.nan)  # settings of the current run
        self._run_start = 0
        self._run_len = 0
        self._counted = False

    def advance(self, lo: int, hi: int) -> None:
        """Take in the pings ``lo .. hi - 1`` (global indices; ``lo`` follows the last call)."""
        b = self._cols.base
        first = max(lo - 1, 0)
        ns = self._cols.ns.used[first - b : hi - b]
        rs = self._cols.rs.used[first - b : hi - b]
        nan = np.isnan(rs)
        change = (ns[1:] != ns[:-1]) | ~((rs[1:] == rs[:-1]) | (nan[1:] & nan[:-1]))
        if lo == 0:
            change = np.concatenate([[True], change])
            first_new = 0
        else:
            first_new = 1
        starts = (np.flatnonzero(change) + lo).tolist()
        if not starts or starts[0] > lo:
            self._grow((starts[0] if starts else hi) - lo)
        stops = [*starts[1:], hi] if starts else []
        for start, stop in zip(starts, stops, strict=True):
            row = start - lo + first_new
            self._run = (int(ns[row]), float(rs[row]))
            self._run_start = start
            self._run_len = 0
            self._counted = False
            self._grow(stop - start)

    def _grow(self, m: int) -> None:
        self._run_len += m
        if self._counted or self._run_len < self._min:
            return
        self._counted = True
        if self._last is not None and not _same_settings(*self._last, *self._run):
            self._add(self._run_start, "settings")
        self._last = self._run

    def frontier(self, processed: int) -> int:
        """First ping index at which a settings boundary may still appear."""
        if self._counted or self._last is None or _same_settings(*self._last, *self._run):
            return processed
        return self._run_start


class _Segment:
    """Wrap bookkeeping (rule 3) of one direction segment, from its first ping on.

    Keeps the segment's angular span, the running max and min of the turn count ``k``, and the
    pings where they change: the wrap candidates. The candidates for the segment's direction are
    boundaries once the span reaches a full turn; until then they are pending.
    """

    __slots__ = ("direction", "down", "kmax", "kmin", "rotating", "umax", "umin", "up")

    def __init__(self, u0: float, k0: int, direction: int) -> None:
        self.direction = direction  # 0 while unknown (start of a piece)
        self.umax = self.umin = u0
        self.kmax = self.kmin = k0
        self.rotating = False
        self.up: list[int] = []  # pings where the running max of k grows
        self.down: list[int] = []  # pings where the running min of k falls

    def set_direction(self, direction: int) -> None:
        """Fix the direction of a segment that starts a piece."""
        self.direction = direction
        if direction > 0:
            self.down = []
        else:
            self.up = []

    def take(
        self,
        lo: int,
        us: FloatArray,
        ks: npt.NDArray[np.int64],
        add: Callable[[int, BoundaryReason], None],
        turn: int | None = None,
        span: tuple[float, float] | None = None,
    ) -> None:
        """Take in the pings ``lo, lo + 1, ...`` with unwrapped angles ``us`` and turns ``ks``.

        ``turn``: the caller knows that every ping has this turn count (spares two reductions).
        ``span``: ``(low, high)`` widen the segment's angle span as the pings' own extremes would
        (the caller knows it; spares two more).
        """
        if us.shape[0] == 0:
            return
        # Most calls see no new turn: skip the accumulations then.
        top, bottom = (turn, turn) if turn is not None else (int(_MAX(ks)), int(_MIN(ks)))
        if top > self.kmax:
            if self.direction >= 0:
                # One new turn: the running max grows once, where it is first reached.
                if top == self.kmax + 1:
                    self.up.append(lo + int((ks > self.kmax).argmax()))
                else:
                    grows = np.diff(np.maximum.accumulate(ks), prepend=self.kmax) > 0
                    self.up.extend((np.flatnonzero(grows & (ks > self.kmax)) + lo).tolist())
            self.kmax = top
        if bottom < self.kmin:
            if self.direction <= 0:
                if bottom == self.kmin - 1:
                    self.down.append(lo + int((ks < self.kmin).argmax()))
                else:
                    falls = np.diff(np.minimum.accumulate(ks), prepend=self.kmin) < 0
                    self.down.extend((np.flatnonzero(falls & (ks < self.kmin)) + lo).tolist())
            self.kmin = bottom
        if not self.rotating:
            low, high = (float(_MIN(us)), float(_MAX(us))) if span is None else span
            self.umax = max(self.umax, high)
            self.umin = min(self.umin, low)
            self.rotating = self.umax - self.umin >= _TWO_PI
        if self.rotating:
            # Spanning a full turn needs a span > jitter (< pi), which fixes the direction.
            assert self.direction != 0
            for i in self.up if self.direction > 0 else self.down:
                add(i, "wrap")
            self.up = []
            self.down = []

    def first_pending(self) -> int | None:
        """The first wrap candidate not yet known to be a boundary, if any."""
        pending = [c[0] for c in (self.up, self.down) if c]
        return min(pending) if pending else None


class _Motion:
    """Rules 2 and 3: reversals (hysteresis on the unwrapped angle) and wraps, piece by piece.

    The reversal tracker follows the sweep direction ``_dir`` (0 until established in the piece)
    and the running extreme ``_ext``, held last by ping ``_ext_at``. The pings after that extreme
    (the *tail*) lie within the jitter of it. They belong to the open segment ``_cur`` if the
    extreme moves on, or to the next segment if a reversal is confirmed; either way they change
    nothing in ``_cur`` (its span already covers them, its turn count already reaches theirs),
    so they go only into ``_next``, the segment that would start at the extreme. Hence no
    detector ever needs a ping older than the last one it has processed.

    Angle spans (for the full-turn test) follow without a reduction once the direction is known.
    Moving one way from the extreme ``X`` that established it, every ping before the reversal
    lies within the jitter ``J`` of the running extreme, so beyond ``X - J`` (in the direction's
    sense), while the segment's start lies more than ``J`` behind ``X``: a run of pings up to a
    new extreme widens the span by that extreme alone. The next segment starts at the extreme;
    its tail lies within ``J`` of it and the confirming ping beyond ``J``, so its span is from the
    extreme to that ping.
    """

    __slots__ = (
        "_add",
        "_cols",
        "_cur",
        "_dir",
        "_done",
        "_ext",
        "_ext_at",
        "_hi",
        "_jitter",
        "_lo",
        "_next",
        "_segments",
    )

    def __init__(self, cols: _Columns, jitter_rad: float, add: Callable[[int, BoundaryReason], None]) -> None:
        self._cols = cols
        self._jitter = jitter_rad
        self._add = add
        self._dir = 0
        self._hi = self._lo = self._ext = 0.0
        self._ext_at = 0
        self._done = 0
        self._cur = _Segment(0.0, 0, 0)
        self._next = _Segment(0.0, 0, 0)
        # (first member ping, direction or 0 if unknown, ping from which the direction is known)
        self._segments: list[tuple[int, int, int]] = []

    def _segment_at(self, i: int, direction: int) -> _Segment:
        b = self._cols.base
        return _Segment(float(self._cols.u.used[i - b]), int(self._cols.k.used[i - b]), direction)

    def start_piece(self, g: int) -> None:
        """Start a new piece at ping ``g`` (the log start or the ping after a gap).

        The previous piece, if any, simply ends: its tail changes nothing in its last segment.
        """
        u0 = float(self._cols.u.used[g - self._cols.base])
        self._dir = 0
        self._hi = self._lo = self._ext = u0
        self._ext_at = g
        self._done = g + 1
        self._cur = self._segment_at(g, 0)
        self._segments.append((g, 0, g))

    def advance(self, lo: int, hi: int) -> None:
        """Take in the pings ``lo .. hi - 1`` of the current piece."""
        b = self._cols.base
        u = self._cols.u.used
        k = self._cols.k.used
        add = self._add
        jitter = self._jitter
        # The pings where the turn count changes (few: crossings of +-pi): a run of pings between
        # two of them has one turn count, which spares the segments two reductions per run.
        changes = (np.flatnonzero(k[lo + 1 - b : hi - b] != k[lo - b : hi - 1 - b]) + lo + 1).tolist()

        def turn(first: int, stop: int) -> int | None:
            at = bisect.bisect_right(changes, first)
            if first >= stop or (at < len(changes) and changes[at] < stop):
                return None
            return int(k[first - b])

        neg: FloatArray | None = None  # -u over lo .. hi - 1, for sweeps towards port
        i = lo
        width = _WINDOW_PINGS
        while i < hi:
            j = min(hi, i + width)
            seg = u[i - b : j - b]
            if self._dir == 0:
                top = np.maximum.accumulate(np.maximum(seg, self._hi))
                bottom = np.minimum.accumulate(np.minimum(seg, self._lo))
                spread = top - bottom > jitter
                h = int(spread.argmax())  # the first ping past the jitter, if spread[h]
                if not spread[h]:
                    self._hi = float(top[-1])
                    self._lo = float(bottom[-1])
                    self._cur.take(i, seg, k[i - b : j - b], add)
                    i = j
                    width *= 2
                    continue
                c = i + h
                # The span has just passed the jitter: this ping is the new max or the new min.
                direction = 1 if seg[h] >= top[h] else -1
                self._dir = direction
                self._ext = float(seg[h])
                self._ext_at = c
                self._cur.set_direction(direction)
                first, _, _ = self._segments[-1]
                self._segments[-1] = (first, direction, c)
                self._cur.take(i, seg[: h + 1], k[i - b : c + 1 - b], add)
            else:
                direction = self._dir
                if direction > 0:
                    v = seg
                else:  # so that the running extreme is always a running max
                    if neg is None:
                        neg = np.negative(u[lo - b : hi - b])
                    v = neg[i - lo : j - lo]
                ext = self._ext * direction
                top = np.maximum.accumulate(np.maximum(v, ext))
                back = top - v > jitter
                h = int(back.argmax())  # the first ping back from the extreme by more, if back[h]
                found = bool(back[h])
                stop = i + h if found else j
                # The extreme moved on (or was repeated) in this window when the largest value
                # before ``stop`` reaches it; its last ping then holds the extreme.
                e = stop - 1 - int(v[stop - 1 - i :: -1].argmax()) if stop > i else i - 1
                if stop > i and v[e - i] >= ext:
                    # The pings up to it are the open segment's; a prospective next segment
                    # starts there. Their angles reach the extreme and never come back beyond
                    # the segment's start (see the class docstring): the extreme is their span.
                    x = float(seg[e - i])
                    self._cur.take(i, seg[: e + 1 - i], k[i - b : e + 1 - b], add, turn(i, e + 1), (x, x))
                    self._ext_at = e
                    self._next = self._segment_at(e, -direction)
                    tail = e + 1
                else:
                    tail = i
                if not found:
                    self._ext = float(top[-1]) * direction
                    # The tail lies within the jitter of the extreme, where the next segment
                    # starts: its span waits for the ping that confirms the reversal.
                    self._next.take(
                        tail, u[tail - b : j - b], k[tail - b : j - b], add, turn(tail, j), _NO_SPAN
                    )
                    i = j
                    width *= 2
                    continue
                c = stop
                r = self._ext_at
                x = float(seg[c - i])  # beyond every tail ping, on the far side from the extreme
                self._next.take(
                    tail, u[tail - b : c + 1 - b], k[tail - b : c + 1 - b], add, turn(tail, c + 1), (x, x)
                )
                add(r + 1, "reversal")
                self._dir = -direction
                self._cur = self._next
                self._segments.append((r + 1, -direction, r + 1))
                self._ext = float(seg[c - i])
                self._ext_at = c
            self._next = self._segment_at(c, -self._dir)
            i = c + 1
            width = _WINDOW_PINGS
        self._done = max(self._done, hi)

    def frontier(self) -> int:
        """First ping index at which a reversal or wrap boundary may still appear."""
        settled = self._done if self._dir == 0 else self._ext_at + 1
        pending = self._cur.first_pending()
        return settled if pending is None else min(settled, pending)

    def direction_at(self, i: int) -> Literal[1, -1]:
        """Direction of the segment of ping ``i``, when established by ping ``i``, else +1."""
        for first, direction, known in reversed(self._segments):
            if first <= i:
                return -1 if direction < 0 and known <= i else 1
        return 1

    def forget_before(self, s: int) -> None:
        """Drop the records of segments that end before ping ``s``."""
        drop = 0
        while drop + 1 < len(self._segments) and self._segments[drop + 1][0] <= s:
            drop += 1
        del self._segments[:drop]


class _Assembler:
    """The streaming driver: buffers batches, runs the detectors, emits scans."""

    def __init__(
        self,
        *,
        half_angle_rad: float | None,
        jitter_rad: float,
        max_gap_ns: int | None,
        settings_min_pings: int,
        max_lookahead_pings: int,
        gather: bool = True,
    ) -> None:
        self._half = half_angle_rad
        self._gather_pings = gather
        self._jitter = jitter_rad
        self._gap_ns = max_gap_ns
        self._lookahead = max_lookahead_pings
        self._cols = _Columns()
        self._batches: deque[tuple[int, PingBatch]] = deque()
        self._boundaries: dict[int, BoundaryReason] = {}
        self._motion = _Motion(self._cols, jitter_rad, self._add)
        self._settings = _Settings(self._cols, settings_min_pings, self._add)
        self._unit: AngleUnit | None = None
        self._last_t = 0
        self._last_a = 0.0
        self._last_k = 0
        self._n = 0  # pings received
        self._done = 0  # pings taken in by the detectors
        self._finished = False
        self._start = 0  # first ping of the current scan
        self._start_reason: BoundaryReason = "log"
        self._index = 0

    def run(self, pings: Iterable[PingBatch]) -> Iterator[Scan]:
        """Consume ``pings`` and yield the scans."""
        assert self._gather_pings
        for span in self.spans(pings):
            # The batches holding the span's pings are still buffered: _forget runs only after
            # the consumer of spans() has come back for the next one.
            yield Scan(
                index=span.index,
                t_start_ns=span.t_start_ns,
                t_end_ns=span.t_end_ns,
                pings=self._gather(span.first, span.last, span.keep),
                direction=span.direction,
                complete=span.complete,
                start_reason=span.start_reason,
                end_reason=span.end_reason,
            )

    def spans(self, pings: Iterable[PingBatch] | Iterable[ProfileBatch]) -> Iterator[ScanSpan]:
        """Consume ``pings`` and yield where the scans lie."""
        for batch in pings:
            self._push(batch)
            if self._n - self._done >= _STEP_PINGS:
                yield from self._drain(final=False)
        yield from self._drain(final=True)

    def _add(self, i: int, reason: BoundaryReason) -> None:
        old = self._boundaries.get(i)
        if old is None or _PRIORITY[reason] > _PRIORITY[old]:
            self._boundaries[i] = reason

    def _push(self, batch: PingBatch | ProfileBatch) -> None:
        n = len(batch)
        if n == 0:
            return
        if self._unit is None:
            self._unit = batch.raw_angle_unit
        elif batch.raw_angle_unit != self._unit:
            msg = (
                f"the raw angle unit changes from {self._unit!r} to {batch.raw_angle_unit!r} at "
                f"t_ns={int(batch.t_ns[0])} (ping {self._n} of the stream)"
            )
            raise LogFormatError(msg, hint="assemble the pings of one sonar head at a time")
        t = batch.t_ns
        back = np.flatnonzero(t[1:] < t[:-1])
        if self._n and t[0] < self._last_t:
            raise _backwards(self._last_t, int(t[0]), self._n)
        if back.size:
            i = int(back[0])
            raise _backwards(int(t[i]), int(t[i + 1]), self._n + i + 1)
        bad = np.flatnonzero(~np.isfinite(batch.angle_rad))
        if bad.size:
            i = int(bad[0])
            msg = (
                f"ping {self._n + i} of the stream (t_ns={int(t[i])}) has "
                f"angle_rad={float(batch.angle_rad[i])}"
            )
            raise LogFormatError(msg, hint="drop pings without a head angle before assembling scans")
        a = wrap(batch.angle_rad)
        steps = np.diff(a, prepend=self._last_a if self._n else a[0])
        turns = (steps < -math.pi).astype(np.int64) - (steps > math.pi).astype(np.int64)
        k = self._last_k + np.cumsum(turns)
        cols = self._cols
        cols.t.extend(t)
        cols.a.extend(a)
        cols.u.extend(a + _TWO_PI * k)
        cols.k.extend(k)
        cols.ns.extend(batch.n_samples)
        cols.rs.extend(batch.range_step_m)
        if self._gather_pings:
            assert isinstance(batch, PingBatch)
            self._batches.append((self._n, batch))
        self._n += n
        self._last_t = int(t[-1])
        self._last_a = float(a[-1])
        self._last_k = int(k[-1])

    def _drain(self, *, final: bool) -> Iterator[ScanSpan]:
        if self._gap_ns is None:
            if not final and self._n < _GAP_SAMPLE_PINGS:
                return
            self._gap_ns = _default_gap_ns(self._cols.t.used[:_GAP_SAMPLE_PINGS])
        while True:
            target = min(self._n, self._start + self._lookahead)
            if target > self._done:
                self._advance(target)
            if final and self._done == self._n and self._n and not self._finished:
                self._finished = True  # the last piece simply ends (see _Motion.start_piece)
            if self._finished:
                frontier = self._n
            else:
                frontier = min(self._done, self._motion.frontier(), self._settings.frontier(self._done))
            yield from self._emit_settled(frontier)
            if self._finished:
                if self._start < self._n:
                    yield from self._emit(self._n - 1, "log")
                break
            if self._done - self._start >= self._lookahead:
                if self._done == self._n and not final:
                    # The stream may end with these pings, and then they settle as the end of
                    # one batch does: decide when more pings come or the stream ends.
                    break
                # Rule 9: nothing settled within the look-ahead; cut here.
                yield from self._emit(self._done - 1, "log")
                self._start_reason = "log"
                self._forget()
                continue
            if target == self._n:
                break
        self._forget()

    def _advance(self, target: int) -> None:
        """Run the detectors over the pings ``_done .. target - 1``."""
        assert self._gap_ns is not None
        lo = self._done
        if lo == 0:
            self._motion.start_piece(0)
            first = 1
        else:
            first = lo
        b = self._cols.base
        t = self._cols.t.used[first - 1 - b : target - b]
        gaps = (np.flatnonzero(np.diff(t) > self._gap_ns) + first).tolist()
        jumps = self._jumps(first, target)
        for g in gaps:
            self._add(g, "gap")
        for j in jumps:
            self._add(j, "jump")
        self._settings.advance(lo, target)
        cur = first
        for g in sorted({*gaps, *jumps}):  # each starts a new piece
            self._motion.advance(cur, g)
            self._motion.start_piece(g)
            cur = g + 1
        self._motion.advance(cur, target)
        self._done = target

    def _jumps(self, first: int, target: int) -> list[int]:
        """Rule 4's jumps: the pings among ``first .. target - 1`` (``first >= 1``) a jump leads to."""
        lo = max(first - _JUMP_WINDOW - 1, 0)
        b = self._cols.base
        steps = np.abs(np.diff(self._cols.u.used[lo - b : target - b]))  # steps[j]: into ping lo + 1 + j
        at = first - lo - 1
        n = steps.shape[0]
        # padded[i] = steps[i - W]: the W steps before steps[j] are padded[j : j + W].
        padded = np.concatenate((np.full(_JUMP_WINDOW, -np.inf), steps))
        before = padded[at:n].copy()
        for k in range(1, _JUMP_WINDOW):
            np.maximum(before, padded[at + k : n + k], out=before)
        jump = (steps[at:] > 2.0 * self._jitter + _JUMP_STEPS * before) & (before > 0.0)
        return (np.flatnonzero(jump) + first).tolist()

    def _emit_settled(self, frontier: int) -> Iterator[ScanSpan]:
        start = self._start
        for b in sorted(i for i in self._boundaries if start < i < frontier):
            yield from self._emit(b - 1, self._boundaries[b])
            self._start_reason = self._boundaries[b]
        self._forget()

    def _forget(self) -> None:
        start = self._start
        for i in [i for i in self._boundaries if i <= start]:
            del self._boundaries[i]
        while self._batches and self._batches[0][0] + len(self._batches[0][1]) <= start:
            self._batches.popleft()
        self._motion.forget_before(start)
        self._cols.trim(max(0, min(start, self._done - 1 - _JUMP_WINDOW)))

    def _emit(self, last: int, end_reason: BoundaryReason) -> Iterator[ScanSpan]:
        """Yield the span of the scan of pings ``_start .. last`` (unless cropped to nothing); move on."""
        first = self._start
        self._start = last + 1
        cols = self._cols
        b = cols.base
        keep: npt.NDArray[np.int64] | None = None
        if self._half is None:
            lo, hi, count = first, last, last + 1 - first
            complete = self._start_reason in _SWEEP_REASONS and end_reason in _SWEEP_REASONS
        else:
            a = cols.a.used[first - b : last + 1 - b]
            keep = np.flatnonzero(np.abs(a) <= self._half + _ANGLE_SLACK_RAD).astype(np.int64, copy=False)
            if keep.size == 0:
                return
            lo, hi, count = first + int(keep[0]), first + int(keep[-1]), int(keep.size)
            kept = a[keep]
            complete = bool(
                kept.min() <= -self._half + self._jitter and kept.max() >= self._half - self._jitter
            )
            keep += first
        complete = complete and count >= _MIN_COMPLETE_PINGS
        direction: Literal[1, -1]
        if count == 1:
            direction = self._motion.direction_at(lo)
        else:
            u = cols.u.used
            direction = 1 if u[hi - b] - u[lo - b] >= 0 else -1
        yield ScanSpan(
            index=self._index,
            first=first,
            last=last,
            keep=keep,
            t_start_ns=int(cols.t.used[lo - b]),
            t_end_ns=int(cols.t.used[hi - b]),
            direction=direction,
            complete=complete,
            start_reason=self._start_reason,
            end_reason=end_reason,
        )
        self._index += 1

    def _gather(self, first: int, last: int, keep: npt.NDArray[np.int64] | None) -> PingBatch:
        """The pings ``first .. last`` (only those at the global indices ``keep`` if given)."""
        parts: list[PingBatch] = []
        for start, batch in self._batches:
            stop = start + len(batch)
            if stop <= first:
                continue
            if start > last:
                break
            if keep is None:
                lo, hi = max(first, start) - start, min(last + 1, stop) - start
                if (lo, hi) == (0, len(batch)):
                    parts.append(batch)
                else:
                    # take() documents slices (rows of a slice stay a view until concat copies);
                    # its annotation says only ArrayLike.
                    parts.append(batch.take(cast("npt.ArrayLike", slice(lo, hi))))
            else:
                left, right = np.searchsorted(keep, [start, stop])
                if right > left:
                    parts.append(batch.take(keep[left:right] - start))
        return _trim_padding(PingBatch.concat(parts))


def _trim_padding(pings: PingBatch) -> PingBatch:
    """Drop intensity columns past every ping's ``n_samples`` that hold only NaN."""
    used = int(pings.n_samples.max())
    if used >= pings.max_samples:
        return pings
    filled = np.flatnonzero(~np.isnan(pings.intensities[:, used:]).all(axis=0))
    width = used + (int(filled[-1]) + 1 if filled.size else 0)
    if width == pings.max_samples:
        return pings
    return replace(pings, intensities=pings.intensities[:, :width])


def _default_gap_ns(t_ns: npt.NDArray[np.int64]) -> int:
    """Rule 4's default gap: ``max(1 s, 10 x median interval)`` of the given first pings."""
    if t_ns.shape[0] < 2:
        return _GAP_FLOOR_NS
    return max(_GAP_FLOOR_NS, int(_GAP_FACTOR * float(np.median(np.diff(t_ns)))))


def _backwards(before_ns: int, after_ns: int, index: int) -> LogFormatError:
    msg = f"ping times go backwards at t_ns={after_ns} (ping {index} of the stream), after t_ns={before_ns}"
    return LogFormatError(msg, hint="sonarlab needs pings in time order: sort the log first")

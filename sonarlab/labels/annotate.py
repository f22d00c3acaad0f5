"""The interactive annotator: mark the pipe centre in each scan, written to the store at once.

:class:`Annotator` holds the logic (which scan is shown, in which order, what a click or a key
does, undo, the counter) and knows nothing of windows, so tests drive it directly.
:class:`sonarlab.labels.window.AnnotatorWindow` is the matplotlib window around it (a desktop
window, or a notebook cell with the ``ipympl`` widget backend); :func:`annotate` opens one.

Keys: a click on either view marks the pipe centre, snapped to the echo under it
(:func:`sonarlab.labels.echo.snap`; hold Shift to place it exactly where clicked); ``a`` marks
the scan absent (no pipe in view), ``u`` unusable; ``z`` undoes this session's last mark;
``n``/``p`` go to the next/previous scan, ``s`` skips to the next; ``f`` switches between the
echo band and the full fan, ``c`` between the scan's own colour scale and the session's; ``q``
quits. A mark moves on to the next scan. Every mark is its own committed transaction, so closing
the window or killing the process loses nothing done before; undo adds a revision that restores
the label as it was (history is never rewritten).

With a bottom model, the criterion's eps and the side it implies are shown for a scan only once
it is labelled, so a label never leans on the criterion it will be used to score.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from sonarlab.labels.echo import snap
from sonarlab.labels.scanindex import ScanIndex, ScanSummary
from sonarlab.labels.store import SECTOR_SLACK_RAD, LabelStore, _missing, default_annotator

if TYPE_CHECKING:
    import pandas as pd

    from sonarlab.criterion import BottomModel, ScanResult
    from sonarlab.types import Scan

__all__ = ["EXACT_KEY", "KEYS", "Annotator", "Progress", "describe_criterion", "describe_label"]

KEYS: Final = {
    "n": "next scan",
    "p": "previous scan",
    "a": "absent (no pipe in view)",
    "u": "unusable",
    "z": "undo the last mark",
    "s": "skip to the next scan",
    "f": "echo band / full fan",
    "c": "colour scale: scan / session",
    "q": "quit",
}
"""What each key does; a left click marks the pipe centre (snapped; with Shift held, exactly)."""

EXACT_KEY: Final = "shift"
"""Held while clicking, the mark goes exactly where clicked instead of snapping."""

_CONTENT: Final = ("kind", "pipe_angle_rad", "side", "confidence", "note", "reason")


@dataclass(frozen=True, slots=True)
class _Mark:
    """One mark of this session, for undo: the scan's step in the order, the revision, the label before."""

    position: int
    revision: int
    before: dict[str, Any] | None


@dataclass(frozen=True, slots=True)
class Progress:
    """The annotator's counter.

    Attributes:
        done: Scans of the order with a current label in the label set.
        left: Scans of the order without one.
        marks: Marks made this session (undone ones excluded).
        per_minute: Marks per minute since the session started.
    """

    done: int
    left: int
    marks: int
    per_minute: float

    def describe(self) -> str:
        """``37 done, 113 left · 12 marks, 6.2 per minute``."""
        return f"{self.done} done, {self.left} left · {self.marks} marks, {self.per_minute:.1f} per minute"


def describe_label(label: dict[str, Any] | None) -> str:
    """A label as a person reads it: ``pipe at +5.3 deg (right)``, ``absent``, ``unlabelled``."""
    if label is None:
        return "unlabelled"
    kind = label["kind"]
    if kind == "pipe_angle":
        text = f"pipe at {math.degrees(label['pipe_angle_rad']):+.1f} deg ({label['side']})"
    elif kind == "side_only":
        text = f"pipe to the {label['side']}"
    else:
        text = str(kind)
    if label.get("reason"):
        text += f": {label['reason']}"
    return f"{text}, by {label['annotator']}"


def describe_criterion(result: ScanResult, label: dict[str, Any] | None) -> str:
    """Eps and its side, and whether the label agrees: ``eps +0.213 -> right (agrees)``."""
    if not math.isfinite(result.eps):
        return f"eps undefined ({result.reason})"
    side = "right" if result.eps > 0 else "left" if result.eps < 0 else "center"
    text = f"eps {result.eps:+.3f} -> {side}"
    marked = None if label is None else label.get("side")
    if marked in ("left", "right") and side != "center":
        text += " (agrees)" if marked == side else " (disagrees)"
    return text


class Annotator:
    """The annotator's state and actions, without a window.

    Args:
        store: Where marks are written.
        scans: The log's scans in time order (at least one): a :class:`ScanIndex` (built with
            :meth:`ScanIndex.build` so that pings are read on demand) or scans in memory.
        log_sha256: The log's SHA-256.
        label_set: The label set marks go to.
        annotator: Who is marking (default ``$USER``).
        advance: Move to the next scan after a mark.
        order: Positions of the scans (in ``scans``) in the order to show them; default all, in
            time order (see :func:`sonarlab.labels.order.scan_order`).
        snapping: Snap clicks to the echo under them (:func:`sonarlab.labels.echo.snap`).
        model: A bottom model: eps is shown for labelled scans (never before the mark).
        clock: Seconds, for the marks-per-minute counter (tests pass a fake one).

    Raises:
        ValueError: if there are no scans, or the order is empty or names no scan.
    """

    def __init__(
        self,
        store: LabelStore,
        scans: Sequence[Scan] | ScanIndex,
        log_sha256: str,
        *,
        label_set: str = "default",
        annotator: str | None = None,
        advance: bool = True,
        order: Sequence[int] | None = None,
        snapping: bool = True,
        model: BottomModel | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not len(scans):
            raise ValueError("the log has no scans to annotate")
        self.store = store
        self.scans = scans if isinstance(scans, ScanIndex) else ScanIndex.of(scans)
        self.order = list(range(len(self.scans))) if order is None else [int(k) for k in order]
        if not self.order or not all(0 <= k < len(self.scans) for k in self.order):
            raise ValueError(f"the order must name scans 0 .. {len(self.scans) - 1}, got {len(self.order)}")
        self.log_sha256 = log_sha256
        self.label_set = label_set
        self.annotator = annotator or default_annotator()
        self.advance = advance
        self.snapping = snapping
        self.model = model
        self.position = 0
        self.status = ""
        self.done = False
        self._marks: list[_Mark] = []
        self._clock = clock
        self._started = clock()
        self._labels: dict[int, dict[str, Any]] | None = None
        self._results: dict[int, ScanResult] = {}

    # -- what is shown -----------------------------------------------------------------------------

    @property
    def scan_position(self) -> int:
        """Position (in time order) of the scan shown."""
        return self.order[self.position]

    @property
    def scan(self) -> Scan:
        """The scan shown."""
        return self.scans[self.scan_position]

    @property
    def summary(self) -> ScanSummary:
        """The summary of the scan shown (its echo band, colour scale, sector)."""
        return self.scans.summaries[self.scan_position]

    def refresh(self) -> None:
        """Read the labels from the store again at the next look (another annotator may write)."""
        self._labels = None

    def labels_by_scan(self) -> dict[int, dict[str, Any]]:
        """The current label of each labelled scan, by position in time order."""
        if self._labels is None:
            frame = self.store.labels(self.log_sha256, self.label_set)
            self._labels = _match(frame, self.scans)
        return self._labels

    def label(self, position: int | None = None) -> dict[str, Any] | None:
        """The current label of a scan, by its step in the order (default: the one shown)."""
        step = self.position if position is None else position
        return self.labels_by_scan().get(self.order[step])

    def guide(self) -> float | None:
        """The pipe angle marked in the scan just before the shown one in time, to draw faintly."""
        k = self.scan_position - 1
        before = self.labels_by_scan().get(k) if k >= 0 else None
        if before is None or before["kind"] != "pipe_angle":
            return None
        return float(before["pipe_angle_rad"])

    def criterion(self) -> ScanResult | None:
        """Eps of the shown scan under the bottom model, once it is labelled (else None)."""
        if self.model is None or self.label() is None:
            return None
        k = self.scan_position
        if k not in self._results:
            self._results[k] = self.model.evaluate_scan(self.scan)
        return self._results[k]

    def progress(self) -> Progress:
        """Scans done and left in the order, and this session's marks per minute."""
        labelled = self.labels_by_scan()
        done = sum(1 for k in self.order if k in labelled)
        minutes = max(self._clock() - self._started, 1e-9) / 60.0
        n = len(self._marks)
        return Progress(done, len(self.order) - done, n, n / minutes)

    def resume(self) -> int:
        """Show the first scan of the order without a label (the last scan when all have one).

        Returns:
            The step in the order now shown.
        """
        labelled = self.labels_by_scan()
        todo = [i for i, k in enumerate(self.order) if k not in labelled]
        self.position = todo[0] if todo else len(self.order) - 1
        self.status = "" if todo else "every scan of the order is labelled"
        return self.position

    # -- actions -----------------------------------------------------------------------------------

    def click(self, x: float | None, y: float | None, *, exact: bool = False) -> int | None:
        """A click at fan coordinates ``(x, y)`` (metres across, metres down): mark the pipe there.

        The point's angle seen from the sonar, ``atan2(x, y)``, and range ``hypot(x, y)`` go to
        :meth:`mark_at`.

        Returns:
            The revision written, or None when the click is off the fan or outside the sector.
        """
        if x is None or y is None or not (math.isfinite(x) and math.isfinite(y)) or (x == 0 and y == 0):
            return None
        return self.mark_at(math.atan2(x, y), math.hypot(x, y), exact=exact)

    def mark_at(self, angle_rad: float, range_m: float, *, exact: bool = False) -> int | None:
        """Mark the pipe centre near ``(angle_rad, range_m)``, snapped unless ``exact``.

        Returns:
            The revision written, or None when the point is outside the scanned sector.
        """
        where = ""
        if self.snapping and not exact:
            snapped = snap(self.scan, angle_rad, range_m)
            if snapped is not None:
                where = f" (snapped from {math.degrees(angle_rad):+.1f} deg)"
                angle_rad = snapped.angle_rad
            else:
                where = " (nothing to snap to: placed where clicked)"
        revision = self.mark_angle(angle_rad)
        if revision is not None and where:
            self.status += where
        return revision

    def mark_angle(self, angle_rad: float) -> int | None:
        """Mark the pipe centre of the shown scan exactly at ``angle_rad`` (scan convention)."""
        s = self.summary
        lo, hi = s.angle_min_rad - SECTOR_SLACK_RAD, s.angle_max_rad + SECTOR_SLACK_RAD
        if not lo <= angle_rad <= hi:
            self.status = (
                f"{math.degrees(angle_rad):+.1f} deg is outside the scanned sector "
                f"[{math.degrees(lo):+.1f}, {math.degrees(hi):+.1f}] deg: not marked"
            )
            return None
        return self._mark(kind="pipe_angle", pipe_angle_rad=angle_rad)

    def key(self, key: str | None) -> bool:
        """Handle a key press; returns whether the key means something here.

        The view keys ``f`` and ``c`` belong to the window and are not handled here.
        """
        actions: dict[str, Callable[[], object]] = {
            "n": self.next,
            "right": self.next,
            "p": self.previous,
            "left": self.previous,
            "a": lambda: self._mark(kind="absent"),
            "u": lambda: self._mark(kind="unusable"),
            "z": self.undo,
            "s": self.skip,
            "q": self.quit,
        }
        action = actions.get(key or "")
        if action is None:
            return False
        action()
        return True

    def next(self) -> None:
        """Show the next scan of the order."""
        self.refresh()  # another annotator may have written meanwhile
        if self.position + 1 < len(self.order):
            self.position += 1
            self.status = ""
        else:
            self.status = "this is the last scan"

    def previous(self) -> None:
        """Show the previous scan of the order."""
        self.refresh()
        if self.position > 0:
            self.position -= 1
            self.status = ""
        else:
            self.status = "this is the first scan"

    def skip(self) -> None:
        """Leave the shown scan as it is and show the next."""
        skipped = self.scans.summaries[self.scan_position].index
        self.next()
        if not self.status:
            self.status = f"skipped scan {skipped}"

    def quit(self) -> None:
        """Stop annotating (everything is already saved)."""
        self.done = True

    def undo(self) -> int | None:
        """Undo this session's last mark with a revision restoring the label before it.

        Returns:
            The revision written, or None when there is nothing to undo.
        """
        if not self._marks:
            self.status = "nothing to undo"
            return None
        mark = self._marks.pop()
        self.position = mark.position
        s = self.summary
        if mark.before is None:
            revision = self.store.retract(
                self.log_sha256,
                s.middle_ns,
                label_set=self.label_set,
                annotator=self.annotator,
                note="undo",
            )
            self.refresh()
        else:
            revision = self._write(s, **{k: _plain(mark.before.get(k)) for k in _CONTENT})
        self.status = f"undone: scan {s.index} is {describe_label(self.label())}"
        return revision

    def _mark(self, **label: Any) -> int:
        s = self.summary
        before = self.label()
        revision = self._write(s, **label)
        self._marks.append(_Mark(self.position, revision, before))
        now = self.label()
        self.status = f"scan {s.index}: {describe_label(now)}"
        result = self.criterion()
        if result is not None:
            self.status += f" · criterion: {describe_criterion(result, now)}"
        if self.advance and self.position + 1 < len(self.order):
            self.position += 1
        return revision

    def _write(self, s: ScanSummary, **label: Any) -> int:
        """Add a revision to a scan's chain, at its middle and with its bounds as shown."""
        revision = self.store.add(
            self.log_sha256,
            s.middle_ns,
            label_set=self.label_set,
            annotator=self.annotator,
            scan_index=s.index,
            t_start_ns=s.t_start_ns,
            t_end_ns=s.t_end_ns,
            **label,
        )
        self.refresh()
        return revision


def _match(frame: pd.DataFrame, index: ScanIndex) -> dict[int, dict[str, Any]]:
    """Each scan's current label, by position: the last row of ``frame`` in the scan.

    A row is in a scan when its time lies in the scan, or its stored bounds hold the scan's
    middle; times are compared as int64 (ns since 1970 are 256 ns apart as float64).
    """
    if frame.empty:
        return {}
    bounded = (frame["t_start_ns"].notna() & frame["t_end_ns"].notna()).to_numpy()
    start = frame["t_start_ns"].to_numpy(dtype=np.int64, na_value=0)
    end = frame["t_end_ns"].to_numpy(dtype=np.int64, na_value=0)
    t = frame["t_ns"].to_numpy(dtype=np.int64)
    middles = index.t_start_ns + (index.t_end_ns - index.t_start_ns) // 2
    inside = np.searchsorted(index.t_start_ns, t, side="right") - 1
    ok = (inside >= 0) & (t <= index.t_end_ns[np.maximum(inside, 0)])
    first = np.searchsorted(middles, start, side="left")
    stop = np.searchsorted(middles, end, side="right")
    records = frame.to_dict(orient="records")
    out: dict[int, dict[str, Any]] = {}
    for i, record in enumerate(records):  # one pass over the labels, later rows win
        row = {str(k): v for k, v in record.items()}
        hit = {int(inside[i])} if ok[i] else set()
        if bounded[i]:
            hit.update(range(int(first[i]), int(stop[i])))
        for k in sorted(hit):
            out[k] = row
    return out


def _plain(value: object) -> object:
    """A label cell as a plain Python value (NaN and pandas' NA become None)."""
    if _missing(value) or (isinstance(value, float) and math.isnan(value)):
        return None
    return value

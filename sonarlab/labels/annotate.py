"""The interactive annotator: mark the pipe centre in each scan, written to the store at once.

:class:`Annotator` holds the logic (which scan is shown, what a click or a key does, undo) and
knows nothing of windows, so tests drive it directly. :class:`AnnotatorWindow` is the matplotlib
window around it: the current scan as a fan (:func:`sonarlab.plot.fan.draw_fan`) with its
label, its neighbours for context, and a line of help.

Keys: a click on the fan marks the pipe centre (the angle of the clicked point as seen from the
sonar); ``a`` marks the scan absent (no pipe in view), ``u`` unusable; ``z`` undoes this
session's last mark; ``n``/``p`` go to the next/previous scan, ``s`` skips to the next; ``q``
quits. A mark moves on to the next scan. Every mark is its own committed transaction, so closing
the window or killing the process loses nothing done before; undo adds a revision that restores
the label as it was (history is never rewritten).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from sonarlab.errors import SonarlabError
from sonarlab.labels.store import SECTOR_SLACK_RAD, LabelStore, _missing, default_annotator

if TYPE_CHECKING:
    from matplotlib.backend_bases import Event
    from matplotlib.figure import Figure

    from sonarlab.types import Scan

__all__ = ["KEYS", "Annotator", "AnnotatorWindow", "describe_label"]

KEYS: Final = {
    "n": "next scan",
    "p": "previous scan",
    "a": "absent (no pipe in view)",
    "u": "unusable",
    "z": "undo the last mark",
    "s": "skip to the next scan",
    "q": "quit",
}
"""What each key does; a left click on the fan marks the pipe centre."""

_CONTENT: Final = ("kind", "pipe_angle_rad", "side", "confidence", "note", "reason")


@dataclass(frozen=True, slots=True)
class _Mark:
    """One mark of this session, for undo: the scan, the revision written, the label before it."""

    position: int
    revision: int
    before: dict[str, Any] | None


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


class Annotator:
    """The annotator's state and actions, without a window.

    Args:
        store: Where marks are written.
        scans: The log's scans, in order (at least one).
        log_sha256: The log's SHA-256.
        label_set: The label set marks go to.
        annotator: Who is marking (default ``$USER``).
        advance: Move to the next scan after a mark.

    Raises:
        ValueError: if there are no scans.
    """

    def __init__(
        self,
        store: LabelStore,
        scans: Sequence[Scan],
        log_sha256: str,
        *,
        label_set: str = "default",
        annotator: str | None = None,
        advance: bool = True,
    ) -> None:
        if not scans:
            raise ValueError("the log has no scans to annotate")
        self.store = store
        self.scans = list(scans)
        self.log_sha256 = log_sha256
        self.label_set = label_set
        self.annotator = annotator or default_annotator()
        self.advance = advance
        self.position = 0
        self.status = ""
        self.done = False
        self._marks: list[_Mark] = []

    # -- what is shown -----------------------------------------------------------------------------

    @property
    def scan(self) -> Scan:
        """The scan shown."""
        return self.scans[self.position]

    def label(self, position: int | None = None) -> dict[str, Any] | None:
        """The current label of a scan (default: the one shown), as a dict of label columns."""
        scan = self.scans[self.position if position is None else position]
        frame = self.store.labels(self.log_sha256, self.label_set)
        if frame.empty:
            return None
        # As int64: times in ns since 1970 are 256 ns apart as float64.
        bounded = (frame["t_start_ns"].notna() & frame["t_end_ns"].notna()).to_numpy()
        start = frame["t_start_ns"].to_numpy(dtype=np.int64, na_value=0)
        end = frame["t_end_ns"].to_numpy(dtype=np.int64, na_value=0)
        t = frame["t_ns"].to_numpy(dtype=np.int64)
        middle = _middle(scan)
        inside = (t >= scan.t_start_ns) & (t <= scan.t_end_ns)
        holds = bounded & (start <= middle) & (end >= middle)
        rows = frame[inside | holds]
        if rows.empty:
            return None
        return {str(k): v for k, v in rows.iloc[-1].items()}

    # -- actions -----------------------------------------------------------------------------------

    def click(self, x: float | None, y: float | None) -> int | None:
        """A click at fan coordinates ``(x, y)`` (metres across, metres down): mark the pipe there.

        Returns:
            The revision written, or None when the click is off the fan or outside the sector.
        """
        if x is None or y is None or not (math.isfinite(x) and math.isfinite(y)) or (x == 0 and y == 0):
            return None
        return self.mark_angle(math.atan2(x, y))

    def mark_angle(self, angle_rad: float) -> int | None:
        """Mark the pipe centre of the shown scan at ``angle_rad`` (scan convention)."""
        angles = self.scan.pings.angle_rad
        lo, hi = float(angles.min()) - SECTOR_SLACK_RAD, float(angles.max()) + SECTOR_SLACK_RAD
        if not lo <= angle_rad <= hi:
            self.status = (
                f"{math.degrees(angle_rad):+.1f} deg is outside the scanned sector "
                f"[{math.degrees(lo):+.1f}, {math.degrees(hi):+.1f}] deg: not marked"
            )
            return None
        return self._mark(kind="pipe_angle", pipe_angle_rad=angle_rad)

    def key(self, key: str | None) -> bool:
        """Handle a key press; returns whether the key means something here."""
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
        """Show the next scan."""
        if self.position + 1 < len(self.scans):
            self.position += 1
            self.status = ""
        else:
            self.status = "this is the last scan"

    def previous(self) -> None:
        """Show the previous scan."""
        if self.position > 0:
            self.position -= 1
            self.status = ""
        else:
            self.status = "this is the first scan"

    def skip(self) -> None:
        """Leave the shown scan as it is and show the next."""
        self.next()
        if not self.status:
            self.status = f"skipped scan {self.scans[self.position - 1].index}"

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
        scan = self.scan
        if mark.before is None:
            revision = self.store.retract(
                self.log_sha256,
                _middle(scan),
                label_set=self.label_set,
                annotator=self.annotator,
                note="undo",
            )
        else:
            revision = self._write(scan, **{k: _plain(mark.before.get(k)) for k in _CONTENT})
        self.status = f"undone: scan {scan.index} is {describe_label(self.label())}"
        return revision

    def _mark(self, **label: Any) -> int:
        scan = self.scan
        before = self.label()
        revision = self._write(scan, **label)
        self._marks.append(_Mark(self.position, revision, before))
        self.status = f"scan {scan.index}: {describe_label(self.label())}"
        if self.advance and self.position + 1 < len(self.scans):
            self.position += 1
        return revision

    def _write(self, scan: Scan, **label: Any) -> int:
        """Add a revision to a scan's chain, at its middle and with its bounds as shown."""
        return self.store.add(
            self.log_sha256,
            _middle(scan),
            label_set=self.label_set,
            annotator=self.annotator,
            scan_index=scan.index,
            t_start_ns=scan.t_start_ns,
            t_end_ns=scan.t_end_ns,
            **label,
        )


def _middle(scan: Scan) -> int:
    return scan.t_start_ns + (scan.t_end_ns - scan.t_start_ns) // 2


def _plain(value: object) -> object:
    """A label cell as a plain Python value (NaN and pandas' NA become None)."""
    if _missing(value) or (isinstance(value, float) and math.isnan(value)):
        return None
    return value


class AnnotatorWindow:
    """The matplotlib window around an :class:`Annotator`.

    Args:
        annotator: The logic to drive.
        figure: A figure to draw in (tests pass one made with the Agg backend); default a new
            ``pyplot`` figure.
        context: Neighbouring scans shown on each side of the current one.
    """

    def __init__(self, annotator: Annotator, *, figure: Figure | None = None, context: int = 1) -> None:
        import matplotlib.pyplot as plt  # noqa: PLC0415 - only the annotator needs a window

        self.annotator = annotator
        self.context = context
        self.figure = figure if figure is not None else plt.figure(figsize=(11, 7))
        self.figure.canvas.mpl_connect("button_press_event", self._on_click)
        self.figure.canvas.mpl_connect("key_press_event", self._on_key)
        self.main_ax: Any = None
        self.redraw()

    def redraw(self) -> None:
        """Draw the current scan, its neighbours and the status line."""
        from sonarlab.plot.fan import draw_fan  # noqa: PLC0415

        ann = self.annotator
        fig = self.figure
        fig.clf()
        n_side = 2 * self.context
        grid = fig.add_gridspec(2, max(n_side, 1), height_ratios=(3, 1))
        self.main_ax = fig.add_subplot(grid[0, :])
        label = ann.label()
        angle = label["pipe_angle_rad"] if label is not None and label["kind"] == "pipe_angle" else None
        mesh = draw_fan(self.main_ax, ann.scan, pipe_angle_rad=angle)
        fig.colorbar(mesh, ax=self.main_ax, label="intensity (raw device units)")
        self.main_ax.set_title(
            f"scan {ann.scan.index} ({ann.position + 1} of {len(ann.scans)}): {describe_label(label)}",
            fontsize=10,
        )
        neighbours = [
            *range(ann.position - self.context, ann.position),
            *range(ann.position + 1, ann.position + 1 + self.context),
        ]
        for slot, position in enumerate(neighbours):
            if not 0 <= position < len(ann.scans):
                continue
            ax = fig.add_subplot(grid[1, slot])
            other = ann.label(position)
            other_angle = (
                other["pipe_angle_rad"] if other is not None and other["kind"] == "pipe_angle" else None
            )
            draw_fan(ax, ann.scans[position], pipe_angle_rad=other_angle)
            ax.set_title(f"scan {ann.scans[position].index}: {describe_label(other)}", fontsize=7)
            ax.set_xlabel("")
            ax.set_ylabel("")
            ax.tick_params(labelsize=6)
        keys = "  ".join(f"{k}: {v}" for k, v in KEYS.items())
        fig.text(0.01, 0.01, f"click: pipe centre  {keys}\n{ann.status}", fontsize=8, va="bottom")
        fig.canvas.draw_idle()

    def _on_click(self, event: Event) -> None:
        from matplotlib.backend_bases import MouseButton, MouseEvent  # noqa: PLC0415

        if not isinstance(event, MouseEvent) or event.inaxes is not self.main_ax:
            return
        if event.button is not MouseButton.LEFT:
            return
        toolbar = self.figure.canvas.toolbar
        if toolbar is not None and toolbar.mode:
            return  # zooming or panning, not marking
        self._guarded(lambda: self.annotator.click(event.xdata, event.ydata))
        self.redraw()

    def _guarded(self, action: Callable[[], object]) -> object:
        """Run an action; a store error goes on the status line instead of a traceback on stderr.

        matplotlib prints an exception raised in a callback to the terminal and carries on, so
        the annotator would believe a mark was saved when it was not (store busy, disk full).
        """
        try:
            return action()
        except SonarlabError as err:
            self.annotator.status = f"NOT SAVED: {err}"
            return None

    def _on_key(self, event: Event) -> None:
        from matplotlib.backend_bases import KeyEvent  # noqa: PLC0415

        if not isinstance(event, KeyEvent):
            return
        handled = self._guarded(lambda: self.annotator.key(event.key))
        if handled is None:  # the store refused: show why
            self.redraw()
        elif handled:
            if self.annotator.done:
                import matplotlib.pyplot as plt  # noqa: PLC0415

                plt.close(self.figure)
                return
            self.redraw()

    def show(self) -> None:
        """Open the window and run until it is closed or ``q`` is pressed.

        matplotlib's own shortcuts on the annotator's keys (``s`` save, ``q`` quit, ``p`` pan,
        ...) are switched off while the window is open.
        """
        import matplotlib as mpl  # noqa: PLC0415
        import matplotlib.pyplot as plt  # noqa: PLC0415

        ours = {*KEYS, "left", "right"}
        cleared = {
            name: [k for k in value if k not in ours]
            for name, value in mpl.rcParams.items()
            if name.startswith("keymap.")
        }
        with mpl.rc_context(cleared):
            plt.show()
        plt.close(self.figure)

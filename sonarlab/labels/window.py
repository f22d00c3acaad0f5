"""The annotator's window: the fan beside the rectified scan, the echo profile under the cursor.

:class:`AnnotatorWindow` draws an :class:`~sonarlab.labels.annotate.Annotator` in a matplotlib
figure of any backend: a desktop window (TkAgg, QtAgg), a notebook cell (``ipympl``), or Agg
for tests and still pictures.

The layout, for a 1400 x 1000 pixel window: a header line (the scan, its label, the counter);
the fan (:func:`sonarlab.plot.fan.draw_fan`, the geometry as the sonar saw it, equal scales)
on the left and the rectified scan (:func:`sonarlab.plot.fan.draw_rectified`, head angle across,
range down) on the right with the colour bar; below them a strip with the echo profile of the
ping under the cursor; at the bottom the status line and the keys. Both views open zoomed on
the echo band (:func:`sonarlab.labels.echo.echo_band`); ``f`` shows the full fan. The cursor's
angle and range are shown in both views, with a cross at the same point in the other one. The
colour scale is the scan's own percentiles, or (``c``) the session's: the median of every
scan's. This scan's mark is dashed white; the previous scan's (in time) is dotted grey.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from sonarlab.errors import SonarlabError
from sonarlab.labels.annotate import EXACT_KEY, KEYS, Annotator, describe_criterion, describe_label
from sonarlab.labels.echo import ping_ranges
from sonarlab.labels.order import Order, scan_order
from sonarlab.labels.scanindex import ScanIndex
from sonarlab.labels.store import LabelStore

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.backend_bases import Event
    from matplotlib.figure import Figure

    from sonarlab.criterion import BottomModel
    from sonarlab.io.base import Log
    from sonarlab.plot.fan import FanGeometry

__all__ = ["WINDOW_SIZE_IN", "AnnotatorWindow", "session_figure"]

WINDOW_SIZE_IN: Final = (14.0, 10.0)
"""The window's size in inches: 1400 x 1000 pixels at 100 dpi."""
INTENSITY_LABEL: Final = "intensity (raw device units)"
NON_INTERACTIVE: Final = frozenset({"agg", "cairo", "pdf", "pgf", "ps", "svg", "template"})
"""matplotlib backends that cannot open a window."""

# The layout, in figure fractions. The views' row runs down from _TOP; its height follows the
# fan's shape (so a wide, shallow echo band is not drawn in a tall, empty box), between _ROW.
_TOP: Final = 0.9
_ROW: Final = (0.4, 0.6)
_FAN_X: Final = (0.05, 0.55)
_RECT_X: Final = (0.64, 0.275)
_COLOURBAR_X: Final = (0.935, 0.012)
_STRIP_BOTTOM: Final = 0.115
_STRIP_GAP: Final = 0.085  # the views' x labels and the strip's title
_BAND_FILL: Final = 0.6
"""The echo band fills at least this fraction of the fan's height."""
_GUIDE_STYLE: Final[dict[str, Any]] = {"color": "0.85", "linestyle": ":", "linewidth": 1.5, "alpha": 0.8}
_CURSOR_STYLE: Final[dict[str, Any]] = {
    "marker": "+",
    "markersize": 14,
    "color": "white",
    "markeredgewidth": 1.5,
}


def _is_ipympl(backend: str) -> bool:
    return "ipympl" in backend or backend in ("widget", "nbagg")


def session_figure() -> Figure:
    """A figure for the annotator under the current matplotlib backend.

    With an interactive backend (a desktop window, or ``ipympl`` in a notebook) a ``pyplot``
    figure of :data:`WINDOW_SIZE_IN` (not shown yet); otherwise a still Agg figure.
    """
    import matplotlib as mpl  # noqa: PLC0415

    backend = str(mpl.get_backend()).lower()
    if backend in NON_INTERACTIVE or "inline" in backend:
        from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: PLC0415
        from matplotlib.figure import Figure  # noqa: PLC0415

        fig = Figure(figsize=WINDOW_SIZE_IN, dpi=100)
        FigureCanvasAgg(fig)
        return fig
    import matplotlib.pyplot as plt  # noqa: PLC0415

    with plt.ioff():  # shown by AnnotatorWindow.show, or displayed by the notebook
        fig = plt.figure(figsize=WINDOW_SIZE_IN, dpi=100)
    if _is_ipympl(backend):
        canvas: Any = fig.canvas
        canvas.header_visible = False  # the annotator has its own header line
        canvas.toolbar_position = "left"
    return fig


class AnnotatorWindow:
    """The matplotlib window around an :class:`~sonarlab.labels.annotate.Annotator`.

    Args:
        annotator: The logic to drive.
        figure: A figure to draw in (tests pass one with an Agg canvas, 14 x 10 inches at 100
            dpi for the 1400 x 1000 window); default :func:`session_figure`.
        session_scale: Start with the session's colour scale rather than each scan's.
        full: Start with the full fan rather than the echo band.
    """

    def __init__(
        self,
        annotator: Annotator,
        *,
        figure: Figure | None = None,
        session_scale: bool = False,
        full: bool = False,
    ) -> None:
        self.annotator = annotator
        self.figure = figure if figure is not None else session_figure()
        self.session_scale = session_scale
        self.full = full
        summaries = annotator.scans.summaries
        self.session_limits = (
            float(np.median([s.vmin for s in summaries])),
            float(np.median([s.vmax for s in summaries])),
        )
        fig = self.figure
        self.fan_ax: Axes = fig.add_axes((0.0, 0.0, 1.0, 1.0))
        self.colourbar_ax: Axes = fig.add_axes((0.0, 0.0, 1.0, 1.0))
        self.rect_ax: Axes = fig.add_axes((0.0, 0.0, 1.0, 1.0))
        self.profile_ax: Axes = fig.add_axes((0.0, 0.0, 1.0, 1.0))
        self.main_ax = self.fan_ax
        self._layout_full: bool | None = None
        self.header = fig.text(0.05, 0.985, "", fontsize=11, va="top", weight="bold")
        self.subheader = fig.text(0.05, 0.958, "", fontsize=9, va="top")
        self.status_text = fig.text(0.05, 0.05, "", fontsize=9, va="bottom")
        self.help_text = fig.text(0.05, 0.012, _help(), fontsize=8, va="bottom", color="0.3")
        self._cursor: tuple[float, float] | None = None
        self._geometry: FanGeometry | None = None
        self._cursor_artists: list[Any] = []
        self._colourbar: Any = None
        self._owned: tuple[ScanIndex | None, LabelStore | None] = (None, None)
        fig.canvas.mpl_connect("button_press_event", self._on_click)
        fig.canvas.mpl_connect("key_press_event", self._on_key)
        fig.canvas.mpl_connect("motion_notify_event", self._on_move)
        self.redraw()

    # -- drawing -----------------------------------------------------------------------------------

    @property
    def limits(self) -> tuple[float, float]:
        """The colour scale in force: the scan's own, or the session's."""
        if self.session_scale:
            return self.session_limits
        s = self.annotator.summary
        return s.vmin, s.vmax

    def redraw(self) -> None:
        """Draw the shown scan in both views, its profile strip, the header and the status line."""
        from sonarlab.plot.fan import draw_fan, draw_rectified, fan_geometry, fan_limits  # noqa: PLC0415

        ann = self.annotator
        scan, summary = ann.scan, ann.summary
        for ax in (self.fan_ax, self.rect_ax, self.profile_ax):
            ax.cla()
        self._cursor_artists = []
        geometry = fan_geometry(scan)
        self._geometry = geometry
        label = ann.label()
        angle = label["pipe_angle_rad"] if label is not None and label["kind"] == "pipe_angle" else None
        vmin, vmax = self.limits
        mesh = draw_fan(self.fan_ax, scan, vmin=vmin, vmax=vmax, pipe_angle_rad=angle, geometry=geometry)
        draw_rectified(self.rect_ax, scan, vmin=vmin, vmax=vmax, pipe_angle_rad=angle, geometry=geometry)
        guide = ann.guide()
        if guide is not None:
            reach = float(geometry.range_edges_m[-1])
            self.fan_ax.plot(
                [0.0, reach * math.sin(guide)],
                [0.0, reach * math.cos(guide)],
                label="previous scan's mark",
                **_GUIDE_STYLE,
            )
            self.rect_ax.axvline(math.degrees(guide), label="previous scan's mark", **_GUIDE_STYLE)
        band = summary.band
        self._layout()
        if self.full:
            x0, x1, top, bottom = fan_limits(geometry)
            near, far = float(geometry.range_edges_m[0]), float(geometry.range_edges_m[-1])
        else:
            x0, x1, top, bottom = fan_limits(geometry, band.top_m, band.bottom_m)
            near, far = band.near_m, band.far_m
        x0, x1, top, bottom = _fill_box(self.fan_ax, x0, x1, top, bottom)
        self.fan_ax.set_xlim(x0, x1)
        self.fan_ax.set_ylim(bottom, top)
        self.fan_ax.set_anchor("N")
        self.rect_ax.set_ylim(far, near)
        self.fan_ax.set_title("fan: as the sonar saw it", fontsize=9)
        self.rect_ax.set_title("rectified: head angle x range", fontsize=9)
        self.rect_ax.legend(loc="lower left", fontsize=7, framealpha=0.6)
        # One colour bar for the session, pointed at each scan's mesh: a new one per scan would
        # keep every old mesh alive through the callbacks it leaves on the figure.
        if self._colourbar is None:
            self._colourbar = self.figure.colorbar(mesh, cax=self.colourbar_ax)
            self._colourbar.set_label(INTENSITY_LABEL, fontsize=8)
        else:
            self._colourbar.update_normal(mesh)
        self.colourbar_ax.set_title("session\nscale" if self.session_scale else "scan\nscale", fontsize=7)
        self.profile_ax.set_xlim(near, far)
        finite = scan.pings.intensities[np.isfinite(scan.pings.intensities)]
        self.profile_ax.set_ylim(0.0, max(float(finite.max(initial=0.0)), vmax, 1.0) * 1.08)
        unit = "m" if geometry.in_metres else "samples"
        self.profile_ax.set_xlabel(f"range ({unit})")
        self.profile_ax.set_ylabel("intensity")
        (self._profile_line,) = self.profile_ax.plot([], [], color="tab:blue", linewidth=1.0)
        self._profile_cursor = self.profile_ax.axvline(math.nan, color="0.4", linewidth=0.8, linestyle="--")
        self._fan_cross = self.fan_ax.plot([], [], linestyle="none", **_CURSOR_STYLE)[0]
        self._rect_cross = self.rect_ax.plot([], [], linestyle="none", **_CURSOR_STYLE)[0]
        box = {"boxstyle": "round", "facecolor": "white", "alpha": 0.75, "linewidth": 0}
        self._fan_readout = self.fan_ax.text(
            0.01, 0.02, "", transform=self.fan_ax.transAxes, fontsize=8, va="bottom", bbox=box
        )
        self._rect_readout = self.rect_ax.text(
            0.99, 0.02, "", transform=self.rect_ax.transAxes, fontsize=8, va="bottom", ha="right", bbox=box
        )
        self._header()
        self._update_cursor()
        self.figure.canvas.draw_idle()

    def _layout(self) -> None:
        """Place the axes for the view mode (once per mode: the layout does not jump between scans).

        The row of views is as tall as the fan, at its width, needs for its shape at equal scales
        (the median over the session's echo bands, or the full fan), within :data:`_ROW` of the
        figure's height; the profile strip takes the rest.
        """
        if self._layout_full is self.full:
            return
        from sonarlab.plot.fan import fan_limits  # noqa: PLC0415

        self._layout_full = self.full
        width_in, height_in = self.figure.get_size_inches()
        if self.full:
            x0, x1, top, bottom = fan_limits(self._geometry) if self._geometry is not None else (0, 1, 0, 1)
            shape = (bottom - top) / max(x1 - x0, 1e-9)
        else:
            spans = self.annotator.scans.summaries
            shape = float(
                np.median(
                    [
                        (s.band.bottom_m - s.band.top_m)
                        / max(
                            2 * s.band.bottom_m * math.tan(max(abs(s.angle_min_rad), abs(s.angle_max_rad))),
                            1e-9,
                        )
                        for s in spans
                    ]
                )
            )
        row = shape * _FAN_X[1] * width_in / height_in
        row = min(max(row, _ROW[0]), _ROW[1])
        bottom_row = _TOP - row
        self.fan_ax.set_position((_FAN_X[0], bottom_row, _FAN_X[1], row))
        self.rect_ax.set_position((_RECT_X[0], bottom_row, _RECT_X[1], row))
        self.colourbar_ax.set_position((_COLOURBAR_X[0], bottom_row, _COLOURBAR_X[1], row))
        strip = bottom_row - _STRIP_GAP - _STRIP_BOTTOM
        self.profile_ax.set_position(
            (_FAN_X[0], _STRIP_BOTTOM, _COLOURBAR_X[0] + _COLOURBAR_X[1] - _FAN_X[0], strip)
        )

    def _header(self) -> None:
        ann = self.annotator
        s = ann.summary
        label = ann.label()
        self.header.set_text(
            f"scan {s.index} ({ann.position + 1} of {len(ann.order)} in this order): {describe_label(label)}"
        )
        parts = [ann.progress().describe(), f"label set {ann.label_set!r}"]
        result = ann.criterion()  # None until the scan is labelled
        if result is not None:
            parts.append(f"criterion: {describe_criterion(result, label)}")
        parts.append("full fan" if self.full else "echo band (f: full fan)")
        self.subheader.set_text(" · ".join(parts))
        self.status_text.set_text(ann.status)

    def _update_cursor(self) -> None:
        """Draw the cursor's point in both views, its readout and the profile of its ping."""
        scan = self.annotator.scan
        order = np.argsort(scan.pings.angle_rad, kind="stable")
        angles = scan.pings.angle_rad[order]
        if self._cursor is None:
            label = self.annotator.label()
            marked = label is not None and label["kind"] == "pipe_angle"
            angle = float(label["pipe_angle_rad"]) if marked and label is not None else 0.0
            r = math.nan
        else:
            angle, r = self._cursor
        i = int(np.argmin(np.abs(angles - angle)))
        ranges, in_metres = ping_ranges(scan)
        values = scan.pings.intensities[order[i]]
        self._profile_line.set_data(ranges, values)
        self._profile_cursor.set_xdata([r, r])
        unit = "m" if in_metres else "samples"
        what = "under the cursor" if self._cursor is not None else "at the mark" if angle else "on the axis"
        self.profile_ax.set_title(
            f"echo profile of the ping {what}: {math.degrees(float(angles[i])):+.1f}°", fontsize=9
        )
        if self._cursor is None or not math.isfinite(r):
            for artist in (self._fan_cross, self._rect_cross):
                artist.set_data([], [])
            self._fan_readout.set_text("")
            self._rect_readout.set_text("")
            return
        self._fan_cross.set_data([r * math.sin(angle)], [r * math.cos(angle)])
        self._rect_cross.set_data([math.degrees(angle)], [r])
        text = f"{math.degrees(angle):+.1f}°, {r:.2f} {unit}"
        self._fan_readout.set_text(text)
        self._rect_readout.set_text(text)

    # -- events ------------------------------------------------------------------------------------

    def _point(self, event: Any) -> tuple[float, float] | None:
        """The (angle, range) of a mouse event in either view, or None elsewhere."""
        x, y = event.xdata, event.ydata
        if x is None or y is None or not (math.isfinite(x) and math.isfinite(y)):
            return None
        if event.inaxes is self.fan_ax:
            if x == 0 and y == 0:
                return None
            return math.atan2(x, y), math.hypot(x, y)
        if event.inaxes is self.rect_ax:
            return math.radians(x), float(y)
        return None

    def _on_move(self, event: Event) -> None:
        point = self._point(event)
        if point is None and self._cursor is None:
            return
        self._cursor = point
        self._update_cursor()
        self.figure.canvas.draw_idle()

    def _on_click(self, event: Event) -> None:
        from matplotlib.backend_bases import MouseButton, MouseEvent  # noqa: PLC0415

        if not isinstance(event, MouseEvent) or event.button is not MouseButton.LEFT:
            return
        point = self._point(event)
        if point is None:
            return
        toolbar = self.figure.canvas.toolbar
        if toolbar is not None and toolbar.mode:
            return  # zooming or panning, not marking
        modifiers = getattr(event, "modifiers", None) or ()
        exact = event.key == EXACT_KEY or EXACT_KEY in modifiers
        self._guarded(lambda: self.annotator.mark_at(*point, exact=exact))
        self._cursor = None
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
        if event.key == "f":
            self.full = not self.full
            self.redraw()
            return
        if event.key == "c":
            self.session_scale = not self.session_scale
            self.redraw()
            return
        handled = self._guarded(lambda: self.annotator.key(event.key))
        if handled is None:  # the store refused: show why
            self.redraw()
        elif handled:
            if self.annotator.done:
                self.close()
                return
            self._cursor = None
            self.redraw()

    # -- running -----------------------------------------------------------------------------------

    def owns(self, index: ScanIndex | None, store: LabelStore | None) -> None:
        """Close these with the window (what :func:`~sonarlab.labels.annotate.annotate` opened)."""
        self._owned = (index, store)

    def close(self) -> None:
        """End the session: close the window, and the index and store the window owns."""
        import matplotlib.pyplot as plt  # noqa: PLC0415

        plt.close(self.figure)  # nothing for a figure pyplot does not manage
        index, store = self._owned
        if index is not None:
            index.close()
        if store is not None:
            store.close()
        self._owned = (None, None)

    def show(self) -> None:
        """Open the window and run until it is closed or ``q`` is pressed.

        matplotlib's own shortcuts on the annotator's keys (``s`` save, ``q`` quit, ``p`` pan,
        ``f`` full screen, ``c`` back, ...) are switched off while the window is open.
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
        self.close()

    def _ipython_display_(self) -> None:
        """In a notebook: the widget (``ipympl``), else a still picture of the window."""
        from IPython.display import display  # noqa: PLC0415

        canvas = self.figure.canvas
        display(canvas if hasattr(canvas, "_model_id") else self.figure)  # type: ignore[no-untyped-call]


def _fill_box(ax: Axes, x0: float, x1: float, top: float, bottom: float) -> tuple[float, float, float, float]:
    """Widen a view at equal scales to its axes' box, about its centre (the box is never shrunk).

    The depth range grows when the view is wider than the box's shape, else the across-track
    range: the fan keeps its true shape and fills its place in the window. The depth range grows
    to at most :data:`_BAND_FILL` of the band's own height, so the band always fills that much of
    the fan's height; past it, the box shrinks upward instead (equal scales, anchored at the top).
    """
    fig = ax.get_figure(root=True)
    assert fig is not None
    width_in, height_in = fig.get_size_inches()
    box = ax.get_position(original=True)  # the place given, not as the aspect left it
    shape = (box.height * height_in) / max(box.width * width_in, 1e-9)
    width, height = max(x1 - x0, 1e-9), max(bottom - top, 1e-9)
    if height / width < shape:
        grow = 0.5 * (min(width * shape, height / _BAND_FILL) - height)
        top, bottom = top - grow, bottom + grow
    else:
        grow = 0.5 * (height / shape - width)
        x0, x1 = x0 - grow, x1 + grow
    return x0, x1, top, bottom


def _help() -> str:
    keys = "   ".join(f"{k}: {v}" for k, v in KEYS.items())
    return f"click: pipe centre (snaps to the echo; hold {EXACT_KEY} to place exactly)\n{keys}"


def annotate(
    log: Log | str | Path,
    store: LabelStore | str | Path,
    *,
    label_set: str = "default",
    annotator: str | None = None,
    half_angle_rad: float | None = None,
    order: Order = "time",
    queue: str | Path | None = None,
    seed: int = 0,
    bottom: BottomModel | str | Path | None = None,
    session_scale: bool = False,
    figure: Figure | None = None,
) -> AnnotatorWindow:
    """Open the annotator on a log: in a notebook cell, or in a window that :meth:`show` runs.

    The log is read once into a :class:`ScanIndex` (pings spilled to a temporary file, read back
    a scan at a time), the session resumes at the first scan of the order without a label, and
    every mark is committed at once. In Jupyter with the ``ipympl`` widget backend
    (``%matplotlib widget``, or ``ipympl`` installed: ``pip install 'sonarlab[notebook]'``) the
    annotator runs in the cell: show the returned window as a cell's last expression. Anywhere
    else without a display it draws its first scan as a still figure, and returns at once.

    Args:
        log: The log (a :class:`~sonarlab.io.base.Log` or a path for :func:`sonarlab.open_log`).
        store: The label store (a :class:`LabelStore` or a path, opened for writing and created
            when missing; closed by :meth:`AnnotatorWindow.close` when opened here).
        label_set: The label set marks go to.
        annotator: Who is marking (default ``$USER``).
        half_angle_rad: As for :func:`sonarlab.assemble_scans`.
        order: ``time``, ``random`` (seeded by ``seed``) or ``queue`` (needs ``queue``).
        queue: A queue CSV (``log_sha256``, ``t_ns`` rows in rank order, from ``sonarlab label
            queue``); given without ``order``, the queue's order is used.
        seed: Seed of the random order.
        bottom: A bottom model (or its JSON file): eps is shown once a scan is labelled.
        session_scale: Start with the session's colour scale (the median of the scans' own)
            instead of each scan's; ``c`` switches.
        figure: A figure to draw in; default a new one for the current backend.

    Returns:
        The window: ``.annotator`` holds the logic, ``.figure`` the figure, ``.show()`` runs a
        desktop window until it is closed, ``.close()`` ends the session.

    Raises:
        ConfigError: a bad order or queue.
        ValueError: the log holds no scans.
    """
    from sonarlab.criterion import BottomModel  # noqa: PLC0415
    from sonarlab.io import open_log  # noqa: PLC0415

    opened = log if not isinstance(log, str | Path) else open_log(log)
    model = bottom if bottom is None or isinstance(bottom, BottomModel) else BottomModel.load(bottom)
    owned = not isinstance(store, LabelStore)
    the_store = LabelStore(store) if not isinstance(store, LabelStore) else store
    index: ScanIndex | None = None
    try:
        index = ScanIndex.build(opened, half_angle_rad)
        if not len(index):
            raise ValueError("the log holds no scans to annotate")
        sha = the_store.register_log(opened)
        if queue is not None and order == "time":
            order = "queue"
        chosen = scan_order(index, order, queue=queue, log_sha256=sha, seed=seed)
        ann = Annotator(
            the_store, index, sha, label_set=label_set, annotator=annotator, order=chosen.positions
        )
        ann.model = model
        ann.resume()
        if chosen.skipped:
            ann.status = f"{len(chosen.skipped)} queue rows skipped (first: {chosen.skipped[0]})"
        window = AnnotatorWindow(
            ann,
            figure=figure if figure is not None else session_figure(),
            session_scale=session_scale,
        )
    except BaseException:
        if index is not None:
            index.close()
        if owned:
            the_store.close()
        raise
    window.owns(index, the_store if owned else None)
    return window

"""Replaying the tracking criterion over a log: one row of eps per scan.

:func:`replay` streams a log through scan assembly, features, the quantizer and eq. 6 of Barat &
Rendas, ``eps_k = D(v+ || p1) - D(v- || p1)``; :func:`fit_bottom` learns the bottom model on a
chosen stretch of a log (a range of scans or of time) and records where it came from.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Iterator
from dataclasses import asdict, replace
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from sonarlab.criterion import BottomModel, CriterionOptions, ScanResult
from sonarlab.errors import ConfigError
from sonarlab.io.base import Log
from sonarlab.scans import assemble_scans
from sonarlab.types import PingBatch, Scan

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["RESULT_COLUMNS", "fit_bottom", "parse_scan_range", "replay"]

RESULT_COLUMNS: tuple[str, ...] = (
    "scan_index",
    "t_start_ns",
    "t_end_ns",
    "n_pings",
    "eps",
    "d_pos",
    "d_neg",
    "n_pos",
    "n_neg",
    "status",
    "complete",
    "eps_low",
    "eps_high",
)
"""Columns of :func:`replay`'s frame, in order."""


def parse_scan_range(text: str) -> tuple[int | None, int | None]:
    """``"0:30"`` (scans 0 to 29), ``"10:"``, ``":5"`` or ``"7"`` as a half-open index range.

    Raises:
        ConfigError: the text is not such a range.
    """
    first, sep, stop = text.partition(":")
    try:
        lo = int(first) if first.strip() else None
        hi = int(stop) if stop.strip() else None
    except ValueError:
        msg = f"scan range {text!r} is not START:STOP"
        raise ConfigError(msg, hint="write it like 0:30 (scans 0 to 29), 10: or :5") from None
    if not sep:
        hi = None if lo is None else lo + 1
    if lo is not None and hi is not None and hi <= lo:
        msg = f"scan range {text!r} is empty"
        raise ConfigError(msg, hint="STOP must be greater than START")
    return lo, hi


def _select(scans: Iterable[Scan], lo: int | None, hi: int | None) -> Iterator[Scan]:
    for scan in scans:
        if hi is not None and scan.index >= hi:
            return
        if lo is None or scan.index >= lo:
            yield scan


def fit_bottom(
    log: Log,
    *,
    scans: tuple[int | None, int | None] | None = None,
    start_ns: int | None = None,
    stop_ns: int | None = None,
    half_angle_rad: float | None = None,
    **fit_options: Any,
) -> BottomModel:
    """Fit the bottom model p1 on a stretch of a log that shows only seabed.

    Args:
        log: The log.
        scans: A half-open range of scan indices, e.g. ``(0, 30)``; None: every scan.
        start_ns: Only pings at or after this time.
        stop_ns: Only pings before this time.
        half_angle_rad: Sector half-width for scan assembly.
        **fit_options: Passed to :meth:`BottomModel.fit` (``features``, ``quantizer``,
            ``n_symbols``, ``seed``, ``alpha``, ``options``).

    Returns:
        The model, its provenance naming the log's SHA-256 and the scans used.

    Raises:
        ModelError: the stretch holds no pings.
    """
    lo, hi = scans if scans is not None else (None, None)
    chosen = _select(assemble_scans(log.pings(start_ns, stop_ns), half_angle_rad), lo, hi)
    model = BottomModel.fit(chosen, **fit_options)
    provenance = replace(model.provenance, source_sha256=log.sha256(), source_path=str(log.path))
    return replace(model, provenance=provenance)


class _SymbolStore:
    """Symbols computed per reader batch (cheaper than per scan), found again by ping index."""

    def __init__(self, model: BottomModel) -> None:
        self.model = model
        self.chunks: deque[tuple[int, npt.NDArray[np.int64]]] = deque()

    def tag(self, batches: Iterable[PingBatch]) -> Iterator[PingBatch]:
        k = 0
        for batch in batches:
            self.chunks.append((k, self.model.symbols(batch)))
            yield replace(batch, ping_index=np.arange(k, k + len(batch), dtype=np.int64))
            k += len(batch)

    def symbols_of(self, scan: Scan) -> npt.NDArray[np.int64]:
        index = scan.pings.ping_index
        assert index is not None  # every batch passed through tag()
        if not len(index):
            return np.zeros(0, np.int64)
        first = int(index.min())
        # Scans come in stream order: what lies before this scan is never asked for again.
        while len(self.chunks) > 1 and self.chunks[0][0] + len(self.chunks[0][1]) <= first:
            self.chunks.popleft()
        base = self.chunks[0][0]
        held = np.concatenate([c for _, c in self.chunks]) if len(self.chunks) > 1 else self.chunks[0][1]
        return held[index - base]


def replay(
    log: Log | Iterable[Scan],
    model: BottomModel,
    *,
    half_angle_rad: float | None = None,
    options: CriterionOptions | None = None,
    start_ns: int | None = None,
    stop_ns: int | None = None,
    progress: bool = False,
) -> pd.DataFrame:
    """Evaluate the criterion on every scan of a log (paper eq. 6), streaming.

    Args:
        log: A log, or scans already assembled.
        model: The bottom model (features, quantizer, p1).
        half_angle_rad: Sector half-width for scan assembly (see :func:`assemble_scans`).
        options: Evaluation options; None: the model's own.
        start_ns: Only pings at or after this time.
        stop_ns: Only pings before this time.
        progress: Show a progress bar (scans) on stderr.

    Returns:
        One row per scan with the columns of :data:`RESULT_COLUMNS`: ``eps`` > 0 means the pipe
        is to starboard; ``status`` says why eps is NaN where it is (see
        :data:`sonarlab.criterion.STATUSES`). ``attrs`` holds the log's SHA-256 and the model's
        provenance.
    """
    import pandas as pd  # noqa: PLC0415 - pandas is loaded only for tables

    store = _SymbolStore(model)
    if isinstance(log, Log):
        scans: Iterable[Scan] = assemble_scans(store.tag(log.pings(start_ns, stop_ns)), half_angle_rad)
        source = log.sha256()
        symbols_of = store.symbols_of
    else:
        scans, source, symbols_of = log, None, None
    rows: list[ScanResult] = []
    with tqdm(unit=" scans", desc="replay", disable=not progress, delay=1.0, leave=False) as bar:
        for result in model.evaluate_scans(scans, options, symbols_of=symbols_of):
            rows.append(result)
            bar.update()
    frame = pd.DataFrame([asdict(r) for r in rows], columns=list(RESULT_COLUMNS))
    frame = frame.astype(
        {
            "scan_index": "int64",
            "t_start_ns": "int64",
            "t_end_ns": "int64",
            "n_pings": "int64",
            "n_pos": "int64",
            "n_neg": "int64",
            "complete": "bool",
        }
    )
    frame.attrs["log_sha256"] = source
    frame.attrs["model"] = model.provenance.to_dict()
    return frame

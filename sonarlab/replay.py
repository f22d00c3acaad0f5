"""Replaying the tracking criterion over a log: one row of eps per scan.

:func:`replay` streams a log through scan assembly, features, the quantizer and eq. 6 of Barat &
Rendas, ``eps_k = D(v+ || p1) - D(v- || p1)``; :func:`fit_bottom` learns the bottom model on a
chosen stretch of a log (a range of scans or of time) and records where it came from.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from sonarlab.criterion import (
    DEFAULT_ALPHA,
    BottomModel,
    CriterionOptions,
    ExcludeRule,
    ScanResult,
    half_counts,
)
from sonarlab.errors import ConfigError
from sonarlab.features import FeatureSpec, profile_features
from sonarlab.io.base import Log
from sonarlab.quantize import DEFAULT_KIND, DEFAULT_SYMBOLS, Quantizer, QuantizerKind
from sonarlab.scans import ScanSpan, assemble_scans, scan_spans
from sonarlab.types import ProfileBatch, Scan

if TYPE_CHECKING:
    import pandas as pd

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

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

_DTYPES: dict[str, type[Any]] = {
    "scan_index": np.int64,
    "t_start_ns": np.int64,
    "t_end_ns": np.int64,
    "n_pings": np.int64,
    "eps": np.float64,
    "d_pos": np.float64,
    "d_neg": np.float64,
    "n_pos": np.int64,
    "n_neg": np.int64,
    "status": object,
    "complete": np.bool_,
    "eps_low": np.float64,
    "eps_high": np.float64,
}
_SPAN_FIELDS: tuple[tuple[str, str], ...] = (
    ("scan_index", "index"),
    ("t_start_ns", "t_start_ns"),
    ("t_end_ns", "t_end_ns"),
    ("n_pings", "n_pings"),
    ("complete", "complete"),
)
_SCORE_FIELDS: tuple[str, ...] = ("eps", "d_pos", "d_neg", "n_pos", "n_neg", "status", "eps_low", "eps_high")
_CHUNK_SCANS = 256
"""Scans evaluated together: enough to amortize numpy's per-call cost, few enough to stream."""
_CHUNK_PINGS = 1 << 16
"""A chunk ends early once its scans span this many pings (scans may be long: a resting head)."""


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
    features: FeatureSpec | None = None,
    quantizer: Quantizer | QuantizerKind = DEFAULT_KIND,
    n_symbols: int = DEFAULT_SYMBOLS,
    seed: int = 0,
    alpha: float = DEFAULT_ALPHA,
    exclude: ExcludeRule | None = None,
    options: CriterionOptions | None = None,
) -> BottomModel:
    """Fit the bottom model p1 on a stretch of a log that shows only seabed.

    Args:
        log: The log.
        scans: A half-open range of scan indices, e.g. ``(0, 30)``; None: every scan.
        start_ns: Only pings at or after this time.
        stop_ns: Only pings before this time.
        half_angle_rad: Sector half-width for scan assembly.
        features: As for :meth:`BottomModel.fit`.
        quantizer: As for :meth:`BottomModel.fit`.
        n_symbols: As for :meth:`BottomModel.fit`.
        seed: As for :meth:`BottomModel.fit`.
        alpha: As for :meth:`BottomModel.fit`.
        exclude: As for :meth:`BottomModel.fit`.
        options: As for :meth:`BottomModel.fit`.

    Returns:
        The model, its provenance naming the log's SHA-256 and the scans used.

    Raises:
        ConfigError: an option is out of range (as for :meth:`BottomModel.fit`).
        ModelError: the stretch holds no pings.
    """
    lo, hi = scans if scans is not None else (None, None)
    chosen = _select(assemble_scans(log.pings(start_ns, stop_ns), half_angle_rad), lo, hi)
    model = BottomModel.fit(
        chosen,
        features=features,
        quantizer=quantizer,
        n_symbols=n_symbols,
        seed=seed,
        alpha=alpha,
        exclude=exclude,
        options=options,
    )
    provenance = replace(model.provenance, source_sha256=log.sha256(), source_path=str(log.path))
    return replace(model, provenance=provenance)


class _PingStore:
    """The angle and symbol of each ping not yet evaluated, by position in the stream.

    Symbols are computed per reader batch (``model.symbols``, here over the batch's
    :class:`~sonarlab.types.ProfileBatch`); scans need only these two columns, so scan assembly
    runs on spans (:func:`~sonarlab.scans.scan_spans`) and no scan's intensities are copied.
    """

    def __init__(self, model: BottomModel) -> None:
        self.model = model
        self.chunks: deque[tuple[int, FloatArray, IntArray]] = deque()

    def tag(self, batches: Iterable[ProfileBatch]) -> Iterator[ProfileBatch]:
        k = 0
        model = self.model
        for batch in batches:
            if len(batch):
                symbols = model.quantizer.transform(profile_features(batch, model.features))
                self.chunks.append((k, batch.angle_rad, symbols))
            yield batch
            k += len(batch)

    def take(self, positions: IntArray) -> tuple[FloatArray, IntArray]:
        """Angles and symbols of the pings at ``positions`` (ascending); forgets the pings before."""
        lo, hi = int(positions[0]), int(positions[-1])
        while self.chunks[0][0] + self.chunks[0][2].shape[0] <= lo:
            self.chunks.popleft()
        held = [c for c in self.chunks if c[0] <= hi]
        base = held[0][0]
        if len(held) == 1:
            angles, symbols = held[0][1], held[0][2]
        else:
            angles = np.concatenate([c[1] for c in held])
            symbols = np.concatenate([c[2] for c in held])
        at = positions - base
        return angles[at], symbols[at]


def _half_counts(
    spans: list[ScanSpan], store: _PingStore, opts: CriterionOptions, n_symbols: int
) -> tuple[IntArray, IntArray]:
    """Symbol counts of the positive and negative halves of each span, int64[K, L] each."""
    lengths = np.array([s.n_pings for s in spans], dtype=np.int64)
    first, last = spans[0].first, spans[-1].last
    # Spans are disjoint and in order: as many pings as positions means none is left out.
    if int(lengths.sum()) == last + 1 - first and all(s.keep is None for s in spans):
        positions = np.arange(first, last + 1, dtype=np.int64)
    else:
        positions = np.concatenate(
            [np.arange(s.first, s.last + 1, dtype=np.int64) if s.keep is None else s.keep for s in spans]
        )
    angles, symbols = store.take(positions)
    return half_counts(angles, symbols, lengths, n_symbols, opts.axis_margin_rad)


def _chunks(spans: Iterable[ScanSpan], size: int, most_pings: int) -> Iterator[list[ScanSpan]]:
    """Runs of ``size`` spans, or fewer holding ``most_pings`` pings (memory stays bounded)."""
    chunk: list[ScanSpan] = []
    held = 0
    for span in spans:
        chunk.append(span)
        held += span.last + 1 - span.first
        if len(chunk) == size or held >= most_pings:
            yield chunk
            chunk, held = [], 0
    if chunk:
        yield chunk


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
        :data:`sonarlab.criterion.STATUSES`). ``attrs`` holds the log's SHA-256, the model's
        provenance and the divergence (``kl``, ...). The numbers are exactly those of
        ``model.evaluate_scans(assemble_scans(log.pings(start_ns, stop_ns), half_angle_rad))``;
        a log's scans are evaluated a chunk at a time from their half-scan counts
        (:meth:`BottomModel.evaluate_counts_adapting`, which with adaptation goes through the
        chunk scan by scan), their symbols computed per reader batch.
    """
    opts = model.options if options is None else options
    columns: dict[str, list[npt.NDArray[Any]]] = {name: [] for name in RESULT_COLUMNS}
    with tqdm(unit=" scans", desc="replay", disable=not progress, delay=1.0, leave=False) as bar:
        if isinstance(log, Log):
            # The hash reads the whole file once more; hashlib lets other threads run meanwhile.
            pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="sonarlab-sha256")
            digest = pool.submit(log.sha256)
            pool.shutdown(wait=False)
            store = _PingStore(model)
            spans = scan_spans(store.tag(log.profile_batches(start_ns, stop_ns)), half_angle_rad)
            current = model  # with adaptation, p1 as the scans so far have left it
            for chunk in _chunks(spans, _CHUNK_SCANS, _CHUNK_PINGS):
                c_pos, c_neg = _half_counts(chunk, store, opts, model.n_symbols)
                meta = {
                    name: np.array([getattr(s, attr) for s in chunk], dtype=_DTYPES[name])
                    for name, attr in _SPAN_FIELDS
                }
                scores, current = current.evaluate_counts_adapting(
                    c_pos, c_neg, scan_index=meta["scan_index"], complete=meta["complete"], options=opts
                )
                for name, values in meta.items():
                    columns[name].append(values)
                for name in _SCORE_FIELDS:
                    columns[name].append(getattr(scores, name))
                bar.update(len(chunk))
            source: str | None = digest.result()
        else:
            rows: list[ScanResult] = []
            for result in model.evaluate_scans(log, opts):
                rows.append(result)
                bar.update()
            for name in RESULT_COLUMNS:
                columns[name].append(np.array([getattr(r, name) for r in rows], dtype=_DTYPES[name]))
            source = None
    frame = _frame(columns)
    frame.attrs["log_sha256"] = source
    frame.attrs["model"] = model.provenance.to_dict()
    frame.attrs["divergence"] = opts.divergence  # the unit of eps follows it
    return frame


def _frame(columns: dict[str, list[npt.NDArray[Any]]]) -> pd.DataFrame:
    import pandas as pd  # noqa: PLC0415 - pandas is loaded only for tables

    data = {
        name: np.concatenate(parts).astype(_DTYPES[name], copy=False) if parts else np.zeros(0, _DTYPES[name])
        for name, parts in columns.items()
    }
    # The status column as pandas would infer it from the strings, also when there are none.
    return pd.DataFrame(data, columns=list(RESULT_COLUMNS)).astype({"status": "str"})

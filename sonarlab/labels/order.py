"""The order in which the annotator shows a log's scans: by time, seeded random, or a queue.

A queue is a CSV file whose rows, in rank order, name scans by ``log_sha256`` and ``t_ns`` (a
time inside the scan), as ``sonarlab label queue`` writes it; other columns (``scan_index``,
``rank``, ``purpose``, ``score``, ...) may be there and are ignored, and rows of other logs are
skipped. A scan named twice is shown once, at its first row.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Final, Literal, get_args

import numpy as np

from sonarlab.errors import ConfigError

if TYPE_CHECKING:
    from sonarlab.labels.scanindex import ScanIndex

__all__ = ["ORDERS", "Order", "ScanOrder", "read_queue", "scan_order"]

Order = Literal["time", "queue", "random"]
ORDERS: Final[tuple[Order, ...]] = get_args(Order)
_QUEUE_HINT: Final = "a queue CSV has the columns log_sha256 and t_ns (see `sonarlab label queue`)"


@dataclass(frozen=True, slots=True)
class ScanOrder:
    """Scans to show, in order, and what reading a queue left out.

    Attributes:
        positions: Positions of the scans in the index (time order), in the order to show them.
        other_logs: Rows of a queue that name other logs (skipped).
        skipped: ``file:line: reason`` of each queue row of this log that names no scan of it
            (or repeats one).
    """

    positions: tuple[int, ...]
    other_logs: int = 0
    skipped: tuple[str, ...] = ()


def scan_order(
    index: ScanIndex,
    order: Order = "time",
    *,
    queue: str | Path | None = None,
    log_sha256: str | None = None,
    seed: int = 0,
) -> ScanOrder:
    """The scans of ``index`` in the order to show them.

    Args:
        index: The log's scans.
        order: ``time`` (every scan, in time order), ``random`` (every scan, shuffled by a
            generator seeded with ``seed``, so a session can be resumed in the same order) or
            ``queue`` (the scans a queue CSV names, in its rank order; needs ``queue`` and
            ``log_sha256``).
        queue: The queue CSV.
        log_sha256: The log's SHA-256 (rows of other logs are skipped).
        seed: Seed of the ``random`` order.

    Returns:
        The order (see :class:`ScanOrder`).

    Raises:
        ConfigError: an unknown order, a queue order without a queue, or a bad queue file
            (see :func:`read_queue`).
    """
    n = len(index)
    if order == "time":
        return ScanOrder(tuple(range(n)))
    if order == "random":
        rng = np.random.default_rng(seed)
        return ScanOrder(tuple(int(k) for k in rng.permutation(n)))
    if order == "queue":
        if queue is None or log_sha256 is None:
            raise ConfigError(
                "the queue order needs a queue file", hint="give --queue FILE (from `sonarlab label queue`)"
            )
        return read_queue(queue, log_sha256, index)
    raise ConfigError(f"unknown order {order!r}", hint=f"use one of {', '.join(ORDERS)}")


def read_queue(path: str | Path, log_sha256: str, index: ScanIndex) -> ScanOrder:
    """The scans of one log that a queue CSV names, in its rank (row) order.

    Args:
        path: The queue CSV (UTF-8, with or without a byte-order mark).
        log_sha256: The log's SHA-256; rows of other logs are counted and skipped.
        index: The log's scans, to find the scan holding each row's ``t_ns``.

    Returns:
        The order; rows whose time lies in no scan of the log, and repeats of a scan, are listed
        in ``skipped``.

    Raises:
        FileNotFoundError: no such file.
        ConfigError: a missing ``log_sha256`` or ``t_ns`` column, a ``t_ns`` that is not an
            integer (``file:line: ...``), or no row for this log.
    """
    path = Path(path)
    sha = log_sha256.lower()
    positions: list[int] = []
    seen: set[int] = set()
    skipped: list[str] = []
    other = 0
    with path.open(newline="", encoding="utf-8-sig") as f:
        reader = csv.DictReader(f)
        missing = [c for c in ("log_sha256", "t_ns") if c not in (reader.fieldnames or ())]
        if missing:
            raise ConfigError(f"no {' or '.join(missing)} column", path=path, line=1, hint=_QUEUE_HINT)
        for row in reader:
            line = reader.line_num
            if (row.get("log_sha256") or "").strip().lower() != sha:
                other += 1
                continue
            text = (row.get("t_ns") or "").strip()
            try:
                t_ns = int(text)
            except ValueError:
                raise ConfigError(
                    f"t_ns {text!r} is not an integer (ns since the epoch)", path=path, line=line
                ) from None
            k = index.position_of(t_ns)
            if k is None:
                skipped.append(f"{path}:{line}: t_ns {t_ns} lies in no scan of log {sha[:12]}")
            elif k in seen:
                skipped.append(f"{path}:{line}: scan {index.summaries[k].index} is queued twice")
            else:
                seen.add(k)
                positions.append(k)
    if not positions:
        raise ConfigError(
            f"no row names a scan of log {sha[:12]} ({other} rows of other logs, {len(skipped)} outside "
            "its scans)",
            path=path,
            hint="write the queue for this log with `sonarlab label queue`",
        )
    return ScanOrder(tuple(positions), other, tuple(skipped))

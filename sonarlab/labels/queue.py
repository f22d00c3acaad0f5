"""Which scans to label next: a queue for tuning, or one for evaluation.

Two purposes need two orders, and a queue says which it is in every row (``purpose``):

- **tuning** (:func:`tuning_queue`): the scans that decide between configurations first. Where
  the board's leading configurations (the *committee* a tuned model keeps, see
  :func:`sonarlab.tune`) disagree on the sign of eps, one label tells them apart (query by
  committee); among scans where they agree as much, those whose bootstrap interval of eps (from
  the reference model) straddles 0, its centre nearest 0, come first. Labels so chosen are hard
  scans: they rank configurations well but their agreement is not the log's.
- **evaluation** (:func:`evaluation_queue`): a seeded uniform random order stratified over time.
  The scans are cut into ``strata`` runs of consecutive scans of equal count; round after round,
  each stratum gives one scan drawn at random among those it has left, the strata in a fresh
  random order each round. Every scan is equally likely at every position, and any prefix of
  ``m * strata`` rows holds ``m`` scans of each stratum: an agreement measured on the labels of a
  prefix estimates the log's, with no hand-picked hard scans in it.

The queue file (:func:`write_queue`, CSV) has one row per scan in rank order, with at least the
columns of :data:`QUEUE_COLUMNS`: ``rank`` (1 first), ``purpose``, ``log_sha256``, ``t_ns`` (the
middle of the scan: a time inside it, as labels name scans), ``scan_index`` and ``score`` (for
tuning: ``disagreement + ambiguity / 100``, higher first; empty for evaluation, where no scan is
preferred), then ``t_start_ns``, ``t_end_ns``, ``disagreement``, ``ambiguity``, ``eps``,
``eps_low``, ``eps_high``, ``votes_right``, ``votes_left``, ``stratum`` and ``labelled`` (the scan
had a label when the queue was made). The annotator (``sonarlab label annotate --order queue``)
reads ``log_sha256`` and ``t_ns`` in row order.

:func:`queue_sample` is how an evaluation records which it used (``sonarlab evaluate --queue``):
the labels of an evaluation queue's labelled prefix are an unbiased sample; those of a tuning
queue are not, and it says so.
"""

from __future__ import annotations

import hashlib
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final, Literal, get_args

import numpy as np
import numpy.typing as npt

from sonarlab.errors import ConfigError
from sonarlab.tune.candidates import ScanTimes

if TYPE_CHECKING:
    import pandas as pd

    from sonarlab.criterion import BottomModel
    from sonarlab.io.base import Log
    from sonarlab.tune import CommitteeMember

__all__ = [
    "PURPOSES",
    "QUEUE_COLUMNS",
    "QueuePurpose",
    "QueueSample",
    "committee_order",
    "evaluation_queue",
    "queue_sample",
    "read_queue",
    "stratified_order",
    "tuning_queue",
    "write_queue",
]

QueuePurpose = Literal["tuning", "evaluation"]
"""What a queue is for: choosing a configuration, or estimating the agreement."""
PURPOSES: Final[tuple[QueuePurpose, ...]] = get_args(QueuePurpose)
QUEUE_COLUMNS: Final = ("rank", "purpose", "log_sha256", "t_ns", "scan_index", "score")
"""Columns every queue file has (the contract with the annotator), first and in this order."""
ALL_COLUMNS: Final = (
    *QUEUE_COLUMNS,
    "t_start_ns",
    "t_end_ns",
    "disagreement",
    "ambiguity",
    "eps",
    "eps_low",
    "eps_high",
    "votes_right",
    "votes_left",
    "stratum",
    "labelled",
)
DEFAULT_BOOTSTRAP: Final = 200
DEFAULT_STRATA: Final = 10
_AMBIGUITY_WEIGHT: Final = 0.01

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


def committee_order(
    member_eps: npt.ArrayLike, eps_low: npt.ArrayLike, eps_high: npt.ArrayLike
) -> tuple[IntArray, FloatArray, FloatArray]:
    """The tuning order of scans from the committee's eps and a bootstrap interval of eps.

    ``disagreement = 1 - |right - left| / (right + left)`` over the members with a finite,
    non-zero eps (0 when fewer than two have one), in [0, 1]: 1 when the committee is split
    evenly. ``ambiguity = 1 / (1 + |m| / w)`` with ``m`` and ``w`` the centre and half-width of
    the interval: above 1/2 exactly when the interval straddles 0 (or is ``[0, 0]``), 1 when 0
    is its centre, 0 without an interval. Scans are ordered by disagreement, then ambiguity, both decreasing
    (ties: the earlier scan first).

    Args:
        member_eps: float[k, n], eps of each of ``k`` members on each of ``n`` scans (NaN: none).
        eps_low: float[n], lower bound of the reference model's bootstrap interval (NaN: none).
        eps_high: float[n], upper bound.

    Returns:
        ``(order, disagreement, ambiguity)``: int64[n] scan positions best first, and the two
        float64[n] scores by scan position.
    """
    e = np.atleast_2d(np.asarray(member_eps, dtype=np.float64))
    low = np.asarray(eps_low, dtype=np.float64)
    high = np.asarray(eps_high, dtype=np.float64)
    valid = np.isfinite(e) & (e != 0)
    right = (valid & (e > 0)).sum(axis=0)
    left = (valid & (e < 0)).sum(axis=0)
    voters = right + left
    with np.errstate(divide="ignore", invalid="ignore"):
        dis = np.where(voters >= 2, 1.0 - np.abs(right - left) / voters, 0.0)
        mid, half = (low + high) / 2.0, (high - low) / 2.0
        z = np.where(half > 0, np.abs(mid) / half, np.where(mid == 0, 0.0, np.inf))
        amb = np.where(np.isfinite(low) & np.isfinite(high), 1.0 / (1.0 + z), 0.0)
    order = np.lexsort((np.arange(dis.size), -amb, -dis)).astype(np.int64)
    return order, np.asarray(dis, np.float64), np.asarray(amb, np.float64)


def stratified_order(n: int, strata: int, rng: np.random.Generator) -> tuple[IntArray, IntArray]:
    """A uniform random order of ``n`` items in time order, stratified (module docstring).

    Returns:
        ``(order, stratum)``: int64[n] positions in queue order, and each position's stratum.
    """
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    k = max(1, min(strata, n))
    stratum = (np.arange(n) * k // n).astype(np.int64)
    within = np.empty(n, np.int64)  # each scan's round: its place in a random order of its stratum
    for s in range(k):  # loop over strata (a few), vectorized over their scans
        at = np.flatnonzero(stratum == s)
        within[at] = rng.permutation(at.size)
    rounds = int(within.max()) + 1
    place = np.argsort(rng.random((rounds, k)), axis=1)  # each round's order of the strata
    key = within * k + place[within, stratum]
    return np.argsort(key, kind="stable").astype(np.int64), stratum


def _scan_table(logs: Sequence[Log], half_angle_rad: float | None) -> pd.DataFrame:
    import pandas as pd  # noqa: PLC0415

    from sonarlab.scans import scan_spans  # noqa: PLC0415

    parts = []
    for log in logs:
        spans = list(scan_spans(log.profile_batches(), half_angle_rad))
        start = np.array([s.t_start_ns for s in spans], dtype=np.int64)
        end = np.array([s.t_end_ns for s in spans], dtype=np.int64)
        parts.append(
            pd.DataFrame(
                {
                    "log_sha256": log.sha256(),
                    "t_ns": start + (end - start) // 2,
                    "scan_index": np.array([s.index for s in spans], dtype=np.int64),
                    "t_start_ns": start,
                    "t_end_ns": end,
                }
            )
        )
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=list(ALL_COLUMNS))


def _times(rows: pd.DataFrame) -> ScanTimes:
    """The scans of queue rows of one log, in time order, as :class:`~sonarlab.tune.ScanTimes`."""
    start = rows["t_start_ns"].to_numpy(np.int64)
    return ScanTimes(np.arange(start.size, dtype=np.int64), start, rows["t_end_ns"].to_numpy(np.int64))


def _labelled(table: pd.DataFrame, labels: pd.DataFrame | None) -> BoolArray:
    """Whether a current label falls in each scan of the table (any kind, by log and time)."""
    out = np.zeros(len(table), bool)
    if labels is None or not len(labels):
        return out
    for sha, rows in table.groupby("log_sha256", sort=False):
        at = _times(rows).holding(labels[labels["log_sha256"] == sha]["t_ns"].to_numpy(np.int64))
        hit = np.zeros(len(rows), bool)
        hit[at[at >= 0]] = True
        out[rows.index.to_numpy()] = hit
    return out


def _finish(table: pd.DataFrame, order: IntArray, purpose: QueuePurpose) -> pd.DataFrame:
    out = table.iloc[order].reset_index(drop=True)
    out.insert(0, "rank", np.arange(1, len(out) + 1, dtype=np.int64))
    out.insert(1, "purpose", purpose)
    for name in ALL_COLUMNS:
        if name not in out.columns:
            out[name] = math.nan
    return out[list(ALL_COLUMNS)]


def _as_logs(logs: Log | Sequence[Log]) -> list[Log]:
    from sonarlab.io.base import Log  # noqa: PLC0415

    return [logs] if isinstance(logs, Log) else list(logs)


def tuning_queue(
    logs: Log | Sequence[Log],
    model: BottomModel,
    *,
    committee: Sequence[CommitteeMember] = (),
    half_angle_rad: float | None = None,
    labels: pd.DataFrame | None = None,
    bootstrap: int = DEFAULT_BOOTSTRAP,
    seed: int = 0,
    progress: bool = False,
) -> pd.DataFrame:
    """Unlabelled scans in the order that best decides between configurations (module docstring).

    Args:
        logs: A log or several (the queue ranks their scans together).
        model: The reference model: its bootstrap interval of eps gives the ambiguity.
        committee: The leading configurations (``TuneResult.committee``, or
            ``TuneResult.load(path).committee``); none: ambiguity alone orders the scans.
        half_angle_rad: Sector of the reference model's scans (radians); each member assembles
            with its own half-angle, and its eps is the one of its scan holding the row's time.
        labels: Current labels of the logs (``LabelStore.labels``); scans holding one are left
            out. None: none are.
        bootstrap: Replicates of the reference model's bootstrap (>= 1).
        seed: Seed of the bootstrap.
        progress: Progress bars on stderr.

    Returns:
        The queue (columns ``ALL_COLUMNS``), best first.

    Raises:
        ConfigError: ``bootstrap`` < 1.
    """
    from sonarlab.replay import replay  # noqa: PLC0415

    if isinstance(bootstrap, bool) or not isinstance(bootstrap, int) or bootstrap < 1:
        raise ConfigError(f"a tuning queue needs a bootstrap of >= 1 replicates, got {bootstrap!r}")
    opts = replace(model.options, bootstrap=bootstrap, seed=seed)
    parts = []
    for log in _as_logs(logs):
        ref = replay(log, model, half_angle_rad=half_angle_rad, options=opts, progress=progress)
        start = ref["t_start_ns"].to_numpy(np.int64)
        end = ref["t_end_ns"].to_numpy(np.int64)
        mid = start + (end - start) // 2
        member_eps = np.full((max(1, len(committee)), len(ref)), np.nan)
        for j, member in enumerate(committee):
            res = replay(
                log, member.model, half_angle_rad=member.configuration.half_angle_rad, progress=progress
            )
            times = ScanTimes(
                res["scan_index"].to_numpy(np.int64),
                res["t_start_ns"].to_numpy(np.int64),
                res["t_end_ns"].to_numpy(np.int64),
            )
            row = times.holding(mid)
            eps = res["eps"].to_numpy(np.float64)
            member_eps[j] = np.where(row >= 0, eps[np.clip(row, 0, None)] if eps.size else np.nan, np.nan)
        parts.append((log.sha256(), ref, mid, member_eps))
    import pandas as pd  # noqa: PLC0415

    table = pd.DataFrame(
        {
            "log_sha256": np.concatenate([np.full(len(r), s, dtype=object) for s, r, _, _ in parts]),
            "t_ns": np.concatenate([m for _, _, m, _ in parts]),
            "scan_index": np.concatenate([r["scan_index"].to_numpy(np.int64) for _, r, _, _ in parts]),
            "t_start_ns": np.concatenate([r["t_start_ns"].to_numpy(np.int64) for _, r, _, _ in parts]),
            "t_end_ns": np.concatenate([r["t_end_ns"].to_numpy(np.int64) for _, r, _, _ in parts]),
            "eps": np.concatenate([r["eps"].to_numpy(np.float64) for _, r, _, _ in parts]),
            "eps_low": np.concatenate([r["eps_low"].to_numpy(np.float64) for _, r, _, _ in parts]),
            "eps_high": np.concatenate([r["eps_high"].to_numpy(np.float64) for _, r, _, _ in parts]),
        }
    )
    member_eps = np.concatenate([e for _, _, _, e in parts], axis=1)
    _, dis, amb = committee_order(member_eps, table["eps_low"], table["eps_high"])
    valid = np.isfinite(member_eps) & (member_eps != 0)
    table["disagreement"] = dis
    table["ambiguity"] = amb
    table["score"] = dis + _AMBIGUITY_WEIGHT * amb
    table["votes_right"] = (valid & (member_eps > 0)).sum(axis=0) if committee else 0
    table["votes_left"] = (valid & (member_eps < 0)).sum(axis=0) if committee else 0
    table["labelled"] = False
    keep = ~_labelled(table, labels)
    table = table[keep].reset_index(drop=True)
    order, _, _ = committee_order(
        member_eps[:, keep], table["eps_low"], table["eps_high"]
    )  # the same order, over the scans kept
    return _finish(table, order, "tuning")


def evaluation_queue(
    logs: Log | Sequence[Log],
    *,
    half_angle_rad: float | None = None,
    labels: pd.DataFrame | None = None,
    strata: int = DEFAULT_STRATA,
    seed: int = 0,
) -> pd.DataFrame:
    """Every scan in a seeded uniform random order, stratified over time (module docstring).

    Scans already labelled stay in the queue (leaving them out would bias the sample against
    whatever made someone label them first), marked in the ``labelled`` column.

    Args:
        logs: A log or several (taken one after the other as one stretch of time).
        half_angle_rad: Sector for assembling the scans (radians).
        labels: Current labels of the logs, to fill ``labelled``; None: all False.
        strata: Runs of consecutive scans the order is stratified over (>= 1).
        seed: Seed of the order.

    Returns:
        The queue (columns ``ALL_COLUMNS``).

    Raises:
        ConfigError: ``strata`` < 1.
    """
    if isinstance(strata, bool) or not isinstance(strata, int) or strata < 1:
        raise ConfigError(f"strata must be an integer >= 1, got {strata!r}")
    table = _scan_table(_as_logs(logs), half_angle_rad)
    order, stratum = stratified_order(len(table), strata, np.random.default_rng(seed))
    table["stratum"] = stratum
    table["labelled"] = _labelled(table, labels)
    table["score"] = math.nan
    return _finish(table, order, "evaluation")


def write_queue(queue: pd.DataFrame, path: str | os.PathLike[str]) -> None:
    """Write a queue as CSV (its columns in order; times as integers, NaN as empty cells)."""
    queue.to_csv(path, index=False)


def read_queue(path: str | os.PathLike[str]) -> pd.DataFrame:
    """Read a queue file written by :func:`write_queue` (or ``sonarlab label queue``).

    Raises:
        ConfigError: a column of :data:`QUEUE_COLUMNS` is missing, a ``purpose`` is unknown or
            differs between rows, the ranks are not 1, 2, ... in order, or a ``log_sha256`` or
            ``t_ns`` is malformed; the message names the file and the line.
    """
    import pandas as pd  # noqa: PLC0415

    target = Path(path)
    frame = pd.read_csv(target, dtype={"log_sha256": str, "purpose": str})
    missing = [c for c in QUEUE_COLUMNS if c not in frame.columns]
    if missing:
        raise ConfigError(
            f"not a label queue: no column(s) {', '.join(missing)}",
            path=target,
            line=1,
            hint="make one with `sonarlab label queue`",
        )
    purposes = frame["purpose"].tolist()
    for i, p in enumerate(purposes):
        if p not in PURPOSES:
            raise ConfigError(f"purpose {p!r} is not one of {', '.join(PURPOSES)}", path=target, line=i + 2)
        if p != purposes[0]:
            raise ConfigError(
                f"purpose {p!r} differs from the first row's {purposes[0]!r}",
                path=target,
                line=i + 2,
                hint="a queue has one purpose; write a new one with `sonarlab label queue`",
            )
    for column in ("t_ns", "rank", "scan_index"):
        values = pd.to_numeric(frame[column], errors="coerce")
        bad = np.flatnonzero(values.isna().to_numpy() | (values != np.round(values)).to_numpy())
        if bad.size:
            raise ConfigError(
                f"{column} {frame[column].iloc[bad[0]]!r} is not an integer",
                path=target,
                line=int(bad[0]) + 2,
            )
        frame[column] = frame[column].astype(np.int64)
    for i, sha in enumerate(frame["log_sha256"].tolist()):
        if not (isinstance(sha, str) and len(sha) == 64 and all(c in "0123456789abcdef" for c in sha)):
            raise ConfigError(f"log_sha256 {sha!r} is not a SHA-256", path=target, line=i + 2)
    ranks = frame["rank"].to_numpy(np.int64)
    wrong = np.flatnonzero(ranks != np.arange(1, len(frame) + 1))
    if wrong.size:
        raise ConfigError(
            f"rank {int(ranks[wrong[0]])} where {int(wrong[0]) + 1} was expected",
            path=target,
            line=int(wrong[0]) + 2,
            hint="the rows of a queue are in rank order, 1 first",
        )
    frame.attrs["path"] = str(target)
    frame.attrs["sha256"] = hashlib.sha256(target.read_bytes()).hexdigest()
    return frame


@dataclass(frozen=True, slots=True)
class QueueSample:
    """Which labels of a queue an evaluation uses, and what they are a sample of.

    Attributes:
        purpose: The queue's purpose.
        n_rows: Rows of the queue (for the logs concerned).
        n_labelled: Rows whose scan has a current label now.
        n_used: Rows whose labels the evaluation uses.
        prefix: For an evaluation queue, the rows from the first up to the last one labelled since
            the queue was made (or, when none was, up to the first unlabelled row): its labelled
            rows are the sample. For a tuning queue, every row.
        n_gaps: Unlabelled rows inside the prefix (skipped scans: the sample is less random).
        n_outside: Labels that no used row holds (left out of an evaluation queue's sample).
        queue_sha256: SHA-256 of the queue file, when read from one.
    """

    purpose: QueuePurpose
    n_rows: int
    n_labelled: int
    n_used: int
    prefix: int
    n_gaps: int
    n_outside: int
    queue_sha256: str | None = None

    @property
    def unbiased(self) -> bool:
        """Whether the used labels are a uniform random sample of the scans (an evaluation queue)."""
        return self.purpose == "evaluation"

    def describe(self) -> str:
        """One line for the terminal."""
        if self.purpose == "tuning":
            return (
                f"labels from a tuning queue ({self.n_labelled} of {self.n_rows} rows labelled): hard scans "
                "picked to tell configurations apart, so this agreement is not the log's; estimate it "
                "on an evaluation queue (`sonarlab label queue --purpose evaluation`)"
            )
        gaps = f", {self.n_gaps} skipped" if self.n_gaps else ""
        out = f"; {self.n_outside} labels outside it left out" if self.n_outside else ""
        return (
            f"labels from an evaluation queue (seeded random order, stratified over time): the first "
            f"{self.prefix} of {self.n_rows} rows, {self.n_used} labelled{gaps}{out}"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dict (with ``unbiased``)."""
        return {
            "purpose": self.purpose,
            "unbiased": self.unbiased,
            "n_rows": self.n_rows,
            "n_labelled": self.n_labelled,
            "n_used": self.n_used,
            "prefix": self.prefix,
            "n_gaps": self.n_gaps,
            "n_outside": self.n_outside,
            "queue_sha256": self.queue_sha256,
        }


def queue_sample(
    queue: pd.DataFrame, labels: pd.DataFrame, *, log_sha256: str | None = None
) -> tuple[pd.DataFrame, QueueSample]:
    """The labels an evaluation should use given the queue they were made from, and what they are.

    For an evaluation queue, the labels of the rows of its prefix (see :class:`QueueSample`)
    only: a uniform random sample of the scans whatever else was labelled. For a tuning queue,
    every label (the sample is biased; :meth:`QueueSample.describe` says so).

    Args:
        queue: From :func:`read_queue` (or a queue frame); the ``labelled`` column, when present,
            says which rows were labelled when it was made.
        labels: Current labels (``LabelStore.labels``), with ``log_sha256`` and ``t_ns``.
        log_sha256: Only this log's rows and labels; None: all.

    Returns:
        ``(labels to use, what they are)``.

    Raises:
        ConfigError: the queue has no row for ``log_sha256``, or lacks the scans' bounds.
    """
    missing = [c for c in ("purpose", "log_sha256", "t_start_ns", "t_end_ns") if c not in queue.columns]
    if missing:
        raise ConfigError(
            f"the queue lacks column(s) {', '.join(missing)}",
            hint="use a queue written by `sonarlab label queue` (it gives each scan's bounds)",
        )
    rows = queue if log_sha256 is None else queue[queue["log_sha256"] == log_sha256]
    rows = rows.reset_index(drop=True)
    if log_sha256 is not None and not len(rows):
        raise ConfigError(
            f"the queue has no scan of log {log_sha256[:12]}...",
            hint="pass the queue made for this log (`sonarlab label queue LOG`)",
        )
    lab = labels if log_sha256 is None else labels[labels["log_sha256"] == log_sha256]
    lab = lab.reset_index(drop=True)
    holder = np.full(len(lab), -1, np.int64)  # the queue row holding each label
    for sha, group in rows.groupby("log_sha256", sort=False):
        mine = np.flatnonzero((lab["log_sha256"] == sha).to_numpy())
        by_time = group.sort_values("t_start_ns")
        at = _times(by_time).holding(lab["t_ns"].to_numpy(np.int64)[mine])
        holder[mine[at >= 0]] = by_time.index.to_numpy()[at[at >= 0]]
    labelled = np.zeros(len(rows), bool)
    labelled[holder[holder >= 0]] = True
    before = (
        rows["labelled"].fillna(False).astype(bool).to_numpy()
        if "labelled" in rows
        else np.zeros(len(rows), bool)
    )
    purpose: QueuePurpose = str(rows["purpose"].iloc[0]) if len(rows) else "evaluation"  # type: ignore[assignment]
    if purpose == "evaluation":
        new = np.flatnonzero(labelled & ~before)
        if new.size:
            prefix = int(new[-1]) + 1
        else:
            unlabelled = np.flatnonzero(~labelled)
            prefix = int(unlabelled[0]) if unlabelled.size else len(rows)
        used_rows = np.flatnonzero(labelled[:prefix])
        keep = np.isin(holder, used_rows)
        gaps = int((~labelled[:prefix]).sum())
    else:
        prefix, gaps = len(rows), 0
        used_rows = np.flatnonzero(labelled)
        keep = np.ones(len(lab), bool)
    sample = QueueSample(
        purpose=purpose,
        n_rows=len(rows),
        n_labelled=int(labelled.sum()),
        n_used=int(used_rows.size),
        prefix=prefix,
        n_gaps=gaps,
        n_outside=int((~keep).sum()),
        queue_sha256=queue.attrs.get("sha256"),
    )
    return lab[keep].reset_index(drop=True), sample

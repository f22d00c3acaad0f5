"""Evaluating the tracking criterion against hand-marked pipe positions (paper Section V).

Barat & Rendas compare, for each scan, the sign of ``eps_k`` (eq. 6) with the side of the pipe
centre marked by hand: ``eps > 0`` should go with a pipe to starboard (positive angles, the
vehicle's right), ``eps < 0`` with a pipe to port. On 100 sea-trial scans they report 84 good
sign indications, with the misses concentrated near 0 degrees (Fig. 16).

:func:`evaluate` joins the per-scan results of :func:`sonarlab.replay` with the current labels of
a :class:`sonarlab.labels.LabelStore` (or any frame with the same columns) by time: a label at
``t_ns`` belongs to the scan whose closed interval ``[t_start_ns, t_end_ns]`` holds it.

A scan is *evaluable* when

- its eps is finite and non-zero (eps = 0 indicates no side), and
- its label gives a side: a ``pipe_angle`` label with ``|pipe_angle_rad| > dead_band_rad``, or a
  ``side_only`` label with side ``left`` or ``right``. ``center``, ``absent`` and ``unusable``
  labels, and pipe angles inside the dead band, give no side.

The sign is *correct* when eps > 0 with the pipe to the right, or eps < 0 with it to the left.
The agreement ``n_correct / n_evaluated`` comes with a Wilson score interval (95% by default),
which behaves well for proportions near 1 and small counts, unlike the normal approximation.

Each scan of :attr:`Evaluation.joined` has a ``reason`` (:data:`Reason`) saying why it was or was
not evaluated.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Final, Literal, get_args

import numpy as np

from sonarlab.errors import ConfigError

if TYPE_CHECKING:
    import pandas as pd

    from sonarlab.criterion import BottomModel, CriterionOptions, Divergence
    from sonarlab.io.base import Log

__all__ = [
    "DEFAULT_ANGLE_BINS_DEG",
    "LABEL_COLUMNS",
    "REASONS",
    "Evaluation",
    "Reason",
    "compare",
    "evaluate",
    "replay_divergences",
    "spearman",
    "wilson_interval",
]

Reason = Literal[
    "evaluated", "no_label", "no_eps", "eps_zero", "absent", "unusable", "center", "dead_band", "no_side"
]
"""Why a scan was or was not evaluated.

``evaluated``: counted in the agreement; ``no_label``: no label falls in the scan; ``no_eps``: eps
is NaN (see the scan's ``status``); ``eps_zero``: eps is exactly 0, no side; ``absent``: the pipe is
not in the scan; ``unusable``: the annotator marked the scan unusable; ``center``: the pipe is on
the sonar axis; ``dead_band``: the pipe angle lies within the dead band; ``no_side``: the label has
neither an angle nor a side.
"""
REASONS: Final[tuple[Reason, ...]] = get_args(Reason)

LABEL_COLUMNS: Final[tuple[str, ...]] = ("t_ns", "kind", "pipe_angle_rad", "side")
"""Columns a label frame must have; ``label_set``, ``revision`` and ``log_sha256`` are used when present."""

DEFAULT_ANGLE_BINS_DEG: Final[tuple[float, ...]] = (0.0, 2.0, 5.0, 10.0, 20.0, 180.0)
"""Edges of the ``|pipe angle|`` bins of :attr:`Evaluation.by_angle`, in degrees."""

Z_95: Final = 1.959963984540054
"""The standard normal quantile of 0.975."""

_SCAN_COLUMNS: Final = ("scan_index", "t_start_ns", "t_end_ns", "eps")


def wilson_interval(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion ``k / n``.

    ``(p + z^2/2n ± z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)`` with ``p = k/n`` and ``z`` the
    ``(1 + level)/2`` standard normal quantile (Wilson 1927). For 84 of 100 at 95% it gives
    about [0.756, 0.899].

    Args:
        k: Successes, ``0 <= k <= n``.
        n: Trials, ``>= 0``.
        level: Coverage in (0, 1).

    Returns:
        ``(low, high)`` in [0, 1]; ``(nan, nan)`` when ``n == 0``.

    Raises:
        ConfigError: the counts or the level are out of range.
    """
    if n < 0 or not 0 <= k <= n:
        raise ConfigError(f"a Wilson interval needs 0 <= k <= n, got k={k!r}, n={n!r}")
    if not 0.0 < level < 1.0:
        raise ConfigError(f"the interval level must lie in (0, 1), got {level!r}")
    if n == 0:
        return math.nan, math.nan
    z = Z_95 if level == 0.95 else _normal_quantile((1.0 + level) / 2.0)
    p = k / n
    z2n = z * z / n
    centre = (p + z2n / 2.0) / (1.0 + z2n)
    half = z / (1.0 + z2n) * math.sqrt(p * (1.0 - p) / n + z2n / (4.0 * n))
    # At k = 0 (k = n) the bound is exactly 0 (1); computed, it would carry a rounding error.
    low = 0.0 if k == 0 else max(0.0, centre - half)
    high = 1.0 if k == n else min(1.0, centre + half)
    return low, high


def _normal_quantile(q: float) -> float:
    """The standard normal quantile, by bisection on ``erf`` (exact enough for intervals)."""
    lo, hi = -10.0, 10.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if 0.5 * (1.0 + math.erf(mid / math.sqrt(2.0))) < q:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def spearman(x: Sequence[float] | np.ndarray[Any, Any], y: Sequence[float] | np.ndarray[Any, Any]) -> float:
    """Spearman's rank correlation of two samples (ties get their average rank).

    Pairs where either value is NaN are left out.

    Returns:
        The correlation in [-1, 1]; NaN with fewer than 3 pairs or a constant sample.
    """
    import pandas as pd  # noqa: PLC0415 - pandas is loaded only for tables

    xs = np.asarray(x, dtype=np.float64)
    ys = np.asarray(y, dtype=np.float64)
    keep = np.isfinite(xs) & np.isfinite(ys)
    if keep.sum() < 3:
        return math.nan
    rx = pd.Series(xs[keep]).rank().to_numpy()
    ry = pd.Series(ys[keep]).rank().to_numpy()
    if rx.std() == 0 or ry.std() == 0:
        return math.nan
    return float(np.corrcoef(rx, ry)[0, 1])


@dataclass(frozen=True, slots=True, eq=False)
class Evaluation:
    """Sign agreement of the criterion with the labels of one log.

    Attributes:
        n_scans: Scans in the results.
        n_labelled: Scans with a label.
        n_evaluated: Evaluable scans (see the module docstring).
        n_correct: Evaluable scans whose eps has the sign of the labelled side.
        agreement: ``n_correct / n_evaluated`` (NaN when nothing was evaluable).
        ci_low: Lower bound of the Wilson interval of the agreement.
        ci_high: Upper bound.
        level: Coverage of the interval.
        spearman: Spearman correlation of eps with the labelled pipe angle, over the scans with
            both (NaN with fewer than 3).
        dead_band_rad: Pipe angles with ``|angle| <= dead_band_rad`` were not evaluated (radians).
        label_set: The label set used (None when the labels name none).
        log_sha256: The log's SHA-256, from the results' ``attrs`` (None if unknown).
        joined: One row per scan: the result columns, the label matched (``label_t_ns``,
            ``kind``, ``pipe_angle_rad``, ``side``), the labelled side as ``side_sign`` (+1 right,
            -1 left, 0 none), ``evaluable``, ``correct`` and ``reason``.
        by_angle: Agreement by ``|pipe angle|`` bin: ``bin``, ``low_deg``, ``high_deg``,
            ``n_evaluated``, ``n_correct``, ``agreement``, ``ci_low``, ``ci_high``; a last row
            ``side only`` counts the labels without an angle.
        misses: The evaluable scans with the wrong sign (rows of ``joined``).
        unlabelled: The scans no label falls in (rows of ``joined``).
        unmatched: The labels that fall in no scan (rows of the label frame).
        superseded: Labels not used because a later label falls in the same scan.
    """

    n_scans: int
    n_labelled: int
    n_evaluated: int
    n_correct: int
    agreement: float
    ci_low: float
    ci_high: float
    level: float
    spearman: float
    dead_band_rad: float
    label_set: str | None
    log_sha256: str | None
    joined: pd.DataFrame = field(repr=False)
    by_angle: pd.DataFrame = field(repr=False)
    misses: pd.DataFrame = field(repr=False)
    unlabelled: pd.DataFrame = field(repr=False)
    unmatched: pd.DataFrame = field(repr=False)
    superseded: pd.DataFrame = field(repr=False)

    @property
    def n_wrong(self) -> int:
        """Evaluable scans with the wrong sign."""
        return self.n_evaluated - self.n_correct

    def stats(self) -> dict[str, Any]:
        """The sign-agreement numbers as the summaries of :func:`compare`, the CLI and the report show them.

        In this order: ``n_evaluated``, ``n_correct`` (ints), ``agreement``, ``ci_low``,
        ``ci_high`` (fractions in [0, 1], NaN when nothing was evaluable) and ``spearman``.
        """
        return {
            "n_evaluated": self.n_evaluated,
            "n_correct": self.n_correct,
            "agreement": self.agreement,
            "ci_low": self.ci_low,
            "ci_high": self.ci_high,
            "spearman": self.spearman,
        }

    def reasons(self) -> dict[str, int]:
        """How many scans have each :data:`Reason`, in the order of :data:`REASONS` (zeros left out)."""
        counts = self.joined["reason"].value_counts()
        return {r: int(counts[r]) for r in REASONS if r in counts.index}

    def headline(self) -> str:
        """The result in one line, e.g. ``84/100 correct sign  84.0% [75.6%, 89.9%]``."""
        if self.n_evaluated == 0:
            return "0/0 correct sign  (no evaluable scan)"
        return (
            f"{self.n_correct}/{self.n_evaluated} correct sign  {100 * self.agreement:.1f}% "
            f"[{100 * self.ci_low:.1f}%, {100 * self.ci_high:.1f}%]"
        )

    def to_dict(self) -> dict[str, Any]:
        """The evaluation as a JSON-safe dict (NaN becomes None; times stay int ns)."""
        misses = self.misses[
            ["scan_index", "t_start_ns", "t_end_ns", "eps", "label_t_ns", "kind", "pipe_angle_rad", "side"]
        ]
        return {
            "n_scans": self.n_scans,
            "n_labelled": self.n_labelled,
            "n_evaluated": self.n_evaluated,
            "n_correct": self.n_correct,
            "agreement": _finite(self.agreement),
            "ci_low": _finite(self.ci_low),
            "ci_high": _finite(self.ci_high),
            "level": self.level,
            "spearman": _finite(self.spearman),
            "dead_band_rad": self.dead_band_rad,
            "label_set": self.label_set,
            "log_sha256": self.log_sha256,
            "reasons": self.reasons(),
            "by_angle": _records(self.by_angle),
            "misses": _records(misses),
            "n_unlabelled": len(self.unlabelled),
            "n_unmatched": len(self.unmatched),
            "unmatched_t_ns": [int(t) for t in self.unmatched["t_ns"]],
            "n_superseded": len(self.superseded),
        }


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _records(frame: pd.DataFrame) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    for row in frame.to_dict(orient="records"):
        clean: dict[str, Any] = {}
        for key, value in row.items():
            if value is None or (isinstance(value, float) and not math.isfinite(value)):
                clean[str(key)] = None
            elif isinstance(value, np.integer):
                clean[str(key)] = int(value)
            elif isinstance(value, np.floating):
                clean[str(key)] = _finite(float(value))
            elif isinstance(value, np.bool_):
                clean[str(key)] = bool(value)
            elif value is _pd_na():
                clean[str(key)] = None
            else:
                clean[str(key)] = value
        out.append(clean)
    return out


def _pd_na() -> object:
    import pandas as pd  # noqa: PLC0415

    return pd.NA


def _choose_label_set(labels: pd.DataFrame, label_set: str | None) -> tuple[pd.DataFrame, str | None]:
    if "label_set" not in labels.columns:
        if label_set is not None:
            raise ConfigError(
                f"label set {label_set!r} asked for, but the labels have no label_set column",
                hint="leave the label set out, or pass labels from LabelStore.labels()",
            )
        return labels, None
    sets = sorted({str(s) for s in labels["label_set"].dropna().unique()})
    if label_set is None:
        if len(sets) > 1:
            raise ConfigError(
                f"the labels hold {len(sets)} label sets ({', '.join(sets)})",
                hint="choose one with label_set= (on the command line: --label-set NAME)",
            )
        return labels, sets[0] if sets else None
    if sets and label_set not in sets:
        raise ConfigError(
            f"no label set {label_set!r}: the labels hold {', '.join(sets)}",
            hint="choose one of those with label_set= (on the command line: --label-set NAME)",
        )
    return labels[labels["label_set"] == label_set], label_set


def _check_columns(frame: pd.DataFrame, needed: Iterable[str], what: str) -> None:
    missing = [c for c in needed if c not in frame.columns]
    if missing:
        raise ConfigError(
            f"the {what} lack column(s) {', '.join(missing)}",
            hint=f"pass {'sonarlab.replay() results' if what == 'results' else 'LabelStore.labels()'}"
            " or a frame with the same columns",
        )


def evaluate(
    results: pd.DataFrame,
    labels: pd.DataFrame,
    *,
    label_set: str | None = None,
    dead_band_rad: float = 0.0,
    angle_bins_deg: Sequence[float] = DEFAULT_ANGLE_BINS_DEG,
    level: float = 0.95,
) -> Evaluation:
    """Compare the sign of eps with the labelled pipe side, scan by scan (paper Section V).

    Args:
        results: Per-scan results of :func:`sonarlab.replay` (columns ``scan_index``,
            ``t_start_ns``, ``t_end_ns``, ``eps`` at least; ``attrs["log_sha256"]`` is used
            when set).
        labels: Current labels, as from ``LabelStore.labels(log_sha256)``: columns ``t_ns``,
            ``kind``, ``pipe_angle_rad`` (radians, + = starboard) and ``side`` at least. When the
            frame has ``log_sha256`` and the results know their log, only that log's labels are
            used. When several labels fall in one scan, the latest (highest ``revision``, else
            the last row) is used and the others are listed in :attr:`Evaluation.superseded`.
        label_set: Which label set to use; None: the only one in ``labels``.
        dead_band_rad: Pipe angles with ``|angle| <= dead_band_rad`` (radians, >= 0) are too
            close to the axis to give a side and are not evaluated.
        angle_bins_deg: Increasing bin edges of ``|pipe angle|`` for :attr:`Evaluation.by_angle`,
            in degrees.
        level: Coverage of the Wilson intervals, in (0, 1).

    Returns:
        The :class:`Evaluation`.

    Raises:
        ConfigError: a column is missing, ``label_set`` is None while the labels hold several
            sets (the message lists them) or names a set they do not hold, the labels belong to
            another log, the labels are of several logs and the results do not say which they
            replay, or ``dead_band_rad`` or the bins are invalid.
    """
    import pandas as pd  # noqa: PLC0415 - pandas is loaded only for tables

    if not (math.isfinite(dead_band_rad) and dead_band_rad >= 0):
        raise ConfigError(
            f"the dead band must be a finite angle >= 0 rad, got {dead_band_rad!r}",
            hint="give it in radians, e.g. dead_band_rad=math.radians(1.0), or 0.0 for none",
        )
    edges = [float(e) for e in angle_bins_deg]
    if len(edges) < 2 or any(b <= a for a, b in itertools.pairwise(edges)) or edges[0] < 0:
        raise ConfigError(
            f"angle bins must be >= 2 increasing edges >= 0 deg, got {list(angle_bins_deg)!r}",
            hint=f"give |pipe angle| edges in degrees, e.g. angle_bins_deg={DEFAULT_ANGLE_BINS_DEG}",
        )
    _check_columns(results, _SCAN_COLUMNS, "results")
    _check_columns(labels, LABEL_COLUMNS, "labels")
    log_sha256 = results.attrs.get("log_sha256")
    lab = labels
    if log_sha256 is not None and "log_sha256" in lab.columns and len(lab):
        mine = lab["log_sha256"] == log_sha256
        if not mine.any():
            others = ", ".join(sorted({str(s)[:12] for s in lab["log_sha256"].dropna().unique()}))
            raise ConfigError(
                f"the labels are for log(s) {others}..., not for the results' log {log_sha256[:12]}...",
                hint="pass LabelStore.labels() of the log you replayed",
            )
        lab = lab[mine]
    elif log_sha256 is None and "log_sha256" in lab.columns:
        logs = sorted({str(s) for s in lab["log_sha256"].dropna().unique()})
        if len(logs) > 1:
            # Times alone cannot tell the logs apart: simulated runs, for one, share their clock.
            raise ConfigError(
                f"the labels are of {len(logs)} logs ({', '.join(s[:12] + '...' for s in logs)}) and the "
                "results do not say which log they replay",
                hint="pass LabelStore.labels(log_sha256) of the replayed log, or set "
                "results.attrs['log_sha256'] (sonarlab.replay sets it)",
            )
    lab, chosen_set = _choose_label_set(lab, label_set)
    lab = lab.reset_index(drop=True)

    scans = results.sort_values("t_start_ns", kind="stable").reset_index(drop=True)
    t_start = scans["t_start_ns"].to_numpy(np.int64)
    t_end = scans["t_end_ns"].to_numpy(np.int64)
    t_label = lab["t_ns"].to_numpy(np.int64)
    at = np.searchsorted(t_start, t_label, side="right") - 1
    inside = (
        (at >= 0) & (t_label <= t_end[np.clip(at, 0, None)]) if len(t_start) else np.zeros(len(lab), bool)
    )
    unmatched = lab[~inside]
    matched = lab[inside].assign(_scan_row=at[inside], _order=np.flatnonzero(inside))
    sort_keys = (
        ["_scan_row", "revision", "_order"] if "revision" in matched.columns else ["_scan_row", "_order"]
    )
    matched = matched.sort_values(sort_keys, kind="stable")
    latest = ~matched["_scan_row"].duplicated(keep="last")
    superseded = matched[~latest].drop(columns=["_scan_row", "_order"])
    used = matched[latest].set_index("_scan_row")

    n = len(scans)
    rows = np.arange(n)
    has_label = np.isin(rows, used.index.to_numpy())
    label_t = pd.array([pd.NA] * n, dtype="Int64")
    kind = pd.Series([None] * n, dtype=object)
    angle = np.full(n, np.nan)
    side = pd.Series([None] * n, dtype=object)
    if len(used):
        idx = used.index.to_numpy()
        label_t[idx] = used["t_ns"].to_numpy(np.int64)
        kind.iloc[idx] = used["kind"].to_numpy(object)
        angle[idx] = pd.to_numeric(used["pipe_angle_rad"], errors="coerce").to_numpy(np.float64)
        side.iloc[idx] = used["side"].to_numpy(object)

    eps = pd.to_numeric(scans["eps"], errors="coerce").to_numpy(np.float64)
    label_reason, label_sign = _label_sides(kind, angle, side, dead_band_rad)
    reason = np.where(has_label, label_reason, "no_label").astype(object)
    side_sign = np.where(has_label, label_sign, 0)
    has_side = side_sign != 0
    finite = np.isfinite(eps)
    reason[has_label & has_side & ~finite] = "no_eps"
    reason[has_label & has_side & finite & (eps == 0)] = "eps_zero"
    evaluable = has_label & has_side & finite & (eps != 0)
    reason[evaluable] = "evaluated"
    correct = evaluable & (np.sign(eps) == side_sign)

    joined = scans.assign(
        label_t_ns=label_t,
        kind=kind.to_numpy(object),
        pipe_angle_rad=angle,
        side=side.to_numpy(object),
        side_sign=side_sign,
        evaluable=evaluable,
        correct=correct,
        reason=reason,
    )
    joined.attrs = dict(results.attrs)
    n_eval = int(evaluable.sum())
    n_ok = int(correct.sum())
    low, high = wilson_interval(n_ok, n_eval, level)
    return Evaluation(
        n_scans=n,
        n_labelled=int(has_label.sum()),
        n_evaluated=n_eval,
        n_correct=n_ok,
        agreement=n_ok / n_eval if n_eval else math.nan,
        ci_low=low,
        ci_high=high,
        level=level,
        spearman=spearman(eps, angle),
        dead_band_rad=float(dead_band_rad),
        label_set=chosen_set,
        log_sha256=log_sha256,
        joined=joined,
        by_angle=_by_angle(joined, edges, level),
        misses=joined[evaluable & ~correct].reset_index(drop=True),
        unlabelled=joined[~has_label].reset_index(drop=True),
        unmatched=unmatched.reset_index(drop=True),
        superseded=superseded.reset_index(drop=True),
    )


def _label_sides(
    kind: pd.Series[Any], angle: np.ndarray[Any, Any], side: pd.Series[Any], dead_band_rad: float
) -> tuple[np.ndarray[Any, Any], np.ndarray[Any, Any]]:
    """Per label: the reason it gives no side (or ``evaluated``) and the side's sign (+1 right, -1 left).

    An ``absent`` or ``unusable`` kind gives no side; a ``pipe_angle`` label with a finite angle
    gives the angle's side outside the dead band (``center`` at exactly 0, else ``dead_band``
    inside it); any other label gives its ``side`` (``center``, or ``no_side`` when it has none).
    """
    absent, unusable = kind.eq("absent").to_numpy(bool), kind.eq("unusable").to_numpy(bool)
    by_angle = kind.eq("pipe_angle").to_numpy(bool) & np.isfinite(angle)
    in_band = by_angle & (np.abs(angle) <= dead_band_rad)
    by_side = ~(absent | unusable | by_angle)
    right, left = side.eq("right").to_numpy(bool), side.eq("left").to_numpy(bool)
    reason = np.select(
        [absent, unusable, in_band & (angle == 0), in_band, by_angle, by_side & (right | left)],
        ["absent", "unusable", "center", "dead_band", "evaluated", "evaluated"],
        default=np.where(by_side & side.eq("center").to_numpy(bool), "center", "no_side"),
    )
    sign = np.select(
        [by_angle & ~in_band, by_side & right, by_side & left], [np.where(angle > 0, 1, -1), 1, -1], 0
    )
    return reason, sign.astype(np.int64)


def _by_angle(joined: pd.DataFrame, edges: list[float], level: float) -> pd.DataFrame:
    import pandas as pd  # noqa: PLC0415

    ev = joined[joined["evaluable"]]
    deg = np.degrees(np.abs(ev["pipe_angle_rad"].to_numpy(np.float64)))
    ok = ev["correct"].to_numpy(bool)
    rows: list[dict[str, Any]] = []

    def row(name: str, lo: float, hi: float, mask: np.ndarray[Any, Any]) -> dict[str, Any]:
        k, m = int(ok[mask].sum()), int(mask.sum())
        low, high = wilson_interval(k, m, level)
        return {
            "bin": name,
            "low_deg": lo,
            "high_deg": hi,
            "n_evaluated": m,
            "n_correct": k,
            "agreement": k / m if m else math.nan,
            "ci_low": low,
            "ci_high": high,
        }

    for i, (lo, hi) in enumerate(itertools.pairwise(edges)):
        last = i == len(edges) - 2
        mask = (deg >= lo) & ((deg <= hi) if last else (deg < hi))
        rows.append(row(f"[{lo:g}, {hi:g}{']' if last else ')'} deg", lo, hi, mask))
    no_angle = ~np.isfinite(deg)
    if no_angle.any():
        rows.append(row("side only", math.nan, math.nan, no_angle))
    return pd.DataFrame(rows)


def compare(
    results: Mapping[str, pd.DataFrame],
    labels: pd.DataFrame,
    **evaluate_options: Any,
) -> pd.DataFrame:
    """Evaluate several replays of one log side by side, e.g. one per divergence.

    Args:
        results: Replay results by name (as from :func:`replay_divergences`).
        labels: The labels, as for :func:`evaluate`.
        **evaluate_options: Passed to :func:`evaluate` (``label_set``, ``dead_band_rad``, ...).

    Returns:
        One row per name: ``name``, ``n_evaluated``, ``n_correct``, ``agreement``, ``ci_low``,
        ``ci_high``, ``spearman``, ``n_no_eps``.
    """
    import pandas as pd  # noqa: PLC0415

    rows = []
    for name, frame in results.items():
        ev = evaluate(frame, labels, **evaluate_options)
        rows.append({"name": name, **ev.stats(), "n_no_eps": int((ev.joined["reason"] == "no_eps").sum())})
    return pd.DataFrame(
        rows,
        columns=[
            "name",
            "n_evaluated",
            "n_correct",
            "agreement",
            "ci_low",
            "ci_high",
            "spearman",
            "n_no_eps",
        ],
    )


def replay_divergences(
    log: Log,
    model: BottomModel,
    divergences: Iterable[Divergence] | None = None,
    *,
    options: CriterionOptions | None = None,
    **replay_options: Any,
) -> dict[str, pd.DataFrame]:
    """Replay a log once per divergence, for :func:`compare`.

    Args:
        log: The log.
        model: The bottom model.
        divergences: Which divergences; None: all of :data:`sonarlab.criterion.DIVERGENCES`.
        options: Base criterion options; None: the model's. Only the divergence changes.
        **replay_options: Passed to :func:`sonarlab.replay` (``half_angle_rad``, ...).

    Returns:
        Results by divergence name.
    """
    from sonarlab.criterion import DIVERGENCES  # noqa: PLC0415
    from sonarlab.replay import replay  # noqa: PLC0415

    base = model.options if options is None else options
    chosen = DIVERGENCES if divergences is None else tuple(divergences)
    return {d: replay(log, model, options=replace(base, divergence=d), **replay_options) for d in chosen}

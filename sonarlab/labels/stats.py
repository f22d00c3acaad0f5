"""Summaries of a label store: counts, and the agreement of two label sets.

Two label sets (two annotators, or an annotator and the simulator's truth) agree on a scan's
side when the signs of their labels match. A label has a sign when it is a ``pipe_angle`` label
with a non-zero angle, or a ``side_only`` label of ``left`` or ``right``; ``center``, ``absent``
and ``unusable`` labels have none. Labels of the two sets are paired when they refer to the same
scan by the store's rule: one's stored bounds hold the other's ``t_ns`` (or, without bounds,
their ``t_ns`` are equal).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["Agreement", "agreement", "counts", "pair_labels"]

IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True, slots=True)
class Agreement:
    """How two label sets agree.

    Attributes:
        set_a: The first label set.
        set_b: The second label set.
        n_pairs: Scans labelled in both.
        n_signed: Pairs where both labels have a sign (left or right).
        n_same_sign: Of those, pairs whose signs match.
        n_angles: Pairs where both labels give a pipe angle.
        rms_angle_diff_rad: Root mean square of the angle differences (NaN without such pairs).
        n_kind_mismatch: Pairs whose kinds differ (e.g. one says absent, the other gives an angle).
    """

    set_a: str
    set_b: str
    n_pairs: int
    n_signed: int
    n_same_sign: int
    n_angles: int
    rms_angle_diff_rad: float
    n_kind_mismatch: int

    @property
    def sign_agreement(self) -> float:
        """Fraction of the signed pairs whose signs match (NaN without signed pairs)."""
        return self.n_same_sign / self.n_signed if self.n_signed else math.nan


def counts(labels: pd.DataFrame) -> pd.DataFrame:
    """Current labels counted per log, label set, annotator and kind.

    Args:
        labels: A frame from :meth:`~sonarlab.labels.LabelStore.labels`.

    Returns:
        Columns ``log_sha256``, ``label_set``, ``annotator``, ``n_labels`` and one count column
        per kind (``pipe_angle``, ``side_only``, ``absent``, ``unusable``).
    """
    import pandas as pd  # noqa: PLC0415

    from sonarlab.labels.store import KINDS  # noqa: PLC0415

    keys = ["log_sha256", "label_set", "annotator"]
    if labels.empty:
        return pd.DataFrame(columns=[*keys, "n_labels", *KINDS])
    table = pd.crosstab([labels[k] for k in keys], labels["kind"])
    table = table.reindex(columns=list(KINDS), fill_value=0)
    table.insert(0, "n_labels", table.sum(axis=1))
    table.columns.name = None
    return table.reset_index()


def _signs(frame: pd.DataFrame) -> npt.NDArray[np.int64]:
    """The sign of each label: that of a finite pipe angle, -1/+1 for a left/right side, else 0."""
    kind = frame["kind"].to_numpy(dtype=object)
    angle = frame["pipe_angle_rad"].to_numpy(dtype=np.float64)
    side = frame["side"].to_numpy(dtype=object)
    finite = np.isfinite(angle)
    by_angle = np.sign(np.where(finite, angle, 0.0)).astype(np.int64)
    by_side = (side == "right").astype(np.int64) - (side == "left").astype(np.int64)
    return np.where((kind == "pipe_angle") & finite, by_angle, np.where(kind == "side_only", by_side, 0))


def _extents(frame: pd.DataFrame) -> tuple[IntArray, IntArray, IntArray]:
    """``(t_ns, lo, hi)`` of each label: its stored bounds, or ``[t_ns, t_ns]`` without them."""
    t = frame["t_ns"].to_numpy(dtype=np.int64)
    unbounded = (frame["t_start_ns"].isna() | frame["t_end_ns"].isna()).to_numpy()
    lo = np.where(unbounded, t, frame["t_start_ns"].to_numpy(dtype=np.int64, na_value=0))
    hi = np.where(unbounded, t, frame["t_end_ns"].to_numpy(dtype=np.int64, na_value=0))
    return t, lo, hi


def pair_labels(a: pd.DataFrame, b: pd.DataFrame) -> list[tuple[int, int]]:
    """Positions ``(i, j)`` of labels of ``a`` and ``b`` on the same log and scan.

    Each label of ``a`` pairs with at most one of ``b`` (the first that matches, in time order).
    """
    ta, lo_a, hi_a = _extents(a)
    tb, lo_b, hi_b = _extents(b)
    used = np.zeros(len(b), dtype=bool)
    b_by_log: dict[str, list[int]] = {}
    for j, sha in enumerate(b["log_sha256"]):
        b_by_log.setdefault(str(sha), []).append(j)
    candidates = {sha: np.array(js, dtype=np.int64) for sha, js in b_by_log.items()}
    pairs: list[tuple[int, int]] = []
    for i, sha in enumerate(a["log_sha256"]):
        js = candidates.get(str(sha))
        if js is None:
            continue
        match = ~used[js] & (
            ((lo_b[js] <= ta[i]) & (ta[i] <= hi_b[js])) | ((lo_a[i] <= tb[js]) & (tb[js] <= hi_a[i]))
        )
        if match.any():
            j = int(js[np.argmax(match)])
            pairs.append((i, j))
            used[j] = True
    return pairs


def agreement(labels: pd.DataFrame, set_a: str, set_b: str) -> Agreement:
    """Sign agreement and RMS angle difference of two label sets over the scans both label.

    Args:
        labels: Current labels with both sets (``LabelStore.labels(sha)`` or of every log).
        set_a: The first label set.
        set_b: The second label set.
    """
    a = labels[labels["label_set"] == set_a].reset_index(drop=True)
    b = labels[labels["label_set"] == set_b].reset_index(drop=True)
    pairs = pair_labels(a, b)
    i = np.array([p[0] for p in pairs], dtype=np.int64)
    j = np.array([p[1] for p in pairs], dtype=np.int64)
    kind_a, kind_b = a["kind"].to_numpy(dtype=object)[i], b["kind"].to_numpy(dtype=object)[j]
    sign_a, sign_b = _signs(a)[i], _signs(b)[j]
    signed = (sign_a != 0) & (sign_b != 0)
    both_angles = (kind_a == "pipe_angle") & (kind_b == "pipe_angle")
    diffs = (
        a["pipe_angle_rad"].to_numpy(dtype=np.float64)[i] - b["pipe_angle_rad"].to_numpy(dtype=np.float64)[j]
    )[both_angles]
    rms = math.sqrt(float(np.mean(np.square(diffs)))) if diffs.size else math.nan
    return Agreement(
        set_a,
        set_b,
        len(pairs),
        int(signed.sum()),
        int((signed & (sign_a == sign_b)).sum()),
        int(diffs.size),
        rms,
        int((kind_a != kind_b).sum()),
    )

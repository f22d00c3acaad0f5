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

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["Agreement", "agreement", "counts", "pair_labels"]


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


def _sign(kind: object, angle: float, side: object) -> int:
    if kind == "pipe_angle" and math.isfinite(angle):
        return int(np.sign(angle))
    if kind == "side_only":
        return {"left": -1, "right": 1}.get(str(side), 0)
    return 0


def pair_labels(a: pd.DataFrame, b: pd.DataFrame) -> list[tuple[int, int]]:
    """Positions ``(i, j)`` of labels of ``a`` and ``b`` on the same log and scan.

    Each label of ``a`` pairs with at most one of ``b`` (the first that matches, in time order).
    """
    import pandas as pd  # noqa: PLC0415

    pairs: list[tuple[int, int]] = []
    used: set[int] = set()
    b_by_log: dict[str, list[int]] = {}
    for j, sha in enumerate(b["log_sha256"]):
        b_by_log.setdefault(str(sha), []).append(j)

    def extent(frame: pd.DataFrame, i: int) -> tuple[int, int]:
        start, end = frame["t_start_ns"].iloc[i], frame["t_end_ns"].iloc[i]
        t = int(frame["t_ns"].iloc[i])
        if pd.isna(start) or pd.isna(end):
            return t, t
        return int(start), int(end)

    for i, sha in enumerate(a["log_sha256"]):
        ta = int(a["t_ns"].iloc[i])
        lo_a, hi_a = extent(a, i)
        for j in b_by_log.get(str(sha), []):
            if j in used:
                continue
            tb = int(b["t_ns"].iloc[j])
            lo_b, hi_b = extent(b, j)
            if lo_b <= ta <= hi_b or lo_a <= tb <= hi_a:
                pairs.append((i, j))
                used.add(j)
                break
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
    signed = same = mismatch = 0
    diffs: list[float] = []
    for i, j in pairs:
        ka, kb = a["kind"].iloc[i], b["kind"].iloc[j]
        angle_a, angle_b = float(a["pipe_angle_rad"].iloc[i]), float(b["pipe_angle_rad"].iloc[j])
        sa = _sign(ka, angle_a, a["side"].iloc[i])
        sb = _sign(kb, angle_b, b["side"].iloc[j])
        mismatch += ka != kb
        if sa and sb:
            signed += 1
            same += sa == sb
        if ka == kb == "pipe_angle":
            diffs.append(angle_a - angle_b)
    rms = math.sqrt(float(np.mean(np.square(diffs)))) if diffs else math.nan
    return Agreement(set_a, set_b, len(pairs), signed, same, len(diffs), rms, mismatch)

"""Scoring the candidates against labels: folds, the board, nested cross-validation, the choice."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from sonarlab.criterion import DEFAULT_ALPHA
from sonarlab.divergences import DIVERGENCES
from sonarlab.errors import ConfigError
from sonarlab.evaluate import evaluate, wilson_interval
from sonarlab.quantize import QUANTIZER_KINDS
from sonarlab.tune.candidates import Candidates, candidates
from sonarlab.tune.result import CommitteeMember, Estimate, FoldKind, TuneResult
from sonarlab.tune.space import Configuration, SearchSpace

if TYPE_CHECKING:
    import pandas as pd

    from sonarlab.io.base import Log

__all__ = ["select", "tune"]

IntArray = npt.NDArray[np.int64]


def _rank_keys(configs: Sequence[Configuration]) -> list[IntArray]:
    """Tie-breaking keys, most important first: the default, then simpler configurations."""
    halves = sorted({c.half_angle_deg for c in configs if c.half_angle_deg is not None}, reverse=True)
    ha_rank: dict[float | None, int] = {None: 0, **{h: i + 1 for i, h in enumerate(halves)}}
    return [
        np.array([not c.is_default for c in configs], dtype=np.int64),
        np.array([len(c.features) for c in configs], dtype=np.int64),
        np.array([c.n_symbols for c in configs], dtype=np.int64),
        np.array([DIVERGENCES.index(c.divergence) for c in configs], dtype=np.int64),
        np.array(
            [(QUANTIZER_KINDS.index(c.quantizer) + 1) % len(QUANTIZER_KINDS) for c in configs], dtype=np.int64
        ),
        np.array([ha_rank[c.half_angle_deg] for c in configs], dtype=np.int64),
        np.arange(len(configs), dtype=np.int64),
    ]


def _order(n_correct: IntArray, keys: list[IntArray]) -> IntArray:
    """Configurations by decreasing ``n_correct``, ties by ``keys`` (all over the same scans)."""
    return np.lexsort([*reversed(keys), -n_correct]).astype(np.int64)


def select(
    cands: Candidates,
    labels: pd.DataFrame,
    *,
    label_set: str | None = None,
    n_folds: int = 5,
    dead_band_rad: float = 0.0,
    committee_size: int = 5,
) -> TuneResult:
    """Score the candidates against labels: folds, the board, nested cross-validation, the choice.

    Args:
        cands: From :func:`candidates`.
        labels: Current labels of the logs, as from ``LabelStore.labels(None)``: columns
            ``log_sha256``, ``t_ns``, ``kind``, ``pipe_angle_rad``, ``side`` (and ``label_set``,
            ``revision`` when present). Labels of other logs are ignored.
        label_set: The label set to use; None: the only one the labels hold for these logs.
        n_folds: Blocks of time when fewer than three logs are labelled (>= 2).
        dead_band_rad: Pipe angles within this of the sonar axis give no side (radians).
        committee_size: Leading configurations kept with their models (>= 1).

    Returns:
        The :class:`TuneResult`.

    Raises:
        ConfigError: fewer than two labelled scans with a side, several label sets and none
            chosen (the message lists them), a label set the labels do not hold, or a bad option.
    """
    import pandas as pd  # noqa: PLC0415

    for name, value, least in (("n_folds", n_folds, 2), ("committee_size", committee_size, 1)):
        if isinstance(value, bool) or not isinstance(value, int) or value < least:
            raise ConfigError(f"{name} must be an integer >= {least}, got {value!r}")
    if "log_sha256" not in labels.columns:
        raise ConfigError("the labels lack a log_sha256 column", hint="pass LabelStore.labels(None)")
    shas = {cl.sha256 for cl in cands.logs}
    ours = labels[labels["log_sha256"].isin(shas)]
    if "label_set" in ours.columns:
        sets = sorted({str(s) for s in ours["label_set"].dropna()})
        if label_set is None and len(sets) > 1:
            raise ConfigError(
                f"the logs' labels are in {len(sets)} label sets ({', '.join(sets)})",
                hint="choose one with label_set= (on the command line: --label-set NAME)",
            )
        if label_set is not None and label_set not in sets:
            raise ConfigError(
                f"no labels of these logs in label set {label_set!r}"
                + (f"; their label sets are {', '.join(sets)}" if sets else ""),
                hint="choose a label set the logs are labelled in",
            )
    # The scored scans ("units"): labels giving a side, joined as evaluate joins them.
    unit_log: list[IntArray] = []
    unit_t: list[IntArray] = []
    unit_side: list[IntArray] = []
    n_unmatched = 0
    for k, cl in enumerate(cands.logs):
        mine = ours[ours["log_sha256"] == cl.sha256]
        if not len(mine):
            continue
        ref = cl.scans[None]
        frame = pd.DataFrame(
            {"scan_index": ref.index, "t_start_ns": ref.t_start_ns, "t_end_ns": ref.t_end_ns, "eps": 1.0}
        )
        frame.attrs["log_sha256"] = cl.sha256
        ev = evaluate(frame, mine, label_set=label_set, dead_band_rad=dead_band_rad)
        n_unmatched += len(ev.unmatched)
        joined = ev.joined[ev.joined["side_sign"] != 0]
        unit_log.append(np.full(len(joined), k, np.int64))
        unit_t.append(joined["label_t_ns"].to_numpy(np.int64))
        unit_side.append(joined["side_sign"].to_numpy(np.int64))
    log_of = np.concatenate(unit_log) if unit_log else np.zeros(0, np.int64)
    t_of = np.concatenate(unit_t) if unit_t else np.zeros(0, np.int64)
    side = np.concatenate(unit_side) if unit_side else np.zeros(0, np.int64)
    if side.size < 2:
        raise ConfigError(
            f"tune needs at least 2 labelled scans whose label gives a side; these logs have {side.size}",
            hint="label more scans (sonarlab label annotate, or label queue for the order)",
        )
    fold, fold_kind, fold_names = _folds(log_of, t_of, n_folds, [Path(cl.path).name for cl in cands.logs])
    n_fold = len(fold_names)

    configs = cands.configurations
    correct = np.zeros((len(configs), side.size), dtype=bool)
    no_eps = np.zeros(len(configs), dtype=np.int64)
    for k in np.unique(log_of).tolist():
        at = log_of == k
        for i in range(len(configs)):
            e = cands.eps(i, k, t_of[at])
            good = np.isfinite(e) & (e != 0)
            no_eps[i] += int((~good).sum())
            correct[i, at] = good & (np.sign(np.where(good, e, 0.0)).astype(np.int64) == side[at])
    onehot = np.zeros((side.size, n_fold), dtype=np.int64)
    onehot[np.arange(side.size), fold] = 1
    per_fold = correct.astype(np.int64) @ onehot  # (configs, folds)
    fold_n = onehot.sum(axis=0)
    total = per_fold.sum(axis=1)
    keys = _rank_keys(configs)
    order = _order(total, keys)

    nested_rows = []
    nested_k = 0
    for f in range(n_fold):
        best = int(_order(total - per_fold[:, f], keys)[0])
        inner_n = int(side.size - fold_n[f])
        nested_k += int(per_fold[best, f])
        nested_rows.append(
            {
                "fold": f,
                "name": fold_names[f],
                "chosen": configs[best].name,
                "inner_agreement": float((total[best] - per_fold[best, f]) / inner_n),
                "n_correct": int(per_fold[best, f]),
                "n_scored": int(fold_n[f]),
            }
        )
    n = int(side.size)
    board_rows = []
    with np.errstate(divide="ignore", invalid="ignore"):
        fold_agreement = per_fold / fold_n[None, :]
    for rank, i in enumerate(order.tolist(), start=1):
        c = configs[i]
        low, high = wilson_interval(int(total[i]), n)
        row: dict[str, Any] = {
            "rank": rank,
            "configuration": c.name,
            "features": "+".join(c.features),
            "quantizer": c.quantizer,
            "n_symbols": c.n_symbols,
            "divergence": c.divergence,
            "half_angle_deg": math.nan if c.half_angle_deg is None else c.half_angle_deg,
            "n_correct": int(total[i]),
            "n_scored": n,
            "agreement": float(total[i] / n),
            "ci_low": low,
            "ci_high": high,
            "n_no_eps": int(no_eps[i]),
            "fold_min": float(fold_agreement[i].min()),
            "fold_max": float(fold_agreement[i].max()),
            "default": c.is_default,
        }
        for f in range(n_fold):
            row[f"fold{f}_correct"] = int(per_fold[i, f])
            row[f"fold{f}_scored"] = int(fold_n[f])
        board_rows.append(row)
    board = pd.DataFrame(board_rows)
    folds = pd.DataFrame(
        [
            {
                "fold": f,
                "name": fold_names[f],
                "log_sha256": cands.logs[int(log_of[fold == f][0])].sha256 if fold_kind == "log" else None,
                "n_scored": int(fold_n[f]),
                "t_first_ns": int(t_of[fold == f].min()),
                "t_last_ns": int(t_of[fold == f].max()),
            }
            for f in range(n_fold)
        ]
    )
    units = pd.DataFrame(
        {
            "log_sha256": [cands.logs[int(k)].sha256 for k in log_of],
            "t_ns": t_of,
            "side_sign": side,
            "fold": fold,
        }
    )
    chosen_i = int(order[0])
    committee = tuple(
        CommitteeMember(configs[int(i)], cands.models[int(i)]) for i in order[:committee_size].tolist()
    )
    settings = {
        "space": cands.space.to_dict(),
        "space_size": cands.space_size,
        "budget": cands.budget,
        "seed": cands.seed,
        "n_configurations": len(configs),
        "n_folds_asked": n_folds,
        "dead_band_rad": float(dead_band_rad),
        "label_set": label_set,
        "committee_size": committee_size,
        "no_eps": "miss",
        "n_unmatched_labels": n_unmatched,
        "bottom": dict(cands.bottom),
        "logs": [
            {"sha256": cl.sha256, "path": cl.path, "n_scored": int((log_of == k).sum())}
            for k, cl in enumerate(cands.logs)
        ],
    }
    draft = TuneResult(
        board=board,
        folds=folds,
        nested_folds=pd.DataFrame(nested_rows),
        board_max=Estimate(int(total[chosen_i]), n),
        nested=Estimate(nested_k, n),
        chosen=configs[chosen_i],
        model=cands.models[chosen_i],
        committee=committee,
        units=units,
        fold_kind=fold_kind,
        settings=settings,
    )
    base = cands.models[chosen_i]
    model = replace(base, provenance=replace(base.provenance, tuning=draft.to_dict()))
    return replace(draft, model=model)


def _folds(
    log_of: IntArray, t_of: IntArray, n_folds: int, names: Sequence[str]
) -> tuple[IntArray, FoldKind, list[str]]:
    """Fold of each scored scan: one per labelled log from three on, else blocks of time."""
    logs = np.unique(log_of)
    if logs.size >= 3:
        fold = np.searchsorted(logs, log_of).astype(np.int64)
        return fold, "log", [names[int(k)] for k in logs]
    fold = np.zeros(log_of.size, np.int64)
    for k in logs.tolist():
        at = np.flatnonzero(log_of == k)
        rank = np.empty(at.size, np.int64)
        rank[np.argsort(t_of[at], kind="stable")] = np.arange(at.size)
        fold[at] = rank * n_folds // at.size
    used = np.unique(fold)
    fold = np.searchsorted(used, fold).astype(np.int64)
    return fold, "time", [f"time block {int(j) + 1} of {n_folds}" for j in used]


def tune(
    logs: Sequence[Log],
    labels: pd.DataFrame,
    bottom: Log,
    *,
    bottom_scans: tuple[int | None, int | None] | None = None,
    bottom_start_ns: int | None = None,
    bottom_stop_ns: int | None = None,
    label_set: str | None = None,
    space: SearchSpace | None = None,
    budget: int = 200,
    seed: int = 0,
    n_folds: int = 5,
    dead_band_rad: float = 0.0,
    committee_size: int = 5,
    alpha: float = DEFAULT_ALPHA,
    progress: bool = False,
) -> TuneResult:
    """Tune the criterion to labelled logs: :func:`candidates`, then :func:`select`.

    Args:
        logs: The labelled logs.
        labels: Their labels (``LabelStore.labels(None)``; see :func:`select`).
        bottom: A log of seabed without the pipe, for p1 (see :func:`candidates`).
        bottom_scans: As for :func:`candidates`.
        bottom_start_ns: As for :func:`candidates`.
        bottom_stop_ns: As for :func:`candidates`.
        label_set: As for :func:`select`.
        space: As for :func:`candidates`.
        budget: As for :func:`candidates`.
        seed: As for :func:`candidates`.
        n_folds: As for :func:`select`.
        dead_band_rad: As for :func:`select`.
        committee_size: As for :func:`select`.
        alpha: As for :func:`candidates`.
        progress: As for :func:`candidates`.

    Returns:
        The :class:`TuneResult`; ``result.save(path)`` writes the chosen model.

    Raises:
        ConfigError: as for :func:`candidates` and :func:`select`.
        ModelError: the bottom stretch holds no pings.

    Example:
        >>> result = sl.tune(logs, store.labels(None), sl.open_log("bottom.mcap"))  # doctest: +SKIP
        >>> print(result.headline())  # doctest: +SKIP
    """
    cands = candidates(
        logs,
        bottom,
        bottom_scans=bottom_scans,
        bottom_start_ns=bottom_start_ns,
        bottom_stop_ns=bottom_stop_ns,
        space=space,
        budget=budget,
        seed=seed,
        alpha=alpha,
        progress=progress,
    )
    return select(
        cands,
        labels,
        label_set=label_set,
        n_folds=n_folds,
        dead_band_rad=dead_band_rad,
        committee_size=committee_size,
    )

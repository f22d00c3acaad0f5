from __future__ import annotations

import math
from pathlib import Path

from sonarlab.labels import LabelStore
from sonarlab.labels.stats import agreement, counts, pair_labels

SHA = "ab" * 32


def test_counts_and_agreement(tmp_path: Path) -> None:
    with LabelStore(tmp_path / "labels.db") as store:
        # Scan bounds as the annotator stores them; set b labels by time alone.
        for i, angle in enumerate([0.10, -0.20, 0.05, 0.30]):
            store.add(
                SHA,
                i * 100 + 50,
                pipe_angle_rad=angle,
                t_start_ns=i * 100,
                t_end_ns=i * 100 + 99,
                label_set="a",
                annotator="x",
            )
        store.add(
            SHA, 4 * 100 + 50, kind="absent", t_start_ns=400, t_end_ns=499, label_set="a", annotator="y"
        )
        store.add(SHA, 10, pipe_angle_rad=0.14, label_set="b")  # scan 0, same sign
        store.add(SHA, 120, pipe_angle_rad=0.10, label_set="b")  # scan 1, opposite sign
        store.add(SHA, 260, side="center", label_set="b")  # scan 2, no sign
        store.add(SHA, 399, side="right", label_set="b")  # scan 3, same sign, no angle
        store.add(SHA, 450, pipe_angle_rad=0.2, label_set="b")  # scan 4: absent vs angle
        store.add(SHA, 900, side="left", label_set="b")  # labelled in b only
        labels = store.labels(SHA)
    table = counts(labels)
    a_x = table[(table["label_set"] == "a") & (table["annotator"] == "x")].iloc[0]
    assert (a_x["n_labels"], a_x["pipe_angle"], a_x["absent"]) == (4, 4, 0)
    assert table["n_labels"].sum() == 11
    result = agreement(labels, "a", "b")
    assert result.n_pairs == 5
    assert (result.n_signed, result.n_same_sign) == (3, 2)
    assert math.isclose(result.sign_agreement, 2 / 3)
    assert result.n_angles == 2
    assert math.isclose(result.rms_angle_diff_rad, math.sqrt((0.04**2 + 0.30**2) / 2))
    assert result.n_kind_mismatch == 3
    assert agreement(labels, "a", "nothing").n_pairs == 0
    assert math.isnan(agreement(labels, "a", "nothing").sign_agreement)


def test_counts_of_no_labels(tmp_path: Path) -> None:
    with LabelStore(tmp_path / "labels.db") as store:
        table = counts(store.labels(None))
    assert table.empty
    assert list(table.columns)[:4] == ["log_sha256", "label_set", "annotator", "n_labels"]


def test_pairs_match_by_bounds_either_way_per_log_and_use_each_label_once(tmp_path: Path) -> None:
    other = "cd" * 32
    with LabelStore(tmp_path / "labels.db") as store:
        store.add(SHA, 150, side="left", t_start_ns=100, t_end_ns=199, label_set="a")  # a0
        store.add(SHA, 300, side="left", label_set="a")  # a1: no bounds
        store.add(SHA, 500, side="left", label_set="a")  # a2: nothing in b
        store.add(other, 150, side="left", label_set="a")  # a3: another log
        store.add(SHA, 120, side="right", label_set="b")  # b0: inside a0's bounds
        store.add(SHA, 170, side="right", label_set="b")  # b1: inside a0's too, a0 is taken
        store.add(SHA, 320, side="right", t_start_ns=250, t_end_ns=350, label_set="b")  # b2: holds a1
        store.add(other, 151, side="right", label_set="b")  # b3: same time only on the same log
        store.add(other, 150, side="right", label_set="b")  # b4: a3's time, on its log
        labels = store.labels(None)
    a = labels[labels["label_set"] == "a"].reset_index(drop=True)
    b = labels[labels["label_set"] == "b"].reset_index(drop=True)
    a_times = list(zip(a["log_sha256"], a["t_ns"], strict=True))
    b_times = list(zip(b["log_sha256"], b["t_ns"], strict=True))
    pairs = [(a_times[i], b_times[j]) for i, j in pair_labels(a, b)]
    assert pairs == [((SHA, 150), (SHA, 120)), ((SHA, 300), (SHA, 320)), ((other, 150), (other, 150))]
    assert pair_labels(a, b.iloc[:0]) == []

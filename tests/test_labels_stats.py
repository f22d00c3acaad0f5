from __future__ import annotations

import math
from pathlib import Path

from sonarlab.labels import LabelStore
from sonarlab.labels.stats import agreement, counts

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

"""sonarlab.labels.queue: the tuning and evaluation orders, the queue file, what evaluate uses."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import sonarlab as sl
from sonarlab.errors import ConfigError
from sonarlab.labels.queue import (
    QUEUE_COLUMNS,
    committee_order,
    evaluation_queue,
    queue_sample,
    read_queue,
    stratified_order,
    tuning_queue,
    write_queue,
)
from sonarlab.tune import SearchSpace, TuneResult, tune
from tests.tune_data import T0, synthetic_log

SHA = "ab" * 32


# -- the orders -------------------------------------------------------------------------------


def test_committee_disagreement_and_ambiguity() -> None:
    eps = np.array(
        [
            [1.0, 1.0, -1.0, np.nan, 1.0, 1.0],
            [1.0, -1.0, -1.0, np.nan, 1.0, 1.0],
            [1.0, 1.0, -1.0, 1.0, 1.0, 1.0],
            [1.0, -1.0, 1.0, -1.0, 1.0, 1.0],
        ]
    )
    low = np.array([0.5, -1.0, -1.0, -2.0, -0.1, np.nan])
    high = np.array([1.5, 1.0, 3.0, 0.0, 2.0, np.nan])
    order, dis, amb = committee_order(eps, low, high)
    assert dis.tolist() == pytest.approx([0.0, 1.0, 0.5, 1.0, 0.0, 0.0])
    # 0 at the centre of [-1, 1]: 1; [-1, 3]: centre 1, half-width 2: 1/1.5; excludes 0: < 1/2
    assert amb[1] == 1.0
    assert amb[2] == pytest.approx(1 / 1.5)
    assert amb[0] == pytest.approx(1 / 3)
    assert amb[3] == pytest.approx(0.5)  # 0 on the interval's edge
    assert amb[5] == 0.0  # no interval
    assert order.tolist() == [1, 3, 2, 4, 0, 5]


@given(
    st.integers(1, 6).flatmap(
        lambda k: st.lists(
            st.tuples(
                st.lists(st.sampled_from([-1.0, 1.0, 0.0, math.nan]), min_size=k, max_size=k),
                st.floats(-5, 5),
                st.floats(0, 5),
            ),
            min_size=1,
            max_size=30,
        )
    )
)
@settings(max_examples=60, deadline=None)
def test_the_tuning_order_is_by_disagreement_then_ambiguity(
    scans: list[tuple[list[float], float, float]],
) -> None:
    eps = np.array([s[0] for s in scans]).T
    mid = np.array([s[1] for s in scans])
    half = np.array([s[2] for s in scans])
    order, dis, amb = committee_order(eps, mid - half, mid + half)
    assert sorted(order.tolist()) == list(range(len(scans)))
    assert ((dis >= 0) & (dis <= 1)).all()
    assert ((amb >= 0) & (amb <= 1)).all()
    key = list(zip(-dis[order], -amb[order], strict=True))
    assert key == sorted(key)
    straddles = ((mid - half < 0) & (mid + half > 0)) | ((mid == 0) & (half == 0))  # [0, 0]: no sign
    assert ((amb > 0.5) == straddles).all()


@given(st.integers(0, 60), st.integers(1, 12), st.integers(0, 2**32 - 1))
@settings(max_examples=80, deadline=None)
def test_every_prefix_of_the_evaluation_order_is_stratified(n: int, strata: int, seed: int) -> None:
    order, stratum = stratified_order(n, strata, np.random.default_rng(seed))
    assert sorted(order.tolist()) == list(range(n))
    k = max(1, min(strata, n))
    for m in range(1, n // k + 1):
        counts = np.bincount(stratum[order[: m * k]], minlength=k)
        assert (counts >= m - 1).all()
        sizes = np.bincount(stratum, minlength=k)
        assert (counts == np.minimum(m, sizes)).all() or sizes.min() < m


def test_the_evaluation_order_is_uniform() -> None:
    n, strata, runs = 12, 3, 3000
    position = np.zeros((runs, n))
    for r in range(runs):
        order, _ = stratified_order(n, strata, np.random.default_rng(r))
        position[r, order] = np.arange(n)
    mean = position.mean(axis=0)
    # every scan's mean place in the queue is the middle, (n - 1) / 2, within 4 standard errors
    se = np.sqrt((n * n - 1) / 12 / runs)
    assert np.all(np.abs(mean - (n - 1) / 2) < 4 * se)
    first = np.bincount(position.argmin(axis=1).astype(np.int64), minlength=n) / runs
    assert np.all(np.abs(first - 1 / n) < 0.03)


# -- queues of a log --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tuned(tmp_path_factory: pytest.TempPathFactory) -> tuple[sl.Log, TuneResult, list[sl.Log]]:
    root = tmp_path_factory.mktemp("queue")
    bottom = sl.open_log(synthetic_log(30, seed=50, pipe=False).write(root / "bottom.mcap"))
    dives = []
    labels = []
    for s in (1, 2):
        made = synthetic_log(60, seed=s, t0=T0 + s * 10**12)
        log = sl.open_log(made.write(root / f"dive{s}.mcap"))
        dives.append(log)
        frame = made.labels().iloc[::3]  # a third of the scans labelled
        labels.append(
            frame.assign(
                log_sha256=log.sha256(),
                kind="pipe_angle",
                pipe_angle_rad=np.radians(frame["pipe_angle_deg"]),
                side=np.where(frame["pipe_angle_deg"] > 0, "right", "left"),
                label_set="first",
            )
        )
    space = SearchSpace(max_features=2, quantizers=("vq",), symbols=(4, 8), divergences=("kl", "js"))
    result = tune(dives, pd.concat(labels, ignore_index=True), bottom, space=space, budget=60)
    return bottom, result, dives


def test_a_tuning_queue_leaves_labelled_scans_out_and_puts_the_committee_split_first(
    tuned: tuple[sl.Log, TuneResult, list[sl.Log]],
) -> None:
    _, result, dives = tuned
    log = dives[0]
    labels = pd.DataFrame({"log_sha256": log.sha256(), "t_ns": result.units["t_ns"]})
    queue = tuning_queue(log, result.model, committee=result.committee, labels=labels)
    assert tuple(queue.columns[: len(QUEUE_COLUMNS)]) == QUEUE_COLUMNS
    assert queue["rank"].tolist() == list(range(1, len(queue) + 1))
    assert (queue["purpose"] == "tuning").all()
    n_scans = len(sl.replay(log, result.model))
    n_labelled = int((result.units["log_sha256"] == log.sha256()).sum())
    assert len(queue) == n_scans - n_labelled
    # no queued scan holds a label
    for t in result.units["t_ns"]:
        assert not ((queue["t_start_ns"] <= t) & (queue["t_end_ns"] >= t)).any()
    assert (queue["t_start_ns"] <= queue["t_ns"]).all()
    assert (queue["t_ns"] <= queue["t_end_ns"]).all()
    dis = queue["disagreement"].to_numpy()
    assert (np.diff(dis) <= 0).all()
    # the votes are the committee's signs, replayed independently
    votes = np.zeros(len(queue))
    for member in result.committee:
        res = sl.replay(log, member.model, half_angle_rad=member.configuration.half_angle_rad)
        where = np.searchsorted(res["t_start_ns"].to_numpy(), queue["t_ns"].to_numpy(), side="right") - 1
        votes += np.sign(res["eps"].to_numpy()[where])
    right = queue["votes_right"].to_numpy()
    left = queue["votes_left"].to_numpy()
    assert (right - left == votes).all()
    assert (right + left == len(result.committee)).all()
    assert np.allclose(dis, 1 - np.abs(right - left) / (right + left))


def test_without_a_committee_the_bootstrap_alone_ranks(
    tuned: tuple[sl.Log, TuneResult, list[sl.Log]],
) -> None:
    _, result, dives = tuned
    queue = tuning_queue(dives[1], result.model, bootstrap=50)
    assert (queue["disagreement"] == 0).all()
    assert (np.diff(queue["ambiguity"].to_numpy()) <= 0).all()
    straddles = (queue["eps_low"] < 0) & (queue["eps_high"] > 0)
    assert straddles.iloc[: int(straddles.sum())].all()
    with pytest.raises(ConfigError, match="bootstrap of >= 1 replicates"):
        tuning_queue(dives[1], result.model, bootstrap=0)


def test_an_evaluation_queue_holds_every_scan_in_a_seeded_order(
    tuned: tuple[sl.Log, TuneResult, list[sl.Log]], tmp_path: Path
) -> None:
    _, result, dives = tuned
    labels = pd.DataFrame({"log_sha256": result.units["log_sha256"], "t_ns": result.units["t_ns"]})
    queue = evaluation_queue(dives, labels=labels, strata=4, seed=3)
    scans = sum(len(list(sl.assemble_scans(d.pings()))) for d in dives)
    assert len(queue) == scans
    assert (queue["purpose"] == "evaluation").all()
    assert queue["score"].isna().all()
    assert int(queue["labelled"].sum()) == len(result.units)
    assert set(queue["stratum"].iloc[:4]) == {0, 1, 2, 3}
    again = evaluation_queue(dives, labels=labels, strata=4, seed=3)
    pd.testing.assert_frame_equal(queue, again)
    assert not evaluation_queue(dives, strata=4, seed=4)["t_ns"].equals(queue["t_ns"])
    write_queue(queue, tmp_path / "q.csv")
    back = read_queue(tmp_path / "q.csv")
    assert back["t_ns"].tolist() == queue["t_ns"].tolist()
    assert back.attrs["sha256"] and back.attrs["path"].endswith("q.csv")
    with pytest.raises(ConfigError, match="strata must be an integer >= 1"):
        evaluation_queue(dives, strata=0)


# -- the queue file ---------------------------------------------------------------------------


def _queue(n: int = 6, purpose: str = "evaluation") -> pd.DataFrame:
    start = T0 + np.arange(n, dtype=np.int64) * 1_000_000_000
    return pd.DataFrame(
        {
            "rank": np.arange(1, n + 1),
            "purpose": purpose,
            "log_sha256": SHA,
            "t_ns": start + 400_000_000,
            "scan_index": np.arange(n),
            "score": math.nan,
            "t_start_ns": start,
            "t_end_ns": start + 900_000_000,
            "labelled": False,
        }
    )


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda q: q.drop(columns=["t_ns"]), r"q\.csv:1: not a label queue: no column\(s\) t_ns"),
        (
            lambda q: q.assign(purpose=["tuning"] + ["evaluation"] * 5),
            r"q\.csv:3: purpose 'evaluation' differs",
        ),
        (
            lambda q: q.assign(purpose="training"),
            r"q\.csv:2: purpose 'training' is not one of tuning, evaluation",
        ),
        (lambda q: q.assign(rank=[1, 2, 4, 3, 5, 6]), r"q\.csv:4: rank 4 where 3 was expected"),
        (lambda q: q.assign(log_sha256=[SHA] * 5 + ["abc"]), r"q\.csv:7: log_sha256 'abc' is not a SHA-256"),
        (lambda q: q.assign(t_ns=q["t_ns"].astype(object).where(q.index != 1, "soon")), r"q\.csv:3: t_ns"),
    ],
)
def test_a_bad_queue_file_is_named_by_line(edit: object, match: str, tmp_path: Path) -> None:
    edit(_queue()).to_csv(tmp_path / "q.csv", index=False)  # type: ignore[operator]
    with pytest.raises(ConfigError, match=match):
        read_queue(tmp_path / "q.csv")


def _labels(rows: list[int], queue: pd.DataFrame) -> pd.DataFrame:
    return pd.DataFrame({"log_sha256": SHA, "t_ns": queue["t_start_ns"].iloc[rows].to_numpy() + 10})


def test_an_evaluation_uses_the_labelled_prefix_of_an_evaluation_queue() -> None:
    queue = _queue(8).assign(labelled=[False, True, False, False, False, False, True, False])
    # labelled since: rows 0, 2, 4 (row 3 skipped); before: rows 1 and 6
    used, sample = queue_sample(queue, _labels([0, 1, 2, 4, 6], queue))
    assert sample.prefix == 5
    assert sample.n_used == 4  # rows 0, 1, 2, 4
    assert sample.n_gaps == 1  # row 3
    assert sample.n_outside == 1  # row 6's label, past the prefix
    assert sample.unbiased
    assert sorted(used["t_ns"]) == sorted(queue["t_start_ns"].iloc[[0, 1, 2, 4]] + 10)
    assert "the first 5 of 8 rows, 4 labelled, 1 skipped; 1 labels outside it left out" in sample.describe()
    # nothing labelled since the queue was made: the prefix runs to the first unlabelled row
    _, none_new = queue_sample(queue, _labels([1, 6], queue))
    assert none_new.prefix == 0
    assert none_new.n_used == 0


def test_a_tuning_queue_keeps_every_label_and_says_it_is_biased() -> None:
    queue = _queue(5, "tuning")
    labels = pd.concat([_labels([0, 3], queue), pd.DataFrame({"log_sha256": [SHA], "t_ns": [T0 - 5]})])
    used, sample = queue_sample(queue, labels)
    assert len(used) == 3
    assert not sample.unbiased
    assert sample.n_labelled == 2
    assert "not the log's" in sample.describe()
    assert sample.to_dict()["purpose"] == "tuning"
    with pytest.raises(ConfigError, match="no scan of log cdcdcdcdcdcd"):
        queue_sample(queue, labels, log_sha256="cd" * 32)
    with pytest.raises(ConfigError, match=r"lacks column\(s\) t_start_ns, t_end_ns"):
        queue_sample(queue.drop(columns=["t_start_ns", "t_end_ns"]), labels)

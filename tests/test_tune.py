"""sonarlab.tune: the search space, the protocol (folds, board, nested CV) and its honesty."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import sonarlab as sl
from sonarlab.errors import ConfigError, ModelError
from sonarlab.tune import (
    DEFAULT_CONFIGURATION,
    Candidates,
    Configuration,
    SearchSpace,
    TuneResult,
    candidates,
    select,
)
from sonarlab.tune.space import sample
from tests.tune_data import T0, synthetic_log

N_SCANS = 120
ONE_OR_TWO = SearchSpace(
    min_features=1, max_features=2, quantizers=("vq",), symbols=(8,), divergences=("kl",)
)


@dataclass(frozen=True)
class World:
    """A bottom pass and three dives whose pipe differs from the seabed in `decay` only."""

    bottom: Path
    dives: tuple[Path, ...]
    pipe_angle_rad: tuple[np.ndarray, ...]
    scan_t_ns: tuple[np.ndarray, ...]

    def logs(self, n: int | None = None) -> list[sl.Log]:
        return [sl.open_log(p) for p in self.dives[:n]]

    def labels(
        self, n: int | None = None, *, shuffle: int | None = None, label_set: str = "truth"
    ) -> pd.DataFrame:
        rng = None if shuffle is None else np.random.default_rng(shuffle)
        rows: list[dict[str, object]] = []
        for path, angles, times in list(zip(self.dives, self.pipe_angle_rad, self.scan_t_ns, strict=True))[
            :n
        ]:
            sha = sl.open_log(path).sha256()
            signs = np.ones(angles.size) if rng is None else rng.choice([-1.0, 1.0], size=angles.size)
            for t, a in zip(times, angles * signs, strict=True):
                rows.append(
                    {
                        "revision": len(rows) + 1,
                        "log_sha256": sha,
                        "t_ns": int(t),
                        "kind": "pipe_angle",
                        "pipe_angle_rad": float(a),
                        "side": "right" if a > 0 else "left",
                        "label_set": label_set,
                    }
                )
        return pd.DataFrame(rows)


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> World:
    root = tmp_path_factory.mktemp("tune")
    bottom = synthetic_log(40, seed=100, pipe=False).write(root / "bottom.mcap")
    dives = [synthetic_log(N_SCANS, seed=s, t0=T0 + s * 10**12) for s in (1, 2, 3)]
    paths = tuple(d.write(root / f"dive{i}.mcap") for i, d in enumerate(dives))
    return World(bottom, paths, tuple(d.pipe_angle_rad for d in dives), tuple(d.scan_t_ns for d in dives))


@pytest.fixture(scope="module")
def one_or_two(world: World) -> Candidates:
    """Every set of one or two features (vq, L = 8, kl, no crop) on the three dives."""
    return candidates(world.logs(), sl.open_log(world.bottom), space=replace_angles(ONE_OR_TWO, (None,)))


def replace_angles(space: SearchSpace, angles: tuple[float | None, ...]) -> SearchSpace:
    from dataclasses import replace

    return replace(space, half_angles_deg=angles)


# -- honesty ----------------------------------------------------------------------------------


def test_tune_picks_a_set_holding_the_one_feature_that_differs(world: World, one_or_two: Candidates) -> None:
    result = select(one_or_two, world.labels())
    assert len(result.board) == 28  # 7 single features and 21 pairs
    assert "decay" in result.chosen.features
    assert result.fold_kind == "log"  # three labelled logs: leave one log out
    assert len(result.folds) == 3
    assert result.better_than_chance
    assert result.nested.interval[0] > 0.75
    # Every set holding decay ranks above every set without it, which are near chance.
    holds = result.board["features"].str.split("+").apply(lambda f: "decay" in f)
    assert holds.iloc[: int(holds.sum())].all()
    without = result.board[~holds]
    assert without["agreement"].max() < 0.66
    assert (without["ci_low"] < 0.5).sum() >= len(without) - 1


def test_on_shuffled_labels_the_nested_estimate_holds_50_percent(world: World) -> None:
    logs = world.logs(2)  # two labelled logs: folds are blocks of time
    space = SearchSpace(
        min_features=1,
        max_features=2,
        quantizers=("vq", "uniform"),
        symbols=(4, 8),
        divergences=("kl", "hellinger"),
        half_angles_deg=(None, 20.0),
    )
    cands = candidates(logs, sl.open_log(world.bottom), space=space, budget=400)
    result = select(cands, world.labels(2, shuffle=7))
    assert result.fold_kind == "time"
    low, high = result.nested.interval
    assert low < 0.5 < high
    assert not result.better_than_chance
    # The board's maximum is the best of many tries on noise: higher than the honest estimate.
    assert result.board_max.agreement > result.nested.agreement
    assert result.board_max.agreement > 0.55
    assert "not to be trusted" in result.headline()


def test_nested_cross_validation_chooses_on_the_other_folds(world: World, one_or_two: Candidates) -> None:
    result = select(one_or_two, world.labels(shuffle=3))
    board = result.board
    total = 0
    for row in result.nested_folds.to_dict(orient="records"):
        f = int(row["fold"])
        inner = (board["n_correct"] - board[f"fold{f}_correct"]) / (
            board["n_scored"] - board[f"fold{f}_scored"]
        )
        chosen = board[board["configuration"] == row["chosen"]].iloc[0]
        assert row["inner_agreement"] == pytest.approx(inner.max())
        assert row["n_correct"] == chosen[f"fold{f}_correct"]
        assert row["n_scored"] == chosen[f"fold{f}_scored"]
        total += int(row["n_correct"])
    assert result.nested.n_correct == total
    assert result.nested.n_scored == result.board_max.n_scored == int(board["n_scored"].iloc[0])
    assert result.board_max.n_correct == board["n_correct"].max() == board["n_correct"].iloc[0]


def test_time_blocks_are_contiguous_per_log(world: World, one_or_two: Candidates) -> None:
    result = select(one_or_two, world.labels(1), n_folds=4)
    units = result.units.sort_values("t_ns")
    assert units["fold"].is_monotonic_increasing
    assert units["fold"].nunique() == 4
    sizes = units["fold"].value_counts()
    assert sizes.max() - sizes.min() <= 1


# -- the chosen model is a normal bottom model --------------------------------------------------


def test_the_chosen_model_is_what_fit_bottom_gives_and_replays_to_its_score(
    world: World, tmp_path: Path
) -> None:
    logs = world.logs(2)
    bottom = sl.open_log(world.bottom)
    space = replace_angles(
        SearchSpace(
            features=("decay", "ewidth", "peak"), max_features=2, symbols=(8, 16), divergences=("kl", "js")
        ),
        (None, 18.0),
    )
    result = sl.tune(
        logs,
        world.labels(2),
        bottom,
        bottom_scans=(2, 30),
        space=space,
        budget=1000,
        seed=4,
        committee_size=6,
    )
    cfg = result.chosen
    again = sl.fit_bottom(
        bottom,
        scans=(2, 30),
        half_angle_rad=cfg.half_angle_rad,
        features=result.model.features,
        quantizer=cfg.quantizer,
        n_symbols=cfg.n_symbols,
        seed=4,
        options=sl.CriterionOptions(divergence=cfg.divergence),
    )
    mine = result.model.to_dict()
    assert mine["provenance"].pop("tuning") is not None
    theirs = again.to_dict()
    assert theirs["provenance"].pop("tuning") is None
    assert mine == theirs
    # Each configuration's board count is what replay + evaluate give with its model.
    assert len(result.committee) == 6
    for member, row in zip(result.committee, result.board.itertuples(), strict=False):
        assert member.configuration.name == row.configuration
        n_correct = 0
        for log in logs:
            res = sl.replay(log, member.model, half_angle_rad=member.configuration.half_angle_rad)
            n_correct += sl.evaluate(res, world.labels(2)).n_correct
        assert n_correct == row.n_correct
    path = tmp_path / "tuned.json"
    result.save(path)
    loaded = sl.BottomModel.load(path)
    assert loaded.to_dict() == result.model.to_dict()


def test_the_record_reads_back(world: World, one_or_two: Candidates, tmp_path: Path) -> None:
    result = select(one_or_two, world.labels(), committee_size=3)
    result.save(tmp_path / "tuned.json")
    back = TuneResult.load(tmp_path / "tuned.json")
    pd.testing.assert_frame_equal(back.board, result.board, check_dtype=False)
    pd.testing.assert_frame_equal(back.units, result.units)
    assert back.chosen == result.chosen
    assert back.nested == result.nested
    assert back.board_max == result.board_max
    assert [m.configuration for m in back.committee] == [m.configuration for m in result.committee]
    assert [m.model.to_dict() for m in back.committee] == [m.model.to_dict() for m in result.committee]
    assert len(back.committee) == 3
    assert back.to_dict() == result.to_dict()
    result.write_board(tmp_path / "board.csv")
    assert len(pd.read_csv(tmp_path / "board.csv")) == len(result.board)
    result.write_board(tmp_path / "board.json")
    assert json.loads((tmp_path / "board.json").read_text())["board"]["columns"][0] == "rank"
    with pytest.raises(ConfigError, match=r"board\.txt: write the leaderboard as \.csv or \.json"):
        result.write_board(tmp_path / "board.txt")


def test_a_model_that_was_not_tuned_is_refused(world: World, tmp_path: Path) -> None:
    sl.fit_bottom(sl.open_log(world.bottom)).save(tmp_path / "plain.json")
    with pytest.raises(ModelError, match=r"plain\.json: this bottom model was not chosen by `sonarlab tune`"):
        TuneResult.load(tmp_path / "plain.json")


# -- the space and the draw -------------------------------------------------------------------


def test_the_default_space() -> None:
    space = replace_angles(SearchSpace(), (None, 15.0, 10.0))
    sets = space.feature_sets()
    assert len(sets) == 7 + 21 + 35
    groups = space.groups()
    # Product bins need two bins per feature: L = 4 over three features is left out, vq keeps it.
    assert not any(q != "vq" and n == 4 and len(fs) == 3 for fs, q, n, _ in groups)
    assert any(q == "vq" and n == 4 and len(fs) == 3 for fs, q, n, _ in groups)
    assert space.size() == len(groups) * 5


def test_a_budget_draws_groups_with_every_divergence_and_keeps_the_default() -> None:
    space = replace_angles(SearchSpace(), (None, 15.0))
    drawn = sample(space, 200, seed=1)
    assert len(drawn) == 200
    assert DEFAULT_CONFIGURATION in drawn
    groups = {(c.features, c.quantizer, c.n_symbols, c.half_angle_deg) for c in drawn}
    assert len(groups) == 40
    assert sample(space, 200, seed=1) == drawn
    assert sample(space, 200, seed=2) != drawn
    small = replace_angles(ONE_OR_TWO, (None,))
    assert len(sample(small, 1000, seed=0)) == small.size() == 28


def test_configuration_names_and_round_trip() -> None:
    c = Configuration(("decay", "ewidth"), "quantile", 16, "js", 25.0)
    assert c.name == "decay+ewidth quantile L=16 js ±25°"
    assert DEFAULT_CONFIGURATION.name == "ewidth+decay+kurtosis vq L=8 kl full"
    assert Configuration.from_dict(c.to_dict()) == c
    assert c.half_angle_rad == pytest.approx(math.radians(25))


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: Configuration(("depth",)), "unknown feature"),  # type: ignore[arg-type]
        (lambda: Configuration(("decay",), "kmeans"), "unknown quantizer 'kmeans'"),  # type: ignore[arg-type]
        (lambda: Configuration(("decay",), n_symbols=1), r"L \(n_symbols\) must be an integer >= 2"),
        (lambda: Configuration(("decay",), divergence="l2"), "unknown divergence 'l2'"),  # type: ignore[arg-type]
        (lambda: Configuration(("decay",), half_angle_deg=0.0), r"half-angle must lie in \(0, 180\]"),
        (lambda: SearchSpace(quantizers=()), "the search space has no quantizers"),
        (lambda: SearchSpace(min_features=3, max_features=2), "1 <= min_features <= max_features"),
        (lambda: SearchSpace(features=("decay",), min_features=2, max_features=2), "only 1 features"),
        (lambda: SearchSpace(symbols=(8, 1)), "must be an integer >= 2"),
        (lambda: SearchSpace(half_angles_deg=(200.0,)), "half-angle must lie"),
    ],
)
def test_bad_settings_are_named(make: object, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        make()  # type: ignore[operator]


def test_bad_labels_and_options(world: World, one_or_two: Candidates) -> None:
    two_sets = pd.concat([world.labels(), world.labels(label_set="second")])
    with pytest.raises(ConfigError, match=r"in 2 label sets \(second, truth\)"):
        select(one_or_two, two_sets)
    assert (
        select(one_or_two, two_sets, label_set="second").board_max
        == select(one_or_two, world.labels()).board_max
    )
    with pytest.raises(ConfigError, match="no labels of these logs in label set 'third'"):
        select(one_or_two, two_sets, label_set="third")
    with pytest.raises(
        ConfigError, match="at least 2 labelled scans whose label gives a side; these logs have 0"
    ):
        select(one_or_two, world.labels().iloc[:0])
    absent = world.labels().assign(kind="absent", pipe_angle_rad=math.nan, side=None)
    with pytest.raises(ConfigError, match="these logs have 0"):
        select(one_or_two, absent)
    with pytest.raises(ConfigError, match="n_folds must be an integer >= 2"):
        select(one_or_two, world.labels(), n_folds=1)
    with pytest.raises(ConfigError, match="lack a log_sha256 column"):
        select(one_or_two, world.labels().drop(columns=["log_sha256"]))
    with pytest.raises(ConfigError, match=r"dive0\.mcap is the same log as .*dive0\.mcap \(the same SHA"):
        candidates([*world.logs(1), *world.logs(1)], sl.open_log(world.bottom))
    with pytest.raises(ConfigError, match="the budget must be an integer >= 1"):
        candidates(world.logs(1), sl.open_log(world.bottom), budget=0)
    with pytest.raises(ModelError, match="the bottom stretch holds no pings"):
        candidates(world.logs(1), sl.open_log(world.bottom), bottom_scans=(500, 600))


def test_the_dead_band_leaves_scans_near_the_axis_out(world: World, one_or_two: Candidates) -> None:
    labels = world.labels()
    near = int((np.abs(labels["pipe_angle_rad"]) <= math.radians(3.0)).sum())
    assert near > 0
    wide = select(one_or_two, labels, dead_band_rad=math.radians(3.0))
    assert wide.board_max.n_scored == select(one_or_two, labels).board_max.n_scored - near

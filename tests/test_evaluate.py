"""Evaluation of the criterion against labels: counts, the Wilson interval, bins, misses."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sonarlab.errors import ConfigError
from sonarlab.evaluate import compare, evaluate, spearman, wilson_interval
from tests.conftest import run_cli

T0 = 1_780_308_000_000_000_000
SCAN_NS = 1_000_000_000
SHA = "ab" * 32


def results(eps: Sequence[float], sha: str | None = SHA) -> pd.DataFrame:
    """Replay-like results: scan k spans [T0 + k s, T0 + k s + 0.9 s]."""
    n = len(eps)
    start = T0 + SCAN_NS * np.arange(n, dtype=np.int64)
    frame = pd.DataFrame(
        {
            "scan_index": np.arange(n, dtype=np.int64),
            "t_start_ns": start,
            "t_end_ns": start + 900_000_000,
            "n_pings": np.full(n, 60, np.int64),
            "eps": np.asarray(eps, dtype=np.float64),
            "status": ["ok" if math.isfinite(e) else "few_pings_pos" for e in eps],
        }
    )
    frame.attrs["log_sha256"] = sha
    return frame


def labels(
    rows: Sequence[tuple[int, str, float, str | None]],
    *,
    label_set: str = "default",
    sha: str = SHA,
) -> pd.DataFrame:
    """Label frame from (t_ns offset from T0, kind, pipe angle in degrees or NaN, side)."""
    data = [
        {
            "revision": i + 1,
            "log_sha256": sha,
            "t_ns": T0 + dt,
            "kind": kind,
            "pipe_angle_rad": math.radians(deg),
            "side": side if side is not None or math.isnan(deg) else ("right" if deg > 0 else "left"),
            "label_set": label_set,
        }
        for i, (dt, kind, deg, side) in enumerate(rows)
    ]
    frame = pd.DataFrame(
        data, columns=["revision", "log_sha256", "t_ns", "kind", "pipe_angle_rad", "side", "label_set"]
    )
    return frame.astype({"t_ns": "int64"})


def at(k: int) -> int:
    """A time in the middle of scan k, relative to T0."""
    return k * SCAN_NS + 400_000_000


NAN = math.nan


@pytest.mark.parametrize(
    ("k", "n", "low", "high"),
    [
        (84, 100, 0.7558, 0.8991),
        (0, 10, 0.0, 0.2775),
        (10, 10, 0.7225, 1.0),
        (1, 2, 0.0945, 0.9055),
    ],
)
def test_wilson_interval_known_values(k: int, n: int, low: float, high: float) -> None:
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(low, abs=5e-4)
    assert hi == pytest.approx(high, abs=5e-4)


def test_wilson_interval_other_level_and_empty() -> None:
    lo90, hi90 = wilson_interval(84, 100, 0.90)
    lo95, hi95 = wilson_interval(84, 100)
    assert lo95 < lo90 < 0.84 < hi90 < hi95
    assert all(math.isnan(v) for v in wilson_interval(0, 0))
    with pytest.raises(ConfigError, match="0 <= k <= n"):
        wilson_interval(5, 3)
    with pytest.raises(ConfigError, match="level"):
        wilson_interval(1, 3, 1.5)


def test_spearman() -> None:
    assert spearman([1, 2, 3, 4], [10, 20, 30, 35]) == pytest.approx(1.0)
    assert spearman([1, 2, 3, 4], [4, 3, 2, 1]) == pytest.approx(-1.0)
    assert math.isnan(spearman([1, 2], [1, 2]))
    assert math.isnan(spearman([1, 2, 3, np.nan], [np.nan, 1, 1, 1]))


def test_counts_with_every_kind_of_scan() -> None:
    eps = [0.5, -0.4, 0.3, 0.0, NAN, 0.2, -0.1, 0.7, 0.2, 0.1, -0.3, 0.4]
    lab = labels(
        [
            (at(0), "pipe_angle", 10.0, None),  # right, eps > 0: correct
            (at(1), "pipe_angle", -8.0, None),  # left, eps < 0: correct
            (at(2), "pipe_angle", -3.0, None),  # left, eps > 0: miss
            (at(3), "pipe_angle", 6.0, None),  # eps exactly 0: no side, not evaluable
            (at(4), "pipe_angle", 6.0, None),  # NaN eps
            (at(5), "absent", NAN, None),
            (at(6), "unusable", NAN, None),
            (at(7), "side_only", NAN, "right"),  # side only, correct
            (at(8), "side_only", NAN, "center"),  # center: not evaluable
            (at(9), "pipe_angle", 0.5, None),  # inside a 1-degree dead band
            # scan 10 has no label
            (at(11), "pipe_angle", 25.0, None),  # correct
            (50 * SCAN_NS, "pipe_angle", 4.0, None),  # after the last scan: matches no scan
            (950_000_000, "pipe_angle", 4.0, None),  # between scans 0 and 1
        ]
    )
    ev = evaluate(results(eps), lab, dead_band_rad=math.radians(1.0))
    assert ev.n_scans == 12
    assert ev.n_labelled == 11
    assert ev.n_evaluated == 5
    assert ev.n_correct == 4
    assert ev.agreement == pytest.approx(0.8)
    assert (ev.ci_low, ev.ci_high) == pytest.approx(wilson_interval(4, 5))
    assert ev.label_set == "default"
    assert ev.log_sha256 == SHA
    assert list(ev.joined["reason"]) == [
        "evaluated",
        "evaluated",
        "evaluated",
        "eps_zero",
        "no_eps",
        "absent",
        "unusable",
        "evaluated",
        "center",
        "dead_band",
        "no_label",
        "evaluated",
    ]
    assert list(ev.misses["scan_index"]) == [2]
    assert list(ev.unlabelled["scan_index"]) == [10]
    assert sorted(ev.unmatched["t_ns"] - T0) == [950_000_000, 50 * SCAN_NS]
    assert ev.headline() == "4/5 correct sign  80.0% [37.6%, 96.4%]"


def test_without_dead_band_small_angles_count() -> None:
    ev = evaluate(
        results([0.1, -0.1]), labels([(at(0), "pipe_angle", 0.5, None), (at(1), "pipe_angle", 0.5, None)])
    )
    assert ev.n_evaluated == 2
    assert ev.n_correct == 1
    narrow = evaluate(
        results([0.1, -0.1]),
        labels([(at(0), "pipe_angle", 0.5, None), (at(1), "pipe_angle", 0.5, None)]),
        dead_band_rad=math.radians(0.5),
    )
    assert narrow.n_evaluated == 0
    assert set(narrow.joined["reason"]) == {"dead_band"}
    assert math.isnan(narrow.agreement)
    assert narrow.headline().startswith("0/0")


def test_a_label_exactly_on_the_scan_bounds_belongs_to_it() -> None:
    lab = labels([(0, "pipe_angle", 5.0, None), (900_000_000, "pipe_angle", -5.0, None)])
    ev = evaluate(results([0.2]), lab)
    assert ev.n_labelled == 1
    assert len(ev.superseded) == 1
    # the later revision wins: -5 degrees (left) against eps > 0
    assert ev.n_correct == 0
    assert ev.joined["pipe_angle_rad"].iloc[0] == pytest.approx(math.radians(-5.0))


def test_labels_without_scans_and_scans_without_labels() -> None:
    ev = evaluate(results([]), labels([(at(0), "pipe_angle", 5.0, None)]))
    assert ev.n_scans == 0
    assert len(ev.unmatched) == 1
    empty = evaluate(results([0.3, 0.2]), labels([]))
    assert empty.n_labelled == 0
    assert len(empty.unlabelled) == 2
    assert empty.label_set is None


def test_the_angle_table_puts_misses_near_zero() -> None:
    angles = [1.0, -1.5, 3.0, -4.0, 8.0, -12.0, 30.0, 45.0]
    eps = [-0.1, 0.2, 0.1, -0.3, 0.5, -0.8, 1.2, 0.9]  # the two below 2 degrees are wrong
    lab = labels([(at(k), "pipe_angle", a, None) for k, a in enumerate(angles)])
    lab = pd.concat([lab, labels([(at(8), "side_only", NAN, "left")])], ignore_index=True)
    ev = evaluate(results([*eps, -0.2]), lab)
    table = ev.by_angle.set_index("bin")
    assert list(table.index) == [
        "[0, 2) deg",
        "[2, 5) deg",
        "[5, 10) deg",
        "[10, 20) deg",
        "[20, 180] deg",
        "side only",
    ]
    assert list(table["n_evaluated"]) == [2, 2, 1, 1, 2, 1]
    assert list(table["n_correct"]) == [0, 2, 1, 1, 2, 1]
    assert table["n_evaluated"].sum() == ev.n_evaluated
    assert ev.spearman == pytest.approx(spearman(eps, angles))
    assert ev.spearman > 0.5


def test_label_sets_must_be_chosen_when_there_are_several() -> None:
    lab = pd.concat(
        [
            labels([(at(0), "pipe_angle", 5.0, None)], label_set="alice"),
            labels([(at(0), "pipe_angle", -5.0, None)], label_set="bob"),
        ],
        ignore_index=True,
    )
    with pytest.raises(ConfigError, match=r"2 label sets \(alice, bob\); choose one"):
        evaluate(results([0.4]), lab)
    assert evaluate(results([0.4]), lab, label_set="alice").n_correct == 1
    assert evaluate(results([0.4]), lab, label_set="bob").n_correct == 0
    with pytest.raises(ConfigError, match="no label set 'carol': the labels hold alice, bob"):
        evaluate(results([0.4]), lab, label_set="carol")


def test_labels_of_another_log_are_refused() -> None:
    with pytest.raises(ConfigError, match="not for the results' log"):
        evaluate(results([0.4]), labels([(at(0), "pipe_angle", 5.0, None)], sha="cd" * 32))
    # results without a known log take the labels as given
    assert evaluate(results([0.4], sha=None), labels([(at(0), "pipe_angle", 5.0, None)])).n_correct == 1
    # ... unless they are of several logs, which times alone cannot tell apart
    two_logs = pd.concat(
        [
            labels([(at(0), "pipe_angle", 5.0, None)]),
            labels([(at(0), "pipe_angle", -5.0, None)], sha="cd" * 32),
        ],
        ignore_index=True,
    )
    with pytest.raises(
        ConfigError, match=r"the labels are of 2 logs \(abababababab\.\.\., cdcdcdcdcdcd\.\.\.\)"
    ):
        evaluate(results([0.4], sha=None), two_logs)
    assert evaluate(results([0.4]), two_logs).n_correct == 1  # a known log picks its own


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"dead_band_rad": -0.1}, r"dead band .* got -0\.1; give it in radians"),
        ({"dead_band_rad": math.nan}, r"dead band .* got nan; give it in radians"),
        (
            {"angle_bins_deg": [0, 10, 5]},
            r"increasing .* got \[0, 10, 5\]; give \|pipe angle\| edges in degrees",
        ),
        ({"angle_bins_deg": [3]}, r"increasing .* got \[3\]; give \|pipe angle\| edges in degrees"),
    ],
)
def test_bad_options(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        evaluate(results([0.1]), labels([]), **kwargs)  # type: ignore[arg-type]


def test_missing_columns_are_named() -> None:
    with pytest.raises(ConfigError, match="results lack column"):
        evaluate(results([0.1]).drop(columns=["eps"]), labels([]))
    with pytest.raises(ConfigError, match=r"labels lack column.*kind"):
        evaluate(results([0.1]), labels([]).drop(columns=["kind"]))


def test_to_dict_is_json() -> None:
    ev = evaluate(
        results([0.5, -0.2, NAN]),
        labels(
            [
                (at(0), "pipe_angle", -5.0, None),
                (at(1), "pipe_angle", -5.0, None),
                (at(2), "absent", NAN, None),
            ]
        ),
    )
    data = json.loads(json.dumps(ev.to_dict(), allow_nan=False))
    assert data["n_evaluated"] == 2
    assert data["n_correct"] == 1
    assert data["misses"][0]["scan_index"] == 0
    assert data["misses"][0]["label_t_ns"] == T0 + at(0)
    assert data["reasons"] == {"evaluated": 2, "absent": 1}
    assert data["spearman"] is None


def test_compare_side_by_side() -> None:
    lab = labels([(at(k), "pipe_angle", a, None) for k, a in enumerate([5.0, -5.0, 7.0])])
    table = compare({"kl": results([0.1, -0.1, 0.3]), "js": results([0.1, 0.1, NAN])}, lab)
    assert list(table["name"]) == ["kl", "js"]
    assert list(table["n_correct"]) == [3, 1]
    assert list(table["n_evaluated"]) == [3, 2]
    assert list(table["n_no_eps"]) == [0, 1]
    kl = evaluate(results([0.1, -0.1, 0.3]), lab)
    assert list(table.columns[1:-1]) == list(kl.stats())
    assert table.iloc[0, 1:-1].to_dict() == kl.stats()


def test_stats_are_the_agreement_numbers() -> None:
    lab = labels([(at(k), "pipe_angle", a, None) for k, a in enumerate([5.0, -5.0, 7.0, 9.0])])
    ev = evaluate(results([0.1, 0.2, 0.3, 0.4]), lab)
    assert ev.stats() == {
        "n_evaluated": 4,
        "n_correct": 3,
        "agreement": 0.75,
        "ci_low": ev.ci_low,
        "ci_high": ev.ci_high,
        "spearman": ev.spearman,
    }
    assert (ev.ci_low, ev.ci_high) == wilson_interval(3, 4)
    assert {k: ev.to_dict()[k] for k in ev.stats()} == ev.stats()


# -- on a real replay, and the command ---------------------------------------------------------


@dataclass(frozen=True)
class Campaign:
    """Two survey logs over a pipe, a bottom log, a fitted model and a label store."""

    root: Path
    bottom_log: Path
    surveys: tuple[Path, Path]
    model: Path
    labels: Path


SIDES_A = np.array([0.4, -0.4, 0.3, -0.5, 0.6, -0.3, 0.45, -0.45, 0.35, -0.6])
SIDES_B = np.array([-0.3, 0.5, -0.02, 0.25, -0.45, 0.6])
MISLABELLED_A = (2, 7)
"""Scans of survey A labelled on the wrong side on purpose, so that the campaign has misses."""


def labelled_sides(sides: npt.NDArray[np.float64], wrong: tuple[int, ...] = ()) -> npt.NDArray[np.float64]:
    out = sides.copy()
    out[list(wrong)] *= -1
    return out


def make_campaign(root: Path) -> Campaign:
    """Logs written as CSV from the criterion tests' echo model; labels from the true pipe angle."""
    import sonarlab as sl
    from sonarlab.io.csv import write_csv
    from sonarlab.labels import LabelStore
    from sonarlab.replay import fit_bottom
    from tests.test_criterion import ALTITUDE, HALF, sector_log

    bottom = root / "bottom.csv"
    write_csv(bottom, [sector_log(np.full(14, 100.0), seed=3)])
    model = fit_bottom(sl.open_log(bottom), half_angle_rad=HALF)
    model_path = root / "bottom.json"
    model.save(model_path)
    surveys = (root / "survey-a.csv", root / "survey-b.csv")
    with LabelStore(root / "labels.db") as store:
        for path, sides, wrong, seed in (
            (surveys[0], SIDES_A, MISLABELLED_A, 4),
            (surveys[1], SIDES_B, (), 6),
        ):
            write_csv(path, [sector_log(sides, seed=seed)])
            log = sl.open_log(path)
            sha = log.sha256()
            marked = labelled_sides(sides, wrong)
            for scan in sl.assemble_scans(log.pings(), HALF):
                t_mid = (scan.t_start_ns + scan.t_end_ns) // 2
                store.add(
                    sha, t_mid, pipe_angle_rad=math.atan2(marked[scan.index], ALTITUDE), annotator="test"
                )
    return Campaign(root, bottom, surveys, model_path, root / "labels.db")


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> Campaign:
    return make_campaign(tmp_path_factory.mktemp("campaign"))


def test_evaluate_a_replay_against_the_store(campaign: Campaign) -> None:
    import sonarlab as sl
    from sonarlab.labels import LabelStore
    from tests.test_criterion import HALF

    log = sl.open_log(campaign.surveys[0])
    res = sl.replay(log, sl.BottomModel.load(campaign.model), half_angle_rad=HALF)
    with LabelStore(campaign.labels) as store:
        lab = store.labels(log.sha256())
    ev = evaluate(res, lab)
    assert ev.n_scans == len(SIDES_A)
    assert ev.n_labelled == len(SIDES_A)
    assert ev.n_evaluated == len(SIDES_A)
    eps_sign = np.sign(res["eps"].to_numpy())
    assert (eps_sign == np.sign(SIDES_A)).sum() >= 9  # the criterion finds the true side
    expected = int((eps_sign == np.sign(labelled_sides(SIDES_A, MISLABELLED_A))).sum())
    assert ev.n_correct == expected
    assert ev.n_wrong >= len(MISLABELLED_A)
    assert set(MISLABELLED_A) <= set(ev.misses["scan_index"])


def test_evaluate_command(campaign: Campaign, tmp_path: Path) -> None:
    metrics = tmp_path / "metrics.json"
    table = tmp_path / "scans.csv"
    args = [
        "evaluate",
        str(campaign.surveys[1]),
        "--labels",
        str(campaign.labels),
        "--bottom",
        str(campaign.model),
        "--half-angle",
        "30",
        "--dead-band",
        "1",
        "--json",
        str(metrics),
        "--csv",
        str(table),
    ]
    out = run_cli(*args)
    data = json.loads(metrics.read_text())
    # SIDES_B[2] = -0.02 m is 0.57 degrees off the axis: inside the 1-degree dead band
    assert data["n_evaluated"] == len(SIDES_B) - 1
    assert data["reasons"]["dead_band"] == 1
    first = out.splitlines()[0]
    assert first.startswith(f"{data['n_correct']}/{data['n_evaluated']} correct sign  ")
    assert "[0, 2) deg" in out
    assert data["provenance"]["log_sha256"] == data["log_sha256"]
    assert len(data["provenance"]["bottom_model_sha256"]) == 64
    from sonarlab.labels import LabelStore

    with LabelStore(campaign.labels, read_only=True) as store:
        assert data["provenance"]["labels_head_sha256"] == store.head_sha256()
    frame = pd.read_csv(table)
    assert len(frame) == len(SIDES_B)
    assert set(frame["reason"]) == {"evaluated", "dead_band"}


def test_evaluate_command_compares_divergences(campaign: Campaign, tmp_path: Path) -> None:
    metrics = tmp_path / "metrics.csv"
    summary = tmp_path / "metrics.json"
    out = run_cli(
        "evaluate",
        str(campaign.surveys[0]),
        "--labels",
        str(campaign.labels),
        "--bottom",
        str(campaign.model),
        "--half-angle",
        "30",
        "--compare",
        "--metrics-csv",
        str(metrics),
        "--json",
        str(summary),
    )
    for name in ("kl", "symmetric_kl", "js", "hellinger", "chi2"):
        assert any(line.strip().startswith(name) for line in out.splitlines()), out
    table = pd.read_csv(metrics)
    data = json.loads(summary.read_text())
    first = table.iloc[0]
    assert (first["scope"], first["divergence"]) == ("all scans", "kl")
    assert (first["n_evaluated"], first["n_correct"]) == (data["n_evaluated"], data["n_correct"])
    assert first["ci_low"] == pytest.approx(data["ci_low"])
    bins = table[table["divergence"].eq("kl") & table["scope"].ne("all scans")]
    assert bins["n_evaluated"].sum() == data["n_evaluated"]
    assert sorted(table.loc[table["scope"].eq("all scans"), "divergence"]) == sorted(
        ["kl", "symmetric_kl", "js", "hellinger", "chi2"]
    )


def test_evaluate_command_errors_are_one_line(campaign: Campaign, tmp_path: Path) -> None:
    from sonarlab.labels import LabelStore

    store_path = tmp_path / "two-sets.db"
    import sonarlab as sl

    sha = sl.open_log(campaign.surveys[1]).sha256()
    with LabelStore(store_path) as store:
        store.add(sha, T0, pipe_angle_rad=0.1, label_set="alice")
        store.add(sha, T0, pipe_angle_rad=0.1, label_set="bob")
    out = run_cli(
        "evaluate",
        str(campaign.surveys[1]),
        "--labels",
        str(store_path),
        "--bottom",
        str(campaign.model),
        ok=False,
    )
    assert "2 label sets (alice, bob); choose one" in out
    assert "--label-set" in out


@pytest.mark.parametrize(
    ("option", "value"), [("--dead-band", "-1"), ("--half-angle", "-5"), ("--half-angle", "0")]
)
def test_evaluate_command_names_an_angle_out_of_range_in_degrees(
    campaign: Campaign, option: str, value: str
) -> None:
    common = ["--labels", str(campaign.labels), "--bottom", str(campaign.model)]
    out = run_cli("evaluate", str(campaign.surveys[1]), *common, option, value, ok=False)
    # the option the user typed and its range in degrees, not a value converted to radians
    assert f"Invalid value for '{option}': {float(value)} is not in the range" in out
    assert "rad" not in out


# -- properties -------------------------------------------------------------------------------


@settings(deadline=None)  # no wall-clock limit: the suite runs on shared, loaded machines
@given(st.integers(0, 500), st.integers(0, 500))
def test_wilson_interval_holds_the_estimate(a: int, b: int) -> None:
    k, n = min(a, b), max(a, b)
    lo, hi = wilson_interval(k, n)
    if n == 0:
        assert math.isnan(lo)
        assert math.isnan(hi)
        return
    assert 0.0 <= lo <= k / n <= hi <= 1.0
    lo2, hi2 = wilson_interval(2 * k, 2 * n)
    assert hi2 - lo2 < hi - lo  # more data, a narrower interval


@settings(deadline=None)  # no wall-clock limit: the suite runs on shared, loaded machines
@given(
    st.lists(
        st.tuples(
            st.one_of(st.floats(-2, 2), st.just(0.0), st.just(math.nan)),
            st.sampled_from(["pipe_angle", "side_only", "absent", "unusable", "none"]),
            st.floats(-30, 30),
            st.sampled_from(["left", "right", "center"]),
        ),
        max_size=25,
    ),
    st.floats(0, 5),
)
def test_counts_are_consistent_and_flip_with_eps(
    rows: list[tuple[float, str, float, str]], dead_band_deg: float
) -> None:
    eps = [r[0] for r in rows]
    lab = labels(
        [
            (at(k), kind, angle if kind == "pipe_angle" else NAN, side if kind == "side_only" else None)
            for k, (_, kind, angle, side) in enumerate(rows)
            if kind != "none"
        ]
    )
    ev = evaluate(results(eps), lab, dead_band_rad=math.radians(dead_band_deg))
    assert ev.n_correct <= ev.n_evaluated <= ev.n_labelled <= ev.n_scans == len(rows)
    assert ev.by_angle["n_evaluated"].sum() == ev.n_evaluated
    assert len(ev.misses) == ev.n_wrong
    assert sum(ev.reasons().values()) == ev.n_scans
    flipped = evaluate(results([-e for e in eps]), lab, dead_band_rad=math.radians(dead_band_deg))
    assert flipped.n_evaluated == ev.n_evaluated
    assert flipped.n_correct == ev.n_wrong


def test_label_set_problems_are_found_before_the_replay(
    campaign: Campaign, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import sonarlab as sl
    import sonarlab.cli.evaluate
    import sonarlab.cli.plot
    from sonarlab.labels import LabelStore

    def no_replay(*args: object, **kwargs: object) -> None:
        raise AssertionError("replayed before checking the label set")

    monkeypatch.setattr(sonarlab.cli.evaluate, "replay_for", no_replay)
    monkeypatch.setattr(sonarlab.cli.plot, "replay_for", no_replay)
    sha = sl.open_log(campaign.surveys[1]).sha256()
    store_path = tmp_path / "two-sets.db"
    with LabelStore(store_path) as store:
        store.add(sha, T0, pipe_angle_rad=0.1, label_set="alice")
        store.add(sha, T0, pipe_angle_rad=0.1, label_set="bob")
    common = ["--labels", str(store_path), "--bottom", str(campaign.model)]
    for command in (["evaluate"], ["plot", "eps-angle", "-o", str(tmp_path / "f.png")]):
        out = run_cli(*command, str(campaign.surveys[1]), *common, ok=False)
        assert f"{store_path}: {campaign.surveys[1]} has labels in 2 label sets (alice, bob)" in out
        out = run_cli(*command, str(campaign.surveys[1]), *common, "--label-set", "carol", ok=False)
        assert "has no labels in label set 'carol'; its label sets are alice, bob" in out


def test_a_log_without_labels_is_said_on_stderr(campaign: Campaign, tmp_path: Path) -> None:
    from click.testing import CliRunner

    from sonarlab.cli import main
    from sonarlab.labels import LabelStore

    with LabelStore(tmp_path / "empty.db"):
        pass
    result = CliRunner().invoke(
        main,
        [
            "-q",
            "evaluate",
            str(campaign.surveys[0]),
            "--labels",
            str(tmp_path / "empty.db"),
            "--bottom",
            str(campaign.model),
            "--half-angle",
            "30",
        ],
    )
    assert result.exit_code == 0, result.output
    assert "no labels for" in result.stderr
    assert "cut or edited" in result.stderr
    assert result.stdout.startswith("0/0 correct sign")


def test_plots_name_the_divergence_and_its_unit(
    campaign: Campaign, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import sonarlab.cli.plot
    from sonarlab.criterion import DIVERGENCES
    from sonarlab.plot.evaluation import EPS_LABEL, EPS_UNITS, eps_label_for

    assert set(EPS_UNITS) == set(DIVERGENCES)
    assert eps_label_for("kl") == EPS_LABEL
    assert eps_label_for("hellinger").endswith("D = hellinger (dimensionless)")
    with pytest.raises(ConfigError, match="unknown divergence 'x'"):
        eps_label_for("x")
    saved: list[str] = []
    monkeypatch.setattr(
        sonarlab.cli.plot, "save_figure", lambda fig, output: saved.append(fig.axes[0].get_ylabel())
    )
    common = ["--labels", str(campaign.labels), "--bottom", str(campaign.model), "--half-angle", "30"]
    for command in ("eps-angle", "series"):
        run_cli("plot", command, str(campaign.surveys[0]), *common, "--divergence", "chi2", "-o", "x.png")
    assert saved == [eps_label_for("chi2")] * 2


def test_a_negative_scan_index_is_refused_plainly(campaign: Campaign, tmp_path: Path) -> None:
    out = run_cli(
        "plot", "scan", str(campaign.surveys[0]), "--scan", "-1", "-o", str(tmp_path / "s.png"), ok=False
    )
    assert "--scan -1: a scan index is >= 0" in out

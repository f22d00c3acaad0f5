"""Replay of the criterion over a log, fitting p1 on a stretch of a log, and their CLI commands."""

from __future__ import annotations

import importlib
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

import sonarlab as sl
from sonarlab.cli import main
from sonarlab.io.csv import write_csv
from sonarlab.replay import RESULT_COLUMNS, fit_bottom, parse_scan_range, replay
from tests.conftest import DEMO
from tests.test_criterion import HALF, sector_log

PIPE_SIDES = np.array([0.4, -0.4, 0.3, -0.5, 0.6, -0.3, 0.45, -0.45, 0.35, -0.6] * 2)


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("replay")
    bottom = root / "bottom.csv"
    survey = root / "survey.csv"
    write_csv(bottom, [sector_log(np.full(14, 100.0), seed=3)])
    write_csv(survey, [sector_log(PIPE_SIDES, seed=4)])
    return bottom, survey


def test_replay_gives_the_pipe_side(logs: tuple[Path, Path]) -> None:
    bottom, survey = logs
    model = fit_bottom(sl.open_log(bottom), half_angle_rad=HALF)
    assert model.provenance.source_sha256 == sl.open_log(bottom).info().sha256
    table = replay(sl.open_log(survey), model, half_angle_rad=HALF)
    assert list(table.columns) == list(RESULT_COLUMNS)
    assert len(table) == len(PIPE_SIDES)
    evaluated = table["status"].isin(["ok", "incomplete"])
    assert evaluated.all()
    agree = np.sign(table["eps"].to_numpy()) == np.sign(PIPE_SIDES)
    assert agree.mean() >= 0.9
    np.testing.assert_allclose(table["eps"], table["d_pos"] - table["d_neg"])
    assert table.attrs["log_sha256"] == sl.open_log(survey).info().sha256


def test_fit_on_a_range_of_scans_records_them(logs: tuple[Path, Path]) -> None:
    bottom, _ = logs
    model = fit_bottom(sl.open_log(bottom), scans=(2, 5), half_angle_rad=HALF)
    assert [s.index for s in model.provenance.scans] == [2, 3, 4]


def test_fit_bottom_passes_the_fit_settings_on(logs: tuple[Path, Path]) -> None:
    bottom, _ = logs
    options = sl.CriterionOptions(divergence="js", min_pings=5)
    model = fit_bottom(
        sl.open_log(bottom),
        scans=(0, 3),
        half_angle_rad=HALF,
        quantizer="quantile",
        n_symbols=4,
        alpha=2.0,
        exclude=lambda scan: scan.pings.angle_rad > 0,
        options=options,
    )
    assert (model.n_symbols, model.quantizer.kind, model.alpha, model.options) == (
        4,
        "quantile",
        2.0,
        options,
    )
    assert model.provenance.exclusion == "callable"
    assert [s.index for s in model.provenance.scans] == [0, 1, 2]


def test_replay_of_a_time_window(logs: tuple[Path, Path]) -> None:
    bottom, survey = logs
    model = fit_bottom(sl.open_log(bottom), half_angle_rad=HALF)
    log = sl.open_log(survey)
    full = replay(log, model, half_angle_rad=HALF)
    t1 = int(full["t_start_ns"].iloc[3])
    part = replay(log, model, half_angle_rad=HALF, start_ns=t1)
    assert part["t_start_ns"].min() >= t1
    assert len(part) == len(full) - 3


@pytest.mark.parametrize(
    ("text", "expected"), [("0:30", (0, 30)), ("10:", (10, None)), (":5", (None, 5)), ("7", (7, 8))]
)
def test_scan_ranges(text: str, expected: tuple[int | None, int | None]) -> None:
    assert parse_scan_range(text) == expected


@pytest.mark.parametrize(("text", "pattern"), [("a:b", "is not START:STOP"), ("5:5", "is empty")])
def test_bad_scan_ranges(text: str, pattern: str) -> None:
    with pytest.raises(sl.ConfigError, match=pattern):
        parse_scan_range(text)


def test_cli_bottom_fit_show_and_replay(logs: tuple[Path, Path], tmp_path: Path) -> None:
    bottom, survey = logs
    runner = CliRunner()
    model_file = tmp_path / "bottom.json"
    half = str(math.degrees(HALF))
    result = runner.invoke(
        main,
        ["-q", "bottom", "fit", str(bottom), "--scans", "0:10", "--half-angle", half, "-o", str(model_file)],
    )
    assert result.exit_code == 0, result.output
    assert "of 10 scans; L = 8" in result.output
    shown = runner.invoke(main, ["bottom", "show", str(model_file)])
    assert shown.exit_code == 0, shown.output
    assert "symbols      L = 8" in shown.output
    out = tmp_path / "eps.csv"
    result = runner.invoke(
        main, ["-q", "replay", str(survey), "--bottom", str(model_file), "--half-angle", half, "-o", str(out)]
    )
    assert result.exit_code == 0, result.output
    assert f"{len(PIPE_SIDES)} scans, eps for {len(PIPE_SIDES)}" in result.output
    table = pd.read_csv(out)
    assert (np.sign(table["eps"]) == np.sign(PIPE_SIDES)).mean() >= 0.9
    pq = tmp_path / "eps.parquet"
    result = runner.invoke(
        main,
        [
            "-q",
            "replay",
            str(survey),
            "--bottom",
            str(model_file),
            "--half-angle",
            half,
            "--divergence",
            "hellinger",
            "--bootstrap",
            "50",
            "-o",
            str(pq),
        ],
    )
    assert result.exit_code == 0, result.output
    boot = pd.read_parquet(pq)
    assert np.isfinite(boot[["eps_low", "eps_high"]]).all().all()
    assert (boot["eps_low"] < boot["eps_high"]).all()


def test_cli_replay_errors_are_one_line(logs: tuple[Path, Path], tmp_path: Path) -> None:
    _, survey = logs
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    result = CliRunner().invoke(main, ["-q", "replay", str(survey), "--bottom", str(broken)])
    assert result.exit_code != 0
    assert result.output.startswith("Error: ")
    assert "Traceback" not in result.output
    bad_out = CliRunner().invoke(main, ["-q", "replay", str(survey), "--bottom", str(broken), "-o", "x.txt"])
    assert "write the results as .csv or .parquet" in bad_out.output


def test_batch_symbols_give_the_same_eps_as_scan_by_scan(logs: tuple[Path, Path]) -> None:
    bottom, survey = logs
    model = fit_bottom(sl.open_log(bottom), half_angle_rad=HALF)
    log = sl.open_log(survey)
    log_path = replay(log, model, half_angle_rad=HALF)  # symbols per reader batch, found by ping index
    scans = list(sl.assemble_scans(log.pings(), HALF))
    scan_path = replay(scans, model)  # symbols scan by scan
    pd.testing.assert_frame_equal(log_path, scan_path, check_like=False)
    for scan in scans:
        assert scan.pings.ping_index is None
    tagged = list(sl.assemble_scans((replace_batch(b, k) for k, b in enumerate(log.pings())), HALF))
    assert all(s.pings.ping_index is not None for s in tagged)


def replace_batch(batch: sl.PingBatch, k: int) -> sl.PingBatch:
    from dataclasses import replace

    return replace(batch, ping_index=np.arange(len(batch), dtype=np.int64) + 10_000 * k)


FIXTURE_LOG = Path(__file__).resolve().parent.parent / "data_fixtures" / "mcap-ros2-sonarecho.mcap"


def same_value(got: object, want: object) -> bool:
    if isinstance(want, float) and math.isnan(want):
        return isinstance(got, float) and math.isnan(got)
    return got == want


@pytest.mark.parametrize("chunk", [1, 3, 256])
@pytest.mark.parametrize(
    ("half", "options"),
    [
        (None, None),
        (math.radians(20), None),
        (None, sl.CriterionOptions(divergence="js", axis_margin_rad=math.radians(5), min_pings=16)),
        (math.radians(25), sl.CriterionOptions(divergence="symmetric_kl", bootstrap=40, seed=3, level=0.8)),
        (None, sl.CriterionOptions(divergence="hellinger", pseudo_count=0.25, min_pings=17)),
        (math.radians(20), sl.CriterionOptions(adapt_rate=0.05)),
    ],
)
def test_replay_of_a_log_gives_exactly_the_per_scan_results(
    monkeypatch: pytest.MonkeyPatch, chunk: int, half: float | None, options: sl.CriterionOptions | None
) -> None:
    # replay() evaluates chunks of scan spans from symbols computed per reader batch; the plain
    # path assembles every scan with its intensities and evaluates it alone. Same numbers, bit for bit.
    module = importlib.import_module("sonarlab.replay")
    monkeypatch.setattr(module, "_CHUNK_SCANS", chunk)
    if chunk == 3:
        monkeypatch.setattr(module, "_CHUNK_PINGS", 50)  # chunks cut by their pings as well
    log = sl.open_log(FIXTURE_LOG)
    model = fit_bottom(log, half_angle_rad=half)
    table = replay(log, model, half_angle_rad=half, options=options)
    expected = list(model.evaluate_scans(sl.assemble_scans(log.pings(), half), options))
    assert len(table) == len(expected) >= 3
    assert len(set(table["status"])) > 1 or options is None or options.bootstrap
    for row, result in zip(table.to_dict("records"), expected, strict=True):
        for name in RESULT_COLUMNS:
            assert same_value(row[name], getattr(result, name)), (name, row, result)
    per_scan = replay(list(sl.assemble_scans(log.pings(), half)), model, options=options)
    assert table.dtypes.to_dict() == per_scan.dtypes.to_dict()


def test_replay_of_no_scans_has_the_columns_and_types(logs: tuple[Path, Path]) -> None:
    bottom, survey = logs
    model = fit_bottom(sl.open_log(bottom), half_angle_rad=HALF)
    empty = replay(sl.open_log(survey), model, half_angle_rad=HALF, start_ns=0, stop_ns=1)
    assert len(empty) == 0
    assert list(empty.columns) == list(RESULT_COLUMNS)
    assert empty["eps"].dtype == np.float64
    assert empty["n_pings"].dtype == np.int64
    assert empty["complete"].dtype == bool


def test_results_record_the_divergence_they_used() -> None:
    log = sl.open_log(DEMO)
    model = sl.fit_bottom(log, scans=(0, 4))
    assert sl.replay(log, model).attrs["divergence"] == "kl"
    hellinger = sl.CriterionOptions(divergence="hellinger")
    assert sl.replay(log, model, options=hellinger).attrs["divergence"] == "hellinger"

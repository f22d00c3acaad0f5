"""The command line of tuning: `sonarlab tune`, `label queue`, `evaluate --queue`, `report --tuned`."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
import pytest

import sonarlab as sl
from sonarlab.labels.queue import QUEUE_COLUMNS, read_queue
from sonarlab.tune import TuneResult
from tests.conftest import run_cli
from tests.tune_data import T0, synthetic_log

SPACE = (
    "--features",
    "decay,ewidth,peak",
    "--max-features",
    "2",
    "--quantizers",
    "vq",
    "--symbols",
    "8",
    "--divergences",
    "kl,js",
    "--half-angles",
    "full,20",
)


@dataclass(frozen=True)
class Campaign:
    root: Path
    bottom: Path
    dives: tuple[Path, ...]
    store: Path
    tuned: Path
    output: str


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> Campaign:
    root = tmp_path_factory.mktemp("tune-cli")
    bottom = synthetic_log(30, seed=60, pipe=False).write(root / "bottom.mcap")
    dives = []
    store = root / "labels.db"
    for s in (1, 2, 3):
        made = synthetic_log(60, seed=s, t0=T0 + s * 10**12)
        dives.append(made.write(root / f"dive{s}.mcap"))
        made.labels().iloc[:40].to_csv(root / f"marks{s}.csv", index=False)  # the last 20 scans unlabelled
        run_cli(
            "label",
            "import",
            str(root / f"marks{s}.csv"),
            "--log",
            str(dives[-1]),
            "--store",
            str(store),
            "--label-set",
            "first",
        )
    tuned = root / "tuned.json"
    output = run_cli(
        "tune",
        *map(str, dives),
        "--labels",
        str(store),
        "--bottom",
        str(bottom),
        "--scans",
        "1:25",
        "-o",
        str(tuned),
        "--leaderboard",
        str(root / "board.csv"),
        "--figure",
        str(root / "board.png"),
        *SPACE,
    )
    return Campaign(root, bottom, tuple(dives), store, tuned, output)


def test_tune_prints_the_board_and_both_estimates(campaign: Campaign) -> None:
    out = campaign.output
    assert "24 of 24 configurations scored on" in out
    assert "folds by log: dive1.mcap (" in out
    assert "best of 24 configurations:" in out and "(the board's maximum: optimistic)" in out
    assert "nested cross-validation:" in out and "the estimate to quote" in out
    assert "rank  configuration" in out
    result = TuneResult.load(campaign.tuned)
    assert f"chosen: {result.chosen.name}" in out
    assert "decay" in result.chosen.features
    assert result.settings["label_set"] is None
    assert result.settings["bottom"]["scans"] == [1, 25]
    assert sl.BottomModel.load(campaign.tuned).provenance.tuning is not None
    board = pd.read_csv(campaign.root / "board.csv")
    assert len(board) == 24
    assert {"fold0_correct", "fold2_scored", "ci_low", "n_no_eps"} <= set(board.columns)
    assert (campaign.root / "board.png").read_bytes()[:4] == b"\x89PNG"


def test_tune_writes_the_whole_record_as_json(campaign: Campaign, tmp_path: Path) -> None:
    out = run_cli(
        "tune",
        str(campaign.dives[0]),
        "--labels",
        str(campaign.store),
        "--label-set",
        "first",
        "--bottom",
        str(campaign.bottom),
        "-o",
        str(tmp_path / "t.json"),
        "--leaderboard",
        str(tmp_path / "board.json"),
        "--folds",
        "4",
        "--budget",
        "6",
        *SPACE,
    )
    assert "6 of 24 configurations" in out
    assert "folds by time: time block 1 of 4 (10)" in out
    record = json.loads((tmp_path / "board.json").read_text())
    assert record["format"] == "sonarlab.tuning"
    assert len(record["board"]["rows"]) == 6
    assert record["settings"]["label_set"] == "first"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--leaderboard", "board.txt"), "board.txt: write the leaderboard as .csv or .json"),
        (("--figure", "board.gif"), "board.gif: write the figure as .png, .svg or .pdf"),
        (("--features", "decay,depth"), "'depth' not known; choose from peak, width"),
        (("--symbols", "8,1"), "give integers >= 2"),
        (("--half-angles", "full,0"), "'0': give degrees in (0, 180]"),
        (("--min-features", "3", "--max-features", "2"), "3 is more than --max-features 2"),
        (("--label-set", "second"), "no labels in label set 'second'; its label sets are first"),
        (("--scans", "500:600"), "the bottom stretch holds no pings"),
    ],
)
def test_tune_errors_are_one_line(
    campaign: Campaign, tmp_path: Path, args: tuple[str, ...], message: str
) -> None:
    out = run_cli(
        "tune",
        str(campaign.dives[0]),
        "--labels",
        str(campaign.store),
        "--bottom",
        str(campaign.bottom),
        "-o",
        str(tmp_path / "t.json"),
        *[str(tmp_path / a) if a.startswith("board.") else a for a in args],
        ok=False,
    )
    assert message in out
    assert not (tmp_path / "t.json").exists()


def test_tune_without_labels_for_the_logs_says_so(campaign: Campaign, tmp_path: Path) -> None:
    out = run_cli(
        "tune",
        str(campaign.bottom),
        "--labels",
        str(campaign.store),
        "--bottom",
        str(campaign.bottom),
        "-o",
        str(tmp_path / "t.json"),
        ok=False,
    )
    assert "no labels in" in out
    assert "tune needs at least 2 labelled scans whose label gives a side; these logs have 0" in out


def test_tune_help_has_an_example() -> None:
    out = run_cli("tune", "--help")
    assert "Example:" in out and "sonarlab tune dives/*.mcap" in out


def test_label_queue_for_tuning_leaves_the_labelled_scans_out(campaign: Campaign, tmp_path: Path) -> None:
    queue_file = tmp_path / "queue.csv"
    out = run_cli(
        "label",
        "queue",
        str(campaign.dives[0]),
        "--tuned",
        str(campaign.tuned),
        "--store",
        str(campaign.store),
        "-o",
        str(queue_file),
        "--bootstrap",
        "40",
    )
    assert f"wrote {queue_file}: 20 unlabelled scans of 1 log for tuning; the committee of 5" in out
    queue = read_queue(queue_file)
    assert tuple(queue.columns[:6]) == QUEUE_COLUMNS
    assert len(queue) == 20
    assert (queue["purpose"] == "tuning").all()
    assert queue["scan_index"].min() >= 39  # only the unlabelled tail of the dive
    assert queue["disagreement"].is_monotonic_decreasing


def test_label_queue_for_evaluation_and_evaluate_records_it(campaign: Campaign, tmp_path: Path) -> None:
    queue_file = tmp_path / "eval.csv"
    out = run_cli(
        "label",
        "queue",
        str(campaign.dives[1]),
        "--purpose",
        "evaluation",
        "--store",
        str(campaign.store),
        "--strata",
        "6",
        "--seed",
        "2",
        "-o",
        str(queue_file),
    )
    assert (
        "60 scans of 1 log in a random order stratified over 6 runs of time (seed 2); 40 already labelled"
        in out
    )
    queue = read_queue(queue_file)
    assert len(queue) == 60
    assert queue["labelled"].sum() == 40
    metrics = tmp_path / "m.json"
    out = run_cli(
        "evaluate",
        str(campaign.dives[1]),
        "--labels",
        str(campaign.store),
        "--bottom",
        str(campaign.tuned),
        "--queue",
        str(queue_file),
        "--json",
        str(metrics),
    )
    assert "labels from an evaluation queue" in out
    recorded = json.loads(metrics.read_text())["provenance"]["label_queue"]
    assert recorded["purpose"] == "evaluation"
    assert recorded["unbiased"] is True
    assert recorded["queue_sha256"] == queue.attrs["sha256"]
    # nothing was labelled from this queue: its labelled prefix is the rows before the first gap
    first_gap = int((~queue["labelled"].astype(bool)).to_numpy().argmax())
    assert recorded["prefix"] == first_gap


def test_evaluate_warns_about_a_tuning_queue(campaign: Campaign, tmp_path: Path) -> None:
    queue_file = tmp_path / "tq.csv"
    run_cli(
        "label",
        "queue",
        str(campaign.dives[2]),
        "--tuned",
        str(campaign.tuned),
        "--store",
        str(tmp_path / "none.db"),
        "-o",
        str(queue_file),
        "--bootstrap",
        "20",
    )
    out = run_cli(
        "evaluate",
        str(campaign.dives[2]),
        "--labels",
        str(campaign.store),
        "--bottom",
        str(campaign.tuned),
        "--queue",
        str(queue_file),
    )
    assert "warning: labels from a tuning queue" in out
    assert "this agreement is not the log's" in out


def test_label_queue_errors(campaign: Campaign, tmp_path: Path) -> None:
    out = run_cli("label", "queue", str(campaign.dives[0]), "-o", str(tmp_path / "q.csv"), ok=False)
    assert "a tuning queue needs a model: give --tuned TUNED.json" in out
    out = run_cli(
        "label",
        "queue",
        str(campaign.dives[0]),
        "--tuned",
        str(campaign.tuned),
        "-o",
        str(tmp_path / "q.txt"),
        ok=False,
    )
    assert "q.txt: write the queue as a .csv file" in out
    plain = tmp_path / "plain.json"
    sl.fit_bottom(sl.open_log(campaign.bottom)).save(plain)
    out = run_cli(
        "label",
        "queue",
        str(campaign.dives[0]),
        "--tuned",
        str(plain),
        "-o",
        str(tmp_path / "q.csv"),
        ok=False,
    )
    assert "plain.json: this bottom model was not chosen by `sonarlab tune`" in out
    # --bottom alone ranks by the bootstrap interval, and says so
    out = run_cli(
        "label",
        "queue",
        str(campaign.dives[0]),
        "--bottom",
        str(plain),
        "--store",
        str(tmp_path / "none.db"),
        "-o",
        str(tmp_path / "q.csv"),
        "--bootstrap",
        "20",
    )
    assert "ranked by the bootstrap interval alone" in out


def test_report_adds_the_leaderboard(campaign: Campaign, tmp_path: Path) -> None:
    run_cli(
        "report",
        *map(str, campaign.dives),
        "--labels",
        str(campaign.store),
        "--bottom",
        str(campaign.tuned),
        "--tuned",
        str(campaign.tuned),
        "--out",
        str(tmp_path / "report"),
        "--max-miss-images",
        "0",
    )
    html = (tmp_path / "report" / "index.html").read_text(encoding="utf-8")
    result = TuneResult.load(campaign.tuned)
    assert 'id="tuning"' in html
    assert f"Chosen: <strong>{result.chosen.name}</strong>" in html
    assert html.count("<tr><td>") >= 20
    assert "Nested cross-validation:" in html

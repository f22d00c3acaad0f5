from __future__ import annotations

from pathlib import Path

import sonarlab as sl
from sonarlab.io import read_extra
from tests.conftest import run_cli

run = run_cli


def test_simulate_writes_a_log_and_prints_a_summary(tmp_path: Path) -> None:
    out = tmp_path / "survey.mcap"
    text = run(
        "simulate",
        "survey",
        "-o",
        str(out),
        "--seed",
        "2",
        "--set",
        "duration_s=20",
        "--set",
        "n_samples=100",
    )
    assert "wrote 400 pings" in text
    assert "scans        10 (10 with the pipe in view)" in text
    assert "final error" in text
    assert sl.open_log(out).info().n_pings == 400
    assert len(read_extra(out, "/sonarlab/truth")) == 10


def test_simulate_closed_loop_saves_figures(tmp_path: Path) -> None:
    out = tmp_path / "straight.csv"
    figs = tmp_path / "figs"
    text = run(
        "simulate",
        "straight",
        "-o",
        str(out),
        "--set",
        "duration_s=30",
        "--set",
        "fit_duration_s=30",
        "--figures",
        str(figs),
    )
    assert "eps          30 scans evaluated on line" in text
    assert (figs / "straight-track.png").stat().st_size > 0
    assert (figs / "straight-error.png").stat().st_size > 0


def test_simulate_errors_are_one_line(tmp_path: Path) -> None:
    out = str(tmp_path / "x.mcap")
    assert "choose one of straight, right-angle" in run("simulate", "loop", "-o", out, ok=False)
    assert "valid parameters are" in run("simulate", "survey", "-o", out, "--set", "depth=3", ok=False)
    assert "is not KEY=VALUE" in run("simulate", "survey", "-o", out, "--set", "duration_s", ok=False)
    assert "not a number" in run("simulate", "survey", "-o", out, "--set", "duration_s=long", ok=False)


def test_simulate_says_when_the_run_ends_past_the_pipe(tmp_path: Path) -> None:
    out = tmp_path / "short.csv"
    text = run("simulate", "survey", "-o", str(out), "--set", "pipe_length_m=8", "--set", "n_samples=100")
    assert "final error  none: the vehicle ended past the end of the pipe" in text


def test_simulate_checks_the_output_before_running(tmp_path: Path) -> None:
    bag = tmp_path / "run.bag"
    short = ["--set", "duration_s=10", "--set", "n_samples=50"]
    run("simulate", "survey", "-o", str(bag), *short)
    again = run("simulate", "survey", "-o", str(bag), *short, ok=False)
    assert "exists already, and sonarlab does not overwrite bags" in again
    folder = tmp_path / "ros2"
    folder.mkdir()
    assert "does not overwrite bags" in run("simulate", "survey", "-o", str(folder), *short, ok=False)
    odd = run("simulate", "survey", "-o", str(tmp_path / "run.db3"), *short, ok=False)
    assert "cannot tell the output format from the suffix '.db3'" in odd
    assert not (tmp_path / "run.db3").exists()

"""``sonarlab demo``: the whole pipeline on simulated data, and the commands that redo it."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
from click.testing import CliRunner

from sonarlab.cli import main
from sonarlab.demo import run_demo
from sonarlab.labels import LabelStore
from sonarlab.sim import truth_labels


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("demo") / "d"
    result = CliRunner().invoke(main, ["-q", "demo", "--out", str(out)])
    assert result.exit_code == 0, result.output
    return out, result.output


def test_demo_prints_each_step_and_the_headline(demo_dir: tuple[Path, str]) -> None:
    _, out = demo_dir
    for i in range(1, 8):
        assert f"[{i}/7]" in out
    headline = re.search(r"^(\d+)/(\d+) correct sign +[\d.]+% \[[\d.]+%, [\d.]+%\]$", out, re.MULTILINE)
    assert headline is not None, out
    correct, evaluated = int(headline[1]), int(headline[2])
    assert evaluated >= 50
    assert correct / evaluated > 0.6  # the criterion sees the pipe in the simulated survey


def test_demo_leaves_every_file_it_names(demo_dir: tuple[Path, str]) -> None:
    out_dir, out = demo_dir
    for name in ("bottom-only.mcap", "survey.mcap", "bottom.json", "labels.db", "survey-eps.csv"):
        assert (out_dir / name).is_file(), name
        assert str(out_dir / name) in out
    index = out_dir / "report" / "index.html"
    assert index.is_file()
    assert "survey" in index.read_text()


def test_demo_labels_are_the_simulator_truth(demo_dir: tuple[Path, str]) -> None:
    out_dir, _ = demo_dir
    truth = truth_labels(out_dir / "survey.mcap")
    with LabelStore(out_dir / "labels.db") as store:
        labels = store.labels(None, "truth")
    assert len(labels) == len(truth) > 0
    assert set(labels["source"]) == {"simulator"}
    assert labels["pipe_angle_rad"].notna().sum() == truth["pipe_angle_rad"].notna().sum()


def test_the_commands_by_hand_give_the_same_headline(demo_dir: tuple[Path, str], tmp_path: Path) -> None:
    _, out = demo_dir
    commands = out.split("each step by hand:", 1)[1].split("\n")
    commands = [c.strip() for c in commands if c.strip().startswith("sonarlab ")]
    assert [c.split()[1] for c in commands] == [
        "simulate",
        "simulate",
        "bottom",
        "label",
        "replay",
        "evaluate",
        "report",
    ]
    by_hand = tmp_path / "hand"
    final = ""
    for command in commands:
        args = shlex.split(command.replace(str(demo_dir[0]), str(by_hand)))[1:]
        (by_hand).mkdir(exist_ok=True)
        result = CliRunner().invoke(main, ["-q", *args])
        assert result.exit_code == 0, f"{command}\n{result.output}"
        final = result.output if args[0] == "evaluate" else final
    headline = [line for line in out.splitlines() if "correct sign" in line][-1]
    assert final.splitlines()[0] == headline


def test_run_demo_returns_what_it_made(tmp_path: Path) -> None:
    lines: list[str] = []
    result = run_demo(tmp_path / "x", progress=False, echo=lines.append)
    assert result.report.is_file()
    assert result.evaluation.n_evaluated > 0
    assert any("[7/7]" in line for line in lines)

"""The whole of sonarlab on simulated data: what ``sonarlab demo`` runs.

1. simulate a bottom-only pass and a survey pass along a pipe (:mod:`sonarlab.sim`), written as
   MCAP with the simulator's ground truth beside the pings;
2. fit the sea-bottom model on the bottom-only pass;
3. load the survey's ground truth into a SQLite label store, as ``source="simulator"`` labels;
4. replay the criterion over the survey;
5. evaluate the sign of eps against the labels;
6. build the HTML report.

Every step is also a ``sonarlab`` command; :class:`DemoResult` lists them, so a user can redo
each by hand on the same files.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Final

from sonarlab.sim.truth import TRUTH_LABEL_SET

if TYPE_CHECKING:
    from sonarlab.evaluate import Evaluation

__all__ = ["DEMO_SEEDS", "DemoResult", "run_demo"]

DEMO_SEEDS: Final = {"bottom-only": 0, "survey": 1}
"""Seeds of the two simulated passes."""


@dataclass(frozen=True, slots=True)
class DemoResult:
    """Where the demo put its files, what it found, and the commands that redo it.

    Attributes:
        out_dir: The demo's folder.
        bottom_log: The bottom-only pass (MCAP).
        survey_log: The survey pass along the pipe (MCAP).
        truth_csv: The survey's ground truth as a labels CSV.
        model: The bottom model (JSON).
        store: The label store (SQLite).
        results: eps per scan of the survey (CSV).
        report: The report's index page.
        evaluation: The survey's sign agreement.
        commands: The ``sonarlab`` commands that redo each step by hand.
    """

    out_dir: Path
    bottom_log: Path
    survey_log: Path
    truth_csv: Path
    model: Path
    store: Path
    results: Path
    report: Path
    evaluation: Evaluation
    commands: tuple[str, ...]


def run_demo(
    out_dir: str | Path, *, progress: bool = True, echo: Callable[[str], None] = print
) -> DemoResult:
    """Run the demo into ``out_dir`` (created; files of the same names are replaced).

    Args:
        out_dir: Folder for the logs, the model, the store, the results and the report.
        progress: Show progress bars on stderr.
        echo: Where the step lines go (``print``; the CLI passes ``click.echo``).

    Returns:
        What was made, and the commands that redo it.
    """
    import shutil  # noqa: PLC0415

    from sonarlab.evaluate import evaluate  # noqa: PLC0415
    from sonarlab.io import open_log  # noqa: PLC0415
    from sonarlab.labels import LabelStore  # noqa: PLC0415
    from sonarlab.replay import fit_bottom, replay  # noqa: PLC0415
    from sonarlab.report import build  # noqa: PLC0415
    from sonarlab.sim import simulate, truth_labels  # noqa: PLC0415

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    bottom_log, survey_log = out / "bottom-only.mcap", out / "survey.mcap"
    truth_csv, model_path = out / "survey-truth.csv", out / "bottom.json"
    store_path, results_path, report_dir = out / "labels.db", out / "survey-eps.csv", out / "report"
    n_steps = 7
    clock = time.perf_counter()

    def step(i: int, text: str) -> None:
        echo(f"[{i}/{n_steps}] {text}")

    def done(text: str) -> None:
        echo(f"      {text}  ({time.perf_counter() - clock:.1f} s)")

    passes = (
        ("bottom-only", bottom_log, "a bottom-only pass (no pipe)"),
        ("survey", survey_log, "a survey pass along a pipe"),
    )
    for i, (name, path, what) in enumerate(passes, 1):
        step(i, f"simulating {what}")
        run = simulate(name, seed=DEMO_SEEDS[name], progress=progress)
        path.unlink(missing_ok=True)
        run.write(path)
        done(f"{len(run.pings):,} pings, {len(run.truth)} scans -> {path}")

    step(3, "fitting the sea-bottom model p1 on the bottom-only pass")
    model = fit_bottom(open_log(bottom_log, progress=progress))
    model.save(model_path)
    done(f"{model.n_symbols} symbols -> {model_path}")

    step(4, "loading the survey's ground truth as labels (source: simulator)")
    truth_labels(survey_log).to_csv(truth_csv, index=False)
    for stale in (store_path, *(store_path.with_name(store_path.name + s) for s in ("-wal", "-shm"))):
        stale.unlink(missing_ok=True)
    survey = open_log(survey_log, progress=progress)
    with LabelStore(store_path) as store:
        store.register_log(survey)
        imported = store.import_csv(truth_csv, log=survey)
        labels = store.labels(survey.sha256(), TRUTH_LABEL_SET)
    done(f"{imported.imported} labels written, {len(labels)} current -> {store_path}")

    step(5, "replaying eps = D(v+||p1) - D(v-||p1) over the survey")
    results = replay(survey, model, progress=progress)
    results.to_csv(results_path, index=False)
    done(f"{len(results)} scans -> {results_path}")

    step(6, "evaluating the sign of eps against the labels")
    evaluation = evaluate(results, labels, label_set=TRUTH_LABEL_SET)
    done(evaluation.headline())

    step(7, "building the HTML report")
    shutil.rmtree(report_dir, ignore_errors=True)
    index = build(
        [survey_log],
        labels_path=store_path,
        label_set=TRUTH_LABEL_SET,
        bottom_path=model_path,
        out_dir=report_dir,
        progress=progress,
    )
    done(f"-> {index}")

    commands = (
        f"sonarlab simulate bottom-only -o {bottom_log} --seed {DEMO_SEEDS['bottom-only']}",
        f"sonarlab simulate survey -o {survey_log} --seed {DEMO_SEEDS['survey']} --truth-csv {truth_csv}",
        f"sonarlab bottom fit {bottom_log} -o {model_path}",
        f"sonarlab label import {truth_csv} --log {survey_log} --store {store_path}",
        f"sonarlab replay {survey_log} --bottom {model_path} -o {results_path}",
        (
            f"sonarlab evaluate {survey_log} --labels {store_path} --label-set {TRUTH_LABEL_SET} "
            f"--bottom {model_path}"
        ),
        (
            f"sonarlab report {survey_log} --labels {store_path} --label-set {TRUTH_LABEL_SET} "
            f"--bottom {model_path} --out {report_dir}"
        ),
    )
    return DemoResult(
        out_dir=out,
        bottom_log=bottom_log,
        survey_log=survey_log,
        truth_csv=truth_csv,
        model=model_path,
        store=store_path,
        results=results_path,
        report=index,
        evaluation=evaluation,
        commands=commands,
    )

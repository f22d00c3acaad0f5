"""The batch report: index and pages, numbers equal to evaluate's, a corrupt log, Dask."""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path
from typing import Literal

import pytest

import sonarlab as sl
from sonarlab.evaluate import Evaluation, evaluate
from sonarlab.labels import LabelStore
from sonarlab.report import LogPage, LogTask, analyse_log, build
from tests.conftest import run_cli
from tests.test_criterion import HALF
from tests.test_evaluate import Campaign, make_campaign


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> Campaign:
    return make_campaign(tmp_path_factory.mktemp("report-campaign"))


def evaluation_of(campaign: Campaign, log_path: Path) -> Evaluation:
    log = sl.open_log(log_path)
    results = sl.replay(log, sl.BottomModel.load(campaign.model), half_angle_rad=HALF)
    with LabelStore(campaign.labels) as store:
        return evaluate(results, store.labels(log.sha256()))


def pct(value: float) -> str:
    return f"{100 * value:.1f}%"


def corrupt_log(root: Path) -> Path:
    bad = root / "broken.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 4)
    return bad


@pytest.fixture(scope="module")
def built(campaign: Campaign, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("report")
    logs = [*campaign.surveys, corrupt_log(campaign.root)]
    return build(
        logs,
        labels_path=campaign.labels,
        bottom_path=campaign.model,
        out_dir=out,
        half_angle_rad=HALF,
        max_miss_images=2,
    )


def test_index_links_both_pages_and_shows_evaluates_numbers(campaign: Campaign, built: Path) -> None:
    index = built.read_text(encoding="utf-8")
    links = re.findall(r'href="([^"]+\.html)"', index)
    assert links == ["survey-a.csv.html", "survey-b.csv.html"]
    for log_path, link in zip(campaign.surveys, links, strict=True):
        page = built.parent / link
        assert page.is_file()
        ev = evaluation_of(campaign, log_path)
        row = index.split(f'href="{link}"', 1)[1].split("</tr>", 1)[0]
        assert f"<td>{ev.n_correct}/{ev.n_evaluated}</td>" in row
        assert f"{pct(ev.agreement)} [{pct(ev.ci_low)}, {pct(ev.ci_high)}]" in row
        html = page.read_text(encoding="utf-8")
        assert ev.headline() in html
        sha = sl.open_log(log_path).sha256()
        assert f"SHA-256 {sha}" in html
        assert "labels SHA-256" in html
        with sl.LabelStore(campaign.labels, read_only=True) as store:
            assert f"store head {store.head_sha256()}" in html
        assert sl.__version__ in html
        assert 'href="index.html"' in html
        # every figure the page shows is a file next to it
        images = re.findall(r'<img src="([^"]+)"', html)
        assert len(images) >= 2
        for src in images:
            assert not src.startswith(("http:", "https:", "/"))
            assert (built.parent / src).stat().st_size > 1000
        assert len([s for s in images if "miss-scan-" in s]) == min(2, ev.n_wrong)
    bottom_sha = sl.io.base.file_sha256(campaign.model)
    assert bottom_sha in index


def test_a_corrupt_log_is_reported_and_the_others_still_built(built: Path) -> None:
    index = built.read_text(encoding="utf-8")
    assert index.count('<tr class="failed">') == 1
    failed = index.split('<tr class="failed">', 1)[1].split("</tr>", 1)[0]
    assert "broken.mcap" in failed
    assert "not analysed:" in failed
    assert not (built.parent / "broken.mcap.html").exists()
    assert "1 could not be read" in index


def test_campaign_total_pools_the_logs(campaign: Campaign, built: Path) -> None:
    evs = [evaluation_of(campaign, p) for p in campaign.surveys]
    k = sum(e.n_correct for e in evs)
    n = sum(e.n_evaluated for e in evs)
    assert f"All logs: {k}/{n} correct sign" in built.read_text(encoding="utf-8")


def test_analyse_log_never_raises(campaign: Campaign, tmp_path: Path) -> None:
    page = analyse_log(
        LogTask(
            path=str(tmp_path / "missing.csv"),
            slug="missing",
            labels_path=str(campaign.labels),
            bottom_path=str(campaign.model),
        )
    )
    assert not page.ok
    assert page.error is not None
    assert "missing.csv" in page.error


def test_report_with_two_processes_and_the_command(campaign: Campaign, tmp_path: Path) -> None:
    out = run_cli(
        "report",
        *map(str, campaign.surveys),
        str(corrupt_log(tmp_path)),
        "--labels",
        str(campaign.labels),
        "--bottom",
        str(campaign.model),
        "--out",
        str(tmp_path / "rep"),
        "--jobs",
        "2",
        "--half-angle",
        "30",
        ok=False,  # one log is not readable: the report is written, and the exit status says so
    )
    assert "3 logs, 2 reported, 1 not readable" in out
    assert "error: 1 of 3 logs could not be read; their errors are listed in" in out
    index = (tmp_path / "rep" / "index.html").read_text(encoding="utf-8")
    assert 'href="survey-a.csv.html"' in index
    assert 'href="survey-b.csv.html"' in index


def test_report_on_a_local_dask_cluster(campaign: Campaign, tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    with (
        distributed.LocalCluster(n_workers=1, processes=False, dashboard_address=None) as cluster,
        distributed.Client(cluster) as client,
    ):
        index = build(
            campaign.surveys,
            labels_path=campaign.labels,
            bottom_path=campaign.model,
            out_dir=tmp_path / "dask",
            scheduler=client,
            half_angle_rad=math.radians(30.0),
        )
        by_address = build(
            campaign.surveys[:1],
            labels_path=campaign.labels,
            bottom_path=campaign.model,
            out_dir=tmp_path / "dask-address",
            scheduler=cluster.scheduler_address,
            half_angle_rad=math.radians(30.0),
        )
        out = run_cli(
            "report",
            str(campaign.surveys[1]),
            "--labels",
            str(campaign.labels),
            "--bottom",
            str(campaign.model),
            "--out",
            str(tmp_path / "dask-cli"),
            "--half-angle",
            "30",
            "--scheduler",
            cluster.scheduler_address,
        )
        assert "1 logs, 1 reported" in out
    ev = evaluation_of(campaign, campaign.surveys[1])
    text = index.read_text(encoding="utf-8")
    assert f"<td>{ev.n_correct}/{ev.n_evaluated}</td>" in text
    assert 'href="survey-a.csv.html"' in by_address.read_text(encoding="utf-8")


def test_build_checks_its_inputs(campaign: Campaign, tmp_path: Path) -> None:
    with pytest.raises(sl.ConfigError, match="at least one log"):
        build([], labels_path=campaign.labels, bottom_path=campaign.model, out_dir=tmp_path)
    with pytest.raises(sl.ConfigError, match="jobs"):
        build(
            campaign.surveys,
            labels_path=campaign.labels,
            bottom_path=campaign.model,
            out_dir=tmp_path,
            jobs=0,
        )
    with pytest.raises(FileNotFoundError):
        build(
            campaign.surveys, labels_path=tmp_path / "none.db", bottom_path=campaign.model, out_dir=tmp_path
        )


@pytest.mark.parametrize(
    ("option", "value", "allowed"), [("--jobs", "0", "1<=x<=256"), ("--max-miss-images", "-1", "x>=0")]
)
def test_report_command_checks_its_counts(
    campaign: Campaign, tmp_path: Path, option: str, value: str, allowed: str
) -> None:
    common = ["--labels", str(campaign.labels), "--bottom", str(campaign.model), "--out", str(tmp_path / "r")]
    out = run_cli("report", str(campaign.surveys[0]), *common, option, value, ok=False)
    assert f"Invalid value for '{option}': {value} is not in the range {allowed}" in out
    assert not (tmp_path / "r").exists()


def test_report_command_passes_the_mounting_on(campaign: Campaign, tmp_path: Path) -> None:
    ev = evaluation_of(campaign, campaign.surveys[0])
    run_cli(
        "report",
        str(campaign.surveys[0]),
        "--labels",
        str(campaign.labels),
        "--bottom",
        str(campaign.model),
        "--out",
        str(tmp_path / "flipped"),
        "--half-angle",
        "30",
        "--mounting",
        "zero=0,direction=-1,unit=deg",
    )
    index = (tmp_path / "flipped" / "index.html").read_text(encoding="utf-8")
    # mirrored angles flip every eps against the same labels: the misses become the hits
    assert f"<td>{ev.n_wrong}/{ev.n_evaluated}</td>" in index
    assert "zero=0,direction=-1,unit=deg" in index


def test_importing_the_analysis_modules_stays_cheap() -> None:
    import subprocess
    import sys

    code = (
        "import sys, sonarlab, sonarlab.evaluate, sonarlab.plot, sonarlab.report, sonarlab.cli\n"
        "print(sorted(m for m in ('matplotlib', 'jinja2', 'distributed', 'dask') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_inputs_every_log_needs_are_checked_once_before_any_log(campaign: Campaign, tmp_path: Path) -> None:
    not_a_model = tmp_path / "bottom.json"
    not_a_model.write_text("{}", encoding="utf-8")
    with pytest.raises(sl.SonarlabError, match=r"bottom\.json"):
        build(campaign.surveys, labels_path=campaign.labels, bottom_path=not_a_model, out_dir=tmp_path / "a")
    not_a_store = tmp_path / "labels.db"
    not_a_store.write_text("hello", encoding="utf-8")
    with pytest.raises(sl.LabelStoreError, match=r"labels\.db"):
        build(campaign.surveys, labels_path=not_a_store, bottom_path=campaign.model, out_dir=tmp_path / "b")
    with LabelStore(campaign.labels) as store:
        sets = store.label_sets()
    with pytest.raises(sl.ConfigError, match=f"no label set 'nope'; it holds {', '.join(sets)}"):
        build(
            campaign.surveys,
            labels_path=campaign.labels,
            label_set="nope",
            bottom_path=campaign.model,
            out_dir=tmp_path / "c",
        )
    assert not (tmp_path / "a" / "index.html").exists()
    out = run_cli(
        "report",
        str(campaign.surveys[0]),
        "--labels",
        str(campaign.labels),
        "--bottom",
        str(not_a_model),
        "--out",
        str(tmp_path / "d"),
        ok=False,
    )
    assert "bottom.json" in out


def test_a_log_named_index_does_not_overwrite_the_index() -> None:
    from sonarlab.report.campaign import _slugs

    assert _slugs(["a/index", "b/index", "c/dive.mcap", "d/dive.mcap"]) == [
        "index-2",
        "index-3",
        "dive.mcap",
        "dive.mcap-2",
    ]


def test_a_worker_that_dies_fails_its_log_only() -> None:
    from concurrent.futures import Future
    from concurrent.futures.process import BrokenProcessPool

    from sonarlab.report.campaign import _result

    task = LogTask(path="dive.mcap", slug="dive.mcap", labels_path="l.db", bottom_path="b.json")
    future: Future[LogPage] = Future()
    future.set_exception(BrokenProcessPool("a process terminated abruptly"))
    page = _result(future, task)
    assert not page.ok
    assert page.path == "dive.mcap"
    assert page.error is not None
    assert "BrokenProcessPool" in page.error
    assert "terminated abruptly" in page.error


def test_errors_go_on_the_index_on_one_line() -> None:
    from concurrent.futures import Future

    from sonarlab.report.campaign import _result

    task = LogTask(path="dive.mcap", slug="dive.mcap", labels_path="l.db", bottom_path="b.json")
    future: Future[LogPage] = Future()
    future.set_exception(OSError("disk\n  full"))
    assert _result(future, task).error == "OSError: the worker analysing the log failed (disk full)"
    future = Future()
    future.set_exception(MemoryError())
    assert _result(future, task).error == "MemoryError: the worker analysing the log failed (MemoryError)"


def test_a_report_leaves_the_callers_matplotlib_backend_alone(campaign: Campaign, tmp_path: Path) -> None:
    import matplotlib

    before = matplotlib.get_backend()
    matplotlib.use("svg")  # as a notebook's or an application's own choice
    try:
        page = analyse_log(
            LogTask(
                path=str(campaign.surveys[0]),
                slug="a",
                labels_path=str(campaign.labels),
                bottom_path=str(campaign.model),
                half_angle_rad=HALF,
                max_miss_images=1,
            )
        )
        assert matplotlib.get_backend() == "svg"
    finally:
        matplotlib.use(before)
    assert page.ok, page.error
    assert all(data.startswith(b"\x89PNG") for data in page.files.values())
    assert any("miss-scan" in name for name in page.files)


def test_a_side_only_miss_is_captioned_with_its_side(campaign: Campaign, tmp_path: Path) -> None:
    log = sl.open_log(campaign.surveys[0])
    first = next(sl.assemble_scans(log.pings(), HALF))
    results = sl.replay(log, sl.BottomModel.load(campaign.model), half_angle_rad=HALF)
    eps0 = float(results["eps"].iloc[0])
    wrong: Literal["left", "right"] = "left" if eps0 > 0 else "right"
    store_path = tmp_path / "side-only.db"
    with LabelStore(store_path) as store:
        store.add(log.sha256(), first.t_start_ns, kind="side_only", side=wrong)
    task = LogTask(
        path=str(campaign.surveys[0]),
        slug="a",
        labels_path=str(store_path),
        bottom_path=str(campaign.model),
        half_angle_rad=HALF,
    )
    page = analyse_log(task)
    assert page.ok, page.error
    assert "a/miss-scan-0.png" in page.files
    assert f"scan 0: ε = {eps0:.3f}, pipe to the {wrong}</figcaption>" in page.html


def test_the_page_gives_the_unit_of_the_models_divergence(campaign: Campaign, tmp_path: Path) -> None:
    from dataclasses import replace

    model = sl.BottomModel.load(campaign.model)
    assert model.options.divergence == "kl"
    hellinger = tmp_path / "hellinger.json"
    replace(model, options=replace(model.options, divergence="hellinger")).save(hellinger)
    pages = {}
    for name, path in (("kl", campaign.model), ("hellinger", hellinger)):
        index = build(
            campaign.surveys[:1],
            labels_path=campaign.labels,
            bottom_path=path,
            out_dir=tmp_path / name,
            half_angle_rad=HALF,
            max_miss_images=0,
        )
        pages[name] = (index.parent / "survey-a.csv.html").read_text(encoding="utf-8")
    assert "median |ε|, min, max (nats)" in pages["kl"]
    assert "median |ε|, min, max (dimensionless)" in pages["hellinger"]


def test_a_scheduler_without_dask_installed_names_the_extra(
    campaign: Campaign, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    out = run_cli(
        "report",
        str(campaign.surveys[0]),
        "--labels",
        str(campaign.labels),
        "--bottom",
        str(campaign.model),
        "--out",
        str(tmp_path / "rep"),
        "--scheduler",
        "tcp://127.0.0.1:1",
        ok=False,
    )
    assert "Dask's distributed package is not installed" in out
    assert "pip install 'sonarlab[dask]'" in out
    assert "Traceback" not in out


def test_an_unreachable_scheduler_is_a_clear_error(campaign: Campaign, tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    import dask

    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        out = run_cli(
            "report",
            str(campaign.surveys[0]),
            "--labels",
            str(campaign.labels),
            "--bottom",
            str(campaign.model),
            "--out",
            str(tmp_path / "rep"),
            "--scheduler",
            "tcp://127.0.0.1:1",
            ok=False,
        )
    assert "cannot reach the Dask scheduler 'tcp://127.0.0.1:1'" in out
    assert "leave out --scheduler" in out


def test_a_log_without_labels_says_why_on_its_page(campaign: Campaign, tmp_path: Path) -> None:
    with LabelStore(tmp_path / "empty.db"):
        pass
    index = build(
        campaign.surveys[:1],
        labels_path=tmp_path / "empty.db",
        bottom_path=campaign.model,
        out_dir=tmp_path / "rep",
        half_angle_rad=HALF,
    )
    page = (index.parent / "survey-a.csv.html").read_text(encoding="utf-8")
    assert "The label store holds no labels for this log." in page
    labelled = build(
        campaign.surveys[:1],
        labels_path=campaign.labels,
        bottom_path=campaign.model,
        out_dir=tmp_path / "rep2",
        half_angle_rad=HALF,
    )
    assert "holds no labels" not in (labelled.parent / "survey-a.csv.html").read_text(encoding="utf-8")

"""The committed fixtures are what data_fixtures/make_fixtures.py generates, and say what golden.json says."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import pytest

import sonarlab as sl
from tests.conftest import DEMO, EXPORT, ROOT

GOLDEN = json.loads((ROOT / "data_fixtures" / "golden.json").read_text())


def _without_version(path: Path) -> list[str]:
    return [ln for ln in path.read_text().splitlines() if not ln.startswith("# sonarlab_version")]


def test_fixtures_are_not_stale(tmp_path: Path) -> None:
    spec = importlib.util.spec_from_file_location(
        "make_fixtures", ROOT / "data_fixtures" / "make_fixtures.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    (tmp_path / "sonarlab").mkdir()
    (tmp_path / "data_fixtures").mkdir()
    golden = module.generate(tmp_path)
    assert golden == GOLDEN, "golden.json is stale: run python data_fixtures/make_fixtures.py"
    for name in GOLDEN:
        fresh, committed = tmp_path / name, ROOT / name
        assert _without_version(fresh) == _without_version(committed), (
            f"{name} is stale: run python data_fixtures/make_fixtures.py"
        )


def test_demo_log_matches_its_golden_facts() -> None:
    facts = GOLDEN["sonarlab/data/demo-ping360.csv"]
    info = sl.open_log(DEMO).info()
    assert info.n_pings == facts["n_pings"]
    assert info.t_start_ns == facts["t_start_ns"]
    assert info.t_end_ns == facts["t_end_ns"]
    assert info.n_samples_max == facts["n_samples"]
    assert math.degrees(info.angle_min_rad) == pytest.approx(facts["angle_min_deg"])
    assert math.degrees(info.angle_max_rad) == pytest.approx(facts["angle_max_deg"])
    assert info.time_source == "header"
    found = list(sl.assemble_scans(sl.open_log(DEMO).pings()))
    assert len(found) == facts["n_scans"]
    assert sum(s.complete for s in found) == facts["n_complete"]


def test_export_scans_once_per_turn() -> None:
    facts = GOLDEN["data_fixtures/ping360-export.csv"]
    log = sl.open_log(
        EXPORT,
        mapping={
            "angle": "Angle (gradian)",
            "angle_unit": "grad",
            "intensities": "Intensity Value *",
            "ping_rate_hz": 25.0,
        },
        mounting="zero=200,direction=1,unit=grad",
    )
    found = list(sl.assemble_scans(log.pings()))
    assert len(found) == facts["n_scans"]
    assert sum(s.complete for s in found) == facts["n_complete"]
    assert [s.end_reason for s in found] == ["wrap", "wrap", "log"]

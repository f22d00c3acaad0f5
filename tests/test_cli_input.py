"""Bad command lines: one line on stderr, bounded options, quiet broken pipes (issue 15)."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

import sonarlab as sl
from sonarlab.cli import main, one_line
from sonarlab.divergences import MAX_BOOTSTRAP, CriterionOptions
from sonarlab.errors import ConfigError
from sonarlab.quantize import MAX_SYMBOLS, UniformQuantizer, VectorQuantizer
from tests.conftest import DEMO, make_batch


def _fails_in_one_line(args: list[str]) -> str:
    result = CliRunner().invoke(main, args)
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    assert result.exit_code != 0
    assert result.stderr.count("\n") == 1, result.stderr
    assert result.stderr.startswith("Error: ")
    return result.stderr.strip()


@pytest.mark.parametrize(
    ("args", "command", "what"),
    [
        (["info"], "sonarlab info", "Missing argument 'LOG'"),
        (["info", str(DEMO), "--bogus"], "sonarlab info", "No such option '--bogus'"),
        (["--bogus", "info"], "sonarlab", "No such option '--bogus'"),
        (["no-such-command"], "sonarlab", "No such command 'no-such-command'"),
        (["scans", str(DEMO), "--format", "xml"], "sonarlab scans", "Invalid value for '--format'"),
        (["pings", str(DEMO)], "sonarlab pings", "Missing option '-o' / '--output'"),
        (["bottom", "fit", str(DEMO)], "sonarlab bottom fit", "Missing option '-o' / '--output'"),
        (
            ["label", "history", "x", "--t-ns", "abc"],
            "sonarlab label history",
            "'abc' is not a valid integer",
        ),
    ],
)
def test_a_usage_error_is_one_line_naming_the_help(args: list[str], command: str, what: str) -> None:
    line = _fails_in_one_line(args)
    assert what in line
    assert line.endswith(f"; see {command} --help")


def test_a_group_without_its_command_still_shows_its_help() -> None:
    result = CliRunner().invoke(main, ["bottom"])
    assert "Usage:" in result.output
    assert "fit" in result.output


@pytest.mark.parametrize(
    "args",
    [
        ["scans", str(DEMO), "--max-gap", "nan"],
        ["scans", str(DEMO), "--max-gap", "inf"],
        ["scans", str(DEMO), "--max-gap", "1e300"],
        ["scans", str(DEMO), "--half-angle", "nan"],
        ["scans", str(DEMO), "--jitter", "nan"],
        ["plot", "scan", str(DEMO), "--scan", "1", "--pipe-angle", "nan", "-o", "s.png"],
        ["plot", "profiles", str(DEMO), "--scan", "1", "--pipe-angle", "inf", "-o", "p.png"],
        ["label", "import", str(DEMO), "--log", str(DEMO), "--store", "s.db", "--half-angle", "nan"],
    ],
)
def test_nan_inf_and_huge_floats_are_refused_naming_the_option(args: list[str], tmp_path: Path) -> None:
    line = _fails_in_one_line([a if a not in ("s.png", "p.png", "s.db") else str(tmp_path / a) for a in args])
    assert "Invalid value for '--" in line
    assert "finite" in line or "range" in line


def test_max_gap_states_its_bound_in_help_and_error() -> None:
    result = CliRunner().invoke(main, ["scans", "--help"])
    assert "1e-09<=x<=1000000.0" in result.output
    assert "1000000.0" in _fails_in_one_line(["scans", str(DEMO), "--max-gap", "2e6"])


def test_bootstrap_is_bounded_in_cli_and_library(tmp_path: Path) -> None:
    model = tmp_path / "bottom.json"
    assert (
        CliRunner().invoke(main, ["bottom", "fit", str(DEMO), "--scans", "0:4", "-o", str(model)]).exit_code
        == 0
    )
    line = _fails_in_one_line(["replay", str(DEMO), "--bottom", str(model), "--bootstrap", "1000000000000"])
    assert f"0<=x<={MAX_BOOTSTRAP}" in line
    assert f"at most {MAX_BOOTSTRAP:,}" in " ".join(
        CliRunner().invoke(main, ["replay", "--help"]).output.split()
    )
    with pytest.raises(ConfigError, match=f"bootstrap must be at most {MAX_BOOTSTRAP} replicates"):
        CriterionOptions(bootstrap=10**12)
    CriterionOptions(bootstrap=MAX_BOOTSTRAP)


def test_symbols_are_bounded_in_cli_and_library(tmp_path: Path) -> None:
    line = _fails_in_one_line(
        ["bottom", "fit", str(DEMO), "-o", str(tmp_path / "m.json"), "--symbols", "1000000"]
    )
    assert f"2<=x<={MAX_SYMBOLS}" in line
    assert f"2 to {MAX_SYMBOLS}" in " ".join(
        CliRunner().invoke(main, ["bottom", "fit", "--help"]).output.split()
    )
    for build in (UniformQuantizer, VectorQuantizer):
        with pytest.raises(
            ConfigError, match=f"n_symbols must be an integer from 2 to {MAX_SYMBOLS}, got 1000000"
        ):
            build(1_000_000)


def test_simulated_runs_are_bounded_in_cli_and_library(tmp_path: Path) -> None:
    from sonarlab.sim import simulate

    line = _fails_in_one_line(
        ["simulate", "straight", "-o", str(tmp_path / "s.mcap"), "--set", "duration_s=1e9"]
    )
    assert "more than the 6e+07 samples" in line
    assert "use duration_s <= 6000" in line
    with pytest.raises(ConfigError, match="duration_s=1e\\+09 gives 20000000000 pings"):
        simulate("survey", duration_s=1e9)
    with pytest.raises(ConfigError, match="use duration_s <= 3000"):
        simulate("bottom-only", duration_s=1e9, n_samples=1000)
    assert not (tmp_path / "s.mcap").exists()


def test_a_multi_line_library_message_prints_on_one_line(tmp_path: Path) -> None:
    assert one_line("Parquet magic bytes not found in footer.\nEither the file is corrupted.\n") == (
        "Parquet magic bytes not found in footer. Either the file is corrupted."
    )
    bad = tmp_path / "cut.parquet"
    sl.write_pings(bad, [make_batch(20, 6)])
    bad.write_bytes(bad.read_bytes()[:-9] + b"PAR1")  # a footer length that does not fit
    line = _fails_in_one_line(["info", str(bad)])
    assert str(bad) in line


def test_a_problem_without_an_offset_prints_no_at_none(tmp_path: Path) -> None:
    path = tmp_path / "holes.parquet"
    sl.write_pings(path, [make_batch(20, 6)])
    table = pq.read_table(path)
    angles = table.column("raw_angle").to_pylist()
    angles[3] = None
    index = table.schema.get_field_index("raw_angle")
    table = table.set_column(index, table.schema.field(index), pa.array(angles, type=pa.float64()))
    pq.write_table(table.replace_schema_metadata(pq.read_schema(path).metadata), path)
    with sl.open_log(path) as log, pytest.warns(sl.DataWarning):
        info = log.info()
    assert [p.offset for p in info.problems] == [None]
    result = CliRunner().invoke(main, ["info", str(path)])
    assert result.exit_code == 0, result.output
    assert "@None" not in result.output
    assert "corrupt    1 ping(s) of row group 0 have an empty raw_angle" in result.output


def _long_sweep(path: Path) -> None:
    """A CSV whose scan table is larger than a pipe's buffer."""
    n = 40_000
    up = np.arange(-20.0, 21.0)
    angle = np.resize(np.concatenate([up, up[-2:0:-1]]), n)
    batch = sl.PingBatch(
        t_ns=1_780_308_000_000_000_000 + np.arange(n, dtype=np.int64) * 50_000_000,
        raw_angle=angle,
        angle_rad=np.radians(angle),
        range_start_m=np.zeros(n, np.float32),
        range_step_m=np.full(n, 0.01, np.float32),
        n_samples=np.full(n, 2, np.int32),
        intensities=np.ones((n, 2), np.float32),
        raw_angle_unit="deg",
    )
    sl.write_pings(path, [batch])


def test_output_cut_short_by_its_reader_ends_quietly(tmp_path: Path) -> None:
    path = tmp_path / "long.csv"
    _long_sweep(path)
    proc = subprocess.Popen(
        # -q: a progress bar on stderr (a slow machine passes tqdm's delay) is not what this checks
        [sys.executable, "-m", "sonarlab", "-q", "scans", str(path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert proc.stdout is not None
    assert proc.stderr is not None
    assert proc.stdout.read(100)  # like `| head -c 100`
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 128 + 13  # as a shell reports a tool ended by SIGPIPE
    assert err == ""


def test_the_bound_values_themselves_are_accepted(tmp_path: Path) -> None:
    assert math.isfinite(CriterionOptions(bootstrap=0).level)
    result = CliRunner().invoke(main, ["scans", str(DEMO), "--max-gap", "1e6", "--format", "csv"])
    assert result.exit_code == 0, result.output

from __future__ import annotations

import json
import re
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from sonarlab.cli import main
from tests.conftest import DEMO, EXPORT, ROOT, run_cli

EXPORT_MAP = [
    "--map",
    "angle=Angle (gradian)",
    "--map",
    "angle_unit=grad",
    "--map",
    "intensities=Intensity Value *",
    "--map",
    "ping_rate_hz=25",
]


run = run_cli


COMMANDS = sorted(main.commands)


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_has_help_with_an_example(command: str) -> None:
    text = run(command, "--help")
    assert "Example" in text
    assert f"sonarlab {command}" in text.split("Example", 1)[1]


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_is_in_the_readme(command: str) -> None:
    readme = (ROOT / "README.md").read_text()
    assert f"### `sonarlab {command}`" in readme
    assert f"\nsonarlab {command} " in readme


def test_group_help_and_version() -> None:
    assert "Example" in run("--help")
    assert "sonarlab" in run("--version")


def test_info_on_the_demo_log() -> None:
    out = run("info", str(DEMO))
    assert "format       csv" in out
    assert "pings        806" in out
    assert "time source  header" in out
    assert "mounting     zero=200,direction=1,unit=grad" in out
    assert "-36.00 .. 36.00 deg" in out
    assert "problems     none" in out


def test_info_json() -> None:
    data = json.loads(run("info", str(DEMO), "--json"))
    assert data["n_pings"] == 806
    assert len(data["sha256"]) == 64
    assert data["mounting"] == {"zero": 200.0, "direction": 1, "unit": "grad"}


def test_info_through_a_mapping_and_a_mapping_file(tmp_path: Path) -> None:
    assert "time source  synthesized" in run("info", str(EXPORT), *EXPORT_MAP)
    toml = tmp_path / "ping360.toml"
    toml.write_text(
        'angle = "Angle (gradian)"\nangle_unit = "grad"\nintensities = "Intensity Value *"\n'
        "ping_rate_hz = 10.0\n"
    )
    out = run("info", str(EXPORT), "--mapping", str(toml), "--map", "ping_rate_hz=25")
    assert "duration     9.960 s" in out  # 250 pings at 25 Hz: --map wins over the file


def test_config_file_in_the_working_directory_is_used(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "sonarlab.toml").write_text(
        '[mapping]\nangle = "Angle (gradian)"\nintensities = "Intensity Value *"\nping_rate_hz = 25.0\n'
        '[mounting]\nzero = 200\nunit = "grad"\n'
    )
    monkeypatch.chdir(tmp_path)
    out = run("scans", str(EXPORT))
    assert "3 scans, 1 complete" in out


def test_scans_table_csv_and_json() -> None:
    out = run("scans", str(DEMO))
    assert "11 scans, 9 complete" in out
    assert "reversal" in out and "+1 (to stbd)" in out and "-1 (to port)" in out
    csv = run("scans", str(DEMO), "--format", "csv")
    lines = csv.strip().splitlines()
    assert lines[0].startswith("index,t_start_ns,t_end_ns,n_pings")
    assert len(lines) == 12
    records = json.loads(run("scans", str(DEMO), "--format", "json"))
    assert [r["complete"] for r in records].count(True) == 9


def test_scans_with_a_half_angle_crop_the_sector() -> None:
    records = json.loads(
        run(
            "scans",
            str(EXPORT),
            *EXPORT_MAP,
            "--mounting",
            "zero=200,direction=1,unit=grad",
            "--half-angle",
            "45",
            "--format",
            "json",
        )
    )
    assert all(r["angle_min_deg"] >= -45.001 and r["angle_max_deg"] <= 45.001 for r in records)


def test_pings_export_csv_and_parquet(tmp_path: Path) -> None:
    out_csv = tmp_path / "p.csv"
    assert "wrote 250 pings" in run("pings", str(EXPORT), *EXPORT_MAP, "-o", str(out_csv))
    back = run("info", str(out_csv))
    assert "pings        250" in back and "time source  synthesized" in back
    out_pq = tmp_path / "p.parquet"
    run(
        "pings",
        str(DEMO),
        "-o",
        str(out_pq),
        "--start-ns",
        "1780308000000000000",
        "--stop-ns",
        "1780308001000000000",
    )
    assert pq.read_table(out_pq).num_rows == 20  # one second at 20 Hz


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (
            ["info", "does-not-exist.csv"],
            "does-not-exist.csv: no such file or folder; check the path",
        ),
        (["info", str(EXPORT)], "no mapping describes it"),
        (["info", str(EXPORT), "--mounting", "zero=2,direction=3"], "must be 1 or -1"),
        (["info", str(EXPORT), "--map", "angel=x"], "unknown mapping key 'angel'"),
        (["pings", str(DEMO), "-o", "x.xlsx"], "cannot tell the output format"),
        (
            ["bottom", "fit", str(DEMO), "--scans", "0:4", "-o", "no-such-folder/b.json"],
            "no-such-folder/b.json: no such file or folder; check the path",
        ),
    ],
)
def test_errors_are_one_clear_line(args: list[str], expected: str) -> None:
    out = run(*args, ok=False)
    assert out.startswith("Error: ")
    assert expected in out
    assert out.count("\n") == 1


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["scans", str(DEMO), "--half-angle", "0"], "'--half-angle': 0.0 is not in the range 0.0<x<=180.0"),
        (["scans", str(DEMO), "--half-angle", "200"], "'--half-angle': 200.0 is not in the range"),
        (["scans", str(DEMO), "--jitter", "-1"], "'--jitter': -1.0 is not in the range 0.0<=x<180.0"),
        (["scans", str(DEMO), "--max-gap", "0"], "'--max-gap': 0.0 is not in the range 1e-09<=x<=1000000.0"),
        (["bottom", "fit", str(DEMO), "-o", "m.json", "--half-angle", "-5"], "'--half-angle': -5.0"),
        (["replay", str(DEMO), "--bottom", "MODEL", "--half-angle", "400"], "'--half-angle': 400.0"),
        (["replay", str(DEMO), "--bottom", "MODEL", "--bootstrap", "-3"], "'--bootstrap': -3 is not in"),
    ],
)
def test_options_out_of_range_are_refused_in_the_units_typed(
    tmp_path: Path, args: list[str], message: str
) -> None:
    # Not the library's radians and nanoseconds, nor its hints for Python code.
    model = tmp_path / "bottom.json"
    if "MODEL" in args:
        run("bottom", "fit", str(DEMO), "--scans", "0:4", "-o", str(model))
    out = run(*[str(model) if a == "MODEL" else a for a in args], ok=False)
    assert re.search(r"Error: Invalid value for " + re.escape(message), out), out
    assert "radians" not in out


def test_malformed_row_error_names_the_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("time,angle,v1\n1,10,1\n2,11,x\n")
    out = run(
        "info",
        str(bad),
        "--map",
        "time=time",
        "--map",
        "time_unit=s",
        "--map",
        "angle=angle",
        "--map",
        "angle_unit=deg",
        "--map",
        "intensities=v*",
        ok=False,
    )
    assert f"Error: {bad}:3: column 'v1' holds 'x'" in out


def test_data_warnings_are_printed_as_lines(tmp_path: Path) -> None:
    cut = tmp_path / "cut.csv"
    cut.write_text("time,angle,v1,v2\n1,10,1,2\n2,11,3")
    result = CliRunner().invoke(
        main,
        [
            "-q",
            "info",
            str(cut),
            "--map",
            "time=time",
            "--map",
            "time_unit=s",
            "--map",
            "angle=angle",
            "--map",
            "angle_unit=deg",
            "--map",
            "intensities=v*",
        ],
    )
    assert result.exit_code == 0, result.output
    assert f"warning: {cut}:3: the last line is incomplete" in result.output
    assert "truncated" in result.output


def test_an_existing_output_bag_is_one_line_not_a_traceback(tmp_path: Path) -> None:
    src = ROOT / "data_fixtures" / "mcap-ros2-sonarecho.mcap"
    out = tmp_path / "a.bag"
    run("convert", str(src), str(out))
    before = out.read_bytes()
    text = run("convert", str(src), str(out), ok=False)
    assert "a.bag: already exists, and sonarlab does not overwrite it" in text
    assert out.read_bytes() == before


def test_a_full_disk_is_one_line_not_a_traceback(tmp_path: Path) -> None:
    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full on this system")
    out = tmp_path / "full.csv"
    out.symlink_to("/dev/full")
    text = run("pings", str(DEMO), "-o", str(out), ok=False)
    assert "No space left on device; check the file and its disk" in text


@pytest.mark.parametrize(
    ("error", "expected"),
    [
        (
            PermissionError(13, "Permission denied", "locked.csv"),
            "Error: locked.csv: permission denied; check",
        ),
        (PermissionError(13, "Permission denied"), "Error: permission denied; check that you may read it"),
    ],
)
def test_permission_errors_are_one_line_with_the_fix(error: OSError, expected: str) -> None:
    from sonarlab.cli import SonarlabGroup

    group = SonarlabGroup()

    @group.command()
    def fail() -> None:
        """Raise the error."""
        raise error

    result = CliRunner().invoke(group, ["fail"])
    assert result.exit_code == 1
    assert result.output.startswith(expected), result.output
    assert "Traceback" not in result.output

"""The ``sonarlab`` command line: a thin shell over the library.

Each command parses its options, calls one library function and prints. Library errors become one
line on stderr (``Error: path:line: what; how to fix``) and a non-zero exit, never a traceback;
data warnings are printed as ``warning: ...`` lines.
"""

from __future__ import annotations

import functools
import json
import math
import shutil
import sys
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from datetime import UTC, datetime
from importlib import resources
from pathlib import Path
from typing import Any, TypeVar

import click

from sonarlab._version import __version__
from sonarlab.config import load_settings, parse_key_values, parse_mapping, parse_mounting
from sonarlab.errors import DataWarning, SonarlabError
from sonarlab.io import Log, open_log
from sonarlab.types import LogInfo

__all__ = ["main"]

F = TypeVar("F", bound=Callable[..., Any])

DEFAULT_CONFIG = "sonarlab.toml"


@contextmanager
def _warnings_as_lines() -> Iterator[None]:
    def show(message: Warning | str, category: type[Warning], *_: object, **__: object) -> None:
        prefix = "warning" if issubclass(category, DataWarning) else category.__name__
        click.echo(f"{prefix}: {message}", err=True)

    with warnings.catch_warnings():
        warnings.simplefilter("default")
        warnings.showwarning = show
        yield


class SonarlabGroup(click.Group):
    """A click group that turns library errors into one clear line and a non-zero exit."""

    def invoke(self, ctx: click.Context) -> Any:
        """Run the command, translating sonarlab and file errors for a person."""
        with _warnings_as_lines():
            try:
                return super().invoke(ctx)
            except SonarlabError as err:
                raise click.ClickException(str(err)) from err
            except FileNotFoundError as err:
                text = str(err) if not err.filename else f"{err.filename}: no such file or folder"
                raise click.ClickException(f"{text}; check the path") from err
            except IsADirectoryError as err:
                raise click.ClickException(f"{err.filename}: is a folder, not a file") from err
            except PermissionError as err:
                raise click.ClickException(f"{err.filename}: permission denied") from err


@click.group(cls=SonarlabGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="sonarlab")
@click.option("-q", "--quiet", is_flag=True, help="No progress bars.")
@click.pass_context
def main(ctx: click.Context, quiet: bool) -> None:
    """Analyse scanning profiler sonar logs over pipes and cables.

    Reads pings from sonar logs, assembles them into scans, and replays the Barat & Rendas
    Kullback-Leibler tracking criterion against hand-marked pipe positions.

    \b
    Example:
      sonarlab info dive.csv
      sonarlab scans dive.csv --half-angle 30
    """
    ctx.obj = {"quiet": quiet}


def _log_options(func: F) -> F:
    """Options shared by every command that opens a log."""

    @click.option(
        "--map",
        "map_items",
        multiple=True,
        metavar="KEY=VALUE",
        help="Mapping entry for a CSV or message of your own, e.g. --map angle='Angle (gradian)'. "
        "Repeatable; wins over --mapping and the config file.",
    )
    @click.option(
        "--mapping",
        "mapping_file",
        type=click.Path(exists=True, dir_okay=False, path_type=Path),
        help="TOML file with the mapping keys (or a [mapping] table).",
    )
    @click.option(
        "--mounting",
        metavar="zero=Z,direction=D,unit=U",
        help="Device angle of the sonar axis, +1 if device angles grow to starboard, and the "
        "unit (rad, deg, grad, tritech), e.g. zero=200,direction=1,unit=grad.",
    )
    @click.option(
        "--config",
        "config_file",
        type=click.Path(exists=True, dir_okay=False, path_type=Path),
        help=f"Settings file with [mapping] and [mounting] tables (default: ./{DEFAULT_CONFIG} if present).",
    )
    @click.option("--topic", help="Topic to read, for containers that hold several.")
    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        return func(*args, **kwargs)

    return wrapper  # type: ignore[return-value]


def _open(
    ctx: click.Context,
    path: Path,
    *,
    map_items: tuple[str, ...],
    mapping_file: Path | None,
    mounting: str | None,
    config_file: Path | None,
    topic: str | None,
) -> Log:
    if config_file is None and Path(DEFAULT_CONFIG).is_file():
        config_file = Path(DEFAULT_CONFIG)
    settings = load_settings(config_file)
    mapping: dict[str, Any] = dict(settings.mapping)
    if mapping_file is not None:
        mapping.update(load_settings(mapping_file).mapping)
    if map_items:
        mapping.update(parse_key_values(map_items, what="mapping"))
    mount: dict[str, Any] | None = dict(settings.mounting) if settings.mounting else None
    if mounting:
        mount = {**(mount or {}), **parse_key_values(mounting, what="mounting")}
    return open_log(
        path,
        topic=topic,
        mounting=None if mount is None else parse_mounting(mount),
        mapping=parse_mapping(mapping) if mapping else None,
        progress=not ctx.obj["quiet"],
    )


def _iso(t_ns: int | None) -> str:
    if t_ns is None:
        return "-"
    stamp = datetime.fromtimestamp(t_ns // 1_000_000_000, tz=UTC)
    return f"{stamp:%Y-%m-%dT%H:%M:%S}.{t_ns % 1_000_000_000 // 1_000_000:03d}Z"


def _info_lines(info: LogInfo) -> list[str]:
    deg = math.degrees
    lines = [
        f"file         {info.path}",
        f"format       {info.format}",
        f"size         {info.size_bytes:,} bytes",
        f"sha256       {info.sha256}",
        f"pings        {info.n_pings:,}",
        f"start        {_iso(info.t_start_ns)}  ({info.t_start_ns} ns)",
        f"end          {_iso(info.t_end_ns)}  ({info.t_end_ns} ns)",
        f"duration     {info.duration_s:.3f} s",
        f"time source  {info.time_source}",
        f"angle unit   {info.raw_angle_unit}",
        f"mounting     {info.mounting.describe()}",
    ]
    if info.n_pings:
        lines += [
            (
                f"angles       {deg(info.angle_min_rad):.2f} .. {deg(info.angle_max_rad):.2f} deg "
                "(0 = sonar axis, + = starboard)"
            ),
            f"samples      {info.n_samples_min} .. {info.n_samples_max} per ping",
            f"range step   {info.range_step_m:.4g} m"
            if math.isfinite(info.range_step_m)
            else "range step   unknown (give range_step_m in the mapping)",
        ]
    for topic in info.topics:
        lines.append(f"topic        {topic.name}  {topic.message_type}  {topic.message_count:,} messages")
    if info.problems:
        lines.append(f"problems     {len(info.problems)}")
        lines += [
            f"  {p.kind:<10} {'line ' + str(p.line) if p.line else '@' + str(p.offset)}: {p.message}"
            for p in info.problems
        ]
    else:
        lines.append("problems     none")
    return lines


@main.command()
@click.argument("log", type=click.Path(path_type=Path))
@_log_options
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@click.pass_context
def info(ctx: click.Context, /, log: Path, as_json: bool, **options: Any) -> None:
    """Summarize a log: format, SHA-256, pings, time span, angles, samples, problems.

    \b
    Examples:
      sonarlab info dive.csv
      sonarlab info ping360.csv --map angle='Angle (gradian)' --map angle_unit=grad \\
          --map intensities='Intensity Value *' --map ping_rate_hz=25
    """
    summary = _open(ctx, log, **options).info()
    if as_json:
        from dataclasses import asdict  # noqa: PLC0415

        data = asdict(summary)
        data["metadata"] = dict(summary.metadata)
        click.echo(json.dumps(data, indent=2, default=_json_default))
    else:
        click.echo("\n".join(_info_lines(summary)))


def _json_default(value: object) -> object:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return str(value)


@main.command()
@click.argument("log", type=click.Path(path_type=Path))
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="Output file: .csv (sonarlab's own CSV, readable back) or .parquet.",
)
@click.option("--start-ns", type=int, help="First time to keep (ns since the epoch, inclusive).")
@click.option("--stop-ns", type=int, help="Time to stop at (ns since the epoch, exclusive).")
@_log_options
@click.pass_context
def pings(
    ctx: click.Context,
    /,
    log: Path,
    output: Path,
    start_ns: int | None,
    stop_ns: int | None,
    **options: Any,
) -> None:
    """Export a log's pings, one row per ping, to CSV or Parquet.

    \b
    Example:
      sonarlab pings dive.csv -o dive-pings.parquet
    """
    from sonarlab.io.writers import write_pings  # noqa: PLC0415

    opened = _open(ctx, log, **options)
    summary = opened.info()
    n = write_pings(
        output,
        opened.pings(start_ns, stop_ns),
        max_samples=summary.n_samples_max,
        time_source=summary.time_source,
        mounting=opened.mounting,
        metadata={"source_sha256": summary.sha256, "source_format": summary.format},
    )
    click.echo(f"wrote {n:,} pings to {output}")


@main.command()
@click.argument("log", type=click.Path(path_type=Path))
@click.option(
    "--half-angle",
    type=float,
    metavar="DEG",
    help="Half-width of the scanned sector in degrees: pings beyond it are left out, and a scan "
    "is complete when it spans [-DEG, DEG].",
)
@click.option(
    "--jitter",
    type=float,
    default=2.0,
    show_default=True,
    metavar="DEG",
    help="Back-steps smaller than this are angle jitter, not a sweep reversal.",
)
@click.option(
    "--max-gap",
    type=float,
    metavar="S",
    help="A pause longer than this (seconds) ends a scan (default: from the ping rate).",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["table", "csv", "json"]),
    default="table",
    show_default=True,
    help="Output format.",
)
@_log_options
@click.pass_context
def scans(
    ctx: click.Context,
    /,
    log: Path,
    half_angle: float | None,
    jitter: float,
    max_gap: float | None,
    fmt: str,
    **options: Any,
) -> None:
    """List a log's scans: index, start, end, pings, angle range, direction, complete.

    Angles are in degrees in the scan convention (0 = sonar axis, + = starboard).

    \b
    Example:
      sonarlab scans dive.csv --half-angle 30 --mounting zero=200,direction=1,unit=grad
    """
    from sonarlab.scans import assemble_scans, scan_table  # noqa: PLC0415

    opened = _open(ctx, log, **options)
    table = scan_table(
        assemble_scans(
            opened.pings(),
            half_angle_rad=None if half_angle is None else math.radians(half_angle),
            jitter_rad=math.radians(jitter),
            max_gap_ns=None if max_gap is None else round(max_gap * 1e9),
        )
    )
    if fmt == "csv":
        click.echo(table.to_csv(index=False), nl=False)
    elif fmt == "json":
        click.echo(table.to_json(orient="records", indent=2))
    elif table.empty:
        click.echo("no scans: the log holds no pings")
    else:
        shown = table.assign(
            start=[_iso(t) for t in table["t_start_ns"]],
            end=[_iso(t) for t in table["t_end_ns"]],
            angles_deg=[
                f"{a:7.2f} .. {b:7.2f}"
                for a, b in zip(table["angle_min_deg"], table["angle_max_deg"], strict=True)
            ],
            direction=["+1 (to stbd)" if d > 0 else "-1 (to port)" for d in table["direction"]],
            complete=["yes" if c else "no" for c in table["complete"]],
        )[["index", "start", "end", "n_pings", "angles_deg", "direction", "complete", "end_reason"]]
        click.echo(shown.to_string(index=False))
        done = int(table["complete"].sum())
        click.echo(f"{len(table)} scans, {done} complete")


@main.command()
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("sonarlab-demo"),
    show_default=True,
    help="Folder for the demo's files.",
)
@click.pass_context
def demo(ctx: click.Context, /, out: Path) -> None:
    """Run sonarlab end to end on bundled data, with no data of your own.

    This version reads the bundled Ping360-style log and lists its scans. The full demo (coming
    with the simulator and criterion) will simulate a bottom-only pass and a survey along a pipe,
    fit the bottom model, load the ground truth as labels, replay the criterion, evaluate it and
    build the HTML report in --out.

    \b
    Example:
      sonarlab demo --out /tmp/sonarlab-demo
    """
    from sonarlab.scans import assemble_scans  # noqa: PLC0415

    click.echo("sonarlab demo: the full pipeline (simulate, fit the bottom model, label, replay,")
    click.echo("evaluate, report) arrives with later versions; for now it reads a bundled log.")
    out.mkdir(parents=True, exist_ok=True)
    target = out / "demo-ping360.csv"
    source = resources.files("sonarlab") / "data" / "demo-ping360.csv"
    with resources.as_file(source) as src:
        shutil.copyfile(src, target)
    click.echo(f"\n$ sonarlab info {target}")
    opened = open_log(target, progress=not ctx.obj["quiet"])
    click.echo("\n".join(_info_lines(opened.info())))
    found = list(assemble_scans(opened.pings()))
    done = sum(s.complete for s in found)
    click.echo(f"\n$ sonarlab scans {target}")
    click.echo(f"{len(found)} scans, {done} complete (run the command above for the table)")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

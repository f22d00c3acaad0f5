"""``sonarlab info``, ``pings``, ``convert`` and ``scans``: what a log holds, and its pings out."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, get_args

import click

from sonarlab.cli.options import (
    GAP_S,
    HALF_ANGLE_DEG,
    JITTER_DEG,
    iso_time,
    log_options,
    open_from,
    table_format_option,
)
from sonarlab.io.writers import Dialect, MessageKind, Storage, WriteFormat
from sonarlab.types import LogInfo


def _where(line: int | None, offset: int | None) -> str:
    """Where a problem is: ``line N: ``, ``@OFFSET: `` or nothing when the reader does not say."""
    if line is not None:
        return f"line {line}: "
    return "" if offset is None else f"@{offset}: "


def _info_lines(info: LogInfo) -> list[str]:
    deg = math.degrees
    lines = [
        f"file         {info.path}",
        f"format       {info.format}",
        f"size         {info.size_bytes:,} bytes",
        f"sha256       {info.sha256}",
        f"pings        {info.n_pings:,}",
        f"start        {iso_time(info.t_start_ns)}  ({info.t_start_ns} ns)",
        f"end          {iso_time(info.t_end_ns)}  ({info.t_end_ns} ns)",
        f"duration     {info.duration_s:.3f} s"
        + (f"  ({(info.n_pings - 1) / info.duration_s:.2f} pings/s)" if info.duration_s > 0 else ""),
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
        span = ""
        if topic.t_start_ns is not None and topic.t_end_ns is not None and topic.message_count > 1:
            seconds = (topic.t_end_ns - topic.t_start_ns) / 1e9
            rate = (topic.message_count - 1) / seconds if seconds > 0 else math.nan
            span = f", {seconds:.1f} s, {rate:.1f} Hz"
        reader = f"read as {topic.adapter}" if topic.adapter else "not sonar"
        lines.append(
            f"topic        {topic.name}  {topic.message_type}  "
            f"{topic.message_count:,} messages{span}  ({reader})"
        )
    if info.problems:
        lines.append(f"problems     {len(info.problems)}")
        lines += [f"  {p.kind:<10} {_where(p.line, p.offset)}{p.message}" for p in info.problems]
    else:
        lines.append("problems     none")
    return lines


@click.command()
@click.argument("log", type=click.Path(path_type=Path))
@log_options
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
    from sonarlab.scans import assemble_scans, scan_table, scanning_mode  # noqa: PLC0415

    opened = open_from(ctx, log, **options)
    summary = opened.info()
    table = scan_table(assemble_scans(opened.pings()))
    scanning = {
        "mode": scanning_mode(table),
        "n_scans": len(table),
        "n_complete": int(table["complete"].sum()) if len(table) else 0,
    }
    if as_json:
        from dataclasses import asdict  # noqa: PLC0415

        data = asdict(summary)
        data["metadata"] = dict(summary.metadata)
        data["scanning"] = scanning
        click.echo(json.dumps(data, indent=2, default=_json_default))
    else:
        lines = _info_lines(summary)
        at = next(i for i, ln in enumerate(lines) if ln.startswith("problems"))
        lines[at:at] = [
            f"scanning     {scanning['mode']}",
            f"scans        {scanning['n_scans']:,} ({scanning['n_complete']:,} complete)",
        ]
        click.echo("\n".join(lines))


def _json_default(value: object) -> object:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return str(value)


@click.command()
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
@log_options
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

    opened = open_from(ctx, log, **options)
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


@click.command()
@click.argument("log", type=click.Path(path_type=Path))
@click.argument("output", type=click.Path(path_type=Path))
@click.option(
    "--format",
    "fmt",
    type=click.Choice(get_args(WriteFormat)),
    help="Output format (default: from OUTPUT's suffix: .csv .parquet .mcap .bag, or a folder for ROS2).",
)
@click.option(
    "--message",
    type=click.Choice(get_args(MessageKind)),
    default="raw_sonar_image",
    show_default=True,
    help="ROS message type for MCAP and bags: marine_acoustic_msgs/RawSonarImage (lossless) or the "
    "Ping360 driver's SonarEcho.",
)
@click.option(
    "--dialect",
    type=click.Choice(get_args(Dialect)),
    default="ros2",
    show_default=True,
    help="ROS flavour of an MCAP output.",
)
@click.option(
    "--storage",
    type=click.Choice(get_args(Storage)),
    default="sqlite3",
    show_default=True,
    help="Storage of a ROS2 bag output.",
)
@click.option("--out-topic", default="/sonar", show_default=True, help="Topic of the pings in the output.")
@click.option("--start-ns", type=int, help="First time to keep (ns since the epoch, inclusive).")
@click.option("--stop-ns", type=int, help="Time to stop at (ns since the epoch, exclusive).")
@log_options
@click.pass_context
def convert(
    ctx: click.Context,
    /,
    log: Path,
    output: Path,
    fmt: str | None,
    message: str,
    dialect: str,
    storage: str,
    out_topic: str,
    start_ns: int | None,
    stop_ns: int | None,
    **options: Any,
) -> None:
    """Convert a log to another format: MCAP, ROS1 bag, ROS2 bag, CSV or Parquet.

    The output keeps every sample, the mounting, the speed of sound and where it came from, so
    it reads back to the same pings. An MCAP embeds its message schema, so Foxglove-style viewers
    open it.

    \b
    Examples:
      sonarlab convert 20260601-100000000.bin dive.mcap
      sonarlab convert dive.bag dive-ros2 --storage mcap --message sonar_echo
      sonarlab convert dive.mcap dive.csv --topic /ping360/echo
    """
    from sonarlab.io.writers import convert as convert_log  # noqa: PLC0415

    opened = open_from(ctx, log, **options)
    n = convert_log(
        opened,
        output,
        format=fmt,  # type: ignore[arg-type]
        start_ns=start_ns,
        stop_ns=stop_ns,
        message=message,  # type: ignore[arg-type]
        dialect=dialect,  # type: ignore[arg-type]
        storage=storage,  # type: ignore[arg-type]
        topic=out_topic,
    )
    click.echo(f"wrote {n:,} pings to {output}")


@click.command()
@click.argument("log", type=click.Path(path_type=Path))
@click.option(
    "--half-angle",
    type=HALF_ANGLE_DEG,
    metavar="DEG",
    help="Half-width of the scanned sector in degrees: pings beyond it are left out, and a scan "
    "is complete when it spans [-DEG, DEG].",
)
@click.option(
    "--jitter",
    type=JITTER_DEG,
    default=2.0,
    show_default=True,
    metavar="DEG",
    help="Back-steps smaller than this are angle jitter, not a sweep reversal.",
)
@click.option(
    "--max-gap",
    type=GAP_S,
    metavar="S",
    help="A pause longer than this (seconds) ends a scan (default: from the ping rate).",
)
@table_format_option
@log_options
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
    """List a log's scans: index, start, end, pings, angles swept, direction, complete, why it ended.

    Angles are in degrees in the scan convention (0 = sonar axis, + = starboard). A scan's angles
    are the span it sweeps, from its port end to its starboard end, with its width: a sector
    across the +-180 seam reads "177.30 .. -177.00" (5.70 wide). CSV and JSON give each angle to
    1e-6 degree.

    \b
    Examples:
      sonarlab scans dive.csv --half-angle 30 --mounting zero=200,direction=1,unit=grad
      sonarlab scans dive.csv --format csv > scans.csv
    """
    from sonarlab.scans import assemble_scans, scan_table  # noqa: PLC0415
    from sonarlab.scantable import ANGLE_DECIMALS  # noqa: PLC0415

    opened = open_from(ctx, log, **options)
    table = scan_table(
        assemble_scans(
            opened.pings(),
            half_angle_rad=None if half_angle is None else math.radians(half_angle),
            jitter_rad=math.radians(jitter),
            max_gap_ns=None if max_gap is None else round(max_gap * 1e9),
        )
    )
    angles = [c for c in table.columns if c.startswith("angle_")]
    if fmt == "csv":
        click.echo(table.round(dict.fromkeys(angles, ANGLE_DECIMALS)).to_csv(index=False), nl=False)
    elif fmt == "json":
        rounded = table.round(dict.fromkeys(angles, ANGLE_DECIMALS))
        click.echo(rounded.to_json(orient="records", indent=2))
    elif table.empty:
        click.echo("no scans: the log holds no pings")
    else:
        shown = table.assign(
            start=[iso_time(t) for t in table["t_start_ns"]],
            end=[iso_time(t) for t in table["t_end_ns"]],
            angles_deg=[
                f"{a:7.2f} .. {b:7.2f}"
                for a, b in zip(table["angle_start_deg"], table["angle_end_deg"], strict=True)
            ],
            width_deg=[f"{w:6.2f}" for w in table["angle_width_deg"]],
            direction=["+1 (to stbd)" if d > 0 else "-1 (to port)" for d in table["direction"]],
            complete=["yes" if c else "no" for c in table["complete"]],
        )[
            [
                "index",
                "start",
                "end",
                "n_pings",
                "angles_deg",
                "width_deg",
                "direction",
                "complete",
                "end_reason",
            ]
        ]
        click.echo(shown.to_string(index=False))
        done = int(table["complete"].sum())
        click.echo(f"{len(table)} scans, {done} complete")

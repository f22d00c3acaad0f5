"""The ``sonarlab`` command line: a thin shell over the library.

Each command parses its options, calls one library function and prints. Library errors become one
line on stderr (``Error: path:line: what; how to fix``) and a non-zero exit, never a traceback;
data warnings are printed as ``warning: ...`` lines.
"""

from __future__ import annotations

import functools
import json
import math
import sqlite3
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TypeVar, get_args

import click

from sonarlab._version import __version__
from sonarlab.config import load_settings, parse_key_values, parse_mapping, parse_mounting
from sonarlab.criterion import DIVERGENCES
from sonarlab.errors import DataWarning, SonarlabError
from sonarlab.io import Log, open_log
from sonarlab.io.writers import Dialect, MessageKind, Storage, WriteFormat
from sonarlab.quantize import DEFAULT_KIND, DEFAULT_SYMBOLS, QUANTIZER_KINDS
from sonarlab.types import FieldMapping, LogInfo, Mounting

__all__ = ["main"]

F = TypeVar("F", bound=Callable[..., Any])

DEFAULT_CONFIG = "sonarlab.toml"

# Ranges of the options in the user's units, so that a bad value is refused naming the option
# (the library would refuse it too, but in radians and nanoseconds, with hints for Python).
_HALF_ANGLE_DEG = click.FloatRange(0.0, 180.0, min_open=True)
_JITTER_DEG = click.FloatRange(0.0, 180.0, max_open=True)
_GAP_S = click.FloatRange(1e-9)  # the gap is taken in whole nanoseconds, at least one


@contextmanager
def _warnings_as_lines() -> Iterator[None]:
    seen: set[str] = set()

    def show(message: Warning | str, category: type[Warning], *_: object, **__: object) -> None:
        prefix = "warning" if issubclass(category, DataWarning) else category.__name__
        line = f"{prefix}: {message}"
        if line not in seen:  # a command that reads a log twice reports its damage once
            seen.add(line)
            click.echo(line, err=True)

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
            except FileExistsError as err:
                text = err.filename or str(err)
                raise click.ClickException(
                    f"{text}: already exists, and sonarlab does not overwrite it; choose another name "
                    "or remove it first"
                ) from err
            except IsADirectoryError as err:
                raise click.ClickException(f"{err.filename}: is a folder, not a file") from err
            except PermissionError as err:
                where = f"{err.filename}: " if err.filename else ""
                raise click.ClickException(
                    f"{where}permission denied; check that you may read it (or write, for an output)"
                ) from err
            except OSError as err:  # a full disk, a lost network share, ...
                where = f"{err.filename}: " if err.filename else ""
                text = f"{where}{err.strerror or err}; check the file and its disk"
                raise click.ClickException(text) from err
            except UnicodeDecodeError as err:
                raise click.ClickException(
                    f"a text file is not UTF-8 ({err.reason} at byte {err.start}); save it as UTF-8"
                ) from err
            except sqlite3.Error as err:
                raise click.ClickException(
                    f"SQLite: {err}; check that the file is a label store and that its disk is writable"
                ) from err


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


_table_format_option = click.option(
    "--format",
    "fmt",
    type=click.Choice(["table", "csv", "json"]),
    default="table",
    show_default=True,
    help="Output format.",
)
"""``--format table|csv|json`` of the commands that print a table."""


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


def _mounting_and_mapping(
    *,
    map_items: tuple[str, ...],
    mapping_file: Path | None,
    mounting: str | None,
    config_file: Path | None,
) -> tuple[Mounting | None, FieldMapping | None]:
    """The mounting and mapping the log options give: --map over --mapping over the config file."""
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
    return (None if mount is None else parse_mounting(mount)), (parse_mapping(mapping) if mapping else None)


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
    mount, mapping = _mounting_and_mapping(
        map_items=map_items, mapping_file=mapping_file, mounting=mounting, config_file=config_file
    )
    return open_log(path, topic=topic, mounting=mount, mapping=mapping, progress=not ctx.obj["quiet"])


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
    from sonarlab.scans import assemble_scans, scan_table, scanning_mode  # noqa: PLC0415

    opened = _open(ctx, log, **options)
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
@_log_options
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

    opened = _open(ctx, log, **options)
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


@main.command()
@click.argument("log", type=click.Path(path_type=Path))
@click.option(
    "--half-angle",
    type=_HALF_ANGLE_DEG,
    metavar="DEG",
    help="Half-width of the scanned sector in degrees: pings beyond it are left out, and a scan "
    "is complete when it spans [-DEG, DEG].",
)
@click.option(
    "--jitter",
    type=_JITTER_DEG,
    default=2.0,
    show_default=True,
    metavar="DEG",
    help="Back-steps smaller than this are angle jitter, not a sweep reversal.",
)
@click.option(
    "--max-gap",
    type=_GAP_S,
    metavar="S",
    help="A pause longer than this (seconds) ends a scan (default: from the ping rate).",
)
@_table_format_option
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


@main.group()
def bottom() -> None:
    """Fit and inspect sea-bottom models (p1, the distribution of seabed returns).

    \b
    Examples:
      sonarlab bottom fit bottom-pass.mcap --scans 0:30 -o bottom.json
      sonarlab bottom show bottom.json
    """


@bottom.command("fit")
@click.argument("log", type=click.Path(path_type=Path))
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="Model file (JSON).",
)
@click.option(
    "--scans",
    "scan_range",
    metavar="START:STOP",
    help="Fit on scans START..STOP-1 only (indices as `sonarlab scans` lists them).",
)
@click.option("--start-ns", type=int, help="Fit on pings at or after this time (ns since the epoch).")
@click.option("--stop-ns", type=int, help="Fit on pings before this time (ns since the epoch).")
@click.option(
    "--half-angle", type=_HALF_ANGLE_DEG, metavar="DEG", help="Half-width of the scanned sector in degrees."
)
@click.option(
    "--symbols",
    "n_symbols",
    type=int,
    default=DEFAULT_SYMBOLS,
    show_default=True,
    help="L, the number of symbols.",
)
@click.option(
    "--quantizer",
    type=click.Choice(QUANTIZER_KINDS),
    default=DEFAULT_KIND,
    show_default=True,
    help="How feature vectors become symbols.",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the quantizer's fit.")
@_log_options
@click.pass_context
def bottom_fit(
    ctx: click.Context,
    /,
    log: Path,
    output: Path,
    scan_range: str | None,
    start_ns: int | None,
    stop_ns: int | None,
    half_angle: float | None,
    n_symbols: int,
    quantizer: str,
    seed: int,
    **options: Any,
) -> None:
    """Learn p1 from a stretch of a log that shows only seabed (no pipe).

    The paper learns p1 "beforehand, for instance by manually driving the robot in neighboring
    regions": choose such a stretch with --scans or --start-ns/--stop-ns.

    \b
    Example:
      sonarlab bottom fit dive.mcap --scans 0:30 -o bottom.json
    """
    from sonarlab.replay import fit_bottom, parse_scan_range  # noqa: PLC0415

    opened = _open(ctx, log, **options)
    model = fit_bottom(
        opened,
        scans=None if scan_range is None else parse_scan_range(scan_range),
        start_ns=start_ns,
        stop_ns=stop_ns,
        half_angle_rad=None if half_angle is None else math.radians(half_angle),
        quantizer=quantizer,  # type: ignore[arg-type]
        n_symbols=n_symbols,
        seed=seed,
    )
    model.save(output)
    prov = model.provenance
    click.echo(f"fitted p1 on {prov.n_pings:,} pings of {len(prov.scans)} scans; L = {model.n_symbols}")
    click.echo(f"wrote {output}")


@bottom.command("show")
@click.argument("model_file", type=click.Path(exists=True, dir_okay=False, path_type=Path))
def bottom_show(model_file: Path) -> None:
    """Print a bottom model: p1, its features, quantizer and provenance.

    \b
    Example:
      sonarlab bottom show bottom.json
    """
    from sonarlab.criterion import BottomModel  # noqa: PLC0415

    model = BottomModel.load(model_file)
    prov = model.provenance
    click.echo(f"model        {model_file}")
    click.echo(f"symbols      L = {model.n_symbols} ({type(model.quantizer).__name__})")
    click.echo(f"features     {', '.join(model.features.names)}")
    click.echo("p1           " + " ".join(f"{p:.3f}" for p in model.p1))
    click.echo(f"trained on   {prov.n_pings:,} pings of {len(prov.scans)} scans")
    click.echo(f"source log   {prov.source_sha256 or 'scans (no log)'}")
    click.echo(f"divergence   {model.options.divergence}, at least {model.options.min_pings} pings per half")


@main.command("replay")
@click.argument("log", type=click.Path(path_type=Path))
@click.option(
    "--bottom",
    "model_file",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    required=True,
    help="Bottom model from `sonarlab bottom fit`.",
)
@click.option(
    "-o", "--output", type=click.Path(dir_okay=False, path_type=Path), help="Results file: .csv or .parquet."
)
@click.option(
    "--half-angle", type=_HALF_ANGLE_DEG, metavar="DEG", help="Half-width of the scanned sector in degrees."
)
@click.option(
    "--divergence",
    type=click.Choice(DIVERGENCES),
    help="D in eps = D(v+||p1) - D(v-||p1) (default: the model's, kl).",
)
@click.option(
    "--bootstrap",
    type=click.IntRange(min=0),
    default=0,
    show_default=True,
    help="Bootstrap replicates per scan (0: none).",
)
@click.option("--start-ns", type=int, help="Only pings at or after this time (ns since the epoch).")
@click.option("--stop-ns", type=int, help="Only pings before this time (ns since the epoch).")
@_log_options
@click.pass_context
def replay_cmd(
    ctx: click.Context,
    /,
    log: Path,
    model_file: Path,
    output: Path | None,
    half_angle: float | None,
    divergence: str | None,
    bootstrap: int,
    start_ns: int | None,
    stop_ns: int | None,
    **options: Any,
) -> None:
    """Replay the tracking criterion over a log: eps for every scan (paper eq. 6).

    eps > 0 means the pipe is to starboard of the sonar axis, eps < 0 to port.

    \b
    Example:
      sonarlab replay dive.mcap --bottom bottom.json -o eps.csv
    """
    from dataclasses import replace  # noqa: PLC0415

    from sonarlab.criterion import BottomModel  # noqa: PLC0415
    from sonarlab.replay import replay  # noqa: PLC0415

    if output is not None and output.suffix.lower() not in (".csv", ".parquet", ".pq"):
        raise click.ClickException(f"{output}: write the results as .csv or .parquet")
    model = BottomModel.load(model_file)
    opts = model.options
    if divergence is not None:
        opts = replace(opts, divergence=divergence)  # type: ignore[arg-type]
    if bootstrap:
        opts = replace(opts, bootstrap=bootstrap)
    opened = _open(ctx, log, **options)
    table = replay(
        opened,
        model,
        half_angle_rad=None if half_angle is None else math.radians(half_angle),
        options=opts,
        start_ns=start_ns,
        stop_ns=stop_ns,
        progress=not ctx.obj["quiet"],
    )
    ok = table["status"].isin(["ok", "incomplete"])
    pos = int((table["eps"] > 0).sum())
    neg = int((table["eps"] < 0).sum())
    click.echo(
        f"{len(table)} scans, eps for {int(ok.sum())}: {pos} starboard (eps > 0), {neg} port (eps < 0)"
    )
    if ok.any():
        click.echo(f"median |eps| {table.loc[ok, 'eps'].abs().median():.3f}")
    for status, count in table.loc[~ok, "status"].value_counts().items():
        click.echo(f"  {count} scans without eps: {status}")
    if output is not None:
        if output.suffix.lower() == ".csv":
            table.to_csv(output, index=False)
        else:
            table.to_parquet(output, index=False)
        click.echo(f"wrote {output}")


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
    """Run the whole of sonarlab on simulated data, with no data of your own.

    Simulates a bottom-only pass and a survey pass along a pipe (written as MCAP), fits the
    sea-bottom model on the first, loads the simulator's ground truth into a label store, replays
    the criterion over the survey, evaluates the sign of eps against the labels and builds the
    HTML report, all in --out. At the end it prints the headline, where each file is, and the
    commands that redo each step by hand. Takes well under a minute.

    \b
    Example:
      sonarlab demo --out /tmp/sonarlab-demo
    """
    from sonarlab.demo import run_demo  # noqa: PLC0415

    result = run_demo(out, progress=not ctx.obj["quiet"], echo=click.echo)
    click.echo(f"\n{result.evaluation.headline()}")
    click.echo("\nfiles:")
    for what, path in (
        ("report", result.report),
        ("logs", f"{result.bottom_log}, {result.survey_log}"),
        ("label store", result.store),
        ("bottom model", result.model),
        ("eps per scan", result.results),
    ):
        click.echo(f"  {what:<13} {path}")
    click.echo("\neach step by hand:")
    for command in result.commands:
        click.echo(f"  {command}")


# Commands that live in their own modules; they import the helpers above, so they load last.
from sonarlab import cli_eval, cli_label, cli_sim  # noqa: E402, F401

"""Options and option handling shared by the commands: the log options, tables, ranges."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TypeVar

import click

from sonarlab.config import AUTO, load_settings, parse_key_values, parse_mapping, parse_mounting
from sonarlab.io import Log, open_log
from sonarlab.types import FieldMapping, Mounting

F = TypeVar("F", bound=Callable[..., Any])

DEFAULT_CONFIG = "sonarlab.toml"


class FiniteFloatRange(click.FloatRange):
    """A float range that also refuses ``nan`` and ``inf`` (click's FloatRange lets ``nan`` by)."""

    name = "float range"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        """Parse the value, check the range, and refuse what is not finite."""
        number = super().convert(value, param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        return number


# Ranges of the options in the user's units, so that a bad value is refused naming the option
# (the library would refuse it too, but in radians and nanoseconds, with hints for Python).
HALF_ANGLE_DEG = FiniteFloatRange(0.0, 180.0, min_open=True)
JITTER_DEG = FiniteFloatRange(0.0, 180.0, max_open=True)
DEAD_BAND_DEG = FiniteFloatRange(0.0, 180.0)
ANGLE_DEG = FiniteFloatRange(-180.0, 180.0)
GAP_S = FiniteFloatRange(1e-9, 1e6)  # whole nanoseconds, at least one; at most 11.6 days


table_format_option = click.option(
    "--format",
    "fmt",
    type=click.Choice(["table", "csv", "json"]),
    default="table",
    show_default=True,
    help="Output format.",
)
"""``--format table|csv|json`` of the commands that print a table."""


def log_options(func: F) -> F:
    """Options shared by every command that opens a log."""

    @click.option(
        "--map",
        "map_items",
        multiple=True,
        metavar="KEY=VALUE",
        help="Mapping entry for a CSV or message of your own, e.g. --map angle='Angle (gradian)'. "
        "Repeatable; wins over --mapping and the config file. --map auto reads a sonar topic of an "
        "unknown type with the mapping `sonarlab map` suggests (keys given beside it win).",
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


def mounting_and_mapping(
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
    auto = any(item.strip().lower() == AUTO for item in map_items)
    items = tuple(item for item in map_items if item.strip().lower() != AUTO)
    if items:
        mapping.update(parse_key_values(items, what="mapping"))
    mount: dict[str, Any] | None = dict(settings.mounting) if settings.mounting else None
    if mounting:
        mount = {**(mount or {}), **parse_key_values(mounting, what="mounting")}
    parsed = parse_mapping(mapping, auto=auto) if mapping or auto else None
    return (None if mount is None else parse_mounting(mount)), parsed


def open_from(
    ctx: click.Context,
    path: Path,
    *,
    map_items: tuple[str, ...],
    mapping_file: Path | None,
    mounting: str | None,
    config_file: Path | None,
    topic: str | None,
) -> Log:
    """Open a log with the mounting and mapping the log options give."""
    mount, mapping = mounting_and_mapping(
        map_items=map_items, mapping_file=mapping_file, mounting=mounting, config_file=config_file
    )
    return open_log(path, topic=topic, mounting=mount, mapping=mapping, progress=not ctx.obj["quiet"])


def iso_time(t_ns: int | None) -> str:
    """A time in ns since the epoch as ISO 8601 UTC to the millisecond (``-`` for none)."""
    if t_ns is None:
        return "-"
    stamp = datetime.fromtimestamp(t_ns // 1_000_000_000, tz=UTC)
    return f"{stamp:%Y-%m-%dT%H:%M:%S}.{t_ns % 1_000_000_000 // 1_000_000:03d}Z"


FIGURE_SUFFIXES = (".png", ".svg", ".pdf")


def radians_or_none(deg: float | None) -> float | None:
    """Degrees to radians, keeping ``None``."""
    return None if deg is None else math.radians(deg)


def bottom_option(required: bool) -> Callable[[F], F]:
    """``--bottom MODEL``: a bottom model file from ``sonarlab bottom fit``."""
    return click.option(
        "--bottom",
        "model_file",
        type=click.Path(exists=True, dir_okay=False, path_type=Path),
        required=required,
        help="Bottom model from `sonarlab bottom fit`.",
    )


def labels_option(required: bool) -> Callable[[F], F]:
    """``--labels STORE``: a label store file."""
    return click.option(
        "--labels",
        "labels_file",
        type=click.Path(exists=True, dir_okay=False, path_type=Path),
        required=required,
        help="Label store (SQLite file from `sonarlab label`).",
    )


label_set_option = click.option(
    "--label-set", help="Label set to use (needed when the store holds several for the log)."
)
half_angle_option = click.option(
    "--half-angle",
    type=HALF_ANGLE_DEG,
    metavar="DEG",
    help="Half-width of the scanned sector in degrees.",
)
dead_band_option = click.option(
    "--dead-band",
    type=DEAD_BAND_DEG,
    default=0.0,
    show_default=True,
    metavar="DEG",
    help="Pipe angles within this many degrees of the sonar axis give no side and are not evaluated.",
)
output_figure_option = click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="Figure file: .png, .svg or .pdf.",
)
scan_option = click.option(
    "--scan",
    "scan_index",
    type=int,
    required=True,
    help="Index of the scan (as `sonarlab scans` lists them).",
)

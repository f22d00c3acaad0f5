"""``sonarlab map``: the mapping and mounting that would read a log, and what they rest on."""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from sonarlab.cli.options import log_options, mounting_and_mapping

if TYPE_CHECKING:
    from sonarlab.io.base import Log
    from sonarlab.io.suggest import Candidate, Suggestion

_SHOWN_TOPICS = 8


@click.command("map")
@click.argument("log", type=click.Path(path_type=Path))
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Write the mapping and mounting as a sonarlab.toml, which --config reads.",
)
@click.option("--force", is_flag=True, help="Replace an existing output file.")
@log_options
@click.pass_context
def map_cmd(ctx: click.Context, /, log: Path, output: Path | None, force: bool, **options: Any) -> None:
    """Suggest the mapping and mounting that read a log, with what they rest on.

    Ranks the log's topics by how much they look like a sonar (an array of at least 50 samples a
    message, an angle-like field that turns, a steady rate), infers the angle unit from the field's
    name and its first values (0..399 gradians, 0..6399 Tritech steps, +-pi radians, 0..360
    degrees), finds the range step, and prints the mapping and mounting with the evidence.
    Nothing is applied to a log unless you ask: write the suggestion with -o and read with
    --config, or read with --map auto. --map KEY=VALUE and --mounting win over the suggestion.

    \b
    Examples:
      sonarlab map dive.bag
      sonarlab map dive.bag -o sonar.toml
      sonarlab scans dive.bag --config sonar.toml
    """
    from sonarlab.config import AutoMapping  # noqa: PLC0415
    from sonarlab.errors import UnsupportedMessageError  # noqa: PLC0415
    from sonarlab.io import open_log, sniff_format  # noqa: PLC0415

    if output is not None and output.exists() and not force:
        raise click.ClickException(
            f"{output}: already exists; choose another name, or replace it with --force"
        )
    mount, given = mounting_and_mapping(
        map_items=options["map_items"],
        mapping_file=options["mapping_file"],
        mounting=options["mounting"],
        config_file=options["config_file"],
    )
    found: list[Suggestion] = []
    keys = {} if given is None else given.as_dict()
    mapping = AutoMapping(**keys, on_suggestion=found.append)
    try:
        opened = open_log(
            log, topic=options["topic"], mounting=mount, mapping=mapping, progress=not ctx.obj["quiet"]
        )
    except UnsupportedMessageError:
        if found:  # nothing looks like a sonar: show the ranking, then the error
            click.echo("\n".join(_lines(log, sniff_format(log), found[0])))
        raise
    suggestion = found[0] if found else _from_pings(opened)
    if mount is not None:
        from dataclasses import replace  # noqa: PLC0415

        suggestion = replace(suggestion, mounting=mount)
    if given is not None and suggestion.builtin is None:
        from dataclasses import replace  # noqa: PLC0415

        suggestion = replace(suggestion, mapping=replace(suggestion.mapping, **AutoMapping(**keys).given()))
    click.echo("\n".join(_lines(opened.path, opened.format, suggestion)))
    if output is None:
        click.echo(f"\nwrite it with: sonarlab map {log} -o sonar.toml   (or read the log with --map auto)")
        return
    _write(output, suggestion.toml())
    click.echo(f"\nwrote {output}; read the log with it: sonarlab info {log} --config {output}")


def _from_pings(opened: Log) -> Suggestion:
    """For a log without topics (CSV, Parquet, Ping Viewer): no mapping to suggest, a mounting."""
    import numpy as np  # noqa: PLC0415

    from sonarlab.io.suggest import Evidence, Suggestion, suggest_mounting  # noqa: PLC0415
    from sonarlab.types import FieldMapping  # noqa: PLC0415

    raw: list[Any] = []
    count = 0
    for batch in opened.pings():
        raw.append(batch.raw_angle)
        count += len(batch)
        if count >= 200:  # the angles of the first pings, as for message logs
            break
    values = np.concatenate(raw)[:200] if raw else np.empty(0)
    info = opened.info()
    unit = info.raw_angle_unit
    mounting, evidence = suggest_mounting(values, unit, f"{info.format} {info.metadata.get('sensor', '')}")
    first = ", ".join(f"{v:g}" for v in values[:8])
    return Suggestion(
        topic=info.topics[0].name if info.topics else "-",
        message_type=info.topics[0].message_type if info.topics else info.format,
        mapping=FieldMapping(),
        mounting=mounting,
        evidence=(
            Evidence("topic", info.format, f"a {info.format} log holds one stream of pings"),
            Evidence("angle", "as logged", f"first values {first}" if first else "no pings"),
            *evidence,
            Evidence("unit", unit, f"the unit a {info.format} log records its angles in"),
        ),
        builtin=f"sonarlab reads {info.format} logs as they are",
    )


def _lines(path: Path, fmt: str, s: Suggestion) -> list[str]:
    width = max(len(e.key) for e in s.evidence)
    lines = [f"log          {path} ({fmt})"]
    if s.ranking:
        lines.append(f"topics       {len(s.ranking)}, by how much they look like a sonar:")
        lines += ["  " + _ranked(c) for c in s.ranking[:_SHOWN_TOPICS]]
        if len(s.ranking) > _SHOWN_TOPICS:
            lines.append(f"  ... and {len(s.ranking) - _SHOWN_TOPICS} more that look less like one")
    sonar = s.builtin is not None or any(c.topic == s.topic and c.sonar_like for c in s.ranking)
    lines.append(f"{'sonar' if sonar else 'nearest':<13}{s.topic}  {s.message_type}")
    mounting_keys = ("zero", "direction", "unit")
    mapping = [e for e in s.evidence if e.key not in (*mounting_keys, "topic", "rate")]
    lines.append("mapping      none needed: " + s.builtin if s.builtin is not None else "mapping")
    if s.builtin is None:
        lines += [f"  {e.key:<{width}}  {e.value:<24}  {e.why}" for e in mapping]
    rate = next((e for e in s.evidence if e.key == "rate"), None)
    if rate is not None:
        lines.append(f"rate         {rate.why}")
    lines.append("mounting")
    lines += [f"  {e.key:<{width}}  {e.value:<24}  {e.why}" for e in s.evidence if e.key in mounting_keys]
    lines.append(f"             --mounting {s.mounting.describe()}")
    if s.builtin is None:
        lines.append(f"             {s.map_options()}")
    return lines


def _ranked(c: Candidate) -> str:
    mark = "sonar" if c.sonar_like else "     "
    rate = "" if c.rate_hz is None or not math.isfinite(c.rate_hz) else f"  {c.rate_hz:.1f} Hz"
    notes = "; ".join(n for n in c.notes if not n.endswith(" Hz"))
    return f"{c.score:4.1f} {mark}  {c.topic}  {c.message_type}{rate}  {notes}".rstrip()


def _write(output: Path, text: str) -> None:
    """Write beside the target and rename into place: never half a file."""
    folder = output.parent if str(output.parent) else Path()
    fd, tmp = tempfile.mkstemp(prefix=f".{output.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        Path(tmp).replace(output)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise

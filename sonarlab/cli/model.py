"""``sonarlab bottom fit|show`` and ``sonarlab replay``: the bottom model p1, and eps per scan."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import click

from sonarlab.cli.options import HALF_ANGLE_DEG, log_options, open_from
from sonarlab.criterion import DIVERGENCES
from sonarlab.divergences import MAX_BOOTSTRAP
from sonarlab.quantize import DEFAULT_KIND, DEFAULT_SYMBOLS, MAX_SYMBOLS, QUANTIZER_KINDS


@click.group()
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
    "--half-angle", type=HALF_ANGLE_DEG, metavar="DEG", help="Half-width of the scanned sector in degrees."
)
@click.option(
    "--symbols",
    "n_symbols",
    type=click.IntRange(2, MAX_SYMBOLS),
    default=DEFAULT_SYMBOLS,
    show_default=True,
    help=f"L, the number of symbols (2 to {MAX_SYMBOLS}).",
)
@click.option(
    "--quantizer",
    type=click.Choice(QUANTIZER_KINDS),
    default=DEFAULT_KIND,
    show_default=True,
    help="How feature vectors become symbols.",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the quantizer's fit.")
@log_options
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

    opened = open_from(ctx, log, **options)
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


@click.command("replay")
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
    "--half-angle", type=HALF_ANGLE_DEG, metavar="DEG", help="Half-width of the scanned sector in degrees."
)
@click.option(
    "--divergence",
    type=click.Choice(DIVERGENCES),
    help="D in eps = D(v+||p1) - D(v-||p1) (default: the model's, kl).",
)
@click.option(
    "--bootstrap",
    type=click.IntRange(0, MAX_BOOTSTRAP),
    default=0,
    show_default=True,
    help=f"Bootstrap replicates per scan (0: none; at most {MAX_BOOTSTRAP:,}).",
)
@click.option("--start-ns", type=int, help="Only pings at or after this time (ns since the epoch).")
@click.option("--stop-ns", type=int, help="Only pings before this time (ns since the epoch).")
@log_options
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
    opened = open_from(ctx, log, **options)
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

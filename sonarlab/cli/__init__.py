"""The ``sonarlab`` command line: a thin shell over the library.

Each command parses its options, calls one library function and prints. Library errors become one
line on stderr (``Error: path:line: what; how to fix``) and a non-zero exit, never a traceback;
data warnings are printed as ``warning: ...`` lines.

The group and its error handling are here; the commands live one module per command group
(:mod:`~sonarlab.cli.logs`, :mod:`~sonarlab.cli.model`, ...) and share the option decorators of
:mod:`sonarlab.cli.options`. No command module imports this one.
"""

from __future__ import annotations

import sqlite3
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import click

from sonarlab._version import __version__
from sonarlab.cli import demo, evaluate, label, logs, model, plot, report, sim, tune
from sonarlab.errors import DataWarning, SonarlabError

__all__ = ["SonarlabGroup", "main"]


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


for _command in (
    logs.info,
    logs.pings,
    logs.convert,
    logs.scans,
    model.bottom,
    model.replay_cmd,
    evaluate.evaluate_cmd,
    plot.plot,
    report.report_cmd,
    label.label,
    sim.simulate,
    demo.demo,
):
    main.add_command(_command)
main.add_command(tune.tune_cmd)

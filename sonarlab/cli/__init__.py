"""The ``sonarlab`` command line: a thin shell over the library.

Each command parses its options, calls one library function and prints. Library errors become one
line on stderr (``Error: path:line: what; how to fix``) and a non-zero exit, never a traceback;
so do usage errors (``Error: Missing option '--bottom'; see sonarlab replay --help``); data
warnings are printed as ``warning: ...`` lines. Output cut short by its reader (``sonarlab scans
LOG | head``) ends the command quietly, as Unix tools do.

The group and its error handling are here; the commands live one module per command group
(:mod:`~sonarlab.cli.logs`, :mod:`~sonarlab.cli.model`, ...) and share the option decorators of
:mod:`sonarlab.cli.options`. No command module imports this one.
"""

from __future__ import annotations

import errno
import sqlite3
import sys
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import click
from click.exceptions import NoArgsIsHelpError

from sonarlab._version import __version__
from sonarlab.cli import demo, evaluate, label, logs, model, plot, report, sim, tune
from sonarlab.cli.map import map_cmd
from sonarlab.errors import DataWarning, SonarlabError

__all__ = ["OneLineUsageError", "SonarlabGroup", "main", "one_line"]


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


def one_line(text: str) -> str:
    """A message on one line: its lines joined by spaces (pyarrow's errors span two)."""
    return " ".join(part.strip() for part in text.splitlines() if part.strip())


class OneLineUsageError(click.UsageError):
    """A usage error shown as one line that names the command's help, not click's four."""

    def show(self, file: Any = None) -> None:
        """Print ``Error: what; see sonarlab CMD --help`` on stderr."""
        names = []
        ctx = self.ctx
        while ctx is not None and ctx.parent is not None:
            names.append(ctx.info_name or "")
            ctx = ctx.parent
        command = " ".join(["sonarlab", *reversed(names)])
        message = one_line(self.format_message()).rstrip(".")
        click.echo(f"Error: {message}; see {command} --help", err=True)


def _one_line_usage(err: click.UsageError) -> click.UsageError:
    if isinstance(err, NoArgsIsHelpError | OneLineUsageError):
        return err  # a group given no command shows its help, on purpose
    return OneLineUsageError(err.format_message(), err.ctx)


class SonarlabGroup(click.Group):
    """A click group that turns library errors into one clear line and a non-zero exit."""

    def make_context(
        self, info_name: str | None, args: list[str], parent: click.Context | None = None, **extra: Any
    ) -> click.Context:
        """Parse the group's own options; a usage error is one line."""
        try:
            return super().make_context(info_name, args, parent, **extra)
        except click.UsageError as err:
            raise _one_line_usage(err) from err

    def invoke(self, ctx: click.Context) -> Any:
        """Run the command, translating sonarlab and file errors for a person."""
        with _warnings_as_lines():
            try:
                return super().invoke(ctx)
            except click.UsageError as err:
                raise _one_line_usage(err) from err
            except click.ClickException as err:
                if "\n" not in err.format_message():
                    raise
                raise click.ClickException(one_line(err.format_message())) from err
            except SonarlabError as err:
                raise click.ClickException(one_line(str(err))) from err
            except BrokenPipeError as err:
                if err.filename is not None:  # an output file, not the pipe to the reader
                    raise click.ClickException(f"{err.filename}: broken pipe; check the output") from err
                _quiet_broken_pipe()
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
                if err.errno == errno.EPIPE and err.filename is None:
                    _quiet_broken_pipe()
                where = f"{err.filename}: " if err.filename else ""
                text = one_line(f"{where}{err.strerror or err}; check the file and its disk")
                raise click.ClickException(text) from err
            except UnicodeDecodeError as err:
                raise click.ClickException(
                    f"a text file is not UTF-8 ({err.reason} at byte {err.start}); save it as UTF-8"
                ) from err
            except sqlite3.Error as err:
                raise click.ClickException(
                    f"SQLite: {err}; check that the file is a label store and that its disk is writable"
                ) from err


def _quiet_broken_pipe() -> None:
    """The reader of stdout has gone (``| head``): stop at once, with no message."""
    import os  # noqa: PLC0415

    # Later writes and the interpreter's final flush go nowhere instead of failing again.
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # a stdout without a file descriptor (a test runner's)
        pass
    finally:
        os.close(devnull)
    sys.exit(141)  # 128 + SIGPIPE, the status a shell gives a tool killed by a closed pipe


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
    map_cmd,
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

"""The sonarlab exception tree and the warning for skipped or salvaged data.

Every error sonarlab raises on purpose derives from :class:`SonarlabError`, so a caller (the CLI
among them) can catch one root. Messages follow compilers: ``path:line: what went wrong; how to
fix it`` for text files, ``path@offset: ...`` for binary ones. Built-in errors such as
``FileNotFoundError`` stay built-in.

This module imports nothing of sonarlab.
"""

from __future__ import annotations

from os import PathLike, fspath

__all__ = [
    "ConfigError",
    "DataWarning",
    "LabelStoreError",
    "LogFormatError",
    "MappingError",
    "ModelError",
    "SonarlabError",
    "UnsupportedFormatError",
    "UnsupportedMessageError",
]


def locate(path: str | PathLike[str] | None, *, line: int | None = None, offset: int | None = None) -> str:
    """Format a compiler-style location: ``path:line``, ``path@offset`` or ``path``."""
    if path is None:
        return ""
    where = fspath(path)
    if line is not None:
        return f"{where}:{line}"
    if offset is not None:
        return f"{where}@{offset}"
    return where


class SonarlabError(Exception):
    """Root of every error raised by sonarlab on purpose.

    Args:
        message: What went wrong, as a full sentence fragment quoting the bad value.
        path: The file concerned, if any.
        line: 1-based line number in a text file.
        offset: Byte offset in a binary file.
        hint: How to fix it; appended after a semicolon.
    """

    def __init__(
        self,
        message: str,
        *,
        path: str | PathLike[str] | None = None,
        line: int | None = None,
        offset: int | None = None,
        hint: str | None = None,
    ) -> None:
        self.message = message
        self.path = None if path is None else fspath(path)
        self.line = line
        self.offset = offset
        self.hint = hint
        where = locate(path, line=line, offset=offset)
        text = f"{where}: {message}" if where else message
        if hint:
            text = f"{text}; {hint}"
        super().__init__(text)


class ConfigError(SonarlabError):
    """A setting, mounting or option has a bad value (sonarlab.toml, CLI option, Python dict)."""


class MappingError(ConfigError):
    """A field mapping does not fit the log: unknown key, missing column or field, bad unit."""


class LogFormatError(SonarlabError):
    """A log file's content is malformed where it cannot be skipped."""


class UnsupportedFormatError(LogFormatError):
    """The file is not a log container that sonarlab can read."""


class UnsupportedMessageError(SonarlabError):
    """A message type has no built-in adapter and no mapping describes it."""


class LabelStoreError(SonarlabError):
    """The label store is damaged, too new, or asked for something it cannot do."""


class ModelError(SonarlabError):
    """A bottom model file is damaged, too new, or does not fit the data."""


class DataWarning(UserWarning):
    """Part of a log was skipped or salvaged; the same fact is in ``LogInfo.problems``."""

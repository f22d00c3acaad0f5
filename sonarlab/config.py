"""Settings from Python dicts, ``sonarlab.toml`` files and CLI ``key=value`` lists.

A ``sonarlab.toml`` holds a ``[mapping]`` table (see :class:`sonarlab.types.FieldMapping`) and a
``[mounting]`` table (``zero``, ``direction``, ``unit``)::

    [mapping]
    angle = "Angle (gradian)"
    angle_unit = "grad"
    intensities = "Intensity Value *"
    ping_rate_hz = 25.0

    [mounting]
    zero = 200
    direction = 1
    unit = "grad"

Options given on the command line win over the file.

``mapping="auto"`` (``--map auto`` on the command line) asks for the mapping that
:mod:`sonarlab.io.suggest` finds for a message type sonarlab has no adapter for (``sonarlab map``
shows it and the evidence); it is :class:`AutoMapping`, and keys given beside it win over the
suggestion's. It is never applied unless asked for.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable
from collections.abc import Mapping as MappingABC
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Final, cast, get_args

from sonarlab.errors import ConfigError, MappingError
from sonarlab.types import ANGLE_UNITS, TIME_UNITS, BadRowPolicy, FieldMapping, Mounting

__all__ = [
    "AUTO",
    "AutoMapping",
    "Settings",
    "load_settings",
    "parse_key_values",
    "parse_mapping",
    "parse_mounting",
]

AUTO: Final = "auto"
"""The mapping value (``mapping="auto"``, ``--map auto``) that asks for the suggested mapping."""


@dataclass(frozen=True, slots=True)
class AutoMapping(FieldMapping):
    """A mapping to be suggested from the log (``mapping="auto"``, ``--map auto``).

    Its :class:`~sonarlab.types.FieldMapping` keys are those the user gave beside ``auto``; they
    win over the suggestion's. A reader that finds no adapter for its sonar topic applies the
    suggestion of :func:`sonarlab.io.suggest.suggest` to the one topic that looks like a sonar;
    a built-in adapter still wins. CSV, Parquet and Ping Viewer logs need no suggestion: for
    them it is the keys given, or no mapping.

    Attributes:
        on_suggestion: Called with every :class:`~sonarlab.io.suggest.Suggestion` made for the
            log (``sonarlab map`` collects them to show the evidence); None: not told.
    """

    on_suggestion: Callable[[Any], None] | None = field(default=None, compare=False, repr=False)

    def as_dict(self) -> dict[str, Any]:
        """The mapping keys that are set, as :meth:`FieldMapping.as_dict` (not the callback)."""
        return {
            f.name: getattr(self, f.name) for f in fields(FieldMapping) if getattr(self, f.name) is not None
        }

    def given(self) -> dict[str, Any]:
        """The keys given beside ``auto`` (those that differ from the defaults)."""
        default = FieldMapping()
        return {k: v for k, v in self.as_dict().items() if v != getattr(default, k)}

    def plain(self) -> FieldMapping | None:
        """The keys given, as a plain mapping (None when none was): for logs with no topics."""
        given = self.given()
        return FieldMapping(**given) if given else None


_NUMBER_OR_NAME = {"range_step_m", "range_start_m"}
_FLOATS = {"ping_rate_hz", "utc_offset_h"}
_INTS = {"start_ns"}


def parse_key_values(items: str | list[str] | tuple[str, ...], *, what: str) -> dict[str, str]:
    """Parse ``k=v,k=v`` text (or several such items) into a dict of strings.

    Raises:
        ConfigError: an item has no ``=``.
    """
    parts: list[str] = []
    for item in [items] if isinstance(items, str) else list(items):
        parts.extend(p for p in _split_commas(item) if p.strip())
    out: dict[str, str] = {}
    for part in parts:
        key, sep, value = part.partition("=")
        if not sep or not key.strip():
            msg = f"{what} item {part!r} is not key=value"
            example = _EXAMPLES.get(what, "key=value,key=value")
            raise ConfigError(msg, hint=f"write it as key=value, for example {example}")
        out[key.strip()] = value.strip()
    return out


_EXAMPLES = {
    "mounting": "zero=200,direction=1,unit=grad",
    "mapping": "angle='Angle (gradian)' or intensities='Intensity Value *'",
}


def _split_commas(text: str) -> list[str]:
    # Commas separate items, except inside quotes: column names may hold commas.
    out, cur, quote = [], [], ""
    for ch in text:
        if quote:
            if ch == quote:
                quote = ""
            else:
                cur.append(ch)
        elif ch in "'\"":
            quote = ch
        elif ch == ",":
            out.append("".join(cur))
            cur = []
        else:
            cur.append(ch)
    out.append("".join(cur))
    return out


def _number(key: str, value: object, kind: type[float] | type[int], what: str) -> float | int:
    error = MappingError if what == "mapping" else ConfigError
    try:
        num = kind(cast(Any, value))
    except (TypeError, ValueError):
        msg = f"{what} {key}={value!r} is not a number"
        raise error(msg, hint=f"give {key} as a {kind.__name__}") from None
    if isinstance(num, float) and not math.isfinite(num):
        msg = f"{what} {key}={value!r} is not finite"
        raise error(msg, hint=f"give {key} as a finite {kind.__name__}")
    return num


def parse_mounting(value: Mounting | MappingABC[str, Any] | str | None) -> Mounting:
    """A :class:`Mounting` from a Mounting, a dict, ``"zero=200,direction=1,unit=grad"`` or None.

    Raises:
        ConfigError: unknown key, non-numeric zero, direction other than +1/-1, unknown unit.
    """
    if value is None:
        return Mounting()
    if isinstance(value, Mounting):
        return value
    raw: MappingABC[str, Any] = parse_key_values(value, what="mounting") if isinstance(value, str) else value
    known = {f.name for f in fields(Mounting)}
    unknown = sorted(set(raw) - known)
    if unknown:
        msg = f"unknown mounting key {unknown[0]!r}"
        raise ConfigError(msg, hint="the keys are zero, direction and unit (zero=200,direction=1,unit=grad)")
    zero = _number("zero", raw.get("zero", 0.0), float, "mounting")
    direction = _number("direction", raw.get("direction", 1), float, "mounting")
    if direction not in (1, -1):
        msg = f"mounting direction={raw.get('direction')!r} must be 1 or -1"
        raise ConfigError(msg, hint="use direction=1 if device angles grow to starboard, else -1")
    unit = raw.get("unit")
    if unit is not None and unit not in ANGLE_UNITS:
        msg = f"unknown angle unit {unit!r} in the mounting"
        raise ConfigError(msg, hint=f"use one of {', '.join(ANGLE_UNITS)}")
    return Mounting(zero=float(zero), direction=1 if direction == 1 else -1, unit=unit)


def parse_mapping(
    value: FieldMapping | MappingABC[str, Any] | str | None, *, auto: bool = False
) -> FieldMapping | None:
    """A :class:`FieldMapping` from a FieldMapping, a dict (TOML table, ``--map`` items) or None.

    Values from the command line arrive as strings and are converted: ``range_step_m`` that parses
    as a number is a number, else a column or field name. The string ``"auto"``, or ``auto=True``
    with the keys to keep, gives an :class:`AutoMapping`.

    Raises:
        MappingError: unknown key (the message lists the keys), bad unit, non-numeric rate, or a
            string other than ``"auto"``.
    """
    if isinstance(value, str):
        if value.strip().lower() != AUTO:
            msg = f"mapping {value!r} is neither a table of keys nor {AUTO!r}"
            raise MappingError(
                msg, hint=f"give the keys (--map angle=..), or {AUTO!r} for the suggested mapping"
            )
        return AutoMapping()
    if value is None or isinstance(value, FieldMapping):
        if auto and not isinstance(value, AutoMapping):
            return AutoMapping(**({} if value is None else value.as_dict()))
        return value
    keys = FieldMapping.keys()
    unknown = sorted(set(value) - set(keys))
    if unknown:
        msg = f"unknown mapping key {unknown[0]!r}"
        raise MappingError(msg, hint=f"the keys are {', '.join(keys)}")
    out: dict[str, Any] = {}
    for key, item in value.items():
        if item is None or item == "":
            continue
        if key in _FLOATS:
            out[key] = float(_number(key, item, float, "mapping"))
        elif key in _INTS:
            out[key] = int(_number(key, item, int, "mapping"))
        elif key in _NUMBER_OR_NAME:
            out[key] = _number_or_name(item)
        elif key == "angle_unit":
            if item not in ANGLE_UNITS:
                msg = f"unknown angle unit {item!r} in the mapping"
                raise MappingError(msg, hint=f"use one of {', '.join(ANGLE_UNITS)}")
            out[key] = item
        elif key == "time_unit":
            if item not in TIME_UNITS:
                msg = f"unknown time unit {item!r} in the mapping"
                raise MappingError(msg, hint=f"use one of {', '.join(TIME_UNITS)}")
            out[key] = item
        elif key == "on_bad_rows":
            if item not in get_args(BadRowPolicy):
                msg = f"on_bad_rows={item!r} must be 'raise' or 'skip'"
                raise MappingError(msg)
            out[key] = item
        else:
            if not isinstance(item, str):
                msg = f"mapping {key}={item!r} must be a column or field name (text)"
                raise MappingError(msg)
            out[key] = item
    if "ping_rate_hz" in out and out["ping_rate_hz"] <= 0:
        msg = f"mapping ping_rate_hz={out['ping_rate_hz']!r} must be positive"
        raise MappingError(msg)
    return AutoMapping(**out) if auto else FieldMapping(**out)


def _number_or_name(item: object) -> str | float:
    if isinstance(item, int | float) and not isinstance(item, bool):
        return float(item)
    text = str(item)
    try:
        return float(text)
    except ValueError:
        return text


@dataclass(frozen=True, slots=True)
class Settings:
    """Settings gathered from a ``sonarlab.toml`` file."""

    mapping: dict[str, Any]
    mounting: dict[str, Any]
    source: str | None = None


def load_settings(path: str | Path | None) -> Settings:
    """Read ``[mapping]`` and ``[mounting]`` tables from a TOML file.

    A file with neither table but top-level mapping keys is read as a mapping table, so a
    ``--mapping FILE.toml`` may hold just the keys.

    Raises:
        FileNotFoundError: the file does not exist.
        ConfigError: the file is not valid TOML, or a table is not a table.
    """
    if path is None:
        return Settings({}, {})
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as err:
        line = _toml_line(str(err))
        msg = f"not valid TOML ({err})"
        raise ConfigError(msg, path=p, line=line, hint="fix the syntax (https://toml.io)") from err
    tables = {"mapping", "mounting"}
    if not tables & set(data):
        data = {"mapping": data}
    for name in tables:
        if not isinstance(data.get(name, {}), dict):
            msg = f"[{name}] must be a table"
            raise ConfigError(msg, path=p, hint=f"write it as a [{name}] section of key = value lines")
    return Settings(
        mapping=cast(dict[str, Any], data.get("mapping", {})),
        mounting=cast(dict[str, Any], data.get("mounting", {})),
        source=str(p),
    )


def _toml_line(text: str) -> int | None:
    marker = "line "
    at = text.rfind(marker)
    if at < 0:
        return None
    digits = "".join(ch for ch in text[at + len(marker) :].split(",", maxsplit=1)[0] if ch.isdigit())
    return int(digits) if digits else None

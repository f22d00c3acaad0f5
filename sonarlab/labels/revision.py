"""A label revision as it is stored: its value type, its checks, and the hash that seals it.

:func:`check_revision` checks and normalizes what a caller gives :meth:`LabelStore.add
<sonarlab.labels.store.LabelStore.add>` (or what an import reads) into a :class:`Revision`.
:func:`revision_sha256` is the hash a revision is stored with: a SHA-256 over its content and
the hash of the revision it supersedes, so each chain of revisions is a hash chain and a revision
rewritten in place (by any SQLite client) no longer matches its hash, nor does any revision after
it in its chain. :func:`head_sha256` condenses a whole store's revisions into one hash, which
evaluations and reports record as their provenance.

This module imports nothing of the store, so both the store and its import and export use it.
"""

from __future__ import annotations

import hashlib
import json
import math
import operator
import os
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, fields
from typing import Any, Final, Literal, SupportsIndex, get_args

import numpy as np

from sonarlab._version import __version__
from sonarlab.errors import LabelStoreError

__all__ = [
    "HASHED_COLUMNS",
    "HISTORY_COLUMNS",
    "KINDS",
    "LABEL_COLUMNS",
    "REVISION_FIELDS",
    "SECTOR_SLACK_RAD",
    "SHA256_PATTERN",
    "SIDES",
    "SOURCES",
    "Kind",
    "Revision",
    "Side",
    "Source",
    "check_revision",
    "clean_text",
    "default_annotator",
    "head_sha256",
    "is_missing",
    "revision_sha256",
    "side_of",
]

Kind = Literal["pipe_angle", "side_only", "absent", "unusable"]
"""What a label says: the pipe centre's angle, only its side, no pipe in view, or a bad scan."""
Side = Literal["left", "right", "center"]
"""Side of the sonar axis the pipe is on: left = port (negative angles), right = starboard."""
Source = Literal["manual", "import", "simulator", "model"]
"""Where a label came from."""

KINDS: Final[tuple[Kind, ...]] = get_args(Kind)
SIDES: Final[tuple[Side, ...]] = get_args(Side)
SOURCES: Final[tuple[Source, ...]] = get_args(Source)

LABEL_COLUMNS: Final = (
    "revision",
    "log_sha256",
    "t_ns",
    "scan_index",
    "t_start_ns",
    "t_end_ns",
    "kind",
    "pipe_angle_rad",
    "side",
    "confidence",
    "annotator",
    "label_set",
    "source",
    "created_at",
    "note",
    "reason",
)
"""Columns of :meth:`LabelStore.labels`, in order."""

HISTORY_COLUMNS: Final = (
    "revision",
    "supersedes",
    "retracted",
    *LABEL_COLUMNS[1:],
    "tool",
    "tool_version",
)
"""Columns of :meth:`LabelStore.history`, in order."""

SHA256_PATTERN: Final = re.compile(r"[0-9a-f]{64}")
"""A log's SHA-256 as the store keeps it: 64 lowercase hexadecimal digits."""
_ANGLE_LIMIT: Final = math.pi + 1e-9
SECTOR_SLACK_RAD: Final = math.radians(1.0)
"""How far beyond the angles of a scan's pings a marked pipe angle may lie (an annotator's click,
an imported row)."""
_EXACT_FLOAT_INT: Final = 2**53
"""Integers up to this size survive a float64 exactly; times in ns since 1970 do not."""


def default_annotator() -> str:
    """The annotator name used when none is given: ``$USER`` (or ``$USERNAME``), else ``unknown``."""
    return os.environ.get("USER") or os.environ.get("USERNAME") or "unknown"


def side_of(angle_rad: float) -> Side:
    """The side of the sonar axis of an angle: > 0 right (starboard), < 0 left, 0 center."""
    if angle_rad > 0:
        return "right"
    if angle_rad < 0:
        return "left"
    return "center"


@dataclass(frozen=True, slots=True)
class Revision:
    """One revision of a label, checked and normalized, as it is stored.

    Attributes mirror the ``annotations`` table; ``kind`` is None for a retraction.
    """

    log_sha256: str
    label_set: str
    t_ns: int
    kind: Kind | None
    pipe_angle_rad: float | None
    side: Side | None
    confidence: float | None
    annotator: str
    source: Source
    note: str | None
    reason: str | None
    scan_index: int | None = None
    t_start_ns: int | None = None
    t_end_ns: int | None = None
    retracted: bool = False
    created_at: str | None = None
    tool: str = "sonarlab"
    tool_version: str = __version__


def clean_text(name: str, value: object, *, required: bool) -> str | None:
    """A text value, stripped; None (or an error when ``required``) when missing or empty."""
    if is_missing(value) or (isinstance(value, float) and math.isnan(value)):
        if required:
            raise LabelStoreError(f"{name} is required")
        return None
    if not isinstance(value, str):
        raise LabelStoreError(f"{name} must be text, got {value!r}")
    if "\x00" in value:
        raise LabelStoreError(f"{name} must not hold NUL characters, got {value!r}")
    value = value.strip()
    if not value:
        if required:
            raise LabelStoreError(f"{name} must not be empty")
        return None
    return value


def is_missing(value: object) -> bool:
    """None, or pandas' missing markers (values taken from a DataFrame)."""
    return value is None or type(value).__name__ in ("NAType", "NaTType")


def _integer(name: str, value: object) -> int | None:
    if is_missing(value):
        return None
    if isinstance(value, float | np.floating):
        number = float(value)
        # An integer that went through a float column is taken while it is still exact.
        if not (number.is_integer() and abs(number) <= _EXACT_FLOAT_INT):
            raise LabelStoreError(f"{name} must be an integer, got {value!r}")
        return int(number)
    if isinstance(value, bool) or not isinstance(value, SupportsIndex):
        raise LabelStoreError(f"{name} must be an integer, got {value!r}")
    result = operator.index(value)
    if not -(2**63) <= result < 2**63:
        raise LabelStoreError(f"{name} = {result} does not fit in 64 bits")
    return result


def _real(name: str, value: object) -> float | None:
    if is_missing(value):
        return None
    try:
        result = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as err:
        raise LabelStoreError(f"{name} must be a number, got {value!r}") from err
    if math.isnan(result):
        return None
    if not math.isfinite(result):
        raise LabelStoreError(f"{name} must be finite, got {value!r}")
    return result


def check_revision(
    log_sha256: object,
    t_ns: object,
    *,
    kind: object = None,
    pipe_angle_rad: object = None,
    side: object = None,
    annotator: object = None,
    label_set: object = "default",
    source: object = "manual",
    confidence: object = None,
    note: object = None,
    scan_index: object = None,
    t_start_ns: object = None,
    t_end_ns: object = None,
    reason: object = None,
) -> Revision:
    """Check and normalize what :meth:`LabelStore.add` is given.

    The kind is inferred when not given: ``pipe_angle`` with an angle, ``side_only`` with a side.
    A ``pipe_angle`` label without a side takes it from the angle's sign. Empty notes and reasons
    are None.

    Raises:
        LabelStoreError: a value is malformed or the values contradict each other.
    """
    sha = clean_text("log_sha256", log_sha256, required=True)
    assert sha is not None
    sha = sha.lower()
    if not SHA256_PATTERN.fullmatch(sha):
        raise LabelStoreError(
            f"log_sha256 must be 64 hexadecimal digits, got {log_sha256!r}",
            hint="use log.sha256() or the sha256 that `sonarlab info` prints",
        )
    t = _integer("t_ns", t_ns)
    if t is None:
        raise LabelStoreError("t_ns is required")
    angle = _real("pipe_angle_rad", pipe_angle_rad)
    side_text = clean_text("side", side, required=False)
    if side_text is not None:
        side_text = side_text.lower()
        if side_text not in SIDES:
            raise LabelStoreError(f"side must be one of {', '.join(SIDES)}, got {side!r}")
    kind_text = clean_text("kind", kind, required=False)
    if kind_text is None:
        if angle is not None:
            kind_text = "pipe_angle"
        elif side_text is not None:
            kind_text = "side_only"
        else:
            raise LabelStoreError(
                "a label needs a kind, a pipe angle or a side",
                hint="give pipe_angle_rad, side, or kind='absent' or 'unusable'",
            )
    if kind_text not in KINDS:
        raise LabelStoreError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    if kind_text == "pipe_angle":
        if angle is None:
            raise LabelStoreError("a pipe_angle label needs pipe_angle_rad")
        if abs(angle) > _ANGLE_LIMIT:
            raise LabelStoreError(
                f"pipe_angle_rad = {angle!r} lies outside [-pi, pi]",
                hint="give the angle in radians in the scan convention (0 = sonar axis, + = starboard)",
            )
        from_sign = side_of(angle)
        if side_text is None:
            side_text = from_sign
        elif "center" not in (side_text, from_sign) and side_text != from_sign:
            raise LabelStoreError(
                f"side {side_text!r} contradicts pipe_angle_rad = {angle!r} "
                "(positive angles are to starboard, the right)"
            )
    elif angle is not None:
        raise LabelStoreError(f"a {kind_text} label takes no pipe angle, got pipe_angle_rad = {angle!r}")
    if kind_text == "side_only" and side_text is None:
        raise LabelStoreError("a side_only label needs a side (left, right or center)")
    if kind_text in ("absent", "unusable") and side_text is not None:
        raise LabelStoreError(f"an {kind_text} label takes no side, got {side_text!r}")
    conf = _real("confidence", confidence)
    if conf is not None and not 0.0 <= conf <= 1.0:
        raise LabelStoreError(f"confidence must lie in [0, 1], got {confidence!r}")
    who = clean_text("annotator", default_annotator() if annotator is None else annotator, required=True)
    group = clean_text("label_set", label_set, required=True)
    src = clean_text("source", source, required=True)
    if src not in SOURCES:
        raise LabelStoreError(f"source must be one of {', '.join(SOURCES)}, got {source!r}")
    start = _integer("t_start_ns", t_start_ns)
    end = _integer("t_end_ns", t_end_ns)
    if (start is None) != (end is None):
        raise LabelStoreError("give both t_start_ns and t_end_ns, or neither")
    if start is not None and end is not None and not start <= t <= end:
        raise LabelStoreError(f"t_ns = {t} lies outside its scan's bounds [{start}, {end}]")
    index = _integer("scan_index", scan_index)
    if index is not None and index < 0:
        raise LabelStoreError(f"scan_index must not be negative, got {index}")
    assert who is not None
    assert group is not None
    return Revision(
        log_sha256=sha,
        label_set=group,
        t_ns=t,
        kind=kind_text,
        pipe_angle_rad=angle,
        side=side_text,
        confidence=conf,
        annotator=who,
        source=src,
        note=clean_text("note", note, required=False),
        reason=clean_text("reason", reason, required=False),
        scan_index=index,
        t_start_ns=start,
        t_end_ns=end,
    )


REVISION_FIELDS: Final = tuple(f.name for f in fields(Revision))
"""The fields of :class:`Revision`, which are columns of the ``annotations`` table."""

HASHED_COLUMNS: Final = (*LABEL_COLUMNS[1:], "tool", "tool_version", "retracted")
"""The columns a revision's hash covers, in order: everything it says (its id and its link are
covered through the hash of the revision it supersedes)."""

_HASH_DOMAIN: Final = "sonarlab label revision v1"


def _canonical(value: object) -> object:
    # SQLite gives back what was stored: int, float, str or None (0/1 for retracted).
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, float) and value.is_integer() and abs(value) < 2**53:
        return repr(value)  # 1.0 and 1 must not hash alike
    return value


def revision_sha256(row: Mapping[str, Any], previous_sha256: str | None) -> str:
    """The hash a revision is stored with: SHA-256 of its content and of the one it supersedes.

    Args:
        row: The revision's columns (a :class:`Revision`'s fields, or an ``annotations`` row);
            every name of :data:`HASHED_COLUMNS` is read, a missing one as None.
        previous_sha256: The stored hash of the revision it supersedes; None for a chain's first.

    Returns:
        64 hexadecimal digits.
    """
    values = [_canonical(row.get(name)) for name in HASHED_COLUMNS]
    text = json.dumps([_HASH_DOMAIN, values, previous_sha256], ensure_ascii=False, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def head_sha256(revisions: Iterable[tuple[int, str | None]]) -> str:
    """One hash over a store's revisions: SHA-256 of each ``id:hash`` line in id order.

    Two stores (or one store at two times) have the same head hash exactly when they hold the same
    revisions with the same ids; any revision added, rewritten or removed changes it.

    Args:
        revisions: ``(id, revision hash)`` pairs, in increasing id order.
    """
    digest = hashlib.sha256(_HASH_DOMAIN.encode("utf-8") + b" head\n")
    for rid, sha in revisions:
        digest.update(f"{rid}:{sha or ''}\n".encode())
    return digest.hexdigest()

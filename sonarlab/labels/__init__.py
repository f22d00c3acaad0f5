"""Hand-marked pipe positions: the label store, its import and export, and the annotator.

:class:`LabelStore` keeps labels of many logs, annotators and label sets in one SQLite file as
append-only revisions (see :mod:`sonarlab.labels.store` for how revisions form chains);
:mod:`sonarlab.labels.transfer` reads and writes CSV and JSON; :mod:`sonarlab.labels.annotate`
holds the interactive annotator (matplotlib is imported only when it runs), and
:func:`annotate` opens it: ``sl.labels.annotate(log, store=...)`` in a notebook or a script.
"""

from __future__ import annotations

from sonarlab.labels.store import (
    HISTORY_COLUMNS,
    KINDS,
    LABEL_COLUMNS,
    SIDES,
    SOURCES,
    Kind,
    LabelStore,
    Revision,
    Side,
    Source,
    default_annotator,
)
from sonarlab.labels.transfer import BadRow, ImportReport

# Eager, so that the function wins over its module's name (``sl.labels.annotate(...)``).
from sonarlab.labels.window import annotate

__all__ = [
    "HISTORY_COLUMNS",
    "KINDS",
    "LABEL_COLUMNS",
    "SIDES",
    "SOURCES",
    "BadRow",
    "ImportReport",
    "Kind",
    "LabelStore",
    "Revision",
    "Side",
    "Source",
    "annotate",
    "default_annotator",
]

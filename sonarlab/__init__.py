"""sonarlab: offline analysis of scanning profiler sonar logs over pipes and cables.

Reads sonar pings from logs, assembles them into scans, and (in later versions) replays the
Kullback-Leibler tracking criterion of Barat & Rendas against hand-made labels. Importing sonarlab
defines names only: it creates no files and configures no logging.

Example:
    >>> import sonarlab as sl
    >>> log = sl.open_log("dive.csv")  # doctest: +SKIP
    >>> for scan in sl.assemble_scans(log.pings()):  # doctest: +SKIP
    ...     print(scan.index, scan.n_pings, scan.complete)
"""

from __future__ import annotations

from sonarlab._version import __version__
from sonarlab.errors import (
    ConfigError,
    DataWarning,
    LabelStoreError,
    LogFormatError,
    MappingError,
    ModelError,
    SonarlabError,
    UnsupportedFormatError,
    UnsupportedMessageError,
)
from sonarlab.io import Log, open_log
from sonarlab.io.writers import write_pings
from sonarlab.scans import assemble_scans
from sonarlab.types import (
    FieldMapping,
    LogInfo,
    Mounting,
    PingBatch,
    Problem,
    Scan,
    TopicInfo,
)

__all__ = [
    "ConfigError",
    "DataWarning",
    "FieldMapping",
    "LabelStoreError",
    "Log",
    "LogFormatError",
    "LogInfo",
    "MappingError",
    "ModelError",
    "Mounting",
    "PingBatch",
    "Problem",
    "Scan",
    "SonarlabError",
    "TopicInfo",
    "UnsupportedFormatError",
    "UnsupportedMessageError",
    "__version__",
    "assemble_scans",
    "open_log",
    "write_pings",
]

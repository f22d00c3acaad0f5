"""sonarlab: offline analysis of scanning profiler sonar logs over pipes and cables.

Reads sonar pings from logs, assembles them into scans, and replays the Kullback-Leibler tracking
criterion of Barat & Rendas: ``eps = D(v+ || p1) - D(v- || p1)`` per scan. Importing sonarlab
defines names only: it creates no files and configures no logging.

Example:
    >>> import sonarlab as sl
    >>> log = sl.open_log("dive.csv")  # doctest: +SKIP
    >>> for scan in sl.assemble_scans(log.pings()):  # doctest: +SKIP
    ...     print(scan.index, scan.n_pings, scan.complete)
"""

from __future__ import annotations

from sonarlab._version import __version__
from sonarlab.criterion import BottomModel, CriterionOptions, ScanResult, divergence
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
from sonarlab.features import FeatureSpec, compute_features
from sonarlab.io import Log, open_log
from sonarlab.io.writers import convert, write_pings
from sonarlab.quantize import QuantileQuantizer, UniformQuantizer, VectorQuantizer
from sonarlab.replay import fit_bottom, replay
from sonarlab.scans import assemble_scans, scan_table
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
    "BottomModel",
    "ConfigError",
    "CriterionOptions",
    "DataWarning",
    "FeatureSpec",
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
    "QuantileQuantizer",
    "Scan",
    "ScanResult",
    "SonarlabError",
    "TopicInfo",
    "UniformQuantizer",
    "UnsupportedFormatError",
    "UnsupportedMessageError",
    "VectorQuantizer",
    "__version__",
    "assemble_scans",
    "compute_features",
    "convert",
    "divergence",
    "fit_bottom",
    "open_log",
    "replay",
    "scan_table",
    "write_pings",
]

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

import importlib
from typing import TYPE_CHECKING, Any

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
from sonarlab.evaluate import Evaluation, evaluate  # eager: the function wins over its module's name
from sonarlab.features import FeatureSpec, compute_features
from sonarlab.io import Log, open_log
from sonarlab.io.writers import convert, write_pings
from sonarlab.quantize import QuantileQuantizer, UniformQuantizer, VectorQuantizer
from sonarlab.replay import fit_bottom, replay
from sonarlab.scans import assemble_scans, scan_table
from sonarlab.tune import TuneResult, tune  # eager: the function wins over its module's name
from sonarlab.types import (
    FieldMapping,
    LogInfo,
    Mounting,
    PingBatch,
    Problem,
    Scan,
    TopicInfo,
)

if TYPE_CHECKING:
    from sonarlab import labels, plot, report, sim
    from sonarlab.labels import LabelStore

# The later layers load on first use, so ``import sonarlab`` stays quick.
_LAZY_MODULES = ("labels", "plot", "report", "sim")
_LAZY_NAMES = {"LabelStore": "sonarlab.labels"}


def __getattr__(name: str) -> Any:
    if name in _LAZY_MODULES:
        return importlib.import_module(f"sonarlab.{name}")
    if name in _LAZY_NAMES:
        return getattr(importlib.import_module(_LAZY_NAMES[name]), name)
    msg = f"module 'sonarlab' has no attribute {name!r}"
    raise AttributeError(msg)


__all__ = [
    "BottomModel",
    "ConfigError",
    "CriterionOptions",
    "DataWarning",
    "Evaluation",
    "FeatureSpec",
    "FieldMapping",
    "LabelStore",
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
    "TuneResult",
    "UniformQuantizer",
    "UnsupportedFormatError",
    "UnsupportedMessageError",
    "VectorQuantizer",
    "__version__",
    "assemble_scans",
    "compute_features",
    "convert",
    "divergence",
    "evaluate",
    "fit_bottom",
    "labels",
    "open_log",
    "plot",
    "replay",
    "report",
    "scan_table",
    "sim",
    "tune",
    "write_pings",
]

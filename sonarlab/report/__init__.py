"""Batch HTML report over a campaign of logs: the paper's sea-trial analysis for each dive.

:func:`build` replays the criterion over every log, evaluates it against the label store, draws
the figures and writes ``index.html`` (one row per log) plus one page per log with its figures,
its misses as scan images and its provenance. Pages are static HTML from the Jinja2 templates in
``sonarlab/report/templates``, with PNG figures in a folder beside each page: they open from the
disk with no server and no network.

Logs are processed in parallel processes (``jobs``) or, given a scheduler address, on a Dask
distributed cluster. The per-log work returns the page and its figures as bytes, and the caller
writes them, so cluster workers need to read the inputs (logs, label store, bottom model) but
never write to the output folder. A log that cannot be read is listed on the index with its error;
the others are still reported.
"""

from __future__ import annotations

from sonarlab.report.campaign import LogPage, LogTask, analyse_log, build

__all__ = ["LogPage", "LogTask", "analyse_log", "build"]

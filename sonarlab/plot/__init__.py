"""Figures: functions that return a :class:`matplotlib.figure.Figure`, units on every axis.

Nothing here draws on screen or touches pyplot's global state: each function builds its own
``Figure``, which a caller saves (``fig.savefig("eps.png")``) or shows in a notebook. matplotlib
is imported only when a figure is made, so importing this package stays cheap.

- :func:`eps_angle`: eps against the labelled pipe angle, wrong signs as ``+`` (paper Fig. 16);
- :func:`scan`: one scan as a fan with the sonar axis, the pipe centre and eps (Figs. 2, 17);
- :func:`profiles`: example profiles from the pipe and from the seabed (Figs. 3, 4);
- :func:`hist`: the half-scan histograms ``v+``, ``v-`` and ``p̂1``;
- :func:`series`: eps over time with the labels;
- :func:`track`, :func:`tracking_error`: simulated runs (Figs. 10-15);
- :func:`board`: the leaderboard of :func:`sonarlab.tune`, agreement with intervals.
"""

from __future__ import annotations

from sonarlab.plot.evaluation import eps_angle, series
from sonarlab.plot.scan import hist, profiles, scan
from sonarlab.plot.sim import track, tracking_error
from sonarlab.plot.tune import board

__all__ = ["board", "eps_angle", "hist", "profiles", "scan", "series", "track", "tracking_error"]

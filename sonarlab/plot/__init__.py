"""Figures: functions that return a :class:`matplotlib.figure.Figure`, units on every axis.

Nothing here draws on screen or touches pyplot's global state: each function builds its own
``Figure``, which a caller saves (``fig.savefig("eps.png")``) or shows in a notebook. matplotlib
is imported only when a figure is made, so importing this package stays cheap.
"""

from __future__ import annotations

from sonarlab.plot.sim import track, tracking_error

__all__ = ["track", "tracking_error"]

"""Figures: functions that return a :class:`matplotlib.figure.Figure`, units on every axis."""

from __future__ import annotations

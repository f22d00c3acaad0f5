"""The simulator: synthetic sonar logs with ground truth, and the paper's closed-loop experiments.

``simulate(scenario, seed, **params)`` runs one of the named :data:`SCENARIOS` and returns a
:class:`SimRun` with the pings, the vehicle track, the per-scan truth and, in closed loop, eps per
scan and the bottom model used. ``run.write(path)`` writes it in any format sonarlab reads, the
truth and the track on their own streams. :mod:`sonarlab.sim.theory` holds the curves of the
paper's Section III.D. See ``docs/simulator.md``.
"""

from __future__ import annotations

from sonarlab.sim.scenarios import (
    EPOCH_NS,
    PARAMETERS,
    PIPE_TOPIC,
    SCENARIOS,
    TRACK_TOPIC,
    TRUTH_TOPIC,
    Parameter,
    Scenario,
    SimRun,
    parse_params,
    simulate,
)
from sonarlab.sim.truth import TRUTH_LABEL_SET, truth_labels

__all__ = [
    "EPOCH_NS",
    "PARAMETERS",
    "PIPE_TOPIC",
    "SCENARIOS",
    "TRACK_TOPIC",
    "TRUTH_LABEL_SET",
    "TRUTH_TOPIC",
    "Parameter",
    "Scenario",
    "SimRun",
    "parse_params",
    "simulate",
    "truth_labels",
]

"""Tuning the criterion to a user's own sonar: a cross-validated leaderboard of configurations.

The paper chose one feature, one quantizer and one ``L`` for its own sonar, and sonarlab's
defaults were chosen on the simulator. :func:`tune` scores many criterion configurations
(:class:`Configuration`: a feature set, a quantizer, ``L``, a divergence and a half-angle) by
the sign agreement of eps with the labels of the user's own logs, and keeps the best as a normal
bottom model whose provenance holds the whole search.

The protocol (``docs/criterion.md``, "Tuning the criterion", gives the reasons):

- **p1 on bottom data only.** Every configuration's quantizer and p1 are fitted on the bottom
  data (a stretch of seabed without the pipe), never on the labelled logs. No parameter is
  learned from the labels: they serve only to compare configurations.
- **Scores.** A labelled scan whose label gives a side (as :func:`sonarlab.evaluate` decides, with
  its dead band) is scored for every configuration: correct when eps has the labelled side's
  sign. A configuration that gives no eps for it (too few pings in a half, eps exactly 0, no scan
  at the label's time under its half-angle) is charged a miss, so every configuration is scored
  on the same scans.
- **Folds.** With at least three labelled logs, one fold per log (leave one log out); else
  ``n_folds`` contiguous blocks of time (each log's labelled scans in time order cut into equal
  blocks, block ``j`` of every log forming fold ``j``), never random scans, since neighbouring
  scans are alike.
- **The board** ranks configurations by their agreement over all folds (each fold is held out
  of nothing, since nothing is fitted on the labels; the per-fold agreements show its spread).
  Ties go to the default configuration, then the simpler (fewer features, smaller ``L``).
  The board's maximum is the best of many tries, so it is optimistic.
- **Nested cross-validation** gives the headline: for each fold, the configuration that ranks
  first on the *other* folds is scored on this one; the pooled held-out counts, with a Wilson
  interval, estimate how well the whole procedure (search plus selection) does on new data.

Speed: the features of every ping are computed once per log (all seven, a feature set is a
choice of columns), the bottom model of each (feature set, quantizer, L, half-angle) once, and
the five divergences come from the same half-scan counts. The search samples ``budget // D``
of those groups (``D`` divergences) at random, seeded, and scores every divergence of each.
"""

from __future__ import annotations

from sonarlab.tune.candidates import CandidateLog, Candidates, ScanTimes, candidates
from sonarlab.tune.result import TUNING_FORMAT, CommitteeMember, Estimate, FoldKind, TuneResult
from sonarlab.tune.select import select, tune
from sonarlab.tune.space import DEFAULT_CONFIGURATION, Configuration, SearchSpace

__all__ = [
    "DEFAULT_CONFIGURATION",
    "TUNING_FORMAT",
    "CandidateLog",
    "Candidates",
    "CommitteeMember",
    "Configuration",
    "Estimate",
    "FoldKind",
    "ScanTimes",
    "SearchSpace",
    "TuneResult",
    "candidates",
    "select",
    "tune",
]

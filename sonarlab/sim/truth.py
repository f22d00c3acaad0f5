"""The simulator's ground truth as labels, for the label store and the evaluation."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Final

from sonarlab.sim.scenarios import TRUTH_TOPIC

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["TRUTH_LABEL_SET", "truth_labels"]

TRUTH_LABEL_SET: Final = "truth"
"""Label set of the simulator's ground truth."""


def truth_labels(path: str | Path) -> pd.DataFrame:
    """The simulator's per-scan ground truth of a log, as rows of a labels CSV.

    Reads the ``/sonarlab/truth`` stream that :meth:`sonarlab.sim.SimRun.write` puts beside the
    pings. Scans with the pipe in view become ``pipe_angle`` labels (the angle of the pipe's
    centre in the scan plane), the others ``absent``; each at the middle of its scan, with the
    scan's bounds, ``source=simulator``, ``annotator=simulator`` and label set ``truth``.

    Args:
        path: A log written by the simulator.

    Returns:
        A frame with the columns ``t_ns``, ``scan_index``, ``t_start_ns``, ``t_end_ns``,
        ``kind``, ``pipe_angle_rad``, ``annotator``, ``label_set``, ``source``, ready for
        :meth:`sonarlab.labels.LabelStore.import_csv` once written with ``to_csv(index=False)``.

    Raises:
        ConfigError: the log holds no simulator truth.
    """
    import pandas as pd  # noqa: PLC0415

    from sonarlab.io.extra import read_extra  # noqa: PLC0415

    rows = []
    for _t, rec in read_extra(path, TRUTH_TOPIC):
        raw = rec.get("pipe_angle_rad")
        angle = float(raw) if isinstance(raw, int | float) else None
        visible = angle is not None and bool(rec.get("pipe_visible", True))
        start, end = int(rec["t_start_ns"]), int(rec["t_end_ns"])
        rows.append(
            {
                "t_ns": start + (end - start) // 2,
                "scan_index": int(rec["scan_index"]),
                "t_start_ns": start,
                "t_end_ns": end,
                "kind": "pipe_angle" if visible else "absent",
                "pipe_angle_rad": angle if visible else None,
                "annotator": "simulator",
                "label_set": TRUTH_LABEL_SET,
                "source": "simulator",
            }
        )
    return pd.DataFrame(rows)

"""The leaderboard of :func:`sonarlab.tune` as a figure: agreement with its interval per configuration."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from sonarlab.errors import ConfigError

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from sonarlab.tune import TuneResult

__all__ = ["board"]


def board(result: TuneResult, *, top: int = 25) -> Figure:
    """The board's leading configurations: sign agreement with its Wilson 95% interval.

    One row per configuration, best at the top, as a point with its interval; sonarlab's
    default configuration is added below the others when it ranks lower, and drawn in grey.
    The shaded band is the nested cross-validation estimate with its interval (the number to
    quote: the board's best is the maximum of many tries), the dashed line chance (50%).

    Args:
        result: From :func:`sonarlab.tune` (or ``TuneResult.load``).
        top: How many of the leading configurations to draw (>= 1).

    Raises:
        ConfigError: ``top`` < 1.
    """
    import pandas as pd  # noqa: PLC0415
    from matplotlib.figure import Figure  # noqa: PLC0415

    if top < 1:
        raise ConfigError(f"top must be >= 1, got {top}")
    table = result.board
    shown = table.head(top)
    default = table[table["default"].astype(bool)]
    if len(default) and int(default["rank"].iloc[0]) > top:
        shown = pd.concat([shown, default.head(1)])
    n = len(shown)
    fig = Figure(figsize=(9.0, 1.6 + 0.28 * n), layout="constrained")
    ax = fig.add_subplot()
    y = np.arange(n)[::-1]
    agree = 100 * shown["agreement"].to_numpy(np.float64)
    low = 100 * shown["ci_low"].to_numpy(np.float64)
    high = 100 * shown["ci_high"].to_numpy(np.float64)
    is_default = shown["default"].to_numpy(bool)
    nested = result.nested
    n_low, n_high = nested.interval
    ax.axvspan(100 * n_low, 100 * n_high, color="tab:green", alpha=0.15, lw=0)
    ax.axvline(100 * nested.agreement, color="tab:green", lw=1.5, label=f"nested CV: {nested.text()}")
    ax.axvline(50.0, color="0.4", ls="--", lw=1, label="chance (50%)")
    for flag, colour, name in ((False, "tab:blue", "configuration"), (True, "0.5", "sonarlab's default")):
        m = is_default == flag
        if m.any():
            ax.errorbar(
                agree[m],
                y[m],
                xerr=[agree[m] - low[m], high[m] - agree[m]],
                fmt="o",
                color=colour,
                ecolor=colour,
                capsize=2,
                ms=4,
                label=f"{name} (Wilson 95%)",
            )
    ax.set_yticks(y, [f"{int(r)}. {c}" for r, c in zip(shown["rank"], shown["configuration"], strict=True)])
    ax.tick_params(axis="y", labelsize=8)
    ax.set_xlabel("sign agreement with the labels (%)")
    ax.set_xlim(min(45.0, float(low.min()) - 2), min(100.0, float(high.max()) + 2))
    ax.set_title(
        f"{len(table)} configurations on {nested.n_scored} labelled scans, folds by {result.fold_kind}",
        fontsize=10,
    )
    ax.legend(loc="lower left", fontsize=8)
    ax.grid(axis="x", alpha=0.3)
    return fig

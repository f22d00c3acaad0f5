"""What :func:`sonarlab.tune` returns and keeps: the board, both estimates, the chosen model."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final, Literal

import numpy as np

from sonarlab._version import __version__
from sonarlab.criterion import BottomModel
from sonarlab.errors import ConfigError, ModelError
from sonarlab.evaluate import wilson_interval
from sonarlab.tune.space import Configuration

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["TUNING_FORMAT", "TUNING_FORMAT_VERSION", "CommitteeMember", "Estimate", "FoldKind", "TuneResult"]

FoldKind = Literal["log", "time"]
"""How the folds were made: one per labelled log, or contiguous blocks of time."""
TUNING_FORMAT: Final = "sonarlab.tuning"
"""``format`` of the tuning record kept in a tuned model's provenance."""
TUNING_FORMAT_VERSION: Final = 1


@dataclass(frozen=True, slots=True)
class Estimate:
    """A sign agreement: ``n_correct`` of ``n_scored`` labelled scans, with its Wilson interval."""

    n_correct: int
    n_scored: int
    level: float = 0.95

    @property
    def agreement(self) -> float:
        """``n_correct / n_scored`` (NaN for none)."""
        return self.n_correct / self.n_scored if self.n_scored else math.nan

    @property
    def interval(self) -> tuple[float, float]:
        """The Wilson score interval at :attr:`level`."""
        return wilson_interval(self.n_correct, self.n_scored, self.level)

    def text(self) -> str:
        """E.g. ``84/100  84.0% [75.6%, 89.9%]``."""
        low, high = self.interval
        if not self.n_scored:
            return "0/0"
        share = f"{100 * self.agreement:.1f}% [{100 * low:.1f}%, {100 * high:.1f}%]"
        return f"{self.n_correct}/{self.n_scored}  {share}"

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dict with the agreement and interval."""
        low, high = self.interval
        return {
            "n_correct": self.n_correct,
            "n_scored": self.n_scored,
            "agreement": _finite(self.agreement),
            "ci_low": _finite(low),
            "ci_high": _finite(high),
            "level": self.level,
        }


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


@dataclass(frozen=True, slots=True, eq=False)
class CommitteeMember:
    """A leading configuration of the board with its fitted bottom model (for ``label queue``)."""

    configuration: Configuration
    model: BottomModel


@dataclass(frozen=True, slots=True, eq=False)
class TuneResult:
    """The outcome of :func:`tune`: the board, both estimates, the chosen model.

    Attributes:
        board: One row per configuration, best first: ``rank``, ``configuration`` (its name),
            ``features`` (joined by ``+``), ``quantizer``, ``n_symbols``, ``divergence``,
            ``half_angle_deg`` (NaN: no crop), ``n_correct``, ``n_scored``, ``agreement``,
            ``ci_low``, ``ci_high`` (Wilson 95%), ``n_no_eps`` (scored scans without eps,
            charged as misses), ``fold_min``, ``fold_max`` (its lowest and highest agreement
            over the folds), ``default`` (sonarlab's default configuration), then
            ``fold<j>_correct`` and ``fold<j>_scored`` for every fold ``j``.
        folds: One row per fold: ``fold``, ``name``, ``log_sha256`` (None for a block of time
            over several logs), ``n_scored``, ``t_first_ns``, ``t_last_ns``.
        nested_folds: One row per outer fold of the nested cross-validation: ``fold``,
            ``chosen`` (the configuration ranked first on the other folds), ``inner_agreement``
            (its agreement there), ``n_correct``, ``n_scored`` (on this fold).
        board_max: The board's best agreement: optimistic, the maximum over the configurations.
        nested: The nested cross-validation estimate: the one to quote.
        chosen: The board's first configuration.
        model: Its bottom model, with the tuning record in ``provenance.tuning``.
        committee: The board's leading configurations with their models, best first.
        units: The scored labelled scans: ``log_sha256``, ``t_ns`` (the label's time),
            ``side_sign`` (+1 starboard, -1 port), ``fold``.
        fold_kind: ``log`` (leave one log out) or ``time`` (contiguous blocks).
        settings: The search and protocol settings (space, budget, seed, folds, dead band,
            label set, bottom data, logs).
    """

    board: pd.DataFrame = field(repr=False)
    folds: pd.DataFrame = field(repr=False)
    nested_folds: pd.DataFrame = field(repr=False)
    board_max: Estimate
    nested: Estimate
    chosen: Configuration
    model: BottomModel = field(repr=False)
    committee: tuple[CommitteeMember, ...] = field(repr=False)
    units: pd.DataFrame = field(repr=False)
    fold_kind: FoldKind
    settings: Mapping[str, Any] = field(repr=False)

    @property
    def better_than_chance(self) -> bool:
        """Whether the nested estimate's interval lies above 50%: the search found a real signal."""
        return self.nested.interval[0] > 0.5

    def headline(self) -> str:
        """The two estimates in words, the board's maximum marked as optimistic."""
        n = len(self.board)
        nested = (
            f"nested cross-validation:  {self.nested.text()}  (selection inside each of "
            f"{len(self.folds)} folds by {self.fold_kind}: the estimate to quote)"
        )
        best = f"best of {n} configurations: {self.board_max.text()}  (the board's maximum: optimistic)"
        lines = [best, nested]
        if not self.better_than_chance:
            lines.append(
                "the nested interval reaches 50%: on these labels no configuration is shown to beat "
                "chance, and the board's maximum is not to be trusted"
            )
        return "\n".join(lines)

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the chosen model (a normal bottom model file, the search in its provenance)."""
        self.model.save(path)

    def write_board(self, path: str | os.PathLike[str]) -> None:
        """Write the board: ``.csv`` (one row per configuration) or ``.json`` (the whole record).

        Raises:
            ConfigError: the suffix is neither.
        """
        target = Path(path)
        suffix = target.suffix.lower()
        if suffix == ".csv":
            self.board.to_csv(target, index=False)
        elif suffix == ".json":
            target.write_text(json.dumps(self.to_dict(), indent=1, allow_nan=False) + "\n", encoding="utf-8")
        else:
            raise ConfigError(f"{target}: write the leaderboard as .csv or .json")

    def summary(self, top: int = 20) -> dict[str, Any]:
        """What a report shows: both estimates, the protocol and the board's first ``top`` rows."""
        cols = ["rank", "configuration", "n_correct", "n_scored", "agreement", "ci_low", "ci_high", "default"]
        return {
            "chosen": self.chosen.name,
            "board_max": self.board_max.to_dict(),
            "nested": self.nested.to_dict(),
            "better_than_chance": self.better_than_chance,
            "fold_kind": self.fold_kind,
            "n_folds": len(self.folds),
            "n_configurations": len(self.board),
            "space_size": self.settings.get("space_size"),
            "label_set": self.settings.get("label_set"),
            "rows": _records(self.board.head(top)[cols]),
        }

    def to_dict(self) -> dict[str, Any]:
        """The tuning record (JSON-safe): what ``provenance.tuning`` of :attr:`model` holds."""
        shas = list(dict.fromkeys(self.units["log_sha256"].tolist()))
        where = {s: i for i, s in enumerate(shas)}
        board = self.board.astype(object).where(self.board.notna(), None)
        return {
            "format": TUNING_FORMAT,
            "format_version": TUNING_FORMAT_VERSION,
            "sonarlab_version": __version__,
            "chosen": self.chosen.to_dict(),
            "board_max": self.board_max.to_dict(),
            "nested": self.nested.to_dict(),
            "better_than_chance": self.better_than_chance,
            "fold_kind": self.fold_kind,
            "folds": _records(self.folds),
            "nested_folds": _records(self.nested_folds),
            "board": {
                "columns": list(self.board.columns),
                "rows": [_plain(r) for r in board.to_numpy().tolist()],
            },
            "units": {
                "logs": shas,
                "log": [where[s] for s in self.units["log_sha256"]],
                "t_ns": [int(t) for t in self.units["t_ns"]],
                "side_sign": [int(v) for v in self.units["side_sign"]],
                "fold": [int(v) for v in self.units["fold"]],
            },
            "committee": [
                {"configuration": m.configuration.to_dict(), "model": m.model.to_dict()}
                for m in self.committee
            ],
            "settings": dict(self.settings),
        }

    @staticmethod
    def from_model(model: BottomModel) -> TuneResult:
        """The result a tuned model was chosen by, from its provenance.

        Raises:
            ModelError: the model was not chosen by :func:`tune`, or its record is damaged.
        """
        import pandas as pd  # noqa: PLC0415

        data = model.provenance.tuning
        if data is None or data.get("format") != TUNING_FORMAT:
            raise ModelError(
                "this bottom model was not chosen by `sonarlab tune` (its provenance holds no search)",
                hint="pass the model file `sonarlab tune -o` wrote",
            )
        if int(data.get("format_version", 0)) > TUNING_FORMAT_VERSION:
            raise ModelError(
                f"the tuning record is of version {data.get('format_version')}, newer than this "
                f"sonarlab {__version__} reads",
                hint="upgrade sonarlab",
            )
        try:
            board_data = data["board"]
            board = pd.DataFrame(board_data["rows"], columns=board_data["columns"])
            board = board.astype({"half_angle_deg": float})
            units = data["units"]
            committee = tuple(
                CommitteeMember(
                    Configuration.from_dict(m["configuration"]), BottomModel.from_dict(m["model"])
                )
                for m in data["committee"]
            )
            nested, top = data["nested"], data["board_max"]
            return TuneResult(
                board=board,
                folds=pd.DataFrame(data["folds"]),
                nested_folds=pd.DataFrame(data["nested_folds"]),
                board_max=Estimate(int(top["n_correct"]), int(top["n_scored"]), float(top["level"])),
                nested=Estimate(int(nested["n_correct"]), int(nested["n_scored"]), float(nested["level"])),
                chosen=Configuration.from_dict(data["chosen"]),
                model=model,
                committee=committee,
                units=pd.DataFrame(
                    {
                        "log_sha256": [units["logs"][i] for i in units["log"]],
                        "t_ns": np.asarray(units["t_ns"], dtype=np.int64),
                        "side_sign": np.asarray(units["side_sign"], dtype=np.int64),
                        "fold": np.asarray(units["fold"], dtype=np.int64),
                    }
                ),
                fold_kind=data["fold_kind"],
                settings=data["settings"],
            )
        except (KeyError, TypeError, ValueError, IndexError) as err:
            raise ModelError(f"damaged tuning record in the model's provenance ({err!r})") from err

    @staticmethod
    def load(path: str | os.PathLike[str]) -> TuneResult:
        """:meth:`from_model` of the model file at ``path`` (as ``sonarlab tune -o`` wrote it).

        Raises:
            FileNotFoundError: no such file.
            ModelError: not a bottom model, or not a tuned one (the message names the file).
        """
        try:
            return TuneResult.from_model(BottomModel.load(path))
        except ModelError as err:
            if err.path is not None:
                raise
            raise ModelError(err.message, path=path, hint=err.hint) from err


def _plain(row: list[Any]) -> list[Any]:
    out: list[Any] = []
    for value in row:
        v = value.item() if isinstance(value, np.generic) else value
        out.append(None if isinstance(v, float) and not math.isfinite(v) else v)
    return out


def _records(frame: pd.DataFrame) -> list[dict[str, Any]]:
    cols = [str(c) for c in frame.columns]
    return [dict(zip(cols, _plain(list(r)), strict=True)) for r in frame.astype(object).to_numpy().tolist()]

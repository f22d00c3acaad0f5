from __future__ import annotations

import functools
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest

from sonarlab.types import PingBatch

if TYPE_CHECKING:
    from sonarlab.io.base import Log

ROOT = Path(__file__).resolve().parent.parent
DEMO = ROOT / "sonarlab" / "data" / "demo-ping360.csv"
EXPORT = ROOT / "data_fixtures" / "ping360-export.csv"


def make_batch(
    n: int = 10,
    width: int = 6,
    *,
    unit: str = "grad",
    seed: int = 0,
    t0: int = 1_780_308_000_000_000_000,
) -> PingBatch:
    """A small batch of pings with integer intensities and varying sample counts."""
    rng = np.random.default_rng(seed)
    n_samples = rng.integers(0, width + 1, n).astype(np.int32)
    n_samples[0] = width
    inten = rng.integers(0, 256, (n, width)).astype(np.float32)
    inten[np.arange(width)[None, :] >= n_samples[:, None]] = np.nan
    raw = rng.uniform(0, 399, n)
    return PingBatch(
        t_ns=t0 + np.arange(n, dtype=np.int64) * 50_000_000,
        raw_angle=raw,
        angle_rad=np.zeros(n),
        range_start_m=np.full(n, 0.75, np.float32),
        range_step_m=np.full(n, 0.0125, np.float32),
        n_samples=n_samples,
        intensities=inten,
        raw_angle_unit=unit,  # type: ignore[arg-type]
        gain=np.ones(n, np.float32),
        frequency_hz=np.full(n, 750_000.0, np.float32),
    )


def read_pings(log: Log, start_ns: int | None = None, stop_ns: int | None = None) -> PingBatch:
    """Every ping of ``log`` (or those in ``[start_ns, stop_ns)``) in one batch; empty when none."""
    batches = list(log.pings(start_ns, stop_ns))
    return PingBatch.concat(batches) if batches else PingBatch.empty(log.raw_angle_unit)


@pytest.fixture
def batch() -> PingBatch:
    return make_batch()


class failing_on_call:  # noqa: N801 - used like a function
    """A stand-in for a method that fails with ``error`` on its ``n``-th call, else calls ``real``.

    ``calls`` counts the calls so far.
    """

    def __init__(self, real: Any, n: int, error: Exception) -> None:
        self.real, self.n, self.error, self.calls = real, n, error, 0

    def __get__(self, obj: object, owner: type | None = None) -> Any:
        return functools.partial(self, obj) if obj is not None else self

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        self.calls += 1
        if self.calls == self.n:
            raise self.error
        return self.real(*args, **kwargs)


def run_cli(*args: str, ok: bool = True) -> str:
    """Run ``sonarlab -q ARGS`` in-process; check it succeeds, or fails as a CLI user sees it."""
    from click.testing import CliRunner

    from sonarlab.cli import main

    result = CliRunner().invoke(main, ["-q", *args])
    if ok:
        assert result.exit_code == 0, result.output
    else:
        assert result.exit_code != 0, result.output
        assert "Traceback" not in result.output
        assert result.exception is None or isinstance(result.exception, SystemExit)
    return result.output

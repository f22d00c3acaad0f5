from __future__ import annotations

import numpy as np
import pytest

from sonarlab.types import PingBatch, Scan
from tests.conftest import make_batch


def test_fields_are_normalized_to_their_dtypes() -> None:
    b = make_batch(4, 3)
    assert b.t_ns.dtype == np.int64
    assert b.raw_angle.dtype == np.float64
    assert b.range_step_m.dtype == np.float32
    assert b.n_samples.dtype == np.int32
    assert b.intensities.dtype == np.float32
    assert len(b) == 4
    assert b.max_samples == 3


def test_shape_mismatch_is_refused() -> None:
    b = make_batch(4, 3)
    with pytest.raises(ValueError, match=r"raw_angle has 3 values for 4 pings"):
        PingBatch(
            b.t_ns,
            b.raw_angle[:3],
            b.angle_rad,
            b.range_start_m,
            b.range_step_m,
            b.n_samples,
            b.intensities,
        )
    with pytest.raises(ValueError, match=r"intensities must have shape \(4, max_samples\)"):
        PingBatch(
            b.t_ns,
            b.raw_angle,
            b.angle_rad,
            b.range_start_m,
            b.range_step_m,
            b.n_samples,
            b.intensities[:2],
        )
    with pytest.raises(ValueError, match=r"n_samples must lie in \[0, 3\]"):
        PingBatch(
            b.t_ns,
            b.raw_angle,
            b.angle_rad,
            b.range_start_m,
            b.range_step_m,
            b.n_samples + 5,
            b.intensities,
        )


def test_concat_pads_narrow_batches_with_nan() -> None:
    a, b = make_batch(3, 2, seed=1), make_batch(2, 5, seed=2)
    joined = PingBatch.concat([a, b])
    assert joined.intensities.shape == (5, 5)
    np.testing.assert_array_equal(joined.intensities[:3, :2], a.intensities)
    assert np.isnan(joined.intensities[:3, 2:]).all()
    np.testing.assert_array_equal(joined.t_ns, np.concatenate([a.t_ns, b.t_ns]))


def test_concat_fills_missing_optionals() -> None:
    a = make_batch(2, 2)
    b = PingBatch(
        a.t_ns,
        a.raw_angle,
        a.angle_rad,
        a.range_start_m,
        a.range_step_m,
        a.n_samples,
        a.intensities,
        raw_angle_unit="grad",
    )
    joined = PingBatch.concat([a, b])
    assert joined.gain is not None
    assert np.isnan(joined.gain[2:]).all()


def test_concat_refuses_mixed_units() -> None:
    with pytest.raises(ValueError, match="raw angle units"):
        PingBatch.concat([make_batch(2, unit="grad"), make_batch(2, unit="deg")])


def test_take_keeps_optionals() -> None:
    b = make_batch(6)
    sub = b.take(np.array([True, False, True, False, False, True]))
    assert len(sub) == 3
    assert sub.gain is not None and len(sub.gain) == 3
    assert len(b.take(slice(1, 3))) == 2


def test_scan_checks() -> None:
    b = make_batch(3)
    s = Scan(0, 5, 9, b, 1, complete=True)
    assert s.contains(5) and s.contains(9) and not s.contains(10)
    with pytest.raises(ValueError, match="direction"):
        Scan(0, 5, 9, b, 0, complete=True)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="ends"):
        Scan(0, 9, 5, b, 1, complete=True)

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sonarlab.criterion import kl_divergence
from sonarlab.errors import ConfigError
from sonarlab.sim import theory


@st.composite
def pair(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    """Two distinct strictly positive distributions over the same L symbols."""
    n = draw(st.integers(2, 12))
    weights = st.floats(0.01, 1.0)
    a = np.array(draw(st.lists(weights, min_size=n, max_size=n)))
    b = np.array(draw(st.lists(weights, min_size=n, max_size=n)))
    a, b = a / a.sum(), b / b.sum()
    if np.abs(a - b).max() < 1e-3:
        b = np.roll(b, 1) if np.abs(np.roll(b, 1) - a).max() >= 1e-3 else np.full(n, 1.0 / n)
        if np.abs(a - b).max() < 1e-3:
            b = np.r_[0.9, np.full(n - 1, 0.1 / (n - 1))]
            b = b if np.abs(a - b).max() >= 1e-3 else np.r_[np.full(n - 1, 0.1 / (n - 1)), 0.9]
    return a, b


@given(pair())
@settings(max_examples=200, deadline=None)
def test_divergence_is_strictly_decreasing_along_the_mixture(p: tuple[np.ndarray, np.ndarray]) -> None:
    p1, p2 = p
    w = np.linspace(0.0, 1.0, 201)
    d = theory.divergence_along_mixture(w, p1, p2)
    assert np.all(np.diff(d) < 0)
    assert d[-1] == pytest.approx(0.0, abs=1e-12)
    assert np.all(theory.d_divergence_dw(w[:-1], p1, p2) < 0)
    assert np.all(theory.d2_divergence_dw2(w, p1, p2) > 0)


@given(pair(), st.floats(0.05, 0.95), st.floats(0.0, 1.0))
@settings(max_examples=200, deadline=None)
def test_eps_is_zero_exactly_when_the_weights_are_equal(
    p: tuple[np.ndarray, np.ndarray], r: float, u: float
) -> None:
    p1, p2 = p
    lo, hi = theory.w_interval(r)
    w_plus = lo + u * (hi - lo)
    eps = float(theory.eps_of_w(w_plus, r, p1, p2))
    if abs(w_plus - r) < 1e-9:
        assert eps == pytest.approx(0.0, abs=1e-9)
    else:
        assert eps != 0.0
        # More seabed in the positive half (w+ > w-) means that half is closer to p1.
        assert math.copysign(1.0, eps) == (-1.0 if w_plus > r else 1.0)
    assert float(theory.eps_of_w(r, r, p1, p2)) == pytest.approx(0.0, abs=1e-12)


@given(pair(), st.floats(0.1, 0.9), st.floats(0.1, 0.9))
@settings(max_examples=100, deadline=None)
def test_derivatives_match_finite_differences(p: tuple[np.ndarray, np.ndarray], r: float, u: float) -> None:
    p1, p2 = p
    lo, hi = theory.w_interval(r)
    d = float(theory.offset_of_w(lo + u * (hi - lo), r))
    step = 1e-4
    f = theory.eps_of_offset(np.array([d - step, d, d + step]), r, p1, p2)
    d1, d2 = theory.eps_derivatives_of_offset(d, r, p1, p2)
    assert float(d1) == pytest.approx((f[2] - f[0]) / (2 * step), rel=1e-4, abs=1e-6)
    assert float(d2) == pytest.approx((f[2] - 2 * f[1] + f[0]) / step**2, rel=2e-2, abs=1e-3)


@given(st.floats(0.05, 0.95), st.floats(-3.0, 3.0), st.floats(1.0, 20.0), st.floats(0.1, 1.2))
def test_offset_and_weight_are_inverse(r: float, d: float, h: float, theta: float) -> None:
    w = theory.w_of_offset(d, r, h, theta)
    assert float(theory.offset_of_w(w, r, h, theta)) == pytest.approx(d, abs=1e-9)
    assert float(theory.w_of_offset(0.0, r, h, theta)) == pytest.approx(r)


def test_the_paper_chain_rule_factor() -> None:
    # d w+ / d d = cos^2(Theta w+) / (Theta h): check at the paper's h = 7 m, Theta = pi / 8.
    r, d, eps = 0.3, 0.2, 1e-6
    w = float(theory.w_of_offset(d, r))
    num = float((theory.w_of_offset(d + eps, r) - theory.w_of_offset(d - eps, r)) / (2 * eps))
    assert num == pytest.approx(math.cos(math.pi / 8 * w) ** 2 / (math.pi / 8 * 7.0), rel=1e-6)


def test_random_simplex_and_bad_inputs() -> None:
    p = theory.random_simplex(np.random.default_rng(0), 8)
    assert p.shape == (8,) and (p > 0).all() and p.sum() == pytest.approx(1.0)
    with pytest.raises(ConfigError, match="n_symbols must be >= 2"):
        theory.random_simplex(np.random.default_rng(0), 1)
    with pytest.raises(ConfigError, match="p1 must be a strictly positive distribution"):
        theory.divergence_along_mixture(0.5, [0.5, 0.6], [0.5, 0.5])
    with pytest.raises(ConfigError, match=r"r must lie in \[0, 1\]"):
        theory.w_interval(1.5)


@pytest.mark.parametrize(
    "make", [theory.figure_eps, theory.figure_first_derivative, theory.figure_second_derivative]
)
def test_figures_draw_one_curve_per_r(make: object) -> None:
    fig = make(rs=(0.2, 0.3, 0.4))  # type: ignore[operator]
    ax = fig.axes[0]
    curves = [line for line in ax.get_lines() if len(line.get_xdata()) > 2]
    assert len(curves) == 3
    assert "(m)" in ax.get_xlabel()


def test_the_eps_figure_can_be_drawn_against_the_weight() -> None:
    fig = theory.figure_eps(rs=(0.2, 0.4), against="weight")
    ax = fig.axes[0]
    assert "w+" in ax.get_xlabel()
    curves = [line for line in ax.get_lines() if np.asarray(line.get_xdata()).size > 2]
    xs = np.concatenate([np.asarray(line.get_xdata()) for line in curves])
    assert xs.min() > 0.0 and xs.max() < 0.8  # weights of r = 0.2 and 0.4: (0, 0.4) and (0, 0.8)
    with pytest.raises(ConfigError, match="against must be 'offset' or 'weight', got 'd'"):
        theory.figure_eps(against="d")  # type: ignore[arg-type]


def test_the_curves_use_the_criterions_divergence() -> None:
    p1, p2 = np.array([0.5, 0.3, 0.2]), np.array([0.1, 0.2, 0.7])
    w = np.array([0.0, 0.25, 0.9])
    v = w[:, None] * p1 + (1 - w[:, None]) * p2
    assert theory.kl is kl_divergence
    np.testing.assert_array_equal(theory.divergence_along_mixture(w, p1, p2), kl_divergence(v, p1))

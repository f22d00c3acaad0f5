"""Observability of the offset (Barat & Rendas, Section III.D): eps along the mixture family.

Each half-scan's symbol distribution is a mixture ``v(w) = w p1 + (1 - w) p2`` of the seabed's
``p1`` and the object's ``p2`` (their eq. 4, ``w`` the seabed weight), and the error signal is
``eps = D(v(w+) || p1) - D(v(w-) || p1)`` (eq. 6). With ``r`` the object's share of the whole
scan, ``w- = 2r - w+`` and ``w+`` ranges over ``[max(2r - 1, 0), min(2r, 1)]``. The paper relates
``w+`` to the lateral offset ``d`` and the altitude ``h`` by ``tan(Theta w+) = d / h +
tan(Theta r)``, so that (chain rule) ``d eps / d d = (d eps / d w+) cos^2(Theta w+) / (Theta h)``.

The divergence is the criterion's own, :func:`sonarlab.criterion.kl_divergence` (re-exported
here as ``kl``). This module evaluates these curves and their first and second derivatives in closed form:

- ``dD/dw = sum_i (p1_i - p2_i) ln(v_i / p1_i)`` (eq. 8; the paper's extra ``+ (p1_i - p2_i)``
  sums to zero),
- ``d2D/dw2 = sum_i (p1_i - p2_i)^2 / v_i > 0`` (so D is convex in w; with ``dD/dw = 0`` at
  ``w = 1`` it is strictly decreasing on [0, 1) whenever ``p1 != p2``),
- ``d eps/d w+ = D'(w+) + D'(w-)``, ``d2 eps/d w+2 = D''(w+) - D''(w-)``,
- ``d w+/d d = cos^2(Theta w+) / (Theta h)``, ``d2 w+/d d2 = -sin(2 Theta w+) (d w+/d d) / h``.

The figures (:func:`figure_eps`, :func:`figure_first_derivative`, :func:`figure_second_derivative`)
are those of the paper's Figs. 7-9, for ``h = 7`` m and ``Theta = pi / 8`` by default.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Literal

import numpy as np
import numpy.typing as npt

from sonarlab.criterion import kl_divergence as kl
from sonarlab.errors import ConfigError

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "d2_divergence_dw2",
    "d_divergence_dw",
    "divergence_along_mixture",
    "eps_derivatives_of_offset",
    "eps_of_offset",
    "eps_of_w",
    "figure_eps",
    "figure_first_derivative",
    "figure_second_derivative",
    "kl",
    "offset_of_w",
    "random_simplex",
    "w_interval",
    "w_of_offset",
]

FloatArray = npt.NDArray[np.float64]
DEFAULT_H_M = 7.0
DEFAULT_THETA_RAD = math.pi / 8


def _dist(p: npt.ArrayLike, name: str) -> FloatArray:
    a = np.asarray(p, dtype=np.float64)
    if a.ndim != 1 or a.size < 2 or not np.isfinite(a).all() or (a <= 0).any() or abs(a.sum() - 1) > 1e-9:
        raise ConfigError(f"{name} must be a strictly positive distribution over >= 2 symbols, got {a!r}")
    return a


def random_simplex(rng: np.random.Generator, n_symbols: int) -> FloatArray:
    """A distribution drawn uniformly from the probability simplex (Dirichlet(1, ..., 1)).

    Args:
        rng: The random generator.
        n_symbols: Number of symbols L (>= 2).
    """
    if n_symbols < 2:
        raise ConfigError(f"n_symbols must be >= 2, got {n_symbols}")
    p = rng.dirichlet(np.ones(n_symbols))
    p = np.maximum(p, 1e-12)
    return np.asarray(p / p.sum(), dtype=np.float64)


def _mix(w: npt.ArrayLike, p1: FloatArray, p2: FloatArray) -> FloatArray:
    wa = np.asarray(w, dtype=np.float64)[..., None]
    return np.asarray(wa * p1 + (1.0 - wa) * p2, dtype=np.float64)


def divergence_along_mixture(w: npt.ArrayLike, p1: npt.ArrayLike, p2: npt.ArrayLike) -> FloatArray:
    """``D(v(w) || p1)`` with ``v(w) = w p1 + (1 - w) p2``, nats, for seabed weights ``w`` in [0, 1]."""
    a, b = _dist(p1, "p1"), _dist(p2, "p2")
    return kl(_mix(w, a, b), a)


def d_divergence_dw(w: npt.ArrayLike, p1: npt.ArrayLike, p2: npt.ArrayLike) -> FloatArray:
    """``dD(v(w) || p1)/dw = sum (p1 - p2) ln(v / p1)`` (eq. 8), nats per unit weight."""
    a, b = _dist(p1, "p1"), _dist(p2, "p2")
    v = _mix(w, a, b)
    return np.asarray(((a - b) * np.log(v / a)).sum(axis=-1), dtype=np.float64)


def d2_divergence_dw2(w: npt.ArrayLike, p1: npt.ArrayLike, p2: npt.ArrayLike) -> FloatArray:
    """``d2D(v(w) || p1)/dw2 = sum (p1 - p2)^2 / v`` (> 0: D is convex in w)."""
    a, b = _dist(p1, "p1"), _dist(p2, "p2")
    v = _mix(w, a, b)
    return np.asarray(((a - b) ** 2 / v).sum(axis=-1), dtype=np.float64)


def w_interval(r: float) -> tuple[float, float]:
    """The range ``[max(2r - 1, 0), min(2r, 1)]`` of ``w+`` for an object share ``r`` in [0, 1]."""
    if not 0.0 <= r <= 1.0:
        raise ConfigError(f"r must lie in [0, 1], got {r!r}")
    return max(2 * r - 1, 0.0), min(2 * r, 1.0)


def eps_of_w(w_plus: npt.ArrayLike, r: float, p1: npt.ArrayLike, p2: npt.ArrayLike) -> FloatArray:
    """``eps = D(v(w+) || p1) - D(v(2r - w+) || p1)`` (eq. 6 on the mixture family), nats."""
    wp = np.asarray(w_plus, dtype=np.float64)
    return divergence_along_mixture(wp, p1, p2) - divergence_along_mixture(2 * r - wp, p1, p2)


def w_of_offset(
    d_m: npt.ArrayLike, r: float, h_m: float = DEFAULT_H_M, theta_rad: float = DEFAULT_THETA_RAD
) -> FloatArray:
    """``w+`` from the offset: ``w+ = arctan(d / h + tan(Theta r)) / Theta``.

    Args:
        d_m: Lateral offsets d in metres.
        r: The object's share of the scan.
        h_m: Altitude h in metres.
        theta_rad: Half-angle Theta of the sector in radians.
    """
    d = np.asarray(d_m, dtype=np.float64)
    return np.asarray(np.arctan(d / h_m + math.tan(theta_rad * r)) / theta_rad, dtype=np.float64)


def offset_of_w(
    w_plus: npt.ArrayLike, r: float, h_m: float = DEFAULT_H_M, theta_rad: float = DEFAULT_THETA_RAD
) -> FloatArray:
    """The offset d (m) for a weight ``w+``: ``d = h (tan(Theta w+) - tan(Theta r))``."""
    w = np.asarray(w_plus, dtype=np.float64)
    return np.asarray(h_m * (np.tan(theta_rad * w) - math.tan(theta_rad * r)), dtype=np.float64)


def eps_of_offset(
    d_m: npt.ArrayLike,
    r: float,
    p1: npt.ArrayLike,
    p2: npt.ArrayLike,
    h_m: float = DEFAULT_H_M,
    theta_rad: float = DEFAULT_THETA_RAD,
) -> FloatArray:
    """The error signal eps (nats) as a function of the lateral offset d (m) (the paper's Fig. 7)."""
    return eps_of_w(w_of_offset(d_m, r, h_m, theta_rad), r, p1, p2)


def eps_derivatives_of_offset(
    d_m: npt.ArrayLike,
    r: float,
    p1: npt.ArrayLike,
    p2: npt.ArrayLike,
    h_m: float = DEFAULT_H_M,
    theta_rad: float = DEFAULT_THETA_RAD,
) -> tuple[FloatArray, FloatArray]:
    """First and second derivatives of eps with respect to d (nats/m, nats/m^2; Figs. 8-9).

    Returns:
        ``(d eps/d d, d2 eps/d d2)`` at each offset, by the chain rule of the module docstring.
    """
    w = w_of_offset(d_m, r, h_m, theta_rad)
    wm = 2 * r - w
    e1 = d_divergence_dw(w, p1, p2) + d_divergence_dw(wm, p1, p2)
    e2 = d2_divergence_dw2(w, p1, p2) - d2_divergence_dw2(wm, p1, p2)
    w1 = np.cos(theta_rad * w) ** 2 / (theta_rad * h_m)
    w2 = -np.sin(2 * theta_rad * w) * w1 / h_m
    return np.asarray(e1 * w1, dtype=np.float64), np.asarray(e2 * w1**2 + e1 * w2, dtype=np.float64)


def _curves(
    rs: Sequence[float], p1: FloatArray, p2: FloatArray, h_m: float, theta_rad: float, n: int
) -> list[tuple[float, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]]:
    out = []
    for r in rs:
        lo, hi = w_interval(r)
        w = np.linspace(lo, hi, n)[1:-1]
        d = offset_of_w(w, r, h_m, theta_rad)
        e = eps_of_w(w, r, p1, p2)
        d1, d2 = eps_derivatives_of_offset(d, r, p1, p2, h_m, theta_rad)
        out.append((r, w, d, e, d1, d2))
    return out


def _figure(
    which: int,
    rs: Sequence[float],
    p1: npt.ArrayLike | None,
    p2: npt.ArrayLike | None,
    seed: int,
    n_symbols: int,
    h_m: float,
    theta_rad: float,
    against: Literal["offset", "weight"] = "offset",
) -> Figure:
    from matplotlib.figure import Figure  # noqa: PLC0415 - matplotlib is loaded only for figures

    rng = np.random.default_rng(seed)
    a = random_simplex(rng, n_symbols) if p1 is None else _dist(p1, "p1")
    b = random_simplex(rng, n_symbols) if p2 is None else _dist(p2, "p2")
    fig = Figure(figsize=(6.4, 4.2), layout="constrained")
    ax = fig.add_subplot()
    labels = ("error signal eps (nats)", "d eps / d d (nats/m)", "d2 eps / d d2 (nats/m^2)")
    for r, w, d, e, d1, d2 in _curves(rs, a, b, h_m, theta_rad, 201):
        ax.plot(d if against == "offset" else w, (e, d1, d2)[which], label=f"r = {r:g}")
    ax.axhline(0.0, color="0.5", linewidth=0.8)
    ax.set_xlabel(
        "lateral offset d (m)" if against == "offset" else "mixture weight w+ (seabed, positive half)"
    )
    ax.set_ylabel(labels[which])
    ax.set_title(f"h = {h_m:g} m, Theta = {math.degrees(theta_rad):.1f} deg, L = {len(a)}")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    return fig


def figure_eps(
    rs: Sequence[float] = (0.1, 0.2, 0.3, 0.4),
    p1: npt.ArrayLike | None = None,
    p2: npt.ArrayLike | None = None,
    *,
    seed: int = 0,
    n_symbols: int = 8,
    h_m: float = DEFAULT_H_M,
    theta_rad: float = DEFAULT_THETA_RAD,
    against: Literal["offset", "weight"] = "offset",
) -> Figure:
    """The error signal eps against the offset d over each r's interval of ``w+`` (the paper's Fig. 7).

    Args:
        rs: Object shares r to draw, each in (0, 1).
        p1: Seabed distribution; None: drawn at random in the simplex from ``seed``.
        p2: Object distribution; None: drawn at random.
        seed: Seed for the random distributions.
        n_symbols: L for the random distributions.
        h_m: Altitude in metres.
        theta_rad: Sector half-angle in radians.
        against: ``offset``: eps against d (the caption of Fig. 7); ``weight``: against the
            mixture weight ``w+`` itself (as its text describes it).

    Raises:
        ConfigError: ``against`` is neither, an r outside [0, 1], or p1, p2 not distributions.
    """
    if against not in ("offset", "weight"):
        raise ConfigError(f"against must be 'offset' or 'weight', got {against!r}")
    return _figure(0, rs, p1, p2, seed, n_symbols, h_m, theta_rad, against)


def figure_first_derivative(
    rs: Sequence[float] = (0.1, 0.2, 0.3, 0.4),
    p1: npt.ArrayLike | None = None,
    p2: npt.ArrayLike | None = None,
    *,
    seed: int = 0,
    n_symbols: int = 8,
    h_m: float = DEFAULT_H_M,
    theta_rad: float = DEFAULT_THETA_RAD,
) -> Figure:
    """``d eps / d d`` against d (the paper's Fig. 8); arguments as for :func:`figure_eps`."""
    return _figure(1, rs, p1, p2, seed, n_symbols, h_m, theta_rad)


def figure_second_derivative(
    rs: Sequence[float] = (0.1, 0.2, 0.3, 0.4),
    p1: npt.ArrayLike | None = None,
    p2: npt.ArrayLike | None = None,
    *,
    seed: int = 0,
    n_symbols: int = 8,
    h_m: float = DEFAULT_H_M,
    theta_rad: float = DEFAULT_THETA_RAD,
) -> Figure:
    """``d2 eps / d d2`` against d (the paper's Fig. 9); arguments as for :func:`figure_eps`."""
    return _figure(2, rs, p1, p2, seed, n_symbols, h_m, theta_rad)

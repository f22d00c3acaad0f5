"""The scanning profiler: sweep pattern, beam geometry and echo synthesis, vectorized over pings.

The head sweeps the sector ``[-Theta, Theta]`` back and forth in steps ``dtheta``, one ping per
step, starting at ``-Theta`` moving to starboard. Its scan plane is orthogonal to the vehicle's
heading, turned about the vertical by the skew offset; the head angle is measured in that plane
from the vertical (plus the roll offset), positive to starboard. Each ping is the echo of
``n_rays`` rays spread over the beam width (a Gaussian beam pattern, -3 dB at the edges): each ray
meets the seabed plane or the pipe's cylinder first, and contributes its material's echo shape
at that range, weighted by the beam pattern. Rays stop at their first hit, so the seabed behind
the pipe lies in its acoustic shadow.

The echo of one ray of amplitude ``A`` first hitting at range ``R`` is, at range ``r``::

    A * exp(-(r - R)**2 / (2 rise**2))   for r < R   (leading edge)
    A * exp(-(r - R) / decay)            for r >= R  (trailing edge)

with ``A = reflectivity * texture * cos(incidence) ** exponent`` and, for the seabed, the decay
lengthened at oblique incidence (``decay / max(cos(incidence), 0.25)``). The summed profile is
multiplied by speckle (gamma, mean 1, ``speckle_looks`` looks), additive Rayleigh noise of scale
``noise_level`` is added, and the result is rounded and clipped to 8 bits, as a real sonar
reports it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from sonarlab.sim.scene import Scene

__all__ = ["SonarConfig", "first_hits", "pings_per_chunk", "scan_bounds", "sweep_angles", "synthesize"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
_CHUNK_PINGS = 256
_CHUNK_ELEMENTS = 1 << 21  # pings x rays x (samples or segments) synthesized at once
_MIN_EXP = -40.0


@dataclass(frozen=True, slots=True)
class SonarConfig:
    """The sonar's settings.

    Attributes:
        half_angle_rad: Half-width ``Theta`` of the scanned sector, in radians.
        step_rad: Head step between pings, in radians.
        ping_rate_hz: Pings per second.
        beam_width_rad: Full -3 dB beam width, in radians.
        n_rays: Rays integrated across the beam width (>= 1).
        max_range_m: Range the samples cover, in metres: sample ``i`` is at
            ``i * max_range_m / n_samples``.
        n_samples: Samples per ping; the range step is ``max_range_m / n_samples``.
        skew_rad: Rotation of the scan plane about the vertical, in radians (Fig. 5a).
        roll_rad: Roll offset of the head, in radians (positive: the sonar axis points to
            starboard of the vertical; Fig. 6).
        speckle_looks: Shape of the gamma speckle (mean 1); larger is smoother.
        noise_level: Scale of the additive Rayleigh noise, in intensity units.
    """

    half_angle_rad: float = math.radians(20.0)
    step_rad: float = math.radians(1.0)
    ping_rate_hz: float = 20.0
    beam_width_rad: float = math.radians(1.4)
    n_rays: int = 5
    max_range_m: float = 7.0
    n_samples: int = 500
    skew_rad: float = 0.0
    roll_rad: float = 0.0
    speckle_looks: float = 2.0
    noise_level: float = 2.0

    @property
    def steps_per_sweep(self) -> int:
        """Head steps from one end of the sector to the other."""
        return max(1, round(2.0 * self.half_angle_rad / self.step_rad))

    @property
    def range_step_m(self) -> float:
        """Sample spacing in metres."""
        return self.max_range_m / self.n_samples

    @property
    def ping_interval_ns(self) -> int:
        """Time between pings in ns."""
        return round(1e9 / self.ping_rate_hz)

    def ray_offsets(self) -> tuple[FloatArray, FloatArray]:
        """Angular offsets of the rays from the beam's centre (rad) and their weights (sum 1)."""
        if self.n_rays == 1:
            return np.zeros(1), np.ones(1)
        half = 0.5 * self.beam_width_rad
        off = np.linspace(-half, half, self.n_rays)
        weight = np.power(2.0, -((off / half) ** 2))  # -3 dB (one half) at the beam's edges
        return off, weight / weight.sum()


def sweep_angles(n_pings: int, sonar: SonarConfig, first: int = 0) -> FloatArray:
    """Head angles (rad) of pings ``first .. first + n_pings - 1`` of a back-and-forth sweep.

    Ping 0 is at ``-Theta``; the head moves to starboard by ``step_rad`` per ping to ``+Theta``
    (after ``steps_per_sweep`` pings), then back, and so on.
    """
    k = sonar.steps_per_sweep
    j = np.arange(first, first + n_pings, dtype=np.int64) % (2 * k)
    pos = np.where(j <= k, j, 2 * k - j)
    half = 0.5 * k * sonar.step_rad
    return np.asarray(-half + pos * sonar.step_rad, dtype=np.float64)


def scan_bounds(n_pings: int, sonar: SonarConfig) -> tuple[IntArray, IntArray]:
    """First and one-past-last ping index of each sweep, as :func:`sonarlab.assemble_scans` cuts.

    A scan ends at the ping holding the sweep's extreme angle; the next starts after it. So
    scan 0 holds ``steps_per_sweep + 1`` pings and later ones ``steps_per_sweep``; the last may
    be shorter when the run ends mid-sweep.
    """
    k = sonar.steps_per_sweep
    if n_pings <= 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    ends = np.arange(k + 1, n_pings, k, dtype=np.int64)
    stops = np.concatenate([ends, [n_pings]])
    starts = np.concatenate([[0], ends])
    return starts.astype(np.int64), stops.astype(np.int64)


def synthesize(
    scene: Scene,
    sonar: SonarConfig,
    x: FloatArray,
    y: FloatArray,
    z: FloatArray,
    yaw: FloatArray,
    angle: FloatArray,
    rng: np.random.Generator,
) -> npt.NDArray[np.float32]:
    """8-bit echo profiles of pings, vectorized over pings, rays and samples.

    Args:
        scene: The world.
        sonar: The sonar settings.
        x: float64[n] sonar x (north) at each ping, m.
        y: float64[n] sonar y (east), m.
        z: float64[n] sonar height, m (the seabed is near 0).
        yaw: float64[n] vehicle heading, rad from north towards east.
        angle: float64[n] head angle in the scan plane, rad (0 down, + starboard).
        rng: The random generator (speckle, texture, noise).

    Returns:
        float32[n, n_samples] integer intensities in 0..255.
    """
    n = x.shape[0]
    out = np.empty((n, sonar.n_samples), np.float32)
    step = pings_per_chunk(scene, sonar)
    for lo in range(0, n, step):
        hi = min(n, lo + step)
        out[lo:hi] = _chunk(scene, sonar, x[lo:hi], y[lo:hi], z[lo:hi], yaw[lo:hi], angle[lo:hi], rng)
    return out


def pings_per_chunk(scene: Scene, sonar: SonarConfig) -> int:
    """How many pings :func:`synthesize` computes at once.

    Its temporaries are ``[pings, rays, samples]`` (echo shapes) and ``[pings, rays, segments]``
    (pipe hits), so the chunk shrinks as rays, samples or pipe segments grow, keeping memory
    bounded (tens of MB) whatever the settings: at most 256 pings, at least one.
    """
    segments = max(0, int(scene.pipe_xy.shape[0]) - 1)
    per_ping = sonar.n_rays * max(sonar.n_samples, 2 * segments)
    return int(max(1, min(_CHUNK_PINGS, _CHUNK_ELEMENTS // per_ping)))


def first_hits(
    scene: Scene,
    sonar: SonarConfig,
    x: FloatArray,
    y: FloatArray,
    z: FloatArray,
    yaw: FloatArray,
    angle: FloatArray,
) -> tuple[FloatArray, FloatArray, npt.NDArray[np.bool_], FloatArray, FloatArray, FloatArray]:
    """The first surface each ray meets.

    Returns:
        ``(range_m, cos_incidence, on_pipe, hit_x, hit_y, weights)``: float64[n, n_rays] range
        (inf: no hit), cosine of the incidence angle, whether the pipe was hit, the hit point
        (m), and the rays' beam weights float64[n_rays].
    """
    off, weight = sonar.ray_offsets()
    alpha = angle[:, None] + sonar.roll_rad + off[None, :]
    heading = yaw + sonar.skew_rad
    stx, sty = -np.sin(heading), np.cos(heading)
    sa = np.sin(alpha)
    dx, dy, dz = sa * stx[:, None], sa * sty[:, None], -np.cos(alpha)
    gx, gy = scene.slope_gx, scene.slope_gy
    num = (gx * x + gy * y - z)[:, None]
    den = dz - gx * dx - gy * dy
    with np.errstate(divide="ignore", invalid="ignore"):
        t_bed = num / den
    t_bed = np.where((den < 0) & (t_bed > 0), t_bed, np.inf)
    normal = scene.seabed_normal
    cos_bed = np.clip(-(dx * normal[0] + dy * normal[1] + dz * normal[2]), 0.0, 1.0)
    t_pipe = np.full(alpha.shape, np.inf)
    cos_pipe = np.zeros(alpha.shape)
    if scene.has_pipe:
        t_pipe, cos_pipe = _pipe_hits(scene, sonar, x, y, z, dx, dy, dz)
    on_pipe = t_pipe < t_bed
    rng_m = np.where(on_pipe, t_pipe, t_bed)
    cos_inc = np.where(on_pipe, cos_pipe, cos_bed)
    finite = np.isfinite(rng_m)
    r0 = np.where(finite, rng_m, 0.0)
    hx = x[:, None] + r0 * dx
    hy = y[:, None] + r0 * dy
    return rng_m, cos_inc, on_pipe, hx, hy, weight


def _pipe_hits(
    scene: Scene,
    sonar: SonarConfig,
    x: FloatArray,
    y: FloatArray,
    z: FloatArray,
    dx: FloatArray,
    dy: FloatArray,
    dz: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Range to the pipe's cylinder (inf: miss) and cosine of incidence, float64[n, rays]."""
    c0, u, length = scene.pipe_axis_3d()
    # Only segments that can be within range of these pings (bounding-box test).
    reach = sonar.max_range_m + scene.pipe_diameter_m
    ends = c0[:, :2] + u[:, :2] * length[:, None]
    seg_lo = np.minimum(c0[:, :2], ends) - reach
    seg_hi = np.maximum(c0[:, :2], ends) + reach
    near = (
        (seg_lo[:, 0] <= x.max())
        & (seg_hi[:, 0] >= x.min())
        & (seg_lo[:, 1] <= y.max())
        & (seg_hi[:, 1] >= y.min())
    )
    shape = dx.shape
    if not near.any():
        return np.full(shape, np.inf), np.zeros(shape)
    c0, u, length = c0[near], u[near], length[near]
    a = scene.radius_m
    wx = x[:, None] - c0[None, :, 0]  # [n, K]
    wy = y[:, None] - c0[None, :, 1]
    wz = z[:, None] - c0[None, :, 2]
    wu = wx * u[None, :, 0] + wy * u[None, :, 1] + wz * u[None, :, 2]
    ww = wx**2 + wy**2 + wz**2
    ddx, ddy, ddz = dx[..., None], dy[..., None], dz[..., None]  # [n, R, 1]
    du = ddx * u[:, 0] + ddy * u[:, 1] + ddz * u[:, 2]  # [n, R, K]
    wd = ddx * wx[:, None, :] + ddy * wy[:, None, :] + ddz * wz[:, None, :]
    qa = 1.0 - du**2
    qb = 2.0 * (wd - wu[:, None, :] * du)
    qc = (ww - wu**2 - a * a)[:, None, :]
    disc = qb**2 - 4.0 * qa * qc
    ok = (disc >= 0.0) & (qa > 1e-12)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (-qb - np.sqrt(np.where(ok, disc, 0.0))) / (2.0 * np.where(ok, qa, 1.0))
    axial = wu[:, None, :] + t * du
    hz = z[:, None, None] + t * ddz
    hx = x[:, None, None] + t * ddx
    hy = y[:, None, None] + t * ddy
    above = hz >= scene.seabed_z(hx, hy) - 1e-9
    ok &= (t > 0.0) & (axial >= 0.0) & (axial <= length) & above
    t = np.where(ok, t, np.inf)
    k = np.argmin(t, axis=-1)
    t_best = np.take_along_axis(t, k[..., None], axis=-1)[..., 0]
    kk = k[..., None]
    ax_best = np.take_along_axis(axial, kk, axis=-1)[..., 0]
    # Outward normal at the hit: (hit - axis point) / a.
    t0 = np.where(np.isfinite(t_best), t_best, 0.0)
    nx = x[:, None] + t0 * dx - (c0[k, 0] + ax_best * u[k, 0])
    ny = y[:, None] + t0 * dy - (c0[k, 1] + ax_best * u[k, 1])
    nz = z[:, None] + t0 * dz - (c0[k, 2] + ax_best * u[k, 2])
    cos_inc = np.clip(-(dx * nx + dy * ny + dz * nz) / a, 0.0, 1.0)
    return t_best, np.where(np.isfinite(t_best), cos_inc, 0.0)


def _chunk(
    scene: Scene,
    sonar: SonarConfig,
    x: FloatArray,
    y: FloatArray,
    z: FloatArray,
    yaw: FloatArray,
    angle: FloatArray,
    rng: np.random.Generator,
) -> npt.NDArray[np.float32]:
    n = x.shape[0]
    rng_m, cos_inc, on_pipe, hx, hy, weight = first_hits(scene, sonar, x, y, z, yaw, angle)
    refl, decay, rough = scene.region_params(hx, hy)
    texture = np.exp(rough * rng.standard_normal((n, 1)) - 0.5 * rough**2)
    pipe, bed = scene.pipe, scene.seabed
    amp = np.where(
        on_pipe,
        pipe.reflectivity * cos_inc**pipe.incidence_exponent,
        refl * texture * cos_inc**bed.incidence_exponent,
    )
    hit = np.isfinite(rng_m) & (rng_m <= sonar.max_range_m + 1.0)
    amp = np.where(hit, amp, 0.0) * weight[None, :]
    decay_eff = np.where(on_pipe, pipe.decay_m, decay / np.maximum(cos_inc, 0.25))
    rise = np.where(on_pipe, pipe.rise_m, bed.rise_m)
    r0 = np.where(hit, rng_m, -1e3).astype(np.float32)
    inv_decay = (1.0 / decay_eff).astype(np.float32)
    inv_rise2 = (0.5 / rise**2).astype(np.float32)
    ranges = (np.arange(sonar.n_samples, dtype=np.float32) * np.float32(sonar.range_step_m))[None, None, :]
    off = ranges - r0[..., None]  # [n, R, N]
    expo = np.where(off < 0, -(off * off) * inv_rise2[..., None], -off * inv_decay[..., None])
    np.maximum(expo, np.float32(_MIN_EXP), out=expo)
    np.exp(expo, out=expo)
    profile = np.einsum("prn,pr->pn", expo, amp.astype(np.float32))
    looks = sonar.speckle_looks
    profile *= rng.gamma(looks, 1.0 / looks, size=profile.shape).astype(np.float32)
    if sonar.noise_level > 0:
        profile += rng.rayleigh(sonar.noise_level, size=profile.shape).astype(np.float32)
    np.rint(profile, out=profile)
    np.clip(profile, 0.0, 255.0, out=profile)
    return np.asarray(profile, dtype=np.float32)

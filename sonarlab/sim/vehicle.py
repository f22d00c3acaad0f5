"""Vehicle motion in the horizontal plane: open-loop paths and the closed-loop tracker.

Frame as in :mod:`sonarlab.sim.scene` (x north, y east); yaw is measured from north towards
east, so a positive yaw rate turns the vehicle to starboard.

Closed loop (Barat & Rendas, Sections III.E and IV): after each complete scan the criterion's
eps sets the curvature reference of a PD law, ``kappa_k = Kp eps_k + Kd (eps_k - eps_{k-1})``
(their eq. 6 of Section III.E). eps > 0 means the pipe is to starboard, and a positive curvature
turns to starboard, so the signs agree. A yaw-rate loop running at ``control_rate_hz`` turns the
curvature into a yaw-rate reference ``r_ref = surge * kappa`` (saturated at the maximal yaw rate)
and commands the thrusters with ``c = r_ref + K_r (r_ref - r)`` (held between control ticks); the
thrusters follow with first-order dynamics of time constant ``tau``, and the yaw rate is their
output. Kinematics: ``x' = u cos(yaw)``, ``y' = u sin(yaw)``, ``yaw' = r``, integrated at the ping
rate with the exact solution of the thruster lag over each step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = ["PDController", "VehicleConfig", "YawRateVehicle", "open_loop_path"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    """The vehicle and its low-level yaw-rate loop.

    Attributes:
        surge_mps: Forward speed in m/s.
        altitude_m: Height of the sonar above the seabed in m.
        control_rate_hz: Rate of the yaw-rate controller in Hz.
        thruster_tau_s: Time constant of the thrusters' first-order response in s.
        yaw_rate_gain: Proportional gain ``K_r`` of the yaw-rate loop (dimensionless).
        max_yaw_rate_rps: Saturation of the yaw-rate reference in rad/s.
    """

    surge_mps: float = 0.15
    altitude_m: float = 2.0
    control_rate_hz: float = 10.0
    thruster_tau_s: float = 0.2
    yaw_rate_gain: float = 1.0
    max_yaw_rate_rps: float = math.radians(10.0)


@dataclass(slots=True)
class PDController:
    """The curvature law ``kappa_k = sign (Kp eps_k + Kd (eps_k - eps_{k-1}))``, in 1/m.

    ``sign`` is +1 for the paper's controller; -1 inverts it (a test that the tracking can fail).
    A NaN eps (a half-scan without enough pings) keeps the previous curvature.

    Attributes:
        kp: Proportional gain, m^-1 per nat.
        kd: Derivative gain, m^-1 per nat per scan.
        sign: +1 or -1.
        previous: eps of the previous scan (None before the first).
        kappa: Current curvature reference in 1/m.
    """

    kp: float
    kd: float
    sign: float = 1.0
    previous: float | None = None
    kappa: float = 0.0

    def update(self, eps: float) -> float:
        """Take the eps of a new scan and return the curvature reference (1/m)."""
        if not math.isfinite(eps):
            return self.kappa
        prev = eps if self.previous is None else self.previous
        self.kappa = self.sign * (self.kp * eps + self.kd * (eps - prev))
        self.previous = eps
        return self.kappa


@dataclass(slots=True)
class YawRateVehicle:
    """Closed-loop vehicle state, advanced ping by ping (a scalar integrator, not the sonar model).

    Attributes:
        config: The vehicle.
        x: North position in m.
        y: East position in m.
        yaw: Heading in rad.
        rate: Yaw rate in rad/s (the thrusters' output).
        command: Thruster command held since the last control tick, rad/s.
        t_s: Time since the start in s.
        next_tick_s: Time of the next control tick in s.
    """

    config: VehicleConfig
    x: float
    y: float
    yaw: float
    rate: float = 0.0
    command: float = 0.0
    t_s: float = 0.0
    next_tick_s: float = 0.0

    def advance(
        self, n: int, dt_s: float, kappa: float
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """States at the next ``n`` pings, the first being the current state, under ``kappa``.

        Returns:
            ``(x, y, yaw, rate)`` arrays float64[n] (m, m, rad, rad/s); the state is left one
            step after the last.
        """
        cfg = self.config
        out = np.empty((4, n))
        r_max = cfg.max_yaw_rate_rps
        tau = cfg.thruster_tau_s
        lag = math.exp(-dt_s / tau) if tau > 0 else 0.0
        # The exact mean of the first-order response over a step is
        # command + (r0 - command) * carry, with a carry that depends on the step alone.
        carry = (1.0 - lag) * tau / dt_s if tau > 0 else 0.0
        for i in range(n):
            out[:, i] = (self.x, self.y, self.yaw, self.rate)
            if self.t_s + 1e-9 >= self.next_tick_s:
                r_ref = min(max(cfg.surge_mps * kappa, -r_max), r_max)
                self.command = r_ref + cfg.yaw_rate_gain * (r_ref - self.rate)
                self.next_tick_s += 1.0 / cfg.control_rate_hz
            r0 = self.rate
            r1 = self.command + (r0 - self.command) * lag
            mean_rate = self.command + (r0 - self.command) * carry
            yaw_mid = self.yaw + 0.5 * mean_rate * dt_s
            self.x += cfg.surge_mps * math.cos(yaw_mid) * dt_s
            self.y += cfg.surge_mps * math.sin(yaw_mid) * dt_s
            self.yaw += mean_rate * dt_s
            self.rate = r1
            self.t_s += dt_s
        return out[0], out[1], out[2], out[3]


def open_loop_path(
    t_s: FloatArray,
    *,
    surge_mps: float,
    start_xy: tuple[float, float],
    heading_rad: float,
    sway_amplitude_m: float = 0.0,
    sway_period_s: float = 60.0,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """A manually driven pass: along ``heading_rad`` with a sinusoidal lateral oscillation.

    The vehicle's along-track position is ``u t`` and its lateral offset (to starboard of the
    mean track) ``A sin(2 pi t / T)``; its yaw is the direction of its velocity.

    Args:
        t_s: float64[n] times since the start, s.
        surge_mps: Along-track speed, m/s.
        start_xy: Start position (x, y), m.
        heading_rad: Direction of the mean track, rad from north towards east.
        sway_amplitude_m: Lateral amplitude ``A``, m.
        sway_period_s: Lateral period ``T``, s.

    Returns:
        ``(x, y, yaw)`` float64[n] in m, m, rad.
    """
    along = surge_mps * t_s
    omega = 2.0 * math.pi / sway_period_s
    lateral = sway_amplitude_m * np.sin(omega * t_s)
    lateral_rate = sway_amplitude_m * omega * np.cos(omega * t_s)
    fx, fy = math.cos(heading_rad), math.sin(heading_rad)
    sx, sy = -fy, fx  # starboard
    x = start_xy[0] + along * fx + lateral * sx
    y = start_xy[1] + along * fy + lateral * sy
    yaw = heading_rad + np.arctan2(lateral_rate, surge_mps)
    return x, y, yaw

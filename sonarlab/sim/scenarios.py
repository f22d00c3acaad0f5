"""Named scenarios and :func:`simulate`: pings, vehicle track and per-scan ground truth.

Every scenario is the same simulator with its own defaults (:data:`SCENARIOS`); any parameter of
:data:`PARAMETERS` can be overridden. Runs are deterministic given the seed: times start at
2026-01-01T00:00:00Z, and all randomness comes from one :class:`numpy.random.Generator` seeded
from it (a second one, spawned from the same seed, drives the bottom-only pass that fits the
bottom model of a closed-loop run).
"""

from __future__ import annotations

import json
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np
import numpy.typing as npt

from sonarlab.errors import ConfigError
from sonarlab.sim.scene import PATHS, Material, PathName, Scene, pipe_path, project_on_polyline
from sonarlab.sim.sonar import SonarConfig, scan_bounds, sweep_angles, synthesize
from sonarlab.sim.vehicle import PDController, VehicleConfig, YawRateVehicle, open_loop_path
from sonarlab.types import PingBatch, Scan

if TYPE_CHECKING:
    import pandas as pd

    from sonarlab.criterion import BottomModel, ScanResult
    from sonarlab.io.writers import WriteFormat

__all__ = [
    "EPOCH_NS",
    "PARAMETERS",
    "PIPE_TOPIC",
    "SCENARIOS",
    "TRACK_TOPIC",
    "TRUTH_TOPIC",
    "Parameter",
    "Scenario",
    "SimRun",
    "parse_params",
    "simulate",
]

FloatArray = npt.NDArray[np.float64]
EPOCH_NS: Final = 1_767_225_600_000_000_000
"""2026-01-01T00:00:00Z in ns: the time of every run's first ping."""
TRUTH_TOPIC: Final = "/sonarlab/truth"
TRACK_TOPIC: Final = "/sonarlab/track"
PIPE_TOPIC: Final = "/sonarlab/pipe"
"""One record: the pipe's axis as a polyline, ``x_m`` (north) and ``y_m`` (east) lists in metres."""


@dataclass(frozen=True, slots=True)
class Parameter:
    """One simulation parameter.

    Attributes:
        name: Its key (for ``**params`` and ``--set key=value``).
        default: The base default; its type (float, int, bool, str) is the parameter's type.
        help: What it is, with its unit.
        choices: Allowed values of a text parameter.
        minimum: Smallest allowed value of a number (inclusive unless ``open_min``).
        maximum: Largest allowed value of a number (inclusive).
        open_min: Whether ``minimum`` itself is excluded.
        allow_inf: Whether an infinite number is allowed (``change_start_m = inf``: no change).
    """

    name: str
    default: float | int | bool | str
    help: str
    choices: tuple[str, ...] = ()
    minimum: float | None = None
    maximum: float | None = None
    open_min: bool = False
    allow_inf: bool = False

    def check(self, value: object) -> float | int | bool | str:
        """``value`` converted to the parameter's type and checked.

        Raises:
            ConfigError: wrong type or out of range, saying what is allowed.
        """
        kind = type(self.default)
        if kind is bool:
            if not isinstance(value, bool):
                raise ConfigError(f"parameter {self.name} must be true or false, got {value!r}")
            return value
        if kind is str:
            if not isinstance(value, str) or (self.choices and value not in self.choices):
                raise ConfigError(
                    f"parameter {self.name} must be one of {', '.join(self.choices)}, got {value!r}"
                )
            return value
        # numbers.Real: NumPy scalars too (a sweep over np.linspace), as the seed accepts them.
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ConfigError(f"parameter {self.name} must be a number ({self.help}), got {value!r}")
        if math.isnan(value):
            raise ConfigError(f"parameter {self.name} must be a number, got NaN")
        if math.isinf(value) and not self.allow_inf:
            raise ConfigError(f"parameter {self.name} must be finite ({self.help}), got {value!r}")
        if kind is int:
            if not float(value).is_integer():
                raise ConfigError(f"parameter {self.name} must be a whole number, got {value!r}")
            number: float | int = int(value) if isinstance(value, numbers.Integral) else int(float(value))
        else:
            number = float(value)
        low, high = self.minimum, self.maximum
        too_low = low is not None and (number <= low if self.open_min else number < low)
        too_high = high is not None and number > high
        if too_low or too_high:
            lo = "" if low is None else f"{'>' if self.open_min else '>='} {low:g}"
            hi = "" if high is None else f"<= {high:g}"
            want = " and ".join(p for p in (lo, hi) if p)
            raise ConfigError(f"parameter {self.name} must be {want} ({self.help}), got {value!r}")
        return number


def _p(name: str, default: float | int | bool | str, help_: str, **kw: Any) -> tuple[str, Parameter]:
    return name, Parameter(name, default, help_, **kw)


PARAMETERS: Final[dict[str, Parameter]] = dict(
    [
        _p("duration_s", 120.0, "length of the run, s", minimum=0.0, open_min=True),
        _p("closed_loop", False, "track the pipe with the criterion and the PD law"),
        # sonar
        _p("ping_rate_hz", 20.0, "pings per second", minimum=0.0, open_min=True),
        _p(
            "half_angle_deg",
            20.0,
            "half-width of the scanned sector, degrees",
            minimum=0.0,
            maximum=80.0,
            open_min=True,
        ),
        _p("step_deg", 1.0, "head step between pings, degrees", minimum=0.0, maximum=20.0, open_min=True),
        _p("beam_width_deg", 1.4, "beam width (-3 dB), degrees", minimum=0.0, maximum=20.0),
        _p("n_rays", 5, "rays integrated across the beam width", minimum=1, maximum=64),
        _p(
            "max_range_m",
            7.0,
            "range the samples cover (n_samples range steps from 0), m",
            minimum=0.0,
            open_min=True,
        ),
        _p("n_samples", 500, "samples per ping", minimum=8, maximum=100_000),
        _p("skew_deg", 0.0, "scan plane rotation about the vertical, degrees", minimum=-45.0, maximum=45.0),
        _p("roll_deg", 0.0, "roll offset of the head, degrees (+ starboard)", minimum=-45.0, maximum=45.0),
        _p("speckle_looks", 4.0, "gamma speckle shape (larger: smoother)", minimum=0.0, open_min=True),
        _p("noise_level", 2.0, "additive Rayleigh noise scale, intensity units", minimum=0.0),
        _p(
            "speed_of_sound_mps",
            1500.0,
            "speed of sound, m/s (stored in the log; a ping waits for its echo from max_range_m)",
            minimum=1300.0,
            maximum=1700.0,
        ),
        # vehicle
        _p("altitude_m", 2.0, "sonar height above the seabed, m", minimum=0.0, open_min=True),
        _p("surge_mps", 0.15, "forward speed, m/s", minimum=0.0, open_min=True),
        _p("initial_offset_m", 0.0, "start offset of the pipe to starboard of the vehicle, m"),
        _p("initial_heading_deg", 0.0, "start heading relative to the pipe, degrees (+ starboard)"),
        _p("sway_amplitude_m", 0.0, "open loop: lateral oscillation amplitude, m", minimum=0.0),
        _p("sway_period_s", 80.0, "open loop: lateral oscillation period, s", minimum=0.0, open_min=True),
        _p("altitude_amplitude_m", 0.0, "altitude oscillation amplitude, m", minimum=0.0),
        _p("altitude_period_s", 150.0, "altitude oscillation period, s", minimum=0.0, open_min=True),
        # control
        _p("kp", 0.64, "proportional gain of the PD law, 1/m per nat"),
        _p("kd", 4.0, "derivative gain of the PD law, 1/m per nat"),
        _p(
            "eps_scale",
            0.2,
            "eps is multiplied by this before the PD law (the paper's gains assume a flatter eps)",
            minimum=0.0,
            open_min=True,
        ),
        _p(
            "controller_sign",
            1,
            "+1: the paper's controller; -1: inverted (must fail)",
            minimum=-1,
            maximum=1,
        ),
        _p("control_rate_hz", 10.0, "yaw-rate loop rate, Hz", minimum=0.0, open_min=True),
        _p("thruster_tau_s", 0.2, "thruster time constant, s", minimum=0.0),
        _p("yaw_rate_gain", 1.0, "yaw-rate loop proportional gain", minimum=0.0),
        _p("max_yaw_rate_dps", 10.0, "yaw-rate saturation, degrees/s", minimum=0.0, open_min=True),
        _p("n_symbols", 8, "closed loop: symbols L of the bottom model", minimum=2, maximum=256),
        _p(
            "fit_duration_s",
            120.0,
            "closed loop: length of the bottom-only pass fitting p1, s",
            minimum=0.0,
            open_min=True,
        ),
        # pipe
        _p("pipe_path", "straight", "pipe axis path", choices=PATHS),
        _p("pipe_diameter_m", 0.2, "pipe diameter, m", minimum=0.0, open_min=True),
        _p("burial", 0.0, "fraction of the pipe diameter below the seabed", minimum=0.0, maximum=0.95),
        _p(
            "pipe_length_m",
            0.0,
            "pipe length from its start 5 m behind the vehicle, m (0: long enough for the run)",
            minimum=0.0,
        ),
        _p("turn_at_m", 15.0, "right-angle: x of the turn, m"),
        _p("turn_radius_m", 5.0, "right-angle: radius of the turn's arc (0: sharp corner), m", minimum=0.0),
        _p("turn_direction", 1, "right-angle: +1 turn to starboard, -1 to port", minimum=-1, maximum=1),
        _p("curve_amplitude_m", 1.0, "s-curve amplitude, m", minimum=0.0),
        _p(
            "curve_wavelength_m",
            30.0,
            "s-curve wavelength, m (the path has a vertex every 0.1 m)",
            minimum=1.0,
        ),
        _p("pipe_reflectivity", 190.0, "pipe echo amplitude, intensity units", minimum=0.0),
        _p("pipe_rise_m", 0.006, "pipe echo leading edge, m", minimum=0.0, open_min=True),
        _p("pipe_decay_m", 0.015, "pipe echo trailing decay length, m", minimum=0.0, open_min=True),
        # seabed
        _p("slope_deg", 0.0, "seabed slope, degrees", minimum=0.0, maximum=30.0),
        _p("slope_azimuth_deg", 90.0, "direction the seabed rises towards, degrees from north"),
        _p("seabed_reflectivity", 90.0, "seabed echo amplitude, intensity units", minimum=0.0),
        _p("seabed_rise_m", 0.03, "seabed echo leading edge, m", minimum=0.0, open_min=True),
        _p("seabed_decay_m", 0.15, "seabed echo trailing decay length, m", minimum=0.0, open_min=True),
        _p("seabed_roughness", 0.35, "seabed texture: std of the log amplitude", minimum=0.0),
        _p(
            "change_start_m",
            math.inf,
            "distance along the pipe where the seabed change begins, m (inf: no change)",
            allow_inf=True,
        ),
        _p(
            "change_side",
            "right",
            "side of the pipe (looking along it) of the seabed change",
            choices=("left", "right"),
        ),
        _p("change_reflectivity", 130.0, "changed seabed echo amplitude, intensity units", minimum=0.0),
        _p("change_decay_m", 0.10, "changed seabed decay length, m", minimum=0.0, open_min=True),
        _p("change_roughness", 0.5, "changed seabed texture: std of the log amplitude", minimum=0.0),
    ]
)
"""Every simulation parameter, with its base default (scenarios override some)."""


@dataclass(frozen=True, slots=True)
class Scenario:
    """A named set of parameter defaults.

    Attributes:
        name: The scenario's name.
        description: One line, with the paper's figures it reproduces.
        defaults: Parameters that differ from the base defaults of :data:`PARAMETERS`.
    """

    name: str
    description: str
    defaults: Mapping[str, float | int | bool | str] = field(default_factory=dict)

    def parameters(self) -> dict[str, float | int | bool | str]:
        """Every parameter with this scenario's default."""
        return {k: self.defaults.get(k, p.default) for k, p in PARAMETERS.items()}


SEA_TRIAL_LOOKS: Final = 1.0
"""Speckle of the sea-trial-like passes: one look, the fully developed (Rayleigh) speckle of a real
sonar. The closed-loop scenarios keep the milder default of :data:`PARAMETERS`."""

SCENARIOS: Final[dict[str, Scenario]] = {
    s.name: s
    for s in (
        Scenario(
            "straight",
            "closed-loop tracking of a straight pipe from a lateral offset (Figs. 10-11)",
            {"closed_loop": True, "duration_s": 180.0, "half_angle_deg": 10.0, "initial_offset_m": 0.3},
        ),
        Scenario(
            "right-angle",
            "closed-loop tracking of a pipe with a 90 degree turn (Figs. 12-13)",
            {
                "closed_loop": True,
                "duration_s": 240.0,
                "half_angle_deg": 10.0,
                "pipe_path": "right-angle",
                "initial_offset_m": 0.2,
            },
        ),
        Scenario(
            "seafloor-change",
            "closed-loop tracking with the seabed changing on one side of the pipe (Figs. 14-15)",
            {
                "closed_loop": True,
                "duration_s": 240.0,
                "half_angle_deg": 10.0,
                "initial_offset_m": 0.2,
                "change_start_m": 12.5,
            },
        ),
        Scenario(
            "survey",
            "a manually driven pass along a pipe, partly buried, with lateral and altitude "
            "oscillations and fully developed speckle, as in a sea trial (no control)",
            {
                "duration_s": 300.0,
                "speckle_looks": SEA_TRIAL_LOOKS,
                "burial": 0.3,
                "sway_amplitude_m": 0.6,
                "sway_period_s": 80.0,
                "altitude_amplitude_m": 0.4,
                "altitude_period_s": 150.0,
            },
        ),
        Scenario(
            "bottom-only",
            "seabed without a pipe, for fitting the bottom distribution p1 (speckle as in survey)",
            {"pipe_path": "none", "duration_s": 120.0, "speckle_looks": SEA_TRIAL_LOOKS},
        ),
    )
}
"""The named scenarios."""


def parse_params(scenario: str, items: Mapping[str, str]) -> dict[str, float | int | bool | str]:
    """Convert ``key=value`` text (the CLI's ``--set``) to typed parameters.

    Args:
        scenario: The scenario (for its defaults' types).
        items: Keys and their values as text (``true``/``false`` for flags, ``inf`` allowed).

    Raises:
        ConfigError: an unknown scenario or key, or a value that is not of the key's type.
    """
    _scenario(scenario)
    out: dict[str, float | int | bool | str] = {}
    for key, text in items.items():
        param = _param(key)
        kind = type(param.default)
        value: float | int | bool | str
        if kind is bool:
            low = text.strip().lower()
            if low not in ("true", "false", "1", "0", "yes", "no"):
                raise ConfigError(
                    f"--set {key}={text}: not true or false", hint=f"write --set {key}=true or {key}=false"
                )
            value = low in ("true", "1", "yes")
        elif kind is str:
            value = text.strip()
        else:
            try:
                value = int(text) if kind is int else float(text)
            except ValueError:
                what = "a whole number" if kind is int else "a number"
                raise ConfigError(
                    f"--set {key}={text}: not {what} ({param.help})",
                    hint=f"write it like --set {key}={param.default}",
                ) from None
        out[key] = value
    return out


def _scenario(name: str) -> Scenario:
    if name not in SCENARIOS:
        raise ConfigError(f"unknown scenario {name!r}", hint=f"choose one of {', '.join(SCENARIOS)}")
    return SCENARIOS[name]


def _param(key: str) -> Parameter:
    if key not in PARAMETERS:
        raise ConfigError(
            f"unknown simulation parameter {key!r}", hint=f"valid parameters are {', '.join(PARAMETERS)}"
        )
    return PARAMETERS[key]


@dataclass(frozen=True, slots=True, eq=False)
class SimRun:
    """A simulated run.

    Attributes:
        scenario: The scenario's name.
        seed: The seed.
        params: Every parameter used (the scenario's defaults with the overrides).
        pings: All pings: raw angle in rad with the identity mounting (``angle_rad`` equals it),
            ``range_start_m`` 0, ``range_step_m = max_range_m / n_samples``, integer intensities
            0..255.
        track: One row per ping: ``t_ns``, ``x_m``, ``y_m`` (north, east), ``yaw_rad``,
            ``yaw_rate_rps``, ``altitude_m``, ``e_traj_m`` (signed horizontal distance from the
            vehicle to the pipe axis, positive when the vehicle is to the right of the pipe looking
            along it; its absolute value is the paper's eq. 7; NaN without a pipe), and in closed
            loop ``kappa_ref`` (the curvature reference in force, 1/m).
        truth: One row per scan, exactly the scans :func:`sonarlab.assemble_scans` finds:
            ``scan_index``, ``t_start_ns``, ``t_end_ns``, ``lateral_offset_m`` (horizontal distance
            along the scan line from the vehicle's nadir to the pipe axis at the scan's middle
            ping, + starboard; NaN when the scan line crosses no pipe), ``pipe_angle_rad`` (head
            angle of the pipe's centre in the scan plane, sonar-axis convention, + starboard; NaN
            when no pipe is in view), ``side`` (``right``/``left``, ``center`` within half a head
            step of the axis, None when no pipe is in view), ``pipe_visible``.
        pipe_xy: float64[n, 2] pipe axis polyline (m); empty for no pipe.
        results: Closed loop: eps per scan as computed on line, the columns of
            :func:`sonarlab.replay.replay`; None in open loop.
        model: The bottom model used in closed loop (fitted on a bottom-only pass), else None.
    """

    scenario: str
    seed: int
    params: dict[str, float | int | bool | str]
    pings: PingBatch
    track: pd.DataFrame
    truth: pd.DataFrame
    pipe_xy: FloatArray
    results: pd.DataFrame | None = None
    model: BottomModel | None = None

    @property
    def final_error_m(self) -> float:
        """``|e_traj_m|`` at the last ping, m (NaN without a pipe, or past either end of it)."""
        if not len(self.track):
            return math.nan
        return abs(float(self.track["e_traj_m"].iloc[-1]))

    def metadata(self) -> dict[str, str]:
        """Provenance written with the log."""
        return {
            "generator": "sonarlab.sim",
            "scenario": self.scenario,
            "seed": str(self.seed),
            "params": json.dumps(_json_safe(self.params), sort_keys=True),
        }

    def extra(self) -> dict[str, list[tuple[int, dict[str, Any]]]]:
        """The truth, the track and the pipe's axis as extra JSON streams.

        ``/sonarlab/truth`` (per scan), ``/sonarlab/track`` (per ping) and, when there is a pipe,
        ``/sonarlab/pipe`` (one record holding the polyline).
        """
        truth = self.truth
        if self.results is not None:
            truth = truth.assign(eps=self.results["eps"].to_numpy())
        truth_records = [(int(row["t_start_ns"]), _json_safe(row)) for row in truth.to_dict(orient="records")]
        track_records = [(int(row["t_ns"]), _json_safe(row)) for row in self.track.to_dict(orient="records")]
        out = {TRUTH_TOPIC: truth_records, TRACK_TOPIC: track_records}
        if len(self.pipe_xy):
            xy = np.asarray(self.pipe_xy, np.float64)
            first = int(self.pings.t_ns[0]) if len(self.pings) else EPOCH_NS
            out[PIPE_TOPIC] = [(first, {"x_m": xy[:, 0].tolist(), "y_m": xy[:, 1].tolist()})]
        return out

    def write(self, path: str | Path, format: WriteFormat | None = None) -> int:  # noqa: A002
        """Write the pings with the truth, track and pipe streams (:meth:`extra`), in any writer format.

        Args:
            path: Output file (a folder for a ROS2 bag); the suffix chooses the format.
            format: ``csv``, ``parquet``, ``mcap``, ``rosbag1`` or ``rosbag2`` to override it.

        Returns:
            The number of pings written. Read back with :func:`sonarlab.open_log` (every format
            but Parquet, a table for pandas/pyarrow that no reader opens), the truth with
            ``sonarlab.io.read_extra(path, "/sonarlab/truth")`` (all formats). MCAP and bags
            store ``speed_of_sound_mps``.

        Raises:
            ConfigError: the suffix names no format.
        """
        from sonarlab.io.writers import write_pings  # noqa: PLC0415

        return write_pings(
            path,
            [self.pings],
            format=format,
            max_samples=self.pings.max_samples,
            time_source="synthesized",
            speed_of_sound=float(self.params.get("speed_of_sound_mps", 1500.0)),
            metadata=self.metadata(),
            extra=self.extra(),
        )


def _json_safe(record: Mapping[Any, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in record.items():
        v = value.item() if hasattr(value, "item") else value
        if isinstance(v, float) and not math.isfinite(v):
            v = None
        out[str(key)] = v
    return out


# -- building the world -----------------------------------------------------------------------


def _scene(p: Mapping[str, Any]) -> Scene:
    path: PathName = p["pipe_path"]
    xy = pipe_path(
        path,
        length_m=p["pipe_length_m"],
        turn_at_m=p["turn_at_m"],
        turn_direction=p["turn_direction"],  # +1 or -1: simulate() refuses 0
        turn_radius_m=p["turn_radius_m"],
        curve_amplitude_m=p["curve_amplitude_m"],
        curve_wavelength_m=p["curve_wavelength_m"],
        start_x_m=PIPE_START_X_M,
    )
    grad = math.tan(math.radians(p["slope_deg"]))
    az = math.radians(p["slope_azimuth_deg"])
    seabed = Material(
        p["seabed_reflectivity"], p["seabed_rise_m"], p["seabed_decay_m"], p["seabed_roughness"], 1.0
    )
    change = None
    if math.isfinite(p["change_start_m"]):
        change = Material(
            p["change_reflectivity"], p["seabed_rise_m"], p["change_decay_m"], p["change_roughness"], 1.0
        )
    return Scene(
        pipe_xy=xy,
        pipe_diameter_m=p["pipe_diameter_m"],
        burial=p["burial"],
        slope_gx=grad * math.cos(az),
        slope_gy=grad * math.sin(az),
        pipe=Material(p["pipe_reflectivity"], p["pipe_rise_m"], p["pipe_decay_m"], 0.1, 2.0),
        seabed=seabed,
        change=change,
        change_side=p["change_side"],
        change_start_m=p["change_start_m"],
    )


PIPE_START_X_M: Final = -5.0
"""x (m) of the pipe's first vertex: 5 m behind the vehicle's start at x = 0."""


def _pipe_length(p: Mapping[str, Any]) -> float:
    """``pipe_length_m``, or for 0 a pipe reaching past where the vehicle can go in the run.

    The vehicle travels ``surge_mps * duration_s`` at most; the pipe runs on beyond that by the
    sonar's range and 5 m more, so that it is in view to the end (a right-angle path at least
    10 m past its turn).
    """
    length = float(p["pipe_length_m"])
    if length > 0:
        return length
    need = -PIPE_START_X_M + p["surge_mps"] * p["duration_s"] + p["max_range_m"] + 5.0
    if p["pipe_path"] == "right-angle":
        need = max(need + p["turn_radius_m"], p["turn_at_m"] - PIPE_START_X_M + p["turn_radius_m"] + 10.0)
    return float(math.ceil(need))


def _check_setup(p: Mapping[str, Any]) -> None:
    """Reject parameter combinations that give no sensible run, saying which to change.

    Raises:
        ConfigError: the sonar at or below the pipe's top or the seabed, the seabed out of range,
            a right-angle turn off the pipe, or rates the model cannot follow.
    """
    low = p["altitude_m"] - p["altitude_amplitude_m"]
    high = p["altitude_m"] + p["altitude_amplitude_m"]
    has_pipe = p["pipe_path"] != "none"
    top = p["pipe_diameter_m"] * (1.0 - p["burial"]) if has_pipe else 0.0
    if low <= top:
        what = f"the pipe's top ({top:g} m above the seabed)" if has_pipe else "the seabed"
        raise ConfigError(
            f"the sonar comes down to {low:g} m above the seabed (altitude_m - altitude_amplitude_m), "
            f"not above {what}",
            hint="raise altitude_m, or lower altitude_amplitude_m"
            + (" or pipe_diameter_m, or raise burial" if has_pipe else ""),
        )
    if high >= p["max_range_m"]:
        raise ConfigError(
            f"the seabed below the sonar (up to {high:g} m away: altitude_m + altitude_amplitude_m) "
            f"is beyond max_range_m={p['max_range_m']:g}: the pings would hold no echo",
            hint=f"use max_range_m > {high:g}, or a lower altitude_m",
        )
    if p["pipe_path"] == "right-angle":
        end = PIPE_START_X_M + p["pipe_length_m"]
        if not PIPE_START_X_M < p["turn_at_m"] < end:
            raise ConfigError(
                f"turn_at_m={p['turn_at_m']:g} is not on the pipe, which runs north from "
                f"x = {PIPE_START_X_M:g} m to x = {end:g} m before its turn",
                hint=f"use {PIPE_START_X_M:g} < turn_at_m < {end:g}, or a longer pipe_length_m",
            )
    echo_hz = p["speed_of_sound_mps"] / (2.0 * p["max_range_m"])
    if p["ping_rate_hz"] > echo_hz:
        raise ConfigError(
            f"ping_rate_hz={p['ping_rate_hz']:g} is faster than the echoes return: a ping waits "
            f"2 * max_range_m / speed_of_sound_mps = {1e3 / echo_hz:.2f} ms for its last sample",
            hint=f"use ping_rate_hz <= {math.floor(echo_hz * 100) / 100:g} or a shorter max_range_m",
        )
    if p["closed_loop"] and p["control_rate_hz"] > p["ping_rate_hz"]:
        raise ConfigError(
            f"control_rate_hz={p['control_rate_hz']:g} is faster than ping_rate_hz="
            f"{p['ping_rate_hz']:g}: the vehicle is integrated ping by ping, so its yaw-rate loop "
            "can run at most once per ping",
            hint="use control_rate_hz <= ping_rate_hz",
        )


def _sonar(p: Mapping[str, Any]) -> SonarConfig:
    return SonarConfig(
        half_angle_rad=math.radians(p["half_angle_deg"]),
        step_rad=math.radians(p["step_deg"]),
        ping_rate_hz=p["ping_rate_hz"],
        beam_width_rad=math.radians(p["beam_width_deg"]),
        n_rays=p["n_rays"],
        max_range_m=p["max_range_m"],
        n_samples=p["n_samples"],
        skew_rad=math.radians(p["skew_deg"]),
        roll_rad=math.radians(p["roll_deg"]),
        speckle_looks=p["speckle_looks"],
        noise_level=p["noise_level"],
    )


def _vehicle(p: Mapping[str, Any]) -> VehicleConfig:
    return VehicleConfig(
        surge_mps=p["surge_mps"],
        altitude_m=p["altitude_m"],
        control_rate_hz=p["control_rate_hz"],
        thruster_tau_s=p["thruster_tau_s"],
        yaw_rate_gain=p["yaw_rate_gain"],
        max_yaw_rate_rps=math.radians(p["max_yaw_rate_dps"]),
    )


def _altitude(p: Mapping[str, Any], t_s: FloatArray) -> FloatArray:
    amp = p["altitude_amplitude_m"]
    alt = p["altitude_m"] + amp * np.sin(2.0 * math.pi * t_s / p["altitude_period_s"])
    return np.asarray(np.maximum(alt, 0.1), dtype=np.float64)


def _batch(sonar: SonarConfig, first: int, angle: FloatArray, inten: npt.NDArray[np.float32]) -> PingBatch:
    n = angle.shape[0]
    return PingBatch(
        t_ns=EPOCH_NS + (first + np.arange(n, dtype=np.int64)) * sonar.ping_interval_ns,
        raw_angle=angle,
        angle_rad=angle.copy(),
        range_start_m=np.zeros(n, np.float32),
        range_step_m=np.full(n, sonar.range_step_m, np.float32),
        n_samples=np.full(n, sonar.n_samples, np.int32),
        intensities=inten,
        raw_angle_unit="rad",
    )


# -- running ----------------------------------------------------------------------------------


def simulate(scenario: str, seed: int = 0, *, progress: bool = False, **params: Any) -> SimRun:
    """Simulate a named scenario.

    Args:
        scenario: One of :data:`SCENARIOS`: ``straight``, ``right-angle``, ``seafloor-change``,
            ``survey``, ``bottom-only``.
        seed: Seed of every random draw; the same seed and parameters give the same run.
        progress: Show a progress bar (scans) on stderr in closed loop.
        **params: Overrides of the scenario's defaults, by the keys of :data:`PARAMETERS`
            (``duration_s=60``, ``n_samples=1000``, ...).

    Returns:
        The :class:`SimRun`.

    Raises:
        ConfigError: an unknown scenario or parameter (the message lists the valid ones), or a
            value of the wrong type or out of range.
    """
    chosen = _scenario(scenario)
    given: object = seed  # callers outside mypy pass anything
    if isinstance(given, bool) or not isinstance(given, numbers.Integral) or int(given) < 0:
        raise ConfigError(f"the seed must be a whole number >= 0, got {seed!r}")
    merged = chosen.parameters()
    for key, value in params.items():
        merged[key] = _param(key).check(value)
    p: dict[str, Any] = merged
    for key in ("turn_direction", "controller_sign"):
        if p[key] == 0:
            raise ConfigError(f"parameter {key} must be +1 or -1, got 0")
    if p["closed_loop"] and p["pipe_path"] == "none":
        raise ConfigError("a closed-loop run needs a pipe", hint="set pipe_path or closed_loop=false")
    p["pipe_length_m"] = _pipe_length(p)
    _check_setup(p)
    scene = _scene(p)
    sonar = _sonar(p)
    if sonar.steps_per_sweep < 4:
        raise ConfigError(
            f"the sector holds only {sonar.steps_per_sweep} head steps",
            hint="widen half_angle_deg or shorten step_deg (at least 4 steps per sweep)",
        )
    n_pings = _n_pings(p, "duration_s", sonar)
    seq = np.random.SeedSequence(seed)
    run_seq, fit_seq = seq.spawn(2)
    rng = np.random.default_rng(run_seq)
    if p["closed_loop"]:
        return _closed_loop(chosen.name, seed, p, scene, sonar, n_pings, rng, fit_seq, progress)
    return _open_loop(chosen.name, seed, p, scene, sonar, n_pings, rng)


MAX_SAMPLES: Final = 60_000_000
"""The most samples (pings x n_samples) one simulated run holds: about 1.2 GB at the 20 bytes a
sample the simulator needs (``duration_s=1e9`` asked for 149 GiB)."""


def _n_pings(p: Mapping[str, Any], key: str, sonar: SonarConfig, what: str = "") -> int:
    """The pings in ``p[key]`` seconds, at least two sweeps' worth.

    Raises:
        ConfigError: fewer than two sweeps, saying the shortest duration that will do.
    """
    n = round(p[key] * sonar.ping_rate_hz)
    if n * sonar.n_samples > MAX_SAMPLES:  # a run is held in memory, about 20 bytes a sample
        longest = MAX_SAMPLES / (sonar.n_samples * sonar.ping_rate_hz)
        raise ConfigError(
            f"{key}={p[key]:g} gives {n} pings{what} of {sonar.n_samples} samples, more than the "
            f"{MAX_SAMPLES:.0e} samples (about 1.2 GB) a simulated run may hold",
            hint=f"use {key} <= {math.floor(longest):d}, or fewer n_samples or a lower ping_rate_hz",
        )
    least = 2 * sonar.steps_per_sweep + 1
    if n < least:
        raise ConfigError(
            f"{key}={p[key]:g} gives {n} pings{what}, fewer than two sweeps",
            hint=f"use {key} >= {least / sonar.ping_rate_hz:g}",
        )
    return int(n)


def _open_loop(
    name: str,
    seed: int,
    p: dict[str, Any],
    scene: Scene,
    sonar: SonarConfig,
    n_pings: int,
    rng: np.random.Generator,
) -> SimRun:
    t_s = np.arange(n_pings) / sonar.ping_rate_hz
    pings, (x, y, z, yaw, alt) = _open_loop_pings(p, scene, sonar, t_s, rng)
    rate = np.gradient(yaw, t_s)  # n_pings >= 2 sweeps: simulate() checks it
    track = _track(scene, pings.t_ns, x, y, yaw, rate, alt, None)
    truth = _truth(scene, sonar, x, y, z, yaw, pings.t_ns)
    return SimRun(name, seed, p, pings, track, truth, scene.pipe_xy)


def _open_loop_pings(
    p: Mapping[str, Any], scene: Scene, sonar: SonarConfig, t_s: FloatArray, rng: np.random.Generator
) -> tuple[PingBatch, tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]]:
    """The pings of an open-loop pass at times ``t_s`` (s), and the sonar's ``x, y, z, yaw, altitude``."""
    x, y, yaw = open_loop_path(
        t_s,
        surge_mps=p["surge_mps"],
        start_xy=(0.0, -p["initial_offset_m"]),
        heading_rad=math.radians(p["initial_heading_deg"]),
        sway_amplitude_m=p["sway_amplitude_m"],
        sway_period_s=p["sway_period_s"],
    )
    alt = _altitude(p, t_s)
    z = scene.seabed_z(x, y) + alt
    angle = sweep_angles(len(t_s), sonar)
    pings = _batch(sonar, 0, angle, synthesize(scene, sonar, x, y, z, yaw, angle, rng))
    return pings, (x, y, z, yaw, alt)


def _closed_loop(
    name: str,
    seed: int,
    p: dict[str, Any],
    scene: Scene,
    sonar: SonarConfig,
    n_pings: int,
    rng: np.random.Generator,
    fit_seq: np.random.SeedSequence,
    progress: bool,
) -> SimRun:
    from tqdm import tqdm  # noqa: PLC0415

    model = _fit_model(p, fit_seq)
    veh_cfg = _vehicle(p)
    vehicle = YawRateVehicle(
        veh_cfg, x=0.0, y=-float(p["initial_offset_m"]), yaw=math.radians(p["initial_heading_deg"])
    )
    ctrl = PDController(p["kp"] * p["eps_scale"], p["kd"] * p["eps_scale"], float(p["controller_sign"]))
    dt = 1.0 / sonar.ping_rate_hz
    starts, stops = scan_bounds(n_pings, sonar)
    cols = np.empty((6, n_pings))  # x, y, yaw, rate, altitude, kappa
    batches: list[PingBatch] = []
    results: list[ScanResult] = []
    n_scans = len(starts)
    for k in tqdm(range(n_scans), unit=" scans", desc="simulate", disable=not progress, leave=False):
        lo, hi = int(starts[k]), int(stops[k])
        kappa = ctrl.kappa
        x, y, yaw, rate = vehicle.advance(hi - lo, dt, kappa)
        t_s = np.arange(lo, hi, dtype=np.float64) * dt
        alt = _altitude(p, t_s)
        z = scene.seabed_z(x, y) + alt
        angle = sweep_angles(hi - lo, sonar, first=lo)
        batch = _batch(sonar, lo, angle, synthesize(scene, sonar, x, y, z, yaw, angle, rng))
        scan = Scan(
            index=k,
            t_start_ns=int(batch.t_ns[0]),
            t_end_ns=int(batch.t_ns[-1]),
            pings=batch,
            direction=1 if k % 2 == 0 else -1,
            complete=0 < k < n_scans - 1,
        )
        result = model.evaluate_scan(scan)
        results.append(result)
        ctrl.update(result.eps)
        cols[:, lo:hi] = (x, y, yaw, rate, alt, np.full(hi - lo, kappa))
        batches.append(batch)
    pings = PingBatch.concat(batches)
    x, y, yaw, rate, alt, kappa_col = cols
    z = scene.seabed_z(x, y) + alt
    track = _track(scene, pings.t_ns, x, y, yaw, rate, alt, kappa_col)
    truth = _truth(scene, sonar, x, y, z, yaw, pings.t_ns)
    return SimRun(name, seed, p, pings, track, truth, scene.pipe_xy, _results_frame(results), model)


def _fit_model(p: Mapping[str, Any], fit_seq: np.random.SeedSequence) -> BottomModel:
    """The bottom model of a closed-loop run: fitted on a bottom-only pass, same sonar and seabed."""
    from sonarlab.criterion import BottomModel  # noqa: PLC0415
    from sonarlab.scans import assemble_scans  # noqa: PLC0415

    q = dict(p)
    q.update(
        pipe_path="none",
        closed_loop=False,
        duration_s=p["fit_duration_s"],
        change_start_m=math.inf,
        sway_amplitude_m=0.0,
        initial_offset_m=0.0,
        initial_heading_deg=0.0,
    )
    scene = _scene(q)
    sonar = _sonar(q)
    n = _n_pings(p, "fit_duration_s", sonar, " for the bottom-only pass")
    t_s = np.arange(n) / sonar.ping_rate_hz
    pings, _ = _open_loop_pings(q, scene, sonar, t_s, np.random.default_rng(fit_seq))
    return BottomModel.fit(assemble_scans(iter([pings])), n_symbols=q["n_symbols"])


def _results_frame(results: list[ScanResult]) -> pd.DataFrame:
    from dataclasses import asdict  # noqa: PLC0415

    import pandas as pd  # noqa: PLC0415

    from sonarlab.replay import RESULT_COLUMNS  # noqa: PLC0415

    frame = pd.DataFrame([asdict(r) for r in results], columns=list(RESULT_COLUMNS))
    return frame.astype(
        {
            "scan_index": "int64",
            "t_start_ns": "int64",
            "t_end_ns": "int64",
            "n_pings": "int64",
            "n_pos": "int64",
            "n_neg": "int64",
            "complete": "bool",
        }
    )


def _track(
    scene: Scene,
    t_ns: npt.NDArray[np.int64],
    x: FloatArray,
    y: FloatArray,
    yaw: FloatArray,
    rate: FloatArray,
    alt: FloatArray,
    kappa: FloatArray | None,
) -> pd.DataFrame:
    import pandas as pd  # noqa: PLC0415

    if scene.has_pipe:
        s, lateral = project_on_polyline(scene.pipe_xy, x, y)
        lateral = np.where(_past_the_ends(scene.pipe_xy, x, y, s), np.nan, lateral)
    else:
        lateral = np.full(x.shape, np.nan)
    data: dict[str, Any] = {
        "t_ns": t_ns,
        "x_m": x,
        "y_m": y,
        "yaw_rad": yaw,
        "yaw_rate_rps": rate,
        "altitude_m": alt,
        "e_traj_m": lateral,
    }
    if kappa is not None:
        data["kappa_ref"] = kappa
    return pd.DataFrame(data)


def _past_the_ends(xy: FloatArray, x: FloatArray, y: FloatArray, s: FloatArray) -> npt.NDArray[np.bool_]:
    """Points whose nearest pipe point is an end of the pipe and which lie beyond it.

    There the vehicle has no pipe beside it, and the distance to the end vertex is no
    tracking error (its sign would be arbitrary).
    """
    seg = np.diff(xy, axis=0)
    total = float(np.linalg.norm(seg, axis=1).sum())
    before = (s <= 0.0) & ((x - xy[0, 0]) * seg[0, 0] + (y - xy[0, 1]) * seg[0, 1] < 0.0)
    after = (s >= total - 1e-9) & ((x - xy[-1, 0]) * seg[-1, 0] + (y - xy[-1, 1]) * seg[-1, 1] > 0.0)
    return np.asarray(before | after, dtype=np.bool_)


def _truth(
    scene: Scene,
    sonar: SonarConfig,
    x: FloatArray,
    y: FloatArray,
    z: FloatArray,
    yaw: FloatArray,
    t_ns: npt.NDArray[np.int64],
) -> pd.DataFrame:
    """Per-scan truth at each scan's middle ping, vectorized over scans."""
    import pandas as pd  # noqa: PLC0415

    starts, stops = scan_bounds(len(t_ns), sonar)
    mid = (starts + stops - 1) // 2
    heading = yaw[mid] + sonar.skew_rad
    ux, uy = -np.sin(heading), np.cos(heading)
    s, cx, cy = scene.crossing(x[mid], y[mid], ux, uy)
    axis_z = scene.seabed_z(np.nan_to_num(cx), np.nan_to_num(cy)) + scene.axis_height_m
    depth = z[mid] - axis_z
    angle = np.arctan2(s, depth) - sonar.roll_rad
    slant = np.hypot(s, depth)
    half = 0.5 * sonar.steps_per_sweep * sonar.step_rad
    visible = np.isfinite(s) & (np.abs(angle) <= half) & (slant <= sonar.max_range_m) & (depth > 0)
    angle = np.where(visible, angle, np.nan)
    tol = 0.5 * sonar.step_rad
    side = np.where(angle > tol, "right", np.where(angle < -tol, "left", "center")).astype(object)
    side[~visible] = None
    return pd.DataFrame(
        {
            "scan_index": np.arange(len(starts), dtype=np.int64),
            "t_start_ns": t_ns[starts],
            "t_end_ns": t_ns[stops - 1],
            "lateral_offset_m": s,
            "pipe_angle_rad": angle,
            "side": side,
            "pipe_visible": visible,
        }
    )

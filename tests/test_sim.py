from __future__ import annotations

import math
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import sonarlab as sl
from sonarlab.errors import ConfigError
from sonarlab.features import compute_features
from sonarlab.io import read_extra
from sonarlab.io.writers import write_pings
from sonarlab.replay import RESULT_COLUMNS, replay
from sonarlab.sim import (
    EPOCH_NS,
    PARAMETERS,
    SCENARIOS,
    TRUTH_LABEL_SET,
    TRUTH_TOPIC,
    SimRun,
    parse_params,
    simulate,
    truth_labels,
)
from sonarlab.sim.scene import Material, Scene, pipe_path, project_on_polyline
from sonarlab.sim.sonar import (
    SonarConfig,
    first_hits,
    pings_per_chunk,
    scan_bounds,
    sweep_angles,
    synthesize,
)
from sonarlab.sim.vehicle import PDController, VehicleConfig, YawRateVehicle

H = 2.0
PIPE = Material(190.0, 0.006, 0.015, 0.1, 2.0)
BED = Material(90.0, 0.03, 0.15, 0.35, 1.0)


def scene(
    pipe_y: float | None = 0.0, *, burial: float = 0.0, diameter: float = 0.2, gy: float = 0.0
) -> Scene:
    xy = np.zeros((0, 2)) if pipe_y is None else np.array([[-50.0, pipe_y], [50.0, pipe_y]])
    return Scene(xy, diameter, burial, 0.0, gy, PIPE, BED)


def hits(sc: Scene, angles: np.ndarray, sonar: SonarConfig | None = None) -> tuple[np.ndarray, ...]:
    sonar = sonar or SonarConfig(n_rays=1)
    n = angles.shape[0]
    zeros = np.zeros(n)
    return first_hits(sc, sonar, zeros, zeros, np.full(n, H), zeros, angles)


# -- geometry ---------------------------------------------------------------------------------


def test_flat_seabed_range_is_altitude_over_cos() -> None:
    theta = np.radians(np.array([-60.0, -30.0, -5.0, 0.0, 12.0, 45.0]))
    rng_m, cos_inc, on_pipe, *_ = hits(scene(None), theta)
    np.testing.assert_allclose(rng_m[:, 0], H / np.cos(theta), rtol=1e-12)
    np.testing.assert_allclose(cos_inc[:, 0], np.cos(theta), rtol=1e-12)
    assert not on_pipe.any()


def test_sloped_seabed_range_meets_the_plane() -> None:
    gy = math.tan(math.radians(10.0))  # rising to the east (starboard at yaw 0)
    theta = np.radians(np.array([-20.0, 0.0, 20.0]))
    rng_m, *_ = hits(scene(None, gy=gy), theta)
    # The ray (sin t, -cos t) in (east, up) from (0, H) meets z = gy * y at r = H / (cos t + gy sin t).
    np.testing.assert_allclose(rng_m[:, 0], H / (np.cos(theta) + gy * np.sin(theta)), rtol=1e-12)


@pytest.mark.parametrize("burial", [0.0, 0.25, 0.5, 0.9])
def test_top_of_pipe_below_the_vehicle_is_at_altitude_minus_exposed_height(burial: float) -> None:
    rng_m, _, on_pipe, *_ = hits(scene(0.0, burial=burial), np.zeros(1))
    assert on_pipe[0, 0]
    assert rng_m[0, 0] == pytest.approx(H - 0.2 * (1 - burial), abs=1e-9)


def test_pipe_casts_a_shadow_and_is_missed_beside_it() -> None:
    theta = np.radians(np.linspace(-20, 20, 81))
    _, _, on_pipe, *_ = hits(scene(0.3), theta)
    hit_angles = theta[on_pipe[:, 0]]
    # A proud 0.2 m pipe 0.3 m to starboard spans atan((0.3 -+ 0.1) / ...) of the scan.
    assert hit_angles.min() > math.atan(0.2 / H) - 0.02
    assert hit_angles.max() < math.atan(0.4 / (H - 0.2)) + 0.02
    assert not on_pipe[theta < 0].any()


@pytest.mark.parametrize("skew_deg", [0.0, 30.0, 50.0])
def test_an_oblique_scan_plane_cuts_the_pipe_in_an_ellipse(skew_deg: float) -> None:
    # A vertical plane at angle phi to the pipe's normal plane cuts the cylinder of radius a in an
    # ellipse of horizontal semi-axis A = a / cos(phi); from a height h above the axis the
    # tangent rays are at tan(theta) = A / sqrt(h^2 - a^2), so the beam sees a wider pipe.
    a, phi = 0.1, math.radians(skew_deg)
    theta = np.radians(np.linspace(-10.0, 10.0, 4001))
    sonar = SonarConfig(n_rays=1, skew_rad=phi)
    _, _, on_pipe, *_ = hits(scene(0.0), theta, sonar)
    edge = float(np.abs(theta[on_pipe[:, 0]]).max())
    h = H - a
    assert edge == pytest.approx(math.atan(a / math.cos(phi) / math.sqrt(h * h - a * a)), abs=1e-4)


def test_the_beam_is_wider_than_one_ray() -> None:
    # Pings whose centre misses the pipe by less than half the beam width still get pipe rays.
    theta = np.radians(np.linspace(-10.0, 10.0, 2001))
    one = hits(scene(0.0), theta, SonarConfig(n_rays=1))[2][:, 0]
    wide = hits(scene(0.0), theta, SonarConfig(n_rays=5))[2].any(axis=1)
    extra = np.degrees(np.abs(theta[wide & ~one]))
    assert extra.size > 0 and (wide | ~one).all()
    assert extra.max() == pytest.approx(np.degrees(np.abs(theta[one]).max()) + 0.7, abs=0.02)


def test_the_seabed_change_is_on_one_side_from_a_distance_along_the_pipe() -> None:
    change = Material(130.0, 0.03, 0.10, 0.5, 1.0)
    sc = Scene(np.array([[-5.0, 0.0], [55.0, 0.0]]), 0.2, 0.0, 0.0, 0.0, PIPE, BED, change, "right", 12.5)
    x = np.array([0.0, 0.0, 10.0, 10.0, 30.0, 30.0])  # 5, 15 and 35 m along the pipe
    y = np.array([-1.0, 1.0, -1.0, 1.0, -1.0, 1.0])  # port (west), starboard (east)
    refl, decay, rough = sc.region_params(x, y)
    np.testing.assert_array_equal(refl, [90.0, 90.0, 90.0, 130.0, 90.0, 130.0])
    np.testing.assert_array_equal(decay, [0.15, 0.15, 0.15, 0.10, 0.15, 0.10])
    np.testing.assert_array_equal(rough, [0.35, 0.35, 0.35, 0.5, 0.35, 0.5])
    left = Scene(sc.pipe_xy, 0.2, 0.0, 0.0, 0.0, PIPE, BED, change, "left", 12.5)
    np.testing.assert_array_equal(left.region_params(x, y)[0], [90.0, 90.0, 130.0, 90.0, 130.0, 90.0])
    # The echoes see it (without speckle, noise and texture, the peaks scale as the reflectivity):
    # from 12.5 m along the pipe (x = 7.5 m), starboard only.
    quiet: dict[str, Any] = {
        "speckle_looks": 1e6,
        "noise_level": 0.0,
        "seabed_roughness": 0.0,
        "change_roughness": 0.0,
    }
    run = simulate(
        "survey", 0, duration_s=120.0, n_samples=300, change_start_m=12.5, sway_amplitude_m=0.0, **quiet
    )
    x = run.track["x_m"].to_numpy()
    a = np.abs(run.pings.angle_rad)
    peak = run.pings.intensities.max(axis=1)
    side = np.sign(run.pings.angle_rad)
    for after, ratio in ((x < 7.0, 1.0), (x > 8.0, 130.0 / 90.0)):
        sel = after & (a > 0.15)
        starboard, port = (float(np.median(peak[sel & (side == sgn)])) for sgn in (1.0, -1.0))
        assert starboard / port == pytest.approx(ratio, rel=0.05)


def test_the_seabed_behind_the_pipe_is_in_its_shadow() -> None:
    clean = SonarConfig(n_rays=5, noise_level=0.0, speckle_looks=1e6, n_samples=700)
    theta = np.radians(np.array([0.0, 15.0]))  # on the pipe below; beside it
    z = np.zeros(2)
    inten = synthesize(scene(0.0), clean, z, z, np.full(2, H), z, theta, np.random.default_rng(0))
    bed_sample = np.round(H / np.cos(theta) / clean.range_step_m).astype(int)
    assert inten[0, bed_sample[0]] == 0.0  # under the pipe: no seabed echo at the seabed's range
    assert inten[1, bed_sample[1]] > 30.0  # beside it the seabed echoes
    assert int(inten[0].argmax()) == pytest.approx((H - 0.2) / clean.range_step_m, abs=1.5)


def test_the_seabed_echo_weakens_with_incidence() -> None:
    clean = SonarConfig(n_rays=1, noise_level=0.0, speckle_looks=1e6, n_samples=700)
    bed = Scene(np.zeros((0, 2)), 0.2, 0.0, 0.0, 0.0, PIPE, Material(90.0, 0.03, 0.15, 0.0, 1.0))
    theta = np.radians(np.array([0.0, 20.0, 40.0]))
    z = np.zeros(3)
    peak = synthesize(bed, clean, z, z, np.full(3, H), z, theta, np.random.default_rng(0)).max(axis=1)
    assert peak[0] > peak[1] > peak[2] > 0


def test_echo_peak_is_at_the_first_return() -> None:
    sonar = SonarConfig(n_rays=1, noise_level=0.0, speckle_looks=1e6, n_samples=700)
    theta = np.radians(np.array([-30.0, 0.0, 25.0]))
    z = np.zeros(3)
    inten = synthesize(scene(None), sonar, z, z, np.full(3, H), z, theta, np.random.default_rng(0))
    peak_m = inten.argmax(axis=1) * sonar.range_step_m
    np.testing.assert_allclose(peak_m, H / np.cos(theta), atol=1.5 * sonar.range_step_m)
    assert inten.dtype == np.float32
    assert np.array_equal(inten, np.round(inten)) and inten.min() >= 0 and inten.max() <= 255


def test_pipe_echo_is_narrower_than_the_seabed_echo() -> None:
    sonar = SonarConfig()
    n = 400
    z = np.zeros(n)
    rng = np.random.default_rng(1)
    pipe = synthesize(scene(0.0), sonar, z, z, np.full(n, H), z, np.zeros(n), rng)
    bed = synthesize(scene(None), sonar, z, z, np.full(n, H), z, np.zeros(n), rng)
    spec = sl.FeatureSpec(names=("ewidth", "kurtosis"), blanking_m=0.0, blanking_samples=0)
    fp = compute_features(_batch(pipe, sonar), spec)
    fb = compute_features(_batch(bed, sonar), spec)
    assert np.median(fp[:, 0]) < 0.5 * np.median(fb[:, 0])  # equivalent width
    assert np.median(fp[:, 1]) > np.median(fb[:, 1])  # kurtosis: peakier


def _batch(inten: np.ndarray, sonar: SonarConfig) -> sl.PingBatch:
    n = inten.shape[0]
    return sl.PingBatch(
        t_ns=np.arange(n, dtype=np.int64),
        raw_angle=np.zeros(n),
        angle_rad=np.zeros(n),
        range_start_m=np.zeros(n, np.float32),
        range_step_m=np.full(n, sonar.range_step_m, np.float32),
        n_samples=np.full(n, sonar.n_samples, np.int32),
        intensities=inten,
    )


def test_polyline_projection_signs_right_of_the_path() -> None:
    xy = pipe_path("right-angle", length_m=40, turn_at_m=10, turn_radius_m=0)
    s, lateral = project_on_polyline(xy, np.array([0.0, 0.0, 12.0]), np.array([1.0, -1.0, 5.0]))
    # East of the north leg is its right; north of the east leg is its left.
    np.testing.assert_allclose(lateral, [1.0, -1.0, -2.0])
    np.testing.assert_allclose(s[:2], [5.0, 5.0])


def test_sweep_and_scan_bounds() -> None:
    sonar = SonarConfig(half_angle_rad=math.radians(3), step_rad=math.radians(1))
    a = np.degrees(sweep_angles(14, sonar))
    np.testing.assert_allclose(a, [-3, -2, -1, 0, 1, 2, 3, 2, 1, 0, -1, -2, -3, -2], atol=1e-9)
    starts, stops = scan_bounds(14, sonar)
    assert starts.tolist() == [0, 7, 13] and stops.tolist() == [7, 13, 14]


def test_pd_controller_law_and_sign() -> None:
    c = PDController(0.64, 4.0)
    assert c.update(0.5) == pytest.approx(0.32)
    assert c.update(0.25) == pytest.approx(0.64 * 0.25 + 4 * (0.25 - 0.5))
    assert c.update(math.nan) == pytest.approx(0.64 * 0.25 + 4 * (0.25 - 0.5))  # held
    assert PDController(0.64, 4.0, sign=-1).update(0.5) == pytest.approx(-0.32)


def test_positive_curvature_turns_to_starboard_through_first_order_thrusters() -> None:
    # eps > 0 (pipe to starboard) -> kappa > 0 -> yaw rate > 0 -> heading from north towards east.
    cfg = VehicleConfig(yaw_rate_gain=0.0, thruster_tau_s=0.2)
    veh = YawRateVehicle(cfg, x=0.0, y=0.0, yaw=0.0)
    x, y, yaw, rate = veh.advance(40, 0.05, 0.5)
    t = np.arange(40) * 0.05
    np.testing.assert_allclose(rate, 0.15 * 0.5 * (1.0 - np.exp(-t / 0.2)), rtol=1e-12, atol=1e-15)
    assert (np.diff(yaw) > 0).all() and (np.diff(y[1:]) > 0).all() and y[-1] > 0
    np.testing.assert_allclose(np.hypot(np.diff(x), np.diff(y)), 0.15 * 0.05, rtol=1e-12)  # surge
    # Saturation at the maximal yaw rate.
    fast = YawRateVehicle(cfg, x=0.0, y=0.0, yaw=0.0)
    assert fast.advance(200, 0.05, 100.0)[3][-1] == pytest.approx(cfg.max_yaw_rate_rps, rel=1e-6)


def test_the_yaw_rate_loop_runs_at_the_control_rate() -> None:
    # Pings at 20 Hz, control at 10 Hz: the thruster command changes on every other ping only.
    veh = YawRateVehicle(VehicleConfig(control_rate_hz=10.0), x=0.0, y=0.0, yaw=0.0)
    commands = []
    for _ in range(20):
        veh.advance(1, 0.05, 0.4)
        commands.append(veh.command)
    changed = np.flatnonzero(np.diff(commands) != 0) + 1
    assert changed.tolist() == list(range(2, 20, 2))


# -- runs and truth ---------------------------------------------------------------------------


@cache
def survey() -> SimRun:
    return simulate("survey", 3, duration_s=90.0, n_samples=300)


@cache
def bottom() -> SimRun:
    return simulate("bottom-only", 4, duration_s=100.0, n_samples=300)


@cache
def closed(scenario: str, sign: int = 1, **extra: Any) -> SimRun:
    return simulate(scenario, 0, controller_sign=sign, fit_duration_s=80.0, **extra)


def test_pings_follow_the_conventions() -> None:
    run = survey()
    p = run.pings
    assert p.raw_angle_unit == "rad"
    np.testing.assert_array_equal(p.raw_angle, p.angle_rad)
    assert p.t_ns[0] == EPOCH_NS and np.all(np.diff(p.t_ns) == 50_000_000)
    assert np.all(p.range_step_m == np.float32(7.0 / 300)) and np.all(p.n_samples == 300)
    assert np.array_equal(p.intensities, np.round(p.intensities)) and p.intensities.max() <= 255
    assert run.params["sway_amplitude_m"] == SCENARIOS["survey"].defaults["sway_amplitude_m"]
    assert set(run.params) == set(PARAMETERS)
    assert len(run.track) == len(p)


@pytest.mark.parametrize("which", ["survey", "straight"])
def test_truth_scans_are_the_scans_assembly_finds(which: str) -> None:
    run = survey() if which == "survey" else closed("straight", duration_s=40.0)
    scans = list(sl.assemble_scans(iter([run.pings])))
    assert [s.t_start_ns for s in scans] == run.truth["t_start_ns"].tolist()
    assert [s.t_end_ns for s in scans] == run.truth["t_end_ns"].tolist()
    assert run.truth["scan_index"].tolist() == list(range(len(scans)))


def test_truth_angle_agrees_with_the_geometry() -> None:
    run = simulate(
        "survey",
        0,
        duration_s=20.0,
        sway_amplitude_m=0.0,
        altitude_amplitude_m=0.0,
        initial_offset_m=0.3,
        burial=0.0,
    )
    expected = math.atan2(0.3, H - 0.1)  # the proud pipe's centre, 0.1 m above the seabed
    np.testing.assert_allclose(run.truth["pipe_angle_rad"], expected, atol=1e-9)
    np.testing.assert_allclose(run.truth["lateral_offset_m"], 0.3, atol=1e-9)
    assert (run.truth["side"] == "right").all() and run.truth["pipe_visible"].all()
    np.testing.assert_allclose(run.track["e_traj_m"], -0.3, atol=1e-9)  # the vehicle is left of it
    # The echoes agree: the pings that see the pipe (sharp echoes) centre on the truth angle.
    spec = sl.FeatureSpec(names=("ewidth",), blanking_m=0.0, blanking_samples=0)
    sharp = compute_features(run.pings, spec)[:, 0] < 0.06
    assert abs(float(np.median(run.pings.angle_rad[sharp])) - expected) < math.radians(1.5)


@pytest.mark.parametrize(
    "params",
    [{"roll_deg": 4.0}, {"skew_deg": 25.0}, {"slope_deg": 8.0}, {"burial": 0.6, "initial_heading_deg": 5.0}],
)
def test_truth_angle_is_where_the_beam_meets_the_pipe(params: dict[str, Any]) -> None:
    # The truth angle (pipe centre, head convention: after roll, in the skewed plane, over a
    # sloping seabed) lies within the head angles whose beam centre hits the pipe, near their middle.
    base: dict[str, Any] = {
        "duration_s": 30.0,
        "sway_amplitude_m": 0.0,
        "altitude_amplitude_m": 0.0,
        "n_samples": 100,
    }
    run = simulate("survey", 0, initial_offset_m=0.25, **base, **params)
    from sonarlab.sim.scenarios import _scene, _sonar  # the run's own world

    sc, sonar = _scene(run.params), _sonar(run.params)
    tr = run.track
    x, y, yaw = (tr[c].to_numpy() for c in ("x_m", "y_m", "yaw_rad"))
    z = sc.seabed_z(x, y) + tr["altitude_m"].to_numpy()
    fine = SonarConfig(
        half_angle_rad=sonar.half_angle_rad, n_rays=1, skew_rad=sonar.skew_rad, roll_rad=sonar.roll_rad
    )
    starts, stops = scan_bounds(len(tr), sonar)
    for k in range(1, len(starts) - 1):
        mid = (starts[k] + stops[k] - 1) // 2
        theta = np.radians(np.linspace(-20.0, 20.0, 801))
        one = np.ones_like(theta)
        on = first_hits(sc, fine, x[mid] * one, y[mid] * one, z[mid] * one, yaw[mid] * one, theta)[2][:, 0]
        truth = float(run.truth["pipe_angle_rad"].iloc[k])
        assert theta[on].min() < truth < theta[on].max()
        assert truth == pytest.approx(0.5 * (theta[on].min() + theta[on].max()), abs=math.radians(1.0))


def test_side_and_visibility() -> None:
    run = survey()
    truth = run.truth
    vis = truth["pipe_visible"]
    assert vis.any()
    assert truth.loc[~vis, "side"].isna().all() and truth.loc[~vis, "pipe_angle_rad"].isna().all()
    right = truth["side"] == "right"
    assert (truth.loc[right, "pipe_angle_rad"] > 0).all()
    assert (truth.loc[truth["side"] == "left", "pipe_angle_rad"] < 0).all()
    none = simulate("bottom-only", 0, duration_s=10.0, n_samples=100)
    assert not none.truth["pipe_visible"].any() and none.pipe_xy.shape == (0, 2)
    assert none.track["e_traj_m"].isna().all()


@pytest.mark.parametrize(
    "params",
    [
        {"pipe_path": "s-curve", "curve_amplitude_m": 0.3},
        {"pipe_path": "right-angle", "turn_at_m": 2.0, "turn_radius_m": 0.0},
        {"slope_deg": 8.0, "burial": 0.5},
        {"skew_deg": 15.0, "roll_deg": -5.0, "beam_width_deg": 3.0, "n_rays": 9},
    ],
)
def test_scene_and_sonar_variants_run_and_see_the_pipe(params: dict[str, Any]) -> None:
    run = simulate("survey", 1, duration_s=30.0, sway_amplitude_m=0.2, n_samples=150, **params)
    assert run.truth["pipe_visible"].iloc[:5].all()
    assert np.isfinite(run.pings.intensities).all()
    assert len(list(sl.assemble_scans(iter([run.pings])))) == len(run.truth)


def test_runs_are_deterministic_per_seed() -> None:
    a = simulate("survey", 5, duration_s=10.0, n_samples=100)
    b = simulate("survey", 5, duration_s=10.0, n_samples=100)
    c = simulate("survey", 6, duration_s=10.0, n_samples=100)
    np.testing.assert_array_equal(a.pings.intensities, b.pings.intensities)
    assert not np.array_equal(a.pings.intensities, c.pings.intensities)


def test_closed_loop_runs_are_deterministic_per_seed() -> None:
    short: dict[str, Any] = {"duration_s": 20.0, "fit_duration_s": 20.0, "n_samples": 150}
    a, b = simulate("straight", 7, **short), simulate("straight", 7, **short)
    np.testing.assert_array_equal(a.pings.intensities, b.pings.intensities)
    np.testing.assert_array_equal(a.track["y_m"], b.track["y_m"])
    assert a.results is not None and b.results is not None
    np.testing.assert_array_equal(a.results["eps"], b.results["eps"])


def test_survey_sign_agreement_with_a_bottom_only_model() -> None:
    model = sl.BottomModel.fit(sl.assemble_scans(iter([bottom().pings])))
    run = survey()
    res = replay(sl.assemble_scans(iter([run.pings])), model)
    joined = res.merge(run.truth, on="scan_index")
    sided = joined[joined["side"].isin(["left", "right"])]
    want = np.where(sided["side"] == "right", 1.0, -1.0)
    assert len(sided) > 30
    assert float((np.sign(sided["eps"]) == want).mean()) > 0.8


# -- closed loop --------------------------------------------------------------------------------


def test_straight_converges_and_the_inverted_controller_does_not() -> None:
    good = closed("straight", duration_s=120.0)
    e = good.track["e_traj_m"].to_numpy()
    tail = np.abs(e[int(0.8 * len(e)) :])
    assert abs(e[0]) == pytest.approx(0.3)
    assert tail.max() < 0.05
    bad = closed("straight", -1, duration_s=120.0)
    e_bad = bad.track["e_traj_m"].to_numpy()
    assert np.abs(e_bad[int(0.8 * len(e_bad)) :]).min() > 0.3


def test_a_roll_offset_shifts_the_track_and_a_skew_does_not() -> None:
    # Paper Fig. 6: the controller centres the pipe on the (rolled) sonar axis, so the vehicle runs
    # parallel to the pipe at (h - a) tan(roll) to its port; Fig. 5a: a skewed plane still centres.
    rolled = closed("straight", duration_s=120.0, roll_deg=3.0)
    e = rolled.track["e_traj_m"].to_numpy()[-800:]
    assert float(e.mean()) == pytest.approx(-(H - 0.1) * math.tan(math.radians(3.0)), abs=0.02)
    skewed = closed("straight", duration_s=120.0, skew_deg=10.0)
    assert np.abs(skewed.track["e_traj_m"].to_numpy()[-480:]).max() < 0.05


def test_closed_loop_results_match_a_replay_of_the_written_log(tmp_path: Path) -> None:
    run = closed("straight", duration_s=40.0)
    assert run.results is not None and run.model is not None
    assert list(run.results.columns) == list(RESULT_COLUMNS)
    assert (run.track["kappa_ref"].abs() > 0).any()
    out = tmp_path / "run.mcap"
    run.write(out)
    again = replay(sl.open_log(out), run.model)
    np.testing.assert_allclose(again["eps"], run.results["eps"], rtol=1e-12)
    assert again["status"].tolist() == run.results["status"].tolist()


def test_right_angle_reacquires_the_pipe_after_the_turn() -> None:
    run = closed("right-angle", duration_s=200.0)
    tr = run.track
    e = tr["e_traj_m"].to_numpy()
    assert float(tr["x_m"].max()) < 15.0 + 1.0  # it turned with the pipe, not past the corner
    assert math.degrees(float(tr["yaw_rad"].iloc[-1])) == pytest.approx(90.0, abs=15.0)
    assert np.abs(e[int(0.8 * len(e)) :]).max() < 0.1
    assert run.truth["pipe_visible"].iloc[-10:].all()


def test_seafloor_change_keeps_tracking_with_a_bounded_offset() -> None:
    run = closed("seafloor-change", duration_s=200.0)
    e = run.track["e_traj_m"].to_numpy()
    assert np.abs(e[len(e) // 2 :]).max() < 0.2
    assert run.truth["pipe_visible"].iloc[len(run.truth) // 2 :].all()


# -- output -----------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["run.mcap", "run.csv", "run.bag", "run-ros2"])
def test_a_written_run_reads_back_with_its_truth(tmp_path: Path, name: str) -> None:
    run = simulate("survey", 2, duration_s=12.0, n_samples=120)
    out = tmp_path / name
    assert run.write(out) == len(run.pings)
    log = sl.open_log(out)
    back = sl.PingBatch.concat(list(log.pings()))
    np.testing.assert_array_equal(back.t_ns, run.pings.t_ns)
    np.testing.assert_allclose(back.angle_rad, run.pings.angle_rad, atol=1e-6)
    np.testing.assert_array_equal(back.intensities, run.pings.intensities)
    truth = read_extra(out, TRUTH_TOPIC)
    assert [t for t, _ in truth] == run.truth["t_start_ns"].tolist()
    assert [r["side"] for _, r in truth] == run.truth["side"].tolist()
    first = truth[0][1]
    assert first["pipe_angle_rad"] == pytest.approx(run.truth["pipe_angle_rad"].iloc[0])


def test_a_run_written_as_parquet_keeps_its_pings_and_truth(tmp_path: Path) -> None:
    pd = pytest.importorskip("pandas")
    pytest.importorskip("pyarrow")
    run = simulate("survey", 2, duration_s=12.0, n_samples=120)
    out = tmp_path / "run.parquet"
    assert run.write(out) == len(run.pings)
    table = pd.read_parquet(out)
    assert len(table) == len(run.pings)
    truth = read_extra(out, TRUTH_TOPIC)
    assert [r["side"] for _, r in truth] == run.truth["side"].tolist()


def test_truth_labels_are_the_truth_of_each_scan(tmp_path: Path) -> None:
    run = simulate("survey", 2, duration_s=60.0, n_samples=100, pipe_length_m=8.0)
    out = tmp_path / "run.mcap"
    run.write(out)
    labels = truth_labels(out)
    truth = run.truth
    visible = truth["pipe_visible"].to_numpy()
    assert visible.any() and not visible.all()  # the vehicle passes the end of the pipe
    assert labels["scan_index"].tolist() == truth["scan_index"].tolist()
    assert labels["kind"].tolist() == np.where(visible, "pipe_angle", "absent").tolist()
    angle = labels["pipe_angle_rad"].to_numpy(dtype=np.float64)
    np.testing.assert_allclose(angle[visible], truth["pipe_angle_rad"].to_numpy()[visible])
    assert np.isnan(angle[~visible]).all()
    assert (labels["t_start_ns"] == truth["t_start_ns"]).all() and (
        labels["t_end_ns"] == truth["t_end_ns"]
    ).all()
    assert ((labels["t_start_ns"] <= labels["t_ns"]) & (labels["t_ns"] <= labels["t_end_ns"])).all()
    assert set(labels["label_set"]) == {TRUTH_LABEL_SET}
    assert set(labels["source"]) == set(labels["annotator"]) == {"simulator"}


def test_truth_labels_of_a_log_without_truth_say_which_streams_it_has(tmp_path: Path) -> None:
    out = tmp_path / "plain.mcap"
    write_pings(out, [simulate("survey", 0, duration_s=10.0, n_samples=50).pings])
    with pytest.raises(
        ConfigError, match=r"plain\.mcap: no extra stream '/sonarlab/truth' in this log; .* none"
    ):
        truth_labels(out)


# -- parameters -------------------------------------------------------------------------------


def test_unknown_scenario_lists_the_known_ones() -> None:
    with pytest.raises(ConfigError, match=r"unknown scenario 'circle'.*straight, right-angle"):
        simulate("circle")


def test_unknown_parameter_lists_the_valid_keys() -> None:
    with pytest.raises(ConfigError, match=r"unknown simulation parameter 'speed'.*surge_mps"):
        simulate("straight", speed=0.2)


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("duration_s", -1.0, r"duration_s must be > 0"),
        ("n_samples", 2.5, r"n_samples must be a whole number"),
        ("pipe_path", "zigzag", r"pipe_path must be one of straight, right-angle, s-curve, none"),
        ("closed_loop", "yes", r"closed_loop must be true or false"),
        ("kp", "fast", r"kp must be a number"),
        ("controller_sign", 0, r"controller_sign must be \+1 or -1"),
        ("duration_s", 0.5, r"fewer than two sweeps"),
        (
            "duration_s",
            0.5,
            r"duration_s=0\.5 gives 10 pings, fewer than two sweeps; use duration_s >= 4\.05",
        ),
        ("duration_s", math.inf, r"duration_s must be finite \(length of the run, s\), got inf"),
        ("n_samples", math.inf, r"n_samples must be finite"),
        ("slope_azimuth_deg", -math.inf, r"slope_azimuth_deg must be finite"),
        ("kp", math.nan, r"kp must be a number, got NaN"),
        (
            "pipe_diameter_m",
            3.0,
            r"comes down to 1\.6 m above the seabed .* not above the pipe's top \(2\.1 m",
        ),
        ("altitude_amplitude_m", 2.5, r"comes down to -0\.5 m above the seabed"),
        ("max_range_m", 2.0, r"up to 2\.4 m away.* beyond max_range_m=2: the pings would hold no echo"),
        ("ping_rate_hz", 200.0, r"ping_rate_hz=200 is faster than the echoes return.*9\.33 ms"),
        (
            "half_angle_deg",
            1.0,
            r"the sector holds only 2 head steps; widen half_angle_deg or shorten step_deg \(at least 4",
        ),
    ],
)
def test_bad_parameter_values(key: str, value: object, message: str) -> None:
    params: dict[str, Any] = {key: value}
    with pytest.raises(ConfigError, match=message):
        simulate("survey", **params)


def test_infinity_is_allowed_where_it_means_something() -> None:
    run = simulate("survey", 0, duration_s=10.0, n_samples=100, change_start_m=math.inf)
    assert run.params["change_start_m"] == math.inf


@pytest.mark.parametrize("seed", [-1, 1.5, True, "3"])
def test_a_bad_seed_is_a_config_error(seed: Any) -> None:
    with pytest.raises(ConfigError, match=r"the seed must be a whole number >= 0, got"):
        simulate("survey", seed, duration_s=10.0)


def test_simulate_accepts_numpy_integer_seeds() -> None:
    a = simulate("survey", np.int64(3), duration_s=10.0, n_samples=100)  # type: ignore[arg-type]
    b = simulate("survey", 3, duration_s=10.0, n_samples=100)
    np.testing.assert_array_equal(a.pings.intensities, b.pings.intensities)


def test_simulate_accepts_numpy_numbers_as_parameters() -> None:
    a = simulate("survey", 3, duration_s=np.float64(10.0), n_samples=np.int64(100), burial=np.float32(0.25))
    b = simulate("survey", 3, duration_s=10.0, n_samples=100, burial=0.25)
    assert a.params["n_samples"] == 100 and type(a.params["n_samples"]) is int
    assert type(a.params["burial"]) is float
    np.testing.assert_array_equal(a.pings.intensities, b.pings.intensities)
    with pytest.raises(ConfigError, match=r"n_samples must be a whole number, got np\.float64\(2\.5\)"):
        simulate("survey", n_samples=np.float64(2.5))


def test_a_right_angle_turn_must_be_on_the_pipe() -> None:
    with pytest.raises(ConfigError, match=r"turn_at_m=-10 is not on the pipe.* x = -5 m"):
        simulate("survey", pipe_path="right-angle", turn_at_m=-10.0, duration_s=10.0)
    with pytest.raises(ConfigError, match=r"turn_at_m=40 is not on the pipe.* to x = 25 m"):
        simulate("survey", pipe_path="right-angle", turn_at_m=40.0, pipe_length_m=30.0, duration_s=10.0)


def test_a_too_short_bottom_pass_says_how_long_it_must_be() -> None:
    with pytest.raises(ConfigError, match=r"fit_duration_s=1 gives 20 pings .*use fit_duration_s >= 2\.05"):
        simulate("straight", fit_duration_s=1.0, duration_s=10.0)


def test_the_control_loop_cannot_outrun_the_pings() -> None:
    with pytest.raises(ConfigError, match=r"control_rate_hz=40 is faster than ping_rate_hz=20"):
        simulate("straight", control_rate_hz=40.0, duration_s=10.0)


def test_the_default_pipe_outlasts_the_run_and_e_traj_is_nan_past_a_short_pipe() -> None:
    # 420 s at 0.15 m/s is 63 m of travel: the vehicle must still have the pipe below it.
    quiet: dict[str, Any] = {
        "sway_amplitude_m": 0.0,
        "altitude_amplitude_m": 0.0,
        "n_samples": 100,
        "initial_offset_m": 0.2,
    }
    run = simulate("survey", 0, duration_s=420.0, **quiet)
    np.testing.assert_allclose(run.track["e_traj_m"], -0.2, atol=1e-9)
    assert run.final_error_m == pytest.approx(0.2)
    assert run.truth["pipe_visible"].all()
    assert float(run.pipe_xy[-1, 0]) > float(run.track["x_m"].iloc[-1]) + 7.0
    assert run.params["pipe_length_m"] == float(run.pipe_xy[-1, 0]) + 5.0  # the length used
    short = simulate("survey", 0, duration_s=200.0, pipe_length_m=20.0, **quiet)
    x, e = short.track["x_m"].to_numpy(), short.track["e_traj_m"].to_numpy()
    np.testing.assert_allclose(e[x < 15.0], -0.2, atol=1e-9)
    assert np.isnan(e[x > 15.0]).all() and math.isnan(short.final_error_m)


def test_synthesis_chunks_stay_small_for_any_settings() -> None:
    huge = SonarConfig(n_rays=64, n_samples=100_000)
    assert pings_per_chunk(scene(0.0), huge) == 1
    big = SonarConfig(n_rays=32, n_samples=20_000)
    k = pings_per_chunk(scene(0.0), big)
    assert k >= 1 and k * 32 * 20_000 <= 1 << 21
    curve = Scene(pipe_path("s-curve", length_m=600.0), 0.2, 0.0, 0.0, 0.0, PIPE, BED)
    assert pings_per_chunk(curve, SonarConfig()) * 5 * 2 * 6000 <= 1 << 21
    assert pings_per_chunk(scene(0.0), SonarConfig()) == 256  # the default runs are unchanged


def test_the_speed_of_sound_is_stored_in_the_log(tmp_path: Path) -> None:
    run = simulate("survey", 0, duration_s=10.0, n_samples=100, speed_of_sound_mps=1480.0)
    out = tmp_path / "run.mcap"
    run.write(out)
    log = sl.open_log(out)
    assert log.speed_of_sound == pytest.approx(1480.0)
    back = sl.PingBatch.concat(list(log.pings()))
    np.testing.assert_allclose(back.range_step_m, run.pings.range_step_m, rtol=1e-6)


def test_closed_loop_needs_a_pipe() -> None:
    with pytest.raises(ConfigError, match="closed-loop run needs a pipe"):
        simulate("bottom-only", closed_loop=True)


def test_parse_params_types_the_text() -> None:
    got = parse_params("survey", {"duration_s": "30", "n_samples": "200", "closed_loop": "false"})
    assert got == {"duration_s": 30.0, "n_samples": 200, "closed_loop": False}
    with pytest.raises(ConfigError, match=r"--set n_samples=many: not a whole number"):
        parse_params("survey", {"n_samples": "many"})
    with pytest.raises(
        ConfigError, match=r"--set n_samples=2\.5: not a whole number .*; write it like --set n_samples=500$"
    ):
        parse_params("survey", {"n_samples": "2.5"})
    with pytest.raises(ConfigError, match=r"--set kp=fast: not a number .*; write it like --set kp=0\.64$"):
        parse_params("straight", {"kp": "fast"})
    with pytest.raises(
        ConfigError, match=r"--set closed_loop=maybe: not true or false; write --set closed_loop=true or"
    ):
        parse_params("survey", {"closed_loop": "maybe"})

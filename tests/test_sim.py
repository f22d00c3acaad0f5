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
from sonarlab.replay import RESULT_COLUMNS, replay
from sonarlab.sim import EPOCH_NS, PARAMETERS, SCENARIOS, TRUTH_TOPIC, SimRun, parse_params, simulate
from sonarlab.sim.scene import Material, Scene, pipe_path, project_on_polyline
from sonarlab.sim.sonar import SonarConfig, first_hits, scan_bounds, sweep_angles, synthesize
from sonarlab.sim.vehicle import PDController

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


@pytest.mark.parametrize("burial", [0.0, 0.25, 0.5])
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


@pytest.mark.parametrize("name", ["run.mcap", "run.csv", "run.bag"])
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
    ],
)
def test_bad_parameter_values(key: str, value: object, message: str) -> None:
    params: dict[str, Any] = {key: value}
    with pytest.raises(ConfigError, match=message):
        simulate("survey", **params)


def test_closed_loop_needs_a_pipe() -> None:
    with pytest.raises(ConfigError, match="closed-loop run needs a pipe"):
        simulate("bottom-only", closed_loop=True)


def test_parse_params_types_the_text() -> None:
    got = parse_params("survey", {"duration_s": "30", "n_samples": "200", "closed_loop": "false"})
    assert got == {"duration_s": 30.0, "n_samples": 200, "closed_loop": False}
    with pytest.raises(ConfigError, match=r"--set n_samples=many: not a whole number"):
        parse_params("survey", {"n_samples": "many"})

"""Finding the sonar topic of a log and the mapping that reads it (sonarlab.io.suggest, sonarlab map).

The logs are written by third-party writers (rosbags' ROS1 and ROS2 writers, the mcap library's
own writer) by data_fixtures/gen_custom.py, whose golden facts are the truth they were made from.
"""

from __future__ import annotations

import hashlib
import json
import math
import shlex
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import sonarlab as sl
from data_fixtures import gen_custom
from sonarlab.config import AutoMapping, load_settings
from sonarlab.io.messages import choose_topic, make_typestore, mapping_example
from sonarlab.io.rosmsg import Column
from sonarlab.io.suggest import (
    MessageSample,
    Suggestion,
    TopicData,
    infer_angle_unit,
    message_fields,
    rank_topics,
    suggest,
    suggest_mounting,
    topic_data,
)
from sonarlab.types import AngleUnit
from tests.conftest import ROOT, read_pings, run_cli

GOLDEN: dict[str, dict[str, Any]] = json.loads(
    (ROOT / "data_fixtures" / "custom-golden.json").read_text(encoding="utf-8")
)
NAMES = list(GOLDEN)
TURN = {"rad": 2 * math.pi, "deg": 360.0, "grad": 400.0, "tritech": 6400.0}


def path_of(name: str) -> Path:
    return ROOT / name


def samples_sha256(batch: sl.PingBatch, dtype: type[np.generic]) -> str:
    valid = np.arange(batch.max_samples)[None, :] < batch.n_samples[:, None]
    return hashlib.sha256(batch.intensities[valid].astype(dtype).tobytes()).hexdigest()


# -- the fixtures --------------------------------------------------------------------------------


def test_fixtures_are_not_stale(tmp_path: Path) -> None:
    fresh = gen_custom.generate(tmp_path)
    assert fresh == GOLDEN, "custom-golden.json is stale: run python data_fixtures/gen_custom.py"
    # Bag bytes differ between library versions: compare what they hold.
    for name, facts in GOLDEN.items():
        mapping = facts["mapping"]
        want = read_pings(sl.open_log(path_of(name), mapping=mapping))
        got = read_pings(sl.open_log(tmp_path / name, mapping=mapping))
        np.testing.assert_array_equal(got.t_ns, want.t_ns)
        np.testing.assert_array_equal(got.raw_angle, want.raw_angle)
        np.testing.assert_array_equal(got.intensities, want.intensities)


def test_the_fixtures_have_the_traits() -> None:
    bag1 = sl.open_log(path_of(gen_custom.BAG1), mapping=GOLDEN[gen_custom.BAG1]["mapping"]).info()
    assert len(bag1.topics) == 26
    assert bag1.topics[0].name == "/rosout"  # the first topic is not the sonar
    assert bag1.topics[11].name == "/sonar/miniking"
    names = {t.name for t in bag1.topics}
    assert {"/tf", "/imu/data", "/odometry/filtered", "/diagnostics", "/camera/camera_info", "/scan"} <= names
    types = {t.message_type for t in sl.open_log(path_of(gen_custom.BAG2), mapping="auto").info().topics}
    assert "sensors/msg/Ping360" in types
    fields = {f.path for f in message_fields("sensors/msg/Ping360", _store(gen_custom.BAG2))}
    assert {"angle_ping360", "angle_step", "data"} <= fields


def _store(name: str) -> Any:
    if name == gen_custom.BAG2:
        return make_typestore("ros2", {gen_custom.PING360: gen_custom.PING360_DEF})
    return make_typestore("ros1", {gen_custom.MINIKING: gen_custom.MINIKING_DEF})


# -- without a mapping: a clear error that suggests the right one -----------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_the_error_suggests_the_mapping_of_the_sonar_topic(name: str) -> None:
    facts = GOLDEN[name]
    with pytest.raises(sl.UnsupportedMessageError) as caught:
        sl.open_log(path_of(name))
    text = str(caught.value)
    assert f"{facts['sonar_topic']} ({facts['message_type']}) looks most like a sonar" in text
    options = shlex.split(text.split("e.g. ", 1)[1].split(" (", 1)[0])
    suggested = dict(w.split("=", 1) for w in options[1::2])
    want = {k: str(v) for k, v in facts["mapping"].items()}
    if isinstance(facts["mapping"]["range_step_m"], float):  # a number, from range / samples
        assert float(suggested.pop("range_step_m")) == pytest.approx(facts["mapping"]["range_step_m"])
        del want["range_step_m"]
    assert suggested == want
    assert "--map auto" in text
    assert "/rosout" not in text.split(" looks most like", maxsplit=1)[0].rsplit("; ", maxsplit=1)[-1]


def test_a_ping360_type_in_gradians_is_not_suggested_degrees_or_angle_step() -> None:
    with pytest.raises(sl.UnsupportedMessageError) as caught:
        sl.open_log(path_of(gen_custom.BAG2))
    hint = str(caught.value)
    assert "--map angle_unit=grad" in hint
    assert "angle_unit=deg" not in hint
    assert "range_step_m=angle_step" not in hint


# -- --map auto: read with the suggestion, only when asked -------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_auto_reads_the_sonar_topic_with_the_suggested_mapping(name: str) -> None:
    facts = GOLDEN[name]
    log = sl.open_log(path_of(name), mapping="auto")
    info = log.info()
    batch = read_pings(log)
    assert info.n_pings == len(batch) == facts["n_pings"]
    assert info.raw_angle_unit == facts["mapping"]["angle_unit"]
    np.testing.assert_allclose(batch.raw_angle, facts["raw_angle"], rtol=0, atol=1e-6)
    assert int(batch.t_ns[0]) == facts["t_start_ns"]
    dtype = np.uint16 if name == gen_custom.MCAP else np.uint8
    assert samples_sha256(batch, dtype) == facts["samples_sha256"]
    np.testing.assert_allclose(batch.range_step_m, facts["range_step_m"], rtol=1e-6)
    (sonar,) = [t for t in info.topics if t.name == facts["sonar_topic"]]
    assert sonar.adapter is not None and "suggested mapping" in sonar.adapter
    # The same pings as the mapping written out by hand.
    by_hand = read_pings(sl.open_log(path_of(name), mapping=facts["mapping"]))
    np.testing.assert_array_equal(by_hand.raw_angle, batch.raw_angle)
    np.testing.assert_array_equal(by_hand.intensities, batch.intensities)


def test_auto_keeps_the_keys_given_beside_it() -> None:
    log = sl.open_log(path_of(gen_custom.BAG1), mapping=AutoMapping(range_step_m=0.125))
    assert set(read_pings(log).range_step_m.tolist()) == {0.125}


def test_auto_does_not_replace_a_built_in_adapter() -> None:
    path = ROOT / "data_fixtures" / "rosbag1-sonarecho.bag"
    auto = sl.open_log(path, mapping="auto")
    plain = sl.open_log(path)
    (topic,) = [t for t in auto.info().topics if t.name == "/sonar"]
    assert topic.adapter is not None and "ROS1 Ping360 driver" in topic.adapter
    np.testing.assert_array_equal(read_pings(auto).raw_angle, read_pings(plain).raw_angle)


def test_auto_on_a_log_without_topics_is_no_mapping() -> None:
    csv = ROOT / "sonarlab" / "data" / "demo-ping360.csv"
    assert sl.open_log(csv, mapping="auto").info().n_pings == sl.open_log(csv).info().n_pings


def test_auto_is_an_option_of_the_commands_that_open_a_log() -> None:
    name = gen_custom.BAG1
    run_cli("info", str(path_of(name)), ok=False)  # never applied unless asked for
    info = run_cli("info", str(path_of(name)), "--map", "auto")
    assert f"pings        {GOLDEN[name]['n_pings']}" in info
    assert "through the suggested mapping" in info
    scans = run_cli("scans", str(path_of(name)), "--map", "auto", "--format", "json")
    assert sum(r["n_pings"] for r in json.loads(scans)) == GOLDEN[name]["n_pings"]


# -- sonarlab map ---------------------------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_sonarlab_map_shows_the_evidence_and_writes_a_config_that_reads_the_log(
    name: str, tmp_path: Path
) -> None:
    facts = GOLDEN[name]
    out = tmp_path / "sonar.toml"
    text = run_cli("map", str(path_of(name)), "-o", str(out))
    assert f"sonar        {facts['sonar_topic']}  {facts['message_type']}" in text
    first = ", ".join(f"{v:g}" for v in facts["raw_angle"][:8])
    assert f"first values {first}" in text  # the values the suggestion rests on
    unit = facts["mapping"]["angle_unit"]
    assert any(ln.split()[:2] == ["angle_unit", unit] and "values run" in ln for ln in text.splitlines())
    assert "Hz, steady" in text
    mounting = facts["mounting"]
    assert f"--mounting zero={mounting['zero']:g},direction=1,unit={unit}" in text
    # The file --config reads: the same mapping and mounting, and the log reads through it.
    settings_ = load_settings(out)
    want = dict(facts["mapping"])
    got = dict(settings_.mapping)
    if isinstance(want["range_step_m"], float):
        assert got.pop("range_step_m") == pytest.approx(want.pop("range_step_m"), rel=1e-6)
    assert got == {k: v for k, v in want.items() if k in got} and set(got) == set(want)
    assert settings_.mounting == mounting
    info = run_cli("info", str(path_of(name)), "--config", str(out))
    assert f"pings        {facts['n_pings']}" in info
    assert f"mounting     zero={mounting['zero']:g},direction=1,unit={unit}" in info


def test_sonarlab_map_refuses_to_overwrite_without_force(tmp_path: Path) -> None:
    out = tmp_path / "sonar.toml"
    out.write_text("# mine\n", encoding="utf-8")
    text = run_cli("map", str(path_of(gen_custom.MCAP)), "-o", str(out), ok=False)
    assert "already exists" in text and "--force" in text
    assert out.read_text(encoding="utf-8") == "# mine\n"
    run_cli("map", str(path_of(gen_custom.MCAP)), "-o", str(out), "--force")
    assert "[mapping]" in out.read_text(encoding="utf-8")
    assert list(tmp_path.iterdir()) == [out]  # no temporary file left beside it


def test_sonarlab_map_ranks_the_26_topics_with_the_sonar_first() -> None:
    text = run_cli("map", str(path_of(gen_custom.BAG1)))
    ranked = [ln.split() for ln in text.splitlines() if ln.startswith("  ") and ln.split()[0][0].isdigit()]
    assert ranked[0][1:3] == ["sonar", "/sonar/miniking"]
    assert all("sonar" not in r[1:2] for r in ranked[1:])
    assert "and 18 more" in text


def test_sonarlab_map_on_a_log_sonarlab_reads_shows_the_mounting() -> None:
    text = run_cli("map", str(ROOT / "data_fixtures" / "pingviewer-20260601-100000000.bin"))
    assert "none needed" in text
    assert "--mounting zero=200,direction=1,unit=grad" in text  # the middle of its 170..230 sweep


# -- the ranking ------------------------------------------------------------------------------------


def cols(**values: npt.ArrayLike) -> dict[str, Column]:
    out = {}
    for key, value in values.items():
        v = np.asarray(value)
        out[key] = Column(v, np.full(v.shape[0], v.shape[1], np.int64)) if v.ndim == 2 else Column(v)
    return out


def steady_times(n: int, hz: float = 20.0) -> npt.NDArray[np.int64]:
    return (1_700_000_000_000_000_000 + np.arange(n) * round(1e9 / hz)).astype(np.int64)


ECHO = "std_msgs/Header header\nfloat32 angle\nfloat32 bin_size\nuint8[] data\n"
LASER = "sensor_msgs/msg/LaserScan"


def test_a_turning_sonar_ranks_above_a_laser_scan_an_image_and_rosout() -> None:
    ts = make_typestore("ros2", {"lab/msg/Echo": ECHO})
    n = 60
    rng = np.random.default_rng(1)
    sonar = TopicData(
        "/echo",
        "lab/msg/Echo",
        message_fields("lab/msg/Echo", ts),
        cols(angle=np.linspace(-30, 30, n), bin_size=np.full(n, 0.05), data=rng.integers(0, 255, (n, 200))),
        steady_times(n),
    )
    laser = TopicData(
        "/scan",
        LASER,
        message_fields(LASER, ts),
        cols(angle_min=np.full(n, -1.5), ranges=rng.uniform(0, 9, (n, 360)), intensities=np.ones((n, 360))),
        steady_times(n, 10),
    )
    image = TopicData(
        "/camera",
        "sensor_msgs/msg/Image",
        message_fields("sensor_msgs/msg/Image", ts),
        cols(data=np.ones((n, 900))),
    )
    rosout = TopicData("/rosout", "rcl_interfaces/msg/Log", message_fields("rcl_interfaces/msg/Log", ts))
    ranking = rank_topics([rosout, image, laser, sonar])
    assert ranking[0].topic == "/echo"
    assert [c.sonar_like for c in ranking] == [True, False, False, False]
    assert ranking[0].samples == (200, 200)
    assert ranking[0].rate_hz == pytest.approx(20.0)
    assert ranking[0].steady
    laser_rank = next(c for c in ranking if c.topic == "/scan")
    assert laser_rank.angle in (None, "angle_min") and not laser_rank.sonar_like


def test_an_array_of_fewer_than_50_samples_is_no_echo() -> None:
    ts = make_typestore("ros2", {"lab/msg/Echo": ECHO})
    n = 30
    short = TopicData(
        "/echo",
        "lab/msg/Echo",
        message_fields("lab/msg/Echo", ts),
        cols(angle=np.linspace(0, 20, n), data=np.ones((n, 49))),
        steady_times(n),
    )
    (cand,) = rank_topics([short])
    assert not cand.sonar_like
    assert cand.samples == (49, 49)


def test_choose_topic_auto_with_two_sonars_asks_for_a_topic() -> None:
    ts = make_typestore("ros2", {"lab/msg/Echo": ECHO})
    store_sample = _echo_samples(ts)
    topics = [("/a", "lab/msg/Echo"), ("/b", "lab/msg/Echo")]
    with pytest.raises(sl.ConfigError, match=r"2 topics look like a sonar: /a .*/b .*--topic"):
        choose_topic("x.mcap", topics, ts, requested=None, mapping=AutoMapping(), sample=store_sample)
    topic, _, adapter = choose_topic(
        "x.mcap", topics, ts, requested="/b", mapping=AutoMapping(), sample=store_sample
    )
    assert topic == "/b"
    assert adapter.mapping.angle == "angle" and adapter.mapping.range_step_m == "bin_size"


def _echo_samples(ts: Any) -> Any:
    echo = ts.types["lab/msg/Echo"]
    header = ts.types["std_msgs/msg/Header"]
    time = ts.types["builtin_interfaces/msg/Time"]
    msgs = [
        bytes(
            ts.serialize_cdr(
                echo(
                    header=header(stamp=time(sec=1, nanosec=k), frame_id="s"),
                    angle=np.float32(-40 + 2 * k),
                    bin_size=np.float32(0.05),
                    data=np.full(80, k, np.uint8),
                ),
                "lab/msg/Echo",
            )
        )
        for k in range(40)
    ]

    def sample(topics: Any) -> dict[str, MessageSample]:
        return {t: MessageSample(msgs, steady_times(40), "cdr") for t in topics}

    return sample


def test_a_sampler_that_fails_leaves_the_definitions_to_go_by() -> None:
    ts = make_typestore("ros2", {"lab/msg/Echo": ECHO})

    def broken(topics: Any) -> dict[str, MessageSample]:
        raise OSError("disk gone")

    topics = [("/rosout", "rcl_interfaces/msg/Log"), ("/echo", "lab/msg/Echo")]
    with pytest.raises(sl.UnsupportedMessageError, match=r"/echo \(lab/msg/Echo\) looks most like a sonar"):
        choose_topic("x.mcap", topics, ts, requested=None, mapping=None, sample=broken)
    assert "intensities=data" in mapping_example("lab/msg/Echo", ts)


# -- the angle unit ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "values", "unit"),
    [
        ("angle", np.arange(0, 400, 2), "grad"),  # a Ping360 turning: 0..398
        ("angle", np.arange(180, 390, 3), "grad"),  # a sector beyond 360
        ("bearing", np.arange(0, 6400, 32), "tritech"),
        ("bearing", np.arange(2400, 4001, 32), "tritech"),
        ("angle", np.linspace(-math.pi, math.pi, 91)[:-1], "rad"),
        ("head_position", np.linspace(-1.2, 1.2, 41), "rad"),
        ("angle", np.linspace(0.1, 6.2, 50), "rad"),
        ("angle", np.arange(0, 360, 1.8), "deg"),  # a full turn of 360
        ("angle", np.arange(-45, 45.5, 0.9), "deg"),
        ("angle", np.arange(150, 250, 1.0), "deg"),  # ambiguous, said so
        ("angle_grad", np.arange(150, 250, 1.0), "grad"),  # the name decides
        ("angle_deg", np.arange(0, 400, 2), "deg"),
        ("angle_rad", np.arange(0, 3), "rad"),
        ("head_angle", [], "deg"),
    ],
)
def test_the_angle_unit_is_inferred_from_the_name_and_the_values(
    name: str, values: npt.ArrayLike, unit: AngleUnit
) -> None:
    got, why = infer_angle_unit(name, values)
    assert got == unit, why
    if np.asarray(values).size and "grad" not in name and "deg" not in name and "rad" not in name:
        assert "values run" in why  # the reason quotes the values
    if unit == "deg" and np.asarray(values).size and np.asarray(values).min() >= 0 and np.ptp(values) < 300:
        assert "check" in why


@settings(max_examples=120, deadline=None)
@given(
    unit=st.sampled_from(["rad", "deg", "grad", "tritech"]),
    start=st.floats(0.0, 1.0),
    steps=st.integers(60, 400),
    backwards=st.booleans(),
)
def test_a_full_turn_in_any_unit_is_recognised(
    unit: AngleUnit, start: float, steps: int, backwards: bool
) -> None:
    turn = TURN[unit]
    step = turn / steps
    if unit != "rad":
        step = max(1.0, round(step))  # devices count whole steps
    values = (start * turn + step * np.arange(int(turn / step) + 1)) % turn
    if unit != "rad":
        values = np.round(values) % turn
    elif np.allclose(values, np.round(values)):
        values = values + 0.01
    if backwards:
        values = values[::-1]
    got, why = infer_angle_unit("angle", values)
    if unit == "deg" and values.max() < 360:
        assert got in ("deg",), why
    else:
        assert got == unit, why


# -- the range step -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("definition", "values", "want"),
    [
        ("float32 angle\nuint16 angle_step\nuint8[] data\n", {"angle_step": 2.0}, None),
        ("float32 angle\nfloat32 step\nuint8[] data\n", {"step": 0.05}, None),
        ("float32 angle\nfloat32 heading_resolution\nuint8[] data\n", {"heading_resolution": 0.05}, None),
        (
            "float32 angle\nfloat32 bin_distance_step\nuint8[] data\n",
            {"bin_distance_step": 0.05},
            "bin_distance_step",
        ),
        (
            "float32 angle\nfloat32 range_resolution\nuint8[] data\n",
            {"range_resolution": 0.1},
            "range_resolution",
        ),
        (
            "float32 angle\nuint16 angle_step\nfloat32 range\nuint8[] data\n",
            {"angle_step": 2.0, "range": 20.0},
            0.25,
        ),
    ],
)
def test_a_field_named_like_an_angle_or_a_bare_step_is_never_the_range_step(
    definition: str, values: dict[str, float], want: str | float | None
) -> None:
    ts = make_typestore("ros2", {"lab/msg/Beam": definition})
    n = 20
    data = TopicData(
        "/beam",
        "lab/msg/Beam",
        message_fields("lab/msg/Beam", ts),
        cols(
            angle=np.linspace(0, 30, n),
            data=np.ones((n, 80)),
            **{k: np.full(n, v) for k, v in values.items()},
        ),
        steady_times(n),
    )
    got = suggest(data)
    assert got.mapping.range_step_m == want
    (evidence,) = [e for e in got.evidence if e.key == "range_step_m"]
    assert evidence.why


# -- the mounting and the suggestion as a file ---------------------------------------------------


def test_a_sector_is_taken_to_be_centred_on_the_sonar_axis() -> None:
    mounting, evidence = suggest_mounting(np.arange(160, 241, 2), "grad")
    assert (mounting.zero, mounting.direction, mounting.unit) == (200.0, 1, "grad")
    assert "160 .. 240" in evidence[0].why
    across, _ = suggest_mounting(np.r_[np.arange(380, 400), np.arange(0, 21)] % 400, "grad")
    assert across.zero == 0.0  # a sector across the device's zero
    wrapped = np.linspace(2.9, 3.5, 20)
    wrapped = np.where(wrapped >= math.pi, wrapped - 2 * math.pi, wrapped)  # as a device gives +-pi
    rad, _ = suggest_mounting(wrapped, "rad")
    assert rad.zero == pytest.approx(3.2 - 2 * math.pi, abs=1e-3)  # the middle, on the device's circle
    turning, evidence = suggest_mounting(np.arange(0, 400, 4), "grad", "sensors/msg/Ping360")
    assert turning.zero == 200.0 and "full circle" in evidence[0].why


def test_the_toml_of_a_suggestion_is_what_load_settings_reads(tmp_path: Path) -> None:
    ts = make_typestore("ros2", {"lab/msg/Echo": ECHO})
    sample = _echo_samples(ts)(["/echo"])["/echo"]
    got: Suggestion = suggest(topic_data("/echo", "lab/msg/Echo", ts, sample))
    path = tmp_path / "s.toml"
    path.write_text(got.toml(), encoding="utf-8")
    read = load_settings(path)
    assert sl.FieldMapping(**read.mapping) == got.mapping
    assert sl.Mounting(**read.mounting) == got.mounting
    assert got.mapping.angle_unit == "deg"
    assert got.mounting.zero == pytest.approx(-1.0)  # the middle of -40 .. 38


@pytest.mark.parametrize(("name", "keep"), [(gen_custom.MCAP, 0.6), (gen_custom.BAG1, 0.7)])
def test_a_cut_log_is_still_suggested_from_the_values_before_the_cut(
    name: str, keep: float, tmp_path: Path
) -> None:
    facts = GOLDEN[name]
    blob = path_of(name).read_bytes()
    cut = tmp_path / Path(name).name
    cut.write_bytes(blob[: int(keep * len(blob))])
    found: list[Suggestion] = []
    log = sl.open_log(cut, mapping=AutoMapping(on_suggestion=found.append))
    with pytest.warns(sl.DataWarning, match="cut|ends"):
        batch = read_pings(log)
    assert found and found[0].topic == facts["sonar_topic"]
    assert found[0].mapping.angle_unit == facts["mapping"]["angle_unit"]  # from the values read
    assert 0 < len(batch) < facts["n_pings"]
    np.testing.assert_allclose(batch.raw_angle, facts["raw_angle"][: len(batch)], atol=1e-6)


def test_keys_beside_auto_complete_the_suggestion_and_are_no_mapping_on_their_own() -> None:
    from sonarlab.io.messages import adapter_for

    ts = make_typestore("ros2", {"lab/msg/Echo": ECHO})
    auto = AutoMapping(intensities="data")
    assert adapter_for("lab/msg/Echo", ts, auto) is None
    assert adapter_for("sensor_msgs/msg/Imu", ts, auto) is None  # not every topic a sonar
    topics = [("/imu", "sensor_msgs/msg/Imu"), ("/echo", "lab/msg/Echo")]
    topic, _, adapter = choose_topic(
        "x.mcap", topics, ts, requested=None, mapping=auto, sample=_echo_samples(ts)
    )
    assert topic == "/echo"
    assert (adapter.mapping.intensities, adapter.mapping.angle, adapter.mapping.angle_unit) == (
        "data",
        "angle",
        "deg",
    )


def test_sonarlab_map_shows_the_ranking_when_nothing_looks_like_a_sonar() -> None:
    text = run_cli("map", str(path_of(gen_custom.BAG2)), "--topic", "/imu", ok=False)
    assert "nearest      /imu  sensor_msgs/msg/Imu" in text  # not called a sonar
    assert "no angle-like numeric field" in text
    assert "Error:" in text and "no field that could be the angle" in text

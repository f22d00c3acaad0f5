from __future__ import annotations

from pathlib import Path

import pytest

from sonarlab.config import AutoMapping, load_settings, parse_key_values, parse_mapping, parse_mounting
from sonarlab.errors import ConfigError, MappingError
from sonarlab.types import FieldMapping, Mounting


def test_mounting_from_text_dict_and_none() -> None:
    assert parse_mounting("zero=200,direction=1,unit=grad") == Mounting(200, 1, "grad")
    assert parse_mounting({"zero": 10, "direction": -1}) == Mounting(10, -1, None)
    assert parse_mounting(None) == Mounting()


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ("zero=abc", r"mounting zero='abc' is not a number; give zero as a float"),
        (
            "direction=2",
            r"direction='2' must be 1 or -1; use direction=1 if device angles grow to starboard",
        ),
        (
            "unit=gon",
            r"unknown angle unit 'gon' in the mounting; use one of rad, deg, grad, tritech",
        ),
        ("tilt=3", r"unknown mounting key 'tilt'; the keys are zero, direction and unit"),
        ("zero", r"mounting item 'zero' is not key=value; write it as key=value"),
    ],
)
def test_bad_mountings(text: str, pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern):
        parse_mounting(text)


def test_mapping_values_from_the_command_line_are_converted() -> None:
    items = parse_key_values(
        ["angle='Angle (gradian)'", "ping_rate_hz=25", "range_step_m=0.02", "range_start_m=Start"],
        what="mapping",
    )
    m = parse_mapping(items)
    assert m == FieldMapping(
        angle="Angle (gradian)", ping_rate_hz=25.0, range_step_m=0.02, range_start_m="Start"
    )
    # Quoted commas stay inside a value.
    assert parse_key_values("angle='a,b',x=1", what="mapping") == {"angle": "a,b", "x": "1"}


@pytest.mark.parametrize(
    ("mapping", "pattern"),
    [
        ({"angel": "a"}, r"unknown mapping key 'angel'; the keys are type, time, time_unit"),
        ({"ping_rate_hz": "fast"}, r"mapping ping_rate_hz='fast' is not a number"),
        ({"ping_rate_hz": -1}, r"ping_rate_hz=-1.0 must be positive"),
        (
            {"time_unit": "h"},
            r"unknown time unit 'h' in the mapping; use one of ns, us, ms, s, iso",
        ),
        ({"on_bad_rows": "ignore"}, r"on_bad_rows='ignore' must be 'raise' or 'skip'"),
        ({"angle": 3}, r"mapping angle=3 must be a column or field name"),
    ],
)
def test_bad_mappings(mapping: dict[str, object], pattern: str) -> None:
    with pytest.raises(MappingError, match=pattern):
        parse_mapping(mapping)


def test_toml_tables_and_bare_keys(tmp_path: Path) -> None:
    full = tmp_path / "sonarlab.toml"
    full.write_text('[mapping]\nangle = "A"\n[mounting]\nzero = 200\nunit = "grad"\n')
    s = load_settings(full)
    assert s.mapping == {"angle": "A"}
    assert s.mounting == {"zero": 200, "unit": "grad"}
    bare = tmp_path / "map.toml"
    bare.write_text('angle = "B"\nping_rate_hz = 10.0\n')
    assert load_settings(bare).mapping == {"angle": "B", "ping_rate_hz": 10.0}


def test_bad_toml_names_file_and_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('[mapping]\nangle = "A"\nrate = = 3\n')
    with pytest.raises(ConfigError, match=r"bad\.toml:3: not valid TOML"):
        load_settings(bad)
    table = tmp_path / "t.toml"
    table.write_text('mapping = "x"\n')
    with pytest.raises(ConfigError, match=r"t\.toml: \[mapping\] must be a table"):
        load_settings(table)


def test_a_key_value_list_of_any_kind_says_how_to_write_it() -> None:
    with pytest.raises(ConfigError, match=r"option item 'nothing' is not key=value; write it as key=value"):
        parse_key_values("nothing", what="option")


def test_auto_asks_for_the_suggested_mapping() -> None:
    auto = parse_mapping("auto")
    assert isinstance(auto, AutoMapping)
    assert auto.given() == {}
    assert auto.plain() is None
    assert isinstance(parse_mapping(" Auto "), AutoMapping)
    with pytest.raises(MappingError, match=r"mapping 'deg' is neither a table of keys nor 'auto'"):
        parse_mapping("deg")
    kept = parse_mapping({"range_step_m": "0.05", "angle_unit": "grad"}, auto=True)
    assert isinstance(kept, AutoMapping)
    assert kept.given() == {"range_step_m": 0.05, "angle_unit": "grad"}
    assert kept.plain() == FieldMapping(range_step_m=0.05, angle_unit="grad")
    seen: list[object] = []
    told = AutoMapping(angle="bearing", on_suggestion=seen.append)
    assert "on_suggestion" not in told.as_dict()
    assert told == AutoMapping(angle="bearing")  # the callback is no part of the mapping
    assert parse_mapping(FieldMapping(angle="a"), auto=True) == AutoMapping(angle="a")


def test_map_auto_on_the_command_line_keeps_the_keys_beside_it(tmp_path: Path) -> None:
    from sonarlab.cli.options import mounting_and_mapping

    config = tmp_path / "sonarlab.toml"
    config.write_text(
        '[mapping]\nrange_start_m = 0.5\n[mounting]\nzero = 200\nunit = "grad"\n', encoding="utf-8"
    )
    mount, mapping = mounting_and_mapping(
        map_items=("auto", "range_step_m=0.1"), mapping_file=None, mounting=None, config_file=config
    )
    assert mapping == AutoMapping(range_step_m=0.1, range_start_m=0.5)
    assert mount == Mounting(zero=200.0, direction=1, unit="grad")
    _, plain = mounting_and_mapping(
        map_items=("angle=a",), mapping_file=None, mounting=None, config_file=None
    )
    assert type(plain) is FieldMapping

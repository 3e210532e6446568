"""Strict configs: types, ranges, unknown keys, nested tables, TOML files."""

import dataclasses
import math
from dataclasses import dataclass

import pytest

from navstack.compensation import CompensationConfig
from navstack.config import StrictConfig, from_table, load_toml, param
from navstack.controller import ControllerConfig
from navstack.errors import ConfigError, NavstackError
from navstack.robot import SwerveGeometry
from navstack.steering import SteeringConfig


@dataclass(frozen=True)
class _Example(StrictConfig):
    ratio: float = param(0.5, ge=0.0, lt=1.0)
    count: int = param(3, ge=1, le=10)
    flag: bool = param(False)
    mode: str = param("a", choices=("a", "b"))
    limit: float | None = param(None, gt=0.0)
    pair: tuple[float, float] = param((1.0, 2.0))


def test_config_error_is_a_value_error_and_a_navstack_error():
    assert issubclass(ConfigError, ValueError)
    assert issubclass(ConfigError, NavstackError)


def test_defaults_are_valid_and_ints_become_floats():
    assert _Example() == _Example(0.5, 3, False, "a", None, (1.0, 2.0))
    example = _Example(ratio=0, limit=2, pair=[3, 4])
    assert isinstance(example.ratio, float) and example.ratio == 0.0
    assert isinstance(example.limit, float)
    assert example.pair == (3.0, 4.0) and isinstance(example.pair, tuple)
    with pytest.raises(dataclasses.FrozenInstanceError):
        example.ratio = 0.1  # type: ignore[misc]


@pytest.mark.parametrize(("kwargs", "key"), [
    ({"ratio": "0.5"}, "ratio"),
    ({"ratio": True}, "ratio"),        # a bool is not a number
    ({"ratio": None}, "ratio"),
    ({"count": 2.0}, "count"),         # a float is not an integer
    ({"count": True}, "count"),
    ({"flag": 1}, "flag"),
    ({"flag": "yes"}, "flag"),
    ({"mode": 1}, "mode"),
    ({"limit": "1"}, "limit"),
    ({"pair": 1.0}, "pair"),
    ({"pair": (1.0, "x")}, "pair[1]"),
    ({"pair": (1.0, 2.0, 3.0)}, "pair"),
])
def test_wrong_types_are_rejected_naming_the_key(kwargs, key):
    with pytest.raises(ConfigError) as err:
        _Example(**kwargs)
    assert str(err.value).startswith(f"{key}: expected")


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_numbers_are_rejected(value):
    with pytest.raises(ConfigError, match=r"^ratio: expected a finite number"):
        _Example(ratio=value)
    with pytest.raises(ConfigError, match=r"^lookahead_s: expected a finite number"):
        CompensationConfig(lookahead_s=value)


@pytest.mark.parametrize(("kwargs", "key", "bound"), [
    ({"ratio": -0.01}, "ratio", ">= 0"),
    ({"ratio": 1.0}, "ratio", "< 1"),
    ({"count": 0}, "count", ">= 1"),
    ({"count": 11}, "count", "<= 10"),
    ({"mode": "c"}, "mode", "one of 'a', 'b'"),
    ({"limit": 0.0}, "limit", "> 0"),
    ({"pair": (1.0, math.nan)}, "pair[1]", "finite"),
])
def test_out_of_range_values_are_rejected_naming_key_and_bound(kwargs, key, bound):
    with pytest.raises(ConfigError) as err:
        _Example(**kwargs)
    message = str(err.value)
    assert message.startswith(f"{key}: expected")
    assert bound in message


def test_real_configs_check_their_ranges():
    with pytest.raises(ConfigError, match=r"^lookahead_s: .*<= 1 in s, got 2"):
        CompensationConfig(lookahead_s=2.0)
    with pytest.raises(ConfigError, match=r"^contact_patch_length_m: .*<= 0.2 in m"):
        CompensationConfig(contact_patch_length_m=0.3)
    with pytest.raises(ConfigError, match=r"^wheel_radius_m: .*> 0 <= 0.5 in m, got -0.08"):
        SwerveGeometry(wheel_radius_m=-0.08)
    with pytest.raises(ConfigError, match="4 wheels"):
        SwerveGeometry(wheel_positions_m=((0.3, 0.2), (0.3, -0.2), (-0.3, 0.0)))
    with pytest.raises(ConfigError, match=r"^compensation: expected a \[compensation\] table"):
        ControllerConfig(compensation={"enabled": False})  # type: ignore[arg-type]


def test_param_rejects_mutable_defaults():
    with pytest.raises(TypeError):
        param([1.0, 2.0])


def test_describe_lists_every_field():
    described = dict((key, (expected, doc)) for key, expected, doc in
                     CompensationConfig.describe())
    assert set(described) == {f.name for f in dataclasses.fields(CompensationConfig)}
    assert described["lookahead_s"][0] == "float >= 0 <= 1 in s"


def test_from_table_builds_a_config():
    config = from_table(CompensationConfig, {"lookahead_s": 0.1, "contact_patch_length_m": 0.05})
    assert config == CompensationConfig(lookahead_s=0.1, contact_patch_length_m=0.05)


def test_from_table_rejects_unknown_keys_naming_source_and_dotted_key():
    with pytest.raises(ConfigError) as err:
        from_table(ControllerConfig, {"compensation": {"lookahed_s": 0.1}}, source="study.toml")
    message = str(err.value)
    assert message.startswith("study.toml: unknown key 'compensation.lookahed_s'")
    assert "lookahead_s" in message  # the keys it expected
    with pytest.raises(ConfigError, match=r"^study.toml: unknown key 'steerng'"):
        from_table(ControllerConfig, {"steerng": {}}, source="study.toml")
    with pytest.raises(ConfigError, match=r"unknown key 'steering.pd.kq'"):
        from_table(ControllerConfig, {"steering": {"pd": {"kq": 1.0}}}, source="s.toml")


def test_from_table_bad_values_name_source_and_dotted_key():
    with pytest.raises(ConfigError, match=r"^study.toml: compensation.lookahead_s: expected"):
        from_table(ControllerConfig, {"compensation": {"lookahead_s": 5.0}}, "study.toml")
    with pytest.raises(ConfigError, match=r"^study.toml: steering.spring_damper.spring: "):
        from_table(ControllerConfig, {"steering": {"spring_damper": {"spring": -1.0}}},
                   "study.toml")
    with pytest.raises(ConfigError, match=r"^study.toml: min_wheel_speed_m_s: "):
        from_table(ControllerConfig, {"min_wheel_speed_m_s": "fast"}, "study.toml")
    with pytest.raises(ConfigError, match=r"^study.toml: \[compensation\] expected a table"):
        from_table(ControllerConfig, {"compensation": 3}, "study.toml")


def test_nested_tables_build_nested_configs():
    config = from_table(ControllerConfig, {
        "compensation": {"enabled": False, "lookahead_s": 0.0},
        "steering": {"loop": "spring_damper", "spring_damper": {"spring": 20.0}},
    })
    assert isinstance(config.compensation, CompensationConfig)
    assert config.compensation.enabled is False
    assert config.compensation.lookahead_s == 0.0
    assert config.compensation.contact_patch_length_m == CompensationConfig().contact_patch_length_m
    assert isinstance(config.steering, SteeringConfig)
    assert config.steering.loop == "spring_damper"
    assert config.steering.spring_damper.spring == 20.0
    assert config.steering.spring_damper.damping == 2.75
    assert config.steering.pd == SteeringConfig().pd
    assert config.min_wheel_speed_m_s == ControllerConfig().min_wheel_speed_m_s


def test_load_toml(tmp_path):
    path = tmp_path / "controller.toml"
    path.write_text('min_wheel_speed_m_s = 0.002\n\n[compensation]\nlookahead_s = 0.05\n\n'
                    '[steering]\nloop = "spring_damper"\n', encoding="utf-8")
    config = load_toml(ControllerConfig, path)
    assert config.min_wheel_speed_m_s == 0.002
    assert config.compensation.lookahead_s == 0.05
    assert config.steering.loop == "spring_damper"


def test_load_toml_section_and_errors_name_the_file(tmp_path):
    path = tmp_path / "study.toml"
    path.write_text('[robot]\nwheel_radius_m = 0.1\nwheel_positions_m = [[0.3, 0.2], '
                    '[0.3, -0.2], [-0.3, 0.2], [-0.3, -0.2]]\n\n'
                    '[controller.compensation]\nlookahed_s = 0.1\n', encoding="utf-8")
    geometry = load_toml(SwerveGeometry, path, section="robot")
    assert geometry.wheel_radius_m == 0.1
    assert geometry.wheel_positions_m[3] == (-0.3, -0.2)
    with pytest.raises(ConfigError) as err:
        load_toml(ControllerConfig, path, section="controller")
    assert str(err.value).startswith(
        f"{path}: unknown key 'controller.compensation.lookahed_s'")
    with pytest.raises(ConfigError, match=r"missing table \[planner\]") as err:
        load_toml(ControllerConfig, path, section="planner")
    assert str(path) in str(err.value)


def test_load_toml_missing_file_names_the_path(tmp_path):
    path = tmp_path / "nowhere" / "missing.toml"
    with pytest.raises(ConfigError) as err:
        load_toml(ControllerConfig, path)
    assert str(err.value) == f"{path}: file not found"


def test_load_toml_invalid_toml_names_the_path(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[compensation\nlookahead_s = 0.1\n", encoding="utf-8")
    with pytest.raises(ConfigError) as err:
        load_toml(ControllerConfig, path)
    assert str(err.value).startswith(f"{path}: not valid TOML (")
    assert "\n" not in str(err.value)


def test_load_toml_non_utf8_file_names_the_path(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes('[steering]\nloop = "pd" # r\xe9glage\n'.encode("latin-1"))
    with pytest.raises(ConfigError) as err:
        load_toml(ControllerConfig, path)
    assert str(path) in str(err.value)


def test_load_toml_directory_names_the_path(tmp_path):
    with pytest.raises(ConfigError) as err:
        load_toml(ControllerConfig, tmp_path)
    assert str(tmp_path) in str(err.value)

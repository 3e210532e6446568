"""Every config value is bounded to what the model can run; fields that must agree are checked.

Table-driven over every StrictConfig of navstack, humans and hrc; then the cross-field checks
of the simulation (control rate against the world's step rate, tyre stiffness against mass and
substep, steering loop against the control rate, cameras) and of the factory; then every TOML
shipped in data/ still loads.
"""

import dataclasses
import importlib
import math
import pkgutil
import types
import typing
from pathlib import Path

import numpy as np
import pytest

import hrc
import humans
import navstack
from hrc.experiments.closed_loop import SimulationConfig
from hrc.experiments.factory import FactoryConfig
from hrc.layout import load_layout
from hrc.world.floor_camera import FloorCameraConfig
from hrc.world.physics import MovingFloorWorld, WorldConfig
from hrc.world.sensors import SensorsConfig
from hrc.world.worker import WorkerConfig
from humans.prediction.goal import GoalConfig
from navstack.config import StrictConfig, from_table, load_toml
from navstack.controller import ControllerConfig
from navstack.errors import ConfigError
from navstack.geometry import Pose2D
from navstack.robot import ROB_AT_WORK_3
from navstack.sensing.belt_perception import BeltPerceptionConfig
from navstack.steering import (
    PDConfig,
    SpringDamperConfig,
    SteeringConfig,
    pd_rates,
    spring_damper_rates,
)
from navstack.surface import Belt, SpeedSchedule, Surface

DATA = Path(__file__).resolve().parents[2] / "data"
PACKAGES = (navstack, humans, hrc)

# "module.Class.field": why it has no lower or upper bound. Keep this short: prefer a bound.
EXEMPT: dict[str, str] = {}


def _all_configs() -> list[type[StrictConfig]]:
    for package in PACKAGES:
        for module in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
            if not module.name.endswith("__main__"):
                importlib.import_module(module.name)
    found, todo = set(), list(StrictConfig.__subclasses__())
    while todo:
        cls = todo.pop()
        found.add(cls)
        todo.extend(cls.__subclasses__())
    roots = tuple(p.__name__ + "." for p in PACKAGES)
    return sorted((c for c in found if c.__module__.startswith(roots)),    # not the tests' own
                  key=lambda c: f"{c.__module__}.{c.__qualname__}")


def _is_numeric(hint: object) -> bool:
    """float, int, or tuples / optionals of them (bounds apply to every element)."""
    if hint in (float, int):
        return True
    if typing.get_origin(hint) in (tuple, typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a not in (Ellipsis, type(None))]
        return bool(args) and all(_is_numeric(a) for a in args)
    return False


CONFIGS = _all_configs()


def _numeric_fields(cls: type[StrictConfig]) -> list[dataclasses.Field]:
    hints = typing.get_type_hints(cls)
    return [f for f in dataclasses.fields(cls) if _is_numeric(hints[f.name])]


def test_the_audit_sees_every_package_s_configs():
    names = {c.__name__ for c in CONFIGS}
    assert {"SimulationConfig", "FactoryConfig", "WorldConfig", "SwerveGeometry",
            "ExecutiveConfig", "MpsConfig", "_SpeedChange"} <= names
    assert len(CONFIGS) >= 45
    assert sum(len(_numeric_fields(c)) for c in CONFIGS) >= 250


@pytest.mark.parametrize("cls", CONFIGS, ids=lambda c: c.__qualname__)
def test_every_numeric_param_has_a_lower_and_an_upper_bound(cls):
    unbounded = []
    for f in _numeric_fields(cls):
        key = f"{cls.__module__}.{cls.__qualname__}.{f.name}"
        m = f.metadata
        low = m.get("ge") if m.get("ge") is not None else m.get("gt")
        high = m.get("le") if m.get("le") is not None else m.get("lt")
        if low is None or high is None:
            if key not in EXEMPT:
                unbounded.append(f"{f.name}: {'no lower bound ' * (low is None)}"
                                 f"{'no upper bound' * (high is None)}")
        else:
            assert low < high, f"{key}: empty range [{low}, {high}]"
    assert unbounded == []


@pytest.mark.parametrize("cls", [c for c in CONFIGS if all(
    f.default is not dataclasses.MISSING for f in dataclasses.fields(c))],
    ids=lambda c: c.__qualname__)
def test_every_default_config_lies_within_its_bounds(cls):
    cls()


def test_exempt_fields_exist():
    keys = {f"{c.__module__}.{c.__qualname__}.{f.name}" for c in CONFIGS
            for f in dataclasses.fields(c)}
    assert set(EXEMPT) <= keys


# --------------------------------------------------------------------------- control rate


def _world(dt_s: float) -> WorldConfig:
    return WorldConfig(dt_s=dt_s, substeps=max(1, round(dt_s / 0.001)))


def test_the_default_world_steps_at_200_hz():
    assert WorldConfig().dt_s == 0.005 and SimulationConfig().control_rate_hz == 100.0


@pytest.mark.parametrize("rate_hz", [1000.0, 500.0, 250.0, 200.0, 100.0, 50.0, 25.0, 20.0])
def test_whole_divisors_of_a_1_khz_world_are_accepted(rate_hz):
    assert SimulationConfig(control_rate_hz=rate_hz, world=_world(0.001)).control_rate_hz == \
        rate_hz


def test_70_hz_against_a_1_khz_world_is_refused_with_the_nearest_valid_rates():
    with pytest.raises(ConfigError) as err:
        SimulationConfig(control_rate_hz=70.0, world=_world(0.001))
    message = str(err.value)
    assert message.startswith("control_rate_hz: expected a whole divisor of the world's step "
                              "rate 1 / world.dt_s = 1000 Hz")
    assert "got 70 Hz (14.29 steps)" in message
    assert "nearest valid: 71.4285714286 Hz (14 steps) or 66.6666666667 Hz (15 steps)" in message


def test_the_default_200_hz_world_takes_100_hz_and_refuses_70_and_250_hz():
    assert SimulationConfig(control_rate_hz=100.0).control_rate_hz == 100.0
    assert SimulationConfig(control_rate_hz=200.0 / 3).control_rate_hz == pytest.approx(66.667,
                                                                                         abs=1e-3)
    with pytest.raises(ConfigError, match=r"200 Hz .*got 70 Hz \(2.857 steps\); nearest valid: "
                                          r"100 Hz \(2 steps\) or 66.6666666667 Hz \(3 steps\)"):
        SimulationConfig(control_rate_hz=70.0)
    with pytest.raises(ConfigError, match=r"got 250 Hz \(0.8 steps\); nearest valid: 200 Hz "
                                          r"\(1 step\)$"):
        SimulationConfig(control_rate_hz=250.0)


def test_a_suggested_rate_as_printed_is_accepted():
    with pytest.raises(ConfigError) as err:
        SimulationConfig(control_rate_hz=70.0)
    printed = float(str(err.value).rsplit("or ", 1)[1].split(" Hz")[0])   # 66.6666666667
    steps = round(1.0 / (SimulationConfig().world.dt_s * printed))
    assert steps == 3 and SimulationConfig(control_rate_hz=printed).control_rate_hz == printed


def test_a_rate_that_does_not_divide_the_world_s_names_the_file(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text("control_rate_hz = 30.0\n\n[world]\ndt_s = 0.01\nsubsteps = 2\n")
    with pytest.raises(ConfigError, match=r"robot\.toml: control_rate_hz: .* = 100 Hz .*got "
                                          r"30 Hz \(3.333 steps\)"):
        load_toml(SimulationConfig, path)
    path.write_text("control_rate_hz = 25.0\n\n[world]\ndt_s = 0.01\nsubsteps = 2\n")
    assert load_toml(SimulationConfig, path).control_rate_hz == 25.0


# --------------------------------------------------------------------------- the world


def test_a_mass_above_the_base_and_payload_is_refused_naming_the_key(tmp_path):
    assert WorldConfig(robot_mass_kg=270.0).robot_mass_kg == 270.0     # 120 kg + 150 kg payload
    with pytest.raises(ConfigError, match=r"^robot_mass_kg: expected a number > 0 <= 500 in kg, "
                                          r"got 600"):
        WorldConfig(robot_mass_kg=600.0)
    path = tmp_path / "robot.toml"
    path.write_text("[world]\nrobot_mass_kg = 5000.0\n")
    with pytest.raises(ConfigError, match=r"robot\.toml: world\.robot_mass_kg: .*got 5000"):
        load_toml(SimulationConfig, path)


def _belt_speed_error_mm_s(config: WorldConfig) -> float:
    """Locked wheels on a 0.1 m/s belt for 2 s: how far the base's speed is from the belt's."""
    belt = Belt(Pose2D(0.0, 0.0, 0.0), 2.0, SpeedSchedule.constant(0.1))
    world = MovingFloorWorld(config, ROB_AT_WORK_3, Surface((belt,)), Pose2D(0.0, 1.0, 0.3),
                             np.random.default_rng(0))
    for _ in range(round(2.0 / config.dt_s)):
        world.step(np.zeros(4), np.zeros(4))
    return abs(world.twist_w.vx - 0.1) * 1000


def test_tyres_too_stiff_for_the_mass_and_substep_are_refused():
    # batch steps (5 ms substeps), 2500 N/(m/s) tyres: 4 C h / m = 1 at 50 kg
    at_limit = WorldConfig(dt_s=0.02, substeps=4, robot_mass_kg=50.0)
    assert _belt_speed_error_mm_s(at_limit) < 0.1
    with pytest.raises(ConfigError, match=r"^robot_mass_kg: expected 4 \* tyres.slip_stiffness"
                                          r".* <= 1 .*got 2\.5: a mass >= 50 kg"):
        WorldConfig(dt_s=0.02, substeps=4, robot_mass_kg=20.0)
    assert WorldConfig(dt_s=0.02, substeps=10, robot_mass_kg=20.0).robot_mass_kg == 20.0
    # what the check keeps out: the same world at 20 kg chatters instead of riding the belt
    chattering = dataclasses.replace(at_limit)
    object.__setattr__(chattering, "robot_mass_kg", 20.0)
    assert _belt_speed_error_mm_s(chattering) > 10.0


# --------------------------------------------------------------------------- steering loops


def _simulation(loop: SteeringConfig, rate_hz: float) -> SimulationConfig:
    return SimulationConfig(control_rate_hz=rate_hz, controller=ControllerConfig(steering=loop))


def _ideal_axis_error(loop: SteeringConfig, rate_hz: float, cycles: int = 2000) -> float:
    """|angle error| (rad) after ``cycles`` of the loop on an ideal axis (angle += rate dt)."""
    dt, target, angle = 1.0 / rate_hz, np.zeros(1), np.array([0.1])
    last, rate = np.zeros(1), np.zeros(1)
    for k in range(cycles):
        if loop.loop == "pd":
            rate, last = pd_rates(target, angle, last, k > 0, loop.pd.kp, loop.pd.kd, dt)
        else:
            c = loop.spring_damper
            rate = spring_damper_rates(target, angle, rate, c.spring, c.damping, c.virtual_mass,
                                       dt)
        angle = angle + rate * dt
    return float(abs(angle[0]))


def test_a_pd_loop_that_diverges_at_the_control_rate_is_refused():
    stable, unstable = (SteeringConfig(pd=PDConfig(kp=25.0, kd=kd)) for kd in (0.85, 0.9))
    assert _ideal_axis_error(stable, 100.0) < 1e-6 and _ideal_axis_error(unstable, 100.0) > 1.0
    assert _simulation(stable, 100.0).controller.steering.pd.kd == 0.85
    with pytest.raises(ConfigError, match=r"^controller.steering.pd: expected kd \+ kp / "
                                          r"\(2 control_rate_hz\) < 1 .*got 0.9 \+ 25 / 200 = "
                                          r"1.025"):
        _simulation(unstable, 100.0)
    fast = SteeringConfig(pd=PDConfig(kp=60.0))         # fine at 100 Hz, diverges at 25 Hz
    assert _simulation(fast, 100.0) and _ideal_axis_error(fast, 25.0) > 1.0
    with pytest.raises(ConfigError, match=r"controller\.steering\.pd"):
        _simulation(fast, 25.0)


def test_a_spring_damper_loop_that_diverges_at_the_control_rate_is_refused():
    def loop(damping: float) -> SteeringConfig:
        return SteeringConfig(loop="spring_damper",
                              spring_damper=SpringDamperConfig(15.0, damping, 0.1))

    vendor = loop(2.75)
    assert _simulation(vendor, 25.0) and _ideal_axis_error(vendor, 25.0) < 1e-6
    assert _simulation(loop(4.5), 25.0) and _ideal_axis_error(loop(4.5), 25.0) < 1e-6
    assert _ideal_axis_error(loop(5.0), 25.0) > 1.0
    with pytest.raises(ConfigError, match=r"^controller.steering.spring_damper: expected .* < 4 "
                                          r"at dt = 1 / control_rate_hz = 0.04 s .*got 4.24"):
        _simulation(loop(5.0), 25.0)
    assert _simulation(loop(5.0), 100.0)                 # the same loop is stable at 100 Hz


# --------------------------------------------------------------------------- cameras


def test_perception_must_know_every_camera_and_its_image_size():
    three = ((0.45, 0.22), (0.45, -0.22), (-0.45, 0.22))
    with pytest.raises(ConfigError, match=r"^perception.camera_mounts_r: expected one mount per "
                                          r"camera of sensors.floor_camera.mounts_r \(4\), got 3"):
        SimulationConfig(perception=BeltPerceptionConfig(camera_mounts_r=three))
    shifted = ((0.46, 0.22), (0.45, -0.22), (-0.45, 0.22), (-0.45, -0.22))   # a calibration error
    assert SimulationConfig(perception=BeltPerceptionConfig(camera_mounts_r=shifted))
    with pytest.raises(ConfigError, match=r"^perception.camera_image_px: expected the cameras' "
                                          r"sensors.floor_camera.image_px \(64 px\), got 32 px"):
        SimulationConfig(perception=BeltPerceptionConfig(camera_image_px=32))
    sensors = SensorsConfig(floor_camera=FloorCameraConfig(image_px=32))
    assert SimulationConfig(sensors=sensors,
                            perception=BeltPerceptionConfig(camera_image_px=32))


# --------------------------------------------------------------------------- factory, humans


def test_inverted_stop_range_names_the_file_and_both_keys():
    with pytest.raises(ConfigError) as err:
        from_table(FactoryConfig, {"stop_min_s": 30, "stop_max_s": 10}, "f.toml")
    assert str(err.value) == "f.toml: stop_min_s: expected <= stop_max_s (10 s), got 30 s"
    assert from_table(FactoryConfig, {"stop_min_s": 10, "stop_max_s": 10}, "f.toml")
    with pytest.raises(ConfigError, match=r"f.toml: stop_max_s: expected .*<= 3600"):
        from_table(FactoryConfig, {"stop_max_s": 7200}, "f.toml")


def test_nested_factory_checks_name_the_dotted_key():
    with pytest.raises(ConfigError, match=r"^f.toml: executive.depart_car_x_b_m: expected < "
                                          r"station_exit_x_b_m"):
        from_table(FactoryConfig, {"executive": {"depart_car_x_b_m": 7.0}}, "f.toml")
    with pytest.raises(ConfigError, match=r"^f.toml: worker.dwell_max_s: expected >= "
                                          r"dwell_min_s \(2 s\), got 1 s"):
        from_table(FactoryConfig, {"worker": {"dwell_max_s": 1.0}}, "f.toml")
    with pytest.raises(ConfigError, match=r"^f.toml: navigator.costmap.inflation_radius_m"):
        from_table(FactoryConfig, {"navigator": {"costmap": {"inflation_radius_m": 0.2}}},
                   "f.toml")
    assert WorkerConfig(dwell_min_s=1.0, dwell_max_s=1.0).dwell_max_s == 1.0


def test_inverted_goal_sigma_search_range_is_refused():
    assert GoalConfig(sigma_min_m=0.5, sigma_max_m=0.5).sigma_max_m == 0.5
    with pytest.raises(ConfigError, match=r"^sigma_min_m: expected <= sigma_max_m \(0.1 m\), "
                                          r"got 0.5 m"):
        GoalConfig(sigma_min_m=0.5, sigma_max_m=0.1)


# --------------------------------------------------------------------------- shipped files

SHIPPED = sorted(DATA.rglob("*.toml"))
def _load_layout_or_workspace(path):
    """A layout, or a workspace (a layout with a [rail]) through its own loader."""
    from hrc.workspace import load_workspace
    from navstack.config import read_toml

    return load_workspace(path) if "rail" in read_toml(path) else load_layout(path)


LOADERS = {"robots": lambda p: load_toml(SimulationConfig, p),
           "layouts": _load_layout_or_workspace}


def test_data_ships_robot_and_layout_files():
    assert {p.parent.name for p in SHIPPED} >= {"robots", "layouts"} and len(SHIPPED) >= 3


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: str(p.relative_to(DATA)))
def test_every_shipped_toml_still_loads(path):
    assert path.parent.name in LOADERS, f"{path}: no loader known for data/{path.parent.name}"
    assert LOADERS[path.parent.name](path) is not None


def test_the_batch_profile_keeps_a_whole_number_of_steps_per_control_period():
    batch = load_toml(SimulationConfig, DATA / "robots" / "rob_at_work_3_batch.toml")
    assert math.isclose(1.0 / (batch.world.dt_s * batch.control_rate_hz), 2.0)

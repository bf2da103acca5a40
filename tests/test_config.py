"""peg_envs.config: every setting declared once, every keyword the envs took before the declarations still taken,
with the same default, and the settings tables of the env docstrings generated from the declarations."""

import dataclasses
import inspect
import math

import gymnasium as gym
import numpy as np
import pytest
from kinematic_robot import KinematicRobot

import peg_envs
from peg_envs import config
from peg_envs.config import (
    DISCRETE_ENV_SETTINGS,
    DISCRETE_SETTINGS,
    REAL_SETTINGS,
    SETTINGS_MARKER,
    SIM_SETTINGS,
    VELOCITY_SETTINGS,
    PrimitiveConfig,
    TaskConfig,
)
from peg_envs.peg_in_hole import PegInHoleEnv, PegSimEnv
from peg_envs.primitives import PrimitiveConfig as PrimitiveConfigFromPrimitives
from peg_envs.real import PegRealEnv
from peg_envs.task import PegTask
from peg_envs.velocity import PegVelocityEnv
from peg_envs.wrappers import DiscretePrimitives

# The keywords and defaults of the constructors as they were written out in their signatures before
# peg_envs.config existed.
SIM_BEFORE = {
    "shape": "square", "hole_size": None, "clearance": None, "max_primitives": 20, "hole_position": (0.0, 0.0, 0.0),
    "hole_yaw": 0.0, "hole_depth": 0.02, "peg_length": 0.05, "hole_noise_std": (0.002, 0.002, math.radians(0.5)),
    "start_height": 0.03, "start_xy_range": 0.03, "start_yaw_range": math.radians(10.0), "success_tolerance": 0.002,
    "success_radius": 0.003, "success_reward_to_go": True, "reward_to_go_discount": 1.0, "v_max": 0.005, "w_max": 0.1,
    "translation_limit": 0.025, "rotation_limit": math.radians(4.0), "primitive_timeout": 10.0,
    "rotation_lever_arm": 0.025, "safety_force": 30.0, "safety_torque": 3.0, "workspace_half_width": 0.06,
    "max_tilt": math.radians(20.0), "robot_kwargs": None, "render_mode": None, "render_every": 5,
    "frame_per_step": False, "width": 320, "height": 240,
}
VELOCITY_BEFORE = {**SIM_BEFORE, "control_periods": 10, "max_steps": None, "rotation_axes": "xyz"}
DISCRETE_BEFORE = {"translation_axes": "xy", "rotation_axes": "z", "speeds": (0.4, 1.0),
                   "force_limits": (1.0, 2.0, 3.0, math.inf), "scale_timeout": False}
DISCRETE_ENV_BEFORE = {**SIM_BEFORE, **DISCRETE_BEFORE, "keep_preload": True}
REAL_BEFORE = {
    "token": None, "timeout": 5.0, "hole_position": (0.0, 0.0, 0.0), "hole_yaw": 0.0, "max_primitives": 20,
    "task": None, "primitive_config": None, "safety_force": None, "safety_torque": None, "success_fn": None,
    "retract": True, "reset_hook": None,
}
TASK_BEFORE = {
    "hole_noise_std": (0.002, 0.002, math.radians(0.5)), "start_height": 0.03, "start_xy_range": 0.03,
    "start_yaw_range": math.radians(10.0), "goal_depth": 0.02, "success_tolerance": 0.002, "success_radius": 0.003,
    "reward_unit": 0.01, "workspace_half_width": 0.06, "workspace_height": 0.06, "workspace_depth": 0.04,
    "max_tilt": math.radians(20.0), "safety_force": 30.0, "safety_torque": 3.0, "success_reward_to_go": True,
    "reward_to_go_discount": 1.0,
}
PRIMITIVE_BEFORE = {
    "v_max": 0.005, "w_max": 0.1, "translation_limit": 0.025, "rotation_limit": math.radians(4.0), "timeout": 10.0,
    "rotation_lever_arm": 0.025, "min_speed_fraction": 1e-3,
}
# a valid value other than the default for each keyword of the simulated envs
SIM_OTHER = {
    "shape": "triangle", "hole_size": 0.06, "clearance": 2e-3, "max_primitives": 7, "hole_position": (0.1, -0.05, 0.02),
    "hole_yaw": 0.3, "hole_depth": 0.025, "peg_length": 0.06, "hole_noise_std": (0.001, 0.003, 0.01),
    "start_height": 0.02, "start_xy_range": 0.01, "start_yaw_range": 0.1, "success_tolerance": 0.003,
    "success_radius": 0.002, "success_reward_to_go": False, "reward_to_go_discount": 0.9, "v_max": 0.004, "w_max": 0.08,
    "translation_limit": 0.02, "rotation_limit": 0.05, "primitive_timeout": 8.0, "rotation_lever_arm": 0.03,
    "safety_force": 25.0, "safety_torque": 2.5, "workspace_half_width": 0.07, "max_tilt": 0.3,
    "robot_kwargs": {"friction": 0.4}, "render_mode": "rgb_array", "render_every": 3, "frame_per_step": True,
    "width": 64, "height": 48,
}
VELOCITY_OTHER = {**SIM_OTHER, "frame_per_step": False, "control_periods": 5, "max_steps": 50, "rotation_axes": "z"}


def _where(env, keyword):
    """Where a keyword's value ends up in a built env."""
    u = env.unwrapped
    places = {
        "shape": lambda: u.peg_shape.name, "hole_size": lambda: u.peg_shape.hole_size,
        "clearance": lambda: u.peg_shape.clearance, "hole_position": lambda: tuple(u.nominal_hole.position),
        "hole_yaw": lambda: u.nominal_hole.yaw, "hole_depth": lambda: u.task.goal_depth,
        "peg_length": lambda: u.robot.peg_length, "robot_kwargs": lambda: {"friction": 0.4},
        "primitive_timeout": lambda: u.primitive_config.timeout,
    }
    if keyword in places:
        return places[keyword]()
    for obj in (u.task, u.primitive_config):
        if keyword in {f.name for f in dataclasses.fields(obj)}:
            return getattr(obj, keyword)
    return getattr(u, keyword)


def test_every_setting_is_declared_once():
    groups = [v for v in vars(config).values() if isinstance(v, type) and dataclasses.is_dataclass(v)
              and v is not config.Setting]
    declared = [(s.owner, s.field) for g in groups for s in config.settings_of(g, hidden=True)]
    assert len(declared) == len(set(declared))
    for settings in (SIM_SETTINGS, VELOCITY_SETTINGS, REAL_SETTINGS, DISCRETE_ENV_SETTINGS):
        keywords = [s.keyword for s in settings]
        assert len(keywords) == len(set(keywords)), "a keyword declared twice for one env"
        for s in settings:
            assert s.doc and s.doc == s.doc.strip()
    # the constructors declare no setting themselves: their only named parameter is the shape or the robot
    for env, first in ((PegSimEnv, "shape"), (PegInHoleEnv, "shape"), (PegVelocityEnv, "shape"), (PegRealEnv, "robot")):
        named = [n for n, p in inspect.signature(env.__init__).parameters.items() if p.kind is not p.VAR_KEYWORD]
        assert named == ["self", first]
    # the objects the envs build read the same declarations
    assert PrimitiveConfigFromPrimitives is PrimitiveConfig and issubclass(PegTask, TaskConfig)


@pytest.mark.parametrize("settings, before", [(SIM_SETTINGS, SIM_BEFORE), (VELOCITY_SETTINGS, VELOCITY_BEFORE),
                                              (REAL_SETTINGS, REAL_BEFORE), (DISCRETE_SETTINGS, DISCRETE_BEFORE),
                                              (DISCRETE_ENV_SETTINGS, DISCRETE_ENV_BEFORE)])
def test_previous_keywords_and_defaults_are_kept(settings, before):
    declared = {s.keyword: s.default for s in settings}
    assert declared == before


def test_task_and_primitive_defaults_are_kept():
    assert dataclasses.asdict(PegTask()) == TASK_BEFORE
    assert dataclasses.asdict(PrimitiveConfig()) == PRIMITIVE_BEFORE


@pytest.mark.parametrize("keyword", sorted(SIM_OTHER))
def test_every_sim_keyword_works_through_gym_make(keyword):
    value = SIM_OTHER[keyword]
    extra = {"render_mode": "rgb_array"} if keyword == "frame_per_step" else {}
    env = gym.make("PegSquare-v0", **{keyword: value, **extra}, disable_env_checker=True)
    try:
        assert _where(env, keyword) == value
        if keyword not in {s.keyword for s in config.settings_of(config.RenderConfig)}:  # no GL needed
            env.reset(seed=0)
    finally:
        env.close()


@pytest.mark.parametrize("keyword", sorted(VELOCITY_OTHER))
def test_every_velocity_keyword_works_through_gym_make(keyword):
    value = VELOCITY_OTHER[keyword]
    env = gym.make("PegSquareVelocity-v0", **{keyword: value}, disable_env_checker=True)
    try:
        assert _where(env, keyword) == value
    finally:
        env.close()


def test_discrete_ids_take_the_sim_keywords():
    env = gym.make("PegSquareDiscrete-v0", primitive_timeout=8.0, hole_depth=0.025, disable_env_checker=True)
    assert env.unwrapped.primitive_config.timeout == 8.0 and env.unwrapped.task.goal_depth == 0.025
    assert env.unwrapped.robot.stop_keeps_preload is True and env.action_space.n == 52
    env.close()


@pytest.mark.parametrize("keyword, value, n", [("translation_axes", "x", 36), ("rotation_axes", "", 36),
                                               ("speeds", (1.0,), 28), ("force_limits", (2.0,), 13),
                                               ("scale_timeout", True, 52), ("keep_preload", False, 52)])
def test_every_discrete_keyword_works_through_gym_make(keyword, value, n):
    env = gym.make("PegSquareDiscrete-v0", **{keyword: value}, robot_kwargs={"friction": 0.4}, disable_env_checker=True)
    assert env.action_space.n == n
    assert env.unwrapped.robot.stop_keeps_preload is (value if keyword == "keep_preload" else True)
    if keyword == "scale_timeout":
        assert env.get_wrapper_attr("primitives")[0].timeout == 10.0 / 0.4
    env.close()


def test_every_real_keyword_works():
    task = PegTask(start_height=0.02)
    other = {"token": None, "timeout": 2.0, "hole_position": (0.1, 0.0, 0.0), "hole_yaw": 0.2, "max_primitives": 5,
             "task": task, "primitive_config": PrimitiveConfig(v_max=0.004), "safety_force": 20.0,
             "safety_torque": 2.0, "success_fn": lambda state, hole: False, "retract": False,
             "reset_hook": lambda env, start: None}
    env = PegRealEnv(KinematicRobot(), **other)
    assert env.task.start_height == 0.02 and env.task.safety_force == 20.0 and env.task.safety_torque == 2.0
    assert env.primitive_config.v_max == 0.004 and env.max_primitives == 5 and env.nominal_hole.yaw == 0.2
    assert env.success_fn is other["success_fn"] and env.retract is False and env.reset_hook is other["reset_hook"]
    np.testing.assert_array_equal(env.nominal_hole.position, (0.1, 0.0, 0.0))
    env.close()
    env = gym.make("PegReal-v0", robot=KinematicRobot(), timeout=2.0, disable_env_checker=True)
    env.close()


@pytest.mark.parametrize("make", [lambda **kw: PegInHoleEnv(**kw), lambda **kw: PegVelocityEnv(**kw),
                                  lambda **kw: PegRealEnv(KinematicRobot(), **kw),
                                  lambda **kw: gym.make("PegSquareDiscrete-v0", **kw)])
def test_an_unknown_keyword_is_a_type_error_naming_it(make):
    with pytest.raises(TypeError, match="hole_dpeth"):
        make(hole_dpeth=0.02)


@pytest.mark.parametrize("keyword, value", [("primitive_timeout", 0.0), ("render_every", 0), ("render_mode", "video"),
                                            ("hole_size", -1.0), ("control_periods", 0), ("rotation_axes", "zx"),
                                            ("max_primitives", 0), ("reward_to_go_discount", 1.5)])
def test_a_bad_value_is_a_value_error_naming_its_keyword(keyword, value):
    with pytest.raises(ValueError, match=keyword):
        PegVelocityEnv(**{keyword: value})


@pytest.mark.parametrize("env, settings", [(PegInHoleEnv, SIM_SETTINGS), (PegRealEnv, REAL_SETTINGS),
                                           (PegVelocityEnv, config.settings_of(config.VelocityConfig)),
                                           (DiscretePrimitives, config.settings_of(config.DiscreteConfig))])
def test_docstring_tables_are_generated_from_the_declarations(env, settings):
    doc = inspect.getdoc(env)
    assert SETTINGS_MARKER not in doc
    table = "\n".join(config.settings_table(settings))
    assert table in doc
    for s in settings:
        assert f"``{s.keyword}``" in doc


def test_package_registers_the_same_ids():
    assert peg_envs.SIM_ENV_IDS == ("PegSquare-v0", "PegTriangle-v0", "PegPentagon-v0", "PegSquareTight-v0", "PegRound-v0",
                                    "PegRoundTight-v0", "PegWaterproof-v0", "PegEthernet-v0")

"""Non-finite driver readings in the controller and the envs, validated env constructors, and unstable
simulations reported as unstable."""

import math

import numpy as np
import pytest
from kinematic_robot import KinematicRobot

from peg_envs.controller import PrimitiveController, Workspace
from peg_envs.peg_in_hole import PegInHoleEnv
from peg_envs.primitives import PrimitiveConfig, make_primitive
from peg_envs.real import PegRealEnv
from peg_envs.robots.base import RobotFault
from peg_envs.task import PegTask

INSERT = (2, np.array([0, 0, 0, 0, 0, 0, 0, 0, 3.0], dtype=np.float32))


class BrokenSensor(KinematicRobot):
    """A kinematic robot whose readings of one field turn non-finite after ``after`` commands."""

    def __init__(self, field="force", value=math.nan, after=3, **kwargs):
        super().__init__(**kwargs)
        self.field, self.value, self.after = field, value, after

    def read_state(self):
        state = super().read_state()
        if self.commands >= self.after:
            if self.field == "time":
                object.__setattr__(state, "time", self.value)
            else:
                getattr(state, self.field)[-1] = self.value
        return state


@pytest.mark.parametrize(
    "field", ["force", "torque", "position", "quaternion", "linear_velocity", "angular_velocity", "time"]
)
@pytest.mark.parametrize("value", [math.nan, math.inf])
@pytest.mark.parametrize("workspace", [True, False])
def test_controller_faults_on_a_non_finite_reading(field, value, workspace):
    robot = BrokenSensor(field, value, floor_z=-1.0)
    box = Workspace(np.array([-1.0, -1.0, -2.0]), np.array([1.0, 1.0, 1.0])) if workspace else None
    controller = PrimitiveController(robot, box)
    result = controller.run(make_primitive(*INSERT, PrimitiveConfig()))
    assert result.exit_reason == "fault" and "non-finite" in result.detail
    assert result.steps == 3  # stopped on the first bad reading, not after the full travel
    assert robot.stops >= 1 and not np.any(robot.twist)
    held = PrimitiveController(BrokenSensor(field, value, floor_z=-1.0), box).hold(np.array([0, 0, -0.001, 0, 0, 0]), 50)
    assert held.exit_reason == "fault" and held.steps == 3


def test_controller_refuses_to_start_from_a_non_finite_state():
    robot = BrokenSensor("force", math.nan, after=0, floor_z=-1.0)
    result = PrimitiveController(robot).run(make_primitive(*INSERT, PrimitiveConfig()))
    assert result.exit_reason == "fault" and result.steps == 0 and robot.commands == 0


def test_real_env_nan_force_ends_the_insertion_as_a_fault():
    robot = BrokenSensor("force", math.nan, after=5, floor_z=-1.0)
    env = PegRealEnv(robot)
    robot.after = 10**9
    env.reset(seed=0)
    robot.after = robot.commands + 3
    _, reward, terminated, _, info = env.step(INSERT)
    assert info["exit_reason"] == "fault" and terminated and info["fault"] and reward == 0.0
    assert info["travel"] < 0.005  # before the fix the insertion ran its full 25 mm


def test_real_env_reset_refuses_a_non_finite_state():
    robot = BrokenSensor("force", math.nan, after=0, floor_z=-1.0)
    with pytest.raises(RobotFault, match="non-finite"):
        PegRealEnv(robot).reset(seed=0)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"hole_position": (math.nan, 0.0, 0.0)}, "hole_position"),
        ({"hole_position": (0.0, 0.0)}, "hole_position"),
        ({"hole_yaw": math.inf}, "hole_yaw"),
        ({"safety_force": -1.0}, "safety_force"),
        ({"safety_force": math.nan}, "safety_force"),
        ({"safety_torque": 0.0}, "safety_torque"),
        ({"primitive_timeout": -1.0}, "primitive_timeout"),
        ({"primitive_timeout": math.nan}, "primitive_timeout"),
        ({"v_max": 0.0}, "v_max"),
        ({"hole_depth": -0.01}, "hole_depth"),
        ({"hole_noise_std": (0.002, math.nan, 0.0)}, "hole_noise_std"),
        ({"start_height": math.nan}, "start_height"),
        ({"max_tilt": 4.0}, "max_tilt"),
        ({"success_radius": -0.001}, "success_radius"),
    ],
)
def test_sim_env_constructor_validates_physical_constants(kwargs, name):
    with pytest.raises(ValueError, match=name):
        PegInHoleEnv("square", **kwargs)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"hole_position": (0.0, math.nan, 0.0)}, "hole_position"),
        ({"hole_yaw": math.nan}, "hole_yaw"),
        ({"safety_force": -5.0}, "safety_force"),
        ({"safety_torque": math.inf}, "safety_torque"),
        ({"timeout": 0.0}, "timeout"),
        ({"timeout": math.nan}, "timeout"),
    ],
)
def test_real_env_constructor_validates_physical_constants(kwargs, name):
    with pytest.raises(ValueError, match=name):
        PegRealEnv(KinematicRobot(), **kwargs)


def test_task_validates_its_constants():
    with pytest.raises(ValueError, match="goal_depth"):
        PegTask(goal_depth=math.nan)
    with pytest.raises(ValueError, match="workspace_half_width"):
        PegTask(workspace_half_width=-0.06)
    PegTask(hole_noise_std=(0.0, 0.0, 0.0), start_xy_range=0.0, start_yaw_range=0.0)  # zero noise is valid


def test_valid_defaults_still_construct():
    PegInHoleEnv("square").close()
    PegRealEnv(KinematicRobot()).close()


@pytest.mark.parametrize("stiffness", [1e8, 1e10])
def test_unstable_simulation_is_reported_as_unstable(stiffness):
    env = PegInHoleEnv("square", robot_kwargs={"stiffness": stiffness})
    env.reset(seed=0)
    x = np.array([0.3, -0.7, -0.6, 4.0, 0, 0, 0, 0, 3.0], dtype=np.float32)
    for k in (0, 2, 2, 0):
        _, reward, terminated, _, info = env.step((k, x))
        if terminated:
            break
    assert terminated
    assert info["exit_reason"] == "fault" and info["unstable"] is True and reward == 0.0
    env.close()

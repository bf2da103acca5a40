"""peg_envs.scenes: the MJCF the simulated robot loads is byte for byte the one MujocoRobot built itself before the
scene builders existed (tests/fixtures/scenes, written by that code), for every registered task and for non-default
values of every keyword that reaches the MJCF; so the physics is the same."""

from pathlib import Path
from typing import Any

import mujoco
import pytest

from peg_envs.robots.mujoco_robot import make_sim_robot
from peg_envs.scenes import Scene, build_scene

FIXTURES = Path(__file__).parent / "fixtures" / "scenes"

#: fixture name -> (shape, keywords of make_sim_robot)
SCENE_CASES: dict[str, tuple[str, dict[str, Any]]] = {
    "square": ("square", {}),
    "triangle": ("triangle", {}),
    "pentagon": ("pentagon", {}),
    "square_tight": ("square", {"clearance": 0.4e-3}),
    "round": ("round", {}),
    "square_custom": ("square", {
        "hole_size": 0.06, "clearance": 2e-3, "hole_depth": 0.03, "peg_length": 0.07, "timestep": 0.002,
        "control_period": 0.02, "peg_mass": 0.2, "driver_mass": 2.0, "driver_inertia": 2e-3, "stiffness": 1500.0,
        "rot_stiffness": 3.0, "damping_ratio": 0.8, "friction": 0.5, "solref": (0.03, 0.9),
        "solimp": (0.9, 0.95, 0.002), "wall_thickness": 0.06,
    }),
    "round_custom": ("round", {"hole_size": 0.03, "clearance": 0.3e-3, "wall_thickness": 0.1, "friction": 0.2}),
    # written by peg_envs.scenes.connector itself: they hold its scenes fixed from here on
    "round_tight": ("round_tight", {}),
    "waterproof": ("waterproof", {}),
    "ethernet": ("ethernet", {}),
}


@pytest.mark.parametrize("name", sorted(SCENE_CASES))
def test_scene_xml_is_byte_identical(name):
    shape, kwargs = SCENE_CASES[name]
    robot = make_sim_robot(shape, **kwargs)
    assert robot.scene.xml == (FIXTURES / f"{name}.xml").read_text()
    robot.close()


def test_every_registered_task_has_a_fixture():
    import gymnasium as gym

    from peg_envs import SIM_ENV_IDS

    fixtures = {(FIXTURES / f"{name}.xml").read_text() for name in SCENE_CASES}
    for env_id in SIM_ENV_IDS:
        env = gym.make(env_id, disable_env_checker=True)
        assert env.unwrapped.robot.scene.xml in fixtures, env_id
        env.close()


def test_the_robot_reads_the_names_of_its_scene():
    robot = make_sim_robot("square")
    scene = robot.scene
    assert isinstance(scene, Scene)
    assert robot.model.body(scene.hole_body).id == robot._hole_body
    assert mujoco.mj_name2id(robot.model, mujoco.mjtObj.mjOBJ_CAMERA, scene.camera) >= 0
    assert mujoco.mj_name2id(robot.model, mujoco.mjtObj.mjOBJ_SITE, scene.tip_site) >= 0


def test_a_shape_without_a_builder_is_refused():
    with pytest.raises(TypeError, match="no scene builder"):
        build_scene("square")


def test_the_twin_loads_the_scene_of_the_sim_env():
    from peg_envs.peg_in_hole import PegInHoleEnv
    from peg_envs.robots.twin import make_twin

    kwargs = {"clearance": 0.3e-3, "hole_depth": 0.03, "robot_kwargs": {"friction": 0.2}}
    twin, env = make_twin("round", **kwargs), PegInHoleEnv("round", **kwargs)
    assert twin.robot.scene.xml == env.robot.scene.xml
    twin.close()
    env.close()
    with pytest.raises(TypeError, match="hole_dpeth"):
        make_twin("square", hole_dpeth=0.03)

"""PegRealEnv in-process, on a kinematic robot and on the MuJoCo twin without a server."""

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from kinematic_robot import KinematicRobot

from peg_envs.peg_in_hole import PegInHoleEnv
from peg_envs.real import PegRealEnv, configure_twin
from peg_envs.robots.twin import make_twin
from peg_envs.task import PegTask

HOLE = (0.4, -0.1, 0.02)


class RecordingRobot(KinematicRobot):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.moves, self.tares = [], 0

    def move_to(self, position, quaternion):
        self.moves.append(np.asarray(position).copy())
        return super().move_to(position, quaternion)

    def tare(self):
        self.tares += 1


def test_spaces_and_layout_are_the_sims():
    sim = PegInHoleEnv("square")
    real = PegRealEnv(KinematicRobot())
    assert real.observation_space == sim.observation_space
    assert real.action_space == sim.action_space
    assert real.action_parameter_sizes == sim.action_parameter_sizes
    sim.close()


def test_passes_gymnasium_env_checker():
    # On the twin, whose physics restarts with each reset: the checker also tests determinism per seed.
    check_env(PegRealEnv(make_twin("square"), reset_hook=configure_twin), skip_render_check=True)


def test_reset_retracts_along_the_axis_then_moves_to_the_sampled_start_and_tares():
    robot = RecordingRobot(position=[0.41, -0.09, 0.005], floor_z=-1.0)
    env = PegRealEnv(robot, hole_position=HOLE)
    obs, info = env.reset(seed=3)
    task = PegTask()
    retract, start = robot.moves
    np.testing.assert_allclose(retract, [0.41, -0.09, HOLE[2] + task.start_height])  # straight up, same x, y
    rel = start - np.array(HOLE)
    assert abs(rel[0]) <= task.start_xy_range and abs(rel[1]) <= task.start_xy_range
    assert rel[2] == pytest.approx(task.start_height)
    assert robot.tares == 1
    np.testing.assert_allclose(obs[:3], rel * 100.0, atol=1e-5)  # cm in the nominal hole frame
    assert info["depth"] == pytest.approx(-task.start_height)
    env.reset(seed=3)
    assert len(robot.moves) == 3  # already at start height: no retract
    np.testing.assert_array_equal(robot.moves[2], start)  # same seed, same start pose


def test_success_is_depth_below_the_nominal_surface():
    robot = KinematicRobot(floor_z=-1.0)
    env = PegRealEnv(robot, hole_position=HOLE, max_primitives=3)
    env.reset(seed=0)
    robot.position[:2] = [HOLE[0] + 0.02, HOLE[1] - 0.02]  # off the axis: only depth counts (the plate stops a peg elsewhere)
    robot.position[2] = HOLE[2] - 0.012
    _, _, terminated, _, info = env.step((2, np.array([0, 0, 0, 0, 0, 0, 0, 0, 5.0], dtype=np.float32)))
    assert info["exit_reason"] == "travel" and info["depth"] == pytest.approx(0.037, abs=1e-4)
    assert terminated and info["is_success"]


def test_success_callback_and_truncation():
    calls = []

    def never(state, hole):
        calls.append(hole.position.copy())
        return False

    robot = KinematicRobot(floor_z=-1.0)
    env = PegRealEnv(robot, hole_position=HOLE, max_primitives=2, success_fn=never)
    env.reset(seed=0)
    robot.position[2] = HOLE[2] - 0.03  # deep enough for the depth test, which the callback replaces
    there = (0, np.array([1.0, 0, 0, 5.0, 0, 0, 0, 0, 0], dtype=np.float32))
    back = (0, np.array([-1.0, 0, 0, 5.0, 0, 0, 0, 0, 0], dtype=np.float32))
    assert env.step(there)[2:4] == (False, False)
    _, _, terminated, truncated, info = env.step(back)
    assert (terminated, truncated, info["is_success"]) == (False, True, False)
    np.testing.assert_array_equal(calls[0], HOLE)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(there)


def test_in_process_twin_matches_the_sim_exactly():
    sim = PegInHoleEnv("square")
    real = PegRealEnv(make_twin("square"), reset_hook=configure_twin)
    for seed in (5, 6):
        obs_sim, _ = sim.reset(seed=seed)
        obs_real, _ = real.reset(seed=seed)
        np.testing.assert_array_equal(obs_sim, obs_real)
        for k in (0, 2):
            x = np.array([0.3, -0.7, -0.6, 4.0, 0, 0, 0, 0, 3.0], dtype=np.float32)
            obs_sim, _, _, _, info_sim = sim.step((k, x))
            obs_real, _, _, _, info_real = real.step((k, x))
            assert info_sim["exit_reason"] == info_real["exit_reason"]
            np.testing.assert_array_equal(obs_sim, obs_real)
    sim.close()
    real.close()


def test_connects_to_an_address_and_closes_what_it_opened():
    from peg_envs.robots.server import RobotServer

    robot = KinematicRobot()
    with RobotServer(robot, port=0, token="real-env-test-token-3a9f").start() as server:
        env = PegRealEnv(server.address, token="real-env-test-token-3a9f", hole_position=HOLE)
        env.reset(seed=0)
        env.close()
        assert env.robot._sock is None
    given = KinematicRobot()
    PegRealEnv(given).close()  # a robot handed in is stopped, not closed
    assert given.stops == 1

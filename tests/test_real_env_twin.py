"""PegRealEnv against the digital twin: ``peg-robot-server --robot mujoco`` in a subprocess on loopback."""

import signal

import gymnasium as gym
import numpy as np
import pytest
from robot_server_process import server_process

import peg_envs  # noqa: F401  (registers the env ids)
from peg_envs.real import PegRealEnv, configure_twin
from peg_envs.robots.base import RobotFault
from peg_envs.robots.remote import RobotConnectionError
from peg_envs.scripted import ScriptedPolicy

TOKEN = "twin-test-token-8c1d2e"
# JSON carries floats exactly and MuJoCo is deterministic, so the twin reproduces the sim to rounding
# (0.0 observed); the bound leaves room for a platform's libm without hiding a real divergence.
POSE_TOLERANCE = 1e-9  # m, and quaternion components
# A long watchdog: a watchdog stop on a loaded CI machine would (correctly) change the twin's trajectory.
TWIN = ("--robot", "mujoco", "--watchdog", "5", "--token", TOKEN)


def params(**slices):
    x = np.zeros(9, dtype=np.float32)
    for name, value in slices.items():
        x[{"move": slice(0, 3), "f_move": 3, "turn": slice(4, 7), "f_turn": 7, "f_insert": 8}[name]] = value
    return x


FIXED_ACTIONS = [
    (0, params(move=[1, 0, 0], f_move=5)),
    (0, params(move=[0, 0, -1], f_move=2)),
    (1, params(turn=[0, 0, 1], f_turn=5)),
    (2, params(f_insert=3)),  # lands on the plate: a force exit
    (0, params(move=[-1, 0.5, 0], f_move=1)),  # slides on the plate
]


def compare(sim, real, seed, policy=None, actions=FIXED_ACTIONS, max_steps=20):
    """Run one episode in both envs with the same seed and actions; return the exit reasons and the largest pose gap."""
    obs_sim, _ = sim.reset(seed=seed)
    obs_real, _ = real.reset(seed=seed)
    np.testing.assert_array_equal(obs_sim, obs_real)
    reasons, gap = [], 0.0
    for step in range(max_steps):
        if policy is not None:
            action = policy(sim.unwrapped.robot.read_state(), sim.unwrapped.true_hole)
        elif step < len(actions):
            action = actions[step]
        else:
            break
        obs_sim, _, term_sim, trunc_sim, info_sim = sim.step(action)
        obs_real, _, term_real, trunc_real, info_real = real.step(action)
        assert info_real["exit_reason"] == info_sim["exit_reason"], step
        assert (term_real, trunc_real) == (term_sim, trunc_sim), step
        assert info_real["is_success"] == info_sim["is_success"], step
        state_sim, state_real = sim.unwrapped.robot.read_state(), real.unwrapped.robot.read_state()
        gap = max(gap, np.abs(state_sim.position - state_real.position).max(),
                  np.abs(state_sim.quaternion - state_real.quaternion).max())
        np.testing.assert_allclose(obs_real, obs_sim, atol=1e-4)  # float32 observation (cm, deg, N)
        reasons.append(info_sim["exit_reason"])
        if term_sim or trunc_sim:
            return reasons, gap, info_sim["is_success"]
    return reasons, gap, False


@pytest.fixture(scope="module")
def twin_server():
    with server_process(*TWIN) as served:
        yield served


def test_twin_episodes_match_the_sim(twin_server):
    _, address = twin_server
    sim = gym.make("PegSquare-v0")
    real = gym.make("PegReal-v0", robot=address, token=TOKEN, reset_hook=configure_twin)
    try:
        assert real.observation_space == sim.observation_space
        assert real.action_space == sim.action_space
        all_reasons = set()
        for seed in (0, 1):
            reasons, gap, _ = compare(sim, real, seed)
            assert gap <= POSE_TOLERANCE
            all_reasons.update(reasons)
        assert {"travel", "force"} <= all_reasons  # the episodes exercised more than one exit condition
        policy = ScriptedPolicy(sim.unwrapped.peg_shape, sim.unwrapped.primitive_config)
        successes = 0
        for seed in (2, 3):
            reasons, gap, success = compare(sim, real, seed, policy=policy)
            assert gap <= POSE_TOLERANCE
            successes += success
        assert successes >= 1  # success is detected from depth alone, as a real cell can
    finally:
        real.close()
        sim.close()


def test_killing_the_server_mid_episode_is_a_clear_error():
    with server_process(*TWIN) as (process, address):
        env = PegRealEnv(address, token=TOKEN, reset_hook=configure_twin)
        env.reset(seed=0)
        env.step(FIXED_ACTIONS[0])
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=10)
        with pytest.raises(RobotConnectionError, match="lost the robot server"):
            env.step(FIXED_ACTIONS[1])
        env.close()  # closing after the loss does not raise


def test_force_above_the_safety_limit_stops_the_robot():
    with server_process(*TWIN, "--max-force", "2.5") as (_, address):
        env = PegRealEnv(address, token=TOKEN, reset_hook=configure_twin)
        env.reset(seed=0)
        _, _, terminated, _, info = env.step((0, params(move=[0, 0, -1], f_move=5)))  # free: 25 mm down
        assert not terminated and info["exit_reason"] == "travel"
        # f_lim 5 N would let it press harder than the server's 2.5 N safety limit
        _, _, terminated, _, info = env.step((2, params(f_insert=5)))
        assert terminated and info["exit_reason"] == "fault" and info["fault"]
        assert "force" in info["detail"]
        state = env.robot.read_state()
        assert np.linalg.norm(state.linear_velocity) < 1e-3  # stopped
        with pytest.raises(RobotFault, match="latched"):
            env.reset(seed=1)  # nothing moves until an explicit reset of the fault
        env.robot.reset_fault()
        env.reset(seed=1)
        env.close()

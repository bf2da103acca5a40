"""The paper's real-robot tasks as simulated tasks (``PegRoundTight``, ``PegWaterproof``, ``PegEthernet``; the scenes of
peg_envs.scenes.connector): a scripted policy that knows the hole solves each; the sockets leave exactly their opening
free; the key, the latch and the tight clearance decide whether a misaligned peg goes in; the twin serves them."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import peg_envs  # noqa: F401 - registers the ids
from peg_envs.primitives import PrimitiveType
from peg_envs.rotations import yaw_quat
from peg_envs.scenes.connector import EthernetShape, WaterproofShape
from peg_envs.scripted import ScriptedPolicy, VelocityScriptedPolicy

TASKS = ("RoundTight", "Waterproof", "Ethernet")
# a hole exactly where it is said to be, the peg above its centre and aligned
ALIGNED = {"hole_noise_std": (0.0, 0.0, 0.0), "start_xy_range": 0.0, "start_yaw_range": 0.0}


def run_episode(env: gym.Env, policy, seed: int) -> bool:
    env.reset(seed=seed)
    u = env.unwrapped
    while True:
        _, _, terminated, truncated, info = env.step(policy(u.robot.read_state(), u.true_hole))
        if terminated or truncated:
            assert not info["unstable"]
            return bool(info["is_success"])


# The hybrid ids are also in tests/test_peg_envs.py's scripted test (seeds 0-19, at least 19 successes); these six
# seeds are the evidence for each interface side by side.
@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("interface", ["", "Velocity"])
def test_scripted_policy_solves_the_task(task, interface):
    env = gym.make(f"Peg{task}{interface}-v0")
    u = env.unwrapped
    policy = VelocityScriptedPolicy.for_env(env) if interface else ScriptedPolicy(u.peg_shape, u.primitive_config)
    assert sum(run_episode(env, policy, seed) for seed in range(6)) >= 5
    env.close()


def _insert_from(env_id: str, offset: float = 0.0, yaw_deg: float = 0.0) -> tuple[bool, float]:
    """Start aligned over the hole, then displaced by ``offset`` (m) along x and turned by ``yaw_deg``; insert
    twice with f_lim 5 N. Returns success and the final tip depth (m, negative below the top surface)."""
    env = gym.make(env_id, **ALIGNED).unwrapped
    env.reset(seed=0)
    state = env.robot.read_state()
    env.robot.move_to(state.position + np.array([offset, 0.0, 0.0]), yaw_quat(math.radians(yaw_deg)))
    x = np.zeros(9, dtype=np.float32)
    x[8] = 5.0
    for _ in range(2):
        _, _, terminated, _, info = env.step((int(PrimitiveType.INSERTION), x))
        if terminated:
            break
    depth = float(env.robot.read_state().position[2])
    env.close()
    return bool(info["is_success"]), depth


def test_the_key_and_the_latch_decide_the_yaw():
    key_setback = WaterproofShape().key_setback
    for env_id in ("PegWaterproof-v0", "PegEthernet-v0"):
        assert _insert_from(env_id, yaw_deg=0.5)[0], env_id
    # the round body enters; the key stops on the socket's top surface
    ok, depth = _insert_from("PegWaterproof-v0", yaw_deg=2.0)
    assert not ok and depth == pytest.approx(-key_setback, abs=3e-4)
    # the rectangular body itself jams at the mouth
    ok, depth = _insert_from("PegEthernet-v0", yaw_deg=-2.0)
    assert not ok and depth > -3e-4
    # yaw does not matter to a round peg
    assert _insert_from("PegRoundTight-v0", yaw_deg=2.0)[0]


def test_the_tight_clearance_is_tighter_than_the_round_one():
    # 0.2 mm off the axis: the 0.1 mm clearance's contact lets the peg slide in, the 0.05 mm one jams at the rim
    assert _insert_from("PegRound-v0", offset=0.2e-3)[0]
    ok, depth = _insert_from("PegRoundTight-v0", offset=0.2e-3)
    assert not ok and depth > -3e-4
    assert _insert_from("PegRoundTight-v0", offset=0.1e-3)[0]


def _covered(boxes, x: np.ndarray, y: np.ndarray, margin: float) -> np.ndarray:
    """Whether points lie inside some box, shrunk (``margin`` > 0) or grown (< 0) by ``margin`` (m)."""
    inside = np.zeros(x.shape, dtype=bool)
    for cx, cy, hx, hy, yaw in boxes:
        c, s = math.cos(yaw), math.sin(yaw)
        u, v = c * (x - cx) + s * (y - cy), -s * (x - cx) + c * (y - cy)
        inside |= (np.abs(u) < hx - margin) & (np.abs(v) < hy - margin)
    return inside


@pytest.mark.parametrize("shape", [WaterproofShape(), EthernetShape()], ids=lambda s: s.name)
def test_the_socket_leaves_its_opening_free_and_covers_the_rest(shape):
    wall_thickness = 0.08
    boxes = shape.socket_boxes(wall_thickness)
    grid = np.linspace(-0.03, 0.03, 601)  # 0.1 mm apart
    x, y = np.meshgrid(grid, grid)
    opening = shape.in_opening(x, y)
    assert opening.sum() > 1000
    # no box reaches into the opening (up to the bore polygon's sagitta, 17 um at its 8 mm radius)
    assert not np.any(_covered(boxes, x, y, margin=20e-6) & opening)
    # every other point is solid (away from the opening's edge, where points are neither)
    edge = shape.in_opening(x + 0.15e-3, y) | shape.in_opening(x - 0.15e-3, y) | shape.in_opening(x, y + 0.15e-3) \
        | shape.in_opening(x, y - 0.15e-3)
    assert np.all(_covered(boxes, x, y, margin=-1e-9)[~edge])


def test_bad_connector_dimensions_and_keywords():
    with pytest.raises(ValueError, match="slot_depth"):
        WaterproofShape(key_height=2e-3)
    with pytest.raises(ValueError, match="latch"):
        EthernetShape(latch_width=11.5e-3)
    with pytest.raises(ValueError, match="key_width"):
        WaterproofShape(key_width=-1e-3)
    with pytest.raises(ValueError, match="ring_thickness"):
        WaterproofShape(ring_thickness=1e-3)
    with pytest.raises(ValueError, match="hole_size"):
        gym.make("PegWaterproof-v0", hole_size=0.02)
    with pytest.raises(ValueError, match="clearance"):
        gym.make("PegEthernet-v0", clearance=-1e-4)
    with pytest.raises(ValueError, match="unknown shape"):
        gym.make("PegSquare-v0", shape="rj45")
    # a custom connector passes as the shape; the clearance keyword sets its body's
    env = gym.make("PegWaterproof-v0", shape=WaterproofShape(key_width=1.5e-3), clearance=0.3e-3)
    assert (env.unwrapped.peg_shape.key_width, env.unwrapped.peg_shape.clearance) == (1.5e-3, 0.3e-3)
    env.close()


@pytest.mark.parametrize("shape", ["round_tight", "waterproof", "ethernet"])
def test_the_twin_serves_the_new_tasks(shape):
    from peg_envs.robots.server_cli import load_robot, parse_args
    from peg_envs.robots.twin import make_twin

    task = {"round_tight": "RoundTight", "waterproof": "Waterproof", "ethernet": "Ethernet"}[shape]
    env = gym.make(f"Peg{task}-v0")
    args = parse_args(["--robot", "mujoco", "--robot-arg", f"shape={shape}"])
    twin = load_robot(args.robot, dict(args.robot_arg))
    assert twin.robot.scene.xml == env.unwrapped.robot.scene.xml
    twin.close()
    gap_twin = make_twin(shape, reality_gap="default")
    assert type(gap_twin.robot.shape) is type(env.unwrapped.peg_shape)
    gap_twin.close()
    env.close()

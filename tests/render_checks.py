"""Frames during primitives: how many, at which robot times, through Gymnasium's RecordVideo; the hole's drawn walls.

Run by tests/test_rendering.py in a pytest subprocess with ``MUJOCO_GL=egl``: mujoco picks its OpenGL backend
when it is first imported, which in the main test session has happened long before (FACTS.md: egl works here).
"""

from __future__ import annotations

import itertools
import math
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import peg_envs  # noqa: F401

N = 10  # render_every in these tests: fewer frames, same logic
SMALL = {"width": 64, "height": 48}
# free translations of the full 25 mm (about 170 control periods each, with the stop): many frames per step
FREE_X = (0, np.array([1, 0, 0, 5, 0, 0, 0, 0, 0], dtype=np.float32))
FREE_BACK = (0, np.array([-1, 0, 0, 5, 0, 0, 0, 0, 0], dtype=np.float32))
DOWN = (2, np.array([0, 0, 0, 0, 0, 0, 0, 0, 1.0], dtype=np.float32))  # an insertion that stops on contact (1 N)
ACTIONS = (FREE_X, DOWN, FREE_BACK)


@pytest.fixture(scope="module", autouse=True)
def _renderer_available():
    try:
        env = gym.make("PegSquare-v0", render_mode="rgb_array", **SMALL)
        env.reset(seed=0)
        env.render()
        env.close()
    except Exception as err:  # no OpenGL backend on this machine
        pytest.skip(f"no offscreen renderer: {err}")


def _periods(env) -> int:
    robot = env.unwrapped.robot
    return round(robot.data.time / robot.control_period)


def test_render_fps_is_robot_time():
    env = gym.make("PegSquare-v0", render_mode="rgb_array_list", render_every=N)
    assert env.metadata["render_fps"] == pytest.approx(1.0 / (N * 0.03))
    env = gym.make("PegSquare-v0", render_mode="rgb_array_list", render_every=3,
                   robot_kwargs={"control_period": 0.02, "timestep": 0.005})
    assert env.metadata["render_fps"] == pytest.approx(1.0 / (3 * 0.02))
    assert gym.make("PegSquare-v0").metadata["render_fps"] == pytest.approx(1.0 / (5 * 0.03))  # the default


def test_frames_are_taken_every_n_control_periods_during_a_primitive():
    env = gym.make("PegSquare-v0", render_mode="rgb_array_list", render_every=N, **SMALL)
    env.reset(seed=0)
    frames = env.render()
    assert len(frames) == 1 and frames[0].shape == (48, 64, 3)  # the start
    p0 = _periods(env)
    for action in ACTIONS:
        before = _periods(env)
        info = env.step(action)[4]
        frames = env.render()
        after = _periods(env)
        # every multiple of N periods since the reset that this step passed is one frame
        assert len(frames) == (after - p0) // N - (before - p0) // N, info
        if action is FREE_X:
            assert info["exit_reason"] == "travel" and len(frames) >= math.floor(info["duration"] / (N * 0.03))
            assert len(frames) > 10
            # the peg moves between frames: they are not one picture repeated
            assert sum(not np.array_equal(a, b) for a, b in itertools.pairwise(frames)) >= len(frames) // 2
    assert env.render() == []  # handed out once


def test_validation():
    with pytest.raises(ValueError, match="render_every"):
        gym.make("PegSquare-v0", render_mode="rgb_array", render_every=0)
    with pytest.raises(ValueError, match="frame_per_step needs"):
        gym.make("PegSquare-v0", frame_per_step=True)
    with pytest.raises(ValueError, match="not supported by PegVelocityEnv"):
        gym.make("PegSquareVelocity-v0", render_mode="rgb_array", frame_per_step=True)


def test_frame_per_step_replays_the_frames_and_leaves_the_episode_unchanged():
    plain = gym.make("PegSquare-v0")
    listed = gym.make("PegSquare-v0", render_mode="rgb_array_list", render_every=N, **SMALL)
    video = gym.make("PegSquare-v0", render_mode="rgb_array", frame_per_step=True, render_every=N, **SMALL)
    obs_plain, _ = plain.reset(seed=3)
    listed.reset(seed=3)
    obs_video, _ = video.reset(seed=3)
    assert np.array_equal(obs_plain, obs_video)
    assert np.array_equal(video.render(), listed.render()[0])
    for action in ACTIONS:
        expected = plain.step(action)
        listed.step(action)
        frames = listed.render()
        previous_obs, shown, given = obs_video, [], action
        while True:
            obs_video, reward, terminated, truncated, info = video.step(given)
            given = FREE_BACK  # a replay step ignores its action
            shown.append(video.render())
            if not info.get("frame_replay"):
                break
            assert np.array_equal(obs_video, previous_obs) and reward == 0.0 and not (terminated or truncated)
        # the primitive's own step, bit for bit the env's without rendering, comes with its last frame
        assert np.array_equal(obs_video, expected[0]) and reward == expected[1]
        assert (terminated, truncated) == expected[2:4] and info.keys() == expected[4].keys()
        assert all(np.array_equal(info[key], expected[4][key]) for key in info)
        assert len(shown) == max(len(frames), 1)
        assert all(np.array_equal(a, b) for a, b in zip(shown, frames))


def test_record_video_gets_every_frame(tmp_path):
    imageio = pytest.importorskip("imageio.v2")
    pytest.importorskip("moviepy")
    env = gym.make("PegSquare-v0", render_mode="rgb_array", frame_per_step=True, render_every=N, max_primitives=2,
                   **SMALL)
    env = gym.wrappers.RecordVideo(env, str(tmp_path), episode_trigger=lambda e: e == 0, disable_logger=True)
    env.reset(seed=0)
    p0 = _periods(env)
    steps, done = 0, False
    while not done:
        _, _, terminated, truncated, info = env.step(FREE_X if steps == 0 else FREE_BACK)
        steps += 1
        done = terminated or truncated
    expected = 1 + (_periods(env) - p0) // N  # the start, then one per N periods of robot time
    assert info["n_primitives"] == 2 and steps == expected - 1
    env.close()
    (video,) = tmp_path.glob("*.mp4")
    reader = imageio.get_reader(video)
    assert reader.count_frames() == expected
    assert reader.get_meta_data()["fps"] == pytest.approx(1.0 / (N * 0.03), rel=0.02)


def test_drawn_walls_have_no_coplanar_faces_and_the_contact_walls_are_hidden():
    for env_id in ("PegSquare-v0", "PegTriangle-v0", "PegRound-v0"):
        model = gym.make(env_id).unwrapped.robot.model
        names = [model.geom(i).name for i in range(model.ngeom)]
        walls = [i for i, n in enumerate(names) if n.startswith("wall") and not n.endswith("_visual")]
        visuals = [i for i, n in enumerate(names) if n.endswith("_visual")]
        assert len(walls) == len(visuals) > 0
        assert all(model.geom_group[i] == 3 and model.geom_contype[i] != 0 for i in walls)
        assert all(model.geom_group[i] == 0 and model.geom_contype[i] == 0 and model.geom_conaffinity[i] == 0
                   for i in visuals)
        tops = [model.geom_pos[i][2] + model.geom_size[i][2] for i in visuals]
        outers = [np.hypot(*model.geom_pos[i][:2]) + model.geom_size[i][0] for i in visuals]
        assert len(set(np.round(tops, 9))) == len(tops) and len(set(np.round(outers, 9))) == len(outers)
        assert min(tops) > 1e-5 and max(tops) <= 0.5e-3 + 1e-9  # above the contact tops (z = 0), below a pixel


def test_rl_zoo_record_video_with_frame_per_step(tmp_path):
    """RL Zoo's record_video (SB3's VecVideoRecorder) on a tiny zoo-trained model: an mp4 of -n frames in robot time."""
    imageio = pytest.importorskip("imageio.v2")
    from zoo_cli import TINY, run_zoo, subprocess_env

    run_zoo("train", "--algo", "tsmpdqn", "--env", "PegSquare-v0", "-f", "logs", *TINY, cwd=tmp_path)
    # RL Zoo 2.9's rl_zoo3 command has no record_video sub-command; the module does it
    result = subprocess.run(
        [sys.executable, "-m", "rl_zoo3.record_video", "--algo", "tsmpdqn", "--env", "PegSquare-v0", "-f", "logs",
         "-n", "40", "-o", "videos", "--env-kwargs", "frame_per_step:True", f"render_every:{N}", "width:64",
         "height:48"],
        cwd=tmp_path, env={**subprocess_env(), "MUJOCO_GL": "egl"}, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    (video,) = (tmp_path / "videos").glob("*.mp4")
    reader = imageio.get_reader(video)
    assert abs(reader.count_frames() - 40) <= 1  # one frame per step: VecVideoRecorder stops after -n
    assert reader.get_meta_data()["fps"] == pytest.approx(1.0 / (N * 0.03), rel=0.02)

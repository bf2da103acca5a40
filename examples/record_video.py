"""Record a video of a trained policy on PegSquare-v0, with frames during each primitive, in robot time.

The peg envs take a frame every ``render_every`` robot control periods while a primitive runs (default 5 x 30 ms:
150 ms of robot time per frame), and ``metadata["render_fps"]`` = 1 / (render_every x control period), so a
video plays at the robot's speed. Two ways to get the frames:

* Gymnasium's ``RecordVideo`` (an mp4, through moviepy: ``pip install "sb3-hybrid[video]"``). It keeps one frame
  per env step, so the env is made with ``frame_per_step=True``: the primitive runs on the step that receives
  it, and it and the following steps (which ignore their action) hand out its frames one by one; the step with
  the last frame returns the primitive's real observation, reward and termination.
* ``render_mode="rgb_array_list"``: ``env.render()`` returns every frame taken since the last call; here they
  are written as a GIF with imageio (played ``--speedup`` times faster than the robot).

The same from RL Zoo, for a model trained with ``rl_zoo3 train`` (frames per step through ``--env-kwargs``; RL Zoo
2.9's ``rl_zoo3`` command has no ``record_video``, its module does; ``-n`` counts frames)::

    MUJOCO_GL=egl python -m rl_zoo3.record_video --algo tsmpdqn --env PegSquare-v0 -f logs -n 300 \\
        --env-kwargs frame_per_step:True render_every:5

Rendering is offscreen; this script sets ``MUJOCO_GL=egl`` unless you chose a backend yourself.

Usage::

    python examples/record_video.py --model tsmpdqn_peg_square.zip --seed 3 --out videos/
    python examples/record_video.py --model tsmpdqn_peg_square.zip --seed 3 --gif insertion.gif --speedup 4
    python examples/record_video.py --quick     # a 100-primitive model, one 2-primitive episode (seconds)
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported: headless OpenGL (glfw needs a display)

import argparse
import tempfile
from pathlib import Path

import gymnasium as gym
from gymnasium.wrappers import RecordVideo

import peg_envs  # noqa: F401  (registers PegSquare-v0)
from sb3_hybrid import TSMPDQN

ENV_ID = "PegSquare-v0"


def record_mp4(model: TSMPDQN, folder: Path, seed: int, env_kwargs: dict) -> Path:
    """One episode through Gymnasium's RecordVideo; return the mp4's path."""
    env = gym.make(ENV_ID, render_mode="rgb_array", frame_per_step=True, **env_kwargs)
    env = RecordVideo(env, str(folder), name_prefix=f"peg-square-seed{seed}", episode_trigger=lambda e: e == 0)
    obs, _ = env.reset(seed=seed)
    done, frames, info = False, 1, {}  # RecordVideo takes the start frame at reset, then one per step
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)  # replay steps ignore the action
        frames += 1
        done = terminated or truncated
    env.close()  # writes the video
    print(f"seed {seed}: success {info['is_success']} after {info['n_primitives']} primitives, {frames} frames "
          f"at {env.metadata['render_fps']:.2f} fps (robot time)")
    return next(folder.glob(f"peg-square-seed{seed}*.mp4"))


def record_gif(model: TSMPDQN, path: Path, seed: int, speedup: float, env_kwargs: dict) -> None:
    """One episode rendered as a frame list, written as a GIF played ``speedup`` times faster than the robot."""
    import imageio.v2 as imageio

    env = gym.make(ENV_ID, render_mode="rgb_array_list", **env_kwargs)
    obs, _ = env.reset(seed=seed)
    frames, done, info = env.render(), False, {}
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        frames += env.render()  # every frame taken during this primitive
        done = terminated or truncated
    frames += [frames[-1]] * 8  # hold the last picture a moment before the GIF loops
    fps = env.metadata["render_fps"] * speedup
    imageio.mimsave(path, frames, duration=1000.0 / fps, loop=0)  # duration per frame, in ms
    env.close()
    print(f"seed {seed}: success {info['is_success']} after {info['n_primitives']} primitives; {len(frames)} frames "
          f"at {fps:.1f} fps ({speedup:g}x robot time) -> {path} ({path.stat().st_size // 1024} KiB)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", help="a TS-MP-DQN model trained on PegSquare-v0 (.zip)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the recorded episode")
    parser.add_argument("--out", default="videos", help="folder of the RecordVideo mp4")
    parser.add_argument("--gif", help="write a GIF here instead of an mp4")
    parser.add_argument("--speedup", type=float, default=4.0, help="GIF playback speed / robot speed")
    parser.add_argument("--render-every", type=int, default=5, help="control periods (30 ms) per frame")
    parser.add_argument("--width", type=int, default=320, help="frame width (px)")
    parser.add_argument("--height", type=int, default=240, help="frame height (px)")
    parser.add_argument("--quick", action="store_true", help="a tiny model, a 2-primitive episode, coarse frames")
    args = parser.parse_args()
    env_kwargs = {"render_every": args.render_every, "width": args.width, "height": args.height}
    if args.quick:
        model = TSMPDQN("MlpPolicy", gym.make(ENV_ID), seed=0, learning_starts=50).learn(100)
        env_kwargs.update(max_primitives=2, render_every=20, width=96, height=72)
    elif args.model:
        model = TSMPDQN.load(args.model)
    else:
        parser.error("give --model (a trained model) or --quick")
    if args.gif:
        record_gif(model, Path(args.gif), args.seed, args.speedup, env_kwargs)
    else:
        folder = Path(tempfile.mkdtemp()) / "videos" if args.quick else Path(args.out)
        print(f"wrote {record_mp4(model, folder, args.seed, env_kwargs)}")


if __name__ == "__main__":
    main()

"""Sim to real: run a model trained in simulation on ``PegReal-v0``, against ``peg-robot-server`` serving the
MuJoCo digital twin, with the server's safety limits on.

The route is the one a physical arm takes (docs/guide/real_robot.md)::

    policy -> PegReal-v0 -> PrimitiveController -> RemoteRobot ==TCP==> peg-robot-server -> SafetyRobot -> twin

Only the server's ``--robot`` differs on a real cell (your driver instead of ``mujoco``). The server is started
here as a subprocess on 127.0.0.1 with a random token, passed through ``PEG_ROBOT_TOKEN`` (an argument would show
in the process list), and with the safety layer on: a force or torque limit, or the tool leaving the workspace
box, stops the robot and latches a fault (the episode then ends with ``exit_reason == "fault"``). The twin is told
where its simulated hole truly is at each reset (``reset_hook=configure_twin``), so each seed runs the same
episode as ``PegSquare-v0`` with that seed.

Usage::

    python examples/sim_to_real.py --model tsmpdqn_peg_square.zip   # e.g. saved by examples/train_peg_square.py
    python examples/sim_to_real.py --quick     # trains a 200-primitive model first, runs 1 episode (seconds)
"""

from __future__ import annotations

import argparse
import os
import secrets
import subprocess
import sys
import tempfile
from pathlib import Path

import gymnasium as gym

import peg_envs  # noqa: F401  (registers PegReal-v0 and the sim ids)
from peg_envs.real import configure_twin
from sb3_hybrid import TSMPDQN

# The server's safety layer (SafetyRobot): far above the primitives' f_lim (at most 5 N), below the env's own
# 30 N safety stop, and a box of +-70 mm around the hole, from 30 mm below its top (its bottom is 20 mm down)
# to 100 mm above it (the start is 30 mm up).
SAFETY = ("--max-force", "20", "--max-torque", "2", "--workspace", "-0.07,-0.07,-0.03,0.07,0.07,0.1")


def start_server(token: str) -> tuple[subprocess.Popen, str]:
    """Start ``peg-robot-server --robot mujoco`` on a free loopback port; return the process and "host:port"."""
    process = subprocess.Popen(
        [sys.executable, "-m", "peg_envs.robots.server", "--robot", "mujoco", "--robot-arg", "shape=square",
         "--host", "127.0.0.1", "--port", "0", *SAFETY],
        stdout=subprocess.PIPE, text=True, env={**os.environ, "PEG_ROBOT_TOKEN": token},
    )
    assert process.stdout is not None
    line = process.stdout.readline()  # "peg-robot-server: serving DigitalTwin on 127.0.0.1:PORT (protocol 1)"
    if " on " not in line:
        process.kill()
        sys.exit(f"peg-robot-server did not start: {line!r}")
    return process, line.rsplit(" on ", 1)[1].split()[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", help="a TS-MP-DQN model trained on PegSquare-v0 (.zip)")
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    parser.add_argument("--quick", action="store_true", help="train a tiny model here, run one episode")
    args = parser.parse_args()
    if args.quick:
        model_path = Path(tempfile.mkdtemp()) / "tiny.zip"
        TSMPDQN("MlpPolicy", gym.make("PegSquare-v0"), seed=0, learning_starts=50).learn(200).save(model_path)
        args.episodes = 1
    elif args.model:
        model_path = Path(args.model)
    else:
        parser.error("give --model (a model trained in simulation) or --quick")
    model = TSMPDQN.load(model_path)  # no env: the real env is made below, the model only predicts

    token = secrets.token_hex(16)
    server, address = start_server(token)
    print(f"peg-robot-server (digital twin, safety limits on) at {address}")
    try:
        env = gym.make("PegReal-v0", robot=address, token=token, max_primitives=20, reset_hook=configure_twin)
        successes = 0
        for episode in range(args.episodes):
            obs, _ = env.reset(seed=args.seed + episode)
            done, exits = False, []
            while not done:
                action, _ = model.predict(obs, deterministic=True)
                obs, _, terminated, truncated, info = env.step(action)
                exits.append(f"{info['primitive']}:{info['exit_reason']}")
                done = terminated or truncated
            successes += bool(info["is_success"])
            print(f"episode {episode} (seed {args.seed + episode}): success {info['is_success']}, "
                  f"{len(exits)} primitives: {' '.join(exits)}")
        print(f"PegReal-v0 on the twin: {successes}/{args.episodes} inserted")
        env.close()
    finally:
        server.terminate()
        server.wait(timeout=10)


if __name__ == "__main__":
    main()

"""End to end: train TS-MP-DQN on PegSquare-v0 with the shipped hyperparams file, then evaluate it.

Prints one JSON line: wall time of ``learn`` (s), primitives per second, and the deterministic success rate on
100 evaluation episodes (seeds 10,000-10,099, never used in training). Run it from two source trees to compare
code versions on the same machine (``PYTHONPATH=<other checkout> python benchmarks/train_speed.py``), at the same
time or one after the other, and read the ratio of the two wall times.

Two cores for one run: ``--n-envs 2`` steps two envs in two processes (SubprocVecEnv) while the learner waits;
``--gradient-steps`` sets the gradient steps per vectorised step (default: as many as primitives collected, so
that the updates per primitive stay those of the one-env run).

``--overlap thread process`` (either or both) first runs the plain loop, then the same run with
``overlap_env_steps=True`` in each way (``thread``: a DummyVecEnv stepped by a background thread; ``process``: a
SubprocVecEnv), and prints one JSON line per run and a last one with each run's speed-up over the plain one. Every
line also splits a primitive's time: ``env_ms`` (the env's own ``step``, timed where it runs) and ``train_ms``
(``model.train``, timed in the learner); overlapped, the two overlap and each includes its waits for the GIL.

``--split`` also times the robot's ``mj_step`` calls (``mj_step_ms``: the physics in a primitive's env time).
``--cpu-clock`` takes ``env_ms`` and ``train_ms`` in the thread's CPU time instead of wall time (plain runs).
``--against TREE`` compares two source trees on one core without either's numbers drifting apart with the
machine's speed: it runs this script twice, as two processes (this tree's code, and ``TREE``'s through
``PYTHONPATH``), and lets only one of them run at a time, switching every ``--slice`` seconds (SIGSTOP /
SIGCONT), so that both meet the same machine over the same minutes; it prints both lines and the ratio of their
CPU times in ``learn`` (``cpu_s``; a stopped process uses none, so its wall time is not the measure here). Both
train from this tree's hyperparams file (``--hyperparams`` to choose another), so that only the code differs.
``robot_s_per_primitive`` is the robot time a primitive ran: the env's time per primitive follows the policy.

    python benchmarks/train_speed.py [--primitives 30000] [--seed 0] [--n-envs 1] [--threads 1] [--overlap thread process]
    python benchmarks/train_speed.py --against <other checkout> [--slice 5] [--primitives 30000] [--seed 0]
"""

from __future__ import annotations

import argparse
import importlib.util
import inspect
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
import yaml
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

import peg_envs.robots.mujoco_robot  # also registers the ids
import sb3_hybrid
from sb3_hybrid import TSMPDQN


def _load_sibling(name: str) -> ModuleType:
    """A script beside this one, loaded from its file. Not through sys.path: the code this script times comes from
    PYTHONPATH or the install (``--against`` runs it against another checkout), and a source tree put first on the
    path would shadow it."""
    spec = importlib.util.spec_from_file_location(f"_benchmarks_{name}", Path(__file__).with_name(f"{name}.py"))
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


TimedMujoco = _load_sibling("env_throughput").TimedMujoco

ENV_ID = "PegSquare-v0"
#: the clock of the env and train splits: wall time, or this thread's CPU time (``--cpu-clock``, which ``--against``
#: gives its runs: a stopped process's wall clock goes on)
clock = time.perf_counter
EVAL_SEEDS = range(10_000, 10_100)


def shipped_hyperparams(env_id: str, path: Path | None = None) -> tuple[dict[str, Any], dict[str, Any]]:
    """The algorithm keywords and env kwargs for ``env_id`` of a hyperparams file (by default the imported tree's
    ``hyperparams/tsmpdqn.yml``); keywords the imported TSMPDQN does not take are left out."""
    path = path or Path(sb3_hybrid.__file__).parent.parent / "hyperparams" / "tsmpdqn.yml"
    entry = dict(yaml.safe_load(path.read_text())[env_id])
    env_kwargs = entry.pop("env_kwargs", {})
    accepted = inspect.signature(TSMPDQN.__init__).parameters
    return {k: v for k, v in entry.items() if k in accepted and k not in ("policy", "env")}, env_kwargs


def success_rate(model: TSMPDQN, env_kwargs: dict[str, Any]) -> float:
    env = gym.make(ENV_ID, **env_kwargs)
    successes = 0
    for seed in EVAL_SEEDS:
        obs, _ = env.reset(seed=seed)
        done = False
        info: dict[str, Any] = {}
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        successes += bool(info.get("is_success", False))
    return successes / len(EVAL_SEEDS)


class StepTimer(gym.Wrapper):
    """Times the env's own ``step`` where it runs (in a SubprocVecEnv's worker too) and hands the time on in info."""

    def step(self, action: Any) -> Any:
        start = clock()
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["env_step_s"] = clock() - start
        return obs, reward, terminated, truncated, info


class EnvTime(BaseCallback):
    """Sums ``info["env_step_s"]`` and the robot time the primitives took (``info["duration"]``) over the run."""

    def __init__(self) -> None:
        super().__init__()
        self.total = 0.0
        self.robot_time = 0.0

    def _on_step(self) -> bool:
        self.total += sum(info.get("env_step_s", 0.0) for info in self.locals["infos"])
        self.robot_time += sum(info.get("duration", 0.0) for info in self.locals["infos"])
        return True


def run(args: argparse.Namespace, overlap: str | None) -> dict[str, Any]:
    """One training run and its evaluation; ``overlap``: ``None`` (the plain loop), ``"thread"`` or ``"process"``."""
    kwargs, env_kwargs = shipped_hyperparams(ENV_ID, args.hyperparams)
    subprocesses = overlap == "process" or (overlap is None and args.n_envs > 1)
    vec_cls = SubprocVecEnv if subprocesses else DummyVecEnv
    env = make_vec_env(
        ENV_ID, n_envs=args.n_envs, seed=args.seed, env_kwargs=env_kwargs, vec_env_cls=vec_cls, wrapper_class=StepTimer
    )
    # Passed only when asked for, so that the script also runs older trees (PYTHONPATH=<0.1.0 checkout>).
    if overlap is not None:
        kwargs["overlap_env_steps"] = True
    model = TSMPDQN("MlpPolicy", env, seed=args.seed, gradient_steps=args.gradient_steps, **kwargs)
    train_time = [0.0]
    train = model.train

    def timed_train(gradient_steps: int, batch_size: int = 128) -> None:
        start = clock()
        train(gradient_steps, batch_size)
        train_time[0] += clock() - start

    model.train = timed_train  # type: ignore[method-assign]
    timed_mujoco = TimedMujoco(clock)
    if args.split:  # the robot's mujoco module, with its mj_step calls timed
        peg_envs.robots.mujoco_robot.mujoco = timed_mujoco  # type: ignore[assignment]
    env_time = EnvTime()
    start, cpu_start = time.perf_counter(), time.process_time()
    model.learn(args.primitives, callback=env_time)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    physics = timed_mujoco.step_seconds  # before the evaluation steps the env too
    env.close()
    rate = success_rate(model, env_kwargs)
    return {
        "source": str(Path(sb3_hybrid.__file__).parent.parent),
        "overlap": overlap,
        "vec_env": vec_cls.__name__,
        "primitives": args.primitives,
        "seed": args.seed,
        "n_envs": args.n_envs,
        "gradient_steps": args.gradient_steps,
        "threads": args.threads,
        "wall_s": round(wall, 1),
        # this process's CPU time in learn (its threads too, not SubprocVecEnv workers): what --against compares
        "cpu_s": round(cpu, 1),
        "primitives_per_s": round(args.primitives / wall, 1),
        "hyperparams": str(args.hyperparams or "the tree's own"),
        "env_ms": round(1e3 * env_time.total / model.num_timesteps, 3),
        # the physics a primitive ran (robot time, s): a policy that pushes longer makes every env step longer
        "robot_s_per_primitive": round(env_time.robot_time / model.num_timesteps, 4),
        "train_ms": round(1e3 * train_time[0] / model.num_timesteps, 3),
        **({"mj_step_ms": round(1e3 * physics / model.num_timesteps, 3)} if args.split else {}),
        "gradient_steps_done": int(model._n_updates),
        "success_rate_100": rate,
        "numpy": np.__version__,
    }


def run_against(args: argparse.Namespace) -> None:
    """Run this script for this tree and for ``args.against`` as two processes, one at a time in turns of
    ``args.slice`` seconds, and print both results and the ratio of their CPU times in ``learn``."""
    here = Path(sb3_hybrid.__file__).parent.parent
    trees = {"this": here, "against": Path(args.against).resolve()}
    # Both trees train from one file (this tree's unless --hyperparams), so that only the code differs.
    default_yml = here / "hyperparams" / "tsmpdqn.yml"
    command = [sys.executable, str(Path(__file__).resolve()), "--primitives", str(args.primitives), "--seed", str(args.seed),
               "--threads", str(args.threads), "--cpu-clock", "--hyperparams", str(args.hyperparams or default_yml)]
    command += ["--split"] if args.split else []
    processes = {}
    for name, tree in trees.items():
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tree), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)}
        processes[name] = subprocess.Popen(command, cwd=tree, env=env, stdout=subprocess.PIPE, text=True)
        if name != "this":
            processes[name].send_signal(signal.SIGSTOP)
    order, turn = list(processes), 0
    try:
        while any(p.poll() is None for p in processes.values()):
            running = processes[order[turn % 2]]
            waiting = processes[order[(turn + 1) % 2]]
            if running.poll() is None:
                running.send_signal(signal.SIGCONT)
                try:
                    running.wait(timeout=args.slice)
                except subprocess.TimeoutExpired:
                    running.send_signal(signal.SIGSTOP)
            if waiting.poll() is None:
                turn += 1
    finally:
        for p in processes.values():
            if p.poll() is None:
                p.send_signal(signal.SIGCONT)
                p.kill()
    results = {}
    for name, p in processes.items():
        out = p.stdout.read() if p.stdout else ""
        if p.returncode != 0:
            raise SystemExit(f"the run of {trees[name]} failed (exit {p.returncode})")
        results[name] = json.loads(out.strip().splitlines()[-1])
        print(json.dumps(results[name]), flush=True)
    print(json.dumps({
        "cpu_s_ratio_against_over_this": round(results["against"]["cpu_s"] / results["this"]["cpu_s"], 3),
        "slice_s": args.slice,
        "success_rate_100": {name: r["success_rate_100"] for name, r in results.items()},
    }))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--primitives", type=int, default=30_000, help="training budget (primitives)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-envs", type=int, default=1, help="envs stepped in parallel processes (1: no VecEnv processes)")
    parser.add_argument("--gradient-steps", type=int, default=-1, help="per vectorised step; -1: one per primitive collected")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument(
        "--overlap",
        nargs="*",
        choices=("thread", "process"),
        default=[],
        help="also run overlap_env_steps=True this way (after a plain run) and print the speed-ups",
    )
    parser.add_argument("--against", help="another source tree: run both, one at a time in turns, and compare CPU times")
    parser.add_argument("--slice", type=float, default=5.0, help="with --against: seconds per turn")
    parser.add_argument("--hyperparams", type=Path, help="tsmpdqn hyperparams file (default: the imported tree's)")
    parser.add_argument("--split", action="store_true", help="also time the robot's mj_step calls (mj_step_ms; plain runs)")
    parser.add_argument("--cpu-clock", action="store_true", help="env_ms and train_ms in CPU time (plain runs only)")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    if args.cpu_clock or args.split:
        if args.overlap or args.n_envs != 1:
            parser.error("--cpu-clock and --split time plain one-env runs only (a thread's CPU time leaves out its waits)")
    if args.cpu_clock:
        global clock
        clock = time.thread_time
    if args.against:
        if args.overlap or args.n_envs != 1 or args.gradient_steps != -1:
            parser.error("--against compares plain one-env runs only")
        run_against(args)
        return

    if "overlap_env_steps" not in inspect.signature(TSMPDQN.__init__).parameters and args.overlap:
        parser.error("the TSMPDQN imported has no overlap_env_steps")
    plain = run(args, None)
    print(json.dumps(plain), flush=True)
    summary: dict[str, Any] = {}
    for mode in args.overlap:
        result = run(args, mode)
        print(json.dumps(result), flush=True)
        summary[mode] = {
            "speed_up": round(plain["wall_s"] / result["wall_s"], 3),
            "success_rate_100": result["success_rate_100"],
            "plain_success_rate_100": plain["success_rate_100"],
        }
    if summary:
        print(json.dumps({"overlap_vs_plain": summary}))


if __name__ == "__main__":
    main()

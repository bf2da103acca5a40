"""HPPO measured: Platform and PegSquare-v0 learning curves (against TS-MP-DQN on the peg), and HPPO's speed beside
SB3's PPO on the same networks.

Three parts, each writing CSV files under ``--out`` (default ``results/hppo_benchmark``) and printing a summary:

``platform``
    HPPO on Platform-v0 (PyPI package ``hybrid-platform``, module ``gym_platform``; ``pip install hybrid-platform
    numba``: its env imports numba without declaring it) through ``FlattenObservation``, its nested action space
    ``Tuple(Discrete(3), Tuple(Box(1), Box(1), Box(1)))`` taken as it is (no wrapper). Deterministic evaluation
    every ``--eval-every`` env steps; the published MP-DQN return is 0.987.
``peg``
    HPPO against TS-MP-DQN on PegSquare-v0 (20 primitives per episode), at equal env steps (each trained for
    ``--peg-steps`` primitives) and at equal wall time (each trained for ``--peg-seconds``; HPPO with ``--n-envs``
    envs in a SubprocVecEnv, TS-MP-DQN with one, as in the paper). Success rate and mean return of deterministic
    evaluations along the way, on the env's own reward. HPPO takes the ``PegSquare-v0`` entry of
    ``hyperparams/hppo.yml`` (its ``env_wrapper`` on the training envs only), TS-MP-DQN ``tsmpdqn.yml``'s values.
``speed``
    Env steps per second while collecting and gradient steps per second in ``train()`` of HPPO and of SB3's PPO with
    the same networks (2 x 64 Tanh actor and critic, a Box action of the same width) on a cheap random env with the
    peg envs' observation size; medians over ``--rounds`` alternating rounds.

Every run uses seeds ``--first-seed .. --first-seed + --seeds - 1`` (other first seeds write files of their own) and one
torch thread; ``--quick`` shrinks every budget to seconds (what CI
runs) and still writes every file. Learning curves are plotted to ``<part>_curves.png`` when matplotlib is installed.

Usage::

    python benchmarks/hppo_benchmark.py --quick
    python benchmarks/hppo_benchmark.py --parts platform --platform-steps 200000 --seeds 3
    python benchmarks/hppo_benchmark.py --parts peg --peg-steps 100000 --peg-seconds 1800 --seeds 3 --n-envs 4
    python benchmarks/hppo_benchmark.py --parts speed --rounds 10
    python benchmarks/hppo_benchmark.py --report   # redraw the figures from every seed's CSV in --out
"""

from __future__ import annotations

import argparse
import csv
import importlib
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
import yaml
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import SubprocVecEnv

from sb3_hybrid import HPPO, TSMPDQN

PEG_ENV_ID = "PegSquare-v0"
HPPO_YML = Path(__file__).resolve().parents[1] / "hyperparams" / "hppo.yml"
#: entries of an RL Zoo file that are not constructor arguments
ZOO_ONLY_KEYS = ("n_timesteps", "policy", "n_envs", "env_kwargs", "monitor_kwargs", "env_wrapper", "normalize")
PLATFORM_ENV_ID = "Platform-v0"
EVAL_SEED = 10_000
MP_DQN_PLATFORM_RETURN = 0.987  # Bester et al. (2019), mean of the published runs


def evaluate(model: Any, make_env: Callable[[], gym.Env], episodes: int) -> tuple[float, float]:
    """Mean return and success rate (``info["is_success"]``) of deterministic episodes on seeds ``EVAL_SEED + i``.

    :param model: the model to evaluate
    :param make_env: builds one evaluation env
    :param episodes: number of episodes
    """
    env = make_env()
    returns, successes = [], 0
    for i in range(episodes):
        obs, _ = env.reset(seed=EVAL_SEED + i)
        done, total, info = False, 0.0, dict[str, Any]()
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
        successes += bool(info.get("is_success", False))
    env.close()
    return float(np.mean(returns)), successes / episodes


class CurveCallback(BaseCallback):
    """Evaluates every ``every`` env steps (and at the end) and keeps rows ``(steps, seconds, return, success)``.

    :param make_env: builds one evaluation env
    :param every: env steps between evaluations
    :param episodes: evaluation episodes
    """

    def __init__(self, make_env: Callable[[], gym.Env], every: int, episodes: int):
        super().__init__()
        self.make_env, self.every, self.episodes = make_env, every, episodes
        self.rows: list[tuple[int, float, float, float]] = []
        self._next = 0
        self._start = time.perf_counter()
        self._eval_time = 0.0

    def _evaluate(self) -> None:
        tic = time.perf_counter()
        mean_return, success = evaluate(self.model, self.make_env, self.episodes)
        self._eval_time += time.perf_counter() - tic
        # Wall time of training only: the evaluations' own time is left out.
        self.rows.append((self.num_timesteps, time.perf_counter() - self._start - self._eval_time, mean_return, success))

    def _on_training_start(self) -> None:
        self._start = time.perf_counter()
        self._next = self.every

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next += self.every
            self._evaluate()
        return True

    def _on_training_end(self) -> None:
        if not self.rows or self.rows[-1][0] != self.num_timesteps:
            self._evaluate()

    def training_seconds(self) -> float:
        """Wall time since training started, without the evaluations."""
        return time.perf_counter() - self._start - self._eval_time


class WallTimeLimit(BaseCallback):
    """Stops training after ``seconds`` of training wall time (the evaluations of ``curve`` not counted).

    :param seconds: the budget
    :param curve: the run's curve callback, whose evaluation time is left out
    """

    def __init__(self, seconds: float, curve: CurveCallback):
        super().__init__()
        self.seconds, self.curve = seconds, curve

    def _on_step(self) -> bool:
        return self.curve.training_seconds() < self.seconds


def write_rows(path: Path, header: list[str], rows: list[tuple[Any, ...]]) -> None:
    """Write a CSV file with a header.

    :param path: the file
    :param header: column names
    :param rows: the rows
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as file:
        writer = csv.writer(file)
        writer.writerow(header)
        writer.writerows(rows)


def plot_curves(path: Path, rows: list[tuple[Any, ...]], x: int, y: int, xlabel: str, ylabel: str) -> None:
    """Plot one curve per (algorithm, setting, seed) of ``rows`` (columns 0-2 name the run), if matplotlib is there.

    :param path: the PNG file
    :param rows: CSV rows
    :param x: column of the x values
    :param y: column of the y values
    :param xlabel: x axis label
    :param ylabel: y axis label
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    runs: dict[tuple[Any, ...], list[tuple[float, float]]] = {}
    for row in rows:
        runs.setdefault(tuple(row[:3]), []).append((float(row[x]), float(row[y])))
    figure, axis = plt.subplots(figsize=(6, 4))
    for name, points in sorted(runs.items()):
        axis.plot(*zip(*points, strict=True), label=" ".join(str(n) for n in name))
    axis.set_xlabel(xlabel)
    axis.set_ylabel(ylabel)
    axis.legend(fontsize=7)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def plot_part(part: str, out: Path, rows: list[tuple[Any, ...]], suffix: str = "") -> None:
    """The learning-curve figures of one part (``platform`` or ``peg``) from its CSV rows, as ``<part>_curves*.png``."""
    if part == "platform":
        plot_curves(out / f"platform_curves{suffix}.png", rows, 3, 5, "env steps", "mean return")
        return
    steps, timed = [r for r in rows if "steps" in r[1]], [r for r in rows if "time" in r[1]]
    plot_curves(out / f"peg_curves_steps{suffix}.png", steps, 3, 6, "primitives", "success rate")
    plot_curves(out / f"peg_curves_time{suffix}.png", timed, 4, 6, "seconds", "success rate")


def report(out: Path) -> None:
    """Redraw each part's figures from every CSV of it in ``out`` (the default seeds' and each ``_seeds<a>-<b>`` run's),
    so that seeds run by separate commands share one figure."""
    for part in ("platform", "peg"):
        rows: list[tuple[Any, ...]] = []
        for path in sorted(out.glob(f"{part}*.csv")):
            with open(path, newline="") as file:
                rows += [tuple(row) for row in list(csv.reader(file))[1:]]
        if rows:
            plot_part(part, out, rows)


def _suffix(args: argparse.Namespace) -> str:
    """``""`` for the default seeds, else ``"_seeds<first>-<last>"``, so that runs on other seeds add files."""
    return "" if args.first_seed == 0 else f"_seeds{args.first_seed}-{args.first_seed + args.seeds - 1}"


# --- Platform -----------------------------------------------------------------------------------------------------


def make_platform() -> gym.Env:
    """Platform-v0 with its Tuple observation flattened (the step counter one-hot)."""
    import gym_platform  # noqa: F401  (registers Platform-v0)

    return gym.wrappers.FlattenObservation(gym.make(PLATFORM_ENV_ID))


def run_platform(args: argparse.Namespace, out: Path) -> None:
    try:
        import gym_platform  # noqa: F401
    except ImportError as error:
        print(f"platform: skipped, {error} (pip install hybrid-platform numba)")
        return
    rows = []
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        env = make_vec_env(make_platform, n_envs=args.n_envs, seed=seed)
        model = HPPO("MlpPolicy", env, n_steps=256, batch_size=256, learning_rate=3e-4, ent_coef=0.01, seed=seed)
        curve = CurveCallback(make_platform, args.eval_every, args.eval_episodes)
        model.learn(args.platform_steps, callback=curve)
        rows += [("hppo", f"{args.n_envs} envs", seed, *row) for row in curve.rows]
        print(f"platform: HPPO seed {seed}: return {curve.rows[-1][2]:.3f} after {curve.rows[-1][0]} steps "
              f"({curve.rows[-1][1]:.0f} s); MP-DQN published {MP_DQN_PLATFORM_RETURN}")  # fmt: skip
    header = ["algo", "setting", "seed", "env_steps", "seconds", "mean_return", "success_rate"]
    write_rows(out / f"platform{_suffix(args)}.csv", header, rows)
    plot_part("platform", out, rows, _suffix(args))
    finals = [r[5] for r in rows if r[3] == max(q[3] for q in rows if q[2] == r[2])]
    print(f"platform: HPPO final return {np.mean(finals):.3f} +- {np.std(finals):.3f} over {len(finals)} seeds")


# --- PegSquare-v0 -------------------------------------------------------------------------------------------------


def make_peg() -> gym.Env:
    """PegSquare-v0 with 20 primitives per episode (the hyperparameter files' horizon)."""
    import peg_envs  # noqa: F401  (registers the peg ids)

    return gym.make(PEG_ENV_ID, max_primitives=20)


def hppo_peg_settings() -> tuple[dict[str, Any], list[tuple[str, dict[str, Any]]]]:
    """HPPO's constructor arguments and the training env's wrappers (``env_wrapper``: class path, keywords) from the
    ``PegSquare-v0`` entry of ``hyperparams/hppo.yml``, read as RL Zoo reads them (``policy_kwargs`` a string)."""
    entry = yaml.safe_load(HPPO_YML.read_text())[PEG_ENV_ID]
    kwargs = {key: value for key, value in entry.items() if key not in ZOO_ONLY_KEYS}
    if isinstance(kwargs.get("policy_kwargs"), str):
        kwargs["policy_kwargs"] = eval(kwargs["policy_kwargs"], {"nn": th.nn, "dict": dict})  # as RL Zoo does
    specs = entry.get("env_wrapper", [])
    wrappers: list[tuple[str, dict[str, Any]]] = [next(iter(w.items())) if isinstance(w, dict) else (w, {}) for w in specs]
    return kwargs, wrappers


def make_wrapped(make_env: Callable[[], gym.Env], wrappers: list[tuple[str, dict[str, Any]]]) -> Callable[[], gym.Env]:
    """``make_env`` with ``wrappers`` (class paths and keywords) applied in order: the training env only, so that
    evaluations see the env's own reward."""

    def make() -> gym.Env:
        env = make_env()
        for path, kwargs in wrappers:
            module, name = path.rsplit(".", 1)
            env = getattr(importlib.import_module(module), name)(env, **(kwargs or {}))
        return env

    return make


def _peg_model(algo: str, seed: int, n_envs: int, quick: bool) -> Any:
    if algo == "tsmpdqn":
        env = make_vec_env(make_peg, n_envs=1, seed=seed)
        kwargs: dict[str, Any] = {"learning_starts": 50} if quick else {}
        return TSMPDQN("MlpPolicy", env, seed=seed, replay_buffer_kwargs={"handle_timeout_termination": False}, **kwargs)
    kwargs, wrappers = hppo_peg_settings()
    if quick:
        kwargs.update(n_steps=32, batch_size=32)
    vec_env_cls = SubprocVecEnv if n_envs > 1 else None
    env = make_vec_env(make_wrapped(make_peg, wrappers), n_envs=n_envs, seed=seed, vec_env_cls=vec_env_cls)
    return HPPO("MlpPolicy", env, seed=seed, **kwargs)


def run_peg(args: argparse.Namespace, out: Path) -> None:
    header = ["algo", "setting", "seed", "env_steps", "seconds", "mean_return", "success_rate"]
    rows = []
    for budget in ("equal_steps", "equal_time"):
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            for algo in ("tsmpdqn", "hppo"):
                n_envs = args.n_envs if (algo == "hppo" and budget == "equal_time") else 1
                model = _peg_model(algo, seed, n_envs, args.quick)
                curve = CurveCallback(make_peg, args.eval_every, args.eval_episodes)
                if budget == "equal_steps":
                    model.learn(args.peg_steps, callback=curve)
                else:
                    model.learn(10**9, callback=CallbackList([curve, WallTimeLimit(args.peg_seconds, curve)]))
                model.env.close()
                setting = f"{budget} {n_envs} envs"
                rows += [(algo, setting, seed, *row) for row in curve.rows]
                last = curve.rows[-1]
                print(f"peg: {algo:8s} {setting:16s} seed {seed}: {last[0]} primitives in {last[1]:.0f} s, "
                      f"success {last[3]:.2f}, return {last[2]:.1f}")  # fmt: skip
    write_rows(out / f"peg{_suffix(args)}.csv", header, rows)
    plot_part("peg", out, rows, _suffix(args))


# --- speed --------------------------------------------------------------------------------------------------------


class _RandomEnv(gym.Env):
    """Observation Box(18) (the peg envs' size), any action space, random observations, episodes of 20 steps.

    :param action_space: the action space
    """

    def __init__(self, action_space: spaces.Space):
        self.observation_space = spaces.Box(-1.0, 1.0, (18,), dtype=np.float32)
        self.action_space = action_space
        self.action_parameter_sizes = (4, 4, 1) if isinstance(action_space, spaces.Tuple) else None
        self._t = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self._t = 0
        return self.observation_space.sample(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        self._t += 1
        return self.observation_space.sample(), float(self.np_random.normal()), False, self._t >= 20, {}


def run_speed(args: argparse.Namespace, out: Path) -> None:
    hybrid = spaces.Tuple((spaces.Discrete(3), spaces.Box(-1.0, 1.0, (9,), dtype=np.float32)))
    box = spaces.Box(-1.0, 1.0, (9,), dtype=np.float32)
    n_steps, n_envs = (64, 2) if args.quick else (512, 4)
    common: dict[str, Any] = {"n_steps": n_steps, "batch_size": 64, "n_epochs": 4, "seed": 0}
    models: dict[str, Any] = {
        "hppo": HPPO("MlpPolicy", make_vec_env(lambda: _RandomEnv(hybrid), n_envs=n_envs), **common),
        "ppo": PPO("MlpPolicy", make_vec_env(lambda: _RandomEnv(box), n_envs=n_envs), **common),
    }
    for model in models.values():
        model.learn(n_steps * n_envs)  # warm-up: one rollout and one update
    collect: dict[str, list[float]] = {name: [] for name in models}
    train: dict[str, list[float]] = {name: [] for name in models}
    names = list(models)
    for round_ in range(args.rounds):
        for name in names[round_ % 2 :] + names[: round_ % 2]:
            model = models[name]
            callback = model._init_callback(None)  # type: ignore[attr-defined]
            tic = time.perf_counter()
            model.collect_rollouts(model.env, callback, model.rollout_buffer, n_steps)  # type: ignore[arg-type]
            collect[name].append(n_steps * n_envs / (time.perf_counter() - tic))
            n_gradient_steps = model.n_epochs * (n_steps * n_envs // model.batch_size)
            tic = time.perf_counter()
            model.train()
            train[name].append(n_gradient_steps / (time.perf_counter() - tic))
    rows = [(name, statistics.median(collect[name]), statistics.median(train[name])) for name in names]
    write_rows(out / "speed.csv", ["algo", "env_steps_per_s", "gradient_steps_per_s"], rows)
    for name, env_rate, grad_rate in rows:
        print(f"speed: {name:5s} {env_rate:8.0f} env steps/s (collecting, {n_envs} envs), {grad_rate:7.0f} gradient steps/s")
    print(f"speed: HPPO / PPO: {rows[0][1] / rows[1][1]:.2f}x env steps, {rows[0][2] / rows[1][2]:.2f}x gradient steps")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="tiny budgets, every file still written (seconds)")
    parser.add_argument("--report", action="store_true", help="only redraw the figures from every CSV in --out")
    parser.add_argument("--parts", nargs="+", choices=("platform", "peg", "speed"), default=["platform", "peg", "speed"])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--first-seed", type=int, default=0, help="seeds first-seed .. first-seed + seeds - 1")
    parser.add_argument("--n-envs", type=int, default=4, help="HPPO's envs (Platform, and the peg at equal wall time)")
    parser.add_argument("--platform-steps", type=int, default=200_000)
    parser.add_argument("--peg-steps", type=int, default=100_000, help="primitives per run at equal env steps")
    parser.add_argument("--peg-seconds", type=float, default=3600.0, help="training seconds per run at equal wall time")
    parser.add_argument("--eval-every", type=int, default=10_000, help="env steps between evaluations")
    parser.add_argument("--eval-episodes", type=int, default=20)
    parser.add_argument("--rounds", type=int, default=10, help="speed: alternating rounds")
    parser.add_argument("--out", type=Path, default=Path("results/hppo_benchmark"))
    args = parser.parse_args()
    if args.quick:
        args.seeds, args.n_envs, args.platform_steps, args.peg_steps, args.peg_seconds = 1, 2, 1024, 64, 3.0
        args.eval_every, args.eval_episodes, args.rounds = 512, 2, 2
    if args.report:
        report(args.out)
        return
    th.set_num_threads(1)
    runners = {"platform": run_platform, "peg": run_peg, "speed": run_speed}
    for part in args.parts:
        runners[part](args, args.out)


if __name__ == "__main__":
    main()

"""Reproduce the paper's simulation table and learning curves (issue 11) from one resumable command.

    python benchmarks/paper_table.py --dry-run            # the plan, what is done, the estimated time
    python benchmarks/paper_table.py --jobs 2             # train and evaluate every cell not yet done
    python benchmarks/paper_table.py --only method=tsmpdqn,horizon=20 --jobs 2
    python benchmarks/paper_table.py --report             # rewrite results/paper_table.md and the figure
    python benchmarks/paper_table.py --calibrate          # remeasure the time constants below
    python benchmarks/paper_table.py --reevaluate --only 'mpdqn_H20_seed0'   # rerun a committed model's trials

Cells. A *training cell* ``{method}_H{horizon}_seed{seed}`` trains one model on the square from scratch,
saves ``results/models/{cell}.zip`` and evaluates it with the deterministic policy on 100 seeded trials
of the square (strategy ``scratch``), the triangle and the pentagon (``direct``: the square policy
unchanged). A *fine-tune cell* ``{method}_H20_seed{seed}_ft_{shape}`` takes that H = 20 square model of
``tsmpdqn`` or ``mpdqn``, runs ``sb3_hybrid.fine_tune`` on the triangle or the pentagon (the paper's second
transfer strategy: the actor retrained against frozen Q-networks, then both fine-tuned), saves the model
and evaluates it on 100 trials of that shape (``fine_tune``).

Methods (every one reads its RL Zoo file from ``hyperparams/`` at run time, through RL Zoo's own
preprocessing, so a retuned file is picked up as it is): ``tsmpdqn``, ``mpdqn`` (``PegSquare-v0``),
``discrete`` (SB3 DQN, ``PegSquareDiscrete-v0``), ``continuous`` (SB3 SAC, ``PegSquareVelocity-v0``, at
H = 20 only, as in the paper), and the extra ``tsmpdqn_scaled`` (TS-MP-DQN with the smoothing sigma decayed
over ``budget / horizon`` episodes instead of the file's 10,000; H = 20; only run when ``--only`` names it).

``--only`` takes one or more terms (repeat the flag or separate terms by spaces); a cell runs if any term
matches it. A term is either ``key=value[,key=value...]`` (all must match; values are globs) with keys
``method``, ``horizon``, ``seed``, ``strategy`` (``scratch`` or ``fine_tune``) and ``target`` (the
fine-tune shape; ``square`` for training cells), or a glob over cell names (``'tsmpdqn_H20_*'``). Extra
methods (``tsmpdqn_scaled``) are selected only by a term that names them literally
(``method=tsmpdqn_scaled`` or ``'tsmpdqn_scaled_*'``), so ``--only horizon=20`` means the paper's table.

Resumability: a cell is done when its rows are in ``results/paper_table.csv``; a rerun skips it. Models
and CSVs are written to a temporary name and renamed, so an interrupted run leaves no partial row and no
corrupt model; a cell interrupted half way is simply trained again. See docs/paper_table.md.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import dataclasses
import fcntl
import fnmatch
import io
import os
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parent.parent
DEFAULT_RESULTS = REPO / "results"

SHAPES = ("square", "triangle", "pentagon")
SEEDS = (0, 1, 2, 3, 4)
#: learning-curve episodes reset with seeds CURVE_SEED_BASE + i, final trials with EVAL_SEED_BASE + i: fixed
#: integers disjoint from each other and from the training seeds 0-4 (a training env is seeded once with the
#: run's seed and then draws its episodes from that stream)
CURVE_SEED_BASE = 10_000
EVAL_SEED_BASE = 20_000
TRANSFER_HORIZON = 20

TABLE_COLUMNS = ("method", "horizon", "seed", "train_env", "eval_env", "strategy", "trials", "success_rate",
                 "mean_primitives", "train_primitives", "wall_s")
CURVE_COLUMNS = ("method", "horizon", "seed", "train_primitives", "primitive_equivalent", "robot_time",
                 "success_rate")
ROW_KEY = ("method", "horizon", "seed", "train_env", "eval_env", "strategy")

# --- Time constants, measured on this project's 2-core machine with one torch thread per run ---------------
# Measured with `python benchmarks/paper_table.py --calibrate` (see calibrate()) on 2026-12-12, load average
# 1.0 at the start and 6.5 at the end (other developers' jobs on the same 2 cores): TRAIN is seconds of wall
# time per 1000 training env steps (primitives; 0.3 s velocity steps for `continuous`) after learning starts,
# at H = 20, 2000 timed steps per method; EVAL is seconds per 1000 env steps under random actions, without
# learning. An earlier run under load 1.8-4.8 gave TRAIN 17.3 / 10.5 / 18.0 / 11.5: on this shared machine
# the constants hold to about +-50 %. Two runs at once on 2 cores are assumed not to slow each other.
# Remeasure after anything that changes the physics or the algorithms' speed, and paste the printed values.
TRAIN_S_PER_1000 = {"tsmpdqn": 11.0, "mpdqn": 11.2, "discrete": 17.2, "continuous": 18.4}
EVAL_S_PER_1000 = {"tsmpdqn": 5.8, "mpdqn": 6.7, "discrete": 13.8, "continuous": 2.3}
#: mean robot time of one primitive (info["duration"], s) under uniformly random hybrid actions on
#: PegSquare-v0 at H = 20, seed 0, 1000 primitives (measured by --calibrate, 2.551 s in both runs); converts
#: the primitive budget into the continuous baseline's velocity steps of equal simulated robot time
PRIMITIVE_DURATION_S = 2.55

PAPER = {  # success %, (square, triangle, pentagon); the table "Mean success rate in the simulation over 5 random seeds"
    ("tsmpdqn", 10): (87.4, 70.8, 65.2),
    ("mpdqn", 10): (79.6, 60.8, 59.6),
    ("discrete", 10): (76.3, 64.3, 44.0),
    ("tsmpdqn", 20): (94.6, 88.2, 87.8),
    ("mpdqn", 20): (92.0, 82.4, 82.4),
    ("discrete", 20): (91.0, 83.6, 82.3),
    ("continuous", 20): (87.0, 66.7, 50.3),
}
PAPER_FINE_TUNE = {("tsmpdqn", "triangle"): 92.8, ("tsmpdqn", "pentagon"): 83.4,
                   ("mpdqn", "triangle"): 88.0, ("mpdqn", "pentagon"): 83.2}


@dataclasses.dataclass(frozen=True)
class Method:
    name: str
    label: str
    zoo_algo: str  # the RL Zoo --algo name: which hyperparams/<algo>.yml and which class
    env_template: str  # Gymnasium id with {} for the capitalised shape
    horizons: tuple[int, ...]
    counts_primitives: bool = True  # False: env steps are 0.3 s velocity steps, budgets are converted
    fine_tune: bool = False
    extra: bool = False  # not in the paper's table: only selected by a --only term that names it
    scaled_smoothing: bool = False

    def env_id(self, shape: str) -> str:
        return self.env_template.format(shape.capitalize())


METHODS = {m.name: m for m in (
    Method("tsmpdqn", "TS-MP-DQN", "tsmpdqn", "Peg{}-v0", (10, 20), fine_tune=True),
    Method("mpdqn", "MP-DQN", "mpdqn", "Peg{}-v0", (10, 20), fine_tune=True),
    Method("discrete", "Discrete", "dqn", "Peg{}Discrete-v0", (10, 20)),
    Method("continuous", "Continuous", "sac", "Peg{}Velocity-v0", (20,), counts_primitives=False),
    Method("tsmpdqn_scaled", "TS-MP-DQN (sigma decay scaled)", "tsmpdqn", "Peg{}-v0", (20,), extra=True,
           scaled_smoothing=True),
)}
#: the env keyword that sets the horizon H; PegVelocityEnv takes the same one and derives its step limit
#: (max_steps = ceil(H x 5 s / 0.3 s)) from it
HORIZON_KEYWORD = "max_primitives"


@dataclasses.dataclass(frozen=True)
class Cell:
    method: str
    horizon: int
    seed: int
    strategy: str = "scratch"  # "scratch": train on the square; "fine_tune": from that model to `target`
    target: str = "square"

    @property
    def source_name(self) -> str:
        return f"{self.method}_H{self.horizon}_seed{self.seed}"

    @property
    def name(self) -> str:
        return self.source_name if self.strategy == "scratch" else f"{self.source_name}_ft_{self.target}"

    @property
    def spec(self) -> Method:
        return METHODS[self.method]

    def finished(self, done_keys: set[tuple[str, ...]]) -> bool:
        """Whether every row this cell writes is among ``done_keys`` (those of :func:`finished_keys`)."""
        return all(k in done_keys for k in self.row_keys())

    def row_keys(self) -> list[tuple[str, ...]]:
        """The CSV keys (ROW_KEY) this cell writes: all three shapes for a training cell, one for a fine-tune."""
        train_env = self.spec.env_id("square")
        if self.strategy == "scratch":
            return [(self.method, str(self.horizon), str(self.seed), train_env, self.spec.env_id(shape),
                     "scratch" if shape == "square" else "direct") for shape in SHAPES]
        return [(self.method, str(self.horizon), str(self.seed), train_env, self.spec.env_id(self.target), "fine_tune")]


@dataclasses.dataclass(frozen=True)
class Settings:
    results_dir: Path
    budget: int  # primitives per training run
    trials: int
    curve_interval: int  # primitives between learning-curve evaluations
    curve_episodes: int
    ft_actor_steps: int
    ft_critic_steps: int
    primitive_duration_s: float = PRIMITIVE_DURATION_S

    @property
    def models_dir(self) -> Path:
        return self.results_dir / "models"

    @property
    def logs_dir(self) -> Path:  # ignored by git (.gitignore has logs/)
        return self.results_dir / "logs"

    @property
    def table_csv(self) -> Path:
        return self.results_dir / "paper_table.csv"

    @property
    def curves_csv(self) -> Path:
        return self.results_dir / "learning_curves.csv"

    def steps(self, spec: Method, primitives: int) -> int:
        """Env steps of ``spec`` worth ``primitives`` primitives of robot time (the same number for primitive envs)."""
        if spec.counts_primitives:
            return primitives
        return max(1, round(primitives * self.primitive_duration_s / velocity_step_duration()))

    def primitive_equivalent(self, spec: Method, steps: float) -> float:
        if spec.counts_primitives:
            return float(steps)
        return steps * velocity_step_duration() / self.primitive_duration_s


# --- Lazily imported machinery (so --dry-run and --report start fast) ----------------------------------------

def _register_zoo() -> None:
    import sb3_hybrid.zoo

    sb3_hybrid.zoo.register()  # idempotent; the start-up hook may have done it already


_VELOCITY_FACTS: dict[int, tuple[float, int]] = {}


def velocity_env_facts(horizon: int = TRANSFER_HORIZON) -> tuple[float, int]:
    """(robot seconds per step, step limit) of the continuous method's env at ``horizon``, read from the env
    built with the env_kwargs of its hyperparams file (which may change the control periods per step)."""
    if horizon not in _VELOCITY_FACTS:
        import gymnasium as gym
        import yaml

        import peg_envs  # noqa: F401
        import sb3_hybrid.zoo

        spec = METHODS["continuous"]
        config = sb3_hybrid.zoo.hyperparams_dir() / f"{spec.zoo_algo}.yml"
        entry = (yaml.safe_load(config.read_text()) or {}).get(spec.env_id("square")) or {}
        env_kwargs = {**(entry.get("env_kwargs") or {}), HORIZON_KEYWORD: horizon}
        env = gym.make(spec.env_id("square"), **env_kwargs)
        duration = getattr(env.unwrapped, "step_duration", None)
        max_steps = getattr(env.unwrapped, "max_steps", None)
        env.close()
        if not isinstance(duration, (int, float)) or duration <= 0 or not isinstance(max_steps, int):
            raise RuntimeError(f"{spec.env_id('square')} has no positive `step_duration` or no `max_steps`: the velocity "
                               "env's interface changed; update velocity_env_facts() in benchmarks/paper_table.py")
        _VELOCITY_FACTS[horizon] = (float(duration), max_steps)
    return _VELOCITY_FACTS[horizon]


def velocity_step_duration() -> float:
    return velocity_env_facts()[0]


def load_fine_tune() -> tuple[Callable[..., Any] | None, str]:
    """``sb3_hybrid.fine_tune`` if it can be imported, else ``None`` and why."""
    try:
        import sb3_hybrid

        return sb3_hybrid.fine_tune, ""  # type: ignore[attr-defined]
    except (ImportError, AttributeError) as error:
        return None, f"sb3_hybrid.fine_tune is not importable yet ({type(error).__name__}: {error})"


@dataclasses.dataclass
class ZooSetup:
    """What RL Zoo makes of one entry of a hyperparams file, plus the horizon."""

    algo_class: Any
    hyperparams: dict[str, Any]  # constructor arguments (schedules, policy_kwargs etc. already converted)
    saved_hyperparams: dict[str, Any]  # the entry as written in the file
    env_kwargs: dict[str, Any]
    monitor_kwargs: dict[str, Any]
    env_wrapper: Callable[..., Any] | None
    vec_env_wrapper: Callable[..., Any] | None
    callbacks: list[Any]
    normalize: bool
    normalize_kwargs: dict[str, Any]
    frame_stack: int | None
    n_envs: int
    config: Path
    manager: Any


def zoo_setup(spec: Method, horizon: int, settings: Settings, overrides: dict[str, Any] | None = None) -> ZooSetup:
    """Read ``hyperparams/<algo>.yml`` for the square env through RL Zoo's own preprocessing.

    RL Zoo's ``ExperimentManager`` reads and converts the entry (eval of ``policy_kwargs``, ``monitor_kwargs``
    and ``normalize`` strings, schedules, wrappers, callbacks, ``n_envs``, ``frame_stack``) exactly as
    ``rl_zoo3 train`` would; we only stop before it builds envs, and build them ourselves so that the same
    pipeline can wrap the triangle and pentagon for direct transfer. Only ``n_timesteps`` is replaced (by the
    budget) and ``env_kwargs`` gets the horizon; ``overrides`` replaces entries of the file as RL Zoo's
    ``-params`` does (benchmarks/baseline_pilots.py uses it; the table passes none).
    """
    _register_zoo()
    from rl_zoo3.exp_manager import ExperimentManager
    from rl_zoo3.utils import ALGOS

    import sb3_hybrid.zoo

    config = sb3_hybrid.zoo.hyperparams_dir() / f"{spec.zoo_algo}.yml"
    if not config.is_file():
        raise FileNotFoundError(f"{config} is missing: method {spec.name} reads its hyperparameters from it")
    env_id = spec.env_id("square")
    with tempfile.TemporaryDirectory(prefix="paper_table_zoo_") as tmp:
        manager = ExperimentManager(argparse.Namespace(), spec.zoo_algo, env_id, tmp, config=str(config),
                                    n_timesteps=settings.steps(spec, settings.budget), eval_freq=-1, verbose=0,
                                    hyperparams=overrides)
        hyperparams, saved = manager.read_hyperparameters()
        hyperparams, env_wrapper, callbacks, vec_env_wrapper = manager._preprocess_hyperparams(hyperparams)
    env_kwargs = dict(manager.env_kwargs)
    if not spec.counts_primitives and "max_steps" in env_kwargs:
        raise ValueError(f"{config.name} sets env_kwargs max_steps for {env_id}: the step limit must follow the "
                         f"horizon (PegVelocityEnv derives it from {HORIZON_KEYWORD}); remove max_steps")
    env_kwargs[HORIZON_KEYWORD] = horizon
    if spec.scaled_smoothing:
        # The file decays sigma over 10,000 episodes; this budget gives about budget / H (more when successes
        # end episodes early), so the scaled variant reaches sigma_final within the run.
        hyperparams["policy_noise_decay_episodes"] = max(1, settings.budget // horizon)
    return ZooSetup(ALGOS[spec.zoo_algo], hyperparams, dict(saved), env_kwargs, dict(manager.monitor_kwargs),
                    env_wrapper, vec_env_wrapper, callbacks, bool(manager.normalize), dict(manager.normalize_kwargs),
                    manager.frame_stack, int(manager.n_envs), config, manager)


def make_venv(setup: ZooSetup, env_id: str, n_envs: int, seed: int | None, *, evaluation: bool,
              monitor_dir: str | None = None) -> Any:
    """The env pipeline of RL Zoo's ``create_envs`` (Monitor, env wrapper, VecEnv wrapper, VecNormalize,
    frame stacking) around any env id, so a square model sees the triangle through the same wrappers."""
    import gymnasium as gym
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack, VecNormalize

    spec = gym.spec(env_id)

    def make_env(**kwargs: Any) -> gym.Env:
        return spec.make(**kwargs)

    env = make_vec_env(make_env, n_envs=n_envs, seed=seed, env_kwargs=setup.env_kwargs, monitor_dir=monitor_dir,
                       wrapper_class=setup.env_wrapper, vec_env_cls=DummyVecEnv, monitor_kwargs=setup.monitor_kwargs)
    if setup.vec_env_wrapper is not None:
        env = setup.vec_env_wrapper(env)
    if setup.normalize:
        kwargs = dict(setup.normalize_kwargs)
        if evaluation:
            kwargs.update(norm_reward=False, training=False)
        env = VecNormalize(env, **kwargs)
    if setup.frame_stack is not None:
        env = VecFrameStack(env, setup.frame_stack)
    return env


def play_episodes(model: Any, venv: Any, seeds: Iterable[int]) -> Iterator[list[tuple[Any, float, dict[str, Any]]]]:
    """Deterministic policy on one episode per seed of a one-env VecEnv; yields each episode's steps as
    (action, reward, info), the last step's info being the episode's end."""
    for seed in seeds:
        venv.seed(int(seed))
        obs = venv.reset()
        steps = []
        for _ in range(1_000_000):  # every env truncates long before; the bound only guards a broken one
            action, _ = model.predict(obs, deterministic=True)
            obs, rewards, dones, infos = venv.step(action)
            steps.append((action, float(rewards[0]), infos[0]))
            if dones[0]:
                break
        yield steps


def run_trials(model: Any, venv: Any, seeds: Iterable[int]) -> tuple[float, float | None]:
    """Deterministic policy on one episode per seed: (success rate, mean env steps of the successful episodes)."""
    seeds = list(seeds)
    lengths = [len(steps) for steps in play_episodes(model, venv, seeds) if steps[-1][2].get("is_success")]
    return len(lengths) / len(seeds), (float(np.mean(lengths)) if lengths else None)


def committed_eval_venv(setup: ZooSetup, model_path: Path, env_id: str) -> Any:
    """The evaluation VecEnv of ``env_id`` for the committed model at ``model_path`` (its normalisation, if any)."""
    return _load_normalization(setup, model_path, make_venv(setup, env_id, 1, None, evaluation=True))


def _sync_normalization(source: Any, target: Any) -> None:
    from stable_baselines3.common.vec_env import sync_envs_normalization

    sync_envs_normalization(source, target)


def _curve_callback(model_spec: Method, cell: Cell, settings: Settings, setup: ZooSetup, rows: list[dict[str, Any]],
                    seeds: Sequence[int] | None = None) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    interval = settings.steps(model_spec, settings.curve_interval)
    curve_seeds: Sequence[int] = range(CURVE_SEED_BASE, CURVE_SEED_BASE + settings.curve_episodes) if seeds is None else seeds

    class LearningCurve(BaseCallback):
        """Deterministic success on the fixed curve seeds at step 0 and every `interval` env steps; also sums
        the robot time of the training steps (info["duration"])."""

        def _on_training_start(self) -> None:
            self.robot_time = 0.0
            self.next_at = interval
            self.env = make_venv(setup, model_spec.env_id("square"), 1, None, evaluation=True)
            self._evaluate()

        def _on_step(self) -> bool:
            for info in self.locals.get("infos", ()):
                self.robot_time += float(info.get("duration", 0.0))
            if self.num_timesteps >= self.next_at:
                self._evaluate()
                self.next_at += interval
            return True

        def _on_training_end(self) -> None:
            self.env.close()

        def _evaluate(self) -> None:
            if setup.normalize:
                _sync_normalization(self.training_env, self.env)
            rate, _ = run_trials(self.model, self.env, curve_seeds)
            rows.append({"method": cell.method, "horizon": cell.horizon, "seed": cell.seed,
                         "train_primitives": self.num_timesteps,
                         "primitive_equivalent": f"{settings.primitive_equivalent(model_spec, self.num_timesteps):.1f}",
                         "robot_time": f"{self.robot_time:.1f}", "success_rate": f"{rate:.4f}"})
            print(f"curve: {self.num_timesteps} steps, robot time {self.robot_time:.0f} s, success {rate:.2f}", flush=True)

    return LearningCurve()


# --- Atomic, locked result files ------------------------------------------------------------------------------

@contextlib.contextmanager
def results_lock(settings: Settings) -> Iterator[None]:
    """One writer at a time (two --jobs processes, or two invocations) for the CSVs."""
    settings.logs_dir.mkdir(parents=True, exist_ok=True)
    with open(settings.logs_dir / ".results.lock", "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        yield


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)  # only left when something failed before the rename


def read_csv(path: Path) -> list[dict[str, str]]:
    if not path.is_file():
        return []
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def replace_rows(path: Path, columns: Sequence[str], rows: list[dict[str, Any]], key: Callable[[dict], tuple]) -> None:
    """Write ``rows`` into the CSV at ``path``, dropping existing rows with the same key, via a temporary file
    and a rename (a kill leaves the old file or the new one, never a partial row). Call under results_lock."""
    new_keys = {key({c: str(v) for c, v in row.items()}) for row in rows}
    kept = [row for row in read_csv(path) if key(row) not in new_keys]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(columns), lineterminator="\n")
    writer.writeheader()
    writer.writerows(kept)
    writer.writerows(rows)
    path.parent.mkdir(parents=True, exist_ok=True)
    _atomic_write_bytes(path, buffer.getvalue().encode())


def save_model_atomic(model: Any, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as handle:  # SB3 writes in place; a file object keeps the temporary name as is
            model.save(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    vec_normalize = model.get_vec_normalize_env()
    if vec_normalize is not None:  # none of the shipped files normalises; a retuned one would need the stats
        stats = path.with_name(f".{path.stem}.vecnormalize.pkl.tmp-{os.getpid()}")
        vec_normalize.save(str(stats))
        os.replace(stats, path.with_name(f"{path.stem}.vecnormalize.pkl"))


def _load_normalization(setup: ZooSetup, model_path: Path, venv: Any) -> Any:
    if not setup.normalize:
        return venv
    from stable_baselines3.common.vec_env import VecNormalize

    stats = model_path.with_name(f"{model_path.stem}.vecnormalize.pkl")
    loaded = VecNormalize.load(str(stats), venv.venv)
    loaded.training, loaded.norm_reward = venv.training, venv.norm_reward
    return loaded


def _table_key(row: dict[str, str]) -> tuple[str, ...]:
    return tuple(row[c] for c in ROW_KEY)


def _curve_key(row: dict[str, str]) -> tuple[str, str, str]:
    return (row["method"], row["horizon"], row["seed"])


def _clean_stale_tmp(directory: Path, name: str) -> None:
    for tmp in directory.glob(f".{name}*.tmp-*"):
        with contextlib.suppress(OSError):
            tmp.unlink()


# --- Running one cell -----------------------------------------------------------------------------------------

def _row(cell: Cell, eval_shape: str, strategy: str, trials: int, rate: float, mean_len: float | None,
         train_steps: int, wall: float) -> dict[str, Any]:
    spec = cell.spec
    return {"method": cell.method, "horizon": cell.horizon, "seed": cell.seed, "train_env": spec.env_id("square"),
            "eval_env": spec.env_id(eval_shape), "strategy": strategy, "trials": trials,
            "success_rate": f"{rate:.4f}", "mean_primitives": "" if mean_len is None else f"{mean_len:.2f}",
            "train_primitives": train_steps, "wall_s": f"{wall:.1f}"}


def _eval_seeds(settings: Settings) -> range:
    return range(EVAL_SEED_BASE, EVAL_SEED_BASE + settings.trials)


def train_on_square(setup: ZooSetup, spec: Method, seed: int, steps: int, curve: Any, monitor_dir: str) -> tuple[Any, Any]:
    """Build the model from ``setup`` on the square's training env and train it ``steps`` env steps with the curve
    callback and the file's callbacks; returns (model, training env)."""
    env = make_venv(setup, spec.env_id("square"), setup.n_envs, seed, evaluation=False, monitor_dir=monitor_dir)
    hyperparams = setup.manager._preprocess_action_noise(dict(setup.hyperparams), setup.saved_hyperparams, env)
    model = setup.algo_class(env=env, seed=seed, verbose=0, device="cpu", **hyperparams)
    model.learn(steps, callback=[curve, *setup.callbacks])
    return model, env


def train_cell(cell: Cell, settings: Settings) -> list[dict[str, Any]]:
    """Train on the square, save the model, evaluate on the three shapes; write the curve and table rows."""
    spec = cell.spec
    setup = zoo_setup(spec, cell.horizon, settings)
    print(f"{cell.name}: {setup.config} entry {spec.env_id('square')}: {setup.saved_hyperparams}")
    print(f"{cell.name}: env_kwargs {setup.env_kwargs}, constructor arguments {setup.hyperparams}", flush=True)
    steps = settings.steps(spec, settings.budget)
    curve_rows: list[dict[str, Any]] = []
    model_path = settings.models_dir / f"{cell.name}.zip"
    _clean_stale_tmp(settings.models_dir, cell.name)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix=f"paper_table_{cell.name}_") as work:
        model, env = train_on_square(setup, spec, cell.seed, steps, _curve_callback(spec, cell, settings, setup, curve_rows),
                                     work)
        train_wall = time.perf_counter() - start
        save_model_atomic(model, model_path)
        rows = []
        for shape in SHAPES:
            t0 = time.perf_counter()
            venv = make_venv(setup, spec.env_id(shape), 1, None, evaluation=True)
            if setup.normalize:
                _sync_normalization(model.get_env(), venv)
            rate, mean_len = run_trials(model, venv, _eval_seeds(settings))
            venv.close()
            wall = time.perf_counter() - t0 + (train_wall if shape == "square" else 0.0)
            rows.append(_row(cell, shape, "scratch" if shape == "square" else "direct", settings.trials, rate,
                             mean_len, model.num_timesteps, wall))
            print(f"{cell.name}: {shape} success {rate:.3f}", flush=True)
        env.close()
    with results_lock(settings):
        # curves first: if a kill falls between the two writes the cell is not done and reruns, and its
        # curve rows are replaced, not duplicated
        replace_rows(settings.curves_csv, CURVE_COLUMNS, curve_rows, _curve_key)
        replace_rows(settings.table_csv, TABLE_COLUMNS, rows, _table_key)
    return rows


def fine_tune_cell(cell: Cell, settings: Settings, fine_tune: Callable[..., Any]) -> list[dict[str, Any]]:
    """From the square model: sb3_hybrid.fine_tune on the target shape, save, evaluate on it, write the row."""
    spec = cell.spec
    setup = zoo_setup(spec, cell.horizon, settings)  # the square's pipeline, as the model was trained with
    source = settings.models_dir / f"{cell.source_name}.zip"
    source_rows = [r for r in read_csv(settings.table_csv)
                   if _table_key(r) == Cell(cell.method, cell.horizon, cell.seed).row_keys()[0]]
    source_steps = int(source_rows[0]["train_primitives"]) if source_rows else 0
    model_path = settings.models_dir / f"{cell.name}.zip"
    _clean_stale_tmp(settings.models_dir, cell.name)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix=f"paper_table_{cell.name}_") as work:
        env = make_venv(setup, spec.env_id(cell.target), setup.n_envs, cell.seed, evaluation=False, monitor_dir=work)
        env = _load_normalization(setup, source, env)
        model = setup.algo_class.load(source, env=env, device="cpu")
        tuned = fine_tune(model, env, actor_steps=settings.ft_actor_steps, critic_steps=settings.ft_critic_steps,
                          reset_actor=True)
        model = tuned if tuned is not None else model
        save_model_atomic(model, model_path)
        venv = make_venv(setup, spec.env_id(cell.target), 1, None, evaluation=True)
        if setup.normalize:
            _sync_normalization(model.get_env(), venv)
        rate, mean_len = run_trials(model, venv, _eval_seeds(settings))
        venv.close()
        env.close()
    row = _row(cell, cell.target, "fine_tune", settings.trials, rate, mean_len,
               source_steps + settings.ft_actor_steps + settings.ft_critic_steps, time.perf_counter() - start)
    print(f"{cell.name}: {cell.target} success after fine-tuning {rate:.3f}", flush=True)
    with results_lock(settings):
        replace_rows(settings.table_csv, TABLE_COLUMNS, [row], _table_key)
    return [row]


def _set_one_thread() -> None:
    os.environ["OMP_NUM_THREADS"] = "1"
    os.environ["MKL_NUM_THREADS"] = "1"
    import torch

    torch.set_num_threads(1)


def run_cell(cell: Cell, settings: Settings) -> tuple[str, str]:
    """Run one cell with its output in results/logs/<cell>.log; returns (status, message). Safe in a worker."""
    _set_one_thread()
    settings.logs_dir.mkdir(parents=True, exist_ok=True)
    # Held while the cell runs, released by the OS if the process dies: a second invocation skips the cell.
    lock = open(settings.logs_dir / f"{cell.name}.running", "w")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        lock.close()
        return "skipped", "running in another process"
    # A process plans its queue once; another may have finished this cell since (and released the lock): two
    # processes that finished their cells together each started the other's cell again.
    with results_lock(settings):
        done_keys = finished_keys(settings)
    if cell.finished(done_keys):
        lock.close()
        return "skipped", "finished in another process"
    start = time.perf_counter()
    try:
        with open(settings.logs_dir / f"{cell.name}.log", "w") as log, \
                contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
            try:
                if cell.strategy == "scratch":
                    rows = train_cell(cell, settings)
                else:
                    fine_tune, why = load_fine_tune()
                    if fine_tune is None:
                        return "pending", why
                    rows = fine_tune_cell(cell, settings, fine_tune)
            except Exception:
                traceback.print_exc()
                raise
        rates = ", ".join(f"{r['eval_env']} {float(r['success_rate']):.0%}" for r in rows)
        return "done", f"{time.perf_counter() - start:.0f} s: {rates}"
    except Exception as error:
        return "failed", f"{type(error).__name__}: {error} (see {settings.logs_dir / (cell.name + '.log')})"
    finally:
        lock.close()


# --- Plan ------------------------------------------------------------------------------------------------------

def all_cells() -> list[Cell]:
    cells = [Cell(m.name, h, s) for m in METHODS.values() for h in m.horizons for s in SEEDS]
    cells += [Cell(m.name, TRANSFER_HORIZON, s, "fine_tune", shape)
              for m in METHODS.values() if m.fine_tune for s in SEEDS for shape in SHAPES[1:]]
    return cells


_ONLY_KEYS = ("method", "horizon", "seed", "strategy", "target")


def parse_only(terms: Sequence[str]) -> list[Callable[[Cell], bool]]:
    """Turn --only terms into predicates; raises ValueError with the reason for a malformed term."""
    predicates: list[Callable[[Cell], bool]] = []
    for term in terms:
        term = term.strip()
        if not term:
            continue
        if "=" not in term:
            def by_name(cell: Cell, pattern: str = term) -> bool:
                return _names_extra(cell, pattern) and fnmatch.fnmatchcase(cell.name, pattern)

            predicates.append(by_name)
            continue
        conditions = []
        for part in term.split(","):
            key, sep, value = part.partition("=")
            key, value = key.strip(), value.strip()
            if not sep or key not in _ONLY_KEYS or not value:
                raise ValueError(f"--only term {term!r}: each condition is key=value with key one of {', '.join(_ONLY_KEYS)}"
                                 f" (got {part!r}); or give a glob over cell names such as 'tsmpdqn_H20_*'")
            conditions.append((key, value))
        def by_keys(cell: Cell, conds: tuple[tuple[str, str], ...] = tuple(conditions), text: str = term) -> bool:
            return _names_extra(cell, text) and all(fnmatch.fnmatchcase(str(getattr(cell, k)), v) for k, v in conds)

        predicates.append(by_keys)
    return predicates


def _names_extra(cell: Cell, term: str) -> bool:
    return not cell.spec.extra or cell.method in term


def select_cells(only: Sequence[str]) -> list[Cell]:
    cells = all_cells()
    if not only:
        return [c for c in cells if not c.spec.extra]
    predicates = parse_only(only)
    if not predicates:
        raise ValueError("--only was given no terms")
    chosen = [c for c in cells if any(p(c) for p in predicates)]
    if not chosen:
        raise ValueError(f"--only {' '.join(only)} selects no cell; cells are named like {cells[0].name} and "
                         f"{cells[-1].name} (methods {', '.join(METHODS)})")
    return chosen


def finished_keys(settings: Settings) -> set[tuple[str, ...]]:
    """The keys of the rows the table's CSV holds."""
    return {_table_key(r) for r in read_csv(settings.table_csv)}


def cell_status(cell: Cell, settings: Settings, done_keys: set[tuple[str, ...]], planned: set[str],
                fine_tune_why: str) -> str:
    if cell.finished(done_keys):
        return "done"
    running = settings.logs_dir / f"{cell.name}.running"
    if running.exists():
        with open(running) as handle:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                return "running"
    if cell.strategy == "fine_tune":
        if fine_tune_why:
            return "pending"
        if not (settings.models_dir / f"{cell.source_name}.zip").is_file() and cell.source_name not in planned:
            return "needs-source"
    return "todo"


def _episode_steps(cell: Cell, settings: Settings) -> int:
    """Longest episode in env steps (an upper bound for the cost of an evaluation episode)."""
    if cell.spec.counts_primitives:
        return cell.horizon
    return velocity_env_facts(cell.horizon)[1]


def estimate_seconds(cell: Cell, settings: Settings) -> float:
    spec = cell.spec
    key = "tsmpdqn" if spec.name == "tsmpdqn_scaled" else spec.name
    episode = _episode_steps(cell, settings)
    if cell.strategy == "fine_tune":
        train = settings.ft_actor_steps + settings.ft_critic_steps
        return train / 1000 * TRAIN_S_PER_1000[key] + settings.trials * episode / 1000 * EVAL_S_PER_1000[key]
    steps = settings.steps(spec, settings.budget)
    n_curves = steps // settings.steps(spec, settings.curve_interval) + 1
    eval_steps = (n_curves * settings.curve_episodes + len(SHAPES) * settings.trials) * episode
    return steps / 1000 * TRAIN_S_PER_1000[key] + eval_steps / 1000 * EVAL_S_PER_1000[key]


def schedule_hours(durations: Sequence[float], jobs: int) -> float:
    """Wall hours of running the durations on `jobs` workers, longest first (fine-tune cells wait for their
    source, which this ignores: they are short and come last)."""
    workers = [0.0] * jobs
    for d in sorted(durations, reverse=True):
        i = workers.index(min(workers))
        workers[i] += d
    return max(workers) / 3600


def print_plan(cells: Sequence[Cell], settings: Settings, jobs: int) -> dict[str, str]:
    _, why = load_fine_tune()
    done_keys = finished_keys(settings)
    planned = {c.name for c in cells}
    statuses = {c.name: cell_status(c, settings, done_keys, planned, why) for c in cells}
    cont = METHODS["continuous"]
    print(f"budget: {settings.budget} primitives per training run (tsmpdqn, mpdqn, discrete); continuous: "
          f"{settings.steps(cont, settings.budget)} velocity steps of {velocity_step_duration():g} s = the robot time "
          f"of {settings.budget} primitives at {settings.primitive_duration_s:g} s each")
    print(f"learning curves: every {settings.curve_interval} primitives ({settings.steps(cont, settings.curve_interval)} "
          f"velocity steps), {settings.curve_episodes} episodes, seeds {CURVE_SEED_BASE}-"
          f"{CURVE_SEED_BASE + settings.curve_episodes - 1}; final evaluation {settings.trials} trials per shape, seeds "
          f"{EVAL_SEED_BASE}-{EVAL_SEED_BASE + settings.trials - 1}; training seeds {SEEDS[0]}-{SEEDS[-1]}")
    print(f"fine-tune: {settings.ft_actor_steps} primitives actor only, then {settings.ft_critic_steps} actor and "
          f"critics" + (f"; PENDING: {why}" if why else ""))
    print(f"results: {settings.results_dir}")
    print(f"{'cell':<40} {'status':<13} {'estimate':>9}")
    todo_seconds = []
    for cell in cells:
        status = statuses[cell.name]
        seconds = estimate_seconds(cell, settings)
        if status == "todo":
            todo_seconds.append(seconds)
        print(f"{cell.name:<40} {status:<13} {seconds / 60:>7.1f} m")
    counts = {s: sum(1 for v in statuses.values() if v == s) for s in sorted(set(statuses.values()))}
    print("cells: " + ", ".join(f"{n} {s}" for s, n in counts.items()) + f" (of {len(cells)})")
    print(f"estimated time of the {len(todo_seconds)} cells to run: {sum(todo_seconds) / 3600:.1f} h of one core, "
          f"about {schedule_hours(todo_seconds, jobs):.1f} h at --jobs {jobs} (evaluations counted at full episode "
          f"length, an upper bound; constants measured with --calibrate)")
    stale = {r["train_primitives"] for r in read_csv(settings.table_csv)
             if r["strategy"] != "fine_tune" and METHODS.get(r["method"], cont).counts_primitives
             and r["train_primitives"] != str(settings.budget)}
    if stale:
        print(f"WARNING: {settings.table_csv} holds runs of other budgets ({', '.join(sorted(stale))} primitives); "
              f"they count as done. Use another --results-dir for another budget.")
    return statuses


# --- Running the plan ---------------------------------------------------------------------------------------

def _worker_init() -> None:
    _set_one_thread()


def run_plan(cells: Sequence[Cell], settings: Settings, jobs: int) -> int:
    """Run the todo cells, `jobs` at a time; returns the number of failed cells."""
    statuses = print_plan(cells, settings, jobs)
    todo = [c for c in cells if statuses[c.name] == "todo"]
    for cell in cells:
        if statuses[cell.name] == "pending":
            print(f"skip {cell.name}: {load_fine_tune()[1]}")
        elif statuses[cell.name] == "needs-source":
            print(f"skip {cell.name}: needs results/models/{cell.source_name}.zip (train it: --only {cell.source_name})")
    failed: set[str] = set()
    finished: set[str] = set()

    def ready(cell: Cell) -> bool:
        return cell.strategy == "scratch" or (settings.models_dir / f"{cell.source_name}.zip").is_file()

    def report(cell: Cell, status: str, message: str, index: int) -> None:
        print(f"[{index}/{len(todo)}] {cell.name}: {status} {message}", flush=True)
        (failed if status == "failed" else finished).add(cell.name)

    def blocked(cell: Cell) -> bool:  # a fine-tune whose source failed in this run
        return cell.strategy == "fine_tune" and cell.source_name in failed

    index = 0
    queue = list(todo)
    if jobs == 1:
        for cell in queue:
            index += 1
            if blocked(cell) or not ready(cell):
                report(cell, "skipped", f"no source model {cell.source_name}.zip", index)
                continue
            report(cell, *run_cell(cell, settings), index)
    else:
        import concurrent.futures
        import multiprocessing

        context = multiprocessing.get_context("spawn")  # fresh interpreters: no forked torch state
        with concurrent.futures.ProcessPoolExecutor(jobs, mp_context=context, initializer=_worker_init,
                                                    max_tasks_per_child=1) as pool:
            running: dict[concurrent.futures.Future, Cell] = {}
            try:
                while queue or running:
                    for cell in list(queue):
                        if len(running) >= jobs:
                            break
                        if blocked(cell):
                            queue.remove(cell)
                            index += 1
                            report(cell, "skipped", f"source {cell.source_name} failed", index)
                        elif ready(cell):
                            queue.remove(cell)
                            running[pool.submit(run_cell, cell, settings)] = cell
                    if not running:  # only cells waiting on a source that will not come
                        for cell in queue:
                            index += 1
                            report(cell, "skipped", f"no source model {cell.source_name}.zip", index)
                        break
                    done, _ = concurrent.futures.wait(running, return_when=concurrent.futures.FIRST_COMPLETED)
                    for future in done:
                        cell = running.pop(future)
                        index += 1
                        try:
                            status, message = future.result()
                            report(cell, status, message, index)
                        except Exception as error:  # the worker died (killed, out of memory)
                            report(cell, "failed", f"worker: {type(error).__name__}: {error}", index)
            except KeyboardInterrupt:
                pool.shutdown(wait=False, cancel_futures=True)
                raise
    return len(failed)


# --- Report --------------------------------------------------------------------------------------------------

def _stats(values: Sequence[float]) -> tuple[float, float]:
    return float(np.mean(values)), (float(np.std(values, ddof=1)) if len(values) > 1 else 0.0)


def _statement(mean: float | None, std: float, n: int, paper: float | None) -> str:
    if n == 0 or mean is None:
        return "no runs yet"
    if paper is None:
        return ""
    diff = mean - paper
    side = "above" if diff > 0 else "below" if diff < 0 else "equal to"
    text = f"{side} the paper" + (f" by {abs(diff):.1f} points" if diff else "")
    if n > 1 and abs(diff) <= std:
        text += " (within one std over seeds)"
    return text


def _cell_values(rows: list[dict[str, str]], method: str, horizon: int, eval_env: str, strategy: str) -> dict[int, float]:
    return {int(r["seed"]): 100 * float(r["success_rate"]) for r in rows
            if r["method"] == method and r["horizon"] == str(horizon) and r["eval_env"] == eval_env
            and r["strategy"] == strategy}


def _fmt(values: dict[int, float], paper: float | None) -> str:
    n = len(values)
    mean, std = _stats(list(values.values())) if n else (None, 0.0)
    ours = f"{mean:.1f} ± {std:.1f}" if mean is not None else "-"
    missing = [s for s in SEEDS if s not in values]
    seeds = f"{n}" + (f" (missing {', '.join(map(str, missing))})" if missing and n else "")
    paper_text = f"{paper:.1f}" if paper is not None else "-"
    return f"{ours} | {seeds} | {paper_text} | {_statement(mean, std, n, paper)}"


def write_report(settings: Settings) -> Path:
    rows = read_csv(settings.table_csv)
    curves = read_csv(settings.curves_csv)
    budgets = sorted({int(r["train_primitives"]) for r in rows if r["strategy"] == "scratch"
                      and r["method"] in METHODS and METHODS[r["method"]].counts_primitives})
    budget = budgets[0] if len(budgets) == 1 else settings.budget
    # the protocol as run (the rows), not as this invocation's flags say, wherever the CSV tells
    trial_counts = sorted({int(r["trials"]) for r in rows})
    trials = trial_counts[0] if len(trial_counts) == 1 else settings.trials
    cont = METHODS["continuous"]
    try:
        step_s = velocity_step_duration()
        cont_steps = settings.steps(cont, budget)
        cont_text = (f"{cont_steps:,} velocity steps of {step_s:g} s ({cont_steps * step_s:,.0f} s "
                     f"of robot time, the time of {budget:,} primitives at the measured mean of "
                     f"{settings.primitive_duration_s:g} s per primitive)")
    except Exception as error:  # the report must still be written when the env cannot be built
        cont_text = f"(could not read the velocity env: {error})"
    # robot time per primitive actually trained, per primitive method (the last curve point of each run)
    last: dict[tuple[str, str, str], tuple[float, int]] = {}
    for r in curves:
        if r["method"] in METHODS and METHODS[r["method"]].counts_primitives and int(r["train_primitives"]) > 0:
            last[_curve_key(r)] = (float(r["robot_time"]), int(r["train_primitives"]))
    per_method = []
    for name in METHODS:
        runs = [v for k, v in last.items() if k[0] == name]
        if runs:
            mean_s = sum(t for t, _ in runs) / sum(p for _, p in runs)
            per_method.append(f"{METHODS[name].label} {mean_s:.2f} s ({len(runs)} runs)")
    observed_text = (" In the primitive methods' own training runs a primitive took on average " + ", ".join(per_method)
                     + " of robot time.") if per_method else ""
    decay = _shipped_decay_episodes()
    sigma_text = (f"to 0 over {decay:,} episodes, of which this budget gives about {budget // 20:,} at H = 20 (more when "
                  f"successes end episodes early), so sigma ends near {0.2 * (1 - min(1.0, budget / 20 / decay)):.2f}"
                  if decay else "as the file says")
    lines = [
        "# The paper's simulation table, reproduced",
        "",
        "Written by `python benchmarks/paper_table.py --report` (and after every run) from `paper_table.csv`;",
        "how to run and resume it: [docs/paper_table.md](../docs/paper_table.md).",
        "",
        "**Protocol (our reading of the paper's \"Simulation setup\" and \"Transfer to Different Tasks\").** Every",
        "method trains on the square; its triangle and pentagon cells are the square policy transferred directly",
        "(strategy `direct`: the same model, deterministic, no further training); the transfer-learning column is",
        "the paper's second strategy (`fine_tune`: the actor retrained against the frozen Q-networks, then both",
        "fine-tuned on the new shape), from the H = 20 square models of TS-MP-DQN and MP-DQN.",
        "",
        f"**Budgets.** {budget:,} primitives per training run for TS-MP-DQN, MP-DQN and Discrete; Continuous gets the",
        f"same simulated robot time: {cont_text}.{observed_text} Fine-tuning (this command's defaults or flags):"
        f" {settings.ft_actor_steps:,} primitives of",
        f"actor-only training, then {settings.ft_critic_steps:,} of actor and critics (`--ft-actor-steps`,",
        "`--ft-critic-steps`).",
        "",
        f"**Evaluation.** Deterministic policy, {trials} trials per shape reset with the fixed seeds "
        f"{EVAL_SEED_BASE}-{EVAL_SEED_BASE + trials - 1}",
        f"(training seeds {SEEDS[0]}-{SEEDS[-1]}; learning-curve seeds {CURVE_SEED_BASE}-"
        f"{CURVE_SEED_BASE + settings.curve_episodes - 1}). Success % below is the mean ± std over",
        "training seeds; \"seeds\" is how many are behind the cell; points are percentage points.",
        "",
        "**Smoothing schedule.** The main table keeps `hyperparams/tsmpdqn.yml` as it ships: sigma 0.2 decaying",
        f"{sigma_text} (if the file still starts at 0.2). `tsmpdqn_scaled` decays it over budget / H episodes",
        "instead and is reported in its own section.",
        "",
        "| H | method | shape | strategy | ours (success %) | seeds | paper | |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for (method, horizon), paper in PAPER.items():
        spec = METHODS[method]
        for shape, paper_value in zip(SHAPES, paper, strict=True):
            strategy = "scratch" if shape == "square" else "direct"
            values = _cell_values(rows, method, horizon, spec.env_id(shape), strategy)
            lines.append(f"| {horizon} | {spec.label} | {shape} | {strategy} | {_fmt(values, paper_value)} |")
    lines += ["", "## Transfer learning (fine-tuned from the H = 20 square model)", "",
              "| method | shape | ours (success %) | seeds | paper | |", "|---|---|---|---|---|---|"]
    for (method, shape), paper_value in PAPER_FINE_TUNE.items():
        values = _cell_values(rows, method, TRANSFER_HORIZON, METHODS[method].env_id(shape), "fine_tune")
        lines.append(f"| {METHODS[method].label} | {shape} | {_fmt(values, paper_value)} |")
    _, why = load_fine_tune()
    if why:
        lines += ["", f"Pending: {why}."]
    scaled = METHODS["tsmpdqn_scaled"]
    lines += ["", "## TS-MP-DQN with the sigma decay scaled to the budget (`tsmpdqn_scaled`)", "",
              "Beside TS-MP-DQN with the file's schedule at the same horizon (not a paper number).", "",
              "| H | shape | strategy | scaled (success %) | seeds | as shipped | |", "|---|---|---|---|---|---|---|"]
    for horizon in scaled.horizons:
        for shape in SHAPES:
            strategy = "scratch" if shape == "square" else "direct"
            values = _cell_values(rows, scaled.name, horizon, scaled.env_id(shape), strategy)
            base = _cell_values(rows, "tsmpdqn", horizon, scaled.env_id(shape), strategy)
            n = len(values)
            mean, std = _stats(list(values.values())) if n else (None, 0.0)
            base_text = f"{_stats(list(base.values()))[0]:.1f} ({len(base)} seeds)" if base else "-"
            ours = f"{mean:.1f} ± {std:.1f}" if mean is not None else "-"
            if n and base:
                diff = mean - _stats(list(base.values()))[0]  # type: ignore[operator]
                side = "above" if diff > 0 else "below" if diff < 0 else "equal to"
                verdict = f"{side} the shipped schedule by {abs(diff):.1f} points"
            else:
                verdict = "no runs yet" if not n else ""
            lines.append(f"| {horizon} | {shape} | {strategy} | {ours} | {n} | {base_text} | {verdict} |")
    lines += ["", "## Learning curves", "",
              "![learning curves](learning_curves.png)", "",
              "Deterministic success on the square (H = 20) on 20 episodes every 2,500 primitives, mean and ±1 std band",
              "over seeds; Continuous is plotted against the primitives of equal robot time (`primitive_equivalent` in",
              "`learning_curves.csv`). The right panel puts the same points at the simulated robot time each method",
              "had spent (mean over seeds), which the budget matches only on average: a primitive takes as long as it",
              "runs.", "",
              "Robot time to the first curve point whose mean success over seeds reaches 50% and 80% (H = 20, square;",
              "training primitives or, for Continuous, primitives of equal robot time, in brackets), and the robot",
              "time of the whole training run:", "",
              "| method | seeds | 50% | 80% | whole run |", "|---|---|---|---|---|"]
    for spec in METHODS.values():
        points = curve_points(curves, spec.name)
        if not points:
            continue
        reached = []
        for threshold in (0.5, 0.8):
            hit = robot_time_to(points, threshold)
            reached.append(f"{hit['robot_time'] / 3600:.1f} h ({hit['x']:,.0f})" if hit else "not reached")
        lines.append(f"| {spec.label} | {int(max(p['seeds'] for p in points))} | {reached[0]} | {reached[1]} | "
                     f"{points[-1]['robot_time'] / 3600:.1f} h ({points[-1]['x']:,.0f}) |")
    lines.append("")
    if budgets and len(budgets) > 1:
        lines += [f"Note: the CSV mixes training budgets ({', '.join(map(str, budgets))} primitives).", ""]
    if len(trial_counts) > 1:
        lines += [f"Note: the CSV mixes trial counts ({', '.join(map(str, trial_counts))}).", ""]
    settings.results_dir.mkdir(parents=True, exist_ok=True)
    path = settings.results_dir / "paper_table.md"
    _atomic_write_bytes(path, "\n".join(lines).encode())
    write_figure(settings, curves)
    return path


def _shipped_decay_episodes() -> int | None:
    """policy_noise_decay_episodes of tsmpdqn.yml's square entry (None if unreadable), for the report's text."""
    try:
        import yaml

        import sb3_hybrid.zoo

        entries = yaml.safe_load((sb3_hybrid.zoo.hyperparams_dir() / "tsmpdqn.yml").read_text())
        entry = entries[METHODS["tsmpdqn"].env_id("square")]
        return int(entry.get("policy_noise_decay_episodes", 10_000))  # TSMPDQN's default when the file omits it
    except Exception:
        return None


def curve_points(curves: list[dict[str, str]], method: str, horizon: int = TRANSFER_HORIZON) -> list[dict[str, float]]:
    """One method's learning curve over its seeds: per point of the primitive(-equivalent) grid, the mean and std
    of success (0-1), the mean robot time trained so far (s) and the number of seeds, in grid order.

    Robot time differs between seeds at the same grid point (primitives take as long as they run), so it is
    averaged: what a robot would have spent on the way to that point.
    """
    by_x: dict[int, list[tuple[float, float]]] = {}
    for r in curves:
        if r["method"] == method and r["horizon"] == str(horizon):
            # continuous points fall on the same primitive-equivalent grid for every seed; round away float noise
            by_x.setdefault(round(float(r["primitive_equivalent"])), []).append(
                (float(r["success_rate"]), float(r["robot_time"])))
    points = []
    for x in sorted(by_x):
        success = np.array([v[0] for v in by_x[x]])
        points.append({"x": float(x), "mean": float(success.mean()), "std": float(success.std()),
                       "robot_time": float(np.mean([v[1] for v in by_x[x]])), "seeds": float(len(success))})
    return points


def robot_time_to(points: list[dict[str, float]], threshold: float) -> dict[str, float] | None:
    """The first curve point whose mean success over seeds reaches ``threshold`` (0-1), or None."""
    return next((p for p in points if p["mean"] >= threshold - 1e-9), None)


def write_figure(settings: Settings, curves: list[dict[str, str]]) -> Path | None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax_time) = plt.subplots(1, 2, figsize=(13, 4.5), sharey=True)
    plotted = False
    for spec in METHODS.values():
        points = curve_points(curves, spec.name)
        if not points:
            continue
        means = 100 * np.array([p["mean"] for p in points])
        stds = 100 * np.array([p["std"] for p in points])
        low, high = np.clip(means - stds, 0, 100), np.clip(means + stds, 0, 100)
        n = int(max(p["seeds"] for p in points))
        style = "--" if spec.extra else "-"
        xs = [p["x"] for p in points]
        line, = ax.plot(xs, means, style, label=f"{spec.label} ({n} seeds)")
        ax.fill_between(xs, low, high, color=line.get_color(), alpha=0.2)
        hours = [p["robot_time"] / 3600 for p in points]
        ax_time.plot(hours, means, style, color=line.get_color())
        ax_time.fill_between(hours, low, high, color=line.get_color(), alpha=0.2)
        plotted = True
    ax.set_xlabel("training primitives (Continuous: primitives of equal robot time)")
    ax.set_ylabel("deterministic success on the square (%)")
    ax.set_ylim(-2, 102)
    ax.set_title("Learning curves, H = 20")
    ax_time.set_xlabel("simulated robot time trained (h, mean over seeds)")
    ax_time.set_title("The same curves against the robot time each method spent")
    ax_time.grid(alpha=0.3)
    if plotted:
        ax.legend(loc="lower right")
    else:
        ax.text(0.5, 0.5, "no runs yet", ha="center", va="center", transform=ax.transAxes)
    ax.grid(alpha=0.3)
    path = settings.results_dir / "learning_curves.png"
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    _atomic_write_bytes(path, buffer.getvalue())
    return path


# --- Re-evaluation ---------------------------------------------------------------------------------------------

def reevaluate(cells: Sequence[Cell], settings: Settings) -> list[dict[str, Any]]:
    """Load each selected cell's committed model and rerun its evaluation trials; returns one dict per CSV row.

    Each dict holds the row's key, the CSV's success rate, the one measured now and whether they agree within
    sampling error (two binomial standard errors of the CSV's rate over the trials, at least one trial). The
    policy is deterministic and the trials are seeded, so on the same machine and library versions the two
    should be equal; sampling error is what a different CPU or torch build may add.
    """
    _set_one_thread()
    by_key = {_table_key(r): r for r in read_csv(settings.table_csv)}
    results = []
    for cell in cells:
        model_path = settings.models_dir / f"{cell.name}.zip"
        keys = [k for k in cell.row_keys() if k in by_key]
        if not keys or not model_path.is_file():
            continue
        spec = cell.spec
        setup = zoo_setup(spec, cell.horizon, settings)
        model = setup.algo_class.load(model_path, device="cpu")
        for key in keys:
            row = by_key[key]
            trials = int(row["trials"])
            venv = committed_eval_venv(setup, model_path, row["eval_env"])
            rate, _ = run_trials(model, venv, range(EVAL_SEED_BASE, EVAL_SEED_BASE + trials))
            venv.close()
            recorded = float(row["success_rate"])
            tolerance = max(2 * np.sqrt(recorded * (1 - recorded) / trials), 1 / trials)
            results.append({"cell": cell.name, "eval_env": row["eval_env"], "strategy": row["strategy"], "trials": trials,
                            "csv": recorded, "now": rate, "agrees": abs(rate - recorded) <= tolerance + 1e-9})
    return results


# --- Calibration -----------------------------------------------------------------------------------------------

def calibrate(settings: Settings, steps: int) -> None:
    """Measure the time constants and the mean primitive duration with one thread, and print them."""
    _set_one_thread()
    import gymnasium as gym

    import peg_envs  # noqa: F401

    horizon: dict[str, Any] = {HORIZON_KEYWORD: 20}
    env = gym.make("PegSquare-v0", **horizon)
    env.action_space.seed(0)
    env.reset(seed=0)
    durations = []
    for _ in range(1000):
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        durations.append(float(info["duration"]))
        if terminated or truncated:
            env.reset()
    env.close()
    duration = float(np.mean(durations))
    print(f"mean primitive duration under random actions: {duration:.3f} s (1000 primitives)", flush=True)
    settings = dataclasses.replace(settings, primitive_duration_s=duration)
    train, evaluation = {}, {}
    for name in ("tsmpdqn", "mpdqn", "discrete", "continuous"):
        spec = METHODS[name]
        setup = zoo_setup(spec, 20, settings)
        venv = make_venv(setup, spec.env_id("square"), setup.n_envs, 0, evaluation=False)
        hyperparams = setup.manager._preprocess_action_noise(dict(setup.hyperparams), setup.saved_hyperparams, venv)
        model = setup.algo_class(env=venv, seed=0, verbose=0, device="cpu", **hyperparams)
        warmup = int(hyperparams.get("learning_starts", getattr(model, "learning_starts", 0))) + 50
        model.learn(warmup)
        start = time.perf_counter()
        model.learn(steps, reset_num_timesteps=False)
        train[name] = (time.perf_counter() - start) / steps * 1000
        # Evaluation cost is the env's (the policy's forward pass is negligible) and grows with the robot time
        # of the actions; an untrained policy repeats one action (often one stopped by contact at once), so the
        # env is timed under random actions, which span the primitives' durations.
        eval_env = make_venv(setup, spec.env_id("square"), 1, None, evaluation=True)
        eval_env.seed(0)
        eval_env.action_space.seed(0)
        eval_env.reset()
        n_steps, start = 0, time.perf_counter()
        while n_steps < 300:
            eval_env.step([eval_env.action_space.sample()])
            n_steps += 1
        evaluation[name] = (time.perf_counter() - start) / n_steps * 1000
        print(f"{name}: train {train[name]:.1f} s / 1000 steps, evaluation {evaluation[name]:.1f} s / 1000 steps", flush=True)
        venv.close()
        eval_env.close()
    print("paste into benchmarks/paper_table.py:")
    print(f"TRAIN_S_PER_1000 = {{{', '.join(f'{k!r}: {v:.1f}' for k, v in train.items())}}}")
    print(f"EVAL_S_PER_1000 = {{{', '.join(f'{k!r}: {v:.1f}' for k, v in evaluation.items())}}}")
    print(f"PRIMITIVE_DURATION_S = {duration:.2f}")


# --- Command line -------------------------------------------------------------------------------------------

def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _non_negative(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be 0 or more, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None,
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog="See docs/paper_table.md for the protocol, budgets and resuming.")
    parser.add_argument("--budget", type=_positive, default=30_000,
                        help="training primitives per run (default 30000); continuous gets the same robot time")
    parser.add_argument("--trials", type=_positive, default=100, help="evaluation trials per shape (default 100)")
    parser.add_argument("--curve-interval", type=_positive, default=2_500,
                        help="primitives between learning-curve evaluations (default 2500)")
    parser.add_argument("--curve-episodes", type=_positive, default=20, help="episodes per learning-curve point (default 20)")
    parser.add_argument("--ft-actor-steps", type=_non_negative, default=2_500,
                        help="fine-tune phase 1: primitives of actor-only training against frozen Q (default 2500)")
    parser.add_argument("--ft-critic-steps", type=_non_negative, default=7_500,
                        help="fine-tune phase 2: primitives of actor and critic training (default 7500)")
    parser.add_argument("--jobs", type=_positive, default=2, help="cells run at once, one process and one torch thread each")
    parser.add_argument("--only", action="append", nargs="+", default=[], metavar="TERM",
                        help="select cells: key=value[,key=value] (method, horizon, seed, strategy, target; glob values) "
                             "or a glob over cell names; several terms: any may match")
    parser.add_argument("--results-dir", type=Path, default=DEFAULT_RESULTS, help="default: results/ of the repository")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--dry-run", action="store_true", help="print the plan and its estimated time; train nothing")
    mode.add_argument("--report", action="store_true", help="only rewrite paper_table.md and learning_curves.png")
    mode.add_argument("--calibrate", action="store_true", help="measure the time constants (one thread) and print them")
    mode.add_argument("--reevaluate", action="store_true",
                      help="rerun the trials of the selected cells' committed models and compare with their CSV rows")
    parser.add_argument("--calibrate-steps", type=_positive, default=2_000, help="timed training steps per method")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    settings = Settings(results_dir=args.results_dir.resolve(), budget=args.budget, trials=args.trials,
                        curve_interval=args.curve_interval, curve_episodes=args.curve_episodes,
                        ft_actor_steps=args.ft_actor_steps, ft_critic_steps=args.ft_critic_steps)
    if args.ft_actor_steps + args.ft_critic_steps == 0:
        parser.error("--ft-actor-steps and --ft-critic-steps are both 0: fine-tuning would train nothing")
    if args.calibrate:
        calibrate(settings, args.calibrate_steps)
        return 0
    if args.report:
        print(f"wrote {write_report(settings)}")
        return 0
    only = [term for group in args.only for term in group]
    try:
        cells = select_cells(only)
    except ValueError as error:
        parser.error(str(error))
    if args.dry_run:
        print_plan(cells, settings, args.jobs)
        return 0
    if args.reevaluate:
        checked = reevaluate(cells, settings)
        for r in checked:
            print(f"{r['cell']:32s} {r['eval_env']:24s} {r['strategy']:9s} csv {r['csv']:.0%} now {r['now']:.0%} "
                  f"({r['trials']} trials){'' if r['agrees'] else '  DIFFERS beyond sampling error'}")
        if not checked:
            print("no selected cell has both a model and CSV rows")
        return 0 if all(r["agrees"] for r in checked) else 1
    _set_one_thread()
    failed = run_plan(cells, settings, args.jobs)
    print(f"wrote {write_report(settings)}")
    if failed:
        print(f"{failed} cell(s) failed; their logs are in {settings.logs_dir}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

"""One cell on the real-robot path: ``peg-robot-server`` (the twin of the task's shape, a reality gap, the safety
layer) on a free loopback port, ``PegReal-v0`` (or its velocity form) connected to it through the method's own RL Zoo
pipeline, and the model's deterministic trials with each trial's peak contact force."""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import io
import json
import os
import selectors
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from benchmarks.experiments import evaluate, zoo
from benchmarks.experiments.cells import METHODS, TRANSFER_HORIZON, Settings
from peg_envs.robots.base import RobotFault

from .plan import EVAL_SEED_BASE, FORCE_LIMIT_N, SERVER_START_TIMEOUT_S, TASKS, WATCHDOG_S, Cell, parse_gap

REPO = Path(__file__).resolve().parents[2]


class CellError(RuntimeError):
    """A cell that cannot run (a missing model, a shape the twin does not know): the run goes on without it."""


def trial_success(inserted: bool, peak_force: float, force_limit: float = FORCE_LIMIT_N) -> bool:
    """A trial succeeds when the peg went in without the force ever exceeding the limit: a real cell's safety layer
    would have stopped a rammed insertion."""
    return bool(inserted) and peak_force <= force_limit


@dataclasses.dataclass
class Trial:
    inserted: bool
    peak_force: float  # N, the largest norm of the tared force reading over the trial's steps
    steps: int
    fault: bool

    def success(self, force_limit: float = FORCE_LIMIT_N) -> bool:
        return trial_success(self.inserted, self.peak_force, force_limit)


class TrialRecorder(gym.Wrapper):
    """Records each episode's end and the peak force of every state the robot returned during it, and clears a
    latched safety fault before the next reset (the operator's decision on a real cell: here every trial is one).

    A reset that the safety layer stops (the retract out of the last trial's hole jams above the force limit) is
    what an operator clears by hand: the recorder clears the fault, frees the peg (the twin's ``configure``
    resets its physics) and resets again with the same arguments; the last trial counts as a fault."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.trials: list[Trial] = []
        self._peak = 0.0
        self._faulted = False
        robot = self._robot = env.unwrapped.robot  # type: ignore[attr-defined]  # a peg env's
        command = robot.command_twist

        def watched(twist: Any) -> Any:
            state = command(twist)
            self._peak = max(self._peak, float(np.linalg.norm(state.force)))
            return state

        robot.command_twist = watched  # the controller's loop calls it every control period

    def reset(self, **kwargs: Any) -> Any:
        if self._faulted:
            self._robot.reset_fault()
            self._faulted = False
        try:
            obs, info = self.env.reset(**kwargs)
        except RobotFault:
            self._robot.reset_fault()
            hole = self.env.unwrapped.nominal_hole  # type: ignore[attr-defined]  # a peg env's
            self._robot.configure(hole_position=hole.position, hole_yaw=hole.yaw)
            if self.trials:
                self.trials[-1].fault = True
            obs, info = self.env.reset(**kwargs)
        self._peak = 0.0
        return obs, info

    def step(self, action: Any) -> Any:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if terminated or truncated:
            self._faulted = bool(info.get("fault"))
            state = self._robot.read_state()
            peak = max(self._peak, float(np.linalg.norm(state.force)))
            self.trials.append(Trial(bool(info.get("is_success")), peak, int(info.get("n_primitives", 0)), self._faulted))
        return obs, reward, terminated, truncated, info


def split_env_kwargs(cell: Cell, env_kwargs: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """The method's sim env keywords as (PegRealEnv keywords, twin keywords): episode and velocity keywords go to
    the env, task and primitive keywords into its task and primitive objects, scene keywords to the twin, the
    discrete table to its wrapper (``keep_preload`` to the twin's robot, as the discrete ids do)."""
    from peg_envs.config import (
        DiscreteConfig,
        EpisodeConfig,
        PrimitiveConfig,
        RenderConfig,
        SceneConfig,
        TaskConfig,
        VelocityConfig,
        settings_of,
    )
    from peg_envs.task import PegTask

    def keys(cls: type) -> set[str]:
        return {s.keyword for s in settings_of(cls)}

    real: dict[str, Any] = {}
    task: dict[str, Any] = {}
    primitive: dict[str, Any] = {}
    twin: dict[str, Any] = {}
    discrete: dict[str, Any] = {"keep_preload": True} if cell.spec.zoo_algo == "dqn" else {}
    for key, value in env_kwargs.items():
        if key in keys(EpisodeConfig) or (cell.velocity and key in keys(VelocityConfig)):
            real[key] = value
        elif key in keys(TaskConfig):
            task[key] = tuple(value) if isinstance(value, list) else value
        elif key in keys(PrimitiveConfig):
            primitive[key] = value
        elif key in keys(SceneConfig):
            twin[key] = value
        elif cell.spec.zoo_algo == "dqn" and key in keys(DiscreteConfig):
            discrete[key] = value
        elif key not in keys(RenderConfig):
            raise CellError(f"{cell.name}: env keyword {key}={value!r} of the method's file has no place on the real path")
    if "hole_depth" in twin:
        task["goal_depth"] = twin["hole_depth"]
    real["task"] = PegTask(**task)
    real["primitive_config"] = PrimitiveConfig(**primitive)
    if discrete:
        twin["robot_kwargs"] = {"stop_keeps_preload": discrete.pop("keep_preload"), **(twin.get("robot_kwargs") or {})}
        real["discrete"] = discrete
    return real, twin


def check_twin(cell: Cell, twin_kwargs: dict[str, Any]) -> None:
    """Build the task's twin in this process (milliseconds): a shape it does not know fails here, with its reason."""
    from peg_envs.robots.twin import make_twin

    preset, severity = parse_gap(cell.gap)
    try:
        make_twin(shape=TASKS[cell.task].twin_shape, reality_gap=preset, gap_severity=severity, **twin_kwargs).close()
    except (TypeError, ValueError, KeyError) as error:
        raise CellError(f"task {cell.task}: the twin cannot build shape {TASKS[cell.task].twin_shape!r} "
                        f"({type(error).__name__}: {error}); run the other tasks with --tasks") from error


@contextlib.contextmanager
def robot_server(cell: Cell, twin_kwargs: dict[str, Any], force_limit: float = FORCE_LIMIT_N) -> Iterator[str]:
    """``peg-robot-server --robot mujoco`` with the task's twin and the cell's gap on 127.0.0.1, a free port; yields
    its address and always stops it."""
    preset, severity = parse_gap(cell.gap)
    args = ["--robot", "mujoco", "--port", "0", "--host", "127.0.0.1", "--watchdog", str(WATCHDOG_S),
            "--max-force", str(force_limit), "--robot-arg", f"shape={TASKS[cell.task].twin_shape}",
            "--reality-gap", preset, "--gap-severity", str(severity)]
    for key, value in twin_kwargs.items():
        args += ["--robot-arg", f"{key}={json.dumps(value)}"]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH", "")) if p),
           "OMP_NUM_THREADS": "1"}
    with tempfile.TemporaryFile("w+") as stderr:
        process = subprocess.Popen([sys.executable, "-m", "peg_envs.robots.server", *args], stdout=subprocess.PIPE,
                                   stderr=stderr, text=True, env=env)
        try:
            line = ""
            with selectors.DefaultSelector() as selector:
                assert process.stdout is not None
                selector.register(process.stdout, selectors.EVENT_READ)
                deadline = time.monotonic() + SERVER_START_TIMEOUT_S
                while not line and time.monotonic() < deadline and process.poll() is None:
                    if selector.select(timeout=0.2):
                        line = process.stdout.readline()
            if " on " not in line:
                stderr.seek(0)
                raise CellError(f"{cell.name}: peg-robot-server did not start: {line.strip()} {stderr.read().strip()}")
            yield line.rsplit(" on ", 1)[1].split()[0]
        finally:
            if process.poll() is None:
                process.terminate()
                try:
                    process.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait()
            if process.stdout is not None:
                process.stdout.close()


def make_real_env(cell: Cell, address: str, real_kwargs: dict[str, Any]) -> gym.Env:
    """The method's env interface on the real path: PegReal-v0, wrapped in DiscretePrimitives for the discrete
    baseline; PegRealVelocityEnv for the velocity baseline."""
    import peg_envs  # noqa: F401  (registers PegReal-v0)
    from peg_envs.real import PegRealVelocityEnv, configure_twin

    kwargs = dict(real_kwargs)
    discrete = kwargs.pop("discrete", None)
    if cell.velocity:
        env: gym.Env = PegRealVelocityEnv(address, reset_hook=configure_twin, **kwargs)
    else:
        env = gym.make("PegReal-v0", robot=address, reset_hook=configure_twin, disable_env_checker=True, **kwargs)
    if discrete is not None:
        from peg_envs.wrappers import DiscretePrimitives

        env = DiscretePrimitives(env, **discrete)
    return env


@functools.cache
def _zoo_setup(method: str, results_dir: str) -> zoo.ZooSetup:
    """The method's RL Zoo reading of its square entry, once per process (the budget is irrelevant to evaluation)."""
    settings = Settings(Path(results_dir), budget=1, trials=1, curve_interval=1, curve_episodes=1, ft_actor_steps=0,
                        ft_critic_steps=0)
    with contextlib.redirect_stdout(io.StringIO()):  # RL Zoo prints the file's entry; the row says what ran
        return zoo.zoo_setup(METHODS[method], TRANSFER_HORIZON, settings)


def run_cell(cell: Cell, models_dir: Path, trials: int, force_limit: float = FORCE_LIMIT_N) -> dict[str, Any]:
    """Run one cell; its CSV row. Raises CellError when it cannot run."""
    started = time.monotonic()
    model_path = models_dir / f"{cell.model_name}.zip"
    if not model_path.is_file():
        raise CellError(f"{cell.name}: no model {model_path} (the paper table's cell {cell.model_name}: train it with "
                        f"python benchmarks/paper_table.py --only {cell.model_name})")
    zoo.set_one_thread()
    setup = _zoo_setup(cell.method, str(models_dir.parent))
    real_kwargs, twin_kwargs = split_env_kwargs(cell, setup.env_kwargs)
    check_twin(cell, twin_kwargs)
    model = setup.algo_class.load(model_path, device="cpu")
    with robot_server(cell, twin_kwargs, force_limit) as address:
        recorders: list[TrialRecorder] = []

        def make() -> gym.Env:
            recorders.append(TrialRecorder(make_real_env(cell, address, real_kwargs)))
            return recorders[-1]

        env_id = f"SimToRealCell-{os.getpid()}-v0"  # not a Peg id: the registry's Peg ids are the package's
        gym.register(env_id, entry_point=make, disable_env_checker=True)  # type: ignore[arg-type]  # a factory
        try:
            venv = zoo.committed_eval_venv(dataclasses.replace(setup, env_kwargs={}), model_path, env_id)
            try:
                for _ in evaluate.play_episodes(model, venv, range(EVAL_SEED_BASE, EVAL_SEED_BASE + trials)):
                    pass
            finally:
                venv.close()
        finally:
            gym.registry.pop(env_id, None)
    return row(cell, recorders[0].trials[:trials], force_limit, time.monotonic() - started)


def row(cell: Cell, trials: list[Trial], force_limit: float, wall_s: float) -> dict[str, Any]:
    """A cell's CSV row: success (inserted within the force limit), mean steps of the successes, the mean of the
    per-trial peak forces, the inserted rate before the force rule, and counts of rammed and faulted trials."""
    successes = [t for t in trials if t.success(force_limit)]
    n = len(trials)
    return {"method": cell.method, "seed": cell.seed, "task": cell.task, "gap": cell.gap, "trials": n,
            "success_rate": f"{len(successes) / n:.4f}",
            "mean_primitives": f"{np.mean([t.steps for t in successes]):.2f}" if successes else "",
            "max_force_n": f"{np.mean([t.peak_force for t in trials]):.2f}",
            "inserted_rate": f"{sum(t.inserted for t in trials) / n:.4f}",
            "force_failures": sum(t.inserted and not t.success(force_limit) for t in trials),
            "faults": sum(t.fault for t in trials), "wall_s": f"{wall_s:.1f}"}


def worker(cell: Cell, models_dir: str, trials: int, force_limit: float) -> tuple[Cell, dict[str, Any] | None, str]:
    """What --jobs processes run: (cell, row or None, error)."""
    try:
        return cell, run_cell(cell, Path(models_dir), trials, force_limit), ""
    except CellError as error:
        return cell, None, str(error)
    except Exception as error:  # one broken cell must not end the others' run; its reason is reported
        return cell, None, f"{cell.name}: {type(error).__name__}: {error}"

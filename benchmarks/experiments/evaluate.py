"""Seeded deterministic trials, the learning-curve callback, and the re-evaluation of committed models.

The training code calls these through the module (``evaluate.run_trials``), so that a test can stand in for
them in one place.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from typing import Any

import numpy as np

from . import store, zoo
from .cells import CURVE_SEED_BASE, EVAL_SEED_BASE, Cell, Method, Settings
from .zoo import ZooSetup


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


def curve_callback(model_spec: Method, cell: Cell, settings: Settings, setup: ZooSetup, rows: list[dict[str, Any]],
                   seeds: Sequence[int] | None = None, robot_time: float = 0.0) -> Any:
    """The learning-curve callback; ``robot_time`` is what a continued run had trained before (s)."""
    from stable_baselines3.common.callbacks import BaseCallback

    interval = settings.steps(model_spec, settings.curve_interval)
    curve_seeds: Sequence[int] = range(CURVE_SEED_BASE, CURVE_SEED_BASE + settings.curve_episodes) if seeds is None else seeds

    class LearningCurve(BaseCallback):
        """Deterministic success on the fixed curve seeds at step 0 and every `interval` env steps; also sums
        the robot time of the training steps (info["duration"])."""

        def _on_training_start(self) -> None:
            self.robot_time = robot_time
            # a continued run (reset_num_timesteps=False) keeps the grid of the run it continues
            self.next_at = (self.num_timesteps // interval + 1) * interval
            self.env = zoo.make_venv(setup, model_spec.env_id("square"), 1, None, evaluation=True)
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
                zoo.sync_normalization(self.training_env, self.env)
            rate, _ = run_trials(self.model, self.env, curve_seeds)
            rows.append({"method": cell.method, "horizon": cell.horizon, "seed": cell.seed,
                         "train_primitives": self.num_timesteps,
                         "primitive_equivalent": f"{settings.primitive_equivalent(model_spec, self.num_timesteps):.1f}",
                         "robot_time": f"{self.robot_time:.1f}", "success_rate": f"{rate:.4f}"})
            print(f"curve: {self.num_timesteps} steps, robot time {self.robot_time:.0f} s, success {rate:.2f}", flush=True)

    return LearningCurve()


def reevaluate(cells: Sequence[Cell], settings: Settings) -> list[dict[str, Any]]:
    """Load each selected cell's committed model and rerun its evaluation trials; returns one dict per CSV row.

    Each dict holds the row's key, the CSV's success rate, the one measured now and whether they agree within
    sampling error (two binomial standard errors of the CSV's rate over the trials, at least one trial). The
    policy is deterministic and the trials are seeded, so on the same machine and library versions the two
    should be equal; sampling error is what a different CPU or torch build may add.
    """
    zoo.set_one_thread()
    by_key = {store.table_key(r): r for r in store.read_csv(settings.table_csv)}
    results = []
    for cell in cells:
        model_path = settings.models_dir / f"{cell.name}.zip"
        keys = [k for k in cell.row_keys() if k in by_key]
        if not keys or not model_path.is_file():
            continue
        spec = cell.spec
        setup = zoo.zoo_setup(spec, cell.horizon, settings)
        model = setup.algo_class.load(model_path, device="cpu")
        for key in keys:
            row = by_key[key]
            trials = int(row["trials"])
            venv = zoo.committed_eval_venv(setup, model_path, row["eval_env"])
            rate, _ = run_trials(model, venv, range(EVAL_SEED_BASE, EVAL_SEED_BASE + trials))
            venv.close()
            recorded = float(row["success_rate"])
            tolerance = max(2 * np.sqrt(recorded * (1 - recorded) / trials), 1 / trials)
            results.append({"cell": cell.name, "eval_env": row["eval_env"], "strategy": row["strategy"], "trials": trials,
                            "csv": recorded, "now": rate, "agrees": abs(rate - recorded) <= tolerance + 1e-9})
    return results

"""One cell's work: train on the square and evaluate on the three shapes, or fine-tune a square model on one
shape and evaluate it there; each writes its rows under the results lock once it has them all."""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from . import evaluate, store, zoo
from .cells import CURVE_COLUMNS, EVAL_SEED_BASE, SHAPES, TABLE_COLUMNS, Cell, Method, Settings, continued_seeds
from .zoo import ZooSetup


def table_row(cell: Cell, eval_shape: str, strategy: str, trials: int, rate: float, mean_len: float | None,
              train_steps: int, wall: float) -> dict[str, Any]:
    spec = cell.spec
    return {"method": cell.method, "horizon": cell.horizon, "seed": cell.seed, "train_env": spec.env_id("square"),
            "eval_env": spec.env_id(eval_shape), "strategy": strategy, "trials": trials,
            "success_rate": f"{rate:.4f}", "mean_primitives": "" if mean_len is None else f"{mean_len:.2f}",
            "train_primitives": train_steps, "wall_s": f"{wall:.1f}"}


def _eval_seeds(settings: Settings) -> range:
    return range(EVAL_SEED_BASE, EVAL_SEED_BASE + settings.trials)


def train_on_square(setup: ZooSetup, spec: Method, seed: int, steps: int, curve: Any, monitor_dir: str,
                    source: Path | None = None) -> tuple[Any, Any]:
    """Build the model from ``setup`` on the square's training env (or load it from ``source``, a model of the same
    pipeline, with the replay buffer saved beside it) and train it to ``steps`` env steps in all with the curve
    callback and the file's callbacks; returns (model, training env)."""
    env = zoo.make_venv(setup, spec.env_id("square"), setup.n_envs, seed, evaluation=False, monitor_dir=monitor_dir)
    if source is None:
        hyperparams = setup.manager._preprocess_action_noise(dict(setup.hyperparams), setup.saved_hyperparams, env)
        model = setup.algo_class(env=env, seed=seed, verbose=0, device="cpu", **hyperparams)
        model.learn(steps, callback=[curve, *setup.callbacks])
        return model, env
    env = zoo.load_normalization(setup, source, env)
    # seeded as the constructor seeds a new model's env (a fine-tune cell does the same)
    model = setup.algo_class.load(source, env=env, device="cpu")
    model.set_random_seed(seed)
    env.seed(seed)
    buffer = replay_buffer_path(source)
    if buffer.is_file():
        model.load_replay_buffer(buffer)
    else:
        print(f"{source.name}: no replay buffer at {buffer}: continuing with an empty one", flush=True)
    model.learn(steps - model.num_timesteps, callback=[curve, *setup.callbacks], reset_num_timesteps=False)
    return model, env


def replay_buffer_path(model_path: Path) -> Path:
    """Where a training cell that another method continues keeps its replay buffer (ignored by git)."""
    return model_path.with_name(f"{model_path.stem}.replay.pkl")


def _source_curve(settings: Settings, cell: Cell) -> list[dict[str, Any]]:
    """The curve rows of the run ``cell`` continues, as rows of ``cell``'s method (its points before the continuation
    are the same run's)."""
    assert cell.source is not None
    source = Cell(cell.spec.continues or cell.method, cell.horizon, cell.seed)
    return [{**r, "method": cell.method} for r in store.read_csv(settings.curves_csv)
            if store.curve_key(r) == (source.method, str(source.horizon), str(source.seed))]


def train_cell(cell: Cell, settings: Settings) -> list[dict[str, Any]]:
    """Train on the square, save the model, evaluate on the three shapes; write the curve and table rows."""
    spec = cell.spec
    setup = zoo.zoo_setup(spec, cell.horizon, settings)
    print(f"{cell.name}: {setup.config} entry {spec.env_id('square')}: {setup.saved_hyperparams}")
    print(f"{cell.name}: env_kwargs {setup.env_kwargs}, constructor arguments {setup.hyperparams}", flush=True)
    steps = settings.steps(spec, settings.budget) * spec.budget_factor
    curve_rows: list[dict[str, Any]] = []
    model_path = settings.models_dir / f"{cell.name}.zip"
    store.clean_stale_tmp(settings.models_dir, cell.name)
    source = None if cell.source is None else settings.models_dir / f"{cell.source}.zip"
    earlier: list[dict[str, Any]] = []
    robot_time = 0.0
    if source is not None:
        done = int(setup.algo_class.load(source, device="cpu").num_timesteps)
        source_curve = [r for r in _source_curve(settings, cell) if int(r["train_primitives"]) <= done]
        # the point at the source's end is measured again when the continuation starts; its robot time carries on
        earlier = [r for r in source_curve if int(r["train_primitives"]) < done]
        last = max(source_curve, key=lambda r: int(r["train_primitives"]), default=None)
        robot_time = 0.0 if last is None else float(last["robot_time"])
        if last is None or int(last["train_primitives"]) != done:
            print(f"{cell.name}: the source curve has no point at the model's {done} steps: robot time is counted "
                  f"from {robot_time:.0f} s", flush=True)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix=f"paper_table_{cell.name}_") as work:
        curve = evaluate.curve_callback(spec, cell, settings, setup, curve_rows, robot_time=robot_time)
        model, env = train_on_square(setup, spec, cell.seed, steps, curve, work, source)
        train_wall = time.perf_counter() - start
        store.save_model_atomic(model, model_path)
        if cell.seed in continued_seeds(cell.method):
            model.save_replay_buffer(replay_buffer_path(model_path))
        curve_rows = [*earlier, *curve_rows]
        rows = []
        for shape in SHAPES:
            t0 = time.perf_counter()
            venv = zoo.make_venv(setup, spec.env_id(shape), 1, None, evaluation=True)
            if setup.normalize:
                zoo.sync_normalization(model.get_env(), venv)
            rate, mean_len = evaluate.run_trials(model, venv, _eval_seeds(settings))
            venv.close()
            wall = time.perf_counter() - t0 + (train_wall if shape == "square" else 0.0)
            rows.append(table_row(cell, shape, "scratch" if shape == "square" else "direct", settings.trials, rate,
                                  mean_len, model.num_timesteps, wall))
            print(f"{cell.name}: {shape} success {rate:.3f}", flush=True)
        env.close()
    with store.results_lock(settings):
        # curves first: if a kill falls between the two writes the cell is not done and reruns, and its
        # curve rows are replaced, not duplicated
        store.replace_rows(settings.curves_csv, CURVE_COLUMNS, curve_rows, store.curve_key)
        store.replace_rows(settings.table_csv, TABLE_COLUMNS, rows, store.table_key)
    return rows


def fine_tune_cell(cell: Cell, settings: Settings, fine_tune: Callable[..., Any]) -> list[dict[str, Any]]:
    """From the square model: sb3_hybrid.fine_tune on the target shape, save, evaluate on it, write the row."""
    spec = cell.spec
    setup = zoo.zoo_setup(spec, cell.horizon, settings)  # the square's pipeline, as the model was trained with
    source = settings.models_dir / f"{cell.source_name}.zip"
    source_rows = [r for r in store.read_csv(settings.table_csv)
                   if store.table_key(r) == Cell(cell.method, cell.horizon, cell.seed).row_keys()[0]]
    source_steps = int(source_rows[0]["train_primitives"]) if source_rows else 0
    model_path = settings.models_dir / f"{cell.name}.zip"
    store.clean_stale_tmp(settings.models_dir, cell.name)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix=f"paper_table_{cell.name}_") as work:
        env = zoo.make_venv(setup, spec.env_id(cell.target), setup.n_envs, cell.seed, evaluation=False, monitor_dir=work)
        env = zoo.load_normalization(setup, source, env)
        model = setup.algo_class.load(source, env=env, device="cpu")
        tuned = fine_tune(model, env, actor_steps=settings.ft_actor_steps, critic_steps=settings.ft_critic_steps,
                          reset_actor=True)
        model = tuned if tuned is not None else model
        store.save_model_atomic(model, model_path)
        venv = zoo.make_venv(setup, spec.env_id(cell.target), 1, None, evaluation=True)
        if setup.normalize:
            zoo.sync_normalization(model.get_env(), venv)
        rate, mean_len = evaluate.run_trials(model, venv, _eval_seeds(settings))
        venv.close()
        env.close()
    row = table_row(cell, cell.target, "fine_tune", settings.trials, rate, mean_len,
                    source_steps + settings.ft_actor_steps + settings.ft_critic_steps, time.perf_counter() - start)
    print(f"{cell.name}: {cell.target} success after fine-tuning {rate:.3f}", flush=True)
    with store.results_lock(settings):
        store.replace_rows(settings.table_csv, TABLE_COLUMNS, [row], store.table_key)
    return [row]


"""The paper table (benchmarks.experiments, run as benchmarks/paper_table.py) on tiny budgets: CSV layout, resuming,
--dry-run, --only, the report, fine-tune cells."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks import baseline_pilots, failure_modes
from benchmarks.experiments import cells, cli, evaluate, figure, plan, schedule, store, zoo
from benchmarks.experiments.cells import METHODS, Cell, Settings
from benchmarks.experiments.curves import curve_points, robot_time_to

REPO = Path(__file__).resolve().parent.parent
SCRIPT = REPO / "benchmarks" / "paper_table.py"
TINY = ["--budget", "200", "--trials", "2", "--curve-interval", "100", "--curve-episodes", "1",
        "--ft-actor-steps", "60", "--ft-critic-steps", "60", "--jobs", "1"]
CELL = ["--only", "method=tsmpdqn,horizon=10,seed=0"]



def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=300, cwd=REPO)


def _rows(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with open(path, newline="") as handle:
        reader = csv.DictReader(handle)
        return list(reader.fieldnames or []), list(reader)


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, subprocess.CompletedProcess[str]]:
    """One tiny training cell (TS-MP-DQN, H = 10, seed 0) through the command line."""
    results = tmp_path_factory.mktemp("results")
    done = _run(*TINY, *CELL, "--results-dir", str(results))
    assert done.returncode == 0, done.stdout + done.stderr
    return results, done


def test_training_cell_writes_rows_model_curves_and_report(trained):
    results, _ = trained
    columns, rows = _rows(results / "paper_table.csv")
    assert columns == list(cells.TABLE_COLUMNS)
    assert [(r["eval_env"], r["strategy"]) for r in rows] == [
        ("PegSquare-v0", "scratch"), ("PegTriangle-v0", "direct"), ("PegPentagon-v0", "direct")]
    for row in rows:
        assert (row["method"], row["horizon"], row["seed"], row["train_env"]) == ("tsmpdqn", "10", "0", "PegSquare-v0")
        assert row["trials"] == "2" and row["train_primitives"] == "200"
        assert 0.0 <= float(row["success_rate"]) <= 1.0
        assert float(row["wall_s"]) >= 0.0
        # mean_primitives is per successful trial: empty without one, else within the horizon
        assert row["mean_primitives"] == "" or 1 <= float(row["mean_primitives"]) <= 10
    # the training time is charged to the square row, which therefore took longer than an evaluation alone
    assert float(rows[0]["wall_s"]) > float(rows[1]["wall_s"])

    model = results / "models" / "tsmpdqn_H10_seed0.zip"
    from sb3_hybrid import TSMPDQN

    assert TSMPDQN.load(model, device="cpu").num_timesteps == 200
    assert not [p for p in results.rglob("*") if ".tmp-" in p.name]  # temporary names were all renamed

    curve_columns, curve = _rows(results / "learning_curves.csv")
    assert curve_columns == list(cells.CURVE_COLUMNS)
    assert [int(r["train_primitives"]) for r in curve] == [0, 100, 200]
    assert float(curve[-1]["robot_time"]) > float(curve[1]["robot_time"]) > 0.0  # summed info["duration"]

    report = (results / "paper_table.md").read_text()
    assert "| 10 | TS-MP-DQN | square | scratch |" in report and "| 87.4 |" in report
    square_line = next(line for line in report.splitlines() if line.startswith("| 10 | TS-MP-DQN | square"))
    assert "| 1 (missing 1, 2, 3, 4) |" in square_line and ("below the paper" in square_line or "above" in square_line)
    assert "no runs yet" in next(line for line in report.splitlines() if line.startswith("| 20 | MP-DQN | square"))
    assert "transferred directly" in report
    assert (results / "learning_curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_rerun_skips_finished_cell(trained):
    results, _ = trained
    before = (results / "paper_table.csv").read_bytes()
    model_mtime = (results / "models" / "tsmpdqn_H10_seed0.zip").stat().st_mtime_ns
    again = _run(*TINY, *CELL, "--results-dir", str(results))
    assert again.returncode == 0, again.stderr
    assert "1 done" in again.stdout and "tsmpdqn_H10_seed0: done" not in again.stdout.split("cells:")[1]
    assert (results / "paper_table.csv").read_bytes() == before
    assert (results / "models" / "tsmpdqn_H10_seed0.zip").stat().st_mtime_ns == model_mtime


def test_cell_finished_by_another_process_after_this_ones_plan_is_not_run_again(trained):
    # two processes that finish their cells together each find the other's cell unlocked when they reach it in
    # their queue (planned before it was done): the rows decide, not the lock
    results, _ = trained
    before = (results / "paper_table.csv").read_bytes()
    log = results / "logs" / "tsmpdqn_H10_seed0.log"
    log_before = log.read_bytes()
    settings = Settings(results, 200, 2, 100, 1, 100, 100)
    assert schedule.run_cell(Cell("tsmpdqn", 10, 0), settings) == ("skipped", "finished in another process")
    assert (results / "paper_table.csv").read_bytes() == before and log.read_bytes() == log_before


def test_dry_run_prints_plan_and_trains_nothing(tmp_path):
    done = _run("--dry-run", "--results-dir", str(tmp_path))
    assert done.returncode == 0, done.stderr
    out = done.stdout
    for name in ("tsmpdqn_H10_seed0", "discrete_H20_seed4", "continuous_H20_seed0", "mpdqn_H20_seed4_ft_pentagon"):
        assert name in out
    assert "continuous_H10" not in out and "tsmpdqn_scaled" not in out  # continuous at H = 20 only; extras on request
    assert "cells: " in out and "(of 55)" in out and "at --jobs 2" in out
    assert list(tmp_path.iterdir()) == []


def test_only_selection():
    names = {c.name for c in cells.select_cells(["method=tsmpdqn,horizon=20,strategy=scratch"])}
    assert names == {f"tsmpdqn_H20_seed{s}" for s in range(5)}
    assert len(cells.select_cells(["horizon=20"])) == 4 * 5 + 20  # the paper's H = 20 cells, not tsmpdqn_scaled
    assert {c.method for c in cells.select_cells(["method=tsmpdqn_scaled"])} == {"tsmpdqn_scaled"}
    # the extra methods, each only when named
    for method in ("tsmpdqn_shaped", "mpdqn_shaped", "discrete_shaped", "continuous_unshaped"):
        assert {c.name for c in cells.select_cells([f"method={method}"])} == {f"{method}_H20_seed{s}" for s in range(5)}
    assert {c.name for c in cells.select_cells(["method=continuous_unshaped_4x"])} == {
        "continuous_unshaped_4x_H20_seed0", "continuous_unshaped_4x_H20_seed1"}
    ablation = {c.name for c in cells.select_cells(["method=tsmpdqn_file_schedule"])}
    assert ablation == {c.name.replace("tsmpdqn_", "tsmpdqn_file_schedule_", 1)
                        for c in cells.select_cells(["method=tsmpdqn"])}
    assert len(ablation) == 10 + 10
    assert {c.name for c in cells.select_cells(["*_seed3_ft_*"])} == {
        f"{m}_H20_seed3_ft_{s}" for m in ("tsmpdqn", "mpdqn") for s in ("triangle", "pentagon")}
    with pytest.raises(ValueError, match="key=value"):
        cells.select_cells(["algo=tsmpdqn"])
    with pytest.raises(ValueError, match="selects no cell"):
        cells.select_cells(["method=continuous,horizon=10"])
    bad = _run("--dry-run", "--only", "colour=red")
    assert bad.returncode == 2 and "key=value" in bad.stderr
    assert _run("--budget", "0", "--dry-run").returncode == 2


def test_equal_information_methods_and_the_continued_cells():
    information = {m.name: m.information for m in METHODS.values()}
    for _label, own, shaped in cells.HEADLINE:
        assert information[own] == "env_reward" and information[shaped] == "shaped"
        assert METHODS[own].zoo_algo == METHODS[shaped].zoo_algo and METHODS[own].env_template == METHODS[shaped].env_template
        assert METHODS[shaped].horizons == METHODS[own].horizons[-1:] == (20,)
    # a continued cell starts from its source's model, is planned after it, and keeps the CSV's columns
    long = Cell("continuous_unshaped_4x", 20, 1)
    assert long.source == "continuous_unshaped_H20_seed1" and long.spec.budget_factor == 4
    assert Cell("continuous_unshaped", 20, 1).source is None and Cell("tsmpdqn", 20, 0, "fine_tune", "triangle").source
    assert cells.continued_seeds("continuous_unshaped") == {0, 1} and cells.continued_seeds("continuous") == set()
    settings = Settings(Path("/nonexistent"), 30_000, 100, 2_500, 20, 2_500, 7_500)
    assert plan.cell_status(long, settings, set(), set(), "") == "needs-source"
    assert plan.cell_status(long, settings, set(), {"continuous_unshaped_H20_seed1"}, "") == "todo"
    source = plan.estimate_seconds(Cell("continuous_unshaped", 20, 1), settings)
    assert plan.estimate_seconds(long, settings) == pytest.approx(3 * source, rel=0.05)  # trains 3 budgets more


def _wrappers(setup, env_id: str) -> tuple[list[tuple[str, dict[str, float]]], float, dict]:
    """(wrapper classes with their reward settings, outermost first; the reward to go's discount; env_kwargs)."""
    venv = zoo.make_venv(setup, env_id, 1, 0, evaluation=True)
    env, names = venv.envs[0], []
    while hasattr(env, "env"):
        settings = {k: getattr(env, k) for k in ("scale", "gamma") if hasattr(env, k)}
        if type(env).__name__ != "Monitor":
            names.append((type(env).__name__, settings))
        env = env.env
    discount = env.unwrapped.task.reward_to_go_discount
    venv.close()
    return names, discount, setup.env_kwargs


def _same(a: dict, b: dict) -> bool:
    """Constructor arguments equal (schedules, which RL Zoo builds anew each time, by their repr)."""
    return a.keys() == b.keys() and all(repr(a[k]) == repr(b[k]) for k in a)


def test_shaped_methods_get_exactly_continuouss_potential_scale_and_discount():
    import yaml

    settings = Settings(Path("/nonexistent"), 30_000, 1, 1, 1, 1, 1)
    raw = yaml.safe_load((REPO / "hyperparams" / "sac.yml").read_text())["PegSquareVelocity-v0"]
    continuous, continuous_discount, _ = _wrappers(zoo.zoo_setup(METHODS["continuous"], 20, settings),
                                                   "PegSquareVelocity-v0")
    reward_wrappers = [(n, s) for n, s in continuous if n in ("ScaleReward", "PotentialShaping")]
    # as sac.yml lists them, RL Zoo's order: the first listed innermost
    listed = [next(iter(w)).rsplit(".", 1)[1] for w in raw["env_wrapper"]]
    assert [n for n, _ in reward_wrappers] == listed[::-1]
    assert dict(reward_wrappers) == {"ScaleReward": {"scale": 0.001}, "PotentialShaping": {"scale": 1.0, "gamma": 1.0}}
    assert continuous_discount == raw["env_kwargs"]["reward_to_go_discount"] == 0.95
    for shaped, own in (("tsmpdqn_shaped", "tsmpdqn"), ("mpdqn_shaped", "mpdqn"), ("discrete_shaped", "discrete")):
        spec = METHODS[shaped]
        setup = zoo.zoo_setup(spec, 20, settings)
        own_setup = zoo.zoo_setup(METHODS[own], 20, settings)
        for shape in cells.SHAPES:  # the direct transfer sees the same reward settings
            names, discount, env_kwargs = _wrappers(setup, spec.env_id(shape))
            assert [w for w in names if w[0] in ("ScaleReward", "PotentialShaping")] == reward_wrappers
            assert discount == continuous_discount
        # nothing else of the method's file changes
        assert env_kwargs == {**own_setup.env_kwargs, "reward_to_go_discount": continuous_discount}
        assert _same(setup.hyperparams, own_setup.hyperparams)
        own_names, own_discount, _ = _wrappers(own_setup, spec.env_id("square"))
        assert not [n for n, _ in own_names if n in ("ScaleReward", "PotentialShaping")] and own_discount == 1.0
    # Continuous on the env's reward: no reward wrapper, the reward to go as the primitive methods' envs have it
    for method in ("continuous_unshaped", "continuous_unshaped_4x"):
        setup = zoo.zoo_setup(METHODS[method], 20, settings)
        names, discount, env_kwargs = _wrappers(setup, "PegSquareVelocity-v0")
        assert not [n for n, _ in names if n in ("ScaleReward", "PotentialShaping")]
        assert discount == _wrappers(zoo.zoo_setup(METHODS["tsmpdqn"], 20, settings), "PegSquare-v0")[1] == 1.0
        assert "reward_to_go_discount" not in env_kwargs and env_kwargs["rotation_axes"] == raw["env_kwargs"]["rotation_axes"]
        assert _same(setup.hyperparams, zoo.zoo_setup(METHODS["continuous"], 20, settings).hyperparams)


def test_headline_shows_pending_cells_and_orders_the_rest(tmp_path):
    from benchmarks.experiments import report

    def rows(method: str, env: str, rates: list[float]) -> list[dict[str, str]]:
        return [{"method": method, "horizon": "20", "seed": str(s), "train_env": env, "eval_env": env,
                 "strategy": "scratch", "trials": "100", "success_rate": str(r), "mean_primitives": "5",
                 "train_primitives": "30000", "wall_s": "1"} for s, r in enumerate(rates)]

    table = rows("mpdqn", "PegSquare-v0", [0.9, 0.8]) + rows("mpdqn_shaped", "PegSquare-v0", [1.0, 1.0]) + \
        rows("continuous", "PegSquareVelocity-v0", [0.5]) + rows("discrete", "PegSquareDiscrete-v0", [0.95])
    settings = Settings(tmp_path, 30_000, 100, 2_500, 20, 2_500, 7_500)
    text = report.render(settings, table, [])
    head = text.split("**Protocol")[0]
    assert "| MP-DQN | 85.0 ± 7.1 (2 of 5 seeds) | pending | pending | 100.0 ± 0.0 (2 of 5 seeds) |" in head
    assert "| TS-MP-DQN | pending | pending | pending | pending | pending | pending |" in head
    assert ("On the env's reward, by success on the square: Discrete 95.0% (1 seed) > MP-DQN 85.0% (2 seeds); "
            "pending: TS-MP-DQN, Continuous.") in head
    assert "With shaping, by success on the square: MP-DQN 100.0% (2 seeds) > Continuous 50.0% (1 seed)" in head
    assert "MP-DQN +15.0" in head and "TS-MP-DQN pending" in head
    assert "| Continuous, env reward, 4x budget | 0 | pending | pending | pending |" in head


def test_fine_tune_cells_pending_without_fine_tune(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(zoo, "load_fine_tune", lambda: (None, "sb3_hybrid.fine_tune is not importable yet (test)"))
    assert cli.main(["--dry-run", "--results-dir", str(tmp_path), "--only", "strategy=fine_tune"]) == 0
    out = capsys.readouterr().out
    assert "PENDING: sb3_hybrid.fine_tune is not importable yet (test)" in out
    assert "tsmpdqn_H20_seed0_ft_triangle" in out and "20 pending" in out


def test_zoo_files_are_read_as_rl_zoo_reads_them():
    settings = Settings(Path("/nonexistent"), budget=30_000, trials=1, curve_interval=1, curve_episodes=1,
                           ft_actor_steps=1, ft_critic_steps=1)
    import yaml
    from torch import nn

    # whatever dqn.yml says (it may be retuned): strings are eval'd as RL Zoo does, the rest passed as written
    raw = yaml.safe_load((REPO / "hyperparams" / "dqn.yml").read_text())["PegSquareDiscrete-v0"]
    discrete = zoo.zoo_setup(METHODS["discrete"], 10, settings)
    for key in ("policy_kwargs",):
        if isinstance(raw.get(key), str):
            assert discrete.hyperparams[key] == eval(raw[key], {"nn": nn})
    if isinstance(raw.get("monitor_kwargs"), str):
        assert discrete.monitor_kwargs == eval(raw["monitor_kwargs"])
    assert "n_timesteps" not in discrete.hyperparams and "env_kwargs" not in discrete.hyperparams
    assert discrete.env_kwargs == {**(raw.get("env_kwargs") or {}), "max_primitives": 10}
    velocity = zoo.zoo_setup(METHODS["continuous"], 20, settings)
    assert velocity.algo_class.__name__ == "SAC" and velocity.env_kwargs["max_primitives"] == 20
    scaled = zoo.zoo_setup(METHODS["tsmpdqn_scaled"], 20, settings)
    shipped = zoo.zoo_setup(METHODS["tsmpdqn"], 20, settings)
    file_schedule = zoo.zoo_setup(METHODS["tsmpdqn_file_schedule"], 20, settings)
    assert scaled.hyperparams["policy_noise_decay_episodes"] == 30_000 // 20
    # the file as it ships: whatever it says, as RL Zoo reads it (no absolute schedule since the fraction came)
    raw_tsmpdqn = yaml.safe_load((REPO / "hyperparams" / "tsmpdqn.yml").read_text())["PegSquare-v0"]
    assert shipped.hyperparams.get("policy_noise_decay_episodes") == raw_tsmpdqn.get("policy_noise_decay_episodes")
    assert "policy_noise_decay_episodes" not in raw_tsmpdqn and raw_tsmpdqn["policy_noise_decay_fraction"] == 1.0
    # the ablation: the file with the absolute 10,000 episodes it had before, and nothing else changed
    assert _same(file_schedule.hyperparams, {**shipped.hyperparams, "policy_noise_decay_episodes": 10_000})
    assert file_schedule.env_kwargs == shipped.env_kwargs
    # the continuous budget is the same robot time: steps x step duration = primitives x mean primitive duration
    steps = settings.steps(METHODS["continuous"], 30_000)
    assert steps * cells.velocity_step_duration() == pytest.approx(30_000 * cells.PRIMITIVE_DURATION_S, rel=1e-3)


def test_continuous_cells_train_and_transfer_through_sac_yml_env_kwargs_and_wrappers():
    import yaml

    settings = Settings(Path("/nonexistent"), budget=30_000, trials=1, curve_interval=1, curve_episodes=1,
                           ft_actor_steps=1, ft_critic_steps=1)
    raw = yaml.safe_load((REPO / "hyperparams" / "sac.yml").read_text())["PegSquareVelocity-v0"]
    wrappers = [next(iter(w)).rsplit(".", 1)[1] for w in raw.get("env_wrapper") or []]
    axes = (raw.get("env_kwargs") or {}).get("rotation_axes", "xyz")
    setup = zoo.zoo_setup(METHODS["continuous"], 20, settings)
    for shape in ("square", "triangle"):  # the direct transfer's env must take the square model's actions
        venv = zoo.make_venv(setup, METHODS["continuous"].env_id(shape), 1, 0, evaluation=True)
        assert venv.action_space.shape == (3 + len(axes),)
        env, names = venv.envs[0], []
        while hasattr(env, "env"):
            names.append(type(env).__name__)
            env = env.env
        # RL Zoo applies the listed wrappers in order around the Monitor: the last one is outermost
        assert names[: len(wrappers)] == wrappers[::-1] and names[len(wrappers)] == "Monitor"
        venv.close()


def test_fine_tune_cell_and_interrupted_cell(trained, tmp_path, monkeypatch):
    """A fine-tune cell from the trained square model (with a stand-in for sb3_hybrid.fine_tune, so that this
    tests the runner, not the algorithm), and a cell that dies half way leaves no row."""
    import shutil

    results = tmp_path / "results"
    shutil.copytree(trained[0], results)
    calls = []

    def fake_fine_tune(model, env, actor_steps, critic_steps, reset_actor=True, **kwargs):
        calls.append((actor_steps, critic_steps, reset_actor, env.envs[0].unwrapped.spec.id))
        model.learn(actor_steps + critic_steps)
        return model

    monkeypatch.setattr(zoo, "load_fine_tune", lambda: (fake_fine_tune, ""))
    monkeypatch.setattr(zoo, "set_one_thread", lambda: None)  # leave this test process's torch threads alone
    monkeypatch.setattr(cells, "TRANSFER_HORIZON", 10)  # fine-tune the H = 10 model the fixture trained
    monkeypatch.setattr(cells, "SEEDS", (0,))
    argv = [*TINY, "--results-dir", str(results)]
    assert cli.main([*argv, "--only", "tsmpdqn_H10_seed0_ft_triangle"]) == 0
    assert calls == [(60, 60, True, "PegTriangle-v0")]
    _, rows = _rows(results / "paper_table.csv")
    tuned = [r for r in rows if r["strategy"] == "fine_tune"]
    assert [(r["eval_env"], r["train_env"], r["train_primitives"], r["trials"]) for r in tuned] == [
        ("PegTriangle-v0", "PegSquare-v0", str(200 + 60 + 60), "2")]
    assert (results / "models" / "tsmpdqn_H10_seed0_ft_triangle.zip").is_file()
    assert len(rows) == 4  # the fixture's three rows are kept

    run_trials = evaluate.run_trials
    evaluations = []

    def dies_after_the_square(*args, **kwargs):
        # 3 curve points (0, 100, 200 primitives), the square's 2 trials, then death before the triangle
        evaluations.append(1)
        if len(evaluations) == 5:
            raise RuntimeError("killed in the evaluation")
        return run_trials(*args, **kwargs)

    monkeypatch.setattr(evaluate, "run_trials", dies_after_the_square)
    assert cli.main([*argv, "--only", "method=mpdqn,horizon=10,seed=0"]) == 1
    _, after = _rows(results / "paper_table.csv")
    assert after == rows  # no row of the dead cell, not even the square's, nor a curve of it
    assert {r["method"] for r in _rows(results / "learning_curves.csv")[1]} == {"tsmpdqn"}
    cell = Cell("mpdqn", 10, 0)
    settings = Settings(results, 200, 2, 100, 1, 60, 60)
    done_keys = {store.table_key(r) for r in after}
    assert plan.cell_status(cell, settings, done_keys, set(), "") == "todo"  # a rerun trains it again
    assert "killed in the evaluation" in (results / "logs" / "mpdqn_H10_seed0.log").read_text()
    assert not [p for p in results.rglob("*") if ".tmp-" in p.name]


def test_pilot_report_draws_one_panel_per_method_and_horizon(tmp_path):
    pilots = subprocess.run([sys.executable, str(REPO / "benchmarks" / "baseline_pilots.py"), "--report",
                             "--results-dir", str(tmp_path)], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert pilots.returncode == 0, pilots.stderr
    assert "wrote None" in pilots.stdout and not (tmp_path / "pilot_curves.png").exists()
    columns = "method,horizon,variant,seed,train_steps,primitive_equivalent,success_rate\n"
    rows = [f"{m},{h},{v},{s},{x},{x}.0,{r}\n" for m, h in (("discrete", 20), ("tsmpdqn", 10)) for v in ("shipped", "other")
            for s in (100, 101) for x, r in ((0, 0.0), (2500, 0.5))]
    (tmp_path / "pilot_curves.csv").write_text(columns + "".join(rows))
    pilots = subprocess.run([sys.executable, str(REPO / "benchmarks" / "baseline_pilots.py"), "--report",
                             "--results-dir", str(tmp_path)], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert pilots.returncode == 0, pilots.stderr
    import matplotlib.image

    image = matplotlib.image.imread(tmp_path / "pilot_curves.png")
    assert image.shape[1] > 1.6 * image.shape[0]  # two panels side by side, each about as tall as wide


def test_committed_model_reproduces_its_csv_row():
    """A committed model, re-evaluated on its seeded trials, gives its CSV row's success."""
    settings = Settings(cells.DEFAULT_RESULTS, 30_000, 100, 2_500, 20, 2_500, 7_500)
    # the committed fine-tune row nearest 50%: at 0% or 100% a model or env mismatch would mostly go unseen
    rows = [r for r in store.read_csv(settings.table_csv) if r["strategy"] == "fine_tune"]
    assert rows, "results/paper_table.csv has no fine-tune rows"
    row = min(rows, key=lambda r: abs(float(r["success_rate"]) - 0.5))
    cell = Cell(row["method"], int(row["horizon"]), int(row["seed"]), "fine_tune",
                   next(s for s in cells.SHAPES if METHODS[row["method"]].env_id(s) == row["eval_env"]))
    assert (settings.models_dir / f"{cell.name}.zip").is_file(), f"results/models/{cell.name}.zip is not committed"
    (checked,) = evaluate.reevaluate([cell], settings)
    assert checked["trials"] == int(row["trials"]) and checked["csv"] == float(row["success_rate"])
    assert checked["agrees"], checked


def test_failure_modes_tells_a_stall_from_a_moving_failure():
    """benchmarks.failure_modes: a zero-force insertion ends at once and repeats (a stall); a translation
    that runs its full travel every time fails by running out of primitives (truncated)."""
    import gymnasium as gym
    import numpy as np
    from stable_baselines3.common.vec_env import DummyVecEnv

    class Constant:
        def __init__(self, k: int, x: list[float]) -> None:
            self.action = (k, np.asarray(x, dtype=np.float32))

        def predict(self, obs, deterministic=True):
            return [self.action], None

    import peg_envs  # noqa: F401  (registers the ids)

    venv = DummyVecEnv([lambda: gym.make("PegSquare-v0", max_primitives=6)])
    stall = failure_modes.classify(Constant(2, [0] * 9), venv, [0, 1], stall_window=5, stall_travel=5e-4)
    assert stall["classes"] == {"stall": 2} and stall["stall_primitives"] == {"insertion": 2}
    # alternate +x and -x at full speed: 25 mm each way, never near the hole's bottom
    flip = Constant(0, [1, 0, 0, 5, 0, 0, 0, 0, 0])
    original = flip.predict

    def alternating(obs, deterministic=True):
        flip.action[1][0] *= -1
        return original(obs, deterministic)

    flip.predict = alternating  # type: ignore[method-assign]
    moving = failure_modes.classify(flip, venv, [0], stall_window=5, stall_travel=5e-4)
    assert moving["classes"] == {"truncated": 1} and moving["distances"][0] > 1.0
    venv.close()


def test_robot_time_curves_average_seeds_and_find_the_first_point_at_a_threshold(tmp_path):
    def row(method: str, seed: int, x: int, robot_time: float, success: float, horizon: int = 20) -> dict[str, str]:
        return {"method": method, "horizon": str(horizon), "seed": str(seed), "train_primitives": str(x),
                "primitive_equivalent": f"{x}.0", "robot_time": str(robot_time), "success_rate": str(success)}

    curves = [row("tsmpdqn", 0, 0, 0.0, 0.0), row("tsmpdqn", 1, 0, 0.0, 0.0),
              row("tsmpdqn", 0, 100, 150.0, 0.6), row("tsmpdqn", 1, 100, 250.0, 0.2),
              row("tsmpdqn", 0, 200, 300.0, 1.0), row("tsmpdqn", 1, 200, 500.0, 0.8),
              row("tsmpdqn", 0, 100, 9e9, 0.0, horizon=10), row("mpdqn", 0, 100, 9e9, 1.0)]
    points = curve_points(curves, "tsmpdqn")
    assert [p["x"] for p in points] == [0.0, 100.0, 200.0]
    assert points[1]["robot_time"] == pytest.approx(200.0) and points[1]["mean"] == pytest.approx(0.4)
    assert points[1]["std"] == pytest.approx(0.2) and points[1]["seeds"] == 2
    assert robot_time_to(points, 0.4)["x"] == 100.0  # reaching the threshold counts
    assert robot_time_to(points, 0.5)["robot_time"] == pytest.approx(400.0)
    assert robot_time_to(points, 0.95) is None
    settings = Settings(tmp_path, 200, 2, 100, 1, 60, 60)
    figure.write_figure(settings, curves)
    import matplotlib.image

    image = matplotlib.image.imread(tmp_path / "learning_curves.png")
    # two rows of two panels: the env's reward and shaping, each against primitives and robot time
    assert 1.2 * image.shape[0] < image.shape[1] < 2 * image.shape[0]


def test_sac_ablation_pilots_each_drop_one_change_of_the_shipped_file():
    pilots = baseline_pilots
    settings = Settings(Path("/nonexistent"), budget=30_000, trials=1, curve_interval=1, curve_episodes=1,
                           ft_actor_steps=1, ft_critic_steps=1)
    method = METHODS["continuous"]

    def built(variant: str) -> tuple[int, float, list[str]]:
        overrides = pilots.VARIANTS["continuous"][variant]
        setup = zoo.zoo_setup(method, 20, settings, overrides=dict(overrides) or None)
        venv = zoo.make_venv(setup, method.env_id("square"), 1, 0, evaluation=True)
        env, names = venv.envs[0], []
        while hasattr(env, "env"):
            names.append(type(env).__name__)
            env = env.env
        facts = (venv.action_space.shape[0], env.unwrapped.task.reward_to_go_discount, names)
        venv.close()
        return facts

    shipped = built("shipped")
    assert shipped[0] == 4 and shipped[1] == 0.95 and {"ScaleReward", "PotentialShaping"} <= set(shipped[2])
    assert built("shipped_6d") == (6, shipped[1], shipped[2])
    assert built("shipped_undiscounted") == (shipped[0], 1.0, shipped[2])
    unshaped = built("shipped_unshaped")
    assert unshaped[:2] == shipped[:2] and "PotentialShaping" not in unshaped[2] and "ScaleReward" in unshaped[2]


def test_continued_cell_trains_on_from_its_source_with_its_replay_buffer(tmp_path, monkeypatch):
    """continuous_unshaped_4x: from the source's model and replay buffer to 4x the budget; its curve holds the
    source's points, then its own, on one grid, with the robot time carried on."""
    monkeypatch.setattr(zoo, "set_one_thread", lambda: None)
    results = tmp_path / "results"
    argv = ["--budget", "40", "--trials", "1", "--curve-interval", "20", "--curve-episodes", "1", "--jobs", "1",
            "--results-dir", str(results)]
    assert cli.main([*argv, "--only", "continuous_unshaped_4x_H20_seed0"]) == 0  # no source yet: skipped
    assert not (results / "models" / "continuous_unshaped_4x_H20_seed0.zip").exists()
    assert cli.main([*argv, "--only", "continuous_unshaped_H20_seed0", "continuous_unshaped_4x_H20_seed0"]) == 0
    settings = Settings(results, 40, 1, 20, 1, 0, 0)
    steps = settings.steps(METHODS["continuous_unshaped"], 40)
    assert (results / "models" / "continuous_unshaped_H20_seed0.replay.pkl").is_file()
    from stable_baselines3 import SAC

    model = SAC.load(results / "models" / "continuous_unshaped_4x_H20_seed0.zip", device="cpu")
    assert model.num_timesteps == 4 * steps
    _, rows = _rows(results / "paper_table.csv")
    assert sorted((r["method"], r["train_primitives"]) for r in rows if r["strategy"] == "scratch") == [
        ("continuous_unshaped", str(steps)), ("continuous_unshaped_4x", str(4 * steps))]
    assert len(rows) == 6
    _, curve = _rows(results / "learning_curves.csv")
    source = [r for r in curve if r["method"] == "continuous_unshaped"]
    long = [r for r in curve if r["method"] == "continuous_unshaped_4x"]
    interval = settings.steps(METHODS["continuous_unshaped"], 20)
    assert [int(r["train_primitives"]) for r in source] == list(range(0, steps + 1, interval))
    assert [int(r["train_primitives"]) for r in long] == list(range(0, 4 * steps + 1, interval))
    assert [r for r in long if int(r["train_primitives"]) < steps] == [
        {**r, "method": "continuous_unshaped_4x"} for r in source if int(r["train_primitives"]) < steps]
    times = [float(r["robot_time"]) for r in long]
    assert times == sorted(times) and times[-1] > float(source[-1]["robot_time"])

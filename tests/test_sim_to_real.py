"""The sim-to-real runner (benchmarks/sim_to_real): a tiny run through the real server path, resume, --report, the
force rule and the task table's errors."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from benchmarks.experiments import store
from benchmarks.sim_to_real import cli, plan, run
from benchmarks.sim_to_real.plan import Cell

ROOT = Path(__file__).resolve().parent.parent
MODEL = ROOT / "results" / "models" / "tsmpdqn_H20_seed0.zip"


@pytest.fixture
def results(tmp_path: Path) -> Path:
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / MODEL.name).symlink_to(MODEL)
    return tmp_path


def test_tiny_run_resumes_and_reports(results: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["--results", str(results), "--methods", "tsmpdqn", "--seeds", "0", "--tasks", "square", "--trials", "1",
            "--gaps", "none,default", "--no-curve"]
    assert cli.main(args) == 0
    csv = results / "sim_to_real.csv"
    rows = store.read_csv(csv)
    assert [(r["method"], r["seed"], r["task"], r["gap"], r["trials"]) for r in rows] == [
        ("tsmpdqn", "0", "square", "none", "1"), ("tsmpdqn", "0", "square", "default", "1")]
    assert all(0.0 <= float(r["success_rate"]) <= 1.0 and float(r["max_force_n"]) >= 0.0 for r in rows)
    before = csv.read_bytes()
    capsys.readouterr()
    assert cli.main(args) == 0  # every cell is in the CSV: nothing runs
    assert "0 to run" in capsys.readouterr().out
    assert csv.read_bytes() == before
    (results / "sim_to_real.md").unlink()
    assert cli.main(["--results", str(results), "--report"]) == 0
    page = (results / "sim_to_real.md").read_text()
    assert "96.7" in page and f"python -m benchmarks.sim_to_real --results {results} --report" in page
    assert (results / "sim_to_real.png").stat().st_size > 0


def test_models_from_another_folder(results: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "elsewhere"
    args = ["--results", str(out), "--methods", "tsmpdqn", "--seeds", "0", "--tasks", "square", "--no-curve",
            "--trials", "1"]
    assert cli.main(args) == 1  # out/models does not exist
    assert f"no model {out / 'models' / MODEL.name}" in capsys.readouterr().err
    assert cli.main([*args, "--models", str(results / "models")]) == 0
    rows = store.read_csv(out / "sim_to_real.csv")
    assert [(r["method"], r["seed"], r["task"], r["trials"]) for r in rows] == [("tsmpdqn", "0", "square", "1")]


def test_the_page_lists_the_gaps_run_besides_the_tables() -> None:
    from benchmarks.sim_to_real import report

    def row(method: str, task: str, gap: str, rate: float) -> dict[str, str]:
        return {"method": method, "seed": "0", "task": task, "gap": gap, "success_rate": str(rate)}

    rows = [row("tsmpdqn", "square", "default", 0.8), row("tsmpdqn", "square", "none", 0.9),  # the curve's x0
            row("tsmpdqn", "ethernet", "default", 0.3)]
    assert report.other_gaps_markdown(rows) == ""
    rows += [row("tsmpdqn", "ethernet", "none", 0.5), row("mpdqn", "square", "hard", 0.25)]
    lines = report.other_gaps_markdown(rows).strip().splitlines()
    assert lines[4:] == [
        "| Square | `default` | 80.0 (1) | pending | pending | pending |",
        "| Square | `hard` | pending | 25.0 (1) | pending | pending |",
        "| Ethernet | `default` | 30.0 (1) | pending | pending | pending |",
        "| Ethernet | `none` | 50.0 (1) | pending | pending | pending |",
    ]


def test_a_rammed_insertion_is_a_failure() -> None:
    limit = plan.FORCE_LIMIT_N
    assert run.trial_success(True, limit) and not run.trial_success(True, limit + 0.1)
    assert not run.trial_success(False, 1.0)
    trials = [run.Trial(True, limit + 5.0, 6, False), run.Trial(True, 3.0, 8, False), run.Trial(False, 40.0, 20, True)]
    row = run.row(Cell("tsmpdqn", 0, "square", "default"), trials, limit, 1.0)
    assert row["success_rate"] == f"{1 / 3:.4f}" and row["inserted_rate"] == f"{2 / 3:.4f}"
    assert (row["force_failures"], row["faults"], row["mean_primitives"]) == (1, 1, "8.00")


def test_a_reset_the_safety_layer_stops_is_cleared_and_faults_the_last_trial() -> None:
    import gymnasium as gym
    import numpy as np

    from peg_envs.robots.base import RobotFault
    from peg_envs.task import HolePose

    class Robot:
        def __init__(self) -> None:
            self.calls: list[str] = []
            self.jammed = False

        def read_state(self):
            return type("State", (), {"force": np.array([0.0, 0.0, 4.0])})()

        def command_twist(self, twist):
            return self.read_state()

        def reset_fault(self):
            self.calls.append("reset_fault")

        def configure(self, hole_position, hole_yaw):
            self.calls.append(f"configure {np.asarray(hole_position).tolist()} {hole_yaw}")
            self.jammed = False

    class Env(gym.Env):
        observation_space = gym.spaces.Box(-1.0, 1.0, (1,))
        action_space = gym.spaces.Box(-1.0, 1.0, (1,))

        def __init__(self) -> None:
            self.robot = Robot()
            self.nominal_hole = HolePose(np.array([0.5, 0.0, 0.1]), 0.25)
            self.resets: list[int | None] = []

        def reset(self, *, seed=None, options=None):
            self.resets.append(seed)
            if self.robot.jammed:
                raise RobotFault("safety stop latched (force 23 N above the limit of 20.0 N)")
            return np.zeros(1, dtype=np.float32), {}

        def step(self, action):
            self.robot.command_twist(None)
            self.robot.jammed = True  # the peg sticks in the hole: the next retract trips the force limit
            return np.zeros(1, dtype=np.float32), 1.0, True, False, {"is_success": True, "n_primitives": 1}

    recorder = run.TrialRecorder(Env())
    recorder.reset(seed=7)
    recorder.step(np.zeros(1))
    assert [(t.inserted, t.fault) for t in recorder.trials] == [(True, False)]
    recorder.reset(seed=8)
    assert recorder.env.unwrapped.resets == [7, 8, 8]  # the same trial, reset again after the operator's clear
    assert recorder.env.unwrapped.robot.calls == ["reset_fault", "configure [0.5, 0.0, 0.1] 0.25"]
    assert [(t.inserted, t.fault) for t in recorder.trials] == [(True, True)]  # its success stands, its stop counts


def test_every_task_has_a_twin_and_an_unknown_shape_fails_its_task_clearly(monkeypatch) -> None:
    for task in plan.TASKS:
        run.check_twin(Cell("tsmpdqn", 0, task, "default"), {})
    unknown = dataclasses.replace(plan.TASKS["square"], name="hexagon", twin_shape="hexagon")
    monkeypatch.setitem(run.TASKS, "hexagon", unknown)
    with pytest.raises(run.CellError, match=r"task hexagon: .*'hexagon'.*--tasks"):
        run.check_twin(Cell("tsmpdqn", 0, "hexagon", "default"), {})


def test_a_missing_model_fails_its_cell_clearly(results: Path) -> None:
    _, row, error = run.worker(Cell("tsmpdqn", 0, "triangle_ft", "default"), str(results / "models"), 1, 20.0)
    assert row is None and "tsmpdqn_H20_seed0_ft_triangle" in error


def test_plan_and_selection() -> None:
    cells = plan.all_cells(ROOT / "results" / "models")
    curve = {c.gap for c in cells if c.task == plan.CURVE_TASK}
    assert curve == {"none", "default@0.5", "default", "default@1.5", "default@2"}
    assert {c.task for c in cells} == set(plan.TASKS)
    assert not [c for c in cells if c.task.endswith("_ft") and not c.spec.fine_tune]
    assert plan.parse_gap("hard@0.5") == ("hard", 0.5) and plan.gap_label("default", 0.0) == "none"
    with pytest.raises(ValueError, match="--tasks squares"):
        plan.select(cells, tasks=["squares"])
    with pytest.raises(ValueError, match="preset"):
        plan.parse_gap("medium")

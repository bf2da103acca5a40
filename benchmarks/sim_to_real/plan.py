"""The sim-to-real table's fixed facts: its tasks (one table), gaps, seeds and settings, its cells and their selection.

A *cell* ``(method, seed, task, gap)`` deploys one square-trained H = 20 model of the paper table
(``results/models/{method}_H20_seed{seed}.zip``, or its fine-tuned ``..._ft_{shape}`` model for the ``*_ft`` tasks)
zero-shot through ``PegReal-v0`` and ``peg-robot-server`` onto the digital twin of the task's shape with a reality
gap, for :data:`TRIALS` trials.
"""

from __future__ import annotations

import dataclasses
import fnmatch
from collections.abc import Sequence
from pathlib import Path

from benchmarks.experiments.cells import DEFAULT_RESULTS, METHODS, TRANSFER_HORIZON, Method
from benchmarks.experiments.cells import Cell as TableCell

#: trial i of every cell resets with seed EVAL_SEED_BASE + i: disjoint from the training seeds 0-4, the tuning
#: seeds 100-101, the learning-curve seeds 10000+ and the simulation table's final trials 20000+
EVAL_SEED_BASE = 30_000
#: trials per cell, as the paper's Table II
TRIALS = 30
#: the server's safety-layer force limit (N; SafetyRobot's default max_force): the layer stops the arm on a reading
#: above it, and a trial whose peak force exceeds it counts as a failure even if the peg went in
FORCE_LIMIT_N = 20.0
#: the server's watchdog (s): long, because the twin's clock only moves on commands and a watchdog stop on a loaded
#: machine would change its trajectory (a real cell keeps its short default)
WATCHDOG_S = 5.0
#: seconds to wait for a started server to print its address
SERVER_START_TIMEOUT_S = 60.0
#: the gap of the table, and the robustness curve: the square at these multiples of the default gap's departure
TABLE_GAP = "default"
CURVE_TASK = "square"
CURVE_SEVERITIES = (0.0, 0.5, 1.0, 1.5, 2.0)
#: the paper table's methods, in its column order; others of benchmarks.experiments.cells.METHODS join when their
#: H = 20 models are in results/models
PAPER_METHODS = ("tsmpdqn", "mpdqn", "discrete", "continuous")
#: wall seconds per trial for --dry-run's estimate until the CSV has timings (one core, loopback, the default gap;
#: TS-MP-DQN on the square measured 3.95 s; a velocity trial makes 10 round trips per step)
TRIAL_S = {"primitive": 4.0, "velocity": 8.0}

CSV_COLUMNS = ("method", "seed", "task", "gap", "trials", "success_rate", "mean_primitives", "max_force_n",
               "inserted_rate", "force_failures", "faults", "wall_s")
ROW_KEY = ("method", "seed", "task", "gap")


@dataclasses.dataclass(frozen=True)
class Task:
    name: str
    twin_shape: str  # the twin's shape (--robot-arg shape=...)
    model: str  # "square": the square model; "ft_<shape>": the model fine-tuned on that shape
    paper: tuple[float | None, ...]  # Table II, % in PAPER_METHODS order; None: not in the paper
    label: str = ""


#: one line per task. The last three are placeholders for the shapes of the connector branch (PegRoundTight-v0,
#: PegWaterproof-v0, PegEthernet-v0): until the twin knows them, their cells fail with the twin's own error. The
#: paper deploys tight-square models there; the table has none, so they get the square models.
TASKS = {t.name: t for t in (
    Task("square", "square", "square", (96.7, 93.3, 60.0, 26.7), "Square"),
    Task("triangle", "triangle", "square", (93.3, 83.3, 46.7, 36.7), "Triangle"),
    Task("pentagon", "pentagon", "square", (93.3, 87.7, 53.3, 6.7), "Pentagon"),
    Task("triangle_ft", "triangle", "ft_triangle", (96.7, 83.3, None, None), "Triangle (Trans)"),
    Task("pentagon_ft", "pentagon", "ft_pentagon", (100.0, 93.3, None, None), "Pentagon (Trans)"),
    Task("round_tight", "round_tight", "square", (86.7, 80.0, 40.0, 20.0), "Round Peg"),
    Task("waterproof", "waterproof", "square", (100.0, 73.3, 6.7, 0.0), "Waterproof"),
    Task("ethernet", "ethernet", "square", (86.7, 80.0, 43.3, 10.0), "Ethernet"),
)}


def gap_label(preset: str, severity: float) -> str:
    """The CSV's gap: a preset name, ``none`` at severity 0, else ``preset@severity``."""
    if severity == 0.0 or preset == "none":
        return "none"
    return preset if severity == 1.0 else f"{preset}@{severity:g}"


def parse_gap(label: str) -> tuple[str, float]:
    """``(preset, severity)`` of a gap label; raises ValueError naming the label."""
    preset, _, severity = label.partition("@")
    if preset not in ("none", "default", "hard"):
        raise ValueError(f"gap {label!r}: the preset is none, default or hard, optionally @severity (default@0.5)")
    try:
        value = float(severity) if severity else 1.0
    except ValueError:
        raise ValueError(f"gap {label!r}: the severity after @ is a number") from None
    if not 0.0 <= value <= 10.0:
        raise ValueError(f"gap {label!r}: the severity is 0 to 10")
    return preset, value


@dataclasses.dataclass(frozen=True)
class Cell:
    method: str
    seed: int
    task: str
    gap: str

    @property
    def spec(self) -> Method:
        return METHODS[self.method]

    @property
    def key(self) -> tuple[str, str, str, str]:
        return (self.method, str(self.seed), self.task, self.gap)

    @property
    def name(self) -> str:
        return f"{self.method}_seed{self.seed}_{self.task}_{self.gap}"

    @property
    def model_name(self) -> str:
        """The paper table's cell whose model this one deploys."""
        model = TASKS[self.task].model
        if model == "square":
            return TableCell(self.method, TRANSFER_HORIZON, self.seed).name
        return TableCell(self.method, TRANSFER_HORIZON, self.seed, "fine_tune", model.removeprefix("ft_")).name

    @property
    def velocity(self) -> bool:
        return not self.spec.counts_primitives


def methods(models_dir: Path) -> list[str]:
    """The paper's methods, then every other method of the table whose H = 20 seed-0 model is in ``models_dir``."""
    extra = [name for name, spec in METHODS.items() if name not in PAPER_METHODS and TRANSFER_HORIZON in spec.horizons
             and (models_dir / f"{TableCell(name, TRANSFER_HORIZON, 0).name}.zip").is_file()]
    return [*PAPER_METHODS, *extra]


def _matches(value: str, patterns: Sequence[str] | None) -> bool:
    return not patterns or any(fnmatch.fnmatchcase(value, p) for p in patterns)


def all_cells(models_dir: Path, curve: bool = True, gaps: Sequence[str] = (TABLE_GAP,)) -> list[Cell]:
    """Every cell, the paper's methods first, then task by task, seed-major (so a cut-off run covers each method)."""
    names = methods(models_dir)
    cells: list[Cell] = []
    for extra in (False, True):
        chosen = [m for m in names if (m not in PAPER_METHODS) == extra]
        for task in TASKS.values():
            task_methods = [m for m in chosen if task.model == "square" or METHODS[m].fine_tune]
            task_gaps = list(gaps)
            if curve and task.name == CURVE_TASK:
                task_gaps += [gap_label("default", s) for s in CURVE_SEVERITIES]
            for gap in dict.fromkeys(task_gaps):
                cells += [Cell(m, s, task.name, gap) for s in range(5) for m in task_methods]
    return cells


def select(cells: Sequence[Cell], tasks: Sequence[str] | None = None, methods_: Sequence[str] | None = None,
           seeds: Sequence[str] | None = None, gaps: Sequence[str] | None = None) -> list[Cell]:
    """The cells whose task, method, seed and gap each match one of the given globs (None: any)."""
    for name, given, known in (("--tasks", tasks, TASKS), ("--methods", methods_, METHODS)):
        unknown = [p for p in given or () if not any(fnmatch.fnmatchcase(k, p) for k in known)]
        if unknown:
            raise ValueError(f"{name} {', '.join(unknown)}: no such name; known: {', '.join(known)}")
    chosen = [c for c in cells if _matches(c.task, tasks) and _matches(c.method, methods_)
              and _matches(str(c.seed), seeds) and _matches(c.gap, gaps)]
    if not chosen:
        raise ValueError("the selection matches no cell")
    return chosen


def default_results() -> Path:
    return DEFAULT_RESULTS

"""The protocol's fixed facts, the methods, a cell of the table, the run settings and ``--only`` selection.

A *training cell* ``{method}_H{horizon}_seed{seed}`` trains one model on the square from scratch and evaluates
it on the square (strategy ``scratch``), the triangle and the pentagon (``direct``: the square policy
unchanged). A *fine-tune cell* ``{method}_H20_seed{seed}_ft_{shape}`` takes that H = 20 square model of
``tsmpdqn`` or ``mpdqn``, fine-tunes it on the triangle or the pentagon and evaluates it there (``fine_tune``).
A method that ``continues`` another trains on from that method's square model of the same horizon and seed, to
``budget_factor`` times the budget, and is then evaluated as a training cell is.

**Information settings.** Every method learns from one of two rewards, the headline's two columns: the env's own
(``information="env_reward"``: the peg reward ``10^(3 - d)`` with the undiscounted reward to go on success, as the
primitive methods' files leave it) or the shaped one that ``hyperparams/sac.yml`` gives Continuous
(``information="shaped"``). ``reward_from`` says where a method's reward settings come from: ``None``, its own file;
``"sac"``, sac.yml's square entry (its ``env_wrapper`` list, ScaleReward and PotentialShaping with their scale per cm
and gamma, and its ``env_kwargs`` ``reward_to_go_discount``), put over the method's own file; ``"env"``, none of them
(no reward wrapper, the env's default reward to go).
"""

from __future__ import annotations

import dataclasses
import fnmatch
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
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

#: mean robot time of one primitive (info["duration"], s) under uniformly random hybrid actions on
#: PegSquare-v0 at H = 20, seed 0, 1000 primitives (measured by --calibrate, 2.551 s in both runs); converts
#: the primitive budget into the continuous baseline's velocity steps of equal simulated robot time
PRIMITIVE_DURATION_S = 2.55
#: the env keyword that sets the horizon H; PegVelocityEnv takes the same one and derives its step limit
#: (max_steps = ceil(H x 5 s / 0.3 s)) from it
HORIZON_KEYWORD = "max_primitives"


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
    information: str = "env_reward"  # "env_reward" or "shaped": which reward the method learns from (docstring)
    reward_from: str | None = None  # None: its own file's reward settings; "sac": sac.yml's; "env": none
    #: entries of the hyperparams file replaced as RL Zoo's -params does (after the reward settings)
    overrides: tuple[tuple[str, Any], ...] = ()
    seeds: tuple[int, ...] | None = None  # None: SEEDS
    continues: str | None = None  # the method whose square model this one trains on from
    budget_factor: int = 1  # the training budget in budgets of the table (the whole run, a continued one included)

    def env_id(self, shape: str) -> str:
        return self.env_template.format(shape.capitalize())

    @property
    def timing_key(self) -> str:
        """The base method whose time constants (plan.TRAIN_S_PER_1000) this one's runs have."""
        return {"tsmpdqn": "tsmpdqn", "mpdqn": "mpdqn", "dqn": "discrete", "sac": "continuous"}[self.zoo_algo]


#: the smoothing schedule tsmpdqn.yml had before the decay followed the budget: the paper's 10,000 episodes
FILE_SCHEDULE_EPISODES = 10_000


METHODS = {m.name: m for m in (
    Method("tsmpdqn", "TS-MP-DQN", "tsmpdqn", "Peg{}-v0", (10, 20), fine_tune=True),
    Method("mpdqn", "MP-DQN", "mpdqn", "Peg{}-v0", (10, 20), fine_tune=True),
    Method("discrete", "Discrete", "dqn", "Peg{}Discrete-v0", (10, 20)),
    Method("continuous", "Continuous", "sac", "Peg{}Velocity-v0", (20,), counts_primitives=False,
           information="shaped"),
    # ablation: the absolute schedule tsmpdqn.yml shipped before, whatever the budget
    Method("tsmpdqn_file_schedule", "TS-MP-DQN (sigma decay over 10,000 episodes)", "tsmpdqn", "Peg{}-v0", (10, 20),
           fine_tune=True, extra=True, overrides=(("policy_noise_decay_episodes", FILE_SCHEDULE_EPISODES),)),
    Method("tsmpdqn_scaled", "TS-MP-DQN (sigma decay scaled)", "tsmpdqn", "Peg{}-v0", (20,), extra=True,
           scaled_smoothing=True),
    # equal information: the primitive methods with Continuous's reward settings, Continuous without them
    Method("tsmpdqn_shaped", "TS-MP-DQN, shaped", "tsmpdqn", "Peg{}-v0", (20,), extra=True, information="shaped",
           reward_from="sac"),
    Method("mpdqn_shaped", "MP-DQN, shaped", "mpdqn", "Peg{}-v0", (20,), extra=True, information="shaped",
           reward_from="sac"),
    Method("discrete_shaped", "Discrete, shaped", "dqn", "Peg{}Discrete-v0", (20,), extra=True,
           information="shaped", reward_from="sac"),
    Method("continuous_unshaped", "Continuous, env reward", "sac", "Peg{}Velocity-v0", (20,),
           counts_primitives=False, extra=True, reward_from="env"),
    Method("continuous_unshaped_4x", "Continuous, env reward, 4x budget", "sac", "Peg{}Velocity-v0", (20,),
           counts_primitives=False, extra=True, reward_from="env", seeds=(0, 1), continues="continuous_unshaped",
           budget_factor=4),
)}


def seeds_text(n: int) -> str:
    """``"1 seed"``, ``"2 seeds"``: how many training seeds are behind a number."""
    return f"{n} seed" if n == 1 else f"{n} seeds"


#: the headline's rows: each method family on the env's reward and with Continuous's shaping, side by side
HEADLINE = (
    ("TS-MP-DQN", "tsmpdqn", "tsmpdqn_shaped"),
    ("MP-DQN", "mpdqn", "mpdqn_shaped"),
    ("Discrete", "discrete", "discrete_shaped"),
    ("Continuous", "continuous_unshaped", "continuous"),
)
INFORMATION_LABELS = {"env_reward": "the env's reward", "shaped": "with shaping"}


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

    @property
    def source(self) -> str | None:
        """The cell whose model this one starts from (a fine-tune's square model, a continued run's), or None."""
        if self.strategy == "fine_tune":
            return self.source_name
        if self.spec.continues is not None:
            return f"{self.spec.continues}_H{self.horizon}_seed{self.seed}"
        return None

    def finished(self, done_keys: set[tuple[str, ...]]) -> bool:
        """Whether every row this cell writes is among ``done_keys`` (those of ``plan.finished_keys``)."""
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


_VELOCITY_FACTS: dict[int, tuple[float, int]] = {}


def velocity_env_facts(horizon: int = TRANSFER_HORIZON) -> tuple[float, int]:
    """(robot seconds per step, step limit) of the continuous method's env at ``horizon``, read from the env
    built with the env_kwargs of its hyperparams file (which may change the control periods per step)."""
    if horizon not in _VELOCITY_FACTS:
        # imported here so that --dry-run's selection and the report's text start without gym and MuJoCo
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
                               "env's interface changed; update velocity_env_facts() in benchmarks/experiments/cells.py")
        _VELOCITY_FACTS[horizon] = (float(duration), max_steps)
    return _VELOCITY_FACTS[horizon]


def velocity_step_duration() -> float:
    return velocity_env_facts()[0]


# --- Selection -------------------------------------------------------------------------------------------------

def method_seeds(spec: Method) -> tuple[int, ...]:
    return SEEDS if spec.seeds is None else spec.seeds


def continued_seeds(method: str) -> set[int]:
    """Seeds of ``method`` that another method continues (their cells keep the replay buffer for it)."""
    return {s for m in METHODS.values() if m.continues == method for s in method_seeds(m)}


def all_cells() -> list[Cell]:
    cells = [Cell(m.name, h, s) for m in METHODS.values() for h in m.horizons for s in method_seeds(m)]
    cells += [Cell(m.name, TRANSFER_HORIZON, s, "fine_tune", shape)
              for m in METHODS.values() if m.fine_tune for s in method_seeds(m) for shape in SHAPES[1:]]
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
    # extra methods (tsmpdqn_scaled) only when the term spells their name, so `horizon=20` means the paper's table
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

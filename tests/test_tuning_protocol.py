"""benchmarks.tuning_protocol: every method gets the same search, and the velocity baseline the table's robot time."""

from __future__ import annotations

import pytest

# the script imports benchmarks.experiments (and through it sb3_hybrid.zoo and yaml): not a torch-free test
# (.ci/torch_free_tests.py)
from benchmarks import tuning_protocol as protocol
from benchmarks.experiments.cells import DEFAULT_RESULTS, METHODS, Settings


def _commands(*argv: str) -> dict[str, list[str]]:
    commands = protocol.commands(protocol.build_parser().parse_args(["--dry-run", *argv]))
    return {cmd[cmd.index("--algo") + 1]: cmd for cmd in commands}


def test_search_is_the_same_for_every_method_but_algorithm_env_and_budget_unit():
    commands = _commands("--primitives", "4000", "--n-trials", "3")
    assert sorted(commands) == ["dqn", "mpdqn", "sac", "tsmpdqn"]
    varying = {"--algo", "--env", "-n", "--study-name", "--storage"}

    def shared(cmd: list[str]) -> list[str]:
        out, skip = [], False
        for token in cmd:
            if skip:
                skip = False
            elif token in varying:
                skip = True
            else:
                out.append(token)
        return out

    reference = shared(commands["tsmpdqn"])
    assert reference[reference.index("--n-trials") + 1] == "3"
    for algo, cmd in commands.items():
        assert shared(cmd) == reference, algo
        assert cmd[cmd.index("--seed") + 1] == "100"
    for algo in ("tsmpdqn", "mpdqn", "dqn"):
        assert commands[algo][commands[algo].index("-n") + 1] == "4000"


def test_velocity_budget_is_the_tables_robot_time():
    sac = _commands("--primitives", "30000", "--methods", "continuous")["sac"]
    steps = int(sac[sac.index("-n") + 1])
    settings = Settings(DEFAULT_RESULTS, 30_000, 100, 2_500, 20, 2_500, 7_500)
    assert steps == settings.steps(METHODS["continuous"], 30_000)
    # the measured 2.55 s primitive in 0.3 s steps, not the 5 s a primitive may take at most
    assert steps == 255_000


def test_evaluation_seeds_are_refused():
    with pytest.raises(SystemExit, match="--seed 3 is a paper-table evaluation seed"):
        _commands("--seed", "3")


def test_shipped_run_is_one_trial_without_the_search():
    args = protocol.build_parser().parse_args(["--primitives", "4000", "--n-evaluations", "4", "--eval-episodes", "10"])
    searches = {cmd[cmd.index("--algo") + 1]: cmd for cmd in protocol.commands(args)}
    for cmd in protocol.shipped_commands(args):
        algo = cmd[cmd.index("--algo") + 1]
        search = searches[algo]
        assert "-optimize" not in cmd and "-optimize" in search
        for flag in ("--env", "-n", "--eval-episodes", "--seed", "--num-threads"):
            assert cmd[cmd.index(flag) + 1] == search[search.index(flag) + 1], (algo, flag)
        # the trial's evaluation points: every n_timesteps // n_evaluations steps
        assert int(cmd[cmd.index("--eval-freq") + 1]) * 4 == int(cmd[cmd.index("-n") + 1])


def test_report_tables_each_search_and_the_shipped_value(tmp_path):
    import numpy as np

    (tmp_path / "dqn").mkdir()
    (tmp_path / "dqn" / "report_PegSquareDiscrete-v0_3-trials-4000-tpe-median_1.csv").write_text(
        ",number,value,datetime_start,datetime_complete,duration,params_learning_rate,params_net_arch,state\n"
        "0,0,0.25,a,b,0 days 00:02:00.5,0.0001,big,COMPLETE\n"
        "1,1,0.75,a,b,0 days 01:00:00,0.002,small,COMPLETE\n"
        "2,2,,a,b,0 days 00:00:59.5,0.01,small,PRUNED\n"
    )
    run = tmp_path / "shipped" / "dqn" / "PegSquareDiscrete-v0_1"
    run.mkdir(parents=True)
    np.savez(run / "evaluations.npz", results=np.array([[0.0, 0.0], [0.5, 0.25]]),
             successes=np.array([[False, False], [True, False]]))
    table = protocol.report(tmp_path, ["discrete", "tsmpdqn"])
    discrete = next(line for line in table.splitlines() if line.startswith("| discrete"))
    cells = [cell.strip() for cell in discrete.split("|")[1:-1]]
    assert cells[1:5] == ["2 / 1", "63.0 min", "0.75 (1)", "0.375 (50% success)"]
    assert cells[5] == "learning_rate=0.002, net_arch=small"
    assert "| tsmpdqn (tsmpdqn) | 0 / 0 | 0.0 min | none | not run |" in table


def test_resumed_search_runs_only_the_missing_trials_with_new_sampler_draws(tmp_path):
    args = protocol.build_parser().parse_args(["--n-trials", "6", "--log-folder", str(tmp_path)])
    commands = {cmd[cmd.index("--algo") + 1]: cmd for cmd in protocol.commands(args, {"tsmpdqn": 3, "mpdqn": 6})}
    assert sorted(commands) == ["dqn", "sac", "tsmpdqn"]  # mpdqn's study is full
    resumed, fresh = commands["tsmpdqn"], commands["dqn"]
    assert resumed[resumed.index("--seed") + 1] == "103" and fresh[fresh.index("--seed") + 1] == "100"
    assert resumed[resumed.index("--max-total-trials") + 1] == "6"
    assert resumed[resumed.index("--storage") + 1] == str(tmp_path / "peg-table-tsmpdqn.log")


def test_a_killed_runs_trial_is_failed_and_the_journal_is_reported(tmp_path):
    optuna = pytest.importorskip("optuna")
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend
    from optuna.trial import TrialState

    args = protocol.build_parser().parse_args(["--log-folder", str(tmp_path)])
    storage = JournalStorage(JournalFileBackend(str(protocol.journal(args, "tsmpdqn"))))
    study = optuna.create_study(storage=storage, study_name="peg-table-tsmpdqn", direction="maximize")
    for value in (2.0, 5.0):
        trial = study.ask()
        trial.suggest_float("learning_rate", 1e-5, 1e-3, log=True)
        study.tell(trial, value)
    study.tell(study.ask(), state=TrialState.PRUNED)
    study.ask()  # the trial a killed run left running
    assert protocol.trials_run(args, "tsmpdqn") == 3
    assert protocol.trials_run(args, "tsmpdqn", fail_unfinished=True) == 3
    assert [t.state for t in study.get_trials()][-1] == TrialState.FAIL
    assert protocol.trials_run(args, "mpdqn") == 0
    line = next(row for row in protocol.report(tmp_path, ["tsmpdqn"]).splitlines() if row.startswith("| tsmpdqn"))
    cells = [cell.strip() for cell in line.split("|")[1:-1]]
    assert cells[1] == "2 / 1" and cells[3] == "5 (1)" and cells[5].startswith("learning_rate=")

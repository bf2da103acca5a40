"""Every registered peg id reproduces recorded seeded trajectories bit for bit (tests/make_trajectory_fixture.py).

A failure means the envs' behaviour changed: if that was intended, delete the fixtures, rerun the script and say
so in the commit. Bit equality is per kind of CPU (NumPy's and MuJoCo's vectorised maths differ in the last bit
between instruction sets, and contact turns that into different trajectories: measured on another kind of CPU against
the first fixture, PegSquare-v0 floats differ by 1e-14 after one primitive and 1.6e-9 after 18, PegRound-v0's
exits differ by a control period after 17), so ``tests/fixtures/`` holds one fixture per kind of CPU and a
replay must equal one of them exactly. A fixture recorded before an id was registered lacks that id; every id is
held by at least one fixture, and is compared with those that hold it.
"""

import numpy as np
import pytest
from make_trajectory_fixture import ENV_IDS, SEEDS, fixture_paths, record


@pytest.fixture(scope="module")
def recorded() -> list[dict[str, np.ndarray]]:
    fixtures = []
    for path in fixture_paths():
        with np.load(path) as data:
            fixtures.append({key: data[key] for key in data.files})
    assert fixtures, "tests/fixtures/peg_trajectories*.npz: no fixture recorded"
    return fixtures


def _mismatch(replayed: dict[str, np.ndarray], expected: dict[str, np.ndarray]) -> str | None:
    """The first key where ``replayed`` differs from ``expected`` (None: bit-identical)."""
    if replayed.keys() != expected.keys():
        return f"keys {sorted(set(replayed) ^ set(expected))}"
    for key, value in expected.items():
        if replayed[key].dtype != value.dtype or not np.array_equal(replayed[key], value):
            return key
    return None


def test_fixtures_cover_every_registered_id(recorded):
    import gymnasium as gym

    registered = {env_id for env_id in gym.registry if env_id.startswith("Peg")}
    assert registered == set(ENV_IDS)
    held = set()
    for fixture in recorded:
        ids = {key.split("/")[0] for key in fixture}
        assert ids <= set(ENV_IDS), f"fixture of unregistered ids {sorted(ids - set(ENV_IDS))}"
        assert all(f"{env_id}/{seed}/obs" in fixture for env_id in ids for seed in SEEDS)
        held |= ids
    assert held == set(ENV_IDS), f"no fixture holds {sorted(set(ENV_IDS) - held)}: record one"


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_trajectories_match_a_fixture(env_id, recorded):
    replayed = record(env_id)
    mismatches = []
    for path, fixture in zip(fixture_paths(), recorded, strict=True):
        expected = {key: value for key, value in fixture.items() if key.startswith(f"{env_id}/")}
        if not expected:
            continue  # recorded before this id was registered
        mismatch = _mismatch(replayed, expected)
        if mismatch is None:
            return
        mismatches.append(f"{path.name}: first difference at {mismatch}")
    pytest.fail(f"{env_id} matches none of the {len(mismatches)} fixtures that hold it ({'; '.join(mismatches)}). "
                "Either the envs' behaviour changed, or this is a new kind of CPU: if every other id matched a "
                "fixture on a known kind at this commit, record one here with python tests/make_trajectory_fixture.py")

"""Every registered peg id reproduces the recorded seeded trajectories exactly (tests/make_trajectory_fixture.py).

A failure means the envs' behaviour changed: if that was intended, rerun the script and say so in the commit.
"""

import numpy as np
import pytest
from make_trajectory_fixture import ENV_IDS, FIXTURE, SEEDS, record


@pytest.fixture(scope="module")
def recorded():
    with np.load(FIXTURE) as data:
        return {key: data[key] for key in data.files}


def test_fixture_covers_every_registered_id(recorded):
    import gymnasium as gym

    registered = {env_id for env_id in gym.registry if env_id.startswith("Peg")}
    assert registered == set(ENV_IDS)
    assert {key.split("/")[0] for key in recorded} == set(ENV_IDS)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_trajectories_match_the_fixture(env_id, recorded):
    replayed = record(env_id)
    expected = {key: value for key, value in recorded.items() if key.startswith(f"{env_id}/")}
    assert replayed.keys() == expected.keys()
    for key, value in expected.items():
        assert replayed[key].dtype == value.dtype, key
        assert np.array_equal(replayed[key], value), key
    assert all(f"{env_id}/{seed}/obs" in expected for seed in SEEDS)

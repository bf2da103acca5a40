"""sb3_hybrid.common.callbacks.AtomicCheckpointCallback: a kill during a save never leaves a partial checkpoint."""

import os
import zipfile

import pytest
from stable_baselines3.common.callbacks import CheckpointCallback

from sb3_hybrid import TSMPDQN
from sb3_hybrid.common.callbacks import AtomicCheckpointCallback
from sb3_hybrid.common.envs import HybridBanditEnv


class Killed(BaseException):
    """Stands for the process dying part-way through writing (SIGKILL cannot be caught in-process)."""


def dying_save(model):
    """Make ``model.save`` write a few bytes of the zip and then die, as a kill mid-save would."""
    original = model.save

    def save(path, *args, **kwargs):
        if hasattr(path, "write"):
            path.write(b"PK\x03\x04 partial")
        else:
            with open(path if str(path).endswith(".zip") else f"{path}.zip", "wb") as handle:
                handle.write(b"PK\x03\x04 partial")
        raise Killed

    model.save = save
    return original


def make_model():
    return TSMPDQN("MlpPolicy", HybridBanditEnv(), learning_starts=10, buffer_size=100, batch_size=8, verbose=0)


def test_plain_checkpoint_callback_leaves_a_partial_file(tmp_path):
    # The problem the atomic callback solves, shown on SB3's own callback.
    model = make_model()
    callback = CheckpointCallback(save_freq=5, save_path=str(tmp_path), name_prefix="plain")
    dying_save(model)
    with pytest.raises(Killed):
        model.learn(5, callback=callback)
    (written,) = tmp_path.iterdir()
    assert not zipfile.is_zipfile(written)


def test_atomic_checkpoint_never_leaves_a_partial_file(tmp_path):
    model = make_model()
    callback = AtomicCheckpointCallback(save_freq=5, save_path=str(tmp_path), name_prefix="atomic", save_replay_buffer=True)
    model.learn(10, callback=callback)
    good = sorted(tmp_path.glob("atomic_*_steps.zip"), key=lambda path: path.stat().st_mtime_ns)
    assert sorted(path.name for path in good) == ["atomic_10_steps.zip", "atomic_5_steps.zip"]
    assert all(zipfile.is_zipfile(path) for path in good)
    assert sorted(path.name for path in tmp_path.glob("atomic_replay_buffer_*")) == [
        "atomic_replay_buffer_10_steps.pkl", "atomic_replay_buffer_5_steps.pkl"]
    TSMPDQN.load(tmp_path / "atomic_10_steps.zip")

    dying_save(model)
    with pytest.raises(Killed):
        model.learn(5, callback=callback, reset_num_timesteps=False)
    names = sorted(os.listdir(tmp_path))
    assert "atomic_15_steps.zip" not in names  # the interrupted save never appears under its final name
    assert not [name for name in names if ".tmp" in name]  # and its temporary file was removed
    assert all(zipfile.is_zipfile(path) for path in tmp_path.glob("*.zip"))


def test_weights_only_recipe_of_the_security_docs(tmp_path):
    # docs/guide/real_robot.md, "Security": a model zip is code (pickle); a robot cell can take weights alone.
    import numpy as np
    import torch

    trained = make_model()
    trained.learn(20)
    torch.save(trained.policy.state_dict(), tmp_path / "policy.pt")
    served = make_model()  # built from code, with the training run's arguments
    served.policy.load_state_dict(torch.load(tmp_path / "policy.pt", weights_only=True))
    obs = np.array([[1.0, 0.0, 0.0, 0.3], [0.0, 0.0, 1.0, -0.5]], dtype=np.float32)
    for (k_a, x_a), (k_b, x_b) in zip(trained.predict(obs, deterministic=True)[0], served.predict(obs, deterministic=True)[0]):
        assert k_a == k_b
        np.testing.assert_array_equal(x_a, x_b)

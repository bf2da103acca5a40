"""Record seeded trajectories of every registered peg id, the fixture ``tests/test_trajectory_fixture.py`` replays.

Run from the repository root::

    python tests/make_trajectory_fixture.py

It writes ``tests/fixtures/peg_trajectories_<hash>.npz``, named by a hash of what it recorded. The replay test
passes when the envs reproduce any one fixture bit for bit. Bit equality holds on one kind of CPU but not across
kinds (NumPy's and MuJoCo's vectorised maths differ in the last bit between instruction sets, and a contact-rich
trajectory such as PegRound-v0's turns that into a different exit a few primitives later), so there is one
fixture per kind of CPU the suite runs on. When a change of the envs' behaviour is intended, delete the old
fixtures and record new ones; when the suite meets a new kind of CPU with unchanged envs (the replay test's
message says so when no fixture matches), record one there from a commit whose replay matched on a known kind.
A fixture recorded before an id was registered lacks it; recording on that fixture's kind of CPU replaces it
with one that holds every id (the script removes an older fixture that the new recording reproduces exactly).

Each id runs :data:`SEEDS` episodes of at most :data:`STEPS` steps of seeded random actions (the action space
seeded with the episode's seed); an episode that ends earlier stops there. ``PegReal-v0`` runs on the in-process
digital twin with :func:`~peg_envs.real.configure_twin`, as ``tests/test_real_env.py`` does, so no server is needed.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import peg_envs

FIXTURE_DIR = Path(__file__).parent / "fixtures"
#: the first fixture (its kind of CPU: that of the CI machines)
FIXTURE = FIXTURE_DIR / "peg_trajectories.npz"
SEEDS = (3, 11)
STEPS = 30
REAL_ID = "PegReal-v0"
ENV_IDS = (*peg_envs.SIM_ENV_IDS, *peg_envs.DISCRETE_ENV_IDS, *peg_envs.VELOCITY_ENV_IDS, REAL_ID)
#: per-step float entries of ``info`` recorded besides observation and reward
INFO_FLOATS = ("travel", "duration")


def make_env(env_id: str) -> gym.Env:
    if env_id == REAL_ID:
        from peg_envs.real import configure_twin
        from peg_envs.robots.twin import make_twin

        return gym.make(env_id, robot=make_twin("square"), reset_hook=configure_twin)
    return gym.make(env_id)


def record(env_id: str) -> dict[str, np.ndarray]:
    """The arrays of one id: per seed ``obs`` (steps + 1, 18), ``reward``, ``terminated``, ``truncated``,
    ``exit_reason``, ``is_success`` and the :data:`INFO_FLOATS` (steps,), keyed ``"<id>/<seed>/<name>"``."""
    env = make_env(env_id)
    out: dict[str, np.ndarray] = {}
    try:
        for seed in SEEDS:
            obs, info = env.reset(seed=seed)
            env.action_space.seed(seed)
            rows: dict[str, list[Any]] = {"obs": [obs], "reward": [], "terminated": [], "truncated": [],
                                          "exit_reason": [info["exit_reason"]], "is_success": []}
            rows.update({name: [] for name in INFO_FLOATS})
            for _ in range(STEPS):
                obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
                rows["obs"].append(obs)
                rows["reward"].append(float(reward))
                rows["terminated"].append(bool(terminated))
                rows["truncated"].append(bool(truncated))
                rows["exit_reason"].append(info["exit_reason"])
                rows["is_success"].append(bool(info["is_success"]))
                for name in INFO_FLOATS:
                    rows[name].append(float(info[name]))
                if terminated or truncated:
                    break
            for name, values in rows.items():
                out[f"{env_id}/{seed}/{name}"] = np.asarray(values, dtype=np.float32 if name == "obs" else None)
    finally:
        env.close()
    return out


def fixture_paths() -> list[Path]:
    """Every recorded fixture, the first one first."""
    return sorted(FIXTURE_DIR.glob("peg_trajectories*.npz"), key=lambda p: (p != FIXTURE, p.name))


def main() -> int:
    import hashlib

    arrays: dict[str, np.ndarray] = {}
    for env_id in ENV_IDS:
        arrays.update(record(env_id))
        print(env_id, [len(arrays[f"{env_id}/{seed}/reward"]) for seed in SEEDS], "steps")
    digest = hashlib.sha256()
    for key in sorted(arrays):
        digest.update(key.encode())
        digest.update(np.ascontiguousarray(arrays[key]).tobytes())
    path = FIXTURE_DIR / f"peg_trajectories_{digest.hexdigest()[:12]}.npz"
    FIXTURE_DIR.mkdir(exist_ok=True)
    superseded = [old for old in fixture_paths() if old != path and _reproduces(arrays, old)]
    np.savez_compressed(path, **arrays)
    print(f"wrote {path} ({path.stat().st_size} bytes)")
    for old in superseded:
        old.unlink()
        print(f"removed {old}: this recording holds it bit for bit")
    return 0


def _reproduces(arrays: dict[str, np.ndarray], path: Path) -> bool:
    """Whether ``arrays`` holds every array of the fixture at ``path`` bit for bit (then it is of this kind of CPU,
    recorded before some ids were registered, or an identical copy)."""
    with np.load(path) as data:
        return all(
            key in arrays and arrays[key].dtype == data[key].dtype and np.array_equal(arrays[key], data[key])
            for key in data.files
        )


if __name__ == "__main__":
    sys.exit(main())

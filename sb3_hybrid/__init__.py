"""sb3-hybrid: Stable-Baselines3 algorithms for hybrid (parameterized) action spaces."""

from importlib import metadata as _metadata

from sb3_hybrid.hppo import HPPO
from sb3_hybrid.transfer import fine_tune
from sb3_hybrid.tsmpdqn import MPDQN, PDQN, TSMPDQN

try:
    # pyproject.toml is the one place the version is written; peg_envs.__version__ reads the same metadata.
    __version__ = _metadata.version("sb3-hybrid")
except _metadata.PackageNotFoundError:  # the source tree on sys.path without an install
    __version__ = "0+unknown"
__all__ = ["HPPO", "MPDQN", "PDQN", "TSMPDQN", "__version__", "fine_tune"]

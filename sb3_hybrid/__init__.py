"""sb3-hybrid: Stable-Baselines3 algorithms for hybrid (parameterized) action spaces."""

from sb3_hybrid.transfer import fine_tune
from sb3_hybrid.tsmpdqn import MPDQN, PDQN, TSMPDQN

__version__ = "0.1.0"
__all__ = ["MPDQN", "PDQN", "TSMPDQN", "__version__", "fine_tune"]

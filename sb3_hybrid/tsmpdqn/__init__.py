from sb3_hybrid.tsmpdqn.policies import MlpPolicy, MultiInputPolicy
from sb3_hybrid.tsmpdqn.tsmpdqn import MPDQN, PDQN, TSMPDQN

__all__ = ["MPDQN", "PDQN", "TSMPDQN", "MlpPolicy", "MultiInputPolicy"]

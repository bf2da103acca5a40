from sb3_hybrid.hppo.hppo import HPPO
from sb3_hybrid.hppo.policies import HybridActorCriticPolicy, MlpPolicy, MultiInputPolicy

__all__ = ["HPPO", "HybridActorCriticPolicy", "MlpPolicy", "MultiInputPolicy"]

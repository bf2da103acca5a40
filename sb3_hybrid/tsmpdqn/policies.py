"""Policies of TS-MP-DQN (and its MP-DQN / P-DQN configurations); the classes live in ``sb3_hybrid.common``."""

from sb3_hybrid.common.policies import HybridPolicy, MlpPolicy, MultiInputPolicy

__all__ = ["HybridPolicy", "MlpPolicy", "MultiInputPolicy"]

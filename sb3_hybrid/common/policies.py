"""Compatibility alias: the TS-MP-DQN networks live in :mod:`sb3_hybrid.tsmpdqn.policies`.

Saved models pickle their policy class by module path, and those saved by sb3-hybrid 0.1.0 name
``sb3_hybrid.common.policies.HybridPolicy``; this module keeps that path loadable. New code imports from
:mod:`sb3_hybrid.tsmpdqn.policies`.
"""

from sb3_hybrid.tsmpdqn.policies import (
    HybridCritic,
    HybridPolicy,
    MlpPolicy,
    MultiInputPolicy,
    MultiPassQEnsemble,
    ParameterActor,
)

__all__ = ["HybridCritic", "HybridPolicy", "MlpPolicy", "MultiInputPolicy", "MultiPassQEnsemble", "ParameterActor"]

"""The ``compile_updates`` option of TS-MP-DQN: the gradient step's no-grad Q-network work through torch.compile."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch as th

from sb3_hybrid.common import fastpath
from sb3_hybrid.tsmpdqn.policies import HybridCritic

__all__ = ["CompiledUpdatesMixin"]


class CompiledUpdatesMixin:
    """Compiles the Q target and the fast path's ensemble passes at the first ``train`` call; the compiled functions
    are never saved (a loaded model compiles again)."""

    critic: HybridCritic
    compile_updates: bool

    def _init_compiled_updates(self, compile_updates: bool) -> None:
        self.compile_updates = compile_updates
        self._compiled_q_target: Callable[..., th.Tensor] | None = None

    def _q_target(self, *args: Any) -> th.Tensor:
        raise NotImplementedError

    def _q_target_function(self) -> Callable[..., th.Tensor]:
        """``_q_target``, compiled when ``compile_updates`` is set (the first call compiles)."""
        if not self.compile_updates:
            return self._q_target
        if getattr(self, "_compiled_q_target", None) is None:
            fastpath.compile_ensemble_passes(self.critic.qf)
            self._compiled_q_target = th.compile(self._q_target)
        assert self._compiled_q_target is not None
        return self._compiled_q_target

"""The hybrid action distribution of a stochastic hybrid policy: categorical head(s) over the discrete part times a
diagonal Gaussian over the scaled parameters, with optional invalid-action masks.

Paper: Fan, Su, Zhang, Zhang and Zhou, "Hybrid Actor-Critic Reinforcement Learning in Parameterized Action Space"
(IJCAI 2019), https://arxiv.org/abs/1903.01344 (H-PPO).

For one categorical head over ``K`` discrete actions, action ``(k, x)`` has the two log-probabilities

- ``log pi_d(k | s)``, the categorical's (masked choices have probability 0), and
- ``log pi_c(x_k | s) = sum_{j owned by k} log N(x_j; mu_j(s), sigma_j)``: only the parameters that the taken
  action owns enter, since the others are never used by the env; an action without parameters has
  ``log pi_c = 0``.

Their entropies are the categorical's and the Gaussian's over the same owned entries. For a
``Tuple((MultiDiscrete(nvec), Box(P)))`` action there is one categorical per entry of ``nvec`` (log-probabilities and
entropies summed over the heads) and every parameter enters ``log pi_c``. HPPO clips the two ratios separately.
"""

from __future__ import annotations

import math

import numpy as np
import torch as th

#: the logit given to masked choices (sb3-contrib's MaskableCategorical uses the same): exp of it is exactly 0 in float32
MASKED_LOGIT = -1e8


class HybridDistribution:
    """Categorical head(s) over the discrete part and a Gaussian over the scaled parameters.

    Call :meth:`proba_distribution` with a batch of network outputs, then :meth:`sample`, :meth:`mode`,
    :meth:`log_prob` or :meth:`entropy`.

    :param discrete_sizes: the number of choices of each categorical head (``(K,)``, or ``nvec``)
    :param parameter_owners: (K, P) 0/1 matrix, row k marking the parameters discrete action k owns; ``None``: every
        parameter enters every action's log-probability (``MultiDiscrete``, or an explicit choice)
    """

    def __init__(self, discrete_sizes: tuple[int, ...], parameter_owners: np.ndarray | th.Tensor | None = None):
        self.discrete_sizes = tuple(int(n) for n in discrete_sizes)
        if parameter_owners is not None and len(self.discrete_sizes) != 1:
            raise ValueError("Parameter owners need exactly one categorical head")
        self.parameter_owners = None if parameter_owners is None else th.as_tensor(parameter_owners, dtype=th.float32)
        self.logits: list[th.Tensor] = []
        self.mean = th.zeros(0)
        self.log_std = th.zeros(0)

    def proba_distribution(
        self, logits: th.Tensor, mean: th.Tensor, log_std: th.Tensor, action_masks: th.Tensor | None = None
    ) -> HybridDistribution:
        """Set the distribution's parameters for a batch.

        :param logits: (B, sum of the heads' sizes) unnormalised log-probabilities, the heads' concatenated
        :param mean: (B, P) means of the scaled parameters
        :param log_std: (P,) or (B, P) log standard deviations
        :param action_masks: (B, sum of the heads' sizes) booleans, ``True`` where a choice is valid, or ``None``
        """
        if action_masks is not None:
            logits = th.where(action_masks.to(th.bool), logits, th.full_like(logits, MASKED_LOGIT))
        self.logits = [
            chunk - chunk.logsumexp(dim=-1, keepdim=True) for chunk in th.split(logits, list(self.discrete_sizes), dim=-1)
        ]
        self.mean = mean
        self.log_std = log_std.expand_as(mean)
        return self

    def _owners(self, discrete: th.Tensor) -> th.Tensor | None:
        """(B, P) 0/1 weights of each sample's own parameters, or ``None`` when all parameters count."""
        if self.parameter_owners is None:
            return None
        owners = self.parameter_owners.to(self.mean.device)
        return owners[discrete[:, 0].long()]

    def log_prob(self, discrete: th.Tensor, parameters: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """The two log-probabilities of a batch of actions.

        :param discrete: (B, n_heads) the choice of each head (any numeric dtype)
        :param parameters: (B, P) the scaled parameters, as sampled (unclipped)
        :return: ``log pi_d`` (B,) summed over the heads, and ``log pi_c`` (B,) over the taken action's parameters
        """
        index = discrete.long()
        log_d = sum(
            (logits.gather(1, index[:, i : i + 1]).squeeze(1) for i, logits in enumerate(self.logits)),
            start=th.zeros(index.shape[0], device=index.device),
        )
        z = (parameters - self.mean) * th.exp(-self.log_std)
        per_entry = -0.5 * z.square() - self.log_std - 0.5 * math.log(2.0 * math.pi)
        owners = self._owners(index)
        if owners is not None:
            per_entry = per_entry * owners
        return log_d, per_entry.sum(dim=1)

    def entropy(self, discrete: th.Tensor | None = None) -> tuple[th.Tensor, th.Tensor]:
        """The categorical entropy (B,), summed over the heads (masked choices contribute 0), and the Gaussian's (B,)
        over the parameters of ``discrete`` (all parameters when ``discrete`` is ``None`` or there are no owners).

        :param discrete: (B, n_heads) the choices whose parameters' entropy is wanted
        """
        entropy_d = sum(
            (-(logits.exp() * logits).sum(dim=1) for logits in self.logits),
            start=th.zeros(self.mean.shape[0], device=self.mean.device),
        )
        per_entry = 0.5 + 0.5 * math.log(2.0 * math.pi) + self.log_std
        owners = None if discrete is None else self._owners(discrete.long())
        if owners is not None:
            per_entry = per_entry * owners
        return entropy_d, per_entry.sum(dim=1)

    def sample(self) -> tuple[th.Tensor, th.Tensor]:
        """A random action per row: the choices (B, n_heads), long, and the scaled parameters (B, P), unclipped."""
        discrete = th.stack([th.multinomial(logits.exp(), 1).squeeze(1) for logits in self.logits], dim=1)
        return discrete, self.mean + th.randn_like(self.mean) * th.exp(self.log_std)

    def mode(self) -> tuple[th.Tensor, th.Tensor]:
        """The most likely action per row: the argmax of each head (never a masked choice) and the Gaussian's mean."""
        return th.stack([logits.argmax(dim=1) for logits in self.logits], dim=1), self.mean

    def get_actions(self, deterministic: bool = False) -> tuple[th.Tensor, th.Tensor]:
        """:meth:`mode` if ``deterministic`` else :meth:`sample`.

        :param deterministic: whether to take the most likely action
        """
        return self.mode() if deterministic else self.sample()

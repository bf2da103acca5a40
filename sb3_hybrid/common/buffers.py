"""Replay buffers for hybrid actions, built on SB3's own buffers.

Each transition stores its action as one float row ``[k, x_1 ... x_P]`` with the parameters scaled to
``[-1, 1]``, whichever of the three forms the env writes its action space in (see
:mod:`sb3_hybrid.common.spaces`): the row holds the flat parameters of all K actions. Seen from SB3 that row
is an ordinary Box action of shape ``(1 + P,)``, so the plain, n-step, Dict-observation and HER buffers (and
their pickled save/load) work unchanged: the classes here only translate the hybrid ``Tuple`` action space
into that Box before handing over to SB3.
"""

from __future__ import annotations

import warnings
from collections.abc import Generator
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import (
    DictReplayBuffer,
    DictRolloutBuffer,
    NStepReplayBuffer,
    ReplayBuffer,
    RolloutBuffer,
)
from stable_baselines3.common.vec_env import VecNormalize
from stable_baselines3.her.her_replay_buffer import HerReplayBuffer

from sb3_hybrid.common.spaces import hybrid_action_parts


def buffer_action_space(action_space: spaces.Space) -> spaces.Box:
    """The Box that a stored row ``[k, x scaled to [-1, 1]]`` lives in, for a hybrid action space.

    :param action_space: a hybrid action space in any of the three forms (flat ``Tuple((Discrete(K), Box(P)))``,
        nested or per-action Boxes): the row holds all P parameters either way
    """
    if isinstance(action_space, spaces.Box):  # already converted, e.g. a buffer re-created from its own space
        return action_space
    _, discrete, boxes = hybrid_action_parts(action_space)
    n_parameters = sum(int(box.shape[0]) for box in boxes)
    low = np.concatenate([[0.0], -np.ones(n_parameters)]).astype(np.float32)
    high = np.concatenate([[int(discrete.n) - 1.0], np.ones(n_parameters)]).astype(np.float32)
    return spaces.Box(low, high, dtype=np.float32)


def encode_buffer_actions(discrete: np.ndarray, scaled_parameters: np.ndarray) -> np.ndarray:
    """Stack discrete actions (n,) and scaled parameters (n, P) into buffer rows (n, 1 + P)."""
    discrete = np.asarray(discrete, dtype=np.float32).reshape(-1, 1)
    return np.concatenate([discrete, np.asarray(scaled_parameters, dtype=np.float32).reshape(len(discrete), -1)], axis=1)


def split_buffer_actions(actions: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
    """Split sampled buffer rows (B, 1 + P) into discrete actions (B,) as long and scaled parameters (B, P)."""
    return actions[:, 0].round().long(), actions[:, 1:]


class _HybridActionMixin:
    """Replaces the hybrid action space by its buffer-row Box before SB3's buffer sees it.

    :param buffer_size: max number of elements in the buffer
    :param observation_space: observation space
    :param action_space: the hybrid action space
    :param args: the SB3 buffer's other positional arguments
    :param kwargs: the SB3 buffer's other keyword arguments
    """

    def __init__(
        self, buffer_size: int, observation_space: spaces.Space, action_space: spaces.Space, *args: Any, **kwargs: Any
    ):
        super().__init__(buffer_size, observation_space, buffer_action_space(action_space), *args, **kwargs)  # type: ignore[call-arg]

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> Any:
        masks = self.__dict__.get("next_action_masks")
        if masks is None:  # no masks: SB3's samples, untouched
            return super()._get_samples(batch_inds, env)  # type: ignore[misc]
        # SB3 draws the env index of each sample inside _get_samples: replay that draw to read the same rows' masks,
        # leaving the global random state where SB3's call left it.
        state = np.random.get_state()
        samples = super()._get_samples(batch_inds, env)  # type: ignore[misc]
        after = np.random.get_state()
        np.random.set_state(state)
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))  # type: ignore[attr-defined]
        np.random.set_state(after)
        rows = batch_inds
        if isinstance(self, NStepReplayBuffer):
            rows = _n_step_last_indices(self, batch_inds, env_indices)
        next_masks = th.as_tensor(masks[rows, env_indices], device=samples.actions.device)
        return MaskedReplayBufferSamples(
            samples.observations,
            samples.actions,
            samples.next_observations,
            samples.dones,
            samples.rewards,
            getattr(samples, "discounts", None),
            next_masks,
        )


class HybridReplayBuffer(_HybridActionMixin, ReplayBuffer):
    """SB3's :class:`~stable_baselines3.common.buffers.ReplayBuffer` for hybrid actions (same arguments)."""


class HybridNStepReplayBuffer(_HybridActionMixin, NStepReplayBuffer):
    """SB3's :class:`~stable_baselines3.common.buffers.NStepReplayBuffer` for hybrid actions (same arguments)."""


class HybridDictReplayBuffer(_HybridActionMixin, DictReplayBuffer):
    """SB3's :class:`~stable_baselines3.common.buffers.DictReplayBuffer` for hybrid actions (same arguments)."""


class HybridHerReplayBuffer(_HybridActionMixin, HerReplayBuffer):
    """SB3's :class:`~stable_baselines3.her.HerReplayBuffer` for hybrid actions (same arguments)."""


#: SB3 buffer class -> its hybrid counterpart, so users may name either
HYBRID_BUFFER_CLASSES: dict[type[ReplayBuffer], type[ReplayBuffer]] = {
    ReplayBuffer: HybridReplayBuffer,
    NStepReplayBuffer: HybridNStepReplayBuffer,
    DictReplayBuffer: HybridDictReplayBuffer,
    HerReplayBuffer: HybridHerReplayBuffer,
}


def hybrid_buffer_class(replay_buffer_class: type[ReplayBuffer]) -> type[ReplayBuffer]:
    """Return the hybrid-action version of an SB3 replay buffer class.

    :param replay_buffer_class: an SB3 buffer class, or a class already built on ``_HybridActionMixin``
    :raises ValueError: for a buffer class that cannot store hybrid actions
    """
    if issubclass(replay_buffer_class, _HybridActionMixin):
        return replay_buffer_class
    if replay_buffer_class in HYBRID_BUFFER_CLASSES:
        return HYBRID_BUFFER_CLASSES[replay_buffer_class]
    raise ValueError(
        f"{replay_buffer_class.__name__} cannot store hybrid actions: use one of "
        f"{', '.join(c.__name__ for c in HYBRID_BUFFER_CLASSES)} (or their Hybrid* versions in sb3_hybrid.common.buffers), "
        "or subclass sb3_hybrid.common.buffers.HybridReplayBuffer"
    )


def hybrid_replay_buffer_class(
    replay_buffer_class: type[ReplayBuffer] | None,
    replay_buffer_kwargs: dict[str, Any],
    observation_space: spaces.Space,
    n_steps: int,
    gamma: float,
) -> type[ReplayBuffer]:
    """The hybrid buffer class an off-policy algorithm builds, as SB3 picks its own: the plain, n-step or Dict one
    when none is given, else the hybrid version of the given one. For the n-step buffer, ``n_steps`` and ``gamma``
    are written into ``replay_buffer_kwargs``.

    :param replay_buffer_class: the algorithm's ``replay_buffer_class`` argument
    :param replay_buffer_kwargs: the algorithm's ``replay_buffer_kwargs``, updated in place
    :param observation_space: the observation space
    :param n_steps: the algorithm's ``n_steps`` (n-step returns when > 1)
    :param gamma: the discount factor
    """
    if replay_buffer_class is not None:
        if n_steps > 1:
            warnings.warn(
                f"n_steps={n_steps} is ignored with a custom replay_buffer_class (as in SB3): pass "
                f'replay_buffer_kwargs={{"n_steps": {n_steps}, "gamma": {gamma}}} to a n-step buffer'
            )
        return hybrid_buffer_class(replay_buffer_class)
    if isinstance(observation_space, spaces.Dict):
        if n_steps > 1:
            raise ValueError("n-step returns are not supported for Dict observation spaces (as in SB3)")
        return HybridDictReplayBuffer
    if n_steps > 1:
        replay_buffer_kwargs.update({"n_steps": n_steps, "gamma": gamma})
        return HybridNStepReplayBuffer
    return HybridReplayBuffer


# ---------------------------------------------------------------------------------------------------------------------
# Invalid-action masks in the replay buffers (off-policy) and the rollout buffers (on-policy)


class MaskedReplayBufferSamples(NamedTuple):
    """SB3's replay samples plus the mask of each next observation, (B, K) bool: the Q target's max over k runs over it.

    :param observations: observations (a tensor, or a dict of them)
    :param actions: buffer rows ``[k, x scaled]``
    :param next_observations: next observations
    :param dones: done flags (without timeouts)
    :param rewards: rewards (n-step returns with the n-step buffer)
    :param discounts: per-sample discounts of the n-step buffer, else ``None``
    :param next_action_masks: the next observations' action masks
    """

    observations: Any
    actions: th.Tensor
    next_observations: Any
    dones: th.Tensor
    rewards: th.Tensor
    discounts: th.Tensor | None
    next_action_masks: th.Tensor


def _n_step_last_indices(buffer: NStepReplayBuffer, batch_inds: np.ndarray, env_indices: np.ndarray) -> np.ndarray:
    """The buffer index of the next observation of each n-step sample, as NStepReplayBuffer._get_samples finds it."""
    last_valid_index = buffer.pos - 1
    timeouts = buffer.timeouts.copy()
    timeouts[last_valid_index] = np.logical_or(timeouts[last_valid_index], np.logical_not(buffer.dones[last_valid_index]))
    indices = (batch_inds[:, None] + np.arange(buffer.n_steps).reshape(1, -1)) % buffer.buffer_size
    done_or_truncated = np.logical_or(buffer.dones[indices, env_indices[:, None]], timeouts[indices, env_indices[:, None]])
    done_idx = np.where(done_or_truncated.any(axis=1), done_or_truncated.argmax(axis=1), buffer.n_steps - 1)
    return (batch_inds + done_idx) % buffer.buffer_size


def enable_next_action_masks(buffer: ReplayBuffer, mask_size: int) -> None:
    """Give a replay buffer room for the next observation's action mask of every transition, so that its samples are
    :class:`MaskedReplayBufferSamples`. Before each ``add``, :func:`store_next_action_masks` writes the masks of the
    transitions being added. A buffer never given masks samples exactly as before (same arrays, same random draws).

    :param buffer: a hybrid replay buffer (plain, n-step or Dict; not HER, whose relabelled goals have no stored mask)
    :param mask_size: the number K of discrete actions
    """
    if isinstance(buffer, HerReplayBuffer):
        raise NotImplementedError("Action masks are not supported with HerReplayBuffer (a relabelled goal has no stored mask)")
    if getattr(buffer, "optimize_memory_usage", False):
        raise NotImplementedError("Action masks are not supported with optimize_memory_usage=True")
    if not isinstance(buffer, _HybridActionMixin):
        raise TypeError(f"{type(buffer).__name__} is not a hybrid replay buffer")
    current = getattr(buffer, "next_action_masks", None)
    if current is None or current.shape[2] != mask_size:
        buffer.next_action_masks = np.ones((buffer.buffer_size, buffer.n_envs, mask_size), dtype=bool)  # type: ignore[attr-defined]


def store_next_action_masks(buffer: ReplayBuffer, masks: np.ndarray) -> None:
    """Write the next observations' masks (n_envs, K) of the transitions the next ``add`` stores.

    :param buffer: a buffer prepared by :func:`enable_next_action_masks`
    :param masks: the masks, one row per env
    """
    buffer.next_action_masks[buffer.pos] = masks  # type: ignore[attr-defined]


class HybridRolloutBufferSamples(NamedTuple):
    """A minibatch of a :class:`HybridRolloutBuffer`.

    :param observations: observations (a tensor, or a dict of them)
    :param actions: rows ``[discrete choices (n_heads), scaled parameters (P)]`` as sampled
    :param old_values: value estimates at collection
    :param old_log_prob: the discrete head's log-probabilities at collection
    :param old_parameter_log_prob: the parameter head's log-probabilities at collection
    :param advantages: GAE advantages
    :param returns: lambda-returns
    :param action_masks: the masks the actions were sampled under, (B, mask size) bool, or ``None``
    """

    observations: Any
    actions: th.Tensor
    old_values: th.Tensor
    old_log_prob: th.Tensor
    old_parameter_log_prob: th.Tensor
    advantages: th.Tensor
    returns: th.Tensor
    action_masks: th.Tensor | None


def rollout_action_space(n_heads: int, n_parameters: int) -> spaces.Box:
    """The Box a rollout buffer's action row ``[choices (n_heads), scaled parameters (P)]`` lives in.

    :param n_heads: number of categorical heads
    :param n_parameters: number P of parameters
    """
    return spaces.Box(-np.inf, np.inf, (n_heads + n_parameters,), dtype=np.float32)


class _HybridRolloutMixin:
    """Adds the parameter head's log-probabilities and the action masks to SB3's rollout buffers.

    :param buffer_size: number of steps per env in a rollout
    :param observation_space: observation space
    :param action_space: the Box of :func:`rollout_action_space`
    :param device: PyTorch device
    :param gae_lambda: GAE lambda
    :param gamma: discount factor
    :param n_envs: number of parallel envs
    :param mask_size: length of an action mask (the sum of the heads' sizes); 0 stores no masks
    """

    buffer_size: int
    n_envs: int
    pos: int
    generator_ready: bool

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        device: th.device | str = "auto",
        gae_lambda: float = 1,
        gamma: float = 0.99,
        n_envs: int = 1,
        mask_size: int = 0,
    ):
        self.mask_size = mask_size
        super().__init__(buffer_size, observation_space, action_space, device, gae_lambda, gamma, n_envs)  # type: ignore[call-arg]

    def reset(self) -> None:
        self.parameter_log_probs = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)
        self.action_masks = np.ones((self.buffer_size, self.n_envs, self.mask_size), dtype=bool)
        super().reset()  # type: ignore[misc]

    def add(  # type: ignore[override]
        self,
        obs: Any,
        action: np.ndarray,
        reward: np.ndarray,
        episode_start: np.ndarray,
        value: th.Tensor,
        log_prob: th.Tensor,
        parameter_log_prob: th.Tensor,
        action_masks: np.ndarray | None = None,
    ) -> None:
        """Store one step of every env.

        :param obs: observations
        :param action: rows ``[choices, scaled parameters]`` (n_envs, n_heads + P)
        :param reward: rewards
        :param episode_start: episode-start flags
        :param value: value estimates
        :param log_prob: the discrete head's log-probabilities
        :param parameter_log_prob: the parameter head's log-probabilities
        :param action_masks: the masks the actions were sampled under (n_envs, mask size), or ``None``
        """
        self.parameter_log_probs[self.pos] = parameter_log_prob.detach().cpu().numpy().reshape(-1)
        if action_masks is not None and self.mask_size:
            self.action_masks[self.pos] = action_masks
        super().add(obs, action, reward, episode_start, value, log_prob)  # type: ignore[misc]

    def get(self, batch_size: int | None = None) -> Generator[HybridRolloutBufferSamples, None, None]:  # type: ignore[override]
        if not self.generator_ready:
            swap = RolloutBuffer.swap_and_flatten
            self.parameter_log_probs = swap(self.parameter_log_probs)
            self.action_masks = swap(self.action_masks)
        yield from super().get(batch_size)  # type: ignore[misc]

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> HybridRolloutBufferSamples:  # type: ignore[override]
        base = super()._get_samples(batch_inds, env)  # type: ignore[misc]
        to_torch = self.to_torch  # type: ignore[attr-defined]
        return HybridRolloutBufferSamples(
            observations=base.observations,
            actions=base.actions,
            old_values=base.old_values,
            old_log_prob=base.old_log_prob,
            old_parameter_log_prob=to_torch(self.parameter_log_probs[batch_inds].flatten()),
            advantages=base.advantages,
            returns=base.returns,
            action_masks=to_torch(self.action_masks[batch_inds]) if self.mask_size else None,
        )


class HybridRolloutBuffer(_HybridRolloutMixin, RolloutBuffer):  # type: ignore[misc]
    """SB3's :class:`~stable_baselines3.common.buffers.RolloutBuffer` for hybrid actions: also the parameter head's
    log-probabilities and, when ``mask_size > 0``, the action masks (see :class:`_HybridRolloutMixin`)."""


class HybridDictRolloutBuffer(_HybridRolloutMixin, DictRolloutBuffer):  # type: ignore[misc]
    """SB3's :class:`~stable_baselines3.common.buffers.DictRolloutBuffer` for hybrid actions (Dict observations)."""

"""The paper's two non-hybrid baselines, on the same tasks, physics, robot and controller as the hybrid envs.

* :class:`DiscretePrimitives` (ids ``Peg<Shape>Discrete-v0``): the discrete primitives of Vuong et al. as
  the paper's "Baselines" section describes them, 52 fixed primitives behind a ``Discrete(52)`` action, for
  DQN.
* :class:`~peg_envs.velocity.PegVelocityEnv` (ids ``Peg<Shape>Velocity-v0``): continuous velocity control, a
  Cartesian twist (``Box(6)``) held for a fixed time each step, for SAC. It lives in :mod:`peg_envs.velocity`
  and is re-exported here.

Both share :class:`~peg_envs.peg_in_hole.PegInHoleEnv`'s robot, task, reset, observation, reward, success,
safety checks and termination; only the action interface differs. This module also holds :class:`ScaleReward`,
:class:`PotentialShaping` and (from :mod:`peg_envs.domain_randomization`) :class:`DomainRandomization`.

**The 52 discrete primitives.** The paper: "six translation or rotation directions (±X, ±Y, ±Z), two
velocity choices (v = 0.2 or 0.5), and four force thresholds (f_lim = 1, 2, 3, +inf). Thus the total
primitive numbers are 48 for translation and rotation, 4 for insertion." 48 = 6 x 2 x 4 leaves room for
six signed directions *in all*, not six per type (that would be 96 + 4 = 100). The six directions are read
as the three signed axes, of which X and Y translate and Z rotates (yaw):

* translation along ±X, ±Y (4 directions), rotation about ±Z (2 directions), each at 2 speeds and with 4
  force limits: (4 + 2) x 2 x 4 = 48;
* insertion, (0, 0, -v_max) as in the hybrid env, with the 4 force limits: 4. Total 52.

Why this reading: these are exactly the degrees of freedom the task leaves uncertain (the hole's pose is
noisy in x, y and yaw, the peg starts upright above the hole, displaced in x, y and yaw), and the
downward motion along Z is what the 4 insertion primitives are for. The other reading (both types along
all three axes, 100 primitives) is one keyword away: ``translation_axes="xyz", rotation_axes="xyz"``.

**Speeds.** The paper's "v = 0.2 or 0.5" are in the units it gives ``v_max = 0.5 cm/s or rad/s`` in, so
0.5 is full speed: the speeds are the fractions 0.4 and 1.0 of the env's ``v_max`` (translation) and
``w_max`` (rotation). A slow primitive keeps its travel limit and gets its time-out scaled by 1 / speed,
so that it can move as far as a fast one (the env's time-out is twice the duration of a full-speed
translation; unscaled, a 0.4 v_max translation would time out after 20 of its 25 mm).

**f_lim = +inf** is a real "no force limit": such a primitive ends only on its travel limit, its time-out
or a safety stop (30 N by default, which ends the episode). The wrapper hands the env ready-made
:class:`~peg_envs.primitives.Primitive` objects, which :meth:`PegInHoleEnv.step` accepts besides ``(k, x)``,
because the hybrid Box bounds f_lim to [0, 5] N.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any, SupportsFloat, SupportsInt

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from peg_envs.config import (
    DISCRETE_ENV_SETTINGS,
    DISCRETE_SETTINGS,
    DiscreteConfig,
    EthernetConfig,
    SceneConfig,
    WaterproofConfig,
    document_settings,
    read_settings,
    settings_of,
)
from peg_envs.domain_randomization import DomainRandomization
from peg_envs.geometry import PegShape
from peg_envs.peg_in_hole import PegInHoleEnv
from peg_envs.primitives import (
    ACTION_PARAMETER_SIZES,
    Primitive,
    PrimitiveConfig,
    PrimitiveType,
    make_primitive,
    parameter_slice,
)
from peg_envs.velocity import PegVelocityEnv

__all__ = ["DiscretePrimitiveSpec", "DiscretePrimitives", "DomainRandomization", "PegVelocityEnv", "PotentialShaping",
           "ScaleReward", "make_discrete_env"]

_AXES = "xyz"


@dataclasses.dataclass(frozen=True)
class DiscretePrimitiveSpec:
    """One discrete primitive, as the agent's action table lists it.

    :param kind: translation, rotation or insertion
    :param axis: "x", "y" or "z": the direction of a translation, the axis of a rotation ("z" for insertion)
    :param sign: +1 or -1 along (about) the axis
    :param speed: fraction of ``v_max`` (translation, insertion) or ``w_max`` (rotation)
    :param f_lim: force limit (N); ``math.inf`` for none
    """

    kind: PrimitiveType
    axis: str
    sign: int
    speed: float
    f_lim: float

    def __str__(self) -> str:
        unit = "w_max" if self.kind is PrimitiveType.ROTATION else "v_max"
        sign = "+" if self.sign > 0 else "-"
        return f"{self.kind.name.lower()} {sign}{self.axis} at {self.speed:g} {unit}, f_lim {self.f_lim:g} N"

    def primitive(self, config: PrimitiveConfig, scale_timeout: bool = False) -> Primitive:
        """The :class:`Primitive` of this spec under the env's constants (travel limits, speeds, time-out).

        :param config: the env's primitive constants
        :param scale_timeout: divide the time-out by the speed, so that a slow primitive moves as far as a fast
            one; ``False`` (default): the env's time-out, as the same primitive has in the hybrid env
        """
        params = np.zeros(sum(ACTION_PARAMETER_SIZES), dtype=np.float32)
        if self.kind is not PrimitiveType.INSERTION:
            params[parameter_slice(self.kind).start + _AXES.index(self.axis)] = self.sign * self.speed
        # make_primitive sets twist, travel limit, time-out and lever arm as the hybrid env does; f_lim is
        # replaced because the hybrid Box cannot hold f_lim = inf
        primitive = dataclasses.replace(make_primitive(int(self.kind), params, config), f_lim=float(self.f_lim))
        if scale_timeout:
            primitive = dataclasses.replace(primitive, timeout=config.timeout / self.speed)
        return primitive


def discrete_primitive_specs(translation_axes: str = DiscreteConfig.translation_axes,
                             rotation_axes: str = DiscreteConfig.rotation_axes,
                             speeds: Sequence[float] = DiscreteConfig.speeds,
                             force_limits: Sequence[float] = DiscreteConfig.force_limits) -> tuple[DiscretePrimitiveSpec, ...]:
    """The action table: translations, then rotations (per axis, + before -, per speed, per force limit),
    then one full-speed insertion per force limit. See the module docstring for the defaults."""
    for axes in (translation_axes, rotation_axes):
        if len(set(axes)) != len(axes) or not set(axes) <= set(_AXES):
            raise ValueError(f"axes must be distinct letters of 'xyz', got {axes!r}")
    if not speeds or not all(0.0 < s <= 1.0 for s in speeds) or len(set(speeds)) != len(speeds):
        raise ValueError(f"speeds must be distinct fractions in (0, 1], got {speeds}")
    if not force_limits or not all(f >= 0.0 for f in force_limits) or len(set(force_limits)) != len(force_limits):
        raise ValueError(f"force limits must be distinct and non-negative (N), got {force_limits}")
    specs = [
        DiscretePrimitiveSpec(kind, axis, sign, float(speed), float(f_lim))
        for kind, axes in ((PrimitiveType.TRANSLATION, translation_axes), (PrimitiveType.ROTATION, rotation_axes))
        for axis in axes
        for sign in (1, -1)
        for speed in speeds
        for f_lim in force_limits
    ]
    specs += [DiscretePrimitiveSpec(PrimitiveType.INSERTION, "z", -1, 1.0, float(f)) for f in force_limits]
    return tuple(specs)


class DiscretePrimitives(gym.ActionWrapper):
    """The discrete-primitive baseline (Vuong et al.): a ``Discrete(52)`` action over a peg-in-hole env.

    .. rubric:: Description

    The paper's discrete baseline: each action is one primitive with fixed parameters, drawn from a table of
    directions, speeds and force limits, run by the wrapped env's controller. The registered
    ``Peg<Task>Discrete-v0`` ids are this wrapper around :class:`~peg_envs.peg_in_hole.PegInHoleEnv`, built by
    :func:`make_discrete_env`.

    .. rubric:: Action Space

    ``Discrete(52)`` by default, in the order of :func:`discrete_primitive_specs` (:attr:`specs` lists them,
    ``str(spec)`` names one):

    =======  ===========  ==============  ===============  ===============
    actions  primitive    direction       speed            f_lim (N)
    =======  ===========  ==============  ===============  ===============
    0-15     translation  +x, -x          0.4, 1.0 v_max   1, 2, 3, inf
    16-31    translation  +y, -y          0.4, 1.0 v_max   1, 2, 3, inf
    32-47    rotation     about +z, -z    0.4, 1.0 w_max   1, 2, 3, inf
    48-51    insertion    -z              1.0 v_max        1, 2, 3, inf
    =======  ===========  ==============  ===============  ===============

    Index = ((direction * n_speeds) + speed) * n_force_limits + force limit, directions in the order
    +x, -x, +y, -y, +z rotation, -z rotation. Travel limits (25 mm, 4 degrees) and time-out (10 s) are the
    env's, as the same primitive has them in the hybrid env: a free 0.4 v_max translation times out after
    20 mm, a full-speed one stops at 25 mm, so positions are reachable on a 5 mm lattice (rotations, 4 degrees
    either way). An action that is not an integer in range raises ``ValueError``.

    The contact preload a stop keeps is a robot option (``MujocoRobot(stop_keeps_preload=True)``), which
    :func:`make_discrete_env` (the registered ids) turns on; see docs/peg_envs.md, "Baselines".

    .. rubric:: Observation Space

    The wrapped env's, as :class:`~peg_envs.peg_in_hole.PegInHoleEnv`: ``Box(18)`` in the nominal hole frame.

    .. rubric:: Rewards

    As :class:`~peg_envs.peg_in_hole.PegInHoleEnv`.

    .. rubric:: Starting State

    As :class:`~peg_envs.peg_in_hole.PegInHoleEnv` (the same draw from the same seed).

    .. rubric:: Episode End

    As :class:`~peg_envs.peg_in_hole.PegInHoleEnv`: termination on success, a safety stop or an unstable
    simulation, truncation after ``max_primitives`` primitives; the same ``info``.

    .. rubric:: Arguments

    ``env``: a :class:`~peg_envs.peg_in_hole.PegInHoleEnv`, possibly wrapped. The keywords of the action table are
    declared in :mod:`peg_envs.config` (:data:`~peg_envs.config.DISCRETE_SETTINGS`); the registered ids
    (:func:`make_discrete_env`) take them, ``keep_preload`` and every keyword of
    :class:`~peg_envs.peg_in_hole.PegInHoleEnv` (:data:`~peg_envs.config.DISCRETE_ENV_SETTINGS`):

    .. settings-table::

    .. rubric:: Version History

    * v0: 52 primitives (the paper's 48 + 4), the env's time-out (a 5 mm lattice) and, in the registered ids, the
      stop that keeps the contact preload (``scale_timeout=True`` and ``keep_preload=False`` give the reading
      without preload and with speed-scaled time-outs).
    """

    def __init__(self, env: gym.Env, **settings: Any) -> None:
        table = DiscreteConfig(**read_settings(DISCRETE_SETTINGS, settings, type(self).__name__).get(DiscreteConfig, {}))
        super().__init__(env)
        config = getattr(env.unwrapped, "primitive_config", None)
        if not isinstance(config, PrimitiveConfig):
            raise TypeError(f"DiscretePrimitives wraps a PegInHoleEnv, got {type(env.unwrapped).__name__}")
        self.specs = discrete_primitive_specs(table.translation_axes, table.rotation_axes, table.speeds, table.force_limits)
        self.primitives = tuple(spec.primitive(config, table.scale_timeout) for spec in self.specs)
        self.action_space = spaces.Discrete(len(self.specs))

    def action(self, action: SupportsInt) -> Primitive:
        if isinstance(action, np.ndarray) and action.shape == ():
            action = action.item()
        if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
            raise ValueError(f"a discrete primitive is an integer in 0..{len(self.specs) - 1}, got {action!r}")
        if not 0 <= action < len(self.specs):
            raise ValueError(f"a discrete primitive is an integer in 0..{len(self.specs) - 1}, got {action}")
        return self.primitives[int(action)]


def make_discrete_env(shape: str | PegShape | WaterproofConfig | EthernetConfig = SceneConfig.shape,
                      **settings: Any) -> DiscretePrimitives:
    """Entry point of the ``Peg<Shape>Discrete-v0`` ids: a :class:`PegInHoleEnv` (its keywords) wrapped in
    :class:`DiscretePrimitives` (the keywords of :data:`~peg_envs.config.DISCRETE_SETTINGS`), whose robot keeps the
    contact preload after a stop unless ``keep_preload=False`` (merged into ``robot_kwargs``)."""
    given = read_settings(DISCRETE_ENV_SETTINGS, {"shape": shape, **settings}, "make_discrete_env")
    discrete = DiscreteConfig(**given.get(DiscreteConfig, {}))
    own = {s.keyword for s in settings_of(DiscreteConfig)}
    env_settings = {name: value for name, value in settings.items() if name not in own}
    robot_kwargs = {"stop_keeps_preload": discrete.keep_preload, **(env_settings.pop("robot_kwargs", None) or {})}
    table = {s.keyword: getattr(discrete, s.field) for s in DISCRETE_SETTINGS}
    return DiscretePrimitives(PegInHoleEnv(shape, robot_kwargs=robot_kwargs, **env_settings), **table)


DiscretePrimitives.__doc__ = document_settings(DiscretePrimitives.__doc__, settings_of(DiscreteConfig))
make_discrete_env.metadata = PegInHoleEnv.metadata  # type: ignore[attr-defined]  # gym.make reads render modes here


class ScaleReward(gym.RewardWrapper):
    """Multiply every reward by a constant: the optimal policy is unchanged, the value targets shrink.

    The peg reward ``10 ** (3 - d)`` reaches 1000 per primitive, and with the reward to go about 2e4 on a
    successful primitive (3e5 on a successful velocity step); SB3's DQN fits Q with a Huber loss, whose
    gradient is capped at 1 per sample, and SAC's entropy term is of order 1. Usable as an RL Zoo
    ``env_wrapper``; the shipped yml files do not use it (a DQN pilot with it learned no faster, see
    docs/peg_envs.md).

    :param env: any env
    :param scale: the factor (dimensionless); 1e-3 maps the goal reward 1000 to 1
    """

    def __init__(self, env: gym.Env, scale: float = 1e-3) -> None:
        if not math.isfinite(scale) or scale <= 0.0:
            raise ValueError(f"scale must be positive and finite, got {scale}")
        super().__init__(env)
        self.scale = scale

    def reward(self, reward: SupportsFloat) -> float:
        return float(reward) * self.scale


class PotentialShaping(gym.Wrapper):
    """Add the potential-based shaping term ``gamma * Phi(s') - Phi(s)`` to every reward (Ng, Harada and Russell,
    "Policy invariance under reward transformations", ICML 1999), with ``Phi(s) = -scale * d_obs(s)`` and
    ``d_obs`` the distance (cm) from the *observed* tip position to the *nominal* goal, ``goal_depth`` below
    the nominal hole: what the agent is told, not the true hole, so the term needs nothing the robot cannot
    measure and works on the real env as on the simulated one.

    Why: the peg reward ``10 ** (3 - d)`` is about 1e-3 at the reset, 6 cm from the goal, and grows only within
    2 cm of it. A primitive travels up to 25 mm, so the primitive agents reach that zone in one or two actions;
    a velocity step moves at most 1.5 mm, and random twists wander about 1 cm in a whole episode, so SAC never
    sees a reward above its value noise. The shaping term pays ``scale`` per cm of progress towards the
    nominal goal from the first step. With ``gamma`` equal to the learner's discount, the shaped Q-function is the
    original one minus ``Phi(s)``: the same greedy policy. On the last step of an episode ``Phi`` of the final
    state counts as usual (the episode does not end at potential 0), so ending far from the goal, by a safety
    stop or by the truncation, costs ``scale`` per cm still to go; that is the only departure from the original
    objective, and it agrees with the task's.

    Usable as an RL Zoo ``env_wrapper``; ``info["shaping"]`` holds the term added on each step.

    :param env: a peg env (:class:`~peg_envs.env_base.PegEnvBase` under any wrappers) with the task's observation
    :param scale: reward per cm of progress towards the nominal goal (default 10: 1.5 per full-speed velocity
        step, about the entropy terms' size, and 10 % of the goal's 1000 per step within 1 cm)
    :param gamma: the learner's discount factor (default 0.95, the shipped sac.yml's); another value still
        rewards progress but no longer keeps the greedy policy
    """

    def __init__(self, env: gym.Env, scale: float = 10.0, gamma: float = 0.95) -> None:
        if not math.isfinite(scale) or scale <= 0.0:
            raise ValueError(f"scale must be positive and finite, got {scale}")
        if not math.isfinite(gamma) or not 0.0 < gamma <= 1.0:
            raise ValueError(f"gamma must be in (0, 1], got {gamma}")
        task = getattr(env.unwrapped, "task", None)
        if task is None or not hasattr(task, "goal_depth"):
            raise ValueError(f"PotentialShaping needs a peg env (with a task and its goal depth), got {env.unwrapped!r}")
        super().__init__(env)
        self.scale = scale
        self.gamma = gamma
        # the task's observation holds the tip in cm relative to the nominal hole (peg_envs.task)
        self._goal = np.array([0.0, 0.0, -100.0 * task.goal_depth])
        self._potential = 0.0

    def potential(self, observation: np.ndarray) -> float:
        """``Phi`` of an observation: ``-scale`` x its tip's distance (cm) to the nominal goal."""
        return -self.scale * float(np.linalg.norm(np.asarray(observation[:3], dtype=np.float64) - self._goal))

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        observation, info = self.env.reset(**kwargs)
        self._potential = self.potential(observation)
        return observation, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        potential = self.potential(observation)
        shaping = self.gamma * potential - self._potential
        self._potential = potential
        return observation, float(reward) + shaping, terminated, truncated, {**info, "shaping": shaping}

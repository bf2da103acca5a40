"""Domain randomisation: the digital twin's reality gap (:mod:`peg_envs.robots.reality_gap`) drawn anew for every
training episode, so that a policy learns on the same perturbations it later meets on the twin.

:class:`DomainRandomization` wraps any simulated peg env (``Peg<Task>-v0``, ``Peg<Task>Discrete-v0``,
``Peg<Task>Velocity-v0``). At each reset it draws one :class:`~peg_envs.robots.reality_gap.RealityGapConfig` from
``gap_ranges`` and gives the env a :class:`GapRobot <peg_envs.robots.reality_gap.make_gap_robot>` with it, built
from the env's own scene: the class the twin serves with ``--reality-gap``, so a perturbation means the same in
training and on the twin. A rebuild recompiles the MuJoCo model (1-2 ms against an episode's tens of ms).

Ranges (``{key: (low, high)}``, uniform; ``latency`` uniform over the whole numbers in it), each key a field of
:class:`~peg_envs.robots.reality_gap.RealityGapConfig` with its unit and bounds (docs/guide/real_robot.md,
"Reality gap"; docs/guide/sim_to_real.md, "Domain randomisation"):

===========================  =========  ============================================================
key                          unit       meaning of a value
===========================  =========  ============================================================
``tool_stiffness_scale``     x sim      tool impedance stiffness (translation and rotation)
``twist_lag``                s          time constant of the velocity servo the twist passes through
``friction_scale``           x sim      peg-hole sliding friction
``contact_stiffness_scale``  x sim      contact stiffness (solref time constant / its square root)
``contact_damping_scale``    x sim      contact damping ratio
``force_noise``              N          std of white noise on each force component
``torque_noise``             N m        std of white noise on each torque component
``force_bias``               N          std of the per-episode force offset the tare leaves
``force_drift``              N/s        std of the per-episode force drift rate after the tare
``filter_cutoff``            Hz         cut-off of the F/T low-pass filter (0: none)
``latency``                  periods    control periods a twist acts late
``jitter``                   1          probability per period of one period more
``peg_mass_scale``           x sim      peg mass (what the sensor carries)
===========================  =========  ============================================================

``hole_bias`` is not drawn: per episode the task's ``hole_noise_std`` already offsets the hole. Seeding: a reset
with a seed reseeds the draw from that seed, so a seed gives the same gap every time; resets without one continue
that stream, so episodes differ. Empty or ``None`` ranges leave the env untouched (bit-identical to it).
``info["gap"]`` at reset holds the drawn values.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from peg_envs.robots.reality_gap import RealityGapConfig, check_gap_ranges, draw_gap, make_gap_robot

#: mixed with the episode's seed, so that the gap's draw is a stream of its own, apart from the episode's
DRAW_STREAM = 0xD0A1


class DomainRandomization(gym.Wrapper):
    """Draw the reality gap per episode from ``gap_ranges`` (see the module docstring for the keys and units).

    Usable as an RL Zoo ``env_wrapper``::

        env_wrapper:
          - peg_envs.wrappers.DomainRandomization:
              gap_ranges: {friction_scale: [1.0, 2.0], latency: [0, 2]}

    :param env: a simulated peg env (its ``unwrapped`` is a :class:`~peg_envs.peg_in_hole.PegSimEnv`)
    :param gap_ranges: ``{key: (low, high)}``; ``None`` or ``{}``: no randomisation
    :param base: the gap the keys not in ``gap_ranges`` keep (a preset name or a config); ``None``: no gap
    :raises ValueError: on an unknown key or a malformed range, naming it
    """

    def __init__(self, env: gym.Env, gap_ranges: Mapping[str, Sequence[float]] | None = None,
                 base: str | RealityGapConfig | None = None) -> None:
        super().__init__(env)
        from peg_envs.peg_in_hole import PegSimEnv
        from peg_envs.robots.reality_gap import gap_config

        if not isinstance(env.unwrapped, PegSimEnv):
            raise TypeError(f"DomainRandomization wraps a simulated peg env, got {type(env.unwrapped).__name__}")
        self.sim: PegSimEnv = env.unwrapped
        self.gap_ranges = check_gap_ranges(gap_ranges)
        self.base = gap_config(base)
        self._rng = np.random.default_rng()
        #: the gap of the current episode (None before the first reset, and while nothing is randomised)
        self.gap: RealityGapConfig | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        if not self.gap_ranges and self.base.is_none:
            return self.env.reset(seed=seed, options=options)
        if seed is not None:
            self._rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, DRAW_STREAM])
        self.gap = draw_gap(self.gap_ranges, self._rng, self.base)
        self.sim.replace_robot(make_gap_robot(self.sim.peg_shape, self.gap, **self.sim.robot_kwargs))
        obs, info = self.env.reset(seed=seed, options=options)
        info["gap"] = {key: getattr(self.gap, key) for key in self.gap_ranges}
        return obs, info


__all__ = ["DRAW_STREAM", "DomainRandomization"]

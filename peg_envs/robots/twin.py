"""The digital twin: the simulation's MuJoCo robot, built exactly as the sim env builds it, servable by
``peg-robot-server --robot mujoco``, with its true hole pose settable over the bridge.

A real cell knows only the nominal hole pose; the twin must also be told where its (simulated) hole truly
is, or a twin episode could not match a sim episode. :meth:`DigitalTwin.configure` does that, and
:func:`peg_envs.real.configure_twin` calls it from :class:`~peg_envs.real.PegRealEnv`'s reset with the
hole pose drawn from the env's seed exactly as the sim env draws its true hole.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from peg_envs.robots.base import Robot, ToolState


class DigitalTwin(Robot):
    """A :class:`~peg_envs.robots.mujoco_robot.MujocoRobot` with the small extra API a served twin needs.

    :param robot: the simulated robot
    """

    def __init__(self, robot: Any) -> None:
        self.robot = robot
        self.control_period = robot.control_period

    def configure(
        self, hole_position: Sequence[float] | np.ndarray, hole_yaw: float = 0.0, noise_seed: int | None = None
    ) -> ToolState:
        """Place the hole (top-surface centre (m), yaw (rad)) and reseed the sensor noise; resets the physics."""
        position = np.asarray(hole_position, dtype=float)
        if position.shape != (3,) or not np.all(np.isfinite(position)) or not np.isfinite(hole_yaw):
            raise ValueError("hole_position must be 3 finite numbers and hole_yaw finite")
        self.robot.set_hole_pose(position, float(hole_yaw))
        self.robot.seed(noise_seed)
        return self.robot.read_state()

    def tare(self) -> ToolState:
        """Zero the simulated F/T sensor at the current reading."""
        self.robot.tare()
        return self.robot.read_state()

    def read_state(self) -> ToolState:
        return self.robot.read_state()

    def command_twist(self, twist: np.ndarray) -> ToolState:
        return self.robot.command_twist(twist)

    def stop(self) -> ToolState:
        return self.robot.stop()

    def move_to(self, position: np.ndarray, quaternion: np.ndarray) -> ToolState:
        return self.robot.move_to(position, quaternion)

    def close(self) -> None:
        self.robot.close()


def make_twin(shape: str = "square", hole_position: Sequence[float] | None = None, hole_yaw: float = 0.0,
              **env_kwargs: Any) -> DigitalTwin:
    """Build the twin of ``PegInHoleEnv(shape, **env_kwargs)`` (same geometry, contact and impedance settings).

    :param shape: the sim env's shape ("square", "triangle", "pentagon", "round")
    :param hole_position: initial true position of the hole's top-surface centre (m); None: the env's nominal
    :param hole_yaw: initial true yaw of the hole (rad)
    :param env_kwargs: further keywords of :class:`~peg_envs.peg_in_hole.PegInHoleEnv` that shape the robot
        (``hole_size``, ``clearance``, ``hole_depth``, ``peg_length``, ``robot_kwargs``)
    """
    from peg_envs.peg_in_hole import PegInHoleEnv  # imports mujoco

    # Building the sim env and keeping its robot guarantees the twin is the sim's robot, with no copied setup.
    env = PegInHoleEnv(shape, **env_kwargs)
    twin = DigitalTwin(env.robot)
    twin.configure(env.nominal_hole.position if hole_position is None else hole_position, hole_yaw)
    return twin

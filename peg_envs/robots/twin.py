"""The digital twin: the simulation's MuJoCo robot, built by the factory the sim env uses, servable by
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

from peg_envs.geometry import HOLE_DEPTH, PEG_LENGTH, PegShape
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


def make_twin(shape: str | PegShape = "square", hole_position: Sequence[float] | None = None, hole_yaw: float = 0.0, *,
              hole_size: float | None = None, clearance: float | None = None, hole_depth: float = HOLE_DEPTH,
              peg_length: float = PEG_LENGTH, robot_kwargs: dict[str, Any] | None = None) -> DigitalTwin:
    """The twin of ``PegInHoleEnv(shape, ...)``: the sim's robot from the same factory,
    :func:`~peg_envs.robots.mujoco_robot.make_sim_robot`, with the keywords the sim env gives it.

    :param shape: "square", "triangle", "pentagon", "round", or a :class:`~peg_envs.geometry.PegShape`
    :param hole_position: initial true position of the hole's top-surface centre (m); ``None``: the origin, the
        sim env's default nominal hole
    :param hole_yaw: initial true yaw of the hole (rad)
    :param hole_size: edge length (polygon) or diameter (round) of the hole (m); ``None``: the paper's size
    :param clearance: hole size minus peg size (m); ``None``: the paper's
    :param hole_depth: depth of the hole (m; default 20 mm)
    :param peg_length: length of the peg (m; default 50 mm)
    :param robot_kwargs: further keywords of :class:`~peg_envs.robots.mujoco_robot.MujocoRobot`, as the sim env's
        ``robot_kwargs``
    """
    from peg_envs.robots.mujoco_robot import make_sim_robot  # imports mujoco

    robot = make_sim_robot(shape, hole_size=hole_size, clearance=clearance, hole_depth=hole_depth, peg_length=peg_length,
                           **(robot_kwargs or {}))
    twin = DigitalTwin(robot)
    twin.configure(np.zeros(3) if hole_position is None else hole_position, hole_yaw)
    return twin

"""A kinematic stand-in for a robot, for tests that need no physics: a point that integrates the twist.

Below ``floor_z`` the tool presses into a spring floor, which pushes back with ``stiffness`` N/m, so tests
can produce a known contact force by driving down.
"""

from __future__ import annotations

import numpy as np

from peg_envs.robots.base import Robot, ToolState


class KinematicRobot(Robot):
    """Point tool integrating the commanded twist exactly, with a spring floor.

    :param position: start position (m)
    :param floor_z: height of the floor (m)
    :param stiffness: floor stiffness (N/m)
    :param control_period: seconds one command lasts (s)
    """

    def __init__(
        self,
        position: list[float] | None = None,
        floor_z: float = 0.0,
        stiffness: float = 2000.0,
        control_period: float = 0.005,
    ) -> None:
        self.position = np.array([0.0, 0.0, 0.03] if position is None else position, dtype=float)
        self.quaternion = np.array([1.0, 0.0, 0.0, 0.0])
        self.twist = np.zeros(6)
        self.floor_z = floor_z
        self.stiffness = stiffness
        self.control_period = control_period
        self.time = 0.0
        self.commands = 0
        self.stops = 0
        self.configured: dict = {}

    def read_state(self) -> ToolState:
        force = np.zeros(3)
        force[2] = self.stiffness * max(0.0, self.floor_z - self.position[2])
        return ToolState(
            position=self.position.copy(),
            quaternion=self.quaternion.copy(),
            linear_velocity=self.twist[:3].copy(),
            angular_velocity=self.twist[3:].copy(),
            force=force,
            torque=np.zeros(3),
            time=self.time,
            extras={"commands": self.commands},
        )

    def command_twist(self, twist: np.ndarray) -> ToolState:
        self.twist = np.asarray(twist, dtype=float).copy()
        self.position = self.position + self.twist[:3] * self.control_period
        self.time += self.control_period
        self.commands += 1
        return self.read_state()

    def stop(self) -> ToolState:
        self.twist = np.zeros(6)
        self.stops += 1
        return self.read_state()

    def move_to(self, position: np.ndarray, quaternion: np.ndarray) -> ToolState:
        self.position = np.asarray(position, dtype=float).copy()
        self.quaternion = np.asarray(quaternion, dtype=float).copy()
        self.twist = np.zeros(6)
        return self.read_state()

    def configure(self, hole_position: list[float] | None = None, hole_yaw: float | None = None) -> ToolState:
        self.configured.update(hole_position=hole_position, hole_yaw=hole_yaw)
        return self.read_state()


def make_kinematic_robot(**kwargs) -> KinematicRobot:
    """Factory for ``peg-robot-server --robot kinematic_robot:make_kinematic_robot``."""
    return KinematicRobot(**kwargs)


class LoggingKinematicRobot(KinematicRobot):
    """A KinematicRobot that appends ``stop`` and ``close`` to a file as they happen (for a server process's exit)."""

    def __init__(self, log: str, **kwargs) -> None:
        super().__init__(**kwargs)
        self.log = log

    def _note(self, word: str) -> None:
        with open(self.log, "a") as handle:
            handle.write(word + "\n")

    def stop(self) -> ToolState:
        self._note("stop")
        return super().stop()

    def close(self) -> None:
        self._note("close")


def make_logging_robot(log: str, **kwargs) -> LoggingKinematicRobot:
    """Factory for ``peg-robot-server --robot kinematic_robot:make_logging_robot --robot-arg log=PATH``."""
    return LoggingKinematicRobot(log, **kwargs)

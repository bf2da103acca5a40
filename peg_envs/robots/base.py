"""The smallest robot interface the primitive controller needs.

Every backend (the MuJoCo simulation, a remote robot behind a network bridge, a safety wrapper, a user's
driver for a physical arm) implements :class:`Robot`. Units are SI everywhere: metres, radians, newtons,
newton-metres, seconds. All vectors are expressed in the robot's base frame (the world frame of the
simulation); orientations are unit quaternions in MuJoCo's ``(w, x, y, z)`` order.
"""

from __future__ import annotations

import abc
import dataclasses
from dataclasses import dataclass, field

import numpy as np


class RobotFault(RuntimeError):
    """Raised when a robot refuses a command because it is (or has just been) stopped by a fault."""


@dataclass(frozen=True)
class ToolState:
    """State of the tool point (the peg tip frame) as the controller sees it.

    :param position: tool position in the base frame (m), shape (3,)
    :param quaternion: tool orientation ``(w, x, y, z)`` in the base frame, shape (4,)
    :param linear_velocity: tool linear velocity in the base frame (m/s), shape (3,)
    :param angular_velocity: tool angular velocity in the base frame (rad/s), shape (3,)
    :param force: external force acting ON the tool, base frame (N), shape (3,), as an F/T sensor reports it after tare
    :param torque: external torque acting on the tool about the tool point, base frame (N m), shape (3,)
    :param time: robot clock (s)
    """

    position: np.ndarray
    quaternion: np.ndarray
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    time: float = 0.0
    extras: dict = field(default_factory=dict)

    @classmethod
    def from_arrays(
        cls,
        position: np.ndarray,
        quaternion: np.ndarray,
        linear_velocity: np.ndarray,
        angular_velocity: np.ndarray,
        force: np.ndarray,
        torque: np.ndarray,
        time: float,
    ) -> ToolState:
        """The same state as the constructor builds, with no extras, four times faster: a simulated robot makes one
        per control period, where the frozen dataclass's field-by-field ``__setattr__`` is a visible share of the
        Python time per physics step. The arrays are taken as they are (not copied)."""
        state = object.__new__(cls)
        state.__dict__.update(
            position=position,
            quaternion=quaternion,
            linear_velocity=linear_velocity,
            angular_velocity=angular_velocity,
            force=force,
            torque=torque,
            time=time,
            extras={},
        )
        return state

    @classmethod
    def from_floats(cls, values: tuple[float, ...]) -> ToolState:
        """The state of the 20 floats in the order of :meth:`floats`, with no extras. Its arrays are made when
        first read: a simulated robot makes one state per control period, and the controller reads its floats only.
        """
        if len(values) != N_FLOATS:
            raise ValueError(f"a ToolState has {N_FLOATS} floats, got {len(values)}")
        state = object.__new__(_FloatToolState)
        state.__dict__.update(_floats=values, time=values[-1], extras={})
        return state

    def floats(self) -> tuple[float, ...]:
        """The state as 20 plain floats: position (3), quaternion (4), linear velocity (3), angular velocity (3),
        force (3), torque (3), time. What a check run every control period reads, in one call."""
        return (
            *self.position.tolist(),
            *self.quaternion.tolist(),
            *self.linear_velocity.tolist(),
            *self.angular_velocity.tolist(),
            *self.force.tolist(),
            *self.torque.tolist(),
            float(self.time),
        )

    @property
    def wrench(self) -> np.ndarray:
        """Force and torque stacked, shape (6,)."""
        return np.concatenate([self.force, self.torque])


#: how many floats :meth:`ToolState.floats` holds: the six arrays' 19, then the time
N_FLOATS = 20
#: where each array field of a :class:`ToolState` lies in :meth:`ToolState.floats`
FLOAT_LAYOUT = {
    "position": slice(0, 3),
    "quaternion": slice(3, 7),
    "linear_velocity": slice(7, 10),
    "angular_velocity": slice(10, 13),
    "force": slice(13, 16),
    "torque": slice(16, 19),
}
#: the array fields of a :class:`ToolState`, in the order of its floats
STATE_FIELDS = tuple(FLOAT_LAYOUT)


class _FloatToolState(ToolState):
    """A :class:`ToolState` held as its floats (:meth:`ToolState.from_floats`); each array is made at its first reading."""

    def __getattr__(self, name: str) -> np.ndarray:
        # Called only for a name not in the instance dict: an array not read yet (or a missing attribute).
        where = FLOAT_LAYOUT.get(name)
        values = self.__dict__.get("_floats")
        if where is None or values is None:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        array = np.array(values[where])
        self.__dict__[name] = array
        return array

    def floats(self) -> tuple[float, ...]:
        held = self.__dict__
        values = held.get("_floats")
        # Once an array has been read it may have been edited in place (a wrapper taring the force, say): then the
        # arrays, not the floats the state was made from, are the state.
        if values is None or held["time"] is not values[-1] or any(name in held for name in FLOAT_LAYOUT):
            return super().floats()
        return values

    def __setattr__(self, name: str, value: object) -> None:
        raise dataclasses.FrozenInstanceError(f"cannot assign to field {name!r}")

    def __delattr__(self, name: str) -> None:
        raise dataclasses.FrozenInstanceError(f"cannot delete field {name!r}")


class Robot(abc.ABC):
    """A Cartesian-velocity-controlled arm holding a peg, with a wrist force/torque sensor.

    Implementations command a twist for one control period at a time; holding the same twist over many
    periods is how the controller executes a primitive. ``stop`` must bring the tool to rest and is
    always safe to call.

    Two methods are optional and duck-typed: ``tare()`` (zero the F/T sensor) and
    ``command_twist_floats(twist)``, which a simulated robot defines so that the controller's loop makes no
    :class:`ToolState` a period: the same as ``command_twist(np.array(twist)).floats()``, with the twist as six
    floats. The controller looks the latter up on the robot's class, so that a wrapper that hands unknown
    attributes on to a robot it wraps still has its own ``command_twist`` called.
    """

    #: seconds a single :meth:`command_twist` holds its twist
    control_period: float = 0.005

    @abc.abstractmethod
    def read_state(self) -> ToolState:
        """Return the current tool state without moving."""

    @abc.abstractmethod
    def command_twist(self, twist: np.ndarray) -> ToolState:
        """Hold ``twist`` = (vx, vy, vz, wx, wy, wz) (m/s, rad/s, base frame) for one control period.

        :return: the tool state at the end of the period
        """

    @abc.abstractmethod
    def stop(self) -> ToolState:
        """Bring the tool to rest (zero twist) and return the state."""

    @abc.abstractmethod
    def move_to(self, position: np.ndarray, quaternion: np.ndarray) -> ToolState:
        """Move the tool, free of contact, to a pose; used by ``reset``. May be slow on real hardware."""

    def close(self) -> None:  # noqa: B027 - optional hook, most robots hold nothing to release
        """Release connections and resources."""

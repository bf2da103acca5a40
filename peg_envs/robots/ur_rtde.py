"""A :class:`~peg_envs.robots.base.Robot` driver for Universal Robots arms through ``ur_rtde``.

``pip install ur_rtde`` (not a dependency of this package; imported only when a :class:`URRobot` is built
without injected interfaces). Serve it with
``peg-robot-server --robot peg_envs.robots.ur_rtde:URRobot --robot-arg host=192.168.1.10 ...``.
See ``docs/real_robot.md``: the driver has been checked here against mocked interfaces only, never
against an arm.

Units and frames: UR poses are ``[x, y, z, rx, ry, rz]`` (m, rotation vector in rad) of the TCP in the base
frame; TCP speeds ``[vx, vy, vz, wx, wy, wz]`` (m/s, rad/s) in the base frame; ``getActualTCPForce`` is
``[Fx, Fy, Fz, Tx, Ty, Tz]`` (N, N m) in the base frame, at the TCP. Set the TCP (on the pendant, or with
``tcp_offset``) to the peg tip. The env's tool frame has its z axis along the peg, pointing from the tip
to the wrist (up when the peg hangs down), while a UR TCP's z axis points out of the flange (down):
``tool_quaternion`` is that fixed rotation.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from peg_envs.robots.base import Robot, RobotFault, ToolState
from peg_envs.rotations import quat_conj, quat_mul, quat_to_rotvec, rotvec_to_quat


class URRobot(Robot):
    """Cartesian velocity control of a UR arm over RTDE, with its wrist force/torque reading.

    :param host: IP address or host name of the robot controller
    :param control_period: seconds one :meth:`command_twist` holds its twist; 0.002 is the 500 Hz of e-Series
        controllers, 0.008 the 125 Hz of CB3 (s)
    :param acceleration: linear acceleration of ``speedL`` towards each commanded twist (m/s^2)
    :param stop_acceleration: deceleration of ``speedStop`` (m/s^2)
    :param move_speed: tool speed of ``moveL`` in :meth:`move_to` (m/s)
    :param move_acceleration: tool acceleration of ``moveL`` (m/s^2)
    :param tcp_offset: TCP pose ``[x, y, z, rx, ry, rz]`` in the flange frame (m, rad) to set at start; None keeps
        the TCP configured on the pendant
    :param tool_quaternion: orientation ``(w, x, y, z)`` of the env's tool frame in the UR TCP frame; the default
        (half a turn about x) maps a TCP pointing down to the sim's upright peg frame
    :param force_sign: +1 if ``getActualTCPForce`` reports the force acting ON the tool, -1 if it reports the force
        the tool exerts; check on your arm by pushing the tool up by hand: the reported ``force[2]`` must rise
    :param tare_on_move: also zero the F/T sensor (``zeroFtSensor``) after every :meth:`move_to`; off by default
        because :class:`~peg_envs.real.PegRealEnv` calls :meth:`tare` itself at the start pose
    :param controller_watchdog: seconds the UR controller waits for the next command before it ends the RTDE control
        script, which stops the arm (``setWatchdog`` of ur_rtde, kicked by every command): this holds when the
        server process dies without a word (``SIGKILL``, a crash, a cut cable), which its own watchdog cannot cover.
        None: no controller-side watchdog. While it is on, :meth:`move_to` runs ``moveL`` asynchronously and keeps
        kicking until the move ends; after an idle spell the script is uploaded again before the next motion
    :param move_timeout: longest :meth:`move_to` (s) while the controller watchdog is on; the arm is stopped after it
    :param control: an ``rtde_control.RTDEControlInterface`` (or a stand-in with the same methods, for tests);
        None connects to ``host``
    :param receive: an ``rtde_receive.RTDEReceiveInterface`` (or a stand-in); None connects to ``host``
    """

    def __init__(
        self,
        host: str = "",
        control_period: float = 0.002,
        acceleration: float = 0.5,
        stop_acceleration: float = 2.0,
        move_speed: float = 0.05,
        move_acceleration: float = 0.3,
        tcp_offset: Sequence[float] | None = None,
        tool_quaternion: Sequence[float] = (0.0, 1.0, 0.0, 0.0),
        force_sign: float = 1.0,
        tare_on_move: bool = False,
        controller_watchdog: float | None = 0.1,
        move_timeout: float = 60.0,
        control: Any = None,
        receive: Any = None,
    ) -> None:
        if control is None or receive is None:
            if not host:
                raise ValueError("URRobot needs the robot's host (or injected control and receive interfaces)")
            try:
                import rtde_control
                import rtde_receive
            except ImportError as error:
                raise ImportError("URRobot needs ur_rtde: pip install ur_rtde") from error
            frequency = 1.0 / control_period
            control = control or rtde_control.RTDEControlInterface(host, frequency)
            receive = receive or rtde_receive.RTDEReceiveInterface(host, frequency)
        self.control = control
        self.receive = receive
        self.control_period = control_period
        self.acceleration = acceleration
        self.stop_acceleration = stop_acceleration
        self.move_speed = move_speed
        self.move_acceleration = move_acceleration
        self.tool_quaternion = np.asarray(tool_quaternion, dtype=float) / np.linalg.norm(tool_quaternion)
        self.force_sign = force_sign
        self.tare_on_move = tare_on_move
        if tcp_offset is not None:
            self.control.setTcp([float(value) for value in tcp_offset])
        if controller_watchdog is not None and not (0.0 < controller_watchdog <= 10.0):
            raise ValueError(f"controller_watchdog must be above 0 and at most 10 s, or None; got {controller_watchdog!r}")
        self.move_timeout = move_timeout
        # only where the interface offers it (ur_rtde 1.4 and later have setWatchdog and kickWatchdog)
        self.controller_watchdog = controller_watchdog if callable(getattr(self.control, "setWatchdog", None)) else None
        if self.controller_watchdog is not None:
            self.control.setWatchdog(1.0 / self.controller_watchdog)
        self._last_kick = time.monotonic()

    # --- conversions -------------------------------------------------------------------------------------
    def tool_to_tcp_pose(self, position: np.ndarray, quaternion: np.ndarray) -> list[float]:
        """Env tool pose (m, ``(w, x, y, z)``) to a UR TCP pose ``[x, y, z, rx, ry, rz]``."""
        tcp = quat_mul(np.asarray(quaternion, dtype=float), quat_conj(self.tool_quaternion))
        return [*np.asarray(position, dtype=float).tolist(), *quat_to_rotvec(tcp).tolist()]

    def tcp_pose_to_tool(self, pose: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """UR TCP pose ``[x, y, z, rx, ry, rz]`` to the env's tool position (m) and quaternion ``(w, x, y, z)``."""
        values = np.asarray(pose, dtype=float)
        quaternion = quat_mul(rotvec_to_quat(values[3:]), self.tool_quaternion)
        return values[:3].copy(), quaternion / np.linalg.norm(quaternion)

    # --- Robot interface ---------------------------------------------------------------------------------
    def _check_safety(self) -> None:
        if self.receive.isProtectiveStopped():
            raise RobotFault("UR protective stop: clear it on the pendant")
        if self.receive.isEmergencyStopped():
            raise RobotFault("UR emergency stop")

    def read_state(self) -> ToolState:
        position, quaternion = self.tcp_pose_to_tool(self.receive.getActualTCPPose())
        speed = np.asarray(self.receive.getActualTCPSpeed(), dtype=float)
        wrench = self.force_sign * np.asarray(self.receive.getActualTCPForce(), dtype=float)
        return ToolState(
            position=position,
            quaternion=quaternion,
            linear_velocity=speed[:3],
            angular_velocity=speed[3:],
            force=wrench[:3],
            torque=wrench[3:],
            time=float(self.receive.getTimestamp()),
        )

    def _kick(self) -> None:
        """Kick the controller's watchdog; after an idle spell longer than it, upload the script it ended again."""
        if self.controller_watchdog is None:
            return
        now = time.monotonic()
        if now - self._last_kick > self.controller_watchdog and not self.control.isProgramRunning():
            self.control.reuploadScript()
        self.control.kickWatchdog()
        self._last_kick = now

    def command_twist(self, twist: np.ndarray) -> ToolState:
        self._check_safety()
        self._kick()
        start = self.control.initPeriod()
        accepted = self.control.speedL([float(value) for value in twist], self.acceleration, 0.0)
        self.control.waitPeriod(start)
        if not accepted:
            raise RobotFault("UR controller refused speedL (is the RTDE control script running?)")
        return self.read_state()

    def stop(self) -> ToolState:
        self.control.speedStop(self.stop_acceleration)
        if self.controller_watchdog is not None:
            self.control.kickWatchdog()
            self._last_kick = time.monotonic()
        return self.read_state()

    def move_to(self, position: np.ndarray, quaternion: np.ndarray) -> ToolState:
        self._check_safety()
        self._kick()
        self.control.speedStop(self.stop_acceleration)
        pose = self.tool_to_tcp_pose(position, quaternion)
        if self.controller_watchdog is None:
            if not self.control.moveL(pose, self.move_speed, self.move_acceleration):
                raise RobotFault("UR controller refused moveL (target unreachable or outside the safety limits?)")
        else:
            self._move_kicking(pose)
        if self.tare_on_move:
            self.tare()
        return self.read_state()

    def _move_kicking(self, pose: list[float]) -> None:
        """moveL, asynchronously, kicking the controller's watchdog each control period until the move ends: a
        blocking moveL would starve the watchdog, which would end the script in mid-move."""
        if not self.control.moveL(pose, self.move_speed, self.move_acceleration, True):
            raise RobotFault("UR controller refused moveL (target unreachable or outside the safety limits?)")
        deadline = time.monotonic() + self.move_timeout
        while self.control.getAsyncOperationProgress() >= 0:  # below 0: no asynchronous operation running
            if time.monotonic() > deadline:
                self.control.speedStop(self.stop_acceleration)
                raise RobotFault(f"moveL did not end within {self.move_timeout:g} s; stopped the arm")
            self._check_safety()
            self.control.kickWatchdog()
            self._last_kick = time.monotonic()
            time.sleep(self.control_period)

    def tare(self) -> None:
        """Zero the wrist F/T sensor; call at rest and free of contact."""
        self.control.zeroFtSensor()

    def close(self) -> None:
        """Stop the arm, end the RTDE control script and disconnect both interfaces."""
        try:
            self.control.speedStop(self.stop_acceleration)
            self.control.stopScript()
        finally:
            self.control.disconnect()
            self.receive.disconnect()

"""The simulated robot: a peg held by a Cartesian impedance in MuJoCo, with a wrist F/T sensor.

The peg hangs from a massive "driver" body on three slide and three hinge joints (yaw, pitch, roll, all
anchored at the peg tip). Each joint carries an integrating velocity actuator (its activation is the
impedance set-point, ramped inside the physics so that one control period costs no Python per physics
step) plus a velocity feed-forward, which together act as a spring-damper ``kp (q_ref - q) + kv (v_ref - v)``:
an exact Cartesian impedance for translation and, at the small tilts of this task, for rotation.

The wrench comes from MuJoCo force and torque sensors between the driver and the peg, as a real wrist F/T
sensor measures it: it includes the peg's weight and inertia (:meth:`tare` removes the weight at rest), and
optional Gaussian noise and a first-order low-pass filter. The sensor site sits at the tip, which gives the
torque about the tool point directly, the same wrench a wrist sensor gives after the tool transform.

The model is a scene of :mod:`peg_envs.scenes` (the cell of :mod:`peg_envs.scenes.base` around the task's peg and
hole), which the robot loads: a new task is a new scene module, not a change here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from peg_envs.geometry import HOLE_DEPTH, PEG_LENGTH, resolve_shape
from peg_envs.robots.base import Robot, RobotFault, ToolState
from peg_envs.rotations import quat_to_euler_zyx, yaw_quat
from peg_envs.scenes import Contact, Driver, Scene, build_scene

# joint speed (m/s, rad/s) beyond which the simulation counts as diverging; PegSquare-v0 and the other tasks
# peak at 0.02 m/s and 0.25 rad/s under random and scripted actions
_UNSTABLE_SPEED = 10.0
# the joint rates in the actuators' ctrl while no twist is commanded
_ZERO_RATES = (0.0,) * 6
#: default control period of the simulated robot (s)
CONTROL_PERIOD = 0.03


class MujocoRobot(Robot):
    """A simulated peg-holding robot; see the module docstring for the model.

    :param shape: the peg-hole pair: a :class:`~peg_envs.geometry.PegShape` or a connector of
        :mod:`peg_envs.scenes.connector` (whatever :func:`~peg_envs.geometry.resolve_shape` gives)
    :param timestep: physics time step (s); contacts stay stable up to about half ``solref[0]``
    :param control_period: seconds one :meth:`command_twist` holds its twist, a multiple of ``timestep``; the
        controller tests its exits once per period, so at 0.5 cm/s and 2000 N/m a force limit is overshot by
        up to 0.3 N
    :param hole_depth: depth of the hole (m)
    :param peg_length: length of the peg (m)
    :param peg_mass: mass of the peg, seen by the F/T sensor (kg)
    :param driver_mass: effective translational mass of the arm behind the sensor (kg)
    :param driver_inertia: effective rotational inertia of the arm about the tip (kg m^2)
    :param stiffness: translational impedance stiffness (N/m)
    :param rot_stiffness: rotational impedance stiffness (N m / rad)
    :param damping_ratio: damping of both impedances relative to critical
    :param friction: sliding friction coefficient of peg and hole
    :param solref: MuJoCo contact ``solref`` (time constant s, damping ratio); 4 ms or less gives impact spikes
    :param solimp: MuJoCo contact ``solimp``
    :param wall_thickness: radial thickness of the hole walls (m)
    :param force_noise: standard deviation of Gaussian noise on each force component (N)
    :param torque_noise: standard deviation of Gaussian noise on each torque component (N m)
    :param filter_cutoff: cut-off frequency of a first-order low-pass filter on the wrench (Hz), applied once per
        control period; ``None`` for no filter
    :param max_penetration: contact penetration beyond which the simulation counts as unstable (m)
    :param stop_periods: control periods :meth:`stop` lets the tool settle (at critical damping, 4 periods of
        30 ms leave well under 1 % of the motion at the stop)
    :param stop_keeps_preload: opt-in. ``False`` (default, the hybrid envs): :meth:`stop` re-anchors the
        impedance set-point at the measured pose, releasing any contact preload. ``True``: the set-point stays
        where the commanded motion ended, as a real impedance controller stopped in contact does, so a stop
        against a surface keeps pressing on it (at 2000 N/m, 1 N per 0.5 mm the set-point lies inside it)
    :param seed: seed of the sensor noise
    """

    def __init__(
        self,
        shape: Any,
        *,
        timestep: float = 0.005,
        control_period: float = CONTROL_PERIOD,
        hole_depth: float = HOLE_DEPTH,
        peg_length: float = PEG_LENGTH,
        peg_mass: float = 0.1,
        driver_mass: float = 1.0,
        driver_inertia: float = 1e-3,
        stiffness: float = 2000.0,
        rot_stiffness: float = 2.0,
        damping_ratio: float = 1.0,
        friction: float = 0.3,
        solref: tuple[float, float] = (0.02, 1.0),
        solimp: tuple[float, float, float] = (0.95, 0.99, 0.001),
        wall_thickness: float = 0.08,
        force_noise: float = 0.0,
        torque_noise: float = 0.0,
        filter_cutoff: float | None = None,
        max_penetration: float = 0.002,
        stop_periods: int = 4,
        stop_keeps_preload: bool = False,
        seed: int | None = None,
    ) -> None:
        n_sub = round(control_period / timestep)
        if n_sub < 1 or abs(n_sub * timestep - control_period) > 1e-9:
            raise ValueError(f"control_period {control_period} must be a whole multiple of timestep {timestep}")
        self.shape = shape
        self.control_period = control_period
        self.peg_length = peg_length
        self.hole_depth = hole_depth
        self.force_noise = force_noise
        self.torque_noise = torque_noise
        self.filter_cutoff = filter_cutoff
        self.max_penetration = max_penetration
        self.stop_periods = stop_periods
        self.stop_keeps_preload = stop_keeps_preload
        self._n_sub = n_sub
        total_mass = driver_mass + peg_mass
        damping = 2.0 * damping_ratio * math.sqrt(stiffness * total_mass)
        rot_damping = 2.0 * damping_ratio * math.sqrt(rot_stiffness * driver_inertia)
        driver = Driver(timestep, peg_mass, driver_mass, driver_inertia, stiffness, rot_stiffness, damping, rot_damping)
        #: the scene the robot loaded (its MJCF and the names it reads)
        self.scene: Scene = build_scene(shape, driver=driver, contact=Contact(friction, solref, solimp),
                                        hole_depth=hole_depth, peg_length=peg_length, wall_thickness=wall_thickness)
        self.model = mujoco.MjModel.from_xml_string(self.scene.xml)
        self.data = mujoco.MjData(self.model)
        self._hole_body = self.model.body(self.scene.hole_body).id
        # views into the MjData buffers, which live as long as the data: each MjData attribute read makes a new array
        self._ctrl = self.data.ctrl
        self._qpos = self.data.qpos
        self._qvel = self.data.qvel
        self._sensordata = self.data.sensordata
        self._tip_xmat_flat = self.data.site_xmat[self.model.site(self.scene.tip_site).id]  # a view, updated in place
        self._noise_std = np.array([force_noise] * 3 + [torque_noise] * 3)
        self._rng = np.random.default_rng(seed)
        self._alpha = 1.0 if filter_cutoff is None else 1.0 - math.exp(-2.0 * math.pi * filter_cutoff * control_period)
        self._tare = np.zeros(6)
        self._tare_floats: tuple[float, ...] = (0.0,) * 6
        # without noise and filter the wrench is the tared reading, computed in floats (this runs every period)
        self._raw_wrench = not (force_noise or torque_noise) and filter_cutoff is None
        self._filtered = np.zeros(6)
        self.fault: str | None = None
        # the six joint rates the actuators' ctrl holds (every write of ctrl sets it): a repeated twist skips the write
        self._rates = _ZERO_RATES

    # --- simulation-only API -------------------------------------------------------------------------------
    def set_hole_pose(self, position: np.ndarray, yaw: float) -> None:
        """Place the hole (its top-surface centre at ``position`` (m), turned by ``yaw`` (rad)); resets the physics."""
        self.model.body_pos[self._hole_body] = position
        self.model.body_quat[self._hole_body] = yaw_quat(yaw)
        mujoco.mj_resetData(self.model, self.data)
        self._rates = _ZERO_RATES
        self.fault = None

    def seed(self, seed: int | None) -> None:
        """Reseed the sensor noise."""
        self._rng = np.random.default_rng(seed)

    # --- Robot interface -------------------------------------------------------------------------------------
    def read_state(self) -> ToolState:
        return self._state()

    def command_twist(self, twist: np.ndarray) -> ToolState:
        return ToolState.from_floats(self.command_twist_floats(twist.tolist()))

    def command_twist_floats(self, twist: Sequence[float]) -> tuple[float, ...]:
        """:meth:`command_twist` for a caller that reads the state's floats only (the primitive controller, every
        control period): the same physics, the state as :meth:`ToolState.floats` gives it, no ToolState made.

        :param twist: (vx, vy, vz, wx, wy, wz), m/s and rad/s, base frame
        :return: the 20 floats of the tool state at the end of the period
        """
        if self.fault is not None:
            raise RobotFault(self.fault)
        d = self.data
        vx, vy, vz, wx, wy, wz = twist
        ry, rp, rr = self._hinge_rates(wx, wy, wz) if (wx or wy or wz) else (0.0, 0.0, 0.0)
        rates = (vx, vy, vz, ry, rp, rr)
        # A primitive holds one twist for most of its periods: an unchanged one is not written again. (Compared as
        # numbers: rates that differ only in the sign of a zero keep the zero written before.)
        if rates != self._rates:
            # the integrators take the rates, the feed-forward motors the same rates (their gear is kv)
            self._ctrl[:] = rates + rates
            self._rates = rates
        t0 = d.time
        mujoco.mj_step(self.model, d, self._n_sub)
        # _check_fault's tests, inlined (a call per period costs about as much); it names what broke
        time, ncon = d.time, d.ncon
        if (time <= t0 or (ncon and min(d.contact.dist[:ncon].tolist()) < -self.max_penetration)
                or not max(map(abs, self._qvel.tolist())) <= _UNSTABLE_SPEED):
            self._check_fault(t0)
        return self._floats(time)

    def stop(self) -> ToolState:
        """Zero the twist, re-anchor the set-point at the measured pose (so no contact preload remains; with
        ``stop_keeps_preload`` it stays where the commanded motion ended) and let the tool settle for
        ``stop_periods`` control periods."""
        d = self.data
        d.ctrl[:] = 0.0
        self._rates = _ZERO_RATES
        if not self.stop_keeps_preload:
            d.act[:] = d.qpos[:6]
        if self.fault is None:  # a faulted simulation is left as it is: stop must always be safe to call
            t0 = d.time
            mujoco.mj_step(self.model, d, self._n_sub * self.stop_periods)
            try:
                self._check_fault(t0)
            except RobotFault:
                pass
        return self.read_state()

    def move_to(self, position: np.ndarray, quaternion: np.ndarray) -> ToolState:
        """Place the tool at rest at a pose (the simulation teleports it) and settle one control period."""
        d = self.data
        rpy = quat_to_euler_zyx(quaternion)
        d.qpos[:3] = position
        d.qpos[3:6] = rpy[::-1]
        d.qvel[:] = 0.0
        d.act[:] = d.qpos[:6]
        d.ctrl[:] = 0.0
        self._rates = _ZERO_RATES
        mujoco.mj_forward(self.model, d)
        t0 = d.time
        mujoco.mj_step(self.model, d, self._n_sub)
        self._check_fault(t0)
        return self.read_state()

    def tare(self) -> ToolState:
        """Zero the F/T sensor at the current (resting, contact-free) reading, as done before each episode.

        An optional, duck-typed Robot method (``real.py`` and the safety wrapper look it up with ``getattr``).
        """
        self._tare = self.data.sensordata[13:19].copy()
        self._tare_floats = tuple(self._tare.tolist())
        self._filtered = np.zeros(6)
        return self.read_state()

    # --- internals ---------------------------------------------------------------------------------------------
    def _hinge_rates(self, wx: float, wy: float, wz: float) -> tuple[float, float, float]:
        """Rates of the (yaw, pitch, roll) hinges that give the world-frame angular velocity (wx, wy, wz)."""
        _, _, _, yaw, pitch, _ = self._qpos.tolist()
        cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
        # inverse of w = yaw_rate z + pitch_rate Rz(yaw) y + roll_rate Rz(yaw) Ry(pitch) x
        roll_rate = (cy * wx + sy * wy) / cp
        return wz + sp * roll_rate, -sy * wx + cy * wy, roll_rate

    def _state(self) -> ToolState:
        return ToolState.from_floats(self._floats(self.data.time))

    def _floats(self, time: float) -> tuple[float, ...]:
        """The state's 20 floats (:meth:`ToolState.floats`) at the robot clock's ``time`` (s), which the caller has read."""
        # position, quaternion, linear and angular velocity (13), then the force and torque sensors (6)
        px, py, pz, qw, qx, qy, qz, vx, vy, vz, wx, wy, wz, s0, s1, s2, s3, s4, s5 = self._sensordata.tolist()
        # MuJoCo's force/torque sensors give the wrench the driver exerts on the peg (site frame, torque about
        # the tip): after tare and at quasi-static motion, the external wrench on the peg is its negative
        if self._raw_wrench:
            f0, f1, f2, t0, t1, t2 = self._tare_floats
            fx, fy, fz, tx, ty, tz = f0 - s0, f1 - s1, f2 - s2, t0 - s3, t1 - s4, t2 - s5
        else:
            local = self._tare - np.array((s0, s1, s2, s3, s4, s5))
            if self.force_noise or self.torque_noise:
                local += self._rng.normal(0.0, 1.0, 6) * self._noise_std
            if self.filter_cutoff is not None:
                self._filtered += self._alpha * (local - self._filtered)
                local = self._filtered.copy()
            fx, fy, fz, tx, ty, tz = local.tolist()
        # rotate to the base frame in plain floats: numpy's matmul costs more than the arithmetic at 3 x 3
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = self._tip_xmat_flat.tolist()
        return (
            px, py, pz, qw, qx, qy, qz, vx, vy, vz, wx, wy, wz,
            r00 * fx + r01 * fy + r02 * fz,
            r10 * fx + r11 * fy + r12 * fz,
            r20 * fx + r21 * fy + r22 * fz,
            r00 * tx + r01 * ty + r02 * tz,
            r10 * tx + r11 * ty + r12 * tz,
            r20 * tx + r21 * ty + r22 * tz,
            time,
        )

    def _check_fault(self, t0: float) -> None:
        """Raise :class:`RobotFault` if the last steps left the simulation unstable; later commands raise too."""
        d = self.data
        # on a non-finite or huge state MuJoCo resets the data itself, which rewinds the clock
        if d.time <= t0:
            self.fault = "simulation unstable: non-finite or huge state (MuJoCo reset it)"
        elif d.ncon and min(d.contact.dist[: d.ncon].tolist()) < -self.max_penetration:  # builtin min: cheaper than numpy's
            self.fault = f"simulation unstable: contact penetration beyond {self.max_penetration * 1e3:.1f} mm"
        elif not max(map(abs, d.qvel.tolist())) <= _UNSTABLE_SPEED:
            # diverging before MuJoCo's own reset: a blow-up is a fault, not a safety stop
            self.fault = f"simulation unstable: a joint speed beyond {_UNSTABLE_SPEED:g} m/s or rad/s"
        if self.fault is not None:
            raise RobotFault(self.fault)


def make_sim_robot(shape: Any = "square", *, hole_size: float | None = None, clearance: float | None = None,
                   **robot_kwargs: Any) -> MujocoRobot:
    """The simulated robot of a peg task, the one way the sim envs and the digital twin build it.

    :param shape: "square", "triangle", "pentagon", "round", "round_tight", "waterproof", "ethernet", a
        :class:`~peg_envs.geometry.PegShape` or a connector of :mod:`peg_envs.scenes.connector`
    :param hole_size: edge length (polygon) or diameter (round) of the hole (m); ``None``: the paper's size (a
        connector takes none)
    :param clearance: hole size minus peg size (m; a connector: its body's); ``None``: the paper's
    :param robot_kwargs: keywords of :class:`MujocoRobot` (``hole_depth``, ``peg_length``, ``control_period``, ...)
    """
    return MujocoRobot(resolve_shape(shape, hole_size, clearance), **robot_kwargs)

"""The part every scene shares: :class:`Scene` (the MJCF and the names the simulated robot reads) and the cell
around a task's peg and hole (:func:`cell_xml`): physics options, the contact class, light and camera, and the
driver body the peg hangs from, with its joints, impedance actuators and tool sensors.

The driver is a massive body on three slide and three hinge joints (yaw, pitch, roll, all anchored at the peg
tip); each joint carries an integrating velocity actuator (its activation is the impedance set-point) and a
velocity feed-forward motor. :class:`~peg_envs.robots.mujoco_robot.MujocoRobot` relies on this layout: the
first six actuators are the integrators of joints j0..j5 and the next six their feed-forwards, and the sensors
give, in order, the tip's position, orientation, linear and angular velocity, force and torque.
"""

from __future__ import annotations

from dataclasses import dataclass

#: gravity (m/s^2)
GRAVITY = 9.81


@dataclass(frozen=True)
class Scene:
    """A peg-in-hole scene as MJCF, built on :func:`cell_xml`, and the names the simulated robot needs.

    :param xml: the MJCF
    :param hole_body: the body the robot moves to place the hole
    :param tip_site: the site at the peg tip, where the tool point and the F/T sensor are
    :param camera: the camera the envs render from
    """

    xml: str
    hole_body: str = "hole"
    tip_site: str = "tip"
    camera: str = "side"


@dataclass(frozen=True)
class Driver:
    """The simulated arm behind the F/T sensor, as :class:`~peg_envs.robots.mujoco_robot.MujocoRobot` sets it up
    (units and meaning there).

    :param timestep: physics time step (s)
    :param peg_mass: mass of the peg (kg)
    :param driver_mass: effective translational mass of the arm (kg)
    :param driver_inertia: effective rotational inertia of the arm about the tip (kg m^2)
    :param stiffness: translational impedance stiffness (N/m)
    :param rot_stiffness: rotational impedance stiffness (N m / rad)
    :param damping: translational impedance damping (N s/m)
    :param rot_damping: rotational impedance damping (N m s / rad)
    """

    timestep: float
    peg_mass: float
    driver_mass: float
    driver_inertia: float
    stiffness: float
    rot_stiffness: float
    damping: float
    rot_damping: float


@dataclass(frozen=True)
class Contact:
    """The contact class of the peg and the hole (MuJoCo's geom attributes).

    :param friction: sliding friction coefficient
    :param solref: ``solref`` (time constant s, damping ratio)
    :param solimp: ``solimp``
    """

    friction: float
    solref: tuple[float, float]
    solimp: tuple[float, float, float]


def _actuators(driver: Driver) -> str:
    actuators = []
    damping, rot_damping = driver.damping, driver.rot_damping
    for j, (kp, kv) in enumerate([(driver.stiffness, damping)] * 3 + [(driver.rot_stiffness, rot_damping)] * 3):
        # activation = set-point (integrated velocity command); actrange is generous, the controller's
        # workspace limit is the real bound
        actuators.append(
            f'<general name="imp{j}" joint="j{j}" dyntype="integrator" biastype="affine" gainprm="{kp}" '
            f'biasprm="0 {-kp} {-kv}" actlimited="true" actrange="-1 1" ctrllimited="false"/>'
        )
    for j, kv in enumerate([damping] * 3 + [rot_damping] * 3):
        actuators.append(f'<motor name="ff{j}" joint="j{j}" gear="{kv}" ctrllimited="false"/>')
    return "".join(actuators)


def cell_xml(name: str, *, driver: Driver, contact: Contact, asset: str, hole_geoms: str, peg_geom: str,
             peg_extra: str = "") -> str:
    """The MJCF of the cell around a task's peg and hole.

    :param name: the model's name
    :param driver: the arm the peg hangs from
    :param contact: the contact class ``"contact"`` of the peg and the hole geoms
    :param asset: the task's ``<asset>`` content (the peg's mesh, say)
    :param hole_geoms: the geoms of the hole, in a body whose origin is the hole centre on its top surface
    :param peg_geom: the attributes of the peg geom that give its shape (``type``, ``mesh``, ``size`` ...); its tip
        must lie at the body origin, its axis along z
    :param peg_extra: further geoms of the peg body (a connector's key or latch), which move with it and are part
        of what the F/T sensor weighs; they take no mass of their own
    """
    d, c = driver, contact
    return f"""
<mujoco model="{name}">
  <option timestep="{d.timestep}" integrator="implicitfast" cone="elliptic" gravity="0 0 {-GRAVITY}"/>
  <compiler angle="radian"/>
  <visual><global offwidth="640" offheight="480"/></visual>
  <default>
    <default class="contact">
      <geom condim="4" friction="{c.friction} 0.005 0.0001" solref="{c.solref[0]} {c.solref[1]}"
            solimp="{c.solimp[0]} {c.solimp[1]} {c.solimp[2]}" rgba="0.6 0.6 0.65 1"/>
    </default>
  </default>
  <asset>{asset}</asset>
  <worldbody>
    <light pos="0 0 0.5" dir="0 0 -1"/>
    <camera name="side" pos="0.18 -0.18 0.12" xyaxes="0.707 0.707 0 -0.3 0.3 0.9"/>
    <body name="hole" pos="0 0 0">
      {hole_geoms}
    </body>
    <body name="driver" pos="0 0 0" gravcomp="1">
      <inertial pos="0 0 0" mass="{d.driver_mass}" diaginertia="{d.driver_inertia} {d.driver_inertia} {d.driver_inertia}"/>
      <joint name="j0" type="slide" axis="1 0 0"/>
      <joint name="j1" type="slide" axis="0 1 0"/>
      <joint name="j2" type="slide" axis="0 0 1"/>
      <joint name="j3" type="hinge" axis="0 0 1"/>
      <joint name="j4" type="hinge" axis="0 1 0"/>
      <joint name="j5" type="hinge" axis="1 0 0"/>
      <body name="peg" pos="0 0 0" gravcomp="1">
        <geom name="peg" class="contact" {peg_geom} mass="{d.peg_mass}" rgba="0.85 0.55 0.2 1"/>{peg_extra}
        <site name="tip" pos="0 0 0" size="0.004"/>
      </body>
    </body>
  </worldbody>
  <actuator>{_actuators(d)}</actuator>
  <sensor>
    <framepos objtype="site" objname="tip"/>
    <framequat objtype="site" objname="tip"/>
    <framelinvel objtype="site" objname="tip"/>
    <frameangvel objtype="site" objname="tip"/>
    <force site="tip"/>
    <torque site="tip"/>
  </sensor>
</mujoco>
"""

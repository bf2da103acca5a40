"""A scripted policy that knows the true hole pose: the reference that shows the task is solvable.

Every free translation moves exactly the travel limit (25 mm) and every free rotation exactly 4 degrees,
so the policy reaches an arbitrary offset ``e`` with steps of fixed length ``L``: one full step along ``e``
while ``|e| >= 2 L``, then two steps ``a`` and ``e - a`` with ``|a| = |e - a| = L`` (``a`` is ``e / 2``
plus a perpendicular part). Rotations compose in the same way to first order, and the policy re-measures
the residual after every primitive. Then it inserts.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from peg_envs.geometry import PegShape
from peg_envs.primitives import F_LIM_MAX, PrimitiveConfig, PrimitiveType
from peg_envs.robots.base import ToolState
from peg_envs.rotations import quat_conj, quat_mul, quat_rotate, quat_to_euler_zyx, quat_to_rotvec, yaw_quat
from peg_envs.task import HolePose


def _step_towards(error: np.ndarray, step: float) -> np.ndarray:
    """Displacement of length ``step`` that leaves a residual reachable in whole steps."""
    dist = float(np.linalg.norm(error))
    unit = error / dist
    if dist >= 2.0 * step or abs(dist - step) < 1e-3 * step:
        return unit * step
    # two equal steps a and e - a: a = e/2 + h n, with n perpendicular to e
    helper = np.array([0.0, 0.0, 1.0]) if abs(unit[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    normal = np.cross(unit, helper)
    normal /= np.linalg.norm(normal)
    return 0.5 * error + normal * math.sqrt(max(step * step - 0.25 * dist * dist, 0.0))


class ScriptedPolicy:
    """Aligns the yaw, moves above the true hole, inserts.

    :param shape: the peg-hole pair (its symmetry picks the nearest matching yaw)
    :param config: the primitive constants of the env
    :param angle_tolerance: residual orientation error accepted before moving (rad)
    :param position_tolerance: residual position error accepted before inserting (m)
    :param approach_height: height above the hole's top surface from which to insert (m)
    """

    def __init__(self, shape: PegShape, config: PrimitiveConfig | None = None,
                 angle_tolerance: float = math.radians(0.1), position_tolerance: float = 1e-4,
                 approach_height: float = 0.002) -> None:
        self.shape = shape
        self.config = config or PrimitiveConfig()
        self.angle_tolerance = angle_tolerance
        self.position_tolerance = position_tolerance
        self.approach_height = approach_height

    def __call__(self, state: ToolState, hole: HolePose) -> tuple[int, np.ndarray]:
        params = np.zeros(9, dtype=np.float32)
        rot_err = self._orientation_error(state, hole)
        if np.linalg.norm(rot_err) > self.angle_tolerance:
            params[4:7] = _step_towards(rot_err, self.config.rotation_limit) / self.config.rotation_limit
            params[7] = F_LIM_MAX
            return int(PrimitiveType.ROTATION), params
        above = hole.position + np.array([0.0, 0.0, self.approach_height])
        pos_err = above - state.position
        if state.position[2] > hole.position[2] and np.linalg.norm(pos_err) > self.position_tolerance:
            params[0:3] = _step_towards(pos_err, self.config.translation_limit) / self.config.translation_limit
            params[3] = F_LIM_MAX
            return int(PrimitiveType.TRANSLATION), params
        params[8] = F_LIM_MAX
        return int(PrimitiveType.INSERTION), params

    def _orientation_error(self, state: ToolState, hole: HolePose) -> np.ndarray:
        """Rotation vector (world frame, rad) from the peg's orientation to the nearest aligned one."""
        if self.shape.symmetry == 0.0:
            target_yaw = quat_to_euler_zyx(state.quaternion)[2]
        else:
            yaw = quat_to_euler_zyx(state.quaternion)[2]
            sym = self.shape.symmetry
            target_yaw = hole.yaw + sym * round((yaw - hole.yaw) / sym)
        return quat_to_rotvec(quat_mul(yaw_quat(target_yaw), quat_conj(state.quaternion)))


# --- the baselines' interfaces --------------------------------------------------------------------------------
def _yaw_residual(shape: PegShape, state: ToolState, hole: HolePose) -> float:
    """Peg yaw minus the nearest yaw that matches the hole (rad), in (-symmetry / 2, symmetry / 2]."""
    yaw = float(quat_to_euler_zyx(state.quaternion)[2])
    if shape.symmetry == 0.0:
        return 0.0
    sym = shape.symmetry
    return yaw - (hole.yaw + sym * round((yaw - hole.yaw) / sym))


def peg_fits(shape: PegShape, offset: np.ndarray, yaw: float, tolerance: float = 0.0) -> bool:
    """Whether the peg's cross-section, displaced by ``offset`` (m, hole frame) and turned by ``yaw`` (rad)
    from the aligned pose, lies inside the hole's opening, up to ``tolerance`` (m) per wall."""
    c, s = math.cos(yaw), math.sin(yaw)
    outline = shape.peg_outline() @ np.array([[c, s], [-s, c]]) + offset
    normals = shape.wall_normals()
    n = np.stack([np.cos(normals), np.sin(normals)], axis=1)
    return bool((outline @ n.T).max() <= shape.hole_apothem + tolerance)


class DiscreteScriptedPolicy:
    """A policy that knows the true hole pose and acts only through the discrete-primitive table
    (:class:`~peg_envs.wrappers.DiscretePrimitives`): the evidence that the baseline's interface can solve the task.

    In free space the table reaches only a lattice of poses: yaws 4 degrees apart, and positions on the grid
    of the free travels along x and y (25 mm at full speed; 20 mm at 0.4 v_max, which times out first), i.e.
    5 mm apart. The hole's 0.5-0.9 mm gaps are reached by using the hole itself, which needs a stop that keeps
    the contact preload (``MujocoRobot(stop_keeps_preload=True)``, on in the registered baseline envs):

    1. in free space, rotate about z until the yaw is within half a rotation step (2 degrees) of the hole's;
    2. translate on the lattice to a *search pose*: beside the hole along a *search direction* (one that a
       wall of the hole faces) and displaced along the other axis to the side that makes the peg's leading
       corner dip (see below);
    3. insert onto the surface with ``landing_force``: the peg rests on the rim and, pressed down off its
       centre, tilts so that its unsupported side dips below the rim;
    4. translate along the search direction with ``search_force``: the peg slides (friction is under the
       force limit) until its dipped leading corner meets the far wall, and stops there, aligned on that
       axis; pushing a corner against the wall also turns the compliant peg towards the wall's yaw;
    5. translate slowly along the other axis towards the hole with ``search_force``: the pressed peg drops into
       the opening as it passes over it and stops at the opposite wall;
    6. insert with ``insertion_force``.

    Which corner leads depends on the sign of the yaw error: the displacement is chosen so that the leading
    corner is on the dipping side (under ``free_yaw`` either side will do). On the surface the policy plans
    again from the measured pose after every primitive and slides where it would have moved in free space.

    :param shape: the peg-hole pair
    :param specs: the wrapper's action table (:attr:`~peg_envs.wrappers.DiscretePrimitives.specs`)
    :param primitives: the wrapper's primitives (:attr:`~peg_envs.wrappers.DiscretePrimitives.primitives`),
        whose free travels make the lattice
    :param landing_force: f_lim of the insertion that lands on the surface (N)
    :param search_force: f_lim of the sliding translations (N)
    :param insertion_force: f_lim of the final insertion (N)
    :param search_speed: speed of the closing translation (a speed of the table): slow enough that the pressed
        peg drops into the opening while it passes over it
    :param free_height: height of the tip above the true hole's top surface above which the peg counts as
        free of contact (m)
    :param fit_tolerance: slack per wall of the test that the peg fits the opening (m)
    :param search_range: offsets along the search direction (m, magnitude) to search from
    :param dip_range: offsets along the other axis (m, magnitude) at which the peg rests on one rim and tilts
        clearly into the opening
    :param free_yaw: yaw error (rad) under which the dipping side does not matter
    :param wall_window: distance (m) from the position against a wall within which the peg counts as there
    :param max_moves: most lattice moves per axis the planner considers
    """

    def __init__(self, shape: PegShape, specs: Sequence[Any], primitives: Sequence[Any], *, landing_force: float = 3.0,
                 search_force: float = 3.0, insertion_force: float = 3.0, search_speed: float = 0.4,
                 free_height: float = 0.001, fit_tolerance: float = 1.5e-4,
                 search_range: tuple[float, float] = (0.002, 0.009), dip_range: tuple[float, float] = (0.0015, 0.008),
                 free_yaw: float = math.radians(0.3), wall_window: float = 2.5e-4, max_moves: int = 4) -> None:
        self.shape = shape
        self.landing_force = landing_force
        self.search_force = search_force
        self.insertion_force = insertion_force
        self.search_speed = search_speed
        self.free_height = free_height
        self.fit_tolerance = fit_tolerance
        self.search_range = search_range
        self.dip_range = dip_range
        self.free_yaw = free_yaw
        self.wall_window = wall_window
        self._index = {(int(s.kind), s.axis, s.sign, s.f_lim, s.speed): i for i, s in enumerate(specs)}
        self._fast = max(s.speed for s in specs)
        rotations = [p for p in primitives if p.kind is PrimitiveType.ROTATION]
        self.rotation_step = min(p.travel_limit for p in rotations) if rotations else math.inf
        # free travel of each translation speed: its travel limit, or what its time-out lets it move
        steps: dict[float, float] = {}
        for spec, p in zip(specs, primitives):
            if spec.kind is PrimitiveType.TRANSLATION:
                steps[spec.speed] = min(p.travel_limit, float(np.linalg.norm(p.twist[:3])) * p.timeout)
        # net displacements of up to max_moves free translations along one axis, each with the fewest moves
        # that make it: {displacement (m): moves as (signed speed, signed step)}
        combos: dict[float, tuple[tuple[float, float], ...]] = {0.0: ()}
        frontier: dict[float, tuple[tuple[float, float], ...]] = {0.0: ()}
        for _ in range(max_moves):
            nxt = {}
            for total, moves in frontier.items():
                for speed, step in steps.items():
                    for sign in (1, -1):
                        d = round(total + sign * step, 6)
                        if d not in combos:
                            combos[d] = nxt[d] = (*moves, (sign * speed, sign * step))
            frontier = nxt
        self._combos = combos
        normals = np.round(np.degrees(shape.wall_normals())) % 360.0
        # search directions: +x, +y, -x, -y where a wall faces the motion (all four for a square)
        self.search_directions = [(axis, sign) for axis, sign, angle in (("x", 1, 0.0), ("y", 1, 90.0), ("x", -1, 180.0),
                                                                          ("y", -1, 270.0))
                                  if shape.sides == 0 or angle in normals]
        if shape.sides:
            peg_apothem = (shape.hole_size - shape.clearance) / (2.0 * math.tan(math.pi / shape.sides))
            self.gap = shape.hole_apothem - peg_apothem
        else:
            self.gap = 0.5 * shape.clearance

    def _action(self, kind: PrimitiveType, axis: str, sign: int, f_lim: float, speed: float | None = None) -> int:
        try:
            return self._index[(int(kind), axis, sign, f_lim, self._fast if speed is None else speed)]
        except KeyError:
            raise ValueError(f"the action table has no {kind.name.lower()} {sign:+d}{axis} with f_lim {f_lim} N") from None

    def _reach(self, e: float, sign: int, lo: float, hi: float, prefer: float) -> tuple[float, float] | None:
        """Cheapest lattice moves from offset ``e`` into ``sign * [lo, hi]``: (cost, signed speed of the first
        move, 0 for none), or ``None``. The first move is the one that stays nearest the hole."""
        best = None
        for d, moves in self._combos.items():
            target = e + d
            if lo <= sign * target <= hi:
                cost = len(moves) + abs(sign * target - prefer) / (hi - lo)
                if best is None or cost < best[0]:
                    first = min(moves, key=lambda m: abs(e + m[1]))[0] if moves else 0.0
                    best = (cost, first)
        return best

    def _plan(self, e: np.ndarray, yaw: float) -> tuple[str, int, str, float] | None:
        """The cheapest search plan from offset ``e``: (search axis, search sign, axis of the next lattice move,
        its signed speed, 0 when the peg is at the search pose)."""
        best = None
        for axis, sign in self.search_directions:
            a = "xy".index(axis)
            b = 1 - a
            # the dipping side is the search direction turned by +90 degrees times the sign of the yaw error
            turned = (1 if a == 0 else -1) * sign
            dip_signs = (turned, -turned) if abs(yaw) < self.free_yaw else (turned * (1 if yaw >= 0.0 else -1),)
            ra = self._reach(e[a], -sign, *self.search_range, prefer=0.5 * sum(self.search_range))
            for dip_sign in dip_signs:
                rb = self._reach(e[b], dip_sign, *self.dip_range, prefer=0.5 * sum(self.dip_range))
                if ra is None or rb is None:
                    continue
                cost = ra[0] + rb[0]
                move_axis, move = (axis, ra[1]) if ra[1] else ("xy"[b], rb[1])
                if best is None or cost < best[0]:
                    best = (cost, axis, sign, move_axis, move)
        return None if best is None else best[1:]

    def __call__(self, state: ToolState, hole: HolePose) -> int:
        rel = quat_rotate(yaw_quat(-hole.yaw), state.position - hole.position)  # hole frame; axes within 2 deg
        e = rel[:2]
        yaw = _yaw_residual(self.shape, state, hole)
        if peg_fits(self.shape, e, yaw, self.fit_tolerance):
            return self._action(PrimitiveType.INSERTION, "z", -1, self.insertion_force)
        free = rel[2] > self.free_height
        if free and abs(yaw) > 0.5 * self.rotation_step * (1.0 + 1e-3):
            return self._action(PrimitiveType.ROTATION, "z", -1 if yaw > 0 else 1, math.inf)
        if not free:
            # against the far wall of a search: close the other axis towards the hole
            # (within the gap of the wall's aligned position and pressed by it: a corner that caught the wall
            # stops short of the aligned position, by up to the gap)
            force = quat_rotate(yaw_quat(-hole.yaw), state.force)
            walls = [(abs(sign * e["xy".index(axis)] - self.gap), axis) for axis, sign in self.search_directions
                     if -self.wall_window <= sign * e["xy".index(axis)] <= self.gap + self.wall_window
                     and sign * force["xy".index(axis)] < -0.5 * self.search_force]
            if walls:
                b = 1 - "xy".index(min(walls)[1])
                if abs(e[b]) > self.gap:
                    return self._action(PrimitiveType.TRANSLATION, "xy"[b], -1 if e[b] > 0 else 1, self.search_force,
                                        self.search_speed)
                return self._action(PrimitiveType.INSERTION, "z", -1, self.insertion_force)
        plan = self._plan(e, yaw)
        if plan is None:
            return self._action(PrimitiveType.INSERTION, "z", -1, self.insertion_force)
        axis, sign, move_axis, move = plan
        if move:  # on the way to the search pose: in free space, or sliding on the surface
            return self._action(PrimitiveType.TRANSLATION, move_axis, 1 if move > 0 else -1,
                                math.inf if free else self.search_force, abs(move))
        if free:
            return self._action(PrimitiveType.INSERTION, "z", -1, self.landing_force)
        return self._action(PrimitiveType.TRANSLATION, axis, sign, self.search_force)

    @classmethod
    def for_env(cls, env: Any, **kwargs: Any) -> DiscreteScriptedPolicy:
        """The policy for a discrete-primitive env (a :class:`~peg_envs.wrappers.DiscretePrimitives`, possibly
        wrapped); ``kwargs`` are the other keywords."""
        wrapper = env
        while not hasattr(wrapper, "specs"):
            wrapper = wrapper.env
        return cls(env.unwrapped.peg_shape, wrapper.specs, wrapper.primitives, **kwargs)


class VelocityScriptedPolicy:
    """A policy that knows the true hole pose and acts only through the velocity-control twist
    (:class:`~peg_envs.velocity.PegVelocityEnv`): a proportional controller that turns the peg to the hole's
    orientation and moves it above the hole's axis, then pushes it straight down while keeping it there.

    The action is the env's: ``(vx, vy, vz)`` in units of ``v_max`` and ``(wx, wy, wz)`` in units of
    ``w_max``, each held for ``step_duration``.

    :param shape: the peg-hole pair (its symmetry picks the nearest matching yaw)
    :param v_max: the env's translation speed at action norm 1 (m/s)
    :param w_max: the env's rotation speed at action norm 1 (rad/s)
    :param step_duration: the time one action is held (s)
    :param gain: fraction of the remaining error commanded per step (under 1: the impedance lags a little)
    :param approach_height: height above the hole's top surface the peg waits at until aligned (m)
    :param position_tolerance: distance from the hole's axis under which the peg goes down (m)
    :param angle_tolerance: orientation error under which the peg goes down (rad)
    :param rotation_axes: the env's ``rotation_axes`` (the action holds the angular velocity about these only)
    """

    def __init__(self, shape: PegShape, *, v_max: float = PrimitiveConfig.v_max, w_max: float = PrimitiveConfig.w_max,
                 step_duration: float = 0.3, gain: float = 0.7, approach_height: float = 0.002,
                 position_tolerance: float = 2e-4, angle_tolerance: float = math.radians(0.3),
                 rotation_axes: str = "xyz") -> None:
        self.shape = shape
        self.v_max = v_max
        self.w_max = w_max
        self.step_duration = step_duration
        self.gain = gain
        self.approach_height = approach_height
        self.position_tolerance = position_tolerance
        self.angle_tolerance = angle_tolerance
        self._rotation_index = ["xyz".index(axis) for axis in rotation_axes]

    def __call__(self, state: ToolState, hole: HolePose) -> np.ndarray:
        yaw = float(quat_to_euler_zyx(state.quaternion)[2]) - _yaw_residual(self.shape, state, hole)
        rot_err = quat_to_rotvec(quat_mul(yaw_quat(yaw), quat_conj(state.quaternion)))
        pos_err = hole.position + np.array([0.0, 0.0, self.approach_height]) - state.position
        aligned = math.hypot(pos_err[0], pos_err[1]) < self.position_tolerance
        aligned = aligned and float(np.linalg.norm(rot_err)) < self.angle_tolerance
        v = self.gain * pos_err / (self.v_max * self.step_duration)
        if aligned or state.position[2] < hole.position[2] + self.approach_height:
            v[2] = -1.0  # down at full speed (the env caps the norm at 1, lateral corrections included)
        w = self.gain * rot_err / (self.w_max * self.step_duration)
        return np.clip(np.concatenate([v, w[self._rotation_index]]), -1.0, 1.0).astype(np.float32)

    @classmethod
    def for_env(cls, env: Any, **kwargs: Any) -> VelocityScriptedPolicy:
        """The policy for a :class:`~peg_envs.velocity.PegVelocityEnv` (possibly wrapped)."""
        u = env.unwrapped
        return cls(u.peg_shape, v_max=u.primitive_config.v_max, w_max=u.primitive_config.w_max,
                   step_duration=u.step_duration, rotation_axes=u.rotation_axes, **kwargs)

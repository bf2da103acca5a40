"""Every setting of the peg envs, declared once: its name, default, unit, doc and check.

A setting is a field of one of the frozen dataclasses below, declared with :func:`setting`; each dataclass is
one group (the simulated cell and its scene, the episode, the task, the primitives, rendering, the velocity
and the discrete interface, the real cell). The envs take their settings as keywords (``gym.make(id, key=value)``):
an env lists the settings it reads (:data:`SIM_SETTINGS`, :data:`VELOCITY_SETTINGS`, :data:`DISCRETE_ENV_SETTINGS`,
:data:`REAL_SETTINGS`), and
:func:`read_settings` checks the keywords against them, so that an unknown keyword is a ``TypeError`` and a bad
value a ``ValueError``, both naming the keyword. A field's keyword is its name unless :func:`setting` renames it
(``PrimitiveConfig.timeout`` is the keyword ``primitive_timeout``) or hides it (``keyword=None``: a constant
that only the object itself takes, such as ``PegTask.reward_unit``). The envs' docstrings and the dataclasses'
own ``:param:`` lists are generated from these declarations (:func:`settings_table`, :func:`document`).

This module imports nothing of the envs or the robots, so that every module may read its defaults.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

from peg_envs.checks import check_number, check_vector

if TYPE_CHECKING:
    from peg_envs.geometry import PegShape
    from peg_envs.robots.base import ToolState
    from peg_envs.task import EpisodeStart, HolePose, PegTask

T = TypeVar("T")
#: a check: ``(keyword, value) -> None``, raising ``ValueError`` naming the keyword on a bad value
Check = Callable[[str, Any], None]
_SAME = object()  # the keyword of a field is its own name
#: the marker line an env's docstring holds where its settings table goes (see :func:`document_settings`)
SETTINGS_MARKER = ".. settings-table::"


@dataclass(frozen=True)
class Setting:
    """One setting as an env takes it.

    :param keyword: the env keyword
    :param owner: the dataclass that declares it
    :param field: its field in ``owner`` (the keyword, unless renamed)
    :param default: its default
    :param unit: its unit ("" for none; several comma-separated for a tuple)
    :param doc: what it means
    :param check: its check, or ``None`` where the object it sets checks it
    """

    keyword: str
    owner: type
    field: str
    default: Any
    unit: str
    doc: str
    check: Check | None


def setting(default: T, *, unit: str = "", doc: str, check: Check | None = None, keyword: Any = _SAME) -> T:
    """A dataclass field declared as a setting (the only place its default, unit and doc are written).

    :param default: the default value
    :param unit: the unit: SI ("m", "rad", "N", "N m", "s", "m/s", "rad/s"), "px", "periods", or "" for none
    :param doc: one or two sentences on what it means
    :param check: ``(keyword, value) -> None`` raising ``ValueError`` on a bad value; ``None``: no check
    :param keyword: the env keyword when it differs from the field's name; ``None``: not an env keyword
    """
    info = {"unit": unit, "doc": doc, "check": check, "keyword": keyword}
    return dataclasses.field(default=default, metadata={"setting": info})


def settings_of(cls: type, *, hidden: bool = False) -> tuple[Setting, ...]:
    """The settings a dataclass declares with :func:`setting`, in field order; ``hidden``: those that are no env
    keyword too (under their field name)."""
    found = []
    for f in dataclasses.fields(cls):
        info = f.metadata.get("setting")
        if info is None:
            continue
        keyword = f.name if info["keyword"] is _SAME else info["keyword"]
        if keyword is None and not hidden:
            continue
        found.append(Setting(keyword or f.name, cls, f.name, f.default, info["unit"], info["doc"], info["check"]))
    return tuple(found)


def check_fields(instance: Any) -> None:
    """Run the check of every setting of a dataclass instance under its field name (its ``__post_init__``)."""
    for s in settings_of(type(instance), hidden=True):
        if s.check is not None:
            s.check(s.field, getattr(instance, s.field))


def read_settings(settings: Sequence[Setting], given: dict[str, Any], where: str) -> dict[type, dict[str, Any]]:
    """The keywords ``given`` to an env, checked against its ``settings`` and sorted by the dataclass that declares
    them (field names as keys; keywords not given are absent: their owner's defaults apply).

    :param settings: the settings the env takes
    :param given: the keywords it was given
    :param where: the env's name, for the messages
    :raises TypeError: on a keyword the env does not take
    :raises ValueError: on a value its setting's check refuses, naming the keyword
    """
    by_keyword = {s.keyword: s for s in settings}
    unknown = [name for name in given if name not in by_keyword]
    if unknown:
        raise TypeError(f"{where}() got an unexpected keyword argument {unknown[0]!r}; "
                        f"its settings are {', '.join(by_keyword)}")
    groups: dict[type, dict[str, Any]] = {}
    for name, value in given.items():
        s = by_keyword[name]
        if s.check is not None:
            s.check(name, value)
        groups.setdefault(s.owner, {})[s.field] = value
    return groups


# --- checks --------------------------------------------------------------------------------------------------
def number(low: float = -math.inf, high: float = math.inf, low_open: bool = False, optional: bool = False) -> Check:
    """A finite number in ``[low, high]`` (``(low, high]`` with ``low_open``); ``optional``: or ``None``."""

    def check(name: str, value: Any) -> None:
        if not (optional and value is None):
            check_number(name, value, low=low, high=high, low_open=low_open)

    return check


def vector(size: int, low: float = -math.inf) -> Check:
    """``size`` finite numbers, each at least ``low``."""

    def check(name: str, value: Any) -> None:
        check_vector(name, value, size, low=low)

    return check


def whole(least: int, what: str = "", optional: bool = False) -> Check:
    """A whole number (not a bool) of at least ``least`` (``what`` names its unit in the message)."""

    def check(name: str, value: Any) -> None:
        if optional and value is None:
            return
        if isinstance(value, bool) or not isinstance(value, int) or value < least:
            raise ValueError(f"{name} must be a whole number{what} >= {least}, got {value!r}")

    return check


def one_of(*choices: Any) -> Check:
    """One of ``choices``."""

    def check(name: str, value: Any) -> None:
        if value not in choices:
            raise ValueError(f"{name} must be one of {list(choices)}, got {value!r}")

    return check


def axes_subset(name: str, value: Any) -> None:
    """A subset of "xyz", in that order."""
    if not isinstance(value, str) or "".join(a for a in "xyz" if a in value) != value:
        raise ValueError(f"{name} must be a subset of 'xyz' in that order (e.g. 'z'), got {value!r}")


# --- documentation -------------------------------------------------------------------------------------------
def _shown(value: Any, unit: str) -> str:
    """A default as the docs show it: angles in degrees too."""
    if isinstance(value, tuple):
        units = [u.strip() for u in unit.split(",")]
        units = units if len(units) == len(value) else [unit] * len(value)
        return "(" + ", ".join(_shown(v, u) for v, u in zip(value, units)) + ")"
    if value is None or isinstance(value, bool):
        return f"``{value}``"
    if isinstance(value, str):
        return f'``"{value}"``'
    if isinstance(value, float) and unit.startswith("rad") and value != 0.0:
        return f"{value:.4g} ({math.degrees(value):.4g} deg)"
    return f"{value:g}" if isinstance(value, float) else str(value)


def settings_table(settings: Iterable[Setting]) -> list[str]:
    """An reST list-table of ``settings``: keyword, default, unit, meaning."""
    lines = [".. list-table::", "   :header-rows: 1", "   :widths: 20 15 10 55", "",
             "   * - Parameter", "     - Default", "     - Unit", "     - Description"]
    for s in settings:
        lines += [f"   * - ``{s.keyword}``", f"     - {_shown(s.default, s.unit)}", f"     - {s.unit or '-'}",
                  f"     - {s.doc}"]
    return lines


def fill_marker(docstring: str | None, marker: str, lines: Iterable[str]) -> str:
    """``docstring`` with its line ``marker`` replaced by ``lines``, indented alike."""
    if docstring is None or marker not in docstring:
        raise ValueError(f"the docstring has no {marker!r} line")
    rows = list(lines)
    out = []
    for line in docstring.split("\n"):
        if line.strip() == marker:
            indent = line[: len(line) - len(line.lstrip())]
            out += [indent + row if row else "" for row in rows]
        else:
            out.append(line)
    return "\n".join(out)


def document_settings(docstring: str | None, settings: Iterable[Setting]) -> str:
    """``docstring`` with its :data:`SETTINGS_MARKER` line replaced by the table of ``settings``."""
    return fill_marker(docstring, SETTINGS_MARKER, settings_table(settings))


def document(cls: type[T]) -> type[T]:
    """Class decorator: append a ``:param:`` line per setting of a dataclass to its docstring."""
    doc = (cls.__doc__ or "").rstrip()
    rest = [line for line in doc.split("\n")[1:] if line.strip()]
    indent = min((line[: len(line) - len(line.lstrip())] for line in rest), key=len, default="    ")
    lines = [doc, ""]
    for s in settings_of(cls, hidden=True):
        unit = f"{s.unit}; " if s.unit else ""
        lines.append(f"{indent}:param {s.field}: {s.doc} ({unit}default {_shown(s.default, s.unit)})")
    cls.__doc__ = "\n".join(lines) + "\n"
    return cls


# --- the groups ----------------------------------------------------------------------------------------------
@document
@dataclass(frozen=True)
class SceneConfig:
    """The simulated cell: the peg-hole pair and the robot that holds the peg."""

    shape: str | PegShape | WaterproofConfig | EthernetConfig = setting(
        "square", doc='"square", "triangle", "pentagon", "round", "round_tight", "waterproof", "ethernet", a '
        ":class:`~peg_envs.geometry.PegShape` or a connector of :mod:`peg_envs.scenes.connector`")
    hole_size: float | None = setting(
        None, unit="m", check=number(0.0, low_open=True, optional=True),
        doc="edge length (polygon) or diameter (round) of the hole; ``None``: the paper's size")
    clearance: float | None = setting(
        None, unit="m", check=number(0.0, low_open=True, optional=True),
        doc="hole size minus peg size (a connector: its body's, see docs/envs/connectors.md); ``None``: the paper's "
        "(round: 0.1 mm, see the docs)")
    hole_depth: float = setting(
        0.02, unit="m", check=number(0.0, low_open=True), doc="depth of the hole, also the task's goal depth")
    peg_length: float = setting(0.05, unit="m", check=number(0.0, low_open=True), doc="length of the peg")
    robot_kwargs: dict[str, Any] | None = setting(
        None, doc="further keywords of :class:`~peg_envs.robots.mujoco_robot.MujocoRobot` (timestep, control_period, "
        "stiffness, friction, solref, force_noise, filter_cutoff, ...); ``None``: none")

    def __post_init__(self) -> None:
        check_fields(self)


@document
@dataclass(frozen=True)
class EpisodeConfig:
    """Where the cell's hole is nominally, and how long an episode lasts; the simulated and the real env share it."""

    max_primitives: int = setting(
        20, unit="primitives", check=number(1.0), doc="primitives per episode before truncation (the paper's H is 10 or 20)")
    hole_position: tuple[float, float, float] = setting(
        (0.0, 0.0, 0.0), unit="m", check=vector(3),
        doc="nominal position of the hole's top-surface centre in the robot base frame")
    hole_yaw: float = setting(0.0, unit="rad", check=number(), doc="nominal yaw of the hole about the vertical")

    def __post_init__(self) -> None:
        check_fields(self)


@document
@dataclass(frozen=True)
class TaskConfig:
    """Constants of the task (the paper's simulation setup by default); :class:`~peg_envs.task.PegTask` adds the
    task's computations to them."""

    hole_noise_std: tuple[float, float, float] = setting(
        (0.002, 0.002, math.radians(0.5)), unit="m, m, rad", check=vector(3, low=0.0),
        doc="standard deviation of the true hole pose about the nominal on (x, y, yaw)")
    # start_height may be negative: a start inside the hole (the tests start there to probe its walls)
    start_height: float = setting(
        0.03, unit="m", check=number(), doc="height of the tip above the nominal hole's top surface at reset")
    start_xy_range: float = setting(
        0.03, unit="m", check=number(0.0), doc="half-width of the uniform reset range of the tip's x and y")
    start_yaw_range: float = setting(
        math.radians(10.0), unit="rad", check=number(0.0), doc="half-width of the uniform reset range of the peg's yaw")
    goal_depth: float = setting(
        SceneConfig.hole_depth, unit="m", check=number(0.0, low_open=True), keyword=None,
        doc="depth of the goal below the top surface, i.e. the hole's bottom (the sim env sets it to ``hole_depth``)")
    success_tolerance: float = setting(
        0.002, unit="m", check=number(0.0), doc="success when the tip is within this height of the goal depth")
    success_radius: float = setting(
        0.003, unit="m", check=number(0.0), doc="success needs the tip within this distance of the hole axis too")
    reward_unit: float = setting(
        0.01, unit="m", check=number(0.0, low_open=True), keyword=None, doc="length unit of the reward distance; 0.01 = cm")
    workspace_half_width: float = setting(
        0.06, unit="m", check=number(0.0, low_open=True),
        doc="half-width in x and y of the workspace box around the nominal hole")
    workspace_height: float = setting(
        0.06, unit="m", check=number(0.0, low_open=True), keyword=None,
        doc="top of the workspace above the nominal top surface")
    workspace_depth: float = setting(
        0.04, unit="m", check=number(0.0, low_open=True), keyword=None,
        doc="bottom of the workspace below the nominal top surface")
    max_tilt: float = setting(
        math.radians(20.0), unit="rad", check=number(0.0, math.pi, low_open=True),
        doc="largest tilt of the peg from vertical before a safety stop")
    safety_force: float = setting(
        30.0, unit="N", check=number(0.0, low_open=True),
        doc="external force that stops any primitive and ends the episode, far above any f_lim")
    safety_torque: float = setting(
        3.0, unit="N m", check=number(0.0, low_open=True),
        doc="external torque that stops any primitive and ends the episode")
    success_reward_to_go: bool = setting(
        True, doc="on success the episode ends, and its last reward counts the goal reward once for every primitive "
        "left in the budget, as if the peg stayed at the goal until truncation; ``False``: the paper's reward alone. "
        'Why (without it, hovering short of the bottom out-earns inserting): docs/peg_envs.md, "Reward, success, '
        'episode end"')
    reward_to_go_discount: float = setting(
        1.0, check=number(0.0, 1.0, low_open=True),
        doc="discount per step left of that reward to go, in (0, 1]: the last reward is the goal reward times "
        "``sum(discount ** i for i in range(steps_left + 1))``; 1 counts every step left once. Set to the learner's "
        "gamma it pays the discounted value of staying at the goal (docs/peg_envs.md, \"Baselines\")")

    def __post_init__(self) -> None:
        check_fields(self)


@document
@dataclass(frozen=True)
class PrimitiveConfig:
    """Constants of the primitives (:mod:`peg_envs.primitives`)."""

    v_max: float = setting(
        0.005, unit="m/s", check=number(0.0, low_open=True),
        doc="translation and insertion speed at parameter norm 1; the paper's 0.5 cm/s")
    w_max: float = setting(
        0.1, unit="rad/s", check=number(0.0, low_open=True),
        doc="rotation speed at parameter norm 1; see :mod:`peg_envs.primitives`")
    translation_limit: float = setting(
        0.025, unit="m", check=number(0.0, low_open=True),
        doc="travel limit of translation and insertion; the paper's 25 mm")
    rotation_limit: float = setting(
        math.radians(4.0), unit="rad", check=number(0.0, low_open=True),
        doc="travel limit of rotation; the paper's 4 degrees")
    timeout: float = setting(
        10.0, unit="s", check=number(0.0, low_open=True), keyword="primitive_timeout",
        doc="time-out of every primitive, in robot time; twice the duration of a full-speed translation")
    rotation_lever_arm: float = setting(
        0.025, unit="m", check=number(0.0, low_open=True),
        doc="lever arm that turns the rotation's torque about its axis into a force for f_lim")
    min_speed_fraction: float = setting(
        1e-3, check=number(0.0, 1.0), keyword=None, doc="speeds below this fraction of the maximum count as no motion")

    def __post_init__(self) -> None:
        check_fields(self)


@document
@dataclass(frozen=True)
class RenderConfig:
    """Rendering of the simulated envs (see **Rendering** in :class:`~peg_envs.peg_in_hole.PegInHoleEnv`)."""

    render_mode: str | None = setting(
        None, check=one_of(None, "rgb_array", "rgb_array_list", "human"),
        doc='``None``, ``"rgb_array"`` (:meth:`render` draws the current state), ``"rgb_array_list"`` (the frames '
        'taken during the primitives since the last call) or ``"human"`` (a MuJoCo viewer, synced at every frame time)')
    render_every: int = setting(
        5, unit="periods", check=whole(1, " of control periods"),
        doc="robot control periods between two frames taken while a primitive runs (150 ms of robot time at the "
        'defaults); ``metadata["render_fps"]`` is ``1 / (render_every * control_period)``, so a video plays in robot time')
    frame_per_step: bool = setting(
        False, doc='``render_mode="rgb_array"`` only: hand out a primitive\'s frames one per step, for video recorders '
        "that take one frame per step")
    width: int = setting(320, unit="px", doc="width of rendered frames")
    height: int = setting(240, unit="px", doc="height of rendered frames")

    def __post_init__(self) -> None:
        check_fields(self)


@document
@dataclass(frozen=True)
class VelocityConfig:
    """The velocity action interface (:class:`~peg_envs.velocity.PegVelocityEnv`)."""

    control_periods: int = setting(
        10, unit="periods", check=whole(1), doc="robot control periods (30 ms each by default) one step holds its twist")
    rotation_axes: str = setting(
        "xyz", check=axes_subset,
        doc='the axes of the action\'s angular velocity components, a subset of "xyz" in that order ("xyz": the full '
        "twist); the angular velocity about the others is held at 0")
    max_steps: int | None = setting(
        None, unit="steps", check=whole(1, optional=True),
        doc="steps before truncation; ``None``: the time of ``max_primitives`` full-speed primitives (Episode End)")

    def __post_init__(self) -> None:
        check_fields(self)


@document
@dataclass(frozen=True)
class DiscreteConfig:
    """The discrete-primitive interface (:class:`~peg_envs.wrappers.DiscretePrimitives`, ids
    ``Peg<Task>Discrete-v0``)."""

    translation_axes: str = setting("xy", doc="axes translated along, both signs each")
    rotation_axes: str = setting("z", doc="axes rotated about, both signs each")
    speeds: tuple[float, ...] = setting(
        (0.4, 1.0), unit="v_max or w_max", doc="speeds of translations and rotations, fractions of ``v_max`` / ``w_max``")
    force_limits: tuple[float, ...] = setting(
        (1.0, 2.0, 3.0, math.inf), unit="N", doc="force limits of every direction and speed; ``math.inf`` for none")
    scale_timeout: bool = setting(
        False, doc="divide each primitive's time-out by its speed, so that every free translation moves its full "
        "travel (the other reading of the paper, which leaves a coarser lattice of positions)")
    keep_preload: bool = setting(
        True, doc="the registered ids only (:func:`~peg_envs.wrappers.make_discrete_env`): a stop keeps the contact "
        "preload (``MujocoRobot(stop_keeps_preload=True)``), as on a real impedance-controlled arm; without it an "
        "axis-aligned primitive after a contact slides over the hole (docs/peg_envs.md). The hybrid envs release it: "
        "an asymmetry in the baseline's favour")

    def __post_init__(self) -> None:
        check_fields(self)


@document
@dataclass(frozen=True)
class RealConfig:
    """The real cell (:class:`~peg_envs.real.PegRealEnv`)."""

    token: str | None = setting(None, doc="the server's shared token, when ``robot`` is an address; ``None``: none")
    timeout: float = setting(
        5.0, unit="s", check=number(0.0, low_open=True),
        doc="seconds to wait for each reply of the server, when ``robot`` is an address")
    task: PegTask | None = setting(
        None, doc="reset ranges, goal depth, success tolerance, workspace, safety limits; ``None``: a default "
        ":class:`~peg_envs.task.PegTask`, the sim env's")
    primitive_config: PrimitiveConfig | None = setting(
        None, doc="speeds and travel limits of the primitives; ``None``: a default "
        ":class:`~peg_envs.primitives.PrimitiveConfig`, the sim env's")
    safety_force: float | None = setting(
        None, unit="N", check=number(0.0, low_open=True, optional=True),
        doc="replaces ``task.safety_force``, the external force that stops any primitive and ends the episode; "
        "``None``: the task's")
    safety_torque: float | None = setting(
        None, unit="N m", check=number(0.0, low_open=True, optional=True),
        doc="replaces ``task.safety_torque``; ``None``: the task's")
    success_fn: Callable[[ToolState, HolePose], bool] | None = setting(
        None, doc="``(state, nominal_hole) -> bool`` replacing the depth test")
    retract: bool = setting(True, doc="lift the tip to the start height along the hole axis before the reset move")
    reset_hook: Callable[[Any, EpisodeStart], None] | None = setting(
        None, doc="``(env, EpisodeStart) -> None`` called in reset before the move to the start pose, with what the "
        "reset drew from its seed; :func:`~peg_envs.real.configure_twin` for a digital twin")

    def __post_init__(self) -> None:
        check_fields(self)


@document
@dataclass(frozen=True)
class WaterproofConfig:
    """The waterproof circular connector (:class:`~peg_envs.scenes.connector.WaterproofShape`, ids
    ``PegWaterproof*-v0``): a round plug with one key rib along its side, into a round socket with one slot.
    Sources of the values: docs/envs/connectors.md."""

    bore_diameter: float = setting(
        16.0e-3, unit="m", check=number(0.0, low_open=True), keyword=None, doc="diameter of the socket's bore")
    clearance: float = setting(
        0.2e-3, unit="m", check=number(0.0, low_open=True), keyword=None,
        doc="bore diameter minus plug diameter (the ``clearance`` keyword replaces it)")
    key_width: float = setting(
        2.0e-3, unit="m", check=number(0.0, low_open=True), keyword=None, doc="width of the plug's key rib")
    key_height: float = setting(
        1.0e-3, unit="m", check=number(0.0, low_open=True), keyword=None,
        doc="how far the key rib stands out of the plug's surface")
    key_clearance: float = setting(
        0.3e-3, unit="m", check=number(0.0, low_open=True), keyword=None, doc="slot width minus key width")
    slot_depth: float = setting(
        1.3e-3, unit="m", check=number(0.0, low_open=True), keyword=None,
        doc="how far the socket's slot reaches beyond the bore, radially")
    key_setback: float = setting(
        2.0e-3, unit="m", check=number(0.0), keyword=None,
        doc="distance of the key rib's front from the plug's tip: the body enters this far before the key must "
        "meet the slot")
    bore_sides: int = setting(
        48, check=whole(8), keyword=None, doc="walls of the bore's polygon, whose inscribed circle is the bore (as "
        "the round hole's)")
    plug_sides: int = setting(
        64, check=whole(8), keyword=None, doc="vertices of the plug's polygon, whose circumscribed circle is the plug "
        "(as the round peg's)")
    ring_thickness: float = setting(
        8.0e-3, unit="m", check=number(0.0, low_open=True), keyword=None,
        doc="radial thickness of the socket's wall ring, inside the square frame that carries the top surface")

    def __post_init__(self) -> None:
        check_fields(self)


@document
@dataclass(frozen=True)
class EthernetConfig:
    """The RJ45 plug and jack (:class:`~peg_envs.scenes.connector.EthernetShape`, ids ``PegEthernet*-v0``): a
    rectangular plug body with its latch tab on one side, into a rectangular opening with a slot for the latch.
    Sources of the values: docs/envs/connectors.md."""

    plug_width: float = setting(
        11.68e-3, unit="m", check=number(0.0, low_open=True), keyword=None, doc="width of the plug body (along x)")
    plug_height: float = setting(
        6.60e-3, unit="m", check=number(0.0, low_open=True), keyword=None,
        doc="height of the plug body without the latch (along y)")
    clearance: float = setting(
        0.26e-3, unit="m", check=number(0.0, low_open=True), keyword=None,
        doc="opening minus plug body, on its width and on its height alike (the ``clearance`` keyword replaces it)")
    latch_width: float = setting(
        3.2e-3, unit="m", check=number(0.0, low_open=True), keyword=None, doc="width of the latch tab")
    latch_height: float = setting(
        1.6e-3, unit="m", check=number(0.0, low_open=True), keyword=None,
        doc="how far the latch tab stands out of the plug body")
    latch_clearance: float = setting(
        0.6e-3, unit="m", check=number(0.0, low_open=True), keyword=None, doc="latch slot width minus latch width")
    slot_depth: float = setting(
        2.0e-3, unit="m", check=number(0.0, low_open=True), keyword=None,
        doc="how far the latch slot reaches beyond the opening's side")
    latch_setback: float = setting(
        3.0e-3, unit="m", check=number(0.0), keyword=None, doc="distance of the latch tab's front from the plug's tip")

    def __post_init__(self) -> None:
        check_fields(self)


#: the keywords of the simulated envs (:class:`~peg_envs.peg_in_hole.PegInHoleEnv` and the discrete ids)
SIM_SETTINGS: tuple[Setting, ...] = (*settings_of(SceneConfig), *settings_of(EpisodeConfig), *settings_of(TaskConfig),
                                     *settings_of(PrimitiveConfig), *settings_of(RenderConfig))
#: the keywords of :class:`~peg_envs.velocity.PegVelocityEnv`
VELOCITY_SETTINGS: tuple[Setting, ...] = (*settings_of(VelocityConfig), *SIM_SETTINGS)
#: the keywords of :class:`~peg_envs.wrappers.DiscretePrimitives` besides ``env``
DISCRETE_SETTINGS: tuple[Setting, ...] = tuple(s for s in settings_of(DiscreteConfig) if s.keyword != "keep_preload")
#: the keywords of the ``Peg<Task>Discrete-v0`` ids (:func:`~peg_envs.wrappers.make_discrete_env`)
DISCRETE_ENV_SETTINGS: tuple[Setting, ...] = (*settings_of(DiscreteConfig), *SIM_SETTINGS)
#: the keywords of :class:`~peg_envs.real.PegRealEnv` besides ``robot``
REAL_SETTINGS: tuple[Setting, ...] = (*settings_of(RealConfig), *settings_of(EpisodeConfig))

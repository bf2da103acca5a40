"""A reality gap for the digital twin: the ways a real cell differs from the training simulator, as seeded,
documented perturbations of :class:`~peg_envs.robots.mujoco_robot.MujocoRobot`.

The twin (:mod:`peg_envs.robots.twin`) is the training simulator itself, so a policy deployed through it meets
no gap at all. :class:`GapRobot` is the same MuJoCo robot with the differences of a real cell switched on, each
a setting of :class:`RealityGapConfig` (declared once, with its unit, default and where the default comes from):

* **tool compliance**: the commanded twist reaches the tool through a first-order velocity servo (time constant
  ``twist_lag``) and an impedance whose stiffness is ``tool_stiffness_scale`` times the sim's, as a compliant
  wrist or gripper fingers add;
* **contact**: friction and contact stiffness and damping scaled from the sim's;
* **F/T sensing**: Gaussian noise, an offset the tare leaves (drawn per episode), a bias drift after the tare
  (drawn per episode), and a first-order low-pass filter, as a real sensor's anti-aliasing filter;
* **command latency**: each twist acts ``latency`` control periods late, one period later still with probability
  ``jitter`` (a missed cycle); a stop first plays the twists already sent (they are in flight);
* **peg mass**: the real peg and gripper weigh more than the model's (the tare removes the weight at rest only);
* **calibration bias**: the true hole sits off the nominal by a fixed offset the cell's calibration missed, on top
  of the per-episode hole noise, within the paper's stated uncertainty (std 2 mm, 2 mm, 0.5 deg).

Presets :data:`PRESETS` (``"none"``, ``"default"``, ``"hard"``); :func:`gap_config` reads a preset, a severity
(every perturbation scaled from ``none`` towards the preset: 0.5, 2 ...) and ``key=value`` overrides. The
``none`` preset gives a robot whose trajectories are bit-identical to the plain MujocoRobot's (the twin then
builds the plain robot itself). Random draws come from the twin's noise seed (:meth:`GapRobot.seed`, called at
every twin reset with the episode's seed) and ``seed``, so a seeded episode repeats exactly.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from peg_envs.config import check_fields, document, number, read_settings, setting, settings_of, vector, whole


@document
@dataclass(frozen=True)
class RealityGapConfig:
    """The perturbations of the twin; the defaults are those of the ``"none"`` preset (no gap): see
    :data:`PRESETS` for the ``"default"`` and ``"hard"`` values and their sources (docs/guide/real_robot.md, "Reality gap")."""

    tool_stiffness_scale: float = setting(
        1.0, check=number(0.0, low_open=True),
        doc="tool impedance stiffness (translation and rotation) as a multiple of the sim's; a compliant wrist or "
        "gripper in series makes it below 1")
    twist_lag: float = setting(
        0.0, unit="s", check=number(0.0),
        doc="time constant of a first-order velocity servo the commanded twist passes through; 0: a perfect servo")
    friction_scale: float = setting(
        1.0, check=number(0.0, low_open=True), doc="peg-hole sliding friction as a multiple of the sim's")
    contact_stiffness_scale: float = setting(
        1.0, check=number(0.0, low_open=True),
        doc="contact stiffness as a multiple of the sim's (the solref time constant is divided by its square root)")
    contact_damping_scale: float = setting(
        1.0, check=number(0.0, low_open=True), doc="contact damping ratio as a multiple of the sim's")
    force_noise: float = setting(0.0, unit="N", check=number(0.0), doc="std of white noise on each force component")
    torque_noise: float = setting(0.0, unit="N m", check=number(0.0), doc="std of white noise on each torque component")
    force_bias: float = setting(
        0.0, unit="N", check=number(0.0),
        doc="std of a force offset per component that the tare leaves, drawn per episode (a tare on a noisy sample)")
    force_drift: float = setting(
        0.0, unit="N/s", check=number(0.0),
        doc="std of a force drift rate per component after the tare, drawn per episode (thermal drift)")
    filter_cutoff: float = setting(
        0.0, unit="Hz", check=number(0.0),
        doc="cut-off of a first-order low-pass filter on the wrench, once per control period; 0: no filter")
    latency: int = setting(0, unit="periods", check=whole(0), doc="control periods a commanded twist acts late")
    jitter: float = setting(
        0.0, check=number(0.0, 1.0), doc="probability per period that the twist acts one period later still")
    peg_mass_scale: float = setting(
        1.0, check=number(0.0, low_open=True), doc="mass of the peg (and what the sensor carries) as a multiple of the sim's")
    hole_bias: tuple[float, float, float] = setting(
        (0.0, 0.0, 0.0), unit="m, m, rad", check=vector(3),
        doc="fixed offset of the true hole from where the env puts it (x, y, yaw): a calibration error")
    seed: int = setting(0, check=whole(0), doc="mixed with the episode's noise seed for the gap's random draws")

    def __post_init__(self) -> None:
        check_fields(self)

    @property
    def is_none(self) -> bool:
        """Whether every perturbation is off (the twin is then the plain simulator)."""
        base = RealityGapConfig()
        return all(getattr(self, f.name) == getattr(base, f.name) for f in dataclasses.fields(self) if f.name != "seed")


#: the presets. ``default``: a typical cell (sources in docs/guide/real_robot.md, "Reality gap", and one per line below);
#: ``hard``: about twice as far from the sim
PRESETS: dict[str, dict[str, Any]] = {
    "none": {},
    "default": {
        "tool_stiffness_scale": 0.7,  # guess: a gripper's finger compliance in series with the impedance
        "twist_lag": 0.016,  # guess: a 10 Hz velocity-servo bandwidth (1 / (2 pi 10 Hz))
        "friction_scale": 1.5,  # guess: 0.45, PLA on PLA (printed pegs) is quoted 0.3-0.5
        "contact_stiffness_scale": 2.0,  # guess: printed parts are stiffer than the sim's soft contact
        "contact_damping_scale": 0.7,  # guess
        "force_noise": 0.1,  # order of a 6-axis F/T sensor's resolution (e.g. ATI Mini45: 1/16 N); a guess
        "torque_noise": 0.003,  # the same sensor class (ATI Mini45: 1/752 N m resolution); a guess
        "force_bias": 0.1,  # one noise std: a tare on one sample
        "force_drift": 0.01,  # guess: 0.1 N over a 10 s primitive
        "filter_cutoff": 15.0,  # guess: below the 33 Hz control rate, as a sensor's anti-aliasing filter
        "latency": 1,  # one 30 ms period: a UR's RTDE loop at 125 Hz (8 ms) plus the client's round trip
        "jitter": 0.05,  # guess: one missed cycle in 20
        "peg_mass_scale": 1.5,  # guess: 0.15 kg, the gripper's fingers are not modelled
        "hole_bias": (1e-3, -1e-3, math.radians(0.25)),  # half the paper's hole-pose std (2 mm, 2 mm, 0.5 deg)
    },
    "hard": {
        "tool_stiffness_scale": 0.5,
        "twist_lag": 0.03,
        "friction_scale": 2.0,
        "contact_stiffness_scale": 3.0,
        "contact_damping_scale": 0.5,
        "force_noise": 0.2,
        "torque_noise": 0.006,
        "force_bias": 0.2,
        "force_drift": 0.02,
        "filter_cutoff": 8.0,
        "latency": 2,
        "jitter": 0.1,
        "peg_mass_scale": 2.0,
        "hole_bias": (2e-3, -2e-3, math.radians(0.5)),  # one std of the paper's hole-pose uncertainty
    },
}
_GAP_SETTINGS = settings_of(RealityGapConfig)


def _scaled(name: str, base: Any, target: Any, severity: float) -> Any:
    """``base`` moved ``severity`` times the way from ``base`` to ``target`` (a cut-off scales its period)."""
    if name == "filter_cutoff":  # 0 means no filter: scale the filter's time constant instead
        return 0.0 if target == 0.0 or severity == 0.0 else target / severity
    if name == "latency":
        return round(base + severity * (target - base))
    if isinstance(target, tuple):
        return tuple(b + severity * (t - b) for b, t in zip(base, target))
    return base + severity * (target - base)


def gap_config(preset: str | RealityGapConfig | Mapping[str, Any] | None = "none", severity: float = 1.0,
               **overrides: Any) -> RealityGapConfig:
    """The gap of a preset name (or a config, or a mapping of its keywords), every perturbation scaled by
    ``severity`` from ``none`` (0: none; 2: twice the preset's departure from the sim), then ``overrides``.

    :raises ValueError: on an unknown preset or a bad value; ``TypeError`` on an unknown keyword
    """
    if preset is None:
        preset = "none"
    if isinstance(preset, RealityGapConfig):
        values = {f.name: getattr(preset, f.name) for f in dataclasses.fields(preset)}
    elif isinstance(preset, str):
        if preset not in PRESETS:
            raise ValueError(f"reality_gap must be one of {list(PRESETS)}, got {preset!r}")
        values = dict(PRESETS[preset])
    else:
        values = dict(preset)
    if not math.isfinite(severity) or severity < 0.0:
        raise ValueError(f"severity must be a finite number >= 0, got {severity!r}")
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
    read_settings(_GAP_SETTINGS, values, "gap_config")
    base = RealityGapConfig()
    if severity != 1.0:
        values = {k: v if k == "seed" else _scaled(k, getattr(base, k), v, severity) for k, v in values.items()}
    overrides = {k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()}
    given = read_settings(_GAP_SETTINGS, {**values, **overrides}, "gap_config")
    return RealityGapConfig(**given.get(RealityGapConfig, {}))


def robot_kwargs_with_gap(gap: RealityGapConfig, kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """The :class:`MujocoRobot` keywords ``kwargs`` with the gap's physical changes applied (compliance, contact,
    mass) to the values given there or the robot's defaults."""
    import inspect

    from peg_envs.robots.mujoco_robot import MujocoRobot

    defaults = {name: p.default for name, p in inspect.signature(MujocoRobot.__init__).parameters.items()}
    out = dict(kwargs)

    def value(name: str) -> Any:
        return out.get(name, defaults[name])

    out["stiffness"] = value("stiffness") * gap.tool_stiffness_scale
    out["rot_stiffness"] = value("rot_stiffness") * gap.tool_stiffness_scale
    out["friction"] = value("friction") * gap.friction_scale
    tc, ratio = value("solref")
    out["solref"] = (tc / math.sqrt(gap.contact_stiffness_scale), ratio * gap.contact_damping_scale)
    out["peg_mass"] = value("peg_mass") * gap.peg_mass_scale
    return out


def _mix(noise_seed: int | None, seed: int) -> np.random.Generator:
    return np.random.default_rng(None if noise_seed is None else [int(noise_seed) & 0xFFFFFFFF, seed, 0x9A9])


def make_gap_robot(shape: Any, gap: RealityGapConfig, **robot_kwargs: Any) -> Any:
    """A :class:`GapRobot` of ``shape`` (a :class:`~peg_envs.geometry.PegShape`) with ``robot_kwargs`` as the sim's."""
    from peg_envs.robots.mujoco_robot import MujocoRobot

    class GapRobot(MujocoRobot):
        """:class:`~peg_envs.robots.mujoco_robot.MujocoRobot` with the command, sensing and hole perturbations of
        a :class:`RealityGapConfig` (the physical ones are in its constructor keywords)."""

        def __init__(self) -> None:
            super().__init__(shape, **robot_kwargs_with_gap(gap, robot_kwargs))
            self.gap = gap
            self._gap_rng = _mix(None, gap.seed)
            alpha_lag = 1.0 if gap.twist_lag == 0.0 else 1.0 - math.exp(-self.control_period / gap.twist_lag)
            self._lag_alpha = alpha_lag
            self._ft_alpha = (1.0 if gap.filter_cutoff == 0.0
                              else 1.0 - math.exp(-2.0 * math.pi * gap.filter_cutoff * self.control_period))
            self._reset_gap()

        def _reset_gap(self) -> None:
            self._pending: deque[tuple[float, ...]] = deque([(0.0,) * 6] * self.gap.latency)
            self._servo = np.zeros(6)
            self._bias = self._gap_rng.normal(0.0, 1.0, 3) * self.gap.force_bias
            self._drift = self._gap_rng.normal(0.0, 1.0, 3) * self.gap.force_drift
            self._tare_time = self.data.time
            self._ft_state: np.ndarray | None = None
            self._ft_time = -1.0

        # --- the hole, seeds and the tare --------------------------------------------------------------------
        def set_hole_pose(self, position: np.ndarray, yaw: float) -> None:
            bx, by, byaw = self.gap.hole_bias
            super().set_hole_pose(np.asarray(position, dtype=float) + np.array((bx, by, 0.0)), yaw + byaw)
            self._reset_gap()

        def seed(self, seed: int | None) -> None:
            super().seed(seed)
            self._gap_rng = _mix(seed, self.gap.seed)
            self._reset_gap()

        def tare(self) -> Any:
            super().tare()
            self._tare_time = self.data.time
            self._ft_state = None
            return self.read_state()

        # --- commands ------------------------------------------------------------------------------------------
        def _through_gap(self, twist: Sequence[float]) -> tuple[float, ...]:
            """The twist that acts this period: ``latency`` (+ jitter) periods old, through the servo lag."""
            self._pending.append(tuple(twist))
            late = self.gap.jitter and len(self._pending) > 1 and self._gap_rng.random() < self.gap.jitter
            acting = self._pending[0] if late else self._pending.popleft()
            self._servo += self._lag_alpha * (np.asarray(acting) - self._servo)
            return tuple(self._servo.tolist())

        def command_twist_floats(self, twist: Sequence[float]) -> tuple[float, ...]:
            return super().command_twist_floats(self._through_gap(twist))

        def stop(self) -> Any:
            """Play the twists already in flight (at most ``stop_periods`` periods), then stop for the rest of the
            ``stop_periods``: the total settling time is the plain robot's, as the twin's clock check expects."""
            in_flight = min(len(self._pending), self.stop_periods - 1) if self.fault is None else 0
            played = 0
            if self.gap.latency or self.gap.twist_lag:
                while played < in_flight and self.fault is None:
                    try:
                        super().command_twist_floats(self._through_gap((0.0,) * 6))
                    except Exception:  # stop must always be safe to call; the fault is latched
                        break
                    played += 1
            self._pending = deque([(0.0,) * 6] * self.gap.latency)
            self._servo = np.zeros(6)
            periods, self.stop_periods = self.stop_periods, self.stop_periods - played
            try:
                return super().stop()
            finally:
                self.stop_periods = periods

        def move_to(self, position: np.ndarray, quaternion: np.ndarray) -> Any:
            self._pending = deque([(0.0,) * 6] * self.gap.latency)
            self._servo = np.zeros(6)
            return super().move_to(position, quaternion)

        # --- sensing ---------------------------------------------------------------------------------------------
        def _floats(self, time: float) -> tuple[float, ...]:
            floats = super()._floats(time)
            g = self.gap
            if not (g.force_noise or g.torque_noise or g.force_bias or g.force_drift or g.filter_cutoff):
                return floats
            if self._ft_state is not None and time == self._ft_time:  # no time passed: the same reading
                wrench = self._ft_state
            else:
                wrench = np.array(floats[13:19])
                wrench[:3] += self._bias + self._drift * (time - self._tare_time)
                if g.force_noise or g.torque_noise:
                    wrench += self._gap_rng.normal(0.0, 1.0, 6) * np.repeat((g.force_noise, g.torque_noise), 3)
                if g.filter_cutoff and self._ft_state is not None:
                    wrench = self._ft_state + self._ft_alpha * (wrench - self._ft_state)
                self._ft_state, self._ft_time = wrench, time
            return (*floats[:13], *wrench.tolist(), floats[19])

    return GapRobot()


#: the settings domain randomisation draws: every scalar perturbation. ``hole_bias`` is left out (per episode the
#: task's ``hole_noise_std`` already draws the hole's offset), ``seed`` is no perturbation
RANDOMIZABLE = tuple(s.field for s in _GAP_SETTINGS if s.field not in ("hole_bias", "seed"))


def check_gap_ranges(ranges: Mapping[str, Sequence[float]] | None) -> dict[str, tuple[float, float]]:
    """``ranges`` as ``{field: (low, high)}``, each bound a valid value of its :class:`RealityGapConfig` field (units
    as there) and ``low <= high``; ``None`` or ``{}``: nothing is drawn.

    :raises ValueError: naming every unknown key, or the key whose range is malformed or out of bounds
    """
    if ranges is None:
        return {}
    if not isinstance(ranges, Mapping):
        raise ValueError(f"gap_ranges is a mapping of {{key: (low, high)}}, got {type(ranges).__name__}")
    unknown = sorted(str(k) for k in ranges if k not in RANDOMIZABLE)
    if unknown:
        raise ValueError(f"gap_ranges: unknown key(s) {', '.join(unknown)}; the keys are {', '.join(RANDOMIZABLE)}")
    checked = {}
    for key, bounds in ranges.items():
        try:
            low, high = (float(v) for v in bounds)
        except (TypeError, ValueError):
            raise ValueError(f"gap_ranges[{key!r}] is two numbers (low, high), got {bounds!r}") from None
        if not (math.isfinite(low) and math.isfinite(high)) or low > high:
            raise ValueError(f"gap_ranges[{key!r}]: low <= high, both finite, got ({low!r}, {high!r})")
        for value in (low, high):
            try:
                trial: dict[str, Any] = {key: round(value) if key == "latency" else value}
                RealityGapConfig(**trial)
            except (TypeError, ValueError) as error:
                raise ValueError(f"gap_ranges[{key!r}]: {error}") from None
        if key == "latency" and math.ceil(low) > math.floor(high):
            raise ValueError(f"gap_ranges['latency']: ({low:g}, {high:g}) holds no whole number of periods")
        checked[key] = (low, high)
    return checked


def draw_gap(ranges: Mapping[str, tuple[float, float]], rng: np.random.Generator, base: RealityGapConfig | None = None,
             ) -> RealityGapConfig:
    """``base`` (default: no gap) with every key of ``ranges`` (checked by :func:`check_gap_ranges`) drawn uniformly
    from its range, in the order of :data:`RANDOMIZABLE`; ``latency`` uniformly among the whole numbers in it."""
    values: dict[str, Any] = {}
    for key in RANDOMIZABLE:
        if key in ranges:
            low, high = ranges[key]
            values[key] = (int(rng.integers(math.ceil(low), math.floor(high) + 1)) if key == "latency"
                           else float(rng.uniform(low, high)))
    return dataclasses.replace(base or RealityGapConfig(), **values)

"""Scenes of the paper's two purchased connectors, modelled as rigid keyed pegs: a waterproof circular connector
(:class:`WaterproofShape`: a round plug with a key rib, into a round bore with a slot) and an RJ45 Ethernet plug
(:class:`EthernetShape`: a rectangular body with its latch tab, into a rectangular opening with a latch slot).

The dimensions are settings of :mod:`peg_envs.config` (:class:`~peg_envs.config.WaterproofConfig`,
:class:`~peg_envs.config.EthernetConfig`); their values, sources and the modelling choices are in
docs/envs/connectors.md. Both pegs have one key, so only one yaw fits (:attr:`symmetry` is a full turn).

A socket is not convex, so it is not a ring of walls each lying outside its edge line, as in
:mod:`peg_envs.scenes.polygon`; it is a set of boxes none of which reaches into the opening (the core and the
slot), and which together cover the top surface around it out to ``wall_thickness`` (tests/test_connectors.py
checks both on a grid). The key and the latch are box geoms on the peg body besides the body's own geom; they
start ``key_setback`` / ``latch_setback`` behind the tip, so the body enters the opening before the key must meet
its slot, as on the real parts.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from peg_envs.config import EthernetConfig, WaterproofConfig
from peg_envs.scenes.base import Contact, Driver, Scene, cell_xml

__all__ = ["CONNECTORS", "EthernetShape", "WaterproofShape", "build", "resolve_connector"]

#: thickness of the floor plate under the socket (m), as the polygon scenes'
PLATE_THICKNESS = 0.01
#: how far a key or latch box reaches into the peg body it stands on, so that no seam is left between them (m)
KEY_OVERLAP = 0.5e-3
#: height step between the tops of the visual copies of the socket boxes (m), as in :mod:`peg_envs.scenes.polygon`
VISUAL_TOP_STEP = 0.05e-3
#: the highest visual top above the true one (m)
VISUAL_TOP_SPAN = 0.5e-3
#: a socket box in the hole frame: centre (x, y), half-sizes along its own axes, yaw of its first axis (m, m, rad)
Box2D = tuple[float, float, float, float, float]


@dataclass(frozen=True)
class WaterproofShape(WaterproofConfig):
    """A waterproof circular connector: a round plug with one key rib along +x, into a round bore with one slot
    along +x of the hole frame. The dimensions are :class:`~peg_envs.config.WaterproofConfig`'s; a plug whose
    key does not fit its slot, or a socket ring too thin to carry the slot, is a ``ValueError``."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.clearance >= self.bore_diameter:
            raise ValueError(f"clearance must be below bore_diameter ({self.bore_diameter} m), got {self.clearance}")
        if self.key_width + self.key_clearance >= self.bore_diameter:
            raise ValueError("the slot (key_width + key_clearance) must be narrower than the bore")
        if self.key_height + 0.5 * self.clearance >= self.slot_depth:
            raise ValueError("slot_depth must exceed key_height plus the radial gap (clearance / 2): the key must fit")
        if self.frame_half_width <= self.bore_radius + self.slot_depth:
            raise ValueError("ring_thickness is too small: the square frame around the ring would cut into the slot")

    name = "waterproof"
    #: the smallest yaw that maps the connector onto itself (rad): one key, a full turn
    symmetry = 2.0 * math.pi

    @property
    def hole_size(self) -> float:
        """The bore's diameter (m)."""
        return self.bore_diameter

    @property
    def bore_radius(self) -> float:
        return 0.5 * self.bore_diameter

    @property
    def plug_radius(self) -> float:
        return 0.5 * (self.bore_diameter - self.clearance)

    @property
    def slot_width(self) -> float:
        return self.key_width + self.key_clearance

    @property
    def frame_half_width(self) -> float:
        """Inner half-width of the square frame that carries the top surface beyond the ring (m): its corners lie
        just inside the ring's outer polygon, so that no gap opens between the two."""
        return 0.999 * (self.bore_radius + self.ring_thickness) / math.sqrt(2.0)

    def socket_boxes(self, wall_thickness: float) -> list[Box2D]:
        """The socket's boxes (:data:`Box2D`) out to ``bore_radius + wall_thickness``."""
        a, t, n = self.bore_radius, self.ring_thickness, self.bore_sides
        half_slot = 0.5 * self.slot_width
        h = self.frame_half_width
        far = a + wall_thickness
        # long enough that neighbouring walls meet at the ring's outer radius too
        half_len = (a + t) * math.tan(math.pi / n)
        boxes: list[Box2D] = []
        for i in range(n):
            phi = i * 2.0 * math.pi / n
            c, s = math.cos(phi), math.sin(phi)
            lo, hi = -half_len, half_len
            # A wall facing the slot side keeps only the part whose inner face lies beyond |y| = slot half-width:
            # y grows with the distance from the axis there, so all of that part stays out of the slot's strip.
            if c > 1e-9:
                if s >= 0.0:
                    lo = max(lo, (half_slot - a * s) / c)
                if s <= 0.0:
                    hi = min(hi, (-half_slot - a * s) / c)
            if hi - lo <= 1e-9:
                continue
            mid = 0.5 * (lo + hi)
            r = a + 0.5 * t
            boxes.append((r * c - mid * s, r * s + mid * c, 0.5 * t, 0.5 * (hi - lo), phi))
        # what the cut walls left out beside the slot and behind it; no point of either is inside the bore's circle
        x_in = math.sqrt(a * a - half_slot * half_slot)
        side = (0.5 * (x_in + h), 0.5 * (half_slot + h), 0.5 * (h - x_in), 0.5 * (h - half_slot), 0.0)
        boxes += [side, (side[0], -side[1], *side[2:])]
        back_x = a + self.slot_depth
        boxes.append((0.5 * (back_x + h), 0.0, 0.5 * (h - back_x), half_slot + KEY_OVERLAP, 0.0))
        boxes += _frame(h, far)
        return boxes

    def in_opening(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Whether hole-frame points (m) lie in the opening: the bore's circle or the slot."""
        a = self.bore_radius
        in_slot = (x > 0.0) & (x < a + self.slot_depth) & (np.abs(y) < 0.5 * self.slot_width)
        return (x * x + y * y < a * a) | in_slot

    def peg_xml(self, length: float) -> tuple[str, str, str]:
        """The peg's ``<asset>``, the attributes of its body geom and its key geom (m)."""
        n, r = self.plug_sides, self.plug_radius
        angles = (np.arange(n) + 0.5) * (2.0 * math.pi / n)
        verts = [(r * math.cos(q), r * math.sin(q), z) for z in (0.0, length) for q in angles]
        asset = f'<mesh name="peg" vertex="{_fmt(np.ravel(verts))}"/>'
        key_len = length - self.key_setback
        key = _peg_box("key", (r + 0.5 * (self.key_height - KEY_OVERLAP), 0.0, self.key_setback + 0.5 * key_len),
                       (0.5 * (self.key_height + KEY_OVERLAP), 0.5 * self.key_width, 0.5 * key_len))
        return asset, 'type="mesh" mesh="peg"', key


@dataclass(frozen=True)
class EthernetShape(EthernetConfig):
    """An RJ45 plug: a rectangular body (width along x, height along y) with its latch tab on +y, into a
    rectangular opening with a slot for the latch on +y of the hole frame. The dimensions are
    :class:`~peg_envs.config.EthernetConfig`'s; a latch that does not fit its slot is a ``ValueError``."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.latch_width + self.latch_clearance >= self.plug_width:
            raise ValueError("the latch slot (latch_width + latch_clearance) must be narrower than the plug")
        if self.latch_height + 0.5 * self.clearance >= self.slot_depth:
            raise ValueError("slot_depth must exceed latch_height plus the gap (clearance / 2): the latch must fit")

    name = "ethernet"
    #: the smallest yaw that maps the connector onto itself (rad): the latch makes it a full turn
    symmetry = 2.0 * math.pi

    @property
    def hole_size(self) -> float:
        """The opening's width (m)."""
        return self.plug_width + self.clearance

    @property
    def opening(self) -> tuple[float, float]:
        """Width and height of the opening without the latch slot (m)."""
        return self.plug_width + self.clearance, self.plug_height + self.clearance

    @property
    def slot_width(self) -> float:
        return self.latch_width + self.latch_clearance

    def socket_boxes(self, wall_thickness: float) -> list[Box2D]:
        """The jack's boxes (:data:`Box2D`) out to half the opening's width plus ``wall_thickness``."""
        w, h = (0.5 * v for v in self.opening)
        far = max(w, h) + wall_thickness
        half_slot = 0.5 * self.slot_width
        top = h + self.slot_depth
        return [
            *_frame_sides(w, far),  # beside the opening, full length
            (0.0, -0.5 * (h + far), w, 0.5 * (far - h), 0.0),  # below it
            (-0.5 * (half_slot + w), 0.5 * (h + far), 0.5 * (w - half_slot), 0.5 * (far - h), 0.0),  # above, left
            (0.5 * (half_slot + w), 0.5 * (h + far), 0.5 * (w - half_slot), 0.5 * (far - h), 0.0),  # above, right
            (0.0, 0.5 * (top + far), half_slot + KEY_OVERLAP, 0.5 * (far - top), 0.0),  # behind the latch slot
        ]

    def in_opening(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Whether hole-frame points (m) lie in the opening: the body's rectangle or the latch slot."""
        w, h = (0.5 * v for v in self.opening)
        in_body = (np.abs(x) < w) & (np.abs(y) < h)
        in_slot = (np.abs(x) < 0.5 * self.slot_width) & (y > 0.0) & (y < h + self.slot_depth)
        return in_body | in_slot

    def peg_xml(self, length: float) -> tuple[str, str, str]:
        """The peg's ``<asset>`` (none), the attributes of its body geom and its latch geom (m)."""
        body = f'type="box" size="{_fmt((0.5 * self.plug_width, 0.5 * self.plug_height, 0.5 * length))}" ' \
               f'pos="0 0 {0.5 * length:.6g}"'
        latch_len = length - self.latch_setback
        latch = _peg_box("latch", (0.0, 0.5 * (self.plug_height + self.latch_height - KEY_OVERLAP),
                                   self.latch_setback + 0.5 * latch_len),
                         (0.5 * self.latch_width, 0.5 * (self.latch_height + KEY_OVERLAP), 0.5 * latch_len))
        return "", body, latch


#: the connectors by shape name, at their default dimensions
CONNECTORS: dict[str, WaterproofShape | EthernetShape] = {"waterproof": WaterproofShape(), "ethernet": EthernetShape()}


def resolve_connector(shape: Any, hole_size: float | None = None,
                      clearance: float | None = None) -> WaterproofShape | EthernetShape:
    """The connector of a name in :data:`CONNECTORS` or of a connector config, with its body's ``clearance`` (m)
    replaced where given. A connector has no single hole size: ``hole_size`` is a ``ValueError`` (give a
    :class:`WaterproofShape` or :class:`EthernetShape` with other dimensions as the shape instead)."""
    if isinstance(shape, str):
        base = CONNECTORS[shape]
    elif isinstance(shape, (WaterproofShape, EthernetShape)):
        base = shape
    elif isinstance(shape, WaterproofConfig):
        base = WaterproofShape(**dataclasses.asdict(shape))
    elif isinstance(shape, EthernetConfig):
        base = EthernetShape(**dataclasses.asdict(shape))
    else:
        raise TypeError(f"not a connector: {shape!r}")
    if hole_size is not None:
        raise ValueError(f"hole_size does not apply to the {base.name} connector; pass a {type(base).__name__}(...) "
                         "with other dimensions as the shape instead")
    return base if clearance is None else dataclasses.replace(base, clearance=clearance)


def build(shape: WaterproofShape | EthernetShape, *, driver: Driver, contact: Contact, hole_depth: float,
          peg_length: float, wall_thickness: float, plate_thickness: float = PLATE_THICKNESS) -> Scene:
    """The scene of a connector.

    :param shape: the connector
    :param driver: the arm the peg hangs from
    :param contact: the contact class of peg and socket
    :param hole_depth: depth of the socket (m)
    :param peg_length: length of the plug (m)
    :param wall_thickness: how far the socket's top surface reaches beyond the opening (m)
    :param plate_thickness: thickness of the floor plate under the socket (m)
    """
    asset, peg_geom, key = shape.peg_xml(peg_length)
    boxes = shape.socket_boxes(wall_thickness)
    xml = cell_xml(f"connector_{shape.name}", driver=driver, contact=contact, asset=asset,
                   hole_geoms=_socket_xml(boxes, hole_depth, plate_thickness), peg_geom=peg_geom, peg_extra=key)
    return Scene(xml)


def _fmt(values: Any) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def _frame(inner: float, outer: float) -> list[Box2D]:
    """Four boxes between the squares of half-widths ``inner`` and ``outer`` (m)."""
    mid, half = 0.5 * (inner + outer), 0.5 * (outer - inner)
    return [*_frame_sides(inner, outer), (0.0, mid, outer, half, 0.0), (0.0, -mid, outer, half, 0.0)]


def _frame_sides(inner: float, outer: float) -> list[Box2D]:
    mid, half = 0.5 * (inner + outer), 0.5 * (outer - inner)
    return [(mid, 0.0, half, outer, 0.0), (-mid, 0.0, half, outer, 0.0)]


def _peg_box(name: str, pos: tuple[float, float, float], size: tuple[float, float, float]) -> str:
    return (f'\n        <geom name="{name}" class="contact" type="box" size="{_fmt(size)}" pos="{_fmt(pos)}" mass="0" '
            'rgba="0.85 0.55 0.2 1"/>')


def _socket_xml(boxes: list[Box2D], depth: float, plate_thickness: float) -> str:
    """The floor plate and the socket's boxes as geoms; each box is drawn by a visual-only copy whose top stands a
    step higher than the others' (the contact boxes overlap with coplanar tops, which would flicker), and the
    contact boxes sit in geom group 3, which MuJoCo's renderer hides by default."""
    extent = max(max(abs(x) + max(hx, hy), abs(y) + max(hx, hy)) for x, y, hx, hy, _ in boxes)
    geoms = [f'<geom name="floor" class="contact" type="box" size="{_fmt((extent, extent, plate_thickness / 2))}" '
             f'pos="0 0 {-depth - plate_thickness / 2:.6g}"/>']
    visuals = []
    step = min(VISUAL_TOP_STEP, VISUAL_TOP_SPAN / len(boxes))
    for i, (x, y, hx, hy, yaw) in enumerate(boxes):
        quat = _fmt((math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)))
        geoms.append(f'<geom name="wall{i}" class="contact" type="box" size="{_fmt((hx, hy, depth / 2))}" '
                     f'pos="{_fmt((x, y, -depth / 2))}" quat="{quat}" group="3"/>')
        eps = (i + 1) * step
        visuals.append(f'<geom name="wall{i}_visual" class="contact" type="box" contype="0" conaffinity="0" group="0" '
                       f'mass="0" size="{_fmt((hx, hy, (depth + eps) / 2))}" pos="{_fmt((x, y, (eps - depth) / 2))}" '
                       f'quat="{quat}"/>')
    return "\n".join(geoms + visuals)

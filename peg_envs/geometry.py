"""Peg and hole shapes, built programmatically as MuJoCo XML fragments.

A hole is a ring of box walls on a floor plate, one wall per polygon edge, each wall lying wholly outside
its edge line: the walls of a convex polygon may overlap each other outside the hole but never intrude
into it, so the hole is exactly the polygon. A peg is an inline convex mesh (a prism), so no asset files
are needed. A round hole is a 48-gon whose inscribed circle has the hole diameter; a round peg is a
64-gon prism on the peg diameter, fine enough that its fit does not depend on yaw.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: number of walls of a round hole and of vertices of a round peg's cross-section
ROUND_HOLE_SIDES = 48
ROUND_PEG_SIDES = 64


@dataclass(frozen=True)
class PegShape:
    """Cross-section of a peg-hole pair.

    :param name: shape name ("square", "triangle", "pentagon", "round")
    :param sides: number of polygon edges; 0 for a round peg-hole
    :param hole_size: edge length of a polygonal hole, diameter of a round one (m)
    :param clearance: hole size minus peg size, in the same measure as ``hole_size`` (m)
    """

    name: str
    sides: int
    hole_size: float
    clearance: float

    def __post_init__(self) -> None:
        if self.sides != 0 and self.sides < 3:
            raise ValueError(f"a polygon needs at least 3 sides, got {self.sides}")
        if not 0.0 < self.clearance < self.hole_size:
            raise ValueError(f"clearance must lie in (0, hole_size), got {self.clearance}")

    @property
    def symmetry(self) -> float:
        """Smallest yaw (rad) that maps the shape onto itself; 0 for a round shape (any yaw)."""
        return 0.0 if self.sides == 0 else 2.0 * math.pi / self.sides

    @property
    def hole_apothem(self) -> float:
        """Distance from the hole axis to each wall (m)."""
        if self.sides == 0:
            return 0.5 * self.hole_size
        return self.hole_size / (2.0 * math.tan(math.pi / self.sides))

    @property
    def peg_circumradius(self) -> float:
        """Distance from the peg axis to its farthest vertex (m)."""
        size = self.hole_size - self.clearance
        if self.sides == 0:
            return 0.5 * size
        return size / (2.0 * math.sin(math.pi / self.sides))

    def peg_outline(self) -> np.ndarray:
        """Vertices (x, y) of the peg cross-section (m), shape (n, 2); edges face the same way as the hole walls."""
        n = self.sides or ROUND_PEG_SIDES
        angles = (np.arange(n) + 0.5) * (2.0 * math.pi / n)
        return self.peg_circumradius * np.stack([np.cos(angles), np.sin(angles)], axis=1)

    def wall_normals(self) -> np.ndarray:
        """Outward unit normals angles (rad) of the hole walls, shape (n,)."""
        n = self.sides or ROUND_HOLE_SIDES
        return np.arange(n) * (2.0 * math.pi / n)


#: the paper's table of peg-holes (sizes in m)
SQUARE = PegShape("square", 4, 51.42e-3, 1.40e-3)
TRIANGLE = PegShape("triangle", 3, 54.50e-3, 1.62e-3)
PENTAGON = PegShape("pentagon", 5, 57.81e-3, 1.29e-3)
SHAPES: dict[str, PegShape] = {s.name: s for s in (SQUARE, TRIANGLE, PENTAGON)}
#: the paper's round hole (diameter, m)
ROUND_HOLE_SIZE = 25.36e-3
#: clearance of the round peg (m): below this the contact compliance (about 0.1 mm) dominates, see docs/peg_envs.md
ROUND_CLEARANCE = 0.1e-3
#: depth of every hole (m), also the task's goal depth
HOLE_DEPTH = 0.02
#: length of every peg (m)
PEG_LENGTH = 0.05


def resolve_shape(shape: str | PegShape, hole_size: float | None = None, clearance: float | None = None) -> PegShape:
    """The :class:`PegShape` of a name ("square", "triangle", "pentagon", "round") or of a given shape, with
    ``hole_size`` and ``clearance`` (m) replaced where given (``None``: the paper's)."""
    if isinstance(shape, PegShape):
        base = shape
    elif shape == "round":
        base = PegShape("round", 0, ROUND_HOLE_SIZE, ROUND_CLEARANCE)
    elif shape in SHAPES:
        base = SHAPES[shape]
    else:
        raise ValueError(f"unknown shape {shape!r}; choose from {[*SHAPES, 'round']} or pass a PegShape")
    return PegShape(base.name, base.sides, hole_size if hole_size is not None else base.hole_size,
                    clearance if clearance is not None else base.clearance)


def _fmt(values) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def peg_mesh_xml(shape: PegShape, length: float, name: str = "peg") -> str:
    """``<mesh>`` asset of the peg prism; its tip face lies at z = 0, its top at z = ``length`` (m)."""
    outline = shape.peg_outline()
    verts = [(x, y, z) for z in (0.0, length) for x, y in outline]
    return f'<mesh name="{name}" vertex="{_fmt(np.ravel(verts))}"/>'


#: height step between the visual wall tops (m), see :func:`hole_geoms_xml`: at least 40 depth-buffer steps of the
#: default camera (about 1.2 um at its 0.27 m distance) and far below a pixel (about 1 mm at 320 x 240)
VISUAL_TOP_STEP = 0.05e-3
#: the highest visual wall top above the true one (m); a round hole's 48 walls share it in smaller steps
VISUAL_TOP_SPAN = 0.5e-3


def hole_geoms_xml(shape: PegShape, depth: float, wall_thickness: float, plate_thickness: float, geom_class: str) -> str:
    """Geoms of the hole, in a body whose origin is the hole centre on its top surface (z up).

    The contact geoms (floor and walls, class ``geom_class``) overlap outside the hole with coplanar top faces,
    which the renderer draws as flickering speckles (z-fighting). The walls are therefore drawn by visual-only
    copies (``contype=0 conaffinity=0``, group 0) whose tops and outer faces stand ``(i + 1) * step`` higher and
    further out (wall ``i``; ``step`` = :data:`VISUAL_TOP_STEP`, or less so that no top is more than
    :data:`VISUAL_TOP_SPAN` high), so that no two drawn faces are coplanar; the contact walls themselves are
    unchanged and sit in group 3, which MuJoCo's renderer and viewer hide by default. The physics never sees the
    copies: simulated trajectories are bit-identical to those of the walls alone.

    :param depth: depth of the hole, from the top surface to the floor (m)
    :param wall_thickness: radial thickness of each wall (m)
    :param plate_thickness: thickness of the floor plate under the hole (m)
    """
    a = shape.hole_apothem
    # Walls may extend along their edge line freely (they stay outside the convex hole), so they are made
    # long enough to close every corner and to leave no gap between the walls of a round hole.
    half_len = a + wall_thickness
    outer = a + wall_thickness
    geoms = [
        f'<geom name="floor" class="{geom_class}" type="box" size="{_fmt((outer, outer, plate_thickness / 2))}" '
        f'pos="0 0 {-depth - plate_thickness / 2:.6g}"/>'
    ]
    normals = shape.wall_normals()
    step = min(VISUAL_TOP_STEP, VISUAL_TOP_SPAN / len(normals))
    visuals = []
    for i, phi in enumerate(normals):
        quat = _fmt((math.cos(phi / 2), 0.0, 0.0, math.sin(phi / 2)))
        c, s = math.cos(phi), math.sin(phi)
        r = a + wall_thickness / 2
        geoms.append(
            f'<geom name="wall{i}" class="{geom_class}" type="box" size="{_fmt((wall_thickness / 2, half_len, depth / 2))}" '
            f'pos="{_fmt((r * c, r * s, -depth / 2))}" quat="{quat}" group="3"/>'
        )
        # the copy keeps the inner face (the hole's edge) and the bottom, and grows by eps at the top and outside
        eps = (i + 1) * step
        rv = a + (wall_thickness + eps) / 2
        visuals.append(
            f'<geom name="wall{i}_visual" class="{geom_class}" type="box" contype="0" conaffinity="0" group="0" '
            f'mass="0" size="{_fmt(((wall_thickness + eps) / 2, half_len + eps, (depth + eps) / 2))}" '
            f'pos="{_fmt((rv * c, rv * s, (eps - depth) / 2))}" quat="{quat}"/>'
        )
    # after the contact geoms, so that those keep their ids and order
    return "\n".join(geoms + visuals)

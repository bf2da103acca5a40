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


def _fmt(values) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def peg_mesh_xml(shape: PegShape, length: float, name: str = "peg") -> str:
    """``<mesh>`` asset of the peg prism; its tip face lies at z = 0, its top at z = ``length`` (m)."""
    outline = shape.peg_outline()
    verts = [(x, y, z) for z in (0.0, length) for x, y in outline]
    return f'<mesh name="{name}" vertex="{_fmt(np.ravel(verts))}"/>'


def hole_geoms_xml(shape: PegShape, depth: float, wall_thickness: float, plate_thickness: float, geom_class: str) -> str:
    """Geoms of the hole, in a body whose origin is the hole centre on its top surface (z up).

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
    for i, phi in enumerate(shape.wall_normals()):
        r = a + wall_thickness / 2
        quat = (math.cos(phi / 2), 0.0, 0.0, math.sin(phi / 2))
        geoms.append(
            f'<geom name="wall{i}" class="{geom_class}" type="box" size="{_fmt((wall_thickness / 2, half_len, depth / 2))}" '
            f'pos="{_fmt((r * math.cos(phi), r * math.sin(phi), -depth / 2))}" quat="{_fmt(quat)}"/>'
        )
    return "\n".join(geoms)

"""Scenes of polygonal pegs in polygonal holes (square, triangle, pentagon) and of the round peg, whose hole and
peg are fine polygons (:mod:`peg_envs.geometry`).

A hole is a ring of box walls on a floor plate, one wall per polygon edge, each wall lying wholly outside
its edge line: the walls of a convex polygon may overlap each other outside the hole but never intrude
into it, so the hole is exactly the polygon. A peg is an inline convex mesh (a prism), so no asset files
are needed.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from peg_envs.scenes.base import Contact, Driver, Scene, cell_xml

if TYPE_CHECKING:
    from peg_envs.geometry import PegShape

#: default thickness of the floor plate under the hole (m)
PLATE_THICKNESS = 0.01


def build(shape: PegShape, *, driver: Driver, contact: Contact, hole_depth: float, peg_length: float,
          wall_thickness: float, plate_thickness: float = PLATE_THICKNESS) -> Scene:
    """The scene of a polygonal (or round) peg-hole pair.

    :param shape: the peg-hole pair
    :param driver: the arm the peg hangs from
    :param contact: the contact class of peg and hole
    :param hole_depth: depth of the hole (m)
    :param peg_length: length of the peg (m)
    :param wall_thickness: radial thickness of the hole walls (m)
    :param plate_thickness: thickness of the floor plate under the hole (m)
    """
    xml = cell_xml(f"peg_in_hole_{shape.name}", driver=driver, contact=contact, asset=peg_mesh_xml(shape, peg_length),
                   hole_geoms=hole_geoms_xml(shape, hole_depth, wall_thickness, plate_thickness, "contact"),
                   peg_geom='type="mesh" mesh="peg"')
    return Scene(xml)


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

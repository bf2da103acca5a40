"""Peg and hole shapes: cross-sections, sizes and the paper's table of peg-holes (the MJCF built from them is
:mod:`peg_envs.scenes.polygon`'s).

A round hole is a 48-gon whose inscribed circle has the hole diameter; a round peg is a 64-gon prism on the peg
diameter, fine enough that its fit does not depend on yaw.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from peg_envs.config import EthernetConfig, SceneConfig, WaterproofConfig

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
#: clearance of the tight round peg (m), the paper's real-robot round peg: it simulates stably at the default 5 ms
#: step (docs/envs/connectors.md has the measurement), though the contact's compliance is of the same size
ROUND_TIGHT_CLEARANCE = 0.05e-3
#: the shape names that :func:`resolve_shape` hands to :mod:`peg_envs.scenes.connector`
CONNECTOR_NAMES = ("waterproof", "ethernet")
#: default depth of the hole (m), also the task's goal depth
HOLE_DEPTH = SceneConfig.hole_depth
#: default length of the peg (m)
PEG_LENGTH = SceneConfig.peg_length


def resolve_shape(shape: Any, hole_size: float | None = None, clearance: float | None = None) -> Any:
    """The shape of a name ("square", "triangle", "pentagon", "round", "round_tight", "waterproof", "ethernet") or
    of a given shape, with ``hole_size`` and ``clearance`` (m) replaced where given (``None``: the paper's): a
    :class:`PegShape`, or a connector of :mod:`peg_envs.scenes.connector` (whose ``clearance`` is its body's and
    which takes no ``hole_size``)."""
    if isinstance(shape, (WaterproofConfig, EthernetConfig)) or (isinstance(shape, str) and shape in CONNECTOR_NAMES):
        from peg_envs.scenes.connector import resolve_connector

        return resolve_connector(shape, hole_size, clearance)
    if isinstance(shape, PegShape):
        base = shape
    elif shape == "round":
        base = PegShape("round", 0, ROUND_HOLE_SIZE, ROUND_CLEARANCE)
    elif shape == "round_tight":
        base = PegShape("round_tight", 0, ROUND_HOLE_SIZE, ROUND_TIGHT_CLEARANCE)
    elif isinstance(shape, str) and shape in SHAPES:
        base = SHAPES[shape]
    else:
        raise ValueError(f"unknown shape {shape!r}; choose from {[*SHAPES, 'round', 'round_tight', *CONNECTOR_NAMES]} "
                         "or pass a PegShape or a connector")
    return PegShape(base.name, base.sides, hole_size if hole_size is not None else base.hole_size,
                    clearance if clearance is not None else base.clearance)

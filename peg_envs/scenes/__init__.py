"""Scene builders: a peg-in-hole task as MJCF, one module per task family; the simulated robot
(:class:`~peg_envs.robots.mujoco_robot.MujocoRobot`) loads the scene :func:`build_scene` gives for its shape.

* :mod:`peg_envs.scenes.base`: what every scene shares (:class:`Scene`, the cell around peg and hole);
* :mod:`peg_envs.scenes.polygon`: polygonal pegs and the round peg (:class:`~peg_envs.geometry.PegShape`);
* :mod:`peg_envs.scenes.connector`: the keyed connectors (:class:`~peg_envs.scenes.connector.WaterproofShape`,
  :class:`~peg_envs.scenes.connector.EthernetShape`).

A new task family is a new module with a ``build(shape, *, driver, contact, hole_depth, peg_length,
wall_thickness) -> Scene`` function, listed in :data:`BUILDERS` under the type of its shape.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from peg_envs.geometry import PegShape
from peg_envs.scenes import connector, polygon
from peg_envs.scenes.base import Contact, Driver, Scene

__all__ = ["BUILDERS", "Contact", "Driver", "Scene", "build_scene"]

#: the scene builder of each shape type
BUILDERS: dict[type, Callable[..., Scene]] = {PegShape: polygon.build, connector.WaterproofShape: connector.build,
                                              connector.EthernetShape: connector.build}


def build_scene(shape: Any, **params: Any) -> Scene:
    """The scene of ``shape``, from the builder of its type in :data:`BUILDERS` (keywords as ``polygon.build``)."""
    builder = BUILDERS.get(type(shape))
    if builder is None:
        raise TypeError(f"no scene builder for a {type(shape).__name__}; known: {[t.__name__ for t in BUILDERS]}")
    return builder(shape, **params)

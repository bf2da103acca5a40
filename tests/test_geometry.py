"""peg_envs.geometry: shapes, their measures and the MuJoCo fragments built from them."""

import math

import mujoco
import numpy as np
import pytest

from peg_envs.geometry import (
    HOLE_DEPTH,
    PEG_LENGTH,
    ROUND_CLEARANCE,
    ROUND_HOLE_SIDES,
    ROUND_HOLE_SIZE,
    ROUND_PEG_SIDES,
    SHAPES,
    SQUARE,
    PegShape,
    resolve_shape,
)
from peg_envs.scenes.polygon import hole_geoms_xml, peg_mesh_xml


def test_resolve_shape_names_overrides_and_errors():
    assert resolve_shape("square") == SQUARE
    assert resolve_shape("round") == PegShape("round", 0, ROUND_HOLE_SIZE, ROUND_CLEARANCE)
    assert resolve_shape("triangle", clearance=0.5e-3) == PegShape("triangle", 3, SHAPES["triangle"].hole_size, 0.5e-3)
    assert resolve_shape(SQUARE, hole_size=0.06) == PegShape("square", 4, 0.06, SQUARE.clearance)
    with pytest.raises(ValueError, match="unknown shape"):
        resolve_shape("hexagon")


def test_shape_validates_itself():
    with pytest.raises(ValueError, match="3 sides"):
        PegShape("digon", 2, 0.05, 0.001)
    for clearance in (0.0, 0.05, -0.001):
        with pytest.raises(ValueError, match="clearance"):
            PegShape("square", 4, 0.05, clearance)


@pytest.mark.parametrize("shape", [*SHAPES.values(), resolve_shape("round")])
def test_measures_of_each_shape(shape):
    n = shape.sides or ROUND_PEG_SIDES
    outline = shape.peg_outline()
    assert outline.shape == (n, 2)
    np.testing.assert_allclose(np.linalg.norm(outline, axis=1), shape.peg_circumradius)
    # the peg fits the hole with its clearance: its apothem is the hole's less half the clearance
    peg_apothem = shape.peg_circumradius * math.cos(math.pi / n)
    if shape.sides:
        assert peg_apothem == pytest.approx(shape.hole_apothem - shape.clearance / (2 * math.tan(math.pi / n)))
        assert shape.symmetry == pytest.approx(2 * math.pi / shape.sides)
    else:
        assert shape.hole_apothem == pytest.approx(shape.hole_size / 2)
        assert shape.symmetry == 0.0
    assert shape.wall_normals().shape == ((shape.sides or ROUND_HOLE_SIDES),)


def test_square_by_hand():
    assert SQUARE.hole_apothem == pytest.approx(SQUARE.hole_size / 2)
    assert SQUARE.peg_circumradius == pytest.approx((SQUARE.hole_size - SQUARE.clearance) / math.sqrt(2))


@pytest.mark.parametrize("name", ["triangle", "round"])
def test_fragments_compile_in_mujoco(name):
    shape = resolve_shape(name)
    xml = f"""<mujoco><asset>{peg_mesh_xml(shape, PEG_LENGTH)}</asset><default><default class="c"/></default>
    <worldbody><body name="hole">{hole_geoms_xml(shape, HOLE_DEPTH, 0.08, 0.01, "c")}</body>
    <body name="peg"><freejoint/><geom type="mesh" mesh="peg"/></body></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    n_walls = shape.sides or ROUND_HOLE_SIDES
    assert model.ngeom == 1 + 2 * n_walls + 1  # floor, contact walls, their visual copies, the peg
    assert model.mesh_vertnum[0] == 2 * (shape.sides or ROUND_PEG_SIDES)
    # only the contact walls and the floor collide: the visual copies do not
    hole = model.body("hole").id
    colliding = [g for g in range(model.ngeom) if model.geom_bodyid[g] == hole and model.geom_contype[g]]
    assert len(colliding) == 1 + n_walls

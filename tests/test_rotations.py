"""peg_envs.rotations against rotation matrices written out by hand."""

import math

import numpy as np
import pytest

from peg_envs.rotations import (
    quat_angle,
    quat_conj,
    quat_mul,
    quat_rotate,
    quat_rotate_rows,
    quat_to_euler_zyx,
    quat_to_rotvec,
    rotvec_to_quat,
    yaw_quat,
)

RNG = np.random.default_rng(0)
ROTVECS = [np.zeros(3), np.array([1e-14, 0.0, 0.0]), np.array([0.0, 0.0, math.pi / 2]), np.array([0.3, -0.2, 0.1]),
           np.array([0.0, math.pi - 1e-6, 0.0]), *RNG.normal(0.0, 1.0, (5, 3))]


def matrix(axis: str, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]), "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


def rodrigues(r: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(r))
    if angle == 0.0:
        return np.eye(3)
    k = r / angle
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * cross + (1 - math.cos(angle)) * cross @ cross


@pytest.mark.parametrize("r", ROTVECS)
def test_rotvec_round_trip_and_rotation(r):
    q = rotvec_to_quat(r)
    assert np.linalg.norm(q) == pytest.approx(1.0)
    np.testing.assert_allclose(quat_to_rotvec(q), r, atol=1e-9)
    assert quat_angle(q) == pytest.approx(float(np.linalg.norm(r)), abs=1e-9)
    v = np.array([0.3, -1.2, 0.7])
    np.testing.assert_allclose(quat_rotate(q, v), rodrigues(r) @ v, atol=1e-12)


def test_rotvec_takes_the_shortest_rotation():
    q = rotvec_to_quat(np.array([0.0, 0.0, 0.5]))
    np.testing.assert_allclose(quat_to_rotvec(-q), [0.0, 0.0, 0.5], atol=1e-12)  # -q is the same rotation
    assert quat_angle(-q) == pytest.approx(0.5)


def test_product_applies_the_right_factor_first_and_conj_inverts():
    a, b = rotvec_to_quat(np.array([0.2, 0.0, 0.4])), rotvec_to_quat(np.array([0.0, -0.7, 0.1]))
    v = np.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(quat_rotate(quat_mul(a, b), v), quat_rotate(a, quat_rotate(b, v)), atol=1e-12)
    np.testing.assert_allclose(quat_mul(a, quat_conj(a)), [1.0, 0.0, 0.0, 0.0], atol=1e-12)


def test_rotate_rows_rotates_each_row():
    q = rotvec_to_quat(np.array([0.5, -0.4, 1.1]))
    rows = RNG.normal(0.0, 1.0, (5, 3))
    np.testing.assert_allclose(quat_rotate_rows(q, rows), [quat_rotate(q, row) for row in rows], atol=1e-12)


def test_yaw_quat_turns_about_z():
    np.testing.assert_allclose(quat_rotate(yaw_quat(math.pi / 2), np.array([1.0, 0.0, 0.0])), [0.0, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(quat_to_rotvec(yaw_quat(-0.3)), [0.0, 0.0, -0.3], atol=1e-12)


@pytest.mark.parametrize("roll, pitch, yaw", [(0.0, 0.0, 0.0), (0.1, -0.2, 0.3), (-1.0, 0.5, 2.5), (0.3, 1.2, -3.0)])
def test_euler_zyx_is_the_hinge_chain_order(roll, pitch, yaw):
    x, y, z = np.eye(3)
    q = quat_mul(rotvec_to_quat(yaw * z), quat_mul(rotvec_to_quat(pitch * y), rotvec_to_quat(roll * x)))
    np.testing.assert_allclose(quat_to_euler_zyx(q), [roll, pitch, yaw], atol=1e-12)
    v = np.array([0.2, 0.4, -0.9])
    expected = matrix("z", yaw) @ matrix("y", pitch) @ matrix("x", roll) @ v
    np.testing.assert_allclose(quat_rotate(q, v), expected, atol=1e-12)

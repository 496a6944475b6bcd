"""eyesim.rotations against scipy.spatial.transform.Rotation and finite differences.

Conventions under test (docs/reference/plant.md, human.md): quaternions scalar first (w, x, y, z);
rotation vector theta n (axis * angle, rad); Euler-Rodrigues vector tan(theta/2) n;
x forward, y left, z up, so +r_z turns the gaze left and +r_y turns it down.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from eyesim import rotations

N = 200


def wxyz(r: Rotation) -> np.ndarray:
    """scipy (scalar last) -> scalar-first quaternions, sign chosen so w >= 0."""
    q = np.atleast_2d(r.as_quat())
    q = np.concatenate([q[:, 3:], q[:, :3]], axis=1)
    return np.where(q[:, :1] < 0, -q, q)


def as_scipy(q: np.ndarray) -> Rotation:
    q = np.asarray(q, dtype=float).reshape(-1, 4)
    return Rotation.from_quat(np.concatenate([q[:, 1:], q[:, :1]], axis=1))


@pytest.fixture
def rots() -> Rotation:
    """Random rotations; angles kept below 179 deg so tan(theta/2) stays finite."""
    r = Rotation.random(N, random_state=np.random.default_rng(7))
    v = r.as_rotvec()
    angle = np.linalg.norm(v, axis=1, keepdims=True)
    return Rotation.from_rotvec(v * np.minimum(1.0, np.radians(179.0) / angle))


def same_rotation(q1: np.ndarray, q2: np.ndarray, atol: float = 1e-12) -> None:
    """q and -q are one rotation: compare up to sign."""
    q1 = np.asarray(q1).reshape(-1, 4)
    q2 = np.asarray(q2).reshape(-1, 4)
    sign = np.sign(np.sum(q1 * q2, axis=1, keepdims=True))
    np.testing.assert_allclose(q1, sign * q2, rtol=0, atol=atol)


def test_quat_to_rotvec_matches_scipy(rots):
    q = wxyz(rots)
    np.testing.assert_allclose(rotations.quat_to_rotvec(q), rots.as_rotvec(), atol=1e-12)
    # -q is the same rotation and must give the same rotation vector (theta in [0, pi])
    np.testing.assert_allclose(rotations.quat_to_rotvec(-q), rots.as_rotvec(), atol=1e-12)


def test_rotvec_to_quat_matches_scipy(rots):
    same_rotation(rotations.rotvec_to_quat(rots.as_rotvec()), wxyz(rots))


def test_rotvec_small_angles_and_identity():
    v = np.array([[0.0, 0.0, 0.0], [1e-14, 0.0, 0.0], [0.0, 3e-9, -2e-9], [1e-6, 2e-6, 3e-6]])
    q = rotations.rotvec_to_quat(v)
    same_rotation(q, wxyz(Rotation.from_rotvec(v)), atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(rotations.quat_to_rotvec(q), v, rtol=1e-9, atol=1e-20)


def test_er_is_tan_half_angle_times_axis(rots):
    v = rots.as_rotvec()
    theta = np.linalg.norm(v, axis=1, keepdims=True)
    er = np.tan(theta / 2) * v / theta
    q = wxyz(rots)
    np.testing.assert_allclose(rotations.quat_to_er(q), er, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(rotations.quat_to_er(-q), er, rtol=1e-10, atol=1e-12)
    same_rotation(rotations.er_to_quat(er), q, atol=1e-10)
    np.testing.assert_allclose(rotations.er_to_rotvec(er), v, atol=1e-10)
    np.testing.assert_allclose(rotations.rotvec_to_er(v), er, rtol=1e-10, atol=1e-12)


def test_conversions_keep_leading_axes(rots):
    q = wxyz(rots).reshape(4, 50, 4)
    assert rotations.quat_to_rotvec(q).shape == (4, 50, 3)
    assert rotations.quat_to_er(q).shape == (4, 50, 3)
    assert rotations.er_to_quat(rotations.quat_to_er(q)).shape == (4, 50, 4)
    assert rotations.quat_rotate(q, np.ones(3)).shape == (4, 50, 3)
    np.testing.assert_allclose(
        rotations.quat_to_rotvec(q).reshape(-1, 3), rots.as_rotvec(), atol=1e-12
    )


def test_quat_mul_is_composition(rots):
    a, b = rots[: N // 2], rots[N // 2 :]
    # scipy: (a * b).apply(x) == a.apply(b.apply(x)), i.e. b first, then a
    same_rotation(rotations.quat_mul(wxyz(a), wxyz(b)), wxyz(a * b))


def test_quat_rotate_matches_scipy(rots):
    x = np.random.default_rng(3).normal(size=(N, 3))
    np.testing.assert_allclose(rotations.quat_rotate(wxyz(rots), x), rots.apply(x), atol=1e-12)


def test_axis_angle_quat_matches_scipy():
    axis = np.array([0.0, 1.0, 0.0])
    angle = np.linspace(-np.pi / 2, np.pi / 2, 11)
    q = rotations.axis_angle_quat(axis, angle)
    same_rotation(q, wxyz(Rotation.from_rotvec(angle[:, None] * axis)))


def test_gaze_direction_signs():
    """Frame x forward, y left, z up: +r_z turns the gaze left (+y), +r_y turns it down (-z)."""
    a = np.radians(20.0)
    left = rotations.gaze_direction(rotations.rotvec_to_quat([0.0, 0.0, a]))
    np.testing.assert_allclose(left, [np.cos(a), np.sin(a), 0.0], atol=1e-12)
    down = rotations.gaze_direction(rotations.rotvec_to_quat([0.0, a, 0.0]))
    np.testing.assert_allclose(down, [np.cos(a), 0.0, -np.sin(a)], atol=1e-12)
    # torsion leaves the line of sight alone
    np.testing.assert_allclose(
        rotations.gaze_direction(rotations.rotvec_to_quat([a, 0.0, 0.0])), [1, 0, 0], atol=1e-12
    )


def test_gaze_direction_matches_scipy(rots):
    np.testing.assert_allclose(
        rotations.gaze_direction(wxyz(rots)), rots.apply([1.0, 0.0, 0.0]), atol=1e-12
    )


def test_er_angular_velocity_against_known_rotation():
    """R(t) = Rz(a t) Ry(b t) Rx(c t): head-frame omega = a z + Rz b y + Rz Ry c x (analytic).

    dr/dt of the Euler-Rodrigues vector r(t) comes from a central finite difference.
    """
    a, b, c = 1.3, -0.7, 0.4  # rad/s
    h = 1e-6

    def rotation(t):
        return (
            Rotation.from_rotvec(np.outer(t, [0, 0, a]))
            * Rotation.from_rotvec(np.outer(t, [0, b, 0]))
            * Rotation.from_rotvec(np.outer(t, [c, 0, 0]))
        )

    def er(t):
        v = rotation(t).as_rotvec()
        theta = np.linalg.norm(v, axis=1, keepdims=True)
        return np.tan(theta / 2) * v / theta

    t = np.linspace(0.1, 1.5, 15)
    r = er(t)
    r_dot = (er(t + h) - er(t - h)) / (2 * h)
    rz = Rotation.from_rotvec(np.outer(t, [0, 0, a]))
    rzy = rz * Rotation.from_rotvec(np.outer(t, [0, b, 0]))
    expected = a * np.array([0.0, 0.0, 1.0]) + rz.apply([0.0, b, 0.0]) + rzy.apply([c, 0, 0])
    np.testing.assert_allclose(rotations.er_angular_velocity(r, r_dot), expected, atol=1e-7)
    # the eye-frame velocity is a different vector here: the formula is the head-frame one
    body = rotation(t).inv().apply(expected)
    assert np.abs(rotations.er_angular_velocity(r, r_dot) - body).max() > 1e-2

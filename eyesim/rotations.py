"""Rotation conversions for eye orientations (head-fixed Listing frame).

Conventions (``docs/reference/plant.md``, ``docs/reference/human.md``):

* quaternion ``q = (cos(theta/2), sin(theta/2) n)``, scalar first, as MuJoCo stores it;
* Euler-Rodrigues vector ``r = tan(theta/2) n`` (Haustein 1989; the paper's ``r``);
* rotation vector ``v = theta n`` (axis * angle, radians; the reference simulator's).

All functions are vectorised over leading axes (``[..., 4]`` or ``[..., 3]``).
"""

from __future__ import annotations

import numpy as np

_EPS = 1e-12


def _canonical(q: np.ndarray) -> np.ndarray:
    """Return ``q`` with a non-negative scalar part (``q`` and ``-q`` are one rotation)."""
    q = np.asarray(q, dtype=float)
    if not np.any(q[..., 0] < 0):  # the usual case (an eye turns far less than 180 deg): no copy
        return q
    return np.where(q[..., :1] < 0, -q, q)


def quat_to_er(q: np.ndarray) -> np.ndarray:
    """Quaternion -> Euler-Rodrigues vector ``tan(theta/2) n = q_vec / q_w``."""
    q = _canonical(q)
    return q[..., 1:] / q[..., :1]


def er_to_quat(r: np.ndarray) -> np.ndarray:
    """Euler-Rodrigues vector -> unit quaternion ``(1, r) / sqrt(1 + |r|^2)``."""
    r = np.asarray(r, dtype=float)
    w = np.ones(r.shape[:-1] + (1,))
    q = np.concatenate([w, r], axis=-1)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Quaternion -> rotation vector ``theta n`` (radians), theta in [0, pi]."""
    q = _canonical(q)
    x, y, z = q[..., 1:2], q[..., 2:3], q[..., 3:4]
    s = np.sqrt(x * x + y * y + z * z)
    theta = 2.0 * np.arctan2(s, q[..., :1])
    # theta / sin(theta/2) -> 2 as s -> 0
    scale = np.where(s > _EPS, theta / np.maximum(s, _EPS), 2.0)
    return q[..., 1:] * scale


def rotvec_to_quat(v: np.ndarray) -> np.ndarray:
    """Rotation vector ``theta n`` -> unit quaternion."""
    v = np.asarray(v, dtype=float)
    theta = np.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * theta
    scale = np.where(theta > _EPS, np.sin(half) / np.maximum(theta, _EPS), 0.5)
    return np.concatenate([np.cos(half), v * scale], axis=-1)


def er_to_rotvec(r: np.ndarray) -> np.ndarray:
    """Euler-Rodrigues vector -> rotation vector (axis * angle, radians)."""
    return quat_to_rotvec(er_to_quat(r))


def rotvec_to_er(v: np.ndarray) -> np.ndarray:
    """Rotation vector -> Euler-Rodrigues vector."""
    return quat_to_er(rotvec_to_quat(v))


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v`` by unit quaternions ``q`` (``R(q) v``).

    ``v + 2 w (u x v) + 2 u x (u x v)`` with ``q = (w, u)``, written out per component
    (no ``np.cross``: this runs on every sample of every saccade).
    """
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    vx, vy, vz = v[..., 0], v[..., 1], v[..., 2]
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    shape = np.broadcast_shapes(q.shape[:-1], v.shape[:-1]) + (3,)
    out = np.empty(shape)
    out[..., 0] = vx + w * tx + (y * tz - z * ty)
    out[..., 1] = vy + w * ty + (z * tx - x * tz)
    out[..., 2] = vz + w * tz + (x * ty - y * tx)
    return out


def axis_angle_quat(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Quaternions of rotations by ``angle`` (rad, shape ``S``) about unit ``axis`` -> S + (4,).

    ``axis`` (3,) or broadcastable to ``S + (3,)`` (e.g. one axis per motor, (3, 3)).
    """
    half = 0.5 * np.asarray(angle, dtype=float)
    axis = np.asarray(axis, dtype=float)
    out = np.empty(half.shape + (4,))
    out[..., 0] = np.cos(half)
    np.multiply(np.sin(half)[..., None], axis, out=out[..., 1:])
    return out


def er_angular_velocity(r: np.ndarray, r_dot: np.ndarray) -> np.ndarray:
    """Head-fixed angular velocity from Euler-Rodrigues vectors (docs/reference/human.md).

    ``w = 2 (dr/dt + r x dr/dt) / (1 + |r|^2)``.
    """
    r = np.asarray(r, dtype=float)
    r_dot = np.asarray(r_dot, dtype=float)
    return 2.0 * (r_dot + np.cross(r, r_dot)) / (1.0 + np.sum(r * r, axis=-1, keepdims=True))


def gaze_direction(q: np.ndarray) -> np.ndarray:
    """Unit line of sight: the primary direction ``+x`` turned by ``q``.

    The first column of the rotation matrix of ``q = (w, x, y, z)``:
    ``(w^2 + x^2 - y^2 - z^2, 2 (x y + w z), 2 (x z - w y))``.
    """
    q = np.asarray(q, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (3,))
    out[..., 0] = w * w + x * x - y * y - z * z
    out[..., 1] = 2.0 * (x * y + w * z)
    out[..., 2] = 2.0 * (x * z - w * y)
    return out

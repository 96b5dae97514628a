"""Rotations for the companion: w-first unit quaternions, 3x3 matrices and the 3-vector helpers they use.

A quaternion q_wxyz here is the attitude body FLU -> world NWU (Hamilton, w first), and R(q) the
matching rotation matrix, so v_nwu = R(q) v_flu. The functions are frame-agnostic maths; the names
of the callers' variables carry the frames. NED/FRD never appear here: companion/mavlink/frames.py
is the only place that converts to them.

The hot paths (the impact detector per Hall frame, the SE(3) controller at 250 Hz) call these on
plain tuples, so they use `math` on scalars rather than numpy or scipy's Rotation (~0.3 ms per call
here); tests/unit/companion/test_rotation.py checks them against scipy.

The emulated autopilot keeps its own copies (sim_bridge/autopilot/qmath.py and the numba kernels):
its formulations differ in the order of operations, and its tests are bit-identical references.
"""
from __future__ import annotations

import math

import numpy as np


def quat_to_matrix(q_wxyz) -> np.ndarray:
    """Rotation matrix R (body -> world, 3x3) of a w-first quaternion (normalized on the fly)."""
    w, x, y, z = q_wxyz
    n = w * w + x * x + y * y + z * z
    s = 2.0 / n if n > 0 else 0.0
    return np.array([
        [1 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y)],
        [s * (x * y + w * z), 1 - s * (x * x + z * z), s * (y * z - w * x)],
        [s * (x * z - w * y), s * (y * z + w * x), 1 - s * (x * x + y * y)],
    ])


def matrix_to_quat(R: np.ndarray) -> tuple[float, float, float, float]:
    """w-first unit quaternion of a rotation matrix (body -> world), with w >= 0 (Shepperd's method)."""
    m00, m11, m22 = R[0, 0], R[1, 1], R[2, 2]
    tr = m00 + m11 + m22
    if tr > 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        w, x, y, z = 0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        w, x, y, z = (R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        w, x, y, z = (R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        w, x, y, z = (R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0:
        n = -n
    return (float(w / n), float(x / n), float(y / n), float(z / n))


def quat_rotate(q_wxyz, v) -> tuple[float, float, float]:
    """R(q) v: a body (FLU) vector expressed in the world (NWU) frame; q a unit quaternion."""
    w, x, y, z = (float(c) for c in q_wxyz)
    vx, vy, vz = (float(c) for c in v)
    # v' = v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z)
    cx = y * vz - z * vy
    cy = z * vx - x * vz
    cz = x * vy - y * vx
    return (vx + 2.0 * (w * cx + y * cz - z * cy),
            vy + 2.0 * (w * cy + z * cx - x * cz),
            vz + 2.0 * (w * cz + x * cy - y * cx))


def quat_rotate_inv(q_wxyz, v) -> tuple[float, float, float]:
    """R(q)^T v: a world (NWU) vector expressed in the body (FLU) frame (rotation by the conjugate)."""
    w, x, y, z = (float(c) for c in q_wxyz)
    return quat_rotate((w, -x, -y, -z), v)


def unit3(v) -> tuple[float, float, float] | None:
    """v / |v| as a float tuple (same frame as v), or None for a (near-)zero vector (|v| < 1e-12)."""
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if n < 1e-12:
        return None
    return (v[0] / n, v[1] / n, v[2] / n)


def cross3(a, b) -> np.ndarray:
    """a x b of two 3-vectors as an array (np.cross costs ~25 us per call in its general form)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def yaw_of(q_wxyz) -> float:
    """Heading of the body x axis projected on the horizontal plane, about +z up (NWU), rad."""
    R = quat_to_matrix(q_wxyz)
    return math.atan2(R[1, 0], R[0, 0])


def pitch_of(q_wxyz) -> float:
    """Pitch about body y (FLU: positive = nose down), rad, from the ZYX Euler decomposition."""
    R = quat_to_matrix(q_wxyz)
    return math.asin(max(-1.0, min(1.0, -R[2, 0])))


def tilt_of(q_wxyz) -> float:
    """Angle between body z and world z, rad (0 level, pi/2 on its side)."""
    R = quat_to_matrix(q_wxyz)
    return math.acos(max(-1.0, min(1.0, R[2, 2])))

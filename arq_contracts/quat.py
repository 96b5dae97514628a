"""Quaternion maths, once, for the companion and the simulator: plain functions over floats.

Convention: Hamilton product, w first (q_wxyz), and q rotates body vectors into the world frame
(v_world = R(q) v_body), so q = q_world_body. The functions are frame-agnostic; the callers' names
carry the frames (the project's are world NWU and body FLU; NED/FRD never appear here).

Arguments are 3- and 4-element sequences (tuples, lists, numpy arrays) read by index, results are
tuples of floats (a 3x3 array for `quat_to_matrix`). Only the standard library and numpy: the
companion's Odroid install has no numba. Every function is also valid numba nopython code (no
keyword-only arguments, no generators, constant indices), and the simulator compiles them with
numba.njit (sim_bridge/_jit_quat.py); numba compiles IEEE double operations one by one in the
order written, so the compiled and the interpreted results are identical bit for bit.

Most functions take a unit quaternion. Where a caller holds one that is only nearly unit (a MAVLink
float32 quaternion, an integrator stage) the matrix-based functions take the scale s of
R = I + s [...]: s = 2 for a unit quaternion (the default), s = rotation_scale(q) = 2 / |q|^2 gives
the rotation of q / |q| exactly, without normalizing q first.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = [
    "qmul", "qconj", "qnormalize", "qcanonical", "qrotate", "qrotate_inv", "rotation_scale", "quat_to_matrix",
    "quat_from_matrix", "dcm_z", "q_from_two_vectors", "q_from_euler", "euler_of", "yaw_of", "pitch_of", "tilt_of",
    "quat_derivative",
]


def qmul(a: Sequence[float], b: Sequence[float]) -> tuple[float, float, float, float]:
    """Hamilton product a * b (apply b, then a)."""
    aw, ax, ay, az = a[0], a[1], a[2], a[3]
    bw, bx, by, bz = b[0], b[1], b[2], b[3]
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def qconj(q: Sequence[float]) -> tuple[float, float, float, float]:
    """The conjugate: the inverse rotation of a unit quaternion."""
    return (q[0], -q[1], -q[2], -q[3])


def qnormalize(q: Sequence[float]) -> tuple[float, float, float, float]:
    """q / |q|; the identity for a zero (or non-finite-norm NaN) quaternion."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if not n > 0.0:
        return (1.0, 0.0, 0.0, 0.0)
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def qcanonical(q: Sequence[float]) -> tuple[float, float, float, float]:
    """The same rotation with w >= 0 (the short way round)."""
    if q[0] >= 0.0:
        return (q[0], q[1], q[2], q[3])
    return (-q[0], -q[1], -q[2], -q[3])


def qrotate(q: Sequence[float], v: Sequence[float]) -> tuple[float, float, float]:
    """R(q) v for a unit quaternion: v + w t + u x t with u = (x, y, z), t = 2 u x v."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    vx, vy, vz = v[0], v[1], v[2]
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (
        vx + w * tx + (y * tz - z * ty),
        vy + w * ty + (z * tx - x * tz),
        vz + w * tz + (x * ty - y * tx),
    )


def qrotate_inv(q: Sequence[float], v: Sequence[float]) -> tuple[float, float, float]:
    """R(q)^T v (rotation by the conjugate): a world vector in the body frame."""
    return qrotate(qconj(q), v)


def rotation_scale(q: Sequence[float]) -> float:
    """2 / |q|^2: the s for which quat_to_matrix(q, s) is the rotation of q / |q| (0 for q = 0)."""
    n = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]
    return 2.0 / n if n > 0.0 else 0.0


def quat_to_matrix(q: Sequence[float], s: float = 2.0) -> np.ndarray:
    """Rotation matrix R (3x3, body -> world): R = I + s [...] (s: see the module docstring)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    R = np.empty((3, 3))
    R[0, 0] = 1.0 - s * (y * y + z * z)
    R[0, 1] = s * (x * y - w * z)
    R[0, 2] = s * (x * z + w * y)
    R[1, 0] = s * (x * y + w * z)
    R[1, 1] = 1.0 - s * (x * x + z * z)
    R[1, 2] = s * (y * z - w * x)
    R[2, 0] = s * (x * z - w * y)
    R[2, 1] = s * (y * z + w * x)
    R[2, 2] = 1.0 - s * (x * x + y * y)
    return R


def quat_from_matrix(R: Sequence[Sequence[float]] | np.ndarray) -> tuple[float, float, float, float]:
    """The unit quaternion (w >= 0) of a rotation matrix R[row][col] (Shepperd's method: the largest of
    w, x, y, z is computed from the diagonal, the others from the off-diagonal sums and differences)."""
    r00, r01, r02 = R[0][0], R[0][1], R[0][2]
    r10, r11, r12 = R[1][0], R[1][1], R[1][2]
    r20, r21, r22 = R[2][0], R[2][1], R[2][2]
    tr = r00 + r11 + r22
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        w, x, y, z = 0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s
    elif r00 > r11 and r00 > r22:
        s = 2.0 * math.sqrt(1.0 + r00 - r11 - r22)
        w, x, y, z = (r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s
    elif r11 > r22:
        s = 2.0 * math.sqrt(1.0 + r11 - r00 - r22)
        w, x, y, z = (r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s
    else:
        s = 2.0 * math.sqrt(1.0 + r22 - r00 - r11)
        w, x, y, z = (r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s
    return qcanonical(qnormalize((float(w), float(x), float(y), float(z))))


def dcm_z(q: Sequence[float]) -> tuple[float, float, float]:
    """Third column of R(q) for a unit quaternion: the body z axis in the world frame."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return (2.0 * (w * y + x * z), 2.0 * (y * z - w * x), w * w - x * x - y * y + z * z)


def q_from_two_vectors(src: Sequence[float], dst: Sequence[float]) -> tuple[float, float, float, float]:
    """Shortest rotation taking unit vector src onto unit vector dst (antiparallel: 180 deg about an
    axis perpendicular to src)."""
    cx = src[1] * dst[2] - src[2] * dst[1]
    cy = src[2] * dst[0] - src[0] * dst[2]
    cz = src[0] * dst[1] - src[1] * dst[0]
    d = src[0] * dst[0] + src[1] * dst[1] + src[2] * dst[2]
    if d < -1.0 + 1e-9:
        if abs(src[0]) < 0.9:
            a0, a1, a2 = 0.0, -src[2], src[1]
        else:
            a0, a1, a2 = -src[1], src[0], 0.0
        n = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        return (0.0, a0 / n, a1 / n, a2 / n)
    return qnormalize((1.0 + d, cx, cy, cz))


def q_from_euler(roll_rad: float, pitch_rad: float, yaw_rad: float) -> tuple[float, float, float, float]:
    """ZYX Euler angles (yaw about z, then pitch about the new y, then roll about x) -> quaternion."""
    cr, sr = math.cos(0.5 * roll_rad), math.sin(0.5 * roll_rad)
    cp, sp = math.cos(0.5 * pitch_rad), math.sin(0.5 * pitch_rad)
    cy, sy = math.cos(0.5 * yaw_rad), math.sin(0.5 * yaw_rad)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def euler_of(q: Sequence[float], s: float = 2.0) -> tuple[float, float, float]:
    """ZYX Euler angles (roll, pitch, yaw) [rad] of R = quat_to_matrix(q, s); pitch clamped at +-90 deg."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    roll = math.atan2(s * (w * x + y * z), 1.0 - s * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, s * (w * y - z * x))))
    yaw = math.atan2(s * (w * z + x * y), 1.0 - s * (y * y + z * z))
    return (roll, pitch, yaw)


def yaw_of(q: Sequence[float], s: float = 2.0) -> float:
    """Heading [rad] of the body x axis about the world z axis (ZYX yaw): atan2(R[1,0], R[0,0])."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return math.atan2(s * (x * y + w * z), 1.0 - s * (y * y + z * z))


def pitch_of(q: Sequence[float], s: float = 2.0) -> float:
    """ZYX pitch [rad] about the body y axis: asin(-R[2,0]) (FLU / NWU: positive is nose down)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return math.asin(max(-1.0, min(1.0, s * (w * y - z * x))))


def tilt_of(q: Sequence[float], s: float = 2.0) -> float:
    """Angle [rad] between the body z axis and the world z axis: acos(R[2,2]) (0 level, pi/2 on its side)."""
    x, y = q[1], q[2]
    return math.acos(max(-1.0, min(1.0, 1.0 - s * (x * x + y * y))))


def quat_derivative(q: Sequence[float], omega_body: Sequence[float]) -> tuple[float, float, float, float]:
    """dq/dt = 1/2 q * (0, omega) for the body angular velocity omega_body [rad/s]."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    a, b, c = omega_body[0], omega_body[1], omega_body[2]
    return (0.5 * (-x * a - y * b - z * c),
            0.5 * (w * a + y * c - z * b),
            0.5 * (w * b + z * a - x * c),
            0.5 * (w * c + x * b - y * a))

"""Rotations for the companion: the shared quaternion maths (arq_contracts.quat) under the names the
companion calls, and the 3-vector helpers they use.

A quaternion q_wxyz here is the attitude body FLU -> world NWU (Hamilton, w first), and R(q) the
matching rotation matrix, so v_nwu = R(q) v_flu. The functions are frame-agnostic maths; the names
of the callers' variables carry the frames. NED/FRD never appear here: companion/mavlink/frames.py
is the only place that converts to them.

The quaternions the companion gets are float32 from MAVLink, unit only to ~1e-7: the matrix and
angle functions here act on q / |q| (arq_contracts.quat's rotation_scale), `quat_rotate` assumes a
unit quaternion. The hot paths (the impact detector per Hall frame, the SE(3) controller at 250 Hz)
call these on plain tuples, so they are `math` on scalars rather than numpy or scipy's Rotation
(~0.3 ms per call here); tests/unit/companion/test_rotation.py checks them against scipy.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from arq_contracts import quat as _q


def quat_to_matrix(q_wxyz: Sequence[float]) -> np.ndarray:
    """Rotation matrix R (body -> world, 3x3) of a w-first quaternion (normalized on the fly)."""
    return _q.quat_to_matrix(q_wxyz, _q.rotation_scale(q_wxyz))


def matrix_to_quat(R: np.ndarray) -> tuple[float, float, float, float]:
    """w-first unit quaternion of a rotation matrix (body -> world), with w >= 0 (Shepperd's method)."""
    return _q.quat_from_matrix(R)


def quat_rotate(q_wxyz: Sequence[float], v: Sequence[float]) -> tuple[float, float, float]:
    """R(q) v: a body (FLU) vector expressed in the world (NWU) frame; q a unit quaternion."""
    return _q.qrotate(q_wxyz, v)


def quat_rotate_inv(q_wxyz: Sequence[float], v: Sequence[float]) -> tuple[float, float, float]:
    """R(q)^T v: a world (NWU) vector expressed in the body (FLU) frame (rotation by the conjugate)."""
    return _q.qrotate_inv(q_wxyz, v)


def unit3(v: Sequence[float]) -> tuple[float, float, float] | None:
    """v / |v| as a float tuple (same frame as v), or None for a (near-)zero vector (|v| < 1e-12)."""
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if n < 1e-12:
        return None
    return (v[0] / n, v[1] / n, v[2] / n)


def cross3(a: Sequence[float], b: Sequence[float]) -> tuple[float, float, float]:
    """a x b of two 3-vectors as a tuple (np.cross costs ~25 us per call in its general form)."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def yaw_of(q_wxyz: Sequence[float]) -> float:
    """Heading of the body x axis projected on the horizontal plane, about +z up (NWU), rad."""
    return _q.yaw_of(q_wxyz, _q.rotation_scale(q_wxyz))


def pitch_of(q_wxyz: Sequence[float]) -> float:
    """Pitch about body y (FLU: positive = nose down), rad, from the ZYX Euler decomposition."""
    return _q.pitch_of(q_wxyz, _q.rotation_scale(q_wxyz))


def tilt_of(q_wxyz: Sequence[float]) -> float:
    """Angle between body z and world z, rad (0 level, pi/2 on its side)."""
    return _q.tilt_of(q_wxyz, _q.rotation_scale(q_wxyz))

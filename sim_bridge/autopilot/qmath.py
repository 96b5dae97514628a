"""Small-vector maths on plain float tuples for the emulated autopilot: 3-vector helpers, and the
shared quaternion functions (arq_contracts.quat, w-first, q rotates body vectors into the parent frame).

The autopilot runs thousands of times per simulated second; numpy's per-call overhead on 3-element
arrays dominates there, so the hot path uses tuples and `math`. Frames are the caller's: every
function here is frame-agnostic.
"""
from __future__ import annotations

import math

from arq_contracts.quat import (  # noqa: F401  (re-exported: the autopilot's modules call them as qm.*)
    dcm_z, euler_of, q_from_euler, q_from_two_vectors, qcanonical, qconj, qmul, qnormalize, qrotate, qrotate_inv,
    quat_from_matrix, yaw_of,
)

Vec = tuple[float, float, float]
Q = tuple[float, float, float, float]


def add(a: Vec, b: Vec) -> Vec:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def sub(a: Vec, b: Vec) -> Vec:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def scale(a: Vec, k: float) -> Vec:
    return (a[0] * k, a[1] * k, a[2] * k)


def cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def norm(a: Vec) -> float:
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x

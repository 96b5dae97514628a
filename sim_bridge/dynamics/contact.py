"""Cage-wall contact (Section III-C, generalized to any planes and several cages at once).

Geometry: each cage is a ring of radius r0 in the body x-y plane, centred on the motor at
c_j = p + l_j R e_j. Against a plane with unit normal n (pointing into the obstacle) the ring's
deepest point is c_j + r0 P n / |P n|, with P = I - z_b z_b^T the projection onto the ring plane
(z_b = R e_z). A ring parallel to the plane (a level robot on a floor) is degenerate: every point is
equally deep. We regularize the direction, u = P n / sqrt(|P n|^2 + eps^2): for tilts well above eps
(rad) it is the exact extreme point; for a ring lying flat the point moves continuously to the ring
centre, which is where the resultant of a flat ring's distributed load sits. The penetration is
taken at that same point, so force, point and depth stay consistent and continuous.

Force (Hunt-Crossley): d = n.p_c - offset, d_dot = n.v_c (> 0 while compressing), with v_c the
velocity of the cage's material point at p_c; f_n = max(0, k_c d^n (1 + 1.5 c_a d_dot)), i.e.
b_c = 1.5 c_a k_c, never pulling. Friction: Coulomb mu f_n against the tangential velocity,
regularized as -mu f_n v_t / sqrt(|v_t|^2 + v_eps^2) (smooth, no stick state).

All functions here are pure and jitted; the force on the robot is -f_n n + friction.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

# Indices into the packed parameter vector (params.pack_params).
P_MB, P_MA, P_I0, P_L, P_R0, P_CTAU, P_KL, P_BL, P_G, P_EPS, P_VEPS = 0, 1, 2, 11, 12, 13, 14, 15, 16, 17, 18

ARM_DIRS = np.array(
    [[np.sqrt(0.5), np.sqrt(0.5), 0.0], [np.sqrt(0.5), -np.sqrt(0.5), 0.0],
     [-np.sqrt(0.5), -np.sqrt(0.5), 0.0], [-np.sqrt(0.5), np.sqrt(0.5), 0.0]]
)
#: Sign of each rotor's yaw reaction in eq. (2)/(10): -c, +c, -c, +c.
YAW_SIGNS = np.array([-1.0, 1.0, -1.0, 1.0])


@dataclass(frozen=True)
class Contact:
    """Ground truth of one cage touching one wall.

    `force_nwu_N` is the total force the wall exerts on the robot at `point_nwu_m` (normal + friction);
    `normal_force_N` its normal magnitude (>= 0); `penetration_m` > 0.
    """

    wall_index: int
    arm: int  # 1..4
    penetration_m: float
    point_nwu_m: np.ndarray
    normal_force_N: float
    force_nwu_N: np.ndarray


@njit(cache=True, fastmath=False)
def quat_to_rot(q):
    """Rotation matrix (body -> world) of a unit quaternion q = (w, x, y, z)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    R = np.empty((3, 3))
    R[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    R[0, 1] = 2.0 * (x * y - w * z)
    R[0, 2] = 2.0 * (x * z + w * y)
    R[1, 0] = 2.0 * (x * y + w * z)
    R[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    R[1, 2] = 2.0 * (y * z - w * x)
    R[2, 0] = 2.0 * (x * z - w * y)
    R[2, 1] = 2.0 * (y * z + w * x)
    R[2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return R


@njit(cache=True)
def cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@njit(cache=True)
def cage_contact(pos, vel, R, omega_b, l_j, ldot_j, e_j, r0, eps, veps, wall):
    """Contact of one cage with one wall.

    Returns (penetration d [m], f_n [N], force on robot (world) [N], contact point (world) [m],
    lever from the body origin in body frame [m]). d <= 0 means no contact (forces zero).
    """
    n = wall[0:3]
    zb = R[:, 2]
    centre = pos + l_j * (R @ e_j)
    pn = n - zb * (zb[0] * n[0] + zb[1] * n[1] + zb[2] * n[2])
    s = np.sqrt(pn[0] * pn[0] + pn[1] * pn[1] + pn[2] * pn[2] + eps * eps)
    point = centre + (r0 / s) * pn
    d = n[0] * point[0] + n[1] * point[1] + n[2] * point[2] - wall[3]
    lever_w = point - pos
    lever_b = R.T @ lever_w
    force = np.zeros(3)
    fn = 0.0
    if d > 0.0:
        # Material velocity of the cage point: body motion plus the arm's slide along e_j.
        vc = vel + R @ (ldot_j * e_j + cross(omega_b, lever_b))
        ddot = n[0] * vc[0] + n[1] * vc[1] + n[2] * vc[2]
        fn = wall[4] * d ** wall[7] * (1.0 + 1.5 * wall[5] * ddot)
        if fn < 0.0:
            fn = 0.0
        vt = vc - ddot * n
        vt2 = vt[0] * vt[0] + vt[1] * vt[1] + vt[2] * vt[2]
        force = -fn * n - (wall[6] * fn / np.sqrt(vt2 + veps * veps)) * vt
    return d, fn, force, point, lever_b


@njit(cache=True)
def contact_potential(d, wall):
    """Elastic energy stored in the wall at penetration d [J]: k_c d^(n+1) / (n+1)."""
    if d <= 0.0:
        return 0.0
    return wall[4] * d ** (wall[7] + 1.0) / (wall[7] + 1.0)

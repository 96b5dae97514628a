"""External loads on the robot (rotor thrust and yaw reaction, cage contact), shared by both models.

State layout (both models, flat float64 vector of 21, see integrate.py):
  x[0:3] p (world NWU, m), x[3:6] v (world, m/s), x[6:10] q_wxyz (body FLU -> world),
  x[10:13] omega (body FLU, rad/s), x[13:17] arm lengths l_j (m), x[17:21] arm rates (m/s).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from sim_bridge.dynamics.contact import (
    ARM_DIRS, P_CTAU, P_EPS, P_R0, P_VEPS, YAW_SIGNS, cage_contact, cross, quat_to_rot,
)


@njit(cache=True)
def external_loads(x, u, P, W, R):
    """Loads other than gravity and the arm springs.

    Returns (F world [N], tau about the body origin in body frame [N m], Q_arm [N] = force on each
    arm along its e_j). Thrust f_j acts along body z at the motor l_j e_j, and its yaw reaction
    c_tau*sign_j*f_j about body z: together exactly eq. (10) (eq. (2) when l_j = L).
    """
    pos = x[0:3]
    vel = x[3:6]
    om = x[10:13]
    F = np.zeros(3)
    tau = np.zeros(3)
    Q = np.zeros(4)
    zb = R[:, 2]
    for j in range(4):
        e = ARM_DIRS[j]
        lj = x[13 + j]
        fj = u[j]
        F += fj * zb
        # (l_j e_j) x (0, 0, f_j) in body frame, plus the rotor's reaction moment.
        tau[0] += lj * e[1] * fj
        tau[1] -= lj * e[0] * fj
        tau[2] += P[P_CTAU] * YAW_SIGNS[j] * fj
        for w in range(W.shape[0]):
            d, fn, fw, point, lever_b = cage_contact(
                pos, vel, R, om, lj, x[17 + j], e, P[P_R0], P[P_EPS], P[P_VEPS], W[w]
            )
            if d > 0.0:
                F += fw
                fb = R.T @ fw
                tau += cross(lever_b, fb)
                Q[j] += e[0] * fb[0] + e[1] * fb[1] + e[2] * fb[2]
    return F, tau, Q


@njit(cache=True)
def quat_derivative(q, om):
    """dq/dt = 1/2 q (x) (0, omega_body), w-first."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    a, b, c = om[0], om[1], om[2]
    return 0.5 * np.array([-x * a - y * b - z * c, w * a + y * c - z * b, w * b + z * a - x * c, w * c + x * b - y * a])

"""Rigid robot: Newton-Euler, eq. (1)-(2), one body of total mass m and inertia I (Table I form).

Arms stay at x[13:17] = L (rates 0); thrust torques follow eq. (2) through loads.external_loads.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from sim_bridge.dynamics.contact import ARM_DIRS, P_G, P_I0, P_L, P_MA, P_MB, cross, quat_to_rot
from sim_bridge.dynamics.loads import external_loads, quat_derivative


@njit(cache=True)
def total_inertia(P):
    """I = I_0 + sum_j m_a L^2 (I - e_j e_j^T), body frame, arms at full length."""
    I = P[P_I0:P_I0 + 9].reshape((3, 3)).copy()
    L = P[P_L]
    for j in range(4):
        e = ARM_DIRS[j]
        for r in range(3):
            for c in range(3):
                I[r, c] += P[P_MA] * L * L * ((1.0 if r == c else 0.0) - e[r] * e[c])
    return I


@njit(cache=True)
def deriv_rigid(x, u, P, W):
    """dx/dt of the rigid robot: m dv/dt = f_T R e_z - m g e_z + F_c; I dw/dt + w x I w = tau."""
    q = x[6:10]
    R = quat_to_rot(q)
    om = x[10:13]
    m = P[P_MB] + 4.0 * P[P_MA]
    I = total_inertia(P)
    F, tau, _ = external_loads(x, u, P, W, R)
    dx = np.zeros(21)
    dx[0:3] = x[3:6]
    dx[3:6] = F / m
    dx[5] -= P[P_G]
    dx[6:10] = quat_derivative(q, om)
    dx[10:13] = np.linalg.solve(I, tau - cross(om, I @ om))
    return dx

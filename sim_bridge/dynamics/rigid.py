"""Rigid robot: Newton-Euler, eq. (1)-(2), one body of total mass m and inertia I (Table I form).

Arms stay at x[13:17] = L (rates 0); thrust torques follow eq. (2) through loads.external_loads.
"""
from __future__ import annotations

import numpy as np
from sim_bridge._jit import kernel
from sim_bridge._jit_quat import quat_to_matrix

from sim_bridge.dynamics.contact import P_G, P_IINV, P_ITOT, P_MA, P_MB
from sim_bridge.dynamics.loads import external_loads, quat_derivative_into


@kernel
def deriv_rigid(x, u, P, W):
    """dx/dt of the rigid robot: m dv/dt = f_T R e_z - m g e_z + F_c; I dw/dt + w x I w = tau."""
    q = x[6:10]
    R = quat_to_matrix(q)
    om = x[10:13]
    m = P[P_MB] + 4.0 * P[P_MA]
    F = np.zeros(3)
    tau = np.zeros(3)
    Q = np.zeros(4)
    external_loads(x, u, P, W, R, F, tau, Q)
    I = P[P_ITOT:P_ITOT + 9]
    Ii = P[P_IINV:P_IINV + 9]
    h0 = I[0] * om[0] + I[1] * om[1] + I[2] * om[2]
    h1 = I[3] * om[0] + I[4] * om[1] + I[5] * om[2]
    h2 = I[6] * om[0] + I[7] * om[1] + I[8] * om[2]
    r0 = tau[0] - (om[1] * h2 - om[2] * h1)
    r1 = tau[1] - (om[2] * h0 - om[0] * h2)
    r2 = tau[2] - (om[0] * h1 - om[1] * h0)
    dx = np.zeros(21)
    dx[0:3] = x[3:6]
    dx[3] = F[0] / m
    dx[4] = F[1] / m
    dx[5] = F[2] / m - P[P_G]
    quat_derivative_into(q, om, dx[6:10])
    dx[10] = Ii[0] * r0 + Ii[1] * r1 + Ii[2] * r2
    dx[11] = Ii[3] * r0 + Ii[4] * r1 + Ii[5] * r2
    dx[12] = Ii[6] * r0 + Ii[7] * r1 + Ii[8] * r2
    return dx

"""External loads on the robot (rotor thrust and yaw reaction, cage contact), shared by both models.

State layout (both models): sim_bridge/dynamics/state.py. The compiled kernels index it with
literals: x[0:3] p, x[3:6] v, x[6:10] q_wxyz, x[10:13] omega, x[13:17] l_j, x[17:21] dl_j/dt.
"""
from __future__ import annotations

import numpy as np
from sim_bridge._jit import kernel
from sim_bridge._jit_quat import quat_derivative

from sim_bridge.dynamics.contact import ARM_DIRS, P_CPOINT, P_CTAU, P_EPS, P_R0, P_VEPS, YAW_SIGNS, cage_contact_at


@kernel(inline="always")
def external_loads(x, u, P, W, R, F, tau, Q):
    """Add the loads other than gravity and arm springs into F, tau, Q (zeroed by the caller).

    F world [N]; tau about the body origin, body frame [N m]; Q[j] [N] the force on arm j along e_j.
    Thrust f_j acts along body z at the motor l_j e_j, its yaw reaction c_tau*sign_j*f_j about body z:
    together exactly eq. (10) (eq. (2) when l_j = L). Contact forces act at the cage points.
    """
    pos = x[0:3]
    vel = x[3:6]
    om = x[10:13]
    ctau = P[P_CTAU]
    cpoint = P[P_CPOINT]
    for j in range(4):
        e = ARM_DIRS[j]
        lj = x[13 + j]
        fj = u[j]
        F[0] += fj * R[0, 2]
        F[1] += fj * R[1, 2]
        F[2] += fj * R[2, 2]
        # (l_j e_j) x (0, 0, f_j), plus the rotor's reaction moment.
        tau[0] += lj * e[1] * fj
        tau[1] -= lj * e[0] * fj
        tau[2] += ctau * YAW_SIGNS[j] * fj
        for w in range(W.shape[0]):
            d, fn, f0, f1, f2, _, _, _, r0, r1, r2 = cage_contact_at(pos, vel, R, om, lj, x[17 + j], e, P[P_R0],
                                                                      P[P_EPS], P[P_VEPS], W[w], cpoint)
            if d > 0.0:
                F[0] += f0
                F[1] += f1
                F[2] += f2
                b0 = R[0, 0] * f0 + R[1, 0] * f1 + R[2, 0] * f2
                b1 = R[0, 1] * f0 + R[1, 1] * f1 + R[2, 1] * f2
                b2 = R[0, 2] * f0 + R[1, 2] * f1 + R[2, 2] * f2
                tau[0] += r1 * b2 - r2 * b1
                tau[1] += r2 * b0 - r0 * b2
                tau[2] += r0 * b1 - r1 * b0
                Q[j] += e[0] * b0 + e[1] * b1 + e[2] * b2


@kernel(inline="always")
def quat_derivative_into(q, om, out):
    """out[0:4] = dq/dt = 1/2 q (x) (0, omega_body), w-first (arq_contracts.quat.quat_derivative)."""
    d = quat_derivative(q, om)
    out[0] = d[0]
    out[1] = d[1]
    out[2] = d[2]
    out[3] = d[3]


@kernel(inline="always")
def solve_spd_inplace(A, b, n):
    """Solve A y = b for a symmetric positive definite n x n A; A becomes its Cholesky factor, b y."""
    for i in range(n):
        for j in range(i + 1):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            if i == j:
                A[i, i] = np.sqrt(s)
            else:
                A[i, j] = s / A[j, j]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= A[i, k] * b[k]
        b[i] = s / A[i, i]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for k in range(i + 1, n):
            s -= A[k, i] * b[k]
        b[i] = s / A[i, i]


@kernel(inline="always")
def solve_spd(A, b, n):
    """Solve A y = b for a symmetric positive definite n x n A (Cholesky, in place on copies)."""
    Lm = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = A[i, j]
            for k in range(j):
                s -= Lm[i, k] * Lm[j, k]
            if i == j:
                Lm[i, i] = np.sqrt(s)
            else:
                Lm[i, j] = s / Lm[j, j]
    y = np.empty(n)
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= Lm[i, k] * y[k]
        y[i] = s / Lm[i, i]
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= Lm[k, i] * y[k]
        y[i] = s / Lm[i, i]
    return y

"""Compliant robot: the Euler-Lagrange model of Section III-B (eq. 3-12), written on SE(3) x R^4.

Coordinates: p (world), R (body -> world, stored as a unit quaternion), arm lengths l_j; velocities
v = dp/dt (world), omega (body), dl_j/dt. The Lagrangian is eq. (4)-(7) unchanged:
  T = 1/2 m_b |v|^2 + 1/2 m_a sum_j |v + R(ldot_j e_j + l_j omega x e_j)|^2 + 1/2 omega^T I_0 omega
  U = m_b g z + m_a g sum_j z_j + 1/2 k_l sum_j (L - l_j)^2
with I_0 the main body's inertia (arms' own rotation included); the arms' point masses make the total
inertia I(l) = I_0 + sum_j m_a l_j^2 (I - e_j e_j^T) depend on l. Using omega instead of Euler-angle
rates (Euler-Poincare / Boltzmann-Hamel form) gives the same dynamics without the 90 deg pitch
singularity. The resulting equations, with a_b = R^T dv/dt (docs/model.md derives them):
  m a_b + m_a sum_j (lddot_j e_j - l_j e_j^ domega) = R^T F + m g_b - m_a sum_j (2 ldot_j w x e_j + l_j w x (w x e_j))
  m_a sum_j l_j e_j^ a_b + I(l) domega = tau + m_a sum_j l_j e_j x g_b - w x I(l) w - 2 m_a sum_j l_j ldot_j (w - e_j (e_j.w))
  m_a e_j.a_b + m_a lddot_j = Q_j + m_a e_j.g_b - k_l (l_j - L) - b_l ldot_j + m_a l_j |w x e_j|^2
a symmetric positive definite 10x10 system M(l) [a_b, domega, lddot] = rhs. b_l enters through the
Rayleigh function of eq. (11); thrust and contact through their power (eq. 9, 12).
"""
from __future__ import annotations

import numpy as np
from sim_bridge._jit import kernel
from sim_bridge._jit_quat import quat_to_matrix

from sim_bridge.dynamics.contact import ARM_DIRS, P_BL, P_G, P_I0, P_KL, P_L, P_MA, P_MB, cross
from sim_bridge.dynamics.loads import external_loads, quat_derivative_into, solve_spd_inplace


@kernel
def mass_matrix(x, P):
    """M(l) of the system above (10x10), unknowns [a_b (3), domega (3), lddot (4)] (for tests/docs)."""
    ma = P[P_MA]
    m = P[P_MB] + 4.0 * ma
    M = np.zeros((10, 10))
    I = P[P_I0:P_I0 + 9].reshape((3, 3))
    for r in range(3):
        M[r, r] = m
        for c in range(3):
            M[3 + r, 3 + c] = I[r, c]
    for j in range(4):
        e = ARM_DIRS[j]
        lj = x[13 + j]
        h = np.array([[0.0, -e[2], e[1]], [e[2], 0.0, -e[0]], [-e[1], e[0], 0.0]]) * (ma * lj)
        for r in range(3):
            for c in range(3):
                M[r, 3 + c] -= h[r, c]
                M[3 + r, c] += h[r, c]
                M[3 + r, 3 + c] += ma * lj * lj * ((1.0 if r == c else 0.0) - e[r] * e[c])
            M[r, 6 + j] = ma * e[r]
            M[6 + j, r] = ma * e[r]
        M[6 + j, 6 + j] = ma
    return M


@kernel
def deriv_compliant(x, u, P, W, locked):
    """dx/dt of the compliant robot; `locked` holds every arm at its current length (rates 0).

    The arm rows of M are m_a (e_j^T, 0, 1): eliminating lddot_j = rhs_j / m_a - e_j.a_b leaves a
    symmetric positive definite 6x6 system in (a_b, domega), solved by Cholesky.
    """
    q = x[6:10]
    R = quat_to_matrix(q)
    om = x[10:13]
    w0, w1, w2 = om[0], om[1], om[2]
    ma = P[P_MA]
    m = P[P_MB] + 4.0 * ma
    L = P[P_L]
    g = P[P_G]
    # Gravity in the body frame: R^T (0, 0, -g).
    gb0, gb1, gb2 = -g * R[2, 0], -g * R[2, 1], -g * R[2, 2]
    work = np.zeros(20)  # one allocation: F (3), tau (3), Q (4), b (6), unused (4)
    F = work[0:3]
    tau = work[3:6]
    Q = work[6:10]
    b = work[10:16]
    external_loads(x, u, P, W, R, F, tau, Q)
    A = np.zeros((6, 6))
    I0 = P[P_I0:P_I0 + 9]
    for r in range(3):
        A[r, r] = m
        for c in range(3):
            A[3 + r, 3 + c] = I0[3 * r + c]
    # Body-frame translational right-hand side: R^T F + m g_b.
    b[0] = R[0, 0] * F[0] + R[1, 0] * F[1] + R[2, 0] * F[2] + m * gb0
    b[1] = R[0, 1] * F[0] + R[1, 1] * F[1] + R[2, 1] * F[2] + m * gb1
    b[2] = R[0, 2] * F[0] + R[1, 2] * F[1] + R[2, 2] * F[2] + m * gb2
    b[3], b[4], b[5] = tau[0], tau[1], tau[2]
    rarm = work[16:20]
    for j in range(4):
        e = ARM_DIRS[j]
        e0, e1, e2 = e[0], e[1], e[2]
        lj = x[13 + j]
        ld = x[17 + j]
        mal = ma * lj
        # Inertia of the arm point mass about the origin, and the coupling m_a l_j hat(e_j).
        A[3, 3] += mal * lj * (1.0 - e0 * e0)
        A[3, 4] -= mal * lj * e0 * e1
        A[3, 5] -= mal * lj * e0 * e2
        A[4, 3] -= mal * lj * e1 * e0
        A[4, 4] += mal * lj * (1.0 - e1 * e1)
        A[4, 5] -= mal * lj * e1 * e2
        A[5, 3] -= mal * lj * e2 * e0
        A[5, 4] -= mal * lj * e2 * e1
        A[5, 5] += mal * lj * (1.0 - e2 * e2)
        # hat(e) = [[0,-e2,e1],[e2,0,-e0],[-e1,e0,0]]; A[0:3,3:6] -= mal*hat, A[3:6,0:3] += mal*hat.
        A[0, 4] += mal * e2
        A[0, 5] -= mal * e1
        A[1, 3] -= mal * e2
        A[1, 5] += mal * e0
        A[2, 3] += mal * e1
        A[2, 4] -= mal * e0
        A[4, 0] += mal * e2
        A[5, 0] -= mal * e1
        A[3, 1] -= mal * e2
        A[5, 1] += mal * e0
        A[3, 2] += mal * e1
        A[4, 2] -= mal * e0
        # w x e, w x (w x e) and e.w
        c0, c1, c2 = w1 * e2 - w2 * e1, w2 * e0 - w0 * e2, w0 * e1 - w1 * e0
        cc0, cc1, cc2 = w1 * c2 - w2 * c1, w2 * c0 - w0 * c2, w0 * c1 - w1 * c0
        ew = e0 * w0 + e1 * w1 + e2 * w2
        b[0] -= ma * (2.0 * ld * c0 + lj * cc0)
        b[1] -= ma * (2.0 * ld * c1 + lj * cc1)
        b[2] -= ma * (2.0 * ld * c2 + lj * cc2)
        # Gravity moment of the arm mass and the Coriolis term of the changing inertia.
        b[3] += mal * (e1 * gb2 - e2 * gb1) - 2.0 * mal * ld * (w0 - e0 * ew)
        b[4] += mal * (e2 * gb0 - e0 * gb2) - 2.0 * mal * ld * (w1 - e1 * ew)
        b[5] += mal * (e0 * gb1 - e1 * gb0) - 2.0 * mal * ld * (w2 - e2 * ew)
        rarm[j] = (Q[j] + ma * (e0 * gb0 + e1 * gb1 + e2 * gb2) - P[P_KL] * (lj - L) - P[P_BL] * ld
                   + mal * (c0 * c0 + c1 * c1 + c2 * c2))
    # Gyroscopic term -w x I(l) w with I(l) = A[3:6, 3:6].
    h0 = A[3, 3] * w0 + A[3, 4] * w1 + A[3, 5] * w2
    h1 = A[4, 3] * w0 + A[4, 4] * w1 + A[4, 5] * w2
    h2 = A[5, 3] * w0 + A[5, 4] * w1 + A[5, 5] * w2
    b[3] -= w1 * h2 - w2 * h1
    b[4] -= w2 * h0 - w0 * h2
    b[5] -= w0 * h1 - w1 * h0
    dx = np.zeros(21)
    if not locked:
        # Schur complement of the arm block.
        for j in range(4):
            e = ARM_DIRS[j]
            for r in range(3):
                b[r] -= e[r] * rarm[j]
                for c in range(3):
                    A[r, c] -= ma * e[r] * e[c]
    solve_spd_inplace(A, b, 6)
    y = b
    if not locked:
        for j in range(4):
            e = ARM_DIRS[j]
            dx[13 + j] = x[17 + j]
            dx[17 + j] = rarm[j] / ma - (e[0] * y[0] + e[1] * y[1] + e[2] * y[2])
    dx[0:3] = x[3:6]
    dx[3] = R[0, 0] * y[0] + R[0, 1] * y[1] + R[0, 2] * y[2]
    dx[4] = R[1, 0] * y[0] + R[1, 1] * y[1] + R[1, 2] * y[2]
    dx[5] = R[2, 0] * y[0] + R[2, 1] * y[1] + R[2, 2] * y[2]
    quat_derivative_into(q, om, dx[6:10])
    dx[10], dx[11], dx[12] = y[3], y[4], y[5]
    return dx


@kernel
def energy_compliant(x, P):
    """Kinetic + gravitational + spring energy [J] (T + U of eq. 5, 7), contact energy excluded."""
    q = x[6:10]
    R = quat_to_matrix(q)
    om = x[10:13]
    v = x[3:6]
    ma = P[P_MA]
    I0 = P[P_I0:P_I0 + 9].reshape((3, 3))
    g = P[P_G]
    T = 0.5 * P[P_MB] * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) + 0.5 * (om @ (I0 @ om))
    U = P[P_MB] * g * x[2]
    for j in range(4):
        e = ARM_DIRS[j]
        lj = x[13 + j]
        vj = v + R @ (x[17 + j] * e + lj * cross(om, e))
        T += 0.5 * ma * (vj[0] * vj[0] + vj[1] * vj[1] + vj[2] * vj[2])
        pj = x[0:3] + lj * (R @ e)
        U += ma * g * pj[2] + 0.5 * P[P_KL] * (P[P_L] - lj) ** 2
    return T + U

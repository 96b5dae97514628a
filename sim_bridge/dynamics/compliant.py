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
from numba import njit

from sim_bridge.dynamics.contact import (
    ARM_DIRS, P_BL, P_G, P_I0, P_KL, P_L, P_MA, P_MB, cross, quat_to_rot,
)
from sim_bridge.dynamics.loads import external_loads, quat_derivative


@njit(cache=True)
def mass_matrix(x, P):
    """M(l) of the system above (10x10), unknowns [a_b (3), domega (3), lddot (4)]."""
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
        # hat(e) * l_j * m_a couples translation and rotation.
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


@njit(cache=True)
def deriv_compliant(x, u, P, W, locked):
    """dx/dt of the compliant robot; `locked` holds every arm at its current length (rates 0)."""
    q = x[6:10]
    R = quat_to_rot(q)
    om = x[10:13]
    ma = P[P_MA]
    m = P[P_MB] + 4.0 * ma
    L = P[P_L]
    gw = np.array([0.0, 0.0, -P[P_G]])
    gb = R.T @ gw
    F, tau, Qarm = external_loads(x, u, P, W, R)
    Fb = R.T @ F
    M = mass_matrix(x, P)
    Il = M[3:6, 3:6].copy()
    rhs = np.zeros(10)
    rhs[0:3] = Fb + m * gb
    rhs[3:6] = tau - cross(om, Il @ om)
    for j in range(4):
        e = ARM_DIRS[j]
        lj = x[13 + j]
        ld = x[17 + j]
        wxe = cross(om, e)
        rhs[0:3] -= ma * (2.0 * ld * wxe + lj * cross(om, wxe))
        ew = e[0] * om[0] + e[1] * om[1] + e[2] * om[2]
        rhs[3:6] += ma * lj * cross(e, gb) - 2.0 * ma * lj * ld * (om - e * ew)
        rhs[6 + j] = (Qarm[j] + ma * (e[0] * gb[0] + e[1] * gb[1] + e[2] * gb[2])
                      - P[P_KL] * (lj - L) - P[P_BL] * ld
                      + ma * lj * (wxe[0] * wxe[0] + wxe[1] * wxe[1] + wxe[2] * wxe[2]))
    dx = np.zeros(21)
    if locked:
        acc = np.linalg.solve(M[0:6, 0:6], rhs[0:6])
    else:
        acc = np.linalg.solve(M, rhs)
        dx[13:17] = x[17:21]
        dx[17:21] = acc[6:10]
    dx[0:3] = x[3:6]
    dx[3:6] = R @ acc[0:3]
    dx[6:10] = quat_derivative(q, om)
    dx[10:13] = acc[3:6]
    return dx


@njit(cache=True)
def energy_compliant(x, P):
    """Kinetic + gravitational + spring energy [J] (T + U of eq. 5, 7), contact energy excluded."""
    q = x[6:10]
    R = quat_to_rot(q)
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
        U += ma * g * pj[2] + 0.5 * P[P_KL] * (L_minus(P, lj)) ** 2
    return T + U


@njit(cache=True)
def L_minus(P, lj):
    return P[P_L] - lj

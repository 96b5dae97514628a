"""Compiled (numba) kernels of the IMU-propagated estimator's filter (estimator.Ekf2LikeEstimator).

The 15 x 15 covariance prediction and the scalar measurement updates are a few microseconds each here
and ten times that as numpy expressions of small arrays. Self-contained (numpy only, no other
module's kernels), so numba's own per-file cache check keeps them current. Error-state order:
attitude (world frame) 0..2, velocity 3..5, position 6..8, gyro bias 9..11, accelerometer bias 12..14.
tests/unit/sim_bridge/autopilot/test_estimator.py checks them against the numpy formulation.
"""
from __future__ import annotations

import numpy as np

from sim_bridge._jit import kernel

N = 15


@kernel
def predict_covariance(P, R, f_w, dt, ang_var, acc_var_b, bg_var, ba_var):
    """F P F^T + Q (symmetrized) for the error-state model over dt:

        d(theta)' = -R d(b_g) dt,  d(v)' = -[R f]x d(theta) dt - R d(b_a) dt,  d(p)' = d(v) dt,

    f_w the mean specific force in the world frame; Q: ang_var, R diag(acc_var_b) R^T, bg_var, ba_var.
    """
    F = np.eye(N)
    for i in range(3):
        for j in range(3):
            F[i, 9 + j] = -R[i, j] * dt
            F[3 + i, 12 + j] = -R[i, j] * dt
        F[6 + i, 3 + i] = dt
    F[3, 1] = f_w[2] * dt
    F[3, 2] = -f_w[1] * dt
    F[4, 0] = -f_w[2] * dt
    F[4, 2] = f_w[0] * dt
    F[5, 0] = f_w[1] * dt
    F[5, 1] = -f_w[0] * dt
    FP = np.zeros((N, N))
    for i in range(N):
        for k in range(N):
            fik = F[i, k]
            if fik != 0.0:
                for j in range(N):
                    FP[i, j] += fik * P[k, j]
    out = np.zeros((N, N))
    for i in range(N):
        for k in range(N):
            fjk_row = FP[i, k]
            if fjk_row != 0.0:
                for j in range(N):
                    out[i, j] += fjk_row * F[j, k]
    for i in range(3):
        out[i, i] += ang_var
        out[9 + i, 9 + i] += bg_var
        out[12 + i, 12 + i] += ba_var
        for j in range(3):
            s = 0.0
            for k in range(3):
                s += R[i, k] * acc_var_b[k] * R[j, k]
            out[3 + i, 3 + j] += s
    for i in range(N):
        for j in range(i + 1, N):
            m = 0.5 * (out[i, j] + out[j, i])
            out[i, j] = m
            out[j, i] = m
    return out


@kernel
def scalar_update(P, h, r, nu, inhibit, dx):
    """One scalar measurement (H row h, variance r, innovation nu) into P (in place) and the accumulated
    correction dx (in place); gains of states with inhibit[i] != 0 are zeroed (EKF2's inhibited states)."""
    ph = np.zeros(N)
    for i in range(N):
        s = 0.0
        for j in range(N):
            s += P[i, j] * h[j]
        ph[i] = s
    s = r
    for i in range(N):
        s += h[i] * ph[i]
    for i in range(N):
        k = 0.0 if inhibit[i] != 0.0 else ph[i] / s
        dx[i] += k * nu
        if k != 0.0:
            for j in range(N):
                P[i, j] -= k * ph[j]

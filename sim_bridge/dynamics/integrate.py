"""Adaptive Dormand-Prince 5(4) integration of the robot models, jitted.

Why adaptive: the contact (Hunt-Crossley, k_c = 2e5 N/m on a 0.05 kg arm: ~800 rad/s) and the
heavily damped arms (b_l/m_a = 1800 1/s) are stiff only while they act; an embedded error estimate
takes ~30 us steps through an impact and ~1 ms steps in free flight without a hand-made contact
detector. The Hunt-Crossley force grows as d^1.5 from zero, so it is continuously differentiable
at touch-down, but a long step that starts in free flight can jump over the onset with a small
error estimate; so a step in which any cage touches or leaves a wall is accepted only if it is no
longer than H_EVENT (otherwise it is retried at H_EVENT): the contact's start and end are resolved
to ~20 us (0.1 mm of travel at 6 m/s). The quaternion is renormalized after each
accepted step (a projection; the error it removes is of the order of the tolerance).

Model ids: RIGID (Newton-Euler), COMPLIANT (Euler-Lagrange), LOCKED (compliant, arms held).
"""
from __future__ import annotations

import numpy as np
from sim_bridge.dynamics._jit import kernel

from sim_bridge.dynamics.compliant import deriv_compliant
from sim_bridge.dynamics.contact import max_penetration
from sim_bridge.dynamics.rigid import deriv_rigid

RIGID, COMPLIANT, LOCKED = 0, 1, 2
N_STATE = 21
H_EVENT = 2e-5

# Dormand-Prince coefficients.
_C2, _C3, _C4, _C5 = 1 / 5, 3 / 10, 4 / 5, 8 / 9
_A21 = 1 / 5
_A31, _A32 = 3 / 40, 9 / 40
_A41, _A42, _A43 = 44 / 45, -56 / 15, 32 / 9
_A51, _A52, _A53, _A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
_A61, _A62, _A63, _A64, _A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656
_B1, _B3, _B4, _B5, _B6 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84
# Error coefficients: b - b* (5th minus 4th order).
_E1, _E3, _E4, _E5, _E6, _E7 = 71 / 57600, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40


@kernel
def deriv(model, x, u, P, W):
    if model == RIGID:
        return deriv_rigid(x, u, P, W)
    return deriv_compliant(x, u, P, W, model == LOCKED)


@kernel
def integrate(model, x0, u, dt, P, W, rtol, atol, h_max):
    """Advance x0 by dt [s] with constant rotor thrusts u [N].

    Returns (x1, number of accepted steps, number of rejected steps). The first trial step is
    min(dt, h_max), so the result depends only on the arguments (deterministic).
    """
    x = x0.copy()
    t = 0.0
    h = min(dt, h_max)
    k1 = deriv(model, x, u, P, W)
    n_acc = 0
    n_rej = 0
    touching = W.shape[0] > 0 and max_penetration(x, P, W) > 0.0
    while t < dt * (1.0 - 1e-12):
        if t + h > dt:
            h = dt - t
        k2 = deriv(model, x + h * _A21 * k1, u, P, W)
        k3 = deriv(model, x + h * (_A31 * k1 + _A32 * k2), u, P, W)
        k4 = deriv(model, x + h * (_A41 * k1 + _A42 * k2 + _A43 * k3), u, P, W)
        k5 = deriv(model, x + h * (_A51 * k1 + _A52 * k2 + _A53 * k3 + _A54 * k4), u, P, W)
        k6 = deriv(model, x + h * (_A61 * k1 + _A62 * k2 + _A63 * k3 + _A64 * k4 + _A65 * k5), u, P, W)
        xn = x + h * (_B1 * k1 + _B3 * k3 + _B4 * k4 + _B5 * k5 + _B6 * k6)
        k7 = deriv(model, xn, u, P, W)
        err = h * (_E1 * k1 + _E3 * k3 + _E4 * k4 + _E5 * k5 + _E6 * k6 + _E7 * k7)
        s = 0.0
        for i in range(N_STATE):
            sc = atol + rtol * max(abs(x[i]), abs(xn[i]))
            s += (err[i] / sc) ** 2
        en = np.sqrt(s / N_STATE)
        if en <= 1.0 and h > H_EVENT and W.shape[0] > 0:
            if (max_penetration(xn, P, W) > 0.0) != touching:
                n_rej += 1
                h = H_EVENT
                continue
        if en <= 1.0 or h < 1e-12:
            t += h
            nq = np.sqrt(xn[6] ** 2 + xn[7] ** 2 + xn[8] ** 2 + xn[9] ** 2)
            xn[6:10] /= nq
            x = xn
            if W.shape[0] > 0:
                touching = max_penetration(x, P, W) > 0.0
            k1 = deriv(model, x, u, P, W) if nq != 1.0 else k7
            n_acc += 1
            fac = 5.0 if en < 1e-10 else min(5.0, max(0.2, 0.9 * en ** -0.2))
            h = min(h * fac, h_max)
        else:
            n_rej += 1
            h *= max(0.2, 0.9 * en ** -0.2)
    return x, n_acc, n_rej

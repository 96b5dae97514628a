"""Adaptive Dormand-Prince 5(4) integration of the robot models, jitted.

Why adaptive: the contact (Hunt-Crossley, k_c = 2e5 N/m on a 0.05 kg arm: ~800 rad/s) and the
heavily damped arms (b_l/m_a = 1800 1/s) are stiff only while they act; an embedded error estimate
takes ~30 us steps through an impact and ~1 ms steps in free flight without a hand-made contact
detector. The Hunt-Crossley force grows as d^1.5 from zero, so it is continuously differentiable
at touch-down, but a long step that starts in free flight can jump over the onset with a small
error estimate; so a step in which any cage touches or leaves a wall is accepted only if it is no
longer than H_EVENT (otherwise it is retried at H_EVENT): the contact's start and end are resolved
to ~20 us (0.1 mm of travel at 6 m/s). The quaternion is renormalized at the end of each call (a
projection; the drift it removes is of the order of the tolerance), so the last stage of a step is
the first of the next (FSAL) and a free-flight step costs six model evaluations (plus one per
call to start). Each evaluation sees only the walls a cage can reach (`walls_in_reach`): the others
add nothing, and skipping them is a third of the cost in free flight.

Model ids: RIGID (Newton-Euler), COMPLIANT (Euler-Lagrange), LOCKED (compliant, arms held).
"""
from __future__ import annotations

import numpy as np
from sim_bridge._jit import kernel

from sim_bridge.dynamics.compliant import deriv_compliant
from sim_bridge.dynamics.contact import P_ATOL, P_HMAX, P_MODEL, P_R0, P_RTOL, max_penetration
from sim_bridge.dynamics.rigid import deriv_rigid
from sim_bridge.dynamics.shape_contact import KIND_PLANE, W_KIND, shape_distance
from sim_bridge.dynamics.state import N_STATE

RIGID, COMPLIANT, LOCKED = 0, 1, 2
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


@kernel(inline="always")
def walls_in_reach(y, P, W, Wb):
    """The walls (rows of W) that a cage might touch at state y, copied into Wb; returns that view.

    A wall is left out only when it provably adds nothing at y: every cage point lies within
    |l_j| |R(q) e_j| + r0 of the body origin, with |R(q) e| <= |1 - |q|^2| + |q|^2 for the slightly
    unnormalized quaternions of the stages, so n.p - offset + that reach < 0 puts every cage on the
    free side (d <= 0: no load, and a negative penetration either way); a box or pole is left out
    when the body origin is farther than that reach from it. The model and the contact
    checks then give bit-identical results with the shorter list, at a fraction of the cost while
    the robot flies far from the walls. Every wall is kept when in doubt (NaN, |q|^2 far from 1).
    """
    s = y[6] * y[6] + y[7] * y[7] + y[8] * y[8] + y[9] * y[9]
    if abs(s - 1.0) <= 0.1:
        lmax = max(max(abs(y[13]), abs(y[14])), max(abs(y[15]), abs(y[16])))
        reach = lmax * (abs(1.0 - s) + s) + P[P_R0] + 1e-6
    else:
        reach = np.inf  # no bound: keep every wall
    n = 0
    for w in range(W.shape[0]):
        if W[w, W_KIND] == KIND_PLANE:
            if W[w, 0] * y[0] + W[w, 1] * y[1] + W[w, 2] * y[2] - W[w, 3] + reach < 0.0:
                continue
        elif shape_distance(y[0], y[1], y[2], W[w]) > reach:
            continue
        for c in range(W.shape[1]):
            Wb[n, c] = W[w, c]
        n += 1
    return Wb[:n]


@kernel
def integrate(x0, u, dt, P, W):
    """Advance x0 by dt [s] with constant rotor thrusts u [N]; model and tolerances are in P.

    Returns (x1, number of accepted steps, number of rejected steps). Instead of the accepted
    steps: -1 if u is not finite (x1 = x0), -2 if the state became non-finite, -3 if an arm length
    reached zero (the model has no end stop).
    The first trial step is min(dt, h_max), so the result depends only on the arguments.
    """
    out = np.empty(N_STATE)
    n_acc, n_rej = _integrate_core(x0, u, dt, P, W, out)
    return out, n_acc, n_rej


@kernel
def integrate_into(x0, u, dt, P, W, out):
    """`integrate` writing x1 into `out` (21 floats); returns the accepted steps or the negative code.

    Robot.step's path: with no tuple and no new array to hand back, a call costs ~0.5 us less.
    """
    return _integrate_core(x0, u, dt, P, W, out)[0]


@kernel(inline="always")
def _integrate_core(x0, u, dt, P, W, out):
    """The body of `integrate`: x1 into out, returns (accepted steps or code, rejected steps)."""
    for j in range(u.shape[0]):
        if not np.isfinite(u[j]):
            out[:] = x0
            return -1, 0
    model = int(P[P_MODEL])
    rtol, atol, h_max = P[P_RTOL], P[P_ATOL], P[P_HMAX]
    x = x0.copy()
    t = 0.0
    h = min(dt, h_max)
    Wb = np.empty_like(W)  # the walls in reach at each evaluation (walls_in_reach)
    k1 = deriv(model, x, u, P, walls_in_reach(x, P, W, Wb))
    n_acc = 0
    n_rej = 0
    has_walls = W.shape[0] > 0
    # touching: is any cage in contact at x? Evaluated only when the event check needs it; after
    # an accepted step it is the check's own result for the new x (no second evaluation).
    touching = False
    touching_known = False
    y = np.empty(N_STATE)
    xn = np.empty(N_STATE)
    while t < dt * (1.0 - 1e-12):
        if t + h > dt:
            h = dt - t
        # Stages written as loops into one buffer: no temporaries in the inner loop.
        for i in range(N_STATE):
            y[i] = x[i] + h * _A21 * k1[i]
        k2 = deriv(model, y, u, P, walls_in_reach(y, P, W, Wb))
        for i in range(N_STATE):
            y[i] = x[i] + h * (_A31 * k1[i] + _A32 * k2[i])
        k3 = deriv(model, y, u, P, walls_in_reach(y, P, W, Wb))
        for i in range(N_STATE):
            y[i] = x[i] + h * (_A41 * k1[i] + _A42 * k2[i] + _A43 * k3[i])
        k4 = deriv(model, y, u, P, walls_in_reach(y, P, W, Wb))
        for i in range(N_STATE):
            y[i] = x[i] + h * (_A51 * k1[i] + _A52 * k2[i] + _A53 * k3[i] + _A54 * k4[i])
        k5 = deriv(model, y, u, P, walls_in_reach(y, P, W, Wb))
        for i in range(N_STATE):
            y[i] = x[i] + h * (_A61 * k1[i] + _A62 * k2[i] + _A63 * k3[i] + _A64 * k4[i] + _A65 * k5[i])
        k6 = deriv(model, y, u, P, walls_in_reach(y, P, W, Wb))
        for i in range(N_STATE):
            xn[i] = x[i] + h * (_B1 * k1[i] + _B3 * k3[i] + _B4 * k4[i] + _B5 * k5[i] + _B6 * k6[i])
        k7 = deriv(model, xn, u, P, walls_in_reach(xn, P, W, Wb))
        s = 0.0
        for i in range(N_STATE):
            err = h * (_E1 * k1[i] + _E3 * k3[i] + _E4 * k4[i] + _E5 * k5[i] + _E6 * k6[i] + _E7 * k7[i])
            sc = atol + rtol * max(abs(x[i]), abs(xn[i]))
            s += (err / sc) ** 2
        en = np.sqrt(s / N_STATE)
        checked = False
        touching_n = False
        if en <= 1.0 and h > H_EVENT and has_walls:
            if not touching_known:
                touching = max_penetration(x, P, walls_in_reach(x, P, W, Wb)) > 0.0
                touching_known = True
            touching_n = max_penetration(xn, P, walls_in_reach(xn, P, W, Wb)) > 0.0
            checked = True
            if touching_n != touching:
                n_rej += 1
                h = H_EVENT
                continue
        if en <= 1.0 or h < 1e-12:
            t += h
            x, xn = xn, x
            touching, touching_known = touching_n, checked
            k1 = k7
            n_acc += 1
            fac = 5.0 if en < 1e-10 else min(5.0, max(0.2, 0.9 * en ** -0.2))
            h = min(h * fac, h_max)
        else:
            n_rej += 1
            h *= max(0.2, 0.9 * en ** -0.2)
    nq = np.sqrt(x[6] ** 2 + x[7] ** 2 + x[8] ** 2 + x[9] ** 2)
    x[6:10] /= nq
    out[:] = x
    for i in range(N_STATE):
        if not np.isfinite(x[i]):
            return -2, n_rej
    for j in range(4):
        if x[13 + j] <= 0.0:
            return -3, n_rej
    return n_acc, n_rej

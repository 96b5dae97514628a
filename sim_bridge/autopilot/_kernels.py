"""Compiled (numba) kernels of the emulated PX4's inner loop: attitude law, rate PID, mixer.

They run at the control rate (500 Hz); in plain Python each cost 7-10 us of tuple and function-call
overhead. The quaternion maths is arq_contracts.quat's own functions, compiled (sim_bridge/_jit_quat.py),
and the rest is written out in the order of the Python formulation (numba compiles IEEE double
operations one by one, without fused multiply-add, and calls the same libm): the results are
bit-identical to the Python formulation, which tests/unit/sim_bridge/autopilot/test_kernels.py
keeps as the reference. Plain float tuples in and out; no state (the classes keep it).
"""
from __future__ import annotations

import math

from sim_bridge._jit import kernel
from sim_bridge._jit_quat import dcm_z, q_from_two_vectors, qcanonical, qconj, qmul, qrotate

_jit = kernel(error_model="python")  # a Python float division by zero raises here too
_RAD_400 = math.radians(400.0)  # CPython's value, frozen into the kernel as a constant
#: The exponent of the squares that the Python code wrote as `x ** 2`. CPython evaluates them with
#: libm's pow(), which differs from x * x in the last bit for ~0.07 % of inputs; LLVM rewrites a
#: constant pow(x, 2.0) into x * x. Passed in at run time (argument `two`), it stays a pow() call.
SQUARE = 2.0


@_jit
def _clamp(x, lo, hi):
    return lo if x < lo else hi if x > hi else x


@_jit
def attitude_rate_sp(q, q_sp, kp, yaw_weight, rate_max, yaw_rate_ff_rad_s):
    """AttitudeControl.update: q, q_sp (w-first, body -> world), gains -> body-rate setpoint [rad/s]."""
    e_z = dcm_z(q)
    e_z_d = dcm_z(q_sp)
    qd_red = q_from_two_vectors(e_z, e_z_d)
    if abs(qd_red[1]) > 1.0 - 1e-5 or abs(qd_red[2]) > 1.0 - 1e-5:
        qd_red = q_sp  # thrust axes opposite: full attitude control picks the way
    else:
        qd_red = qmul(qd_red, q)
    q_mix = qcanonical(qmul(qconj(qd_red), q_sp))
    w0 = _clamp(q_mix[0], -1.0, 1.0)
    w3 = _clamp(q_mix[3], -1.0, 1.0)
    qd = qmul(qd_red, (math.cos(yaw_weight * math.acos(w0)), 0.0, 0.0, math.sin(yaw_weight * math.asin(w3))))
    qe = qcanonical(qmul(qconj(q), qd))
    r0 = 2.0 * qe[1] * kp[0]
    r1 = 2.0 * qe[2] * kp[1]
    r2 = 2.0 * qe[3] * kp[2]
    if math.isfinite(yaw_rate_ff_rad_s):
        # yaw-rate feed-forward is about the world z axis: express it in the body frame
        zb = qrotate(qconj(q), (0.0, 0.0, 1.0))
        r0 = r0 + zb[0] * yaw_rate_ff_rad_s
        r1 = r1 + zb[1] * yaw_rate_ff_rad_s
        r2 = r2 + zb[2] * yaw_rate_ff_rad_s
    return (_clamp(r0, -rate_max[0], rate_max[0]), _clamp(r1, -rate_max[1], rate_max[1]),
            _clamp(r2, -rate_max[2], rate_max[2]))


@_jit
def rate_pid(rate_sp, rate, dt_s, prev_rate, have_prev, lp_a, accel_lp, integral, landed, saturated,
             p, i, d, int_lim, two):
    """RateControl.update without its state: returns (torque_norm, accel_lp, integral), 3-tuples each.

    two: pass SQUARE (see there).
    have_prev False (first call after reset) or dt_s <= 0: no derivative term, accel_lp unchanged.
    """
    if not have_prev or dt_s <= 0.0:
        acc = (0.0, 0.0, 0.0)
    else:
        a = lp_a
        raw0 = (rate[0] - prev_rate[0]) / dt_s
        raw1 = (rate[1] - prev_rate[1]) / dt_s
        raw2 = (rate[2] - prev_rate[2]) / dt_s
        accel_lp = (accel_lp[0] + a * (raw0 - accel_lp[0]), accel_lp[1] + a * (raw1 - accel_lp[1]),
                    accel_lp[2] + a * (raw2 - accel_lp[2]))
        acc = accel_lp
    lim400 = _RAD_400
    integrating = not landed and not saturated
    e0 = rate_sp[0] - rate[0]
    e1 = rate_sp[1] - rate[1]
    e2 = rate_sp[2] - rate[2]
    o0 = p[0] * e0 + integral[0] - d[0] * acc[0]
    o1 = p[1] * e1 + integral[1] - d[1] * acc[1]
    o2 = p[2] * e2 + integral[2] - d[2] * acc[2]
    i0, i1, i2 = integral
    # PX4: no integration on the ground; slow it for large errors (i_factor); freeze when saturated
    if integrating:
        f0 = _pymax(0.0, 1.0 - (e0 / lim400) ** two)
        f1 = _pymax(0.0, 1.0 - (e1 / lim400) ** two)
        f2 = _pymax(0.0, 1.0 - (e2 / lim400) ** two)
        i0 = _clamp(i0 + f0 * i[0] * e0 * dt_s, -int_lim[0], int_lim[0])
        i1 = _clamp(i1 + f1 * i[1] * e1 * dt_s, -int_lim[1], int_lim[1])
        i2 = _clamp(i2 + f2 * i[2] * e2 * dt_s, -int_lim[2], int_lim[2])
    return (o0, o1, o2), accel_lp, (i0, i1, i2)


@_jit
def mix(thrust_N, tx, ty, tz, ct_, cx, cy, cz, fmax):
    """Mixer.mix: collective thrust [N] + torque [N m] -> (four rotor thrusts [N], saturated).

    ct_, cx, cy, cz: the columns of the inverse effectiveness matrix (4-tuples).
    """
    saturated = False
    rp0 = cx[0] * tx + cy[0] * ty
    rp1 = cx[1] * tx + cy[1] * ty
    rp2 = cx[2] * tx + cy[2] * ty
    rp3 = cx[3] * tx + cy[3] * ty
    span = _max4(rp0, rp1, rp2, rp3) - _min4(rp0, rp1, rp2, rp3)
    if span > fmax:  # roll/pitch alone exceed the range: keep their direction, scale magnitude
        k = fmax / span
        rp0, rp1, rp2, rp3 = rp0 * k, rp1 * k, rp2 * k, rp3 * k
        saturated = True
    f0 = rp0 + ct_[0] * thrust_N
    f1 = rp1 + ct_[1] * thrust_N
    f2 = rp2 + ct_[2] * thrust_N
    f3 = rp3 + ct_[3] * thrust_N
    # Shift collective (along the collective column, ~uniform) so roll/pitch fit.
    ct = (((0.0 + ct_[0]) + ct_[1]) + ct_[2] + ct_[3]) / 4.0
    hi, lo = _max4(f0, f1, f2, f3), _min4(f0, f1, f2, f3)
    if hi > fmax:
        dd = (hi - fmax) / ct
        f0, f1, f2, f3 = f0 - ct_[0] * dd, f1 - ct_[1] * dd, f2 - ct_[2] * dd, f3 - ct_[3] * dd
        saturated = True
    elif lo < 0.0:
        dd = lo / ct
        f0, f1, f2, f3 = f0 - ct_[0] * dd, f1 - ct_[1] * dd, f2 - ct_[2] * dd, f3 - ct_[3] * dd
        saturated = True
    # Yaw last: largest k in [0, 1] with f + k*yaw inside [0, fmax].
    y0, y1, y2, y3 = cz[0] * tz, cz[1] * tz, cz[2] * tz, cz[3] * tz
    k = 1.0
    k = _yaw_room(k, f0, y0, fmax)
    k = _yaw_room(k, f1, y1, fmax)
    k = _yaw_room(k, f2, y2, fmax)
    k = _yaw_room(k, f3, y3, fmax)
    if k < 1.0:
        saturated = True
    out = (_fit(f0 + k * y0, fmax), _fit(f1 + k * y1, fmax), _fit(f2 + k * y2, fmax), _fit(f3 + k * y3, fmax))
    return out, saturated


@_jit
def _yaw_room(k, fi, yi, fmax):
    if yi > 0.0 and fi + yi > fmax:
        k = _pymin(k, _pymax(0.0, (fmax - fi) / yi))
    elif yi < 0.0 and fi + yi < 0.0:
        k = _pymin(k, _pymax(0.0, -fi / yi))
    return k


@_jit
def _fit(f, fmax):
    return _pymin(fmax, _pymax(0.0, f))


# CPython's max/min of floats, exactly: the first argument unless a later one is strictly
# greater/smaller (this fixes the result for ties of signed zeros and for NaN).
@_jit
def _pymax(a, b):
    return b if b > a else a


@_jit
def _pymin(a, b):
    return b if b < a else a


@_jit
def _max4(a, b, c, d):
    return _pymax(_pymax(_pymax(a, b), c), d)


@_jit
def _min4(a, b, c, d):
    return _pymin(_pymin(_pymin(a, b), c), d)

"""The compiled attitude law, rate PID and mixer equal their plain-Python formulation bit for bit.

The references below are the Python implementations the kernels replaced (written with qmath);
equality is exact (==), not approximate: numba compiles the same IEEE operations in the same order.
"""
import math

import numpy as np

from sim_bridge.autopilot import qmath as qm
from sim_bridge.autopilot.attitude import AttitudeControl, RateControl, RateGains
from sim_bridge.autopilot.mixer import Mixer


def ref_attitude(ctl: AttitudeControl, q, q_sp, ff):
    e_z, e_z_d = qm.dcm_z(q), qm.dcm_z(q_sp)
    qd_red = qm.q_from_two_vectors(e_z, e_z_d)
    if abs(qd_red[1]) > 1.0 - 1e-5 or abs(qd_red[2]) > 1.0 - 1e-5:
        qd_red = q_sp
    else:
        qd_red = qm.qmul(qd_red, q)
    q_mix = qm.qcanonical(qm.qmul(qm.qconj(qd_red), q_sp))
    w0, w3 = qm.clamp(q_mix[0], -1.0, 1.0), qm.clamp(q_mix[3], -1.0, 1.0)
    yw = ctl.yaw_weight
    qd = qm.qmul(qd_red, (math.cos(yw * math.acos(w0)), 0.0, 0.0, math.sin(yw * math.asin(w3))))
    qe = qm.qcanonical(qm.qmul(qm.qconj(q), qd))
    kp = ctl.kp
    rate = [2.0 * qe[1] * kp[0], 2.0 * qe[2] * kp[1], 2.0 * qe[3] * kp[2]]
    if math.isfinite(ff):
        zb = qm.qrotate_inv(q, (0.0, 0.0, 1.0))
        rate = [rate[i] + zb[i] * ff for i in range(3)]
    lim = ctl.gains.rate_max_rad_s
    return tuple(qm.clamp(rate[i], -lim[i], lim[i]) for i in range(3))


class RefRate:
    def __init__(self, g):
        self.g, self.integral, self._prev_rate, self._accel_lp, self._lp_dt, self._lp_a = g, [0.0] * 3, None, [0.0] * 3, -1.0, 0.0

    def update(self, rate_sp, rate, dt_s, landed, saturated):
        g = self.g
        if self._prev_rate is None or dt_s <= 0.0:
            acc = (0.0, 0.0, 0.0)
        else:
            if dt_s != self._lp_dt:
                self._lp_dt, self._lp_a = dt_s, 1.0 - math.exp(-2.0 * math.pi * g.dgyro_cutoff_hz * dt_s)
            a = self._lp_a
            raw = [(rate[i] - self._prev_rate[i]) / dt_s for i in range(3)]
            self._accel_lp = [self._accel_lp[i] + a * (raw[i] - self._accel_lp[i]) for i in range(3)]
            acc = tuple(self._accel_lp)
        self._prev_rate = rate
        out = []
        for i in range(3):
            err = rate_sp[i] - rate[i]
            out.append(g.p[i] * err + self.integral[i] - g.d[i] * acc[i])
            if not landed and not saturated:
                i_factor = max(0.0, 1.0 - (err / math.radians(400.0)) ** 2)
                self.integral[i] = qm.clamp(self.integral[i] + i_factor * g.i[i] * err * dt_s, -g.int_lim[i], g.int_lim[i])
        return tuple(out)


def ref_mix(m: Mixer, thrust_N, torque):
    ct_, cx, cy, cz = m._cols
    fmax = m.f_max_N
    tx, ty, tz = torque
    saturated = False
    rp = [cx[i] * tx + cy[i] * ty for i in range(4)]
    span = max(rp) - min(rp)
    if span > fmax:
        rp = [x * (fmax / span) for x in rp]
        saturated = True
    f = [rp[i] + ct_[i] * thrust_N for i in range(4)]
    ct = sum(ct_) / 4.0
    hi, lo = max(f), min(f)
    if hi > fmax:
        d = (hi - fmax) / ct
        f = [f[i] - ct_[i] * d for i in range(4)]
        saturated = True
    elif lo < 0.0:
        d = lo / ct
        f = [f[i] - ct_[i] * d for i in range(4)]
        saturated = True
    yaw = [cz[i] * tz for i in range(4)]
    k = 1.0
    for fi, yi in zip(f, yaw):
        if yi > 0.0 and fi + yi > fmax:
            k = min(k, max(0.0, (fmax - fi) / yi))
        elif yi < 0.0 and fi + yi < 0.0:
            k = min(k, max(0.0, -fi / yi))
    if k < 1.0:
        saturated = True
    return [min(fmax, max(0.0, f[i] + k * yaw[i])) for i in range(4)], saturated


def _unit_q(rng):
    return qm.qnormalize(tuple(rng.standard_normal(4).tolist()))


def test_attitude_kernel_equals_python():
    rng = np.random.default_rng(0)
    for mode in ("mixed", "reduced", "full"):
        ctl = AttitudeControl(mode=mode)
        for n in range(3000):
            q = _unit_q(rng)
            # near-identity, opposite thrust axes and random setpoints
            q_sp = [qm.qmul(q, qm.q_from_euler(*(1e-3 * rng.standard_normal(3)).tolist())),
                    qm.qmul(q, (0.0, 1.0, 0.0, 0.0)), _unit_q(rng)][n % 3]
            ff = float("nan") if n % 2 else float(rng.normal(0, 1))
            assert ctl.update(q, q_sp, ff) == ref_attitude(ctl, q, q_sp, ff)


def test_rate_kernel_equals_python_over_a_run():
    rng = np.random.default_rng(1)
    g = RateGains()
    ctl, ref = RateControl(g), RefRate(g)
    for n in range(5000):
        rate_sp = tuple(rng.normal(0, 2.0, 3).tolist())
        rate = tuple(rng.normal(0, 2.0, 3).tolist())
        dt = [0.002, 0.002, 0.004, 0.0][n % 4] if n % 50 else 0.0
        landed, sat = n % 7 == 0, n % 11 == 0
        assert ctl.update(rate_sp, rate, dt, landed, sat) == ref.update(rate_sp, rate, dt, landed, sat)
        assert ctl.integral == ref.integral and ctl._accel_lp == ref._accel_lp
        if n % 1000 == 999:
            ctl.reset()
            ref.__init__(g)


def test_mixer_kernel_equals_python_including_saturation():
    rng = np.random.default_rng(2)
    m = Mixer(0.016, 6.0, 0.19)
    sats = 0
    for n in range(5000):
        if n % 100 == 0:
            m.set_arm_lengths(rng.uniform(0.15, 0.2, 4))
        thrust = float(rng.uniform(-2.0, 30.0))
        torque = tuple(rng.normal(0, [0.5, 0.5, 0.1]).tolist())
        got = m.mix(thrust, torque)
        assert got == ref_mix(m, thrust, torque)
        sats += got[1]
    assert 500 < sats < 4900  # both branches exercised

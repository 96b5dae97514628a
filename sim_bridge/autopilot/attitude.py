"""Attitude and rate control after PX4's mc_att_control / mc_rate_control (Brescianini et al. 2013).

Frame-agnostic maths used here with body FLU and world NWU: q_wxyz rotates body -> world. The
attitude law: align the thrust axis first (reduced attitude), then mix in yaw with weight
`yaw_weight` (PX4 MC_YAW_WEIGHT); rate setpoint = gains * 2 Im(q_err), limited. The rate law is
PX4's PID with derivative on the measured angular acceleration, in normalized torque units: a
normalized torque of 1 about x/y is `2 * L/sqrt2 * f_max` N m (one side at full thrust, the other at
zero), about z `2 * c_tau * f_max`; see `torque_scale_Nm`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from . import _kernels as _k
from . import qmath as qm
from .airframe import Airframe


@dataclass(frozen=True)
class AttitudeGains:
    """PX4 defaults (MC_ROLL_P, MC_PITCH_P, MC_YAW_P, MC_YAW_WEIGHT, MC_*RATE_MAX in deg/s)."""

    p_rad_s_per_rad: tuple[float, float, float] = (6.5, 6.5, 2.8)
    yaw_weight: float = 0.4
    rate_max_rad_s: tuple[float, float, float] = (math.radians(220.0), math.radians(220.0), math.radians(200.0))


@dataclass(frozen=True)
class RateGains:
    """PX4 defaults (MC_ROLLRATE_P/I/D, ..., MC_RR_INT_LIM) in normalized torque per rad/s."""

    p: tuple[float, float, float] = (0.15, 0.15, 0.2)
    i: tuple[float, float, float] = (0.2, 0.2, 0.1)
    d: tuple[float, float, float] = (0.003, 0.003, 0.0)
    int_lim: tuple[float, float, float] = (0.3, 0.3, 0.3)
    #: low-pass cutoff of the angular-acceleration estimate used by the D term (PX4 IMU_DGYRO_CUTOFF)
    dgyro_cutoff_hz: float = 30.0


def torque_scale_Nm(af: Airframe) -> tuple[float, float, float]:
    """Torque [N m] that a normalized torque of 1 means about body x, y, z."""
    lstar = af.arm_length_m * math.sqrt(0.5)
    return (2.0 * lstar * af.max_thrust_per_motor_N, 2.0 * lstar * af.max_thrust_per_motor_N, 2.0 * af.c_tau_m * af.max_thrust_per_motor_N)


class AttitudeControl:
    """q_setpoint (body->world) + measured q -> body-rate setpoint [rad/s] (body frame)."""

    def __init__(self, gains: AttitudeGains = AttitudeGains(), mode: str = "mixed"):
        if mode not in ("mixed", "reduced", "full"):
            raise ValueError(f"attitude mode must be mixed|reduced|full, got {mode!r}")
        self.gains = gains
        # 'full' = yaw weight 1 (one quaternion error), 'reduced' = tilt only (yaw ignored).
        w = {"mixed": gains.yaw_weight, "reduced": 0.0, "full": 1.0}[mode]
        self.yaw_weight = min(1.0, max(0.0, w))
        kp = list(gains.p_rad_s_per_rad)
        if self.yaw_weight > 1e-4:
            kp[2] /= self.yaw_weight  # PX4: compensate the yaw weight's rescaling of the yaw error
        else:
            kp[2] = 0.0
        self.kp = tuple(kp)

    def update(self, q: qm.Q, q_sp: qm.Q, yaw_rate_ff_rad_s: float = float("nan")) -> qm.Vec:
        # _kernels.attitude_rate_sp: tilt via the shortest rotation of the thrust axis, yaw mixed in
        # with yaw_weight, rate = kp * 2 Im(q_err) (+ world-z yaw-rate feed-forward), limited.
        return _k.attitude_rate_sp(tuple(q), tuple(q_sp), self.kp, self.yaw_weight, self.gains.rate_max_rad_s,
                                   float(yaw_rate_ff_rad_s))


class RateControl:
    """Body-rate PID (PX4 RateControl): rate setpoint, measured rate -> normalized torque (body)."""

    def __init__(self, gains: RateGains = RateGains()):
        self.g = gains
        self.reset()

    def reset(self) -> None:
        self.integral = [0.0, 0.0, 0.0]
        self._prev_rate: qm.Vec | None = None
        self._accel_lp = [0.0, 0.0, 0.0]
        self._lp_dt = -1.0
        self._lp_a = 0.0

    def update(self, rate_sp: qm.Vec, rate: qm.Vec, dt_s: float, landed: bool, saturated: bool) -> qm.Vec:
        g = self.g
        # angular acceleration: finite difference of the gyro, first-order low-pass (_kernels.rate_pid)
        have_prev = self._prev_rate is not None
        if have_prev and dt_s > 0.0 and dt_s != self._lp_dt:  # the coefficient changes with the loop period only
            self._lp_dt, self._lp_a = dt_s, 1.0 - math.exp(-2.0 * math.pi * g.dgyro_cutoff_hz * dt_s)
        rate = tuple(rate)
        out, accel_lp, integral = _k.rate_pid(
            tuple(rate_sp), rate, float(dt_s), self._prev_rate if have_prev else (0.0, 0.0, 0.0), have_prev,
            self._lp_a, tuple(self._accel_lp), tuple(self.integral), bool(landed), bool(saturated),
            g.p, g.i, g.d, g.int_lim, _k.SQUARE)
        self._prev_rate = rate
        self._accel_lp = list(accel_lp)
        self.integral = list(integral)
        return out

"""Sensor models of the emulated Pixhawk: IMU (noise, bias, saturation) and a mocap-fed estimate.

Pure: the caller passes the true state and the time; randomness comes from a seeded generator.
Frames: world NWU, body FLU; the MAVLink boundary converts to NED/FRD.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from collections.abc import Sequence

import numpy as np

from arq_contracts.types import GRAVITY_M_S2, ImuSample

from . import qmath as qm


@dataclass(frozen=True)
class ImuConfig:
    """Pixhawk 4 Mini class IMU (ICM-20689/BMI055): ranges and white noise per sample at rate_hz."""

    accel_range_m_s2: float = 16.0 * GRAVITY_M_S2
    gyro_range_rad_s: float = math.radians(2000.0)
    # ~150 ug/sqrt(Hz) and ~0.01 deg/s/sqrt(Hz) integrated over a 250 Hz bandwidth
    accel_noise_m_s2: float = 0.025
    gyro_noise_rad_s: float = 0.003
    # residual (post-calibration) turn-on biases, drawn once per run
    accel_bias_sigma_m_s2: float = 0.02
    gyro_bias_sigma_rad_s: float = 0.001


class ImuModel:
    """True specific force and rate -> what the IMU reports (noisy, biased, clipped at its range)."""

    def __init__(self, config: ImuConfig = ImuConfig(), rng: np.random.Generator | None = None):
        self.cfg = config
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.accel_bias = self.rng.normal(0.0, config.accel_bias_sigma_m_s2, 3).tolist()
        self.gyro_bias = self.rng.normal(0.0, config.gyro_bias_sigma_rad_s, 3).tolist()
        self.saturated = False
        self._block: list[list[float]] = []
        self._k = 0

    def _noise(self) -> list[float]:
        """Six standard normals; drawn in blocks (numpy per-call cost dominates at 1 kHz)."""
        if self._k >= len(self._block):
            self._block = self.rng.normal(0.0, 1.0, (256, 6)).tolist()
            self._k = 0
        row = self._block[self._k]
        self._k += 1
        return row

    def sample(self, t_s: float, q_wxyz: Sequence[float], accel_nwu_m_s2: Sequence[float],
               omega_flu_rad_s: Sequence[float]) -> ImuSample:
        """q_wxyz: body FLU -> world NWU; accel_nwu_m_s2: true kinematic acceleration of the body."""
        c = self.cfg
        f_world = (float(accel_nwu_m_s2[0]), float(accel_nwu_m_s2[1]), float(accel_nwu_m_s2[2]) + GRAVITY_M_S2)
        f_body = qm.qrotate_inv((float(q_wxyz[0]), float(q_wxyz[1]), float(q_wxyz[2]), float(q_wxyz[3])), f_world)
        n = self._noise()
        ab, gb = self.accel_bias, self.gyro_bias
        ar, gr = c.accel_range_m_s2, c.gyro_range_rad_s
        na, ng = c.accel_noise_m_s2, c.gyro_noise_rad_s
        w0, w1, w2 = (omega_flu_rad_s.tolist() if type(omega_flu_rad_s) is np.ndarray
                      else [float(v) for v in omega_flu_rad_s])
        a0 = f_body[0] + ab[0] + na * n[0]
        a1 = f_body[1] + ab[1] + na * n[1]
        a2 = f_body[2] + ab[2] + na * n[2]
        g0 = w0 + gb[0] + ng * n[3]
        g1 = w1 + gb[1] + ng * n[4]
        g2 = w2 + gb[2] + ng * n[5]
        self.saturated = (abs(a0) > ar or abs(a1) > ar or abs(a2) > ar
                          or abs(g0) > gr or abs(g1) > gr or abs(g2) > gr)
        clamp = qm.clamp
        acc_t = (clamp(a0, -ar, ar), clamp(a1, -ar, ar), clamp(a2, -ar, ar))
        gyr_t = (clamp(g0, -gr, gr), clamp(g1, -gr, gr), clamp(g2, -gr, gr))
        return ImuSample(t_s=t_s, accel_flu_m_s2=acc_t, gyro_flu_rad_s=gyr_t)


@dataclass(frozen=True)
class MocapConfig:
    """Motion capture feeding the estimator (the paper's Vicon-like setup at 200 Hz)."""

    rate_hz: float = 200.0
    pos_noise_m: float = 0.001
    att_noise_rad: float = math.radians(0.2)
    vel_noise_m_s: float = 0.01


@dataclass(frozen=True)
class Estimate:
    """The autopilot's state estimate, world NWU / body FLU (what LOCAL_POSITION_NED etc. report)."""

    t_s: float
    pos_nwu_m: qm.Vec
    vel_nwu_m_s: qm.Vec
    acc_nwu_m_s2: qm.Vec
    q_wxyz: qm.Q
    omega_flu_rad_s: qm.Vec
    valid: bool


class MocapEstimator:
    """Samples the truth at the mocap rate with small noise; rates come from the gyro every call.

    Between mocap samples the estimate is held (zero-order), as a fused mocap estimate with a
    200 Hz innovation rate would look to a 30-250 Hz telemetry reader. Acceleration is the
    world-frame specific force from the IMU minus gravity (what PX4's EKF reports as acceleration).
    """

    def __init__(self, config: MocapConfig = MocapConfig(), rng: np.random.Generator | None = None):
        self.cfg = config
        self.rng = rng if rng is not None else np.random.default_rng(1)
        self._period_s = 1.0 / config.rate_hz
        self._next_s = 0.0
        self._held: tuple[qm.Vec, qm.Vec, qm.Q] | None = None
        self._block: list[list[float]] = []
        self._k = 0

    def _noise(self) -> list[float]:
        """Nine standard normals per mocap sample, drawn in blocks: normal(0, 1, (256, 9)) gives the
        values that 256 calls of normal(0, 1, 9) would, in the same order (one numpy call, not 256)."""
        if self._k >= len(self._block):
            self._block = self.rng.normal(0.0, 1.0, (256, 9)).tolist()
            self._k = 0
        row = self._block[self._k]
        self._k += 1
        return row

    def update(self, t_s: float, pos_nwu_m: Sequence[float], vel_nwu_m_s: Sequence[float], q_wxyz: Sequence[float],
               imu: ImuSample) -> Estimate:
        c = self.cfg
        if self._held is None or t_s + 1e-9 >= self._next_s:
            n = self._noise()
            pos = tuple(float(pos_nwu_m[i]) + c.pos_noise_m * n[i] for i in range(3))
            vel = tuple(float(vel_nwu_m_s[i]) + c.vel_noise_m_s * n[3 + i] for i in range(3))
            dq = (1.0, 0.5 * c.att_noise_rad * n[6], 0.5 * c.att_noise_rad * n[7], 0.5 * c.att_noise_rad * n[8])
            q = qm.qnormalize(qm.qmul(tuple(float(x) for x in q_wxyz), dq))
            self._held = (pos, vel, q)
            # schedule on the grid (no drift): next multiple of the period after t
            self._next_s = (math.floor(t_s / self._period_s + 1e-6) + 1) * self._period_s
        pos, vel, q = self._held
        f_w = qm.qrotate(q, imu.accel_flu_m_s2)
        acc = (f_w[0], f_w[1], f_w[2] - GRAVITY_M_S2)
        return Estimate(t_s, pos, vel, acc, q, imu.gyro_flu_rad_s, True)

"""An emulated GNSS receiver, as PX4 SITL's simulated GPS (SIH): ground truth plus an error at
`rate_hz`, a 3D fix with a fixed satellite count and accuracies. The position error is what a receiver
shows: a slowly wandering offset (first-order Gauss-Markov, `sigma_h_m` / `sigma_v_m` with correlation
time `tau_s`) plus millimetre white noise, so consecutive fixes differ by millimetres to centimetres and a track's length
(pymavlink's mavsummarize, mavflighttime) is the distance flown, not the noise.

Why the emulated PX4 has one: MAVSDK judges a global position usable (health.is_global_position_ok) only when
SYS_STATUS reports a present, enabled and healthy GPS, and PX4 sets that bit only while EKF2 fuses
GNSS (commander estimatorCheck: `CS_GNSS_POS`). With motion capture alone PX4 publishes a global
position about its origin but never that bit, so MAVSDK's examples wait for ever; PX4 SITL has a
simulated GNSS, which is why they fly there. `serve` has the receiver on by default (`--gnss off` is
PX4 with motion capture only); in process (`Lockstep`, the experiments) it is off, so the companion
link and the seeded results are those of the paper's motion-capture lab.

The estimate stays the motion-capture one (EKF2 with both weighs the millimetre mocap far above a
metre-level GNSS); the receiver only feeds GPS_RAW_INT and the GPS health bit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from collections.abc import Sequence

import numpy as np


@dataclass(frozen=True)
class GnssConfig:
    enabled: bool = False
    rate_hz: float = 10.0  # PX4 SIH's GPS
    sigma_h_m: float = 0.3  # horizontal wandering error, each axis (1 sigma)
    sigma_v_m: float = 0.5
    tau_s: float = 120.0  # its correlation time
    sigma_white_m: float = 0.005  # white noise on top, each axis (epoch to epoch, as a receiver's carrier-smoothed fix)
    sigma_vel_m_s: float = 0.05
    satellites: int = 10  # what PX4 SITL reports
    hdop: float = 0.7
    vdop: float = 1.1

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and 0.1 <= self.rate_hz <= 100.0):
            raise ValueError(f"GNSS rate must be 0.1..100 Hz, got {self.rate_hz!r}")
        if not (math.isfinite(self.tau_s) and self.tau_s > 0):
            raise ValueError(f"GNSS error correlation time must be > 0 s, got {self.tau_s!r}")


@dataclass(frozen=True)
class GnssSample:
    """One fix: world NWU position and velocity (truth + noise), with its quality figures."""

    t_s: float
    pos_nwu_m: tuple[float, float, float]
    vel_nwu_m_s: tuple[float, float, float]
    fix_type: int  # GPS_FIX_TYPE: 3 = 3D
    satellites: int
    eph_m: float  # 1-sigma horizontal accuracy
    epv_m: float
    speed_acc_m_s: float
    hdop: float
    vdop: float


GPS_FIX_TYPE_3D = 3


class GnssModel:
    """Samples at rate_hz on the simulation-time grid; `sample` returns None between fixes."""

    def __init__(self, cfg: GnssConfig, rng: np.random.Generator):
        self.cfg = cfg
        self.rng = rng
        self._period_s = 1.0 / cfg.rate_hz
        self._next_s = 0.0
        self._a = math.exp(-self._period_s / cfg.tau_s)
        sig = (cfg.sigma_h_m, cfg.sigma_h_m, cfg.sigma_v_m)
        self._sig = sig
        self._bias = [s_ * float(rng.standard_normal()) for s_ in sig]  # stationary from the start

    def sample(self, t_s: float, pos_nwu_m: Sequence[float], vel_nwu_m_s: Sequence[float]) -> GnssSample | None:
        if t_s + 1e-9 < self._next_s:
            return None
        self._next_s += self._period_s
        if self._next_s <= t_s:
            self._next_s = t_s + self._period_s
        c = self.cfg
        n = self.rng.standard_normal(9)
        k = math.sqrt(1.0 - self._a * self._a)
        self._bias = [self._a * b + k * s_ * n[i] for i, (b, s_) in enumerate(zip(self._bias, self._sig))]
        p = tuple(float(pos_nwu_m[i]) + self._bias[i] + c.sigma_white_m * n[3 + i] for i in range(3))
        v = tuple(float(vel_nwu_m_s[i]) + c.sigma_vel_m_s * n[6 + i] for i in range(3))
        return GnssSample(t_s, p, v, GPS_FIX_TYPE_3D, c.satellites, c.sigma_h_m * math.sqrt(2.0), c.sigma_v_m,
                          c.sigma_vel_m_s, c.hdop, c.vdop)  # type: ignore[arg-type]

"""An emulated GNSS receiver, as PX4 SITL's simulated GPS (SIH): ground truth plus white noise at
`rate_hz`, a 3D fix with a fixed satellite count and accuracies.

Why the emulated PX4 has one: MAVSDK (and QGroundControl) judge a global position usable only when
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

import numpy as np


@dataclass(frozen=True)
class GnssConfig:
    enabled: bool = False
    rate_hz: float = 10.0  # PX4 SIH's GPS
    sigma_h_m: float = 0.3  # horizontal noise per sample, each axis
    sigma_v_m: float = 0.5
    sigma_vel_m_s: float = 0.05
    satellites: int = 10  # what PX4 SITL reports
    hdop: float = 0.7
    vdop: float = 1.1

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and 0.1 <= self.rate_hz <= 100.0):
            raise ValueError(f"GNSS rate must be 0.1..100 Hz, got {self.rate_hz!r}")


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

    def sample(self, t_s: float, pos_nwu_m, vel_nwu_m_s) -> GnssSample | None:
        if t_s + 1e-9 < self._next_s:
            return None
        self._next_s += self._period_s
        if self._next_s <= t_s:
            self._next_s = t_s + self._period_s
        c = self.cfg
        n = self.rng.standard_normal(6)
        p = (float(pos_nwu_m[0]) + c.sigma_h_m * n[0], float(pos_nwu_m[1]) + c.sigma_h_m * n[1],
             float(pos_nwu_m[2]) + c.sigma_v_m * n[2])
        v = tuple(float(vel_nwu_m_s[i]) + c.sigma_vel_m_s * n[3 + i] for i in range(3))
        return GnssSample(t_s, p, v, GPS_FIX_TYPE_3D, c.satellites, c.sigma_h_m * math.sqrt(2.0), c.sigma_v_m,
                          c.sigma_vel_m_s, c.hdop, c.vdop)  # type: ignore[arg-type]

"""Kalman filter of the four arm lengths: state per arm x_j = [l_j (m), dl_j/dt (m/s)], body frame along e_j.

Model (the same for every arm, the reference being filterpy's KalmanFilter, see `reference_filter`):
  constant velocity driven by white acceleration of spectral density q [m^2/s^3] (exact discretization)
      F(dt) = [[1, dt], [0, 1]],   Q(dt) = q * [[dt^3/3, dt^2/2], [dt^2/2, dt]]
  measurement z = l_j + v, v ~ N(0, r_j) with r_j from the calibration's local slope (volts noise and
  quantization seen through |dV/dl|), so the filter trusts the sensor where the field is steep.

Because Q is the exact discretization, one predict over k frame periods equals k predicts without an
update: a sequence gap is handled by predicting over the Nano-clock interval and skipping the update.

The per-frame path does the 2x2 algebra in closed form on Python floats for the four arms (no numpy
call overhead): ~10x cheaper than four filterpy filters, and equal to them to rounding (tested).
"""
from __future__ import annotations

from dataclasses import dataclass
from collections.abc import Sequence
from typing import TYPE_CHECKING

from arq_contracts.errors import require_positive
from arq_contracts.types import N_ARMS

if TYPE_CHECKING:
    from filterpy.kalman import KalmanFilter


@dataclass(frozen=True)
class ArmFilterConfig:
    """Tuning of the arm filter (docs/hall.md: rationale).

    accel_psd_m2_s3: q, spectral density of the white acceleration driving l_j. 0.05 gives a ~60 Hz
        position bandwidth at free length with 5 mV sensor noise ((q / (r dt))^(1/4)); a sweep on the
        compliant dynamics (docs/hall.md) found 0.02-0.05 best for detection latency: lower q lags
        the contact, higher q lets more rate noise into the damper force b_l * dl/dt.
    init_length_sigma_m, init_rate_sigma_m_s: 1-sigma of the prior at (re)start, around free length, rest.
    """

    accel_psd_m2_s3: float = 0.05
    init_length_sigma_m: float = 5e-3
    init_rate_sigma_m_s: float = 0.5

    def __post_init__(self) -> None:
        require_positive("accel_psd_m2_s3", self.accel_psd_m2_s3)
        require_positive("init_length_sigma_m", self.init_length_sigma_m)
        require_positive("init_rate_sigma_m_s", self.init_rate_sigma_m_s)


class ArmFilter:
    """Four independent constant-velocity Kalman filters, stacked, on plain floats.

    `l`, `ldot`: lists of 4 estimates [m], [m/s]; `p00`, `p01`, `p11`: covariance entries per arm.
    """

    __slots__ = ("q", "l", "ldot", "p00", "p01", "p11", "_cfg")

    def __init__(self, free_length_m: float, config: ArmFilterConfig | None = None) -> None:
        self._cfg = config or ArmFilterConfig()
        self.q = self._cfg.accel_psd_m2_s3
        self.reset_all(free_length_m)

    def reset_all(self, free_length_m: float) -> None:
        """Prior for every arm: at free length, at rest, with the configured uncertainty."""
        self.l = [float(free_length_m)] * N_ARMS
        self.ldot = [0.0] * N_ARMS
        self.p00 = [self._cfg.init_length_sigma_m**2] * N_ARMS
        self.p01 = [0.0] * N_ARMS
        self.p11 = [self._cfg.init_rate_sigma_m_s**2] * N_ARMS

    def reset_arm(self, j: int, length_m: float) -> None:
        """Prior for arm index j (0..3) only (after a sensor fault clears)."""
        self.l[j] = float(length_m)
        self.ldot[j] = 0.0
        self.p00[j] = self._cfg.init_length_sigma_m**2
        self.p01[j] = 0.0
        self.p11[j] = self._cfg.init_rate_sigma_m_s**2

    def predict(self, dt_s: float) -> None:
        """Propagate all arms by dt_s [s] (> 0)."""
        q = self.q
        dt2 = dt_s * dt_s
        q00 = q * dt2 * dt_s / 3.0
        q01 = q * dt2 / 2.0
        q11 = q * dt_s
        l, ld, p00, p01, p11 = self.l, self.ldot, self.p00, self.p01, self.p11
        for j in range(N_ARMS):
            a11 = p11[j]
            a01 = p01[j]
            l[j] += dt_s * ld[j]
            p00[j] += 2.0 * dt_s * a01 + dt2 * a11 + q00
            p01[j] = a01 + dt_s * a11 + q01
            p11[j] = a11 + q11

    def update(self, z_m: Sequence[float], r_m2: Sequence[float], use: Sequence[bool]) -> None:
        """Measurement update with lengths z_m [m] and variances r_m2 [m^2]; arms with use[j] False are skipped."""
        l, ld, p00, p01, p11 = self.l, self.ldot, self.p00, self.p01, self.p11
        for j in range(N_ARMS):
            if not use[j]:
                continue
            a00 = p00[j]
            a01 = p01[j]
            s = a00 + r_m2[j]
            k0 = a00 / s
            k1 = a01 / s
            y = z_m[j] - l[j]
            l[j] += k0 * y
            ld[j] += k1 * y
            p11[j] -= k1 * a01
            p00[j] = (1.0 - k0) * a00
            p01[j] = (1.0 - k0) * a01


def reference_filter(free_length_m: float, config: ArmFilterConfig | None = None) -> KalmanFilter:
    """The same model for one arm as a filterpy KalmanFilter (the reference the fast path is tested against).

    Call `ref_predict(kf, dt_s, q)` before each `kf.update(z, R=r)`; returns the KalmanFilter.
    """
    import numpy as np
    from filterpy.kalman import KalmanFilter

    cfg = config or ArmFilterConfig()
    kf = KalmanFilter(dim_x=2, dim_z=1)
    kf.x = np.array([[free_length_m], [0.0]])
    kf.P = np.diag([cfg.init_length_sigma_m**2, cfg.init_rate_sigma_m_s**2])
    kf.H = np.array([[1.0, 0.0]])
    return kf


def ref_predict(kf: KalmanFilter, dt_s: float, q: float) -> None:
    """filterpy predict with F(dt) and the exact white-acceleration Q(dt) (filterpy.common.Q_continuous_white_noise)."""
    import numpy as np
    from filterpy.common import Q_continuous_white_noise

    kf.F = np.array([[1.0, dt_s], [0.0, 1.0]])
    kf.Q = Q_continuous_white_noise(dim=2, dt=dt_s, spectral_density=q)
    kf.predict()

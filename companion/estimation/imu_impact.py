"""Accelerometer-based impact detection for the rigid robot (Quad), from HIGHRES_IMU-like samples.

The accelerometer measures specific force s = (thrust + contact + drag) / m in the body frame (FLU).
Rotor thrust acts along +z body, so in free flight s ~ [0, 0, T/m] (rotor drag, ignored in the model,
adds < 1 m/s^2). A contact adds F_c / m. The residual r = s - [0, 0, T/m] (T/m from the commanded
thrust when given, else the z axis is left out) is the contact's specific force; an impact is
declared when |r| > accel_threshold_m_s2 on confirm_samples consecutive samples. The contact
pushes the robot away from the obstacle, so the direction towards the contact is -r / |r|.
A Pixhawk 4 Mini accelerometer clips at 16 g per axis; clipped axes still give the right sign.
The approach speed is the largest velocity component towards the contact over the last
prior_window_s: by the time the accelerometer fires the contact has already slowed the robot, and
the velocity estimate lags the contact (as in the Hall detector, impact.py).
"""
from __future__ import annotations

import collections
import math
from dataclasses import dataclass
from collections.abc import Sequence

from arq_contracts.errors import require_positive
from companion.rotation import quat_rotate
from arq_contracts.types import ImpactEvent, ImpactSource, ImuSample


@dataclass(frozen=True)
class ImuImpactConfig:
    """accel_threshold_m_s2: 3 g, above aggressive free flight (< 1 g lateral) and below the 100-235
    m/s^2 of Quad's wall impacts (Table III). Re-arm after rearm_time_s below rearm_accel_m_s2."""

    accel_threshold_m_s2: float = 30.0
    confirm_samples: int = 1
    rearm_accel_m_s2: float = 10.0
    rearm_time_s: float = 0.3
    #: Robot mass [kg] for ImpactEvent.force_N = mass * |r| (0: force not estimated).
    mass_kg: float = 0.0
    #: Velocities of this window before the detection [s] give the approach speed (see module doc).
    prior_window_s: float = 0.05

    def __post_init__(self) -> None:
        require_positive("accel_threshold_m_s2", self.accel_threshold_m_s2)
        require_positive("rearm_time_s", self.rearm_time_s)
        require_positive("prior_window_s", self.prior_window_s)
        if self.confirm_samples < 1:
            raise ValueError("confirm_samples must be >= 1")


class ImuImpactDetector:
    """ImuImpactDetector(config).update(imu, q_wxyz, thrust_per_mass_m_s2=None, vel_nwu_m_s=None) -> ImpactEvent | None."""

    def __init__(self, config: ImuImpactConfig | None = None) -> None:
        self.cfg = config or ImuImpactConfig()
        self._count = 0
        self._armed = True
        self._quiet_since: float | None = None
        self.last_residual_m_s2: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._vel_hist: collections.deque = collections.deque(maxlen=1024)  # (t_s, vel_nwu_m_s)

    def update(self, imu: ImuSample, q_wxyz: Sequence[float], thrust_per_mass_m_s2: float | None = None,
               vel_nwu_m_s: Sequence[float] | None = None) -> ImpactEvent | None:
        cfg = self.cfg
        hist = self._vel_hist
        if vel_nwu_m_s is not None:
            hist.append((imu.t_s, tuple(float(c) for c in vel_nwu_m_s)))
        while hist and imu.t_s - hist[0][0] > cfg.prior_window_s:
            hist.popleft()
        ax, ay, az = (float(c) for c in imu.accel_flu_m_s2)
        rz = az - thrust_per_mass_m_s2 if thrust_per_mass_m_s2 is not None else 0.0
        r = (ax, ay, rz)
        self.last_residual_m_s2 = r
        mag = math.sqrt(ax * ax + ay * ay + rz * rz)
        if not self._armed:
            if mag < cfg.rearm_accel_m_s2:
                if self._quiet_since is None:
                    self._quiet_since = imu.t_s
                elif imu.t_s - self._quiet_since >= cfg.rearm_time_s:
                    self._armed, self._quiet_since = True, None
            else:
                self._quiet_since = None
            return None
        self._count = self._count + 1 if mag > cfg.accel_threshold_m_s2 else 0
        if self._count < cfg.confirm_samples:
            return None
        self._count = 0
        self._armed = False
        d_flu = (-ax / mag, -ay / mag, -rz / mag)
        d_nwu = quat_rotate(q_wxyz, d_flu)
        speed = max((sum(v[i] * d_nwu[i] for i in range(3)) for _, v in hist), default=0.0)
        speed = max(0.0, speed)
        return ImpactEvent(t_s=imu.t_s, source=ImpactSource.IMU, direction_flu=d_flu, direction_nwu=d_nwu,
                           arms=(), force_N=cfg.mass_kg * mag, speed_m_s=speed)

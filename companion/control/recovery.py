"""Collision recovery supervisor: NOMINAL -> IMPACT -> RECOVER -> HOVER (Section IV, eq. 17).

On a detected impact the recovery setpoint is placed a constant distance L_c back from the contact
along the estimated impact direction f_c^0 (unit vector from the robot towards the obstacle):

    p_r = p_c - L_c f_c^0                                                (eq. 17, world NWU)

with p_c the robot's position when the impact is detected. The reference handed to the tracking
controller is a minimum-jerk move from p_c to p_r that starts at rest: the position reference does
not jump (jump-free handover from the mission trajectory), while the velocity reference drops to
zero at once -- the obstacle has already stopped the robot, and the remaining velocity error is
what the geometric controller turns into the aggressive pitch-back the paper shows (-66 deg).

Phases:
  NOMINAL  the mission's reference passes through.
  IMPACT   from detection while the contact lasts (Hall deflection above the release level) or at most
           `impact_phase_max_s` (IMU detection cannot see release).
  RECOVER  same reference, until within settle_pos_m of p_r and slower than settle_vel_m_s for
           settle_dwell_s, or `recover_timeout_s` (then a warning).
  HOVER    hold p_r. The mission decides what follows (it reads `recovered_at_s`).
A new detection more than `rearm_s` after the last one restarts IMPACT from the new position.
Pure: time is passed in.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING

import numpy as np

from companion.control.trajectory import MinJerk
from arq_contracts.types import FlatOutput, ImpactEvent, VehicleState

if TYPE_CHECKING:
    from numpy.typing import ArrayLike
    from companion.config import RecoveryConfig


class Phase(str, Enum):
    NOMINAL = "nominal"
    IMPACT = "impact"
    RECOVER = "recover"
    HOVER = "hover"


@dataclass(frozen=True)
class RecoveryParams:
    recovery_distance_m: float = 0.1
    recovery_duration_s: float = 0.6
    impact_phase_max_s: float = 0.25
    settle_pos_m: float = 0.15
    settle_vel_m_s: float = 0.2
    settle_dwell_s: float = 0.3
    recover_timeout_s: float = 5.0
    rearm_s: float = 0.3

    @staticmethod
    def from_config(rc: RecoveryConfig) -> "RecoveryParams":
        return RecoveryParams(**{k: getattr(rc, k) for k in RecoveryParams.__dataclass_fields__})


def recovery_setpoint(contact_pos_nwu_m: ArrayLike, direction_nwu: ArrayLike, distance_m: float) -> np.ndarray:
    """Eq. (17): p_r = p_c - L_c f_c^0 (direction normalized here)."""
    d = np.asarray(direction_nwu, dtype=float)
    n = np.linalg.norm(d)
    if not n > 0:
        return np.asarray(contact_pos_nwu_m, dtype=float).copy()
    return np.asarray(contact_pos_nwu_m, dtype=float) - distance_m * d / n


class RecoverySupervisor:
    """update(t_s, state, nominal_ref, event, contact_active) -> FlatOutput; `phase` tells where it is."""

    def __init__(self, params: RecoveryParams):
        self.p = params
        self.phase = Phase.NOMINAL
        self.impacts: list[ImpactEvent] = []
        self.setpoint_nwu_m: np.ndarray | None = None
        self.recovered_at_s: float | None = None
        self.timed_out = False
        self._t_impact = -np.inf
        self._ref: MinJerk | None = None
        self._settled_since: float | None = None
        self._warnings: list[str] = []

    def take_warnings(self) -> list[str]:
        w, self._warnings = self._warnings, []
        return w

    @property
    def last_impact_s(self) -> float:
        return self._t_impact

    def _start(self, t_s: float, state: VehicleState, event: ImpactEvent, yaw_rad: float) -> None:
        p_c = np.asarray(state.pos_nwu_m, dtype=float)
        p_r = recovery_setpoint(p_c, event.direction_nwu, self.p.recovery_distance_m)
        self.setpoint_nwu_m = p_r
        self._ref = MinJerk(t_s, tuple(p_c), tuple(p_r), self.p.recovery_duration_s, yaw_rad)
        self._t_impact = t_s
        self._settled_since = None
        self.recovered_at_s = None
        self.timed_out = False
        self.phase = Phase.IMPACT
        self.impacts.append(event)

    def update(self, t_s: float, state: VehicleState, nominal_ref: FlatOutput,
               event: ImpactEvent | None = None, contact_active: bool | None = None) -> FlatOutput:
        if event is not None and t_s - self._t_impact >= self.p.rearm_s:
            yaw = nominal_ref.yaw_rad if self._ref is None else self._ref.yaw_rad
            self._start(t_s, state, event, yaw)
        if self.phase is Phase.NOMINAL:
            return nominal_ref
        assert self._ref is not None and self.setpoint_nwu_m is not None
        since = t_s - self._t_impact
        if self.phase is Phase.IMPACT:
            released = contact_active is False
            if released or since >= self.p.impact_phase_max_s:
                self.phase = Phase.RECOVER
        if self.phase is Phase.RECOVER:
            err = float(np.linalg.norm(np.asarray(state.pos_nwu_m) - self.setpoint_nwu_m))
            speed = float(np.linalg.norm(state.vel_nwu_m_s))
            ref_done = t_s >= self._ref.end_time()
            if ref_done and err <= self.p.settle_pos_m and speed <= self.p.settle_vel_m_s:
                if self._settled_since is None:
                    self._settled_since = t_s
                if t_s - self._settled_since >= self.p.settle_dwell_s:
                    self.phase = Phase.HOVER
                    self.recovered_at_s = t_s
            else:
                self._settled_since = None
            if self.phase is Phase.RECOVER and since >= self.p.recover_timeout_s:
                self.phase = Phase.HOVER
                self.recovered_at_s = t_s
                self.timed_out = True
                self._warnings.append(
                    f"recovery timed out after {since:.1f} s ({err:.2f} m from the recovery setpoint); holding it")
        # HOVER holds p_r: the min-jerk reference has ended there, so the handover does not jump.
        return self._ref.update(t_s)

    def reset(self) -> None:
        """Back to NOMINAL (the mission moved on from the recovery hover)."""
        self.phase = Phase.NOMINAL
        self._ref = None

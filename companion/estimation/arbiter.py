"""Which impact detector to believe: Hall, Hall confirmed by the IMU, or the IMU alone.

The Hall chain is the fast detector (2-4 ms); the accelerometer is the slow one (4-12 ms) that needs
no serial line. The choice follows the Hall link's state:

| Hall link | mode | Hall event accepted when |
| --- | --- | --- |
| frames fresh, stream GOOD | HALL | the pre-impact velocity does not contradict its direction |
| frames fresh, stream DEGRADED | HALL_CONFIRMED | as above, and the IMU confirms it within `confirm_window_s` |
| silent for `hall_timeout_s`, or stream BAD | IMU | never (IMU events only) |

Silence is counted in time the companion was awake to see frames (`HallSilence`): each control
step adds its length, but at most `max_step_s`. A real stop is seen after hall_timeout_s of a
normally scheduled loop, as before; a scheduling gap of the companion itself (the process stalled
190 ms under load, its serial reader with it: the Nano's bytes wait in the kernel and arrive as one
late but complete burst) is not taken for a stopped Nano.

Contradiction by the pose: walls do not move, so a contact lies on the side the robot was moving
towards. If the fastest pre-impact velocity over `prior_window_s` has a component of at least
`min_check_speed_m_s` and the direction points away from it (v . d < -`max_away_m_s`), the event is
rejected. Confirmation by the IMU: the contact pushes the robot away from the obstacle, so the
accelerometer residual has a component along -d of at least `imu_confirm_m_s2` (or the IMU detector
fires). Mode changes are reported once each, as warnings naming the reason: a stop and a recovery
(both already settled: 100 ms of silence, 1 s of a clean stream) at once, a change for the worse by
the stream's health once it has held `announce_s`, so a fault gives one warning when it starts and
one when it has cleared. The mode itself always changes at once. Pure: time is passed in.
"""
from __future__ import annotations

import collections
import math
from dataclasses import dataclass
from enum import Enum

from arq_contracts.types import GRAVITY_M_S2, ImpactEvent, Vec3
from companion.estimation.hall_health import HallHealth


class DetectorMode(str, Enum):
    HALL = "hall"
    HALL_CONFIRMED = "hall_confirmed"
    IMU = "imu"


_RANK = {DetectorMode.HALL: 0, DetectorMode.HALL_CONFIRMED: 1, DetectorMode.IMU: 2}


@dataclass(frozen=True)
class ArbiterConfig:
    hall_timeout_s: float = 0.1
    prior_window_s: float = 0.05
    #: below this pre-impact speed the pose cannot contradict a direction [m/s]
    min_check_speed_m_s: float = 0.3
    #: a direction whose approach component is below -this is contradicted [m/s]
    max_away_m_s: float = 0.1
    confirm_window_s: float = 0.03
    #: accelerometer residual along -d that confirms a contact [m/s^2] (1 g: above hover noise, far
    #: below the 70-800 m/s^2 of the wall impacts in docs/results.md)
    imu_confirm_m_s2: float = GRAVITY_M_S2
    #: a mode made worse by the link's health is announced once it has held this long [s] (more than
    #: one health window: a fault that starts inside a window reads DEGRADED there and BAD in the
    #: next, which is one change for the operator, not two); the mode itself changes at once
    announce_s: float = 0.15
    #: on leaving HALL for a worse mode, an IMU event of the last this long [s] that no accepted event
    #: matched is taken then: the stream was already failing while it still counted as good (a fault is
    #: judged on the trailing 100 ms), and the IMU's contact fell in that blind spot
    imu_lookback_s: float = 0.15


class HallSilence:
    """silence.update(t_s, newest_frame_t_s) -> how long the Hall stream has been silent [s], or None
    before the first frame: the time since the newest frame's arrival stamp, except that a control
    step longer than `max_step_s` (the companion itself did not run) counts as `max_step_s`."""

    def __init__(self, max_step_s: float) -> None:
        self.max_step_s = max_step_s
        self.silent_s: float | None = None
        self._t_prev: float | None = None

    def update(self, t_s: float, newest_frame_t_s: float | None) -> float | None:
        dt = 0.0 if self._t_prev is None else max(t_s - self._t_prev, 0.0)
        self._t_prev = t_s
        if newest_frame_t_s is not None:
            self.silent_s = max(t_s - newest_frame_t_s, 0.0)
        elif self.silent_s is not None:
            self.silent_s += min(dt, self.max_step_s)
        return self.silent_s


@dataclass(frozen=True)
class ArbiterResult:
    event: ImpactEvent | None
    mode: DetectorMode
    warnings: tuple[str, ...] = ()
    rejected: tuple[str, ...] = ()


def _dot(a: Vec3, b: Vec3) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


class ImpactArbiter:
    """arbiter.update(t_s, ...) -> ArbiterResult: the accepted event (if any) and the current mode.

    hall_silent_s: HallSilence's figure (None: no frame yet).
    """

    def __init__(self, cfg: ArbiterConfig | None = None) -> None:
        self.cfg = cfg or ArbiterConfig()
        self.mode = DetectorMode.HALL
        self.mode_changes = 0
        self.rejections = 0
        self._vel_hist: collections.deque[tuple[float, Vec3]] = collections.deque(maxlen=512)
        self._pending: ImpactEvent | None = None
        self._stopped = True  # no frame yet
        self._announced = DetectorMode.HALL  # the mode the last warning told the operator about
        self._to_announce: tuple[float, DetectorMode, str] | None = None  # a worse mode, waiting to settle
        self._last_imu: ImpactEvent | None = None
        self._t_accepted = -math.inf  # time of the last event this arbiter passed on

    def _mode_for(self, hall_silent_s: float | None, health: HallHealth) -> tuple[DetectorMode, str]:
        if hall_silent_s is None or hall_silent_s > self.cfg.hall_timeout_s:
            return DetectorMode.IMU, "Hall data stopped"
        if health is HallHealth.BAD:
            return DetectorMode.IMU, "Hall stream bad (frames lost or damaged)"
        if health is HallHealth.DEGRADED:
            return DetectorMode.HALL_CONFIRMED, "Hall stream degraded"
        return DetectorMode.HALL, "Hall stream good"

    def _announce(self, mode: DetectorMode, why: str, warnings: list[str]) -> None:
        self._to_announce = None
        if mode is self._announced:
            return
        self._announced = mode
        action = {DetectorMode.IMU: "falling back to IMU impact detection",
                  DetectorMode.HALL_CONFIRMED: "Hall impacts need IMU confirmation",
                  DetectorMode.HALL: "Hall impact detection again"}[mode]
        warnings.append(f"{why}: {action}")

    def contradicted_by_pose(self, t_s: float, event: ImpactEvent) -> bool:
        """True when the pre-impact velocity points clearly away from the event's direction."""
        cfg = self.cfg
        recent = [v for tv, v in self._vel_hist if t_s - tv <= cfg.prior_window_s]
        if not recent:
            return False
        fastest = max(recent, key=lambda v: _dot(v, v))
        if math.sqrt(_dot(fastest, fastest)) < cfg.min_check_speed_m_s:
            return False
        return max(_dot(v, event.direction_nwu) for v in recent) < -cfg.max_away_m_s

    def update(self, t_s: float, *, flying: bool, hall_silent_s: float | None, health: HallHealth,
               hall_event: ImpactEvent | None, imu_event: ImpactEvent | None, vel_nwu_m_s: Vec3 | None,
               imu_residual_flu_m_s2: Vec3 | None) -> ArbiterResult:
        cfg = self.cfg
        if vel_nwu_m_s is not None:
            self._vel_hist.append((t_s, tuple(float(c) for c in vel_nwu_m_s)))
        warnings: list[str] = []
        rejected: list[str] = []
        mode, why = self._mode_for(hall_silent_s, health)
        stopped = hall_silent_s is None or hall_silent_s > cfg.hall_timeout_s
        if self._stopped and not stopped:
            why = "Hall data resumed" + ("" if mode is DetectorMode.HALL else f" ({why.lower()})")
        self._stopped = stopped
        if imu_event is not None:
            self._last_imu = imu_event
        late = None
        if mode is not self.mode:
            if self.mode is DetectorMode.HALL and flying:
                late = self._late_imu(t_s)
            self.mode = mode
            if flying:
                self.mode_changes += 1
                if stopped or _RANK[mode] < _RANK[self._announced]:
                    self._announce(mode, why, warnings)  # a stop (already 100 ms old), or a recovery (1 s settled)
                else:
                    self._to_announce = (t_s, mode, why)  # worse by health: said once it has settled
        if not flying:  # on the ground the mode follows silently (frames start arriving, warm-up)
            self._announced, self._to_announce = mode, None
        elif self._to_announce is not None:
            t_c, m, w = self._to_announce
            if m is not mode:
                self._to_announce = None  # superseded (a stop, a recovery) or back where it was
            elif t_s - t_c >= cfg.announce_s:
                self._announce(m, w, warnings)

        if mode is DetectorMode.IMU:
            self._pending = None
            return self._result(t_s, imu_event or late, mode, warnings, rejected)

        event = None
        if hall_event is not None:
            if self.contradicted_by_pose(t_s, hall_event):
                rejected.append("Hall impact rejected: its direction points away from the pre-impact velocity")
            elif mode is DetectorMode.HALL:
                event = hall_event
            else:
                self._pending = hall_event
        if mode is DetectorMode.HALL_CONFIRMED and self._pending is not None:
            p = self._pending
            along = None if imu_residual_flu_m_s2 is None else -_dot(imu_residual_flu_m_s2, p.direction_flu)
            if imu_event is not None or (along is not None and along >= cfg.imu_confirm_m_s2):
                event, self._pending = p, None
            elif t_s - p.t_s > cfg.confirm_window_s:
                rejected.append("Hall impact rejected: not confirmed by the IMU within "
                                f"{cfg.confirm_window_s * 1e3:.0f} ms (Hall stream degraded)")
                self._pending = None
        elif mode is DetectorMode.HALL:
            self._pending = None
        if event is None and mode is DetectorMode.HALL_CONFIRMED and self._pending is None:
            event = imu_event or late  # the IMU saw a contact the degraded Hall stream did not report
        return self._result(t_s, event, mode, warnings, rejected)

    def _late_imu(self, t_s: float) -> ImpactEvent | None:
        e = self._last_imu
        if e is None or t_s - e.t_s > self.cfg.imu_lookback_s or self._t_accepted >= e.t_s - self.cfg.imu_lookback_s:
            return None
        return e

    def _result(self, t_s: float, event: ImpactEvent | None, mode: DetectorMode, warnings: list[str],
                rejected: list[str]) -> ArbiterResult:
        if event is not None:
            self._t_accepted = t_s
        self.rejections += len(rejected)
        return ArbiterResult(event, mode, tuple(warnings), tuple(rejected))

"""The terminal-failure policy: a run that ends with the vehicle in the air hands it to PX4's LAND.

Whatever ends a run while the vehicle is armed and not landed -- the mission failed or did not
complete, the pose went stale, the detector was lost, the loop raised, the time limit, the autopilot
refused or did not acknowledge a command while its telemetry still arrives -- the shell
(companion/runtime.py, and the lockstep runner when asked) runs `SafeLanding` until the vehicle is
disarmed or the wait is over. It never disarms in the air: DISARM is asked for only once PX4
reports the vehicle landed, never forced, and PX4 refuses it in the air anyway.

PX4 lands on its own: AUTO.LAND descends at MPC_LAND_SPEED; its land detector declares landed
after low thrust and no vertical motion (ground contact, maybe landed, landed); COM_DISARM_LAND
disarms. The companion watches the height and escalates while the vehicle does not come down
(pressed against a wall, resting on an obstacle), using only what PX4 offers a companion:

 1. LAND: DO_SET_MODE AUTO.LAND, re-requested each second until the heartbeat shows LAND;
 2. no descent of `progress_m` within `stuck_s`: MAV_CMD_NAV_LAND, the other land order PX4 takes
    (Commander switches to AUTO.LAND for it too; it gets through where a mode change is refused);
 3. still none within stuck_s: HOLD for `hold_s` (position control again, which pulls the vehicle
    back from what it is pressed against, and a fresh start of the land detector), then 1 again;
until disarmed, or `max_wait_s`: then it gives up and the shell reports the vehicle ARMED in the air
(exit 6, a final line, `armed_in_air` in the JSON). Landed but still armed after `disarm_wait_s`
(COM_DISARM_LAND disabled): DISARM, not forced, once a second, for another disarm_wait_s. An operator's SIGINT/SIGTERM is not a failure: the
shell asks for HOLD as documented and does not run this. Pure: time is passed in.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from arq_contracts.types import AutopilotStatus, Request, VehicleState


class LandingOutcome(str, Enum):
    DISARMED = "disarmed"  # landed and disarmed: the run may end
    ARMED_ON_GROUND = "armed on the ground"  # landed, but PX4 did not disarm within the wait
    AIRBORNE = "airborne"  # gave up after max_wait_s: still armed, in the air
    LINK_LOST = "link lost"  # the autopilot went silent during the landing


@dataclass(frozen=True)
class SafeLandingConfig:
    #: a descent of less than this [m] within stuck_s is no progress
    progress_m: float = 0.1
    stuck_s: float = 5.0
    hold_s: float = 3.0
    disarm_wait_s: float = 5.0
    #: the whole landing is bounded by this [s]: 1 m at PX4's default 0.7 m/s takes 2 s, 20 m 30 s
    max_wait_s: float = 60.0
    request_retry_s: float = 1.0


def airborne(status: AutopilotStatus | None) -> bool:
    """Armed and not reported on the ground (PX4's EXTENDED_SYS_STATE landed_state)."""
    return status is not None and status.armed and not status.landed


@dataclass(frozen=True)
class LandingReport:
    outcome: LandingOutcome
    duration_s: float
    actions: tuple[str, ...]  # what was asked for, in order ("land", "nav_land", "hold", "disarm")
    height_m: float | None  # the last reported height (world NWU z) when it ended

    @property
    def ok(self) -> bool:
        return self.outcome is LandingOutcome.DISARMED


class SafeLanding:
    """landing.update(t_s, status, vehicle) -> the requests to send now; `done` and `report()` when over."""

    def __init__(self, t0_s: float, cfg: SafeLandingConfig | None = None) -> None:
        self.cfg = cfg or SafeLandingConfig()
        self.t0_s = t0_s
        self.step = Request.LAND  # the rung of the ladder: LAND -> NAV_LAND -> HOLD -> LAND ...
        self.outcome: LandingOutcome | None = None
        self.actions: list[str] = []
        self._t_step = t0_s
        self._t_asked: dict[Request, float] = {}
        self._z_ref: float | None = None  # the height progress is measured from, and since when
        self._t_ref = t0_s
        self._t_landed: float | None = None
        self._z: float | None = None
        self._t_end = t0_s

    @property
    def done(self) -> bool:
        return self.outcome is not None

    def report(self) -> LandingReport:
        return LandingReport(self.outcome or LandingOutcome.AIRBORNE, self._t_end - self.t0_s, tuple(self.actions),
                             self._z)

    def link_lost(self, t_s: float) -> None:
        self._finish(t_s, LandingOutcome.LINK_LOST)

    def _finish(self, t_s: float, outcome: LandingOutcome) -> None:
        self.outcome, self._t_end = outcome, t_s

    def _ask(self, t_s: float, req: Request, out: list[Request]) -> None:
        last = self._t_asked.get(req)
        if last is None or t_s - last >= self.cfg.request_retry_s:
            self._t_asked[req] = t_s
            out.append(req)
            self.actions.append(req.value)

    def _escalate(self, t_s: float, step: Request) -> None:
        self.step, self._t_step = step, t_s
        self._t_asked.pop(step, None)  # a new rung asks at once
        self._z_ref, self._t_ref = self._z, t_s

    def update(self, t_s: float, status: AutopilotStatus | None, vehicle: VehicleState | None) -> list[Request]:
        cfg = self.cfg
        out: list[Request] = []
        if self.done:
            return out
        if vehicle is not None:
            self._z = float(vehicle.pos_nwu_m[2])
        if status is not None and not status.armed:
            self._finish(t_s, LandingOutcome.DISARMED)
            return out
        if t_s - self.t0_s > cfg.max_wait_s:
            on_ground = status is not None and status.landed
            self._finish(t_s, LandingOutcome.ARMED_ON_GROUND if on_ground else LandingOutcome.AIRBORNE)
            return out
        if status is not None and status.landed:
            # on the ground: PX4 disarms after COM_DISARM_LAND; if it does not, ask (never forced)
            self._t_landed = t_s if self._t_landed is None else self._t_landed
            on_ground_s = t_s - self._t_landed
            if on_ground_s >= 2 * cfg.disarm_wait_s:
                self._finish(t_s, LandingOutcome.ARMED_ON_GROUND)  # on the ground: nothing left to escalate
            elif on_ground_s >= cfg.disarm_wait_s:
                self._ask(t_s, Request.DISARM, out)
            return out
        self._t_landed = None
        # progress: the height came down by progress_m since the reference
        if self._z is not None and (self._z_ref is None or self._z < self._z_ref - cfg.progress_m):
            self._z_ref, self._t_ref = self._z, t_s
        stuck = t_s - self._t_ref >= cfg.stuck_s
        if self.step is Request.LAND:
            if stuck:
                self._escalate(t_s, Request.NAV_LAND)
            elif status is None or status.mode != "LAND":
                self._ask(t_s, Request.LAND, out)
        if self.step is Request.NAV_LAND:
            if stuck and t_s > self._t_step:
                self._escalate(t_s, Request.HOLD)
            else:
                self._ask(t_s, Request.NAV_LAND, out)  # re-sent each second: PX4 accepts it in LAND too
                return out
        if self.step is Request.HOLD:
            if t_s - self._t_step >= cfg.hold_s:
                self._escalate(t_s, Request.LAND)
                self._ask(t_s, Request.LAND, out)
            elif status is None or status.mode != "HOLD":
                self._ask(t_s, Request.HOLD, out)
        return out


@dataclass(frozen=True)
class VehicleAtExit:
    """The autopilot's last report when the companion exits (None: never heard)."""

    armed: bool | None = None
    in_air: bool | None = None
    mode: str | None = None
    height_m: float | None = None  # world NWU z of the last pose

    @property
    def armed_in_air(self) -> bool:
        return bool(self.armed) and self.in_air is not False

    def to_json(self) -> dict:
        return {"armed": self.armed, "in_air": self.in_air, "mode": self.mode, "height_m": self.height_m}

    @staticmethod
    def of(status: AutopilotStatus | None, vehicle: VehicleState | None) -> "VehicleAtExit":
        if status is None:
            return VehicleAtExit(height_m=float(vehicle.pos_nwu_m[2]) if vehicle is not None else None)
        return VehicleAtExit(status.armed, airborne(status) if status.armed else False, status.mode,
                             float(vehicle.pos_nwu_m[2]) if vehicle is not None else None)


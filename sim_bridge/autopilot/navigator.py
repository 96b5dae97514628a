"""PX4's navigator for the emulated autopilot: AUTO.MISSION, AUTO.RTL and DO_REPOSITION in HOLD,
as trajectory setpoints for the position controller (world NWU, z up, metres; pure, time passed in).

What it copies from PX4 (src/modules/navigator, mc_pos_control's auto flight task):
- a mission is a list of `NavItem`s (the MAVLink boundary converts lat/lon/alt to local NWU);
  waypoints are reached within their acceptance radius (NAV_ACC_RAD if none) horizontally and
  NAV_MC_ALT_RAD vertically, then held for their hold time; a mission started on the ground climbs
  first to the first item's altitude (at least MIS_TAKEOFF_ALT), as PX4 inserts a takeoff;
- takeoff climbs vertically at MPC_TKO_SPEED; land flies to the item's position, then descends at
  MPC_Z_V_AUTO_DN above MPC_LAND_ALT1, MPC_LAND_SPEED below MPC_LAND_ALT2, interpolated between;
- DO_CHANGE_SPEED sets the horizontal cruise speed (MPC_XY_CRUISE by default, at most MPC_XY_VEL_MAX);
- RTL (rtl_direct.cpp): return altitude from RTL_RETURN_ALT and the cone RTL_CONE_ANG / RTL_MIN_DIST
  (RTL::computeReturnAltitude), climb, fly home, descend to RTL_DESCEND_ALT, wait RTL_LAND_DELAY, land;
- DO_REPOSITION: fly to the point and hold there (HOLD mode).

Where it differs: the path between two points is a straight line flown with a trapezoidal speed
profile (acceleration MPC_ACC_HOR / MPC_ACC_UP_MAX / MPC_ACC_DOWN_MAX) that stops at every waypoint;
PX4's jerk-limited trajectory smooths the corners of fly-through waypoints instead. The heading is kept
(or set by the item's yaw), where PX4 (MPC_YAW_MODE 0) turns to face the next waypoint.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

from .position import NAN, NAN3, TrajectorySetpoint

Vec = tuple[float, float, float]


class ItemKind(Enum):
    WAYPOINT = "waypoint"  # NAV_WAYPOINT
    TAKEOFF = "takeoff"  # NAV_TAKEOFF
    LAND = "land"  # NAV_LAND
    LOITER_TIME = "loiter_time"  # NAV_LOITER_TIME
    LOITER_UNLIM = "loiter_unlim"  # NAV_LOITER_UNLIM
    RTL = "rtl"  # NAV_RETURN_TO_LAUNCH
    CHANGE_SPEED = "change_speed"  # DO_CHANGE_SPEED
    DELAY = "delay"  # NAV_DELAY / CONDITION_DELAY
    JUMP = "jump"  # DO_JUMP
    NOOP = "noop"  # stored and passed over (camera, gimbal, ROI...: nothing to do on this vehicle)


@dataclass(frozen=True)
class NavItem:
    """One mission item in the local frame. `xy_nwu_m` None: where the vehicle is (PX4 takes a
    takeoff's or an unset position as the current one). `z_m` above home if `z_relative`, else in the
    world frame (the boundary converted the AMSL altitude)."""

    kind: ItemKind
    xy_nwu_m: tuple[float, float] | None = None
    z_m: float = NAN
    z_relative: bool = True
    hold_s: float = 0.0
    acceptance_radius_m: float = NAN
    yaw_rad: float = NAN  # NWU yaw (0 north, + towards west); NaN keeps the heading
    speed_m_s: float = NAN  # CHANGE_SPEED
    jump_to: int = -1  # JUMP
    repeat: int = 0  # JUMP: how many times


@dataclass(frozen=True)
class NavigatorConfig:
    """PX4 parameters of the navigator and the auto flight task (values of PX4 SITL's multicopter)."""

    cruise_xy_m_s: float = 5.0  # MPC_XY_CRUISE
    vel_max_xy_m_s: float = 12.0  # MPC_XY_VEL_MAX
    acc_xy_m_s2: float = 3.0  # MPC_ACC_HOR
    vel_up_m_s: float = 3.0  # MPC_Z_V_AUTO_UP
    vel_down_m_s: float = 1.5  # MPC_Z_V_AUTO_DN
    acc_up_m_s2: float = 4.0  # MPC_ACC_UP_MAX
    acc_down_m_s2: float = 3.0  # MPC_ACC_DOWN_MAX
    takeoff_speed_m_s: float = 1.5  # MPC_TKO_SPEED
    land_alt1_m: float = 10.0  # MPC_LAND_ALT1: above it, descend at vel_down_m_s
    land_alt2_m: float = 5.0  # MPC_LAND_ALT2: below it, at the land speed
    acceptance_radius_m: float = 2.0  # NAV_ACC_RAD
    alt_acceptance_m: float = 0.8  # NAV_MC_ALT_RAD
    rtl_return_alt_m: float = 30.0  # RTL_RETURN_ALT
    rtl_descend_alt_m: float = 10.0  # RTL_DESCEND_ALT
    rtl_land_delay_s: float = 0.0  # RTL_LAND_DELAY (< 0: loiter for ever)
    rtl_min_dist_m: float = 10.0  # RTL_MIN_DIST
    rtl_cone_deg: float = 45.0  # RTL_CONE_ANG (0: no cone)


class Phase(Enum):
    """What the navigator is doing (EXTENDED_SYS_STATE's landed state reads it)."""

    IDLE = "idle"
    TAKEOFF = "takeoff"
    FLY = "fly"
    HOLD = "hold"
    LAND = "land"
    DONE = "done"


def return_altitude_m(pos: Vec, home: Vec, cfg: NavigatorConfig) -> float:
    """RTL::computeReturnAltitude for a rotary wing (world z): cone below RTL_MIN_DIST, never below
    the current altitude, never above home + RTL_RETURN_ALT."""
    dist = math.hypot(pos[0] - home[0], pos[1] - home[1])
    max_alt = home[2] + cfg.rtl_return_alt_m
    if cfg.rtl_cone_deg <= 0:
        return max(pos[2], max_alt)
    alt = max_alt
    if dist <= cfg.acceptance_radius_m:
        alt = home[2] + 2.0 * dist
    else:
        if dist <= cfg.rtl_min_dist_m:
            cone = math.radians(min(89.0, max(1.0, cfg.rtl_cone_deg)))
            alt = min(dist / math.tan(cone) + home[2], alt)
        alt = max(alt, home[2] + 2.0 * cfg.acceptance_radius_m)
    return min(max(alt, pos[2]), max(max_alt, pos[2]))


class Line:
    """A setpoint that travels from `start` to `target` along a straight line with a trapezoidal
    speed profile; pos + velocity feed-forward, so the position loop tracks it closely."""

    def __init__(self, start: Vec, target: Vec, speed_xy: float, cfg: NavigatorConfig, speed_z_up: float | None = None):
        self.p = start
        self.target = target
        d = tuple(t - s for t, s in zip(target, start))
        self.length = math.sqrt(sum(c * c for c in d))
        self.dir = tuple(c / self.length for c in d) if self.length > 1e-9 else (0.0, 0.0, 0.0)
        h, vz = math.hypot(self.dir[0], self.dir[1]), self.dir[2]
        up = speed_z_up if speed_z_up is not None else cfg.vel_up_m_s
        limits_v, limits_a = [], []
        if h > 1e-9:
            limits_v.append(speed_xy / h)
            limits_a.append(cfg.acc_xy_m_s2 / h)
        if abs(vz) > 1e-9:
            limits_v.append((up if vz > 0 else cfg.vel_down_m_s) / abs(vz))
            limits_a.append((cfg.acc_up_m_s2 if vz > 0 else cfg.acc_down_m_s2) / abs(vz))
        self.v_max = min(limits_v) if limits_v else 0.0
        self.a_max = min(limits_a) if limits_a else 1.0
        self.s = 0.0  # distance travelled
        self.v = 0.0

    @property
    def done(self) -> bool:
        return self.s >= self.length - 1e-9

    def step(self, dt_s: float) -> TrajectorySetpoint:
        rem = self.length - self.s
        if rem <= 1e-9:
            self.v = 0.0
            return TrajectorySetpoint(pos_nwu_m=self.target, vel_nwu_m_s=(0.0, 0.0, 0.0))
        v = min(self.v + self.a_max * dt_s, self.v_max, math.sqrt(2.0 * self.a_max * rem))
        a = (v - self.v) / dt_s if dt_s > 0 else 0.0
        self.s = min(self.length, self.s + v * dt_s)
        self.v = v if self.s < self.length else 0.0
        p = tuple(s0 + c * self.s for s0, c in zip(self.p, self.dir))
        return TrajectorySetpoint(pos_nwu_m=p, vel_nwu_m_s=tuple(c * self.v for c in self.dir),  # type: ignore[arg-type]
                                  acc_nwu_m_s2=tuple(c * a for c in self.dir))  # type: ignore[arg-type]

    def position(self) -> Vec:
        return tuple(s0 + c * self.s for s0, c in zip(self.p, self.dir))  # type: ignore[return-value]


@dataclass
class MissionProgress:
    """What MISSION_CURRENT / MISSION_ITEM_REACHED report."""

    current: int = 0
    reached: int = -1
    finished: bool = False
    active: bool = False


@dataclass
class Navigator:
    cfg: NavigatorConfig = field(default_factory=NavigatorConfig)

    def __post_init__(self) -> None:
        self.items: list[NavItem] = []
        self.progress = MissionProgress()
        self.phase = Phase.IDLE
        self.cruise_xy_m_s = self.cfg.cruise_xy_m_s
        self.requested_mode: str | None = None  # a mode the mission asks the commander for (RTL item)
        self.events: list[str] = []  # texts for the log (STATUSTEXT via the commander)
        self._line: Line | None = None
        self._hold: Vec | None = None
        self._yaw = NAN
        self._item_started = False
        self._arrived_at_s: float | None = None
        self._jumps_done: dict[int, int] = {}
        self._rtl_state = ""
        self._rtl_alt = NAN
        self._rtl_wait_since: float | None = None
        self._start: Vec = (0.0, 0.0, 0.0)
        self._climb_to: Vec | None = None
        self.reposition_target: Vec | None = None

    # --- the mission ---------------------------------------------------------------------------
    def set_mission(self, items: list[NavItem], current: int = 0) -> None:
        """A new mission (upload, clear). Like PX4, it replaces the running one from `current`."""
        self.items = list(items)
        self.progress = MissionProgress(current=max(0, min(current, max(0, len(items) - 1))))
        self._jumps_done = {}
        self._item_started = False

    def set_current(self, seq: int) -> bool:
        if not 0 <= seq < len(self.items):
            return False
        self.progress.current = seq
        self.progress.finished = False
        self._item_started = False
        return True

    @property
    def has_mission(self) -> bool:
        return len(self.items) > 0

    def set_cruise_speed(self, speed_m_s: float) -> None:
        """DO_CHANGE_SPEED: negative or NaN restores MPC_XY_CRUISE; at most MPC_XY_VEL_MAX."""
        if not math.isfinite(speed_m_s) or speed_m_s <= 0:
            self.cruise_xy_m_s = self.cfg.cruise_xy_m_s
        else:
            self.cruise_xy_m_s = min(float(speed_m_s), self.cfg.vel_max_xy_m_s)

    # --- mode entry -------------------------------------------------------------------------------
    def enter(self, mode: str, t_s: float, pos: Vec, yaw_rad: float, home: Vec, landed: bool) -> None:
        """The commander switched to `mode` (MISSION, RTL, HOLD); start from where the vehicle is."""
        self._line = None
        self._hold = pos
        self._yaw = yaw_rad
        self._arrived_at_s = None
        self.requested_mode = None
        if mode == "MISSION":
            self.progress.active = True
            self._item_started = False
            self._climb_to = None
            self.phase = Phase.IDLE
            if self.progress.finished:  # PX4 restarts a finished mission from the start
                self.progress = MissionProgress(current=0, active=True)
        else:
            self.progress.active = False
        if mode == "RTL":
            self._rtl_state = "idle" if landed else "climb"
            self._rtl_alt = return_altitude_m(pos, home, self.cfg)
            self.phase = Phase.IDLE if landed else Phase.FLY
            self.events.append(f"RTL: start return at {self._rtl_alt - home[2]:.1f} m above home")
        if mode != "HOLD":
            self.reposition_target = None

    def reposition(self, target: Vec, yaw_rad: float = NAN) -> None:
        """DO_REPOSITION in HOLD: fly to target (NaN components keep the current ones) and hold there."""
        self.reposition_target = target
        if math.isfinite(yaw_rad):
            self._yaw = yaw_rad
        self._line = None

    # --- the setpoint ---------------------------------------------------------------------------------
    def update(self, mode: str, t_s: float, dt_s: float, pos: Vec, sp_pos: Vec | None, home: Vec,
               landed: bool, land_speed_m_s: float, takeoff_alt_m: float) -> TrajectorySetpoint:
        """The trajectory setpoint for `mode` at t_s (`sp_pos`: the last setpoint's position, to start
        a new line from; `pos`: the estimate)."""
        if mode == "MISSION":
            return self._mission(t_s, dt_s, pos, sp_pos, home, landed, land_speed_m_s, takeoff_alt_m)
        if mode == "RTL":
            return self._rtl(t_s, dt_s, pos, sp_pos, home, landed, land_speed_m_s)
        return self._reposition(dt_s, pos, sp_pos)

    def _sp(self, s: TrajectorySetpoint) -> TrajectorySetpoint:
        return TrajectorySetpoint(pos_nwu_m=s.pos_nwu_m, vel_nwu_m_s=s.vel_nwu_m_s, acc_nwu_m_s2=s.acc_nwu_m_s2,
                                  yaw_rad=self._yaw)

    def _hold_sp(self) -> TrajectorySetpoint:
        return TrajectorySetpoint(pos_nwu_m=self._hold, vel_nwu_m_s=(0.0, 0.0, 0.0), yaw_rad=self._yaw)  # type: ignore[arg-type]

    def _fly_to(self, target: Vec, start: Vec, dt_s: float, speed_xy: float | None = None,
                speed_up: float | None = None) -> TrajectorySetpoint:
        if self._line is None or self._line.target != target:
            self._line = Line(start, target, speed_xy or self.cruise_xy_m_s, self.cfg, speed_up)
        s = self._line.step(dt_s)
        self._hold = self._line.position()
        return self._sp(s)

    def _descend(self, xy: tuple[float, float], pos: Vec, home: Vec, land_speed_m_s: float) -> TrajectorySetpoint:
        """PX4's auto land: position xy, a descent speed that slows from MPC_Z_V_AUTO_DN to
        MPC_LAND_SPEED between MPC_LAND_ALT1 and MPC_LAND_ALT2 above home."""
        c = self.cfg
        h = pos[2] - home[2]
        if h >= c.land_alt1_m:
            v = c.vel_down_m_s
        elif h <= c.land_alt2_m:
            v = land_speed_m_s
        else:
            f = (h - c.land_alt2_m) / (c.land_alt1_m - c.land_alt2_m)
            v = land_speed_m_s + f * (max(c.vel_down_m_s, land_speed_m_s) - land_speed_m_s)
        self._hold = (xy[0], xy[1], pos[2])
        return TrajectorySetpoint(pos_nwu_m=(xy[0], xy[1], NAN), vel_nwu_m_s=(NAN, NAN, -v), yaw_rad=self._yaw)

    def _reposition(self, dt_s: float, pos: Vec, sp_pos: Vec | None) -> TrajectorySetpoint:
        tgt = self.reposition_target
        if tgt is None:
            return self._hold_sp()
        start = sp_pos if (self._line is None and sp_pos is not None) else (self._hold or pos)
        target = tuple(t if math.isfinite(t) else s for t, s in zip(tgt, start))
        self.phase = Phase.FLY
        s = self._fly_to(target, start, dt_s)  # type: ignore[arg-type]
        if self._line is not None and self._line.done:
            self.phase = Phase.HOLD
        return s

    # --- mission --------------------------------------------------------------------------------------
    def _target_of(self, item: NavItem, pos: Vec, home: Vec) -> Vec:
        xy = item.xy_nwu_m if item.xy_nwu_m is not None else (pos[0], pos[1])
        if math.isfinite(item.z_m):
            z = item.z_m + (home[2] if item.z_relative else 0.0)
        else:
            z = pos[2]
        return (xy[0], xy[1], z)

    def _advance(self, t_s: float, reached: bool = True) -> None:
        p = self.progress
        if reached:
            p.reached = p.current
        self._item_started = False
        self._arrived_at_s = None
        self._line = None
        if p.current + 1 >= len(self.items):
            p.finished = True
            self.phase = Phase.HOLD
            self.events.append("Mission finished, loitering")
        else:
            p.current += 1

    def _mission(self, t_s, dt_s, pos, sp_pos, home, landed, land_speed, takeoff_alt) -> TrajectorySetpoint:
        p = self.progress
        item = self._position_item(t_s)
        if item is None:
            return self._hold_sp()
        if not self._item_started:
            self._item_started = True
            self._line = None
            self._arrived_at_s = None
            self.phase = Phase.FLY
            self._start = sp_pos if sp_pos is not None else (self._hold or pos)
            if math.isfinite(item.yaw_rad):
                self._yaw = item.yaw_rad
            # PX4 climbs first when a mission starts on the ground: a takeoff to the item's altitude
            if landed and item.kind not in (ItemKind.LAND, ItemKind.DELAY):
                z = max(self._target_of(item, pos, home)[2], home[2] + takeoff_alt)
                self._climb_to = (self._start[0], self._start[1], z)
        k = item.kind
        target = self._target_of(item, pos, home)
        if self._climb_to is not None:
            self.phase = Phase.TAKEOFF
            s = self._fly_to(self._climb_to, self._start, dt_s, speed_up=self.cfg.takeoff_speed_m_s)
            if self._line.done and abs(pos[2] - self._climb_to[2]) <= self.cfg.alt_acceptance_m:
                self._start, self._climb_to, self._line = self._climb_to, None, None
                if k == ItemKind.TAKEOFF:
                    self._advance(t_s)
            return s
        if k == ItemKind.DELAY:
            if self._arrived_at_s is None:
                self._arrived_at_s = t_s
            if t_s - self._arrived_at_s >= item.hold_s:
                self._advance(t_s)
            return self._hold_sp()
        if k == ItemKind.TAKEOFF:  # in the air: climb (or nothing if already above) at the current position
            self.phase = Phase.TAKEOFF
            climb = (self._start[0], self._start[1], max(target[2], home[2] + takeoff_alt, self._start[2]))
            s = self._fly_to(climb, self._start, dt_s, speed_up=self.cfg.takeoff_speed_m_s)
            if self._line.done and abs(pos[2] - climb[2]) <= self.cfg.alt_acceptance_m:
                self._advance(t_s)
            return s
        if k == ItemKind.LAND:
            xy = (target[0], target[1])
            if self.phase != Phase.LAND:
                s = self._fly_to((xy[0], xy[1], self._start[2]), self._start, dt_s)
                if not (self._line.done and math.hypot(pos[0] - xy[0], pos[1] - xy[1]) <= self._radius(item)):
                    return s
                self.phase = Phase.LAND
            if landed:
                p.reached = p.current
                p.finished = True
                self.phase = Phase.DONE
            return self._descend(xy, pos, home, land_speed)
        # waypoint / loiter: fly there, arrive, hold
        s = self._fly_to(target, self._start, dt_s)
        if not self._line.done:
            return s
        close = (math.hypot(pos[0] - target[0], pos[1] - target[1]) <= self._radius(item)
                 and abs(pos[2] - target[2]) <= self.cfg.alt_acceptance_m)
        if self._arrived_at_s is None and close:
            self._arrived_at_s = t_s
        if self._arrived_at_s is not None:
            if k == ItemKind.LOITER_UNLIM:
                p.reached = p.current
                self.phase = Phase.HOLD
            elif t_s - self._arrived_at_s >= item.hold_s:
                self._advance(t_s)
        return s

    def _position_item(self, t_s: float) -> NavItem | None:
        """The current item once the ones without a position have been done (speed, jumps, no-ops);
        None when the mission is finished or has handed over to RTL."""
        p = self.progress
        for _ in range(2 * len(self.items) + 1):
            if p.finished or not self.items or self.requested_mode is not None:
                return None
            item = self.items[p.current]
            if item.kind == ItemKind.CHANGE_SPEED:
                self.set_cruise_speed(item.speed_m_s)
                self._advance(t_s)
            elif item.kind == ItemKind.NOOP:
                self._advance(t_s)
            elif item.kind == ItemKind.JUMP:
                done = self._jumps_done.get(p.current, 0)
                if 0 <= item.jump_to < len(self.items) and done < item.repeat:
                    self._jumps_done[p.current] = done + 1
                    p.current = item.jump_to
                    self._item_started = False
                else:
                    self._advance(t_s)
            elif item.kind == ItemKind.RTL:
                p.reached = p.current
                self.requested_mode = "RTL"
                self.events.append("Mission: RTL item, returning")
                return None
            else:
                return item
        return None

    def _radius(self, item: NavItem) -> float:
        r = item.acceptance_radius_m
        return r if (math.isfinite(r) and r > 0) else self.cfg.acceptance_radius_m

    # --- RTL ------------------------------------------------------------------------------------------
    def _rtl(self, t_s, dt_s, pos, sp_pos, home, landed, land_speed) -> TrajectorySetpoint:
        c = self.cfg
        st = self._rtl_state
        start = self._hold if self._hold is not None else pos
        if st in ("idle", "done"):
            self.phase = Phase.IDLE if st == "idle" else Phase.DONE
            return self._hold_sp()
        if st == "climb":
            tgt = (start[0], start[1], max(self._rtl_alt, start[2])) if self._line is None else self._line.target
            s = self._fly_to(tgt, start, dt_s)
            if self._line.done:
                self._rtl_state, self._line = "return", None
            return s
        loiter_z = min(home[2] + c.rtl_descend_alt_m, self._rtl_alt)
        if st == "return":
            s = self._fly_to((home[0], home[1], start[2] if self._line is None else self._line.target[2]), start, dt_s)
            if self._line.done:
                self._rtl_state, self._line = "descend", None
            return s
        if st == "descend":
            tgt = (home[0], home[1], min(start[2], loiter_z)) if self._line is None else self._line.target
            s = self._fly_to(tgt, start, dt_s)
            if self._line.done:
                self._rtl_state, self._line, self._rtl_wait_since = "wait", None, t_s
            return s
        if st == "wait":
            if c.rtl_land_delay_s < 0:
                self.phase = Phase.HOLD
                return self._hold_sp()
            if t_s - (self._rtl_wait_since or t_s) >= c.rtl_land_delay_s:
                self._rtl_state = "land"
                self.events.append("RTL: land at destination")
            return self._hold_sp()
        # land
        self.phase = Phase.LAND
        if landed:
            self._rtl_state = "done"
            self.phase = Phase.DONE
        return self._descend((home[0], home[1]), pos, home, land_speed)

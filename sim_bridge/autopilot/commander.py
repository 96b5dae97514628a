"""Arming and flight-mode state machine with PX4's semantics (Commander + land detector).

Pure: every call takes the time. It decides *what* the vehicle should do (mode, armed, failsafe);
autopilot.py decides *how* (controllers). Results are MAVLink MAV_RESULT codes as PX4 answers them:
a refused arm or mode change is TEMPORARILY_REJECTED, malformed parameters DENIED, unknown UNSUPPORTED.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from collections.abc import Sequence

from arq_contracts.px4 import CUSTOM_MODES, MavResult, Px4Mode, Severity, mode_of

#: MAV_RESULT values, as PX4 answers a command.
CmdResult = MavResult

#: The PX4 modes this emulator knows; a DO_SET_MODE for any other is an unknown mode here.
KNOWN_MODES: frozenset[Px4Mode] = frozenset({
    Px4Mode.MANUAL, Px4Mode.ALTCTL, Px4Mode.POSCTL, Px4Mode.TAKEOFF, Px4Mode.HOLD, Px4Mode.LAND,
    Px4Mode.OFFBOARD, Px4Mode.STABILIZED, Px4Mode.MISSION, Px4Mode.RTL,
})
#: Modes this emulator flies. The others exist in PX4 but need an RC stick input we do not have.
FLYABLE_MODES = (Px4Mode.POSCTL, Px4Mode.HOLD, Px4Mode.TAKEOFF, Px4Mode.LAND, Px4Mode.OFFBOARD, Px4Mode.MISSION,
                 Px4Mode.RTL)


def custom_mode_of(mode: str) -> int:
    """HEARTBEAT.custom_mode of a mode name (main << 16 | sub << 24)."""
    return CUSTOM_MODES[Px4Mode(mode)].word


def offboard_fresh(now_s: float, last_arrival_s: float, timeout_s: float) -> bool:
    """PX4's offboard freshness (offboardCheck.cpp: now < setpoint timestamp + COM_OF_LOSS_T): true while
    the newest setpoint *arrived* within `timeout_s` of `now_s`, both in simulated time.

    The stamp is the arrival time, not the time a late simulation got round to handling it: serve maps
    the wall time a datagram was read to the sim time due then (sim_bridge.serve.Pacer.arrival_s), which
    may be ahead of the simulation while it catches up, so a catch-up burst cannot invent a gap.
    """
    return now_s - last_arrival_s <= timeout_s


def mode_from_main_sub(main: int, sub: int) -> Px4Mode | None:
    """The known mode DO_SET_MODE's (main, sub) names, None if none (the sub mode counts only under AUTO)."""
    mode = mode_of(main, sub)
    return mode if mode in KNOWN_MODES else None


@dataclass(frozen=True)
class CommanderConfig:
    """PX4 parameters that shape the state machine (names in comments)."""

    offboard_loss_timeout_s: float = 1.0  # COM_OF_LOSS_T
    #: COM_OBL_RC_ACT (PX4 main): "land" (4) or "hold" (5); the legacy "hold_then_land" is "land"
    offboard_loss_action: str = "land"
    #: COM_FAIL_ACT_T: HOLD this long before a "land" failsafe acts (0: land at once). Real PX4 main
    #: without RC was measured landing at once all the same (docs/px4.md, section 7).
    failsafe_hold_s: float = 5.0
    disarm_preflight_s: float = 10.0  # COM_DISARM_PRFLT: armed on the ground without taking off
    disarm_land_s: float = 2.0  # COM_DISARM_LAND: after landing
    takeoff_alt_m: float = 2.5  # MIS_TAKEOFF_ALT
    land_speed_m_s: float = 0.7  # MPC_LAND_SPEED
    landed_height_m: float = 0.10  # land detector: height above home below which we may be landed
    landed_speed_m_s: float = 0.3
    landed_hold_s: float = 0.5  # maybe_landed must persist this long
    in_air_height_m: float = 0.15

    def __post_init__(self) -> None:
        if self.offboard_loss_action == "hold_then_land":  # the name before PX4 main's (same behaviour)
            object.__setattr__(self, "offboard_loss_action", "land")
        if self.offboard_loss_action not in ("hold", "land"):
            raise ValueError(f"offboard_loss_action must be land|hold (COM_OBL_RC_ACT 4|5), got {self.offboard_loss_action!r}")


@dataclass
class Event:
    """One line of the autopilot's log (also sent as STATUSTEXT)."""

    t_s: float
    severity: Severity
    text: str


@dataclass
class Commander:
    cfg: CommanderConfig = field(default_factory=CommanderConfig)
    armed: bool = False
    mode: Px4Mode = Px4Mode.POSCTL
    landed: bool = True
    failsafe: bool = False
    home_nwu_m: tuple[float, float, float] | None = None
    events: list[Event] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._armed_at_s = -math.inf
        self._has_flown = False
        self._landed_since_s: float | None = 0.0
        self._maybe_landed_since_s: float | None = None
        self._last_sp_s = -math.inf
        self._failsafe_since_s = -math.inf
        self.mode_changed_at_s = 0.0
        self.estimate_valid = False

    # --- logging -----------------------------------------------------------------------------
    def log(self, t_s: float, severity: int, text: str) -> None:
        self.events.append(Event(t_s, severity, text))
        if len(self.events) > 1000:
            del self.events[:500]

    # --- offboard signal ---------------------------------------------------------------------
    def offboard_setpoint_received(self, arrival_t_s: float) -> None:
        """A valid setpoint arrived at sim time `arrival_t_s` (never moves the stamp back)."""
        if arrival_t_s > self._last_sp_s:
            self._last_sp_s = arrival_t_s

    def offboard_signal_ok(self, t_s: float) -> bool:
        """A setpoint arrived within COM_OF_LOSS_T.

        PX4's docs ask for a stream above 2 Hz before switching; what Commander enforces is this
        freshness (MAVSDK's offboard.start() relies on it: one setpoint, then the mode change).
        Losing the stream is detected by the same timeout, judged on arrival (offboard_fresh).
        """
        return offboard_fresh(t_s, self._last_sp_s, self.cfg.offboard_loss_timeout_s)

    # --- commands ----------------------------------------------------------------------------
    def _set_mode(self, t_s: float, mode: Px4Mode, why: str) -> None:
        if mode != self.mode:
            self.log(t_s, Severity.INFO, f"mode {self.mode} -> {mode} ({why})")
            self.mode = Px4Mode(mode)
            self.mode_changed_at_s = t_s

    def switch_mode(self, t_s: float, mode: str, why: str) -> None:
        """A mode change the flight stack itself decides (a mission's RTL item), not a request."""
        self._set_mode(t_s, Px4Mode(mode), why)

    def request_mode(self, t_s: float, mode: str) -> tuple[CmdResult, str]:
        if mode not in FLYABLE_MODES:
            return CmdResult.TEMPORARILY_REJECTED, f"mode {mode} needs manual control input, not emulated"
        if mode == Px4Mode.OFFBOARD and not self.offboard_signal_ok(t_s):
            return CmdResult.TEMPORARILY_REJECTED, f"OFFBOARD refused: no offboard setpoint in the last {self.cfg.offboard_loss_timeout_s:g} s"
        if mode == Px4Mode.TAKEOFF and not self.armed:
            return CmdResult.TEMPORARILY_REJECTED, "TAKEOFF refused: disarmed"
        if not self.estimate_valid:
            return CmdResult.TEMPORARILY_REJECTED, f"{mode} refused: no valid local position"
        self.failsafe = False
        self._set_mode(t_s, mode, "commanded")
        return CmdResult.ACCEPTED, ""

    def request_arm(self, t_s: float, arm: bool, force: bool, pos_nwu_m: Sequence[float]) -> tuple[CmdResult, str]:
        if arm:
            if self.armed:
                return CmdResult.ACCEPTED, ""
            if not self.estimate_valid and not force:
                return CmdResult.TEMPORARILY_REJECTED, "Arming denied: no valid local position estimate"
            if self.mode == Px4Mode.LAND and not force:
                return CmdResult.TEMPORARILY_REJECTED, "Arming denied: vehicle in LAND"
            if self.mode == Px4Mode.OFFBOARD and not self.offboard_signal_ok(t_s) and not force:
                return CmdResult.TEMPORARILY_REJECTED, "Arming denied: OFFBOARD without setpoint stream"
            if not self.landed and not force:
                return CmdResult.TEMPORARILY_REJECTED, "Arming denied: not landed"
            self.armed = True
            self._armed_at_s = t_s
            self._has_flown = False
            self._landed_since_s = t_s
            self.home_nwu_m = tuple(float(x) for x in pos_nwu_m)
            self.log(t_s, Severity.INFO, "Armed by external command")
            return CmdResult.ACCEPTED, ""
        if not self.armed:
            return CmdResult.ACCEPTED, ""
        if not self.landed and not force:
            return CmdResult.TEMPORARILY_REJECTED, "Disarming denied: not landed"
        self.disarm(t_s, "external command" + (" (forced)" if force else ""))
        return CmdResult.ACCEPTED, ""

    def disarm(self, t_s: float, why: str) -> None:
        if self.armed:
            self.armed = False
            self.log(t_s, Severity.INFO, f"Disarmed by {why}")
        self.failsafe = False
        if self.mode in (Px4Mode.LAND, Px4Mode.TAKEOFF):
            self._set_mode(t_s, Px4Mode.HOLD, "disarmed")

    # --- periodic ----------------------------------------------------------------------------
    def update(self, t_s: float, pos_nwu_m: Sequence[float], vel_nwu_m_s: Sequence[float],
               estimate_valid: bool) -> None:
        """Land detector, offboard-loss failsafe, auto-disarm. Call every control cycle."""
        self.estimate_valid = estimate_valid
        c = self.cfg
        ref_z = self.home_nwu_m[2] if self.home_nwu_m is not None else None
        if ref_z is None:
            ref_z = float(pos_nwu_m[2])
            self.home_nwu_m = tuple(float(x) for x in pos_nwu_m)
        h = float(pos_nwu_m[2]) - ref_z
        speed = math.sqrt(sum(float(v) ** 2 for v in vel_nwu_m_s))
        if self.landed:
            if h > c.in_air_height_m:
                self.landed = False
                self._has_flown = True
                self._landed_since_s = None
                self.log(t_s, Severity.INFO, "Takeoff detected")
        else:
            if h < c.landed_height_m and speed < c.landed_speed_m_s:
                if self._maybe_landed_since_s is None:
                    self._maybe_landed_since_s = t_s
                elif t_s - self._maybe_landed_since_s >= c.landed_hold_s:
                    self.landed = True
                    self._landed_since_s = t_s
                    self._maybe_landed_since_s = None
                    self.log(t_s, Severity.INFO, "Landing detected")
            else:
                self._maybe_landed_since_s = None

        if self.armed and self.mode == Px4Mode.OFFBOARD and not self.offboard_signal_ok(t_s):
            self.failsafe = True
            self._failsafe_since_s = t_s
            act = c.offboard_loss_action
            self.log(t_s, Severity.WARNING, f"Failsafe: offboard signal lost (no setpoint for {c.offboard_loss_timeout_s:.1f} s), action {act}")
            land_now = act == "land" and c.failsafe_hold_s <= 0.0
            self._set_mode(t_s, Px4Mode.LAND if land_now else Px4Mode.HOLD, "offboard loss")
        if self.failsafe and self.mode == Px4Mode.HOLD and c.offboard_loss_action == "land":
            if t_s - self._failsafe_since_s >= c.failsafe_hold_s:
                self._set_mode(t_s, Px4Mode.LAND, "failsafe hold time elapsed")
        if self.armed and self.mode == Px4Mode.TAKEOFF and self.home_nwu_m is not None:
            pass  # completion is decided by the autopilot (it knows the target)

        if self.armed and self.landed and self._landed_since_s is not None:
            limit = c.disarm_land_s if self._has_flown else c.disarm_preflight_s
            if t_s - max(self._landed_since_s, self._armed_at_s) >= limit:
                self.disarm(t_s, "auto disarm on ground" + (" after landing" if self._has_flown else " (no takeoff)"))

    def takeoff_complete(self, t_s: float) -> None:
        self._set_mode(t_s, Px4Mode.HOLD, "takeoff complete")

    @property
    def custom_mode(self) -> int:
        return custom_mode_of(self.mode)

"""COMMAND_LONG / COMMAND_INT as PX4 answers them: one handler per MAV_CMD in a table, a COMMAND_ACK
for every command addressed to us (UNSUPPORTED for the ones not in the table), the reason of a
refusal as STATUSTEXT, and the requested message right after the ACK."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink2

from arq_contracts.px4 import FORCE_ARM_MAGIC, MavCmd, MavResult, ModeFlag

from .. import geo, ned
from ..autopilot.commander import mode_from_main_sub
from . import telemetry
from .links import Link, for_us

M = mavlink2
NAN = float("nan")
Params = tuple[float, float, float, float, float, float, float]
Log = Callable[[float, str, str], None]  # (t_s, link_id, text)
#: STATUSTEXT.text holds 50 characters.
STATUSTEXT_LEN = 50


@dataclass(frozen=True)
class Outcome:
    """A command's COMMAND_ACK result, the reason of a refusal, and a message to send after the ACK."""

    result: MavResult
    reason: str = ""
    then_send: int | None = None


def _msg_id(p: float) -> int:
    return int(p) if math.isfinite(p) else -1


class Commands:
    """Executes commands against the autopilot. `wake(t_s)`: a stream schedule changed at t_s."""

    def __init__(self, vehicle: telemetry.VehicleView, log: Log, wake: Callable[[float], None]):
        self.v = vehicle
        self._log = log
        self._wake = wake
        self.table: dict[MavCmd, Callable[[float, Link, Params], Outcome]] = {
            MavCmd.COMPONENT_ARM_DISARM: self._arm_disarm,
            MavCmd.DO_SET_MODE: self._set_mode,
            MavCmd.NAV_TAKEOFF: self._takeoff,
            MavCmd.NAV_LAND: self._land,
            MavCmd.REQUEST_MESSAGE: self._request_message,
            MavCmd.REQUEST_AUTOPILOT_CAPABILITIES: self._capabilities,
            MavCmd.SET_MESSAGE_INTERVAL: self._set_message_interval,
            MavCmd.GET_MESSAGE_INTERVAL: self._get_message_interval,
            MavCmd.NAV_RETURN_TO_LAUNCH: self._rtl,
            MavCmd.DO_REPOSITION: self._reposition,
            MavCmd.DO_CHANGE_SPEED: self._change_speed,
            MavCmd.MISSION_START: self._mission_start,
        }
        #: the frame of the command being executed: COMMAND_INT's, MAV_FRAME_GLOBAL for COMMAND_LONG
        self.frame = M.MAV_FRAME_GLOBAL

    # --- the two carriers --------------------------------------------------------------------
    def on_command_long(self, t_s: float, link: Link, msg: M.MAVLink_command_long_message, src: tuple[int, int]) -> None:
        if not for_us(msg.target_system, msg.target_component):
            link.stats.ignored_other_target += 1
            return
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        self.execute(t_s, link, src, msg.command, params)

    def on_command_int(self, t_s: float, link: Link, msg: M.MAVLink_command_int_message, src: tuple[int, int]) -> None:
        if not for_us(msg.target_system, msg.target_component):
            link.stats.ignored_other_target += 1
            return
        frame = int(msg.frame)
        scale = 1e-7 if frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                  M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) else 1.0
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x * scale, msg.y * scale, msg.z)
        self.execute(t_s, link, src, msg.command, params, frame)

    def execute(self, t_s: float, link: Link, src: tuple[int, int], command: int, p: Params,
                frame: int = M.MAV_FRAME_GLOBAL) -> None:
        """Run `command`, ACK it to `src` on `link`, then send what it asked for. Positions in p[4:6]
        are degrees (COMMAND_INT's 1e7 undone), p[6] metres in `frame` (AMSL for COMMAND_LONG)."""
        self.frame = frame
        handler = self.table.get(command)
        if handler is None:
            out = Outcome(MavResult.UNSUPPORTED, f"command {command} not supported by the emulator")
        else:
            out = handler(t_s, link, p)
        self._ack(t_s, link, src, command, out)
        if out.then_send is not None:
            msg = telemetry.REQUESTABLE[out.then_send](link.mav, self.v, t_s)
            if msg is not None:
                link.send(msg)

    def _ack(self, t_s: float, link: Link, src: tuple[int, int], command: int, out: Outcome) -> None:
        link.send(link.mav.command_ack_encode(command, int(out.result), 0, 0, src[0], src[1]))
        if out.result != MavResult.ACCEPTED:
            self._log(t_s, link.id, f"command {command} -> {MavResult(out.result).name}: {out.reason}")
            if out.reason and out.result != MavResult.UNSUPPORTED:  # PX4 tells the user why, as STATUSTEXT
                link.send(link.mav.statustext_encode(M.MAV_SEVERITY_WARNING, out.reason[:STATUSTEXT_LEN].encode()))

    # --- vehicle -----------------------------------------------------------------------------
    def _arm_disarm(self, t_s: float, link: Link, p: Params) -> Outcome:
        if p[0] not in (0.0, 1.0):
            return Outcome(MavResult.DENIED, f"param1 must be 0 or 1, got {p[0]!r}")
        force = math.isfinite(p[1]) and int(round(p[1])) == FORCE_ARM_MAGIC
        return Outcome(*self.v.ap.cmd_arm(t_s, p[0] == 1.0, force=force))

    def _set_mode(self, t_s: float, link: Link, p: Params) -> Outcome:
        """param1 base mode (only CUSTOM_MODE_ENABLED is looked at), param2 main, param3 sub mode."""
        if not all(math.isfinite(x) for x in p[:3]):
            return Outcome(MavResult.DENIED, "DO_SET_MODE parameters must be finite")
        if not int(p[0]) & ModeFlag.CUSTOM_MODE_ENABLED:
            return Outcome(MavResult.DENIED, "DO_SET_MODE without MAV_MODE_FLAG_CUSTOM_MODE_ENABLED: PX4 needs custom modes")
        main, sub = int(p[1]), int(p[2])
        mode = mode_from_main_sub(main, sub)
        if mode is None:
            return Outcome(MavResult.TEMPORARILY_REJECTED, f"unknown PX4 mode main={main} sub={sub}")
        return Outcome(*self.v.ap.cmd_set_mode(t_s, mode))

    def _takeoff(self, t_s: float, link: Link, p: Params) -> Outcome:
        """param7: the takeoff altitude AMSL (NaN: MIS_TAKEOFF_ALT above home)."""
        home_alt = self.v.home_alt_m()
        alt = p[6] - home_alt if (math.isfinite(p[6]) and home_alt is not None) else NAN
        return Outcome(*self.v.ap.cmd_takeoff(t_s, alt))

    def _rtl(self, t_s: float, link: Link, p: Params) -> Outcome:
        return Outcome(*self.v.ap.cmd_set_mode(t_s, "RTL"))

    def _altitude_z_nwu(self, alt: float) -> float:
        """World z (up) of a command's altitude in self.frame; NaN stays NaN (keep the current one)."""
        if not math.isfinite(alt):
            return NAN
        if self.frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            home = self.v.ap.commander.home_nwu_m
            return alt + (home[2] if home is not None else 0.0)
        return alt - self.v.origin.alt_m

    def _reposition(self, t_s: float, link: Link, p: Params) -> Outcome:
        """DO_REPOSITION (MAVSDK goto_location): param1 ground speed (> 0 sets it), param2 bit 0
        change to HOLD, param4 yaw [deg] (NaN: keep), lat/lon (NaN: here), altitude (NaN: keep)."""
        if self.frame not in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                              M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            return Outcome(MavResult.UNSUPPORTED, f"DO_REPOSITION in frame {self.frame} is not supported")
        lat, lon = p[4], p[5]
        if math.isfinite(lat) and math.isfinite(lon) and not (lat == 0.0 and lon == 0.0):
            if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
                return Outcome(MavResult.DENIED, f"DO_REPOSITION to lat {lat:g} lon {lon:g}: not a position")
            n, e = geo.project(self.v.origin, lat, lon)
            x, y = n, -e
        else:
            x = y = NAN
        target = (x, y, self._altitude_z_nwu(p[6]))
        yaw = ned.heading_nwu_from_ned(math.radians(p[3])) if math.isfinite(p[3]) else NAN
        if math.isfinite(p[0]) and p[0] > 0:
            self.v.ap.navigator.set_cruise_speed(p[0])
        change_mode = math.isfinite(p[1]) and (int(p[1]) & M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE) != 0
        return Outcome(*self.v.ap.cmd_reposition(t_s, target, yaw, change_mode))

    def _change_speed(self, t_s: float, link: Link, p: Params) -> Outcome:
        """DO_CHANGE_SPEED: param1 speed type (0 air, 1 ground: the cruise speed; 2 climb, 3 descent: not
        emulated, accepted as PX4 does), param2 speed [m/s] (-2: default, other negatives: unchanged)."""
        if not (math.isfinite(p[0]) and math.isfinite(p[1])):
            return Outcome(MavResult.DENIED, "DO_CHANGE_SPEED parameters must be finite")
        if int(p[0]) in (0, 1):
            if p[1] > 0:
                self.v.ap.navigator.set_cruise_speed(p[1])
            elif int(p[1]) == -2:
                self.v.ap.navigator.set_cruise_speed(NAN)
        return Outcome(MavResult.ACCEPTED)

    def _mission_start(self, t_s: float, link: Link, p: Params) -> Outcome:
        """MAV_CMD_MISSION_START: param1 first item (param2, the last one, is not emulated)."""
        first = int(p[0]) if math.isfinite(p[0]) and p[0] >= 0 else 0
        return Outcome(*self.v.ap.cmd_mission_start(t_s, first))

    def _land(self, t_s: float, link: Link, p: Params) -> Outcome:
        return Outcome(*self.v.ap.cmd_land(t_s))

    # --- messages and streams ----------------------------------------------------------------
    def _request_message(self, t_s: float, link: Link, p: Params) -> Outcome:
        mid = _msg_id(p[0])
        if mid not in telemetry.REQUESTABLE:
            return Outcome(MavResult.DENIED, f"REQUEST_MESSAGE: no message {mid} on this vehicle")
        return Outcome(MavResult.ACCEPTED, then_send=mid)

    def _capabilities(self, t_s: float, link: Link, p: Params) -> Outcome:
        return Outcome(MavResult.ACCEPTED, then_send=M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)

    def _set_message_interval(self, t_s: float, link: Link, p: Params) -> Outcome:
        """param1 message id, param2 interval [us]: -1 off, 0 default rate, > 0 that interval."""
        if not (math.isfinite(p[0]) and math.isfinite(p[1])):
            return Outcome(MavResult.DENIED, "SET_MESSAGE_INTERVAL parameters must be finite")
        mid, us = int(p[0]), float(p[1])
        if mid == M.MAVLINK_MSG_ID_HEARTBEAT:  # PX4 answers FAILED: not a stream it configures
            return Outcome(MavResult.FAILED, "HEARTBEAT rate is fixed at 1 Hz")
        if mid not in telemetry.STREAMABLE:
            return Outcome(MavResult.FAILED, f"SET_MESSAGE_INTERVAL: no stream for message {mid} on this vehicle")
        result, reason = link.streams.set_interval(t_s, mid, us)
        if result == MavResult.ACCEPTED:
            self._wake(t_s)
        return Outcome(result, reason)

    def _get_message_interval(self, t_s: float, link: Link, p: Params) -> Outcome:
        mid = _msg_id(p[0])
        if mid not in telemetry.STREAMABLE:
            return Outcome(MavResult.DENIED, f"GET_MESSAGE_INTERVAL: no message {mid}")
        iv = link.streams.interval_s.get(mid)
        link.send(link.mav.message_interval_encode(mid, int(iv * 1e6) if iv else -1))
        return Outcome(MavResult.ACCEPTED)

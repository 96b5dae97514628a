"""`Px4Endpoint`: the facade of the emulated PX4's MAVLink module (see the package docstring).

It owns the links, routes each parsed message through a table {message id: handler} to the module
that does that job (commands, setpoints, parameters), and on `poll` asks the telemetry builders for
whatever each link's stream schedule says is due.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable, ClassVar

from pymavlink.dialects.v20 import common as mavlink2

from arq_contracts.px4 import Px4Mode
from arq_contracts.types import ImuSample

from .. import geo
from ..autopilot import Autopilot, OffboardSetpoint
from ..gnss import GnssSample
from . import inputs, parameters, setpoints, telemetry
from .commands import STATUSTEXT_LEN, Commands
from .mission import MissionManager
from .links import SIGNING_KEY_BYTES, Link, for_us
from .streams import DUE_EPS_S

M = mavlink2
Handler = Callable[[float, Link, M.MAVLink_message, tuple[int, int]], None]
#: The endpoint log keeps the last LOG_KEEP..2*LOG_KEEP lines.
LOG_KEEP = 1000
THRUST_CLIP_LOG_PERIOD_S = 1.0
NOT_OFFBOARD_LOG_PERIOD_S = 5.0


@dataclass(frozen=True)
class EndpointLog:
    t_s: float
    link_id: str
    text: str


class Px4Endpoint:
    """PX4's MAVLink module for the emulated autopilot.

    `links`: {link_id: profile} with profile "onboard" (companion rates) or "normal" (GCS rates).
    `signing_key`: 32-byte MAVLink 2 secret; then outgoing messages are signed and unsigned or
    badly signed input is dropped (counted in stats.rx_bad).
    `strict`: re-raise an exception a message handler raises, instead of logging it and dropping
    the message. Off by default (serve: a stranger's odd packet must not stop the simulated
    vehicle); the tests turn it on for every endpoint through STRICT_DEFAULT (tests/conftest.py)
    and the in-process Lockstep passes strict=True, so an emulator bug fails loudly.
    """

    #: What `strict=None` means; tests/conftest.py sets it to True for the whole suite.
    STRICT_DEFAULT: ClassVar[bool] = False

    def __init__(self, autopilot: Autopilot, links: dict[str, str] | None = None, signing_key: bytes | None = None,
                 link_timeout_s: float = 5.0, strict: bool | None = None,
                 origin: geo.GlobalOrigin = geo.DEFAULT_ORIGIN, has_gnss: bool = False):
        self.ap = autopilot
        links = links if links is not None else {"companion": "onboard", "gcs": "normal"}
        if signing_key is not None and len(signing_key) != SIGNING_KEY_BYTES:
            raise ValueError(f"MAVLink 2 signing key must be {SIGNING_KEY_BYTES} bytes")
        self.links: dict[str, Link] = {
            lid: Link(lid, prof, signing_key, i) for i, (lid, prof) in enumerate(links.items())
        }
        self.strict = self.STRICT_DEFAULT if strict is None else bool(strict)
        self.log: list[EndpointLog] = []
        self.link_timeout_s = link_timeout_s
        self.vehicle = telemetry.VehicleView(autopilot, origin=origin, has_gnss=has_gnss)
        self.commands = Commands(self.vehicle, self._log, self._wake)
        self.mission = MissionManager(autopilot, origin, self._log)
        self.params = parameters.ParamProtocol(autopilot, self._log)
        self._commander_events_sent = 0
        self._thrust_clip_logged_s = -math.inf
        self._not_offboard_logged_s = -math.inf
        self._next_any_due_s = 0.0  # earliest scheduled output over all links: poll() is cheap before it
        self._arrival_s = 0.0  # arrival sim time of the bytes receive() is handling
        self._handlers: dict[int, Handler] = {
            M.MAVLINK_MSG_ID_COMMAND_LONG: self.commands.on_command_long,
            M.MAVLINK_MSG_ID_COMMAND_INT: self.commands.on_command_int,
            M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED: self._on_set_position_target_local_ned,
            M.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET: self._on_set_attitude_target,
            M.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT: self._on_set_position_target_global_int,
            M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: self.params.on_request_list,
            M.MAVLINK_MSG_ID_PARAM_REQUEST_READ: self.params.on_request_read,
            M.MAVLINK_MSG_ID_PARAM_SET: self.params.on_set,
            M.MAVLINK_MSG_ID_TIMESYNC: self._on_timesync,
            M.MAVLINK_MSG_ID_PING: inputs.on_ping,
            M.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL: inputs.on_ftp,
            M.MAVLINK_MSG_ID_MANUAL_CONTROL: inputs.make_manual_control(autopilot),
            M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST: self.mission.on_request_list,
            M.MAVLINK_MSG_ID_MISSION_REQUEST: lambda t, lk, m, s: self.mission.on_request(t, lk, m, s, int_mode=False),
            M.MAVLINK_MSG_ID_MISSION_REQUEST_INT: lambda t, lk, m, s: self.mission.on_request(t, lk, m, s, int_mode=True),
            M.MAVLINK_MSG_ID_MISSION_COUNT: self.mission.on_count,
            M.MAVLINK_MSG_ID_MISSION_ITEM: lambda t, lk, m, s: self.mission.on_item(t, lk, m, s, int_mode=False),
            M.MAVLINK_MSG_ID_MISSION_ITEM_INT: lambda t, lk, m, s: self.mission.on_item(t, lk, m, s, int_mode=True),
            M.MAVLINK_MSG_ID_MISSION_ACK: self.mission.on_ack,
            M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL: self.mission.on_clear_all,
            M.MAVLINK_MSG_ID_MISSION_SET_CURRENT: self.mission.on_set_current,
        }

    @property
    def imu(self) -> ImuSample | None:
        return self.vehicle.imu

    # --- input -------------------------------------------------------------------------------
    def update_sensors(self, imu: ImuSample) -> None:
        """Latest IMU sample for HIGHRES_IMU (the World calls this every control cycle)."""
        self.vehicle.imu = imu

    def update_gnss(self, fix: GnssSample) -> None:
        """Latest fix of the GNSS receiver, for GPS_RAW_INT and the GPS health bit."""
        self.vehicle.gnss = fix

    def _log(self, t_s: float, link_id: str, text: str) -> None:
        self.log.append(EndpointLog(t_s, link_id, text))
        if len(self.log) > 2 * LOG_KEEP:
            del self.log[:LOG_KEEP]

    def _wake(self, t_s: float) -> None:
        self._next_any_due_s = t_s

    def receive(self, t_s: float, data: bytes, link_id: str, arrival_t_s: float | None = None) -> None:
        """Parse and handle bytes a client sent on `link_id`, at sim time `t_s`. Never raises on bad input
        (in strict mode a handler's exception, i.e. an emulator bug, is re-raised).

        `arrival_t_s` (default `t_s`): the sim time the bytes arrived at, >= t_s when a late simulation
        handles them (serve catching up). Freshness is judged on it, as PX4 stamps its setpoints and
        link activity on arrival: the offboard-signal stamp and the link's last-received time.
        """
        link = self.links.get(link_id)
        if link is None:
            raise KeyError(f"unknown link {link_id!r} (have {sorted(self.links)})")
        self._arrival_s = t_s if arrival_t_s is None else max(t_s, arrival_t_s)
        try:
            msgs = link.mav.parse_buffer(bytes(data)) or []
        except Exception as exc:  # pymavlink raises on some malformed input even when robust
            link.stats.rx_bad += 1
            self._log(t_s, link_id, f"malformed MAVLink dropped: {exc}")
            return
        for msg in msgs:
            self._handle(t_s, link, msg)

    def _handle(self, t_s: float, link: Link, msg: M.MAVLink_message) -> None:
        mid = msg.get_msgId()
        if mid == M.MAVLINK_MSG_ID_BAD_DATA:
            link.stats.rx_bad += 1
            reason = str(getattr(msg, "reason", "bad data"))
            if "unknown MAVLink message" in reason or "Unknown MAVLink" in reason:
                link.stats.rx_unknown += 1
            return
        link.stats.rx_messages += 1
        link.last_rx_s = self._arrival_s
        if link.lost_reported:
            link.lost_reported = False
            self._log(t_s, link.id, "link regained")
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
            link.peer = src
            return
        handler = self._handlers.get(mid)
        if handler is None:
            link.stats.rx_unknown += 1
            return
        try:
            handler(t_s, link, msg, src)
        except Exception as exc:  # a bug or garbage field must not stop the vehicle (unless strict)
            if self.strict:
                raise
            self._log(t_s, link.id, f"{msg.get_type()} handling failed and was dropped: {type(exc).__name__}: {exc}")

    # --- offboard setpoints ------------------------------------------------------------------
    def _setpoint_result(self, t_s: float, link: Link, result: object) -> bool:
        """Count and log a rejection; True if the setpoint is good."""
        if isinstance(result, setpoints.Rejected):
            link.stats.setpoints_rejected += 1
            self._log(t_s, link.id, f"setpoint rejected: {result.reason}")
            return False
        return True

    def _accepted(self, t_s: float, link: Link, sp: OffboardSetpoint) -> None:
        if sp.t_s != self._arrival_s:  # the setpoint's stamp is its arrival (PX4: hrt at the receiver)
            sp = dataclasses.replace(sp, t_s=self._arrival_s)
        self.ap.set_offboard(sp)
        link.stats.setpoints_accepted += 1
        mode = self.ap.commander.mode
        if mode != Px4Mode.OFFBOARD and t_s - self._not_offboard_logged_s > NOT_OFFBOARD_LOG_PERIOD_S:
            self._not_offboard_logged_s = t_s
            self._log(t_s, link.id, f"setpoints received in {mode}: kept for OFFBOARD, not flown")

    def _on_set_position_target_local_ned(self, t_s: float, link: Link, msg, src) -> None:
        if not for_us(msg.target_system, msg.target_component):
            link.stats.ignored_other_target += 1
            return
        est = self.ap.estimate
        result = setpoints.decode_position_target(msg, est.q_wxyz if est is not None else None)
        if self._setpoint_result(t_s, link, result):
            self._accepted(t_s, link, OffboardSetpoint("trajectory", t_s, trajectory=result))

    def _on_set_position_target_global_int(self, t_s: float, link: Link, msg, src) -> None:
        if not for_us(msg.target_system, msg.target_component):
            link.stats.ignored_other_target += 1
            return
        home = self.ap.commander.home_nwu_m
        local = inputs.local_from_global_target(msg, self.vehicle.origin, home[2] if home is not None else None)
        est = self.ap.estimate
        result = local if isinstance(local, setpoints.Rejected) else setpoints.decode_position_target(
            local, est.q_wxyz if est is not None else None)
        if self._setpoint_result(t_s, link, result):
            self._accepted(t_s, link, OffboardSetpoint("trajectory", t_s, trajectory=result))

    def _on_set_attitude_target(self, t_s: float, link: Link, msg, src) -> None:
        if not for_us(msg.target_system, msg.target_component):
            link.stats.ignored_other_target += 1
            return
        prev = self.ap.offboard
        prev_thrust = prev.thrust_norm if (prev is not None and prev.kind != "trajectory") else 0.0
        result = setpoints.decode_attitude_target(msg, t_s, prev_thrust)
        if not self._setpoint_result(t_s, link, result):
            return
        sp, note = result
        if note is not None and t_s - self._thrust_clip_logged_s > THRUST_CLIP_LOG_PERIOD_S:
            self._thrust_clip_logged_s = t_s
            self._log(t_s, link.id, note)
        self._accepted(t_s, link, sp)

    # --- time ---------------------------------------------------------------------------------
    def _on_timesync(self, t_s: float, link: Link, msg, src) -> None:
        if msg.tc1 == 0:  # a request: answer with our clock (ns) and the requester's stamp
            link.send(link.mav.timesync_encode(int(t_s * 1e9), msg.ts1))

    # --- output ------------------------------------------------------------------------------
    def poll(self, t_s: float) -> list[tuple[str, bytes]]:
        """Everything due by t_s: heartbeats, streams, STATUSTEXT for new autopilot events, replies."""
        if len(self.ap.commander.events) != self._commander_events_sent:  # called every physics step
            self._statustext()
        self.mission.poll(t_s, self.links.values())
        out: list[tuple[str, bytes]] = []
        if t_s + DUE_EPS_S < self._next_any_due_s:
            for link in self.links.values():  # only replies / STATUSTEXT queued since the last poll
                if link.sink.buf:
                    out.append((link.id, link.take()))
            return out
        v = self.vehicle
        streamable = telemetry.STREAMABLE
        nxt = math.inf
        for link in self.links.values():
            heartbeat_due, due_ids = link.streams.take_due(t_s)
            if heartbeat_due:
                link.send(telemetry.heartbeat(link.mav, v, t_s))
            for mid in due_ids:
                msg = streamable[mid](link.mav, v, t_s)
                if msg is not None:
                    link.send(msg)
            if link.last_rx_s is not None and not link.lost_reported and t_s - link.last_rx_s > self.link_timeout_s:
                link.lost_reported = True
                self._log(t_s, link.id, f"link lost: nothing received for {self.link_timeout_s:.0f} s")
            data = link.take()
            if data:
                out.append((link.id, data))
            nxt = min(nxt, link.streams.next_event_s())
            if link.last_rx_s is not None and not link.lost_reported:
                nxt = min(nxt, link.last_rx_s + self.link_timeout_s + 1e-6)
        self._next_any_due_s = min(nxt, self.mission.next_event_s())
        return out

    def _statustext(self) -> None:
        """New commander events as STATUSTEXT on every link (PX4's mavlink_log)."""
        events = self.ap.commander.events
        if self._commander_events_sent > len(events):
            self._commander_events_sent = 0  # the commander trimmed its log
        for ev in events[self._commander_events_sent:]:
            for link in self.links.values():
                link.send(link.mav.statustext_encode(ev.severity, ev.text[:STATUSTEXT_LEN].encode()))
        self._commander_events_sent = len(events)

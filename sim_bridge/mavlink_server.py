"""The emulated PX4's MAVLink side: a socket-free endpoint (bytes in, bytes out, time passed in).

`Px4Endpoint.receive(t_s, data, link_id)` parses what a client sent on one link (a UDP datagram, or
any slice of a byte stream: partial packets are kept until the rest arrives);
`Px4Endpoint.poll(t_s)` returns `[(link_id, bytes), ...]` to send: command ACKs, requested messages
and the periodic streams due by t_s. `sim_bridge/serve.py` wraps it with UDP sockets and the wall
clock; `sim_bridge/lockstep.py` uses it in memory with the same bytes.

Semantics copied from PX4 (docs/mavlink.md has the tables): HEARTBEAT from sysid 1 / compid 1
(quadrotor, autopilot PX4, custom_mode = main << 16 | sub << 24), COMMAND_LONG / COMMAND_INT
answered with COMMAND_ACK, commands for other system ids ignored, offboard setpoints with PX4's
type_mask rules, the onboard stream set at PX4's default rates (changeable with
SET_MESSAGE_INTERVAL), optional MAVLink 2 signing. Frames: the autopilot works in NWU/FLU; every
conversion to NED/FRD goes through companion.mavlink.frames.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from pymavlink.dialects.v20 import common as mavlink2

from companion.mavlink import frames
from arq_contracts.types import ImuSample

from .autopilot import Autopilot, CmdResult, OffboardSetpoint, TrajectorySetpoint
from .autopilot import qmath as qm
from .autopilot.commander import PX4_MODES

M = mavlink2
NAN = float("nan")

SYSTEM_ID = 1
COMPONENT_ID = 1  # MAV_COMP_ID_AUTOPILOT1

#: PX4's "onboard" (companion) stream set and rates [Hz]; HEARTBEAT is always 1 Hz.
ONBOARD_RATES_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_ATTITUDE: 100.0,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    M.MAVLINK_MSG_ID_HIGHRES_IMU: 50.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0,
    M.MAVLINK_MSG_ID_ODOMETRY: 30.0,
    M.MAVLINK_MSG_ID_ATTITUDE_TARGET: 10.0,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 10.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 5.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
}
#: PX4's "normal" (ground station) set, lower rates.
NORMAL_RATES_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_ATTITUDE: 15.0,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 10.0,
    M.MAVLINK_MSG_ID_HIGHRES_IMU: 1.5,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1.0,
    M.MAVLINK_MSG_ID_ODOMETRY: 1.0,
    M.MAVLINK_MSG_ID_ATTITUDE_TARGET: 2.0,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
}
PROFILES = {"onboard": ONBOARD_RATES_HZ, "normal": NORMAL_RATES_HZ}
#: Messages that can be requested once (REQUEST_MESSAGE) or streamed (SET_MESSAGE_INTERVAL).
MAX_STREAM_RATE_HZ = 1000.0

# SYS_STATUS sensor bits (MAV_SYS_STATUS_SENSOR_*)
_S = M
SENSORS_PRESENT = (
    _S.MAV_SYS_STATUS_SENSOR_3D_GYRO | _S.MAV_SYS_STATUS_SENSOR_3D_ACCEL | _S.MAV_SYS_STATUS_SENSOR_3D_MAG
    | _S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | _S.MAV_SYS_STATUS_SENSOR_VISION_POSITION
    | _S.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | _S.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | _S.MAV_SYS_STATUS_SENSOR_YAW_POSITION | _S.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | _S.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | _S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | _S.MAV_SYS_STATUS_AHRS | _S.MAV_SYS_STATUS_PREARM_CHECK
)

# type_mask bits
POS_IGNORE = 0x7
VEL_IGNORE = 0x38
ACC_IGNORE = 0x1C0
FORCE_SET = 0x200
YAW_IGNORE = 0x400
YAWRATE_IGNORE = 0x800
ATT_RATES_IGNORE = 0x7
ATT_THRUST_BODY_SET = 0x20
ATT_THROTTLE_IGNORE = 0x40
ATT_ATTITUDE_IGNORE = 0x80

FORCE_ARM_MAGIC = 21196
_SETPOINT_LIMIT = 1.0e4  # |position|, |velocity|, |acceleration| beyond this is garbage, not a setpoint


class _Sink:
    """File-like object pymavlink's MAVLink.send() writes into."""

    def __init__(self) -> None:
        self.buf = bytearray()

    def write(self, data: bytes) -> None:
        self.buf += data


@dataclass
class LinkStats:
    rx_messages: int = 0
    rx_bad: int = 0  # bad CRC / garbage / unsigned-when-signing / unknown message chunks
    rx_unknown: int = 0
    setpoints_rejected: int = 0
    setpoints_accepted: int = 0
    ignored_other_target: int = 0
    tx_messages: int = 0
    tx_by_id: dict[int, int] = field(default_factory=dict)


class Link:
    """One MAVLink channel (companion or ground station): parser, encoder, stream schedule."""

    def __init__(self, link_id: str, profile: str, signing_key: bytes | None, link_index: int):
        self.id = link_id
        self.sink = _Sink()
        self.mav = M.MAVLink(self.sink, srcSystem=SYSTEM_ID, srcComponent=COMPONENT_ID)
        self.mav.robust_parsing = True
        if signing_key is not None:
            s = self.mav.signing
            s.secret_key = signing_key
            s.sign_outgoing = True
            s.link_id = link_index
            s.allow_unsigned_callback = None  # PX4 with MAV_SIGN_CFG: unsigned input is dropped
        self.default_rates = dict(PROFILES[profile])
        self.interval_s: dict[int, float] = {mid: 1.0 / hz for mid, hz in self.default_rates.items()}
        self.next_due_s: dict[int, float] = {mid: 0.0 for mid in self.interval_s}
        self.next_heartbeat_s = 0.0
        self.pending_once: list[int] = []
        self.stats = LinkStats()
        self.last_rx_s: float | None = None
        self.peer: tuple[int, int] | None = None
        self.lost_reported = False

    def send(self, msg) -> None:
        self.mav.send(msg)
        self.stats.tx_messages += 1
        mid = msg.get_msgId()
        self.stats.tx_by_id[mid] = self.stats.tx_by_id.get(mid, 0) + 1

    def take(self) -> bytes:
        out = bytes(self.sink.buf)
        self.sink.buf.clear()
        return out


@dataclass(frozen=True)
class EndpointLog:
    t_s: float
    link_id: str
    text: str


class Px4Endpoint:
    """PX4's MAVLink module for the emulated autopilot (see module docstring).

    `links`: {link_id: profile} with profile "onboard" (companion rates) or "normal" (GCS rates).
    `signing_key`: 32-byte MAVLink 2 secret; then outgoing messages are signed and unsigned or
    badly signed input is dropped (counted in stats.rx_bad).
    """

    def __init__(self, autopilot: Autopilot, links: dict[str, str] | None = None, signing_key: bytes | None = None,
                 link_timeout_s: float = 5.0):
        self.ap = autopilot
        links = links if links is not None else {"companion": "onboard", "gcs": "normal"}
        if signing_key is not None and len(signing_key) != 32:
            raise ValueError("MAVLink 2 signing key must be 32 bytes")
        self.links: dict[str, Link] = {
            lid: Link(lid, prof, signing_key, i) for i, (lid, prof) in enumerate(links.items())
        }
        self.imu: ImuSample | None = None
        self.log: list[EndpointLog] = []
        self.link_timeout_s = link_timeout_s
        self._commander_events_sent = 0
        self._thrust_clip_logged_s = -math.inf
        self._not_offboard_logged_s = -math.inf
        self._builder_table = self._make_builders()
        self._next_any_due_s = 0.0  # earliest scheduled output over all links: poll() is cheap before it

    # --- input -------------------------------------------------------------------------------
    def update_sensors(self, imu: ImuSample) -> None:
        """Latest IMU sample for HIGHRES_IMU (the World calls this every control cycle)."""
        self.imu = imu

    def _log(self, t_s: float, link_id: str, text: str) -> None:
        self.log.append(EndpointLog(t_s, link_id, text))
        if len(self.log) > 2000:
            del self.log[:1000]

    def receive(self, t_s: float, data: bytes, link_id: str) -> None:
        """Parse and handle bytes a client sent on `link_id`. Never raises on bad input."""
        link = self.links.get(link_id)
        if link is None:
            raise KeyError(f"unknown link {link_id!r} (have {sorted(self.links)})")
        try:
            msgs = link.mav.parse_buffer(bytes(data)) or []
        except Exception as exc:  # pymavlink raises on some malformed input even when robust
            link.stats.rx_bad += 1
            self._log(t_s, link_id, f"malformed MAVLink dropped: {exc}")
            return
        for msg in msgs:
            self._handle(t_s, link, msg)

    def _handle(self, t_s: float, link: Link, msg) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            link.stats.rx_bad += 1
            reason = getattr(msg, "reason", "bad data")
            if "unknown MAVLink message" in str(reason) or "Unknown MAVLink" in str(reason):
                link.stats.rx_unknown += 1
            return
        link.stats.rx_messages += 1
        link.last_rx_s = t_s
        if link.lost_reported:
            link.lost_reported = False
            self._log(t_s, link.id, "link regained")
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        handler = getattr(self, "_on_" + mtype.lower(), None)
        if mtype == "HEARTBEAT":
            link.peer = src
            return
        if handler is None:
            link.stats.rx_unknown += 1
            return
        try:
            handler(t_s, link, msg, src)
        except Exception as exc:  # a bug or garbage field must not stop the vehicle
            self._log(t_s, link.id, f"{mtype} handling failed and was dropped: {type(exc).__name__}: {exc}")

    @staticmethod
    def _for_us(target_system: int, target_component: int | None = None) -> bool:
        if target_system not in (0, SYSTEM_ID):
            return False
        return target_component is None or target_component in (0, COMPONENT_ID)

    # --- commands ----------------------------------------------------------------------------
    def _on_command_long(self, t_s, link, msg, src):
        if not self._for_us(msg.target_system, msg.target_component):
            link.stats.ignored_other_target += 1
            return
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        self._command(t_s, link, src, msg.command, params)

    def _on_command_int(self, t_s, link, msg, src):
        if not self._for_us(msg.target_system, msg.target_component):
            link.stats.ignored_other_target += 1
            return
        params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        self._command(t_s, link, src, msg.command, params)

    def _ack(self, link: Link, src, command: int, result: int, reason: str, t_s: float) -> None:
        link.send(link.mav.command_ack_encode(command, int(result), 0, 0, src[0], src[1]))
        if result != CmdResult.ACCEPTED:
            self._log(t_s, link.id, f"command {command} -> {CmdResult(result).name}: {reason}")
            if reason and result != CmdResult.UNSUPPORTED:  # PX4 tells the user why, as STATUSTEXT
                link.send(link.mav.statustext_encode(M.MAV_SEVERITY_WARNING, reason[:50].encode()))

    def _command(self, t_s: float, link: Link, src, command: int, p) -> None:
        ap = self.ap
        res, reason = CmdResult.UNSUPPORTED, f"command {command} not supported by the emulator"
        after = None
        if command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] not in (0.0, 1.0):
                res, reason = CmdResult.DENIED, f"param1 must be 0 or 1, got {p[0]!r}"
            else:
                res, reason = ap.cmd_arm(t_s, p[0] == 1.0, force=int(round(p[1])) == FORCE_ARM_MAGIC if math.isfinite(p[1]) else False)
        elif command == M.MAV_CMD_DO_SET_MODE:
            res, reason = self._set_mode(t_s, p)
        elif command == M.MAV_CMD_NAV_TAKEOFF:
            alt = p[6] if math.isfinite(p[6]) else NAN  # AMSL; home is at altitude 0 here
            res, reason = ap.cmd_takeoff(t_s, alt)
        elif command == M.MAV_CMD_NAV_LAND:
            res, reason = ap.cmd_land(t_s)
        elif command == M.MAV_CMD_REQUEST_MESSAGE:
            mid = int(p[0]) if math.isfinite(p[0]) else -1
            if mid in self._builders() or mid in (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, M.MAVLINK_MSG_ID_HEARTBEAT):
                res, reason = CmdResult.ACCEPTED, ""
                after = mid
            else:
                res, reason = CmdResult.DENIED, f"REQUEST_MESSAGE: no message {mid} on this vehicle"
        elif command == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            res, reason, after = CmdResult.ACCEPTED, "", M.MAVLINK_MSG_ID_AUTOPILOT_VERSION
        elif command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            res, reason = self._set_interval(t_s, link, p[0], p[1])
        elif command == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            mid = int(p[0]) if math.isfinite(p[0]) else -1
            if mid in self._builders():
                iv = link.interval_s.get(mid)
                link.send(link.mav.message_interval_encode(mid, int(iv * 1e6) if iv else -1))
                res, reason = CmdResult.ACCEPTED, ""
            else:
                res, reason = CmdResult.DENIED, f"GET_MESSAGE_INTERVAL: no message {mid}"
        self._ack(link, src, command, res, reason, t_s)
        if after is not None:
            self._send_now(t_s, link, after)

    def _set_mode(self, t_s: float, p) -> tuple[CmdResult, str]:
        if not all(math.isfinite(x) for x in p[:3]):
            return CmdResult.DENIED, "DO_SET_MODE parameters must be finite"
        base = int(p[0])
        if not base & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return CmdResult.DENIED, "DO_SET_MODE without MAV_MODE_FLAG_CUSTOM_MODE_ENABLED: PX4 needs custom modes"
        main, sub = int(p[1]), int(p[2])
        name = None
        for n, (m_, s_) in PX4_MODES.items():
            if m_ == main and (s_ == sub or m_ != 4):
                name = n
                break
        if name is None:
            return CmdResult.TEMPORARILY_REJECTED, f"unknown PX4 mode main={main} sub={sub}"
        return self.ap.cmd_set_mode(t_s, name)

    def _set_interval(self, t_s: float, link: Link, p_id: float, p_us: float) -> tuple[CmdResult, str]:
        if not (math.isfinite(p_id) and math.isfinite(p_us)):
            return CmdResult.DENIED, "SET_MESSAGE_INTERVAL parameters must be finite"
        mid, us = int(p_id), float(p_us)
        if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
            return CmdResult.DENIED, "HEARTBEAT rate is fixed at 1 Hz"
        if mid not in self._builders():
            return CmdResult.DENIED, f"SET_MESSAGE_INTERVAL: no message {mid} on this vehicle"
        if us == -1:
            link.interval_s.pop(mid, None)
            link.next_due_s.pop(mid, None)
        elif us == 0:
            hz = link.default_rates.get(mid)
            if hz:
                link.interval_s[mid] = 1.0 / hz
                link.next_due_s[mid] = t_s
                self._next_any_due_s = t_s
            else:
                link.interval_s.pop(mid, None)
        elif us > 0:
            iv = max(us * 1e-6, 1.0 / MAX_STREAM_RATE_HZ)
            link.interval_s[mid] = iv
            link.next_due_s[mid] = t_s
            self._next_any_due_s = t_s
        else:
            return CmdResult.DENIED, f"SET_MESSAGE_INTERVAL: interval {us} us is invalid"
        return CmdResult.ACCEPTED, ""

    # --- offboard setpoints ------------------------------------------------------------------
    def _reject_sp(self, t_s: float, link: Link, why: str) -> None:
        link.stats.setpoints_rejected += 1
        self._log(t_s, link.id, f"setpoint rejected: {why}")

    def _note_not_offboard(self, t_s: float, link: Link) -> None:
        if self.ap.commander.mode != "OFFBOARD" and t_s - self._not_offboard_logged_s > 5.0:
            self._not_offboard_logged_s = t_s
            self._log(t_s, link.id, f"setpoints received in {self.ap.commander.mode}: kept for OFFBOARD, not flown")

    def _on_set_position_target_local_ned(self, t_s, link, msg, src):
        if not self._for_us(msg.target_system, msg.target_component):
            link.stats.ignored_other_target += 1
            return
        tm = msg.type_mask
        if msg.coordinate_frame not in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_NED):
            return self._reject_sp(t_s, link, f"coordinate_frame {msg.coordinate_frame} unsupported (use LOCAL_NED=1 or BODY_NED=8)")
        if tm & FORCE_SET and (tm & ACC_IGNORE) != ACC_IGNORE:
            return self._reject_sp(t_s, link, "force setpoints (type_mask bit 512) are not supported by PX4")

        def field3(first_bit: int, names: tuple[str, str, str]) -> list[float]:
            """Values of three fields, NaN where the type_mask ignores them (PX4's 'unset')."""
            return [NAN if tm & (1 << (first_bit + k)) else float(getattr(msg, n)) for k, n in enumerate(names)]

        pos = field3(0, ("x", "y", "z"))
        vel = field3(3, ("vx", "vy", "vz"))
        acc = field3(6, ("afx", "afy", "afz"))
        used = [v for v, ign in zip(pos + vel + acc, self._ignored_bits(tm)) if not ign]
        if any(not math.isfinite(v) for v in used):
            return self._reject_sp(t_s, link, "NaN/inf in a field the type_mask marks as used")
        if any(abs(v) > _SETPOINT_LIMIT for v in used):
            return self._reject_sp(t_s, link, f"setpoint value beyond {_SETPOINT_LIMIT:g}")
        yaw_used = not tm & YAW_IGNORE
        yawrate_used = not tm & YAWRATE_IGNORE
        if (yaw_used and not math.isfinite(msg.yaw)) or (yawrate_used and not math.isfinite(msg.yaw_rate)):
            return self._reject_sp(t_s, link, "NaN yaw / yaw_rate marked as used")
        if msg.coordinate_frame == M.MAV_FRAME_BODY_NED:
            # velocity/acceleration in a frame rotated by the current heading (PX4)
            yaw_ned = frames.yaw_nwu_to_ned(qm.yaw_of(self.ap.estimate.q_wxyz)) if self.ap.estimate else 0.0
            c, s = math.cos(yaw_ned), math.sin(yaw_ned)
            for vec in (vel, acc):
                if math.isfinite(vec[0]):
                    vec[0], vec[1] = c * vec[0] - s * vec[1], s * vec[0] + c * vec[1]
        sp = TrajectorySetpoint(
            pos_nwu_m=tuple(frames.ned_to_nwu(pos).tolist()),
            vel_nwu_m_s=tuple(frames.ned_to_nwu(vel).tolist()),
            acc_nwu_m_s2=tuple(frames.ned_to_nwu(acc).tolist()),
            yaw_rad=frames.yaw_ned_to_nwu(msg.yaw) if yaw_used else NAN,
            yawrate_rad_s=frames.yaw_ned_to_nwu(msg.yaw_rate) if yawrate_used else NAN,
        )
        if not sp.valid():
            return self._reject_sp(t_s, link, f"type_mask {tm:#06x}: every axis needs a position, velocity or acceleration, x/y in pairs")
        self.ap.set_offboard(OffboardSetpoint("trajectory", t_s, trajectory=sp))
        link.stats.setpoints_accepted += 1
        self._note_not_offboard(t_s, link)

    @staticmethod
    def _ignored_bits(tm: int) -> list[bool]:
        return [bool(tm & (1 << k)) for k in range(9)]

    def _on_set_attitude_target(self, t_s, link, msg, src):
        if not self._for_us(msg.target_system, msg.target_component):
            link.stats.ignored_other_target += 1
            return
        tm = msg.type_mask
        use_att = not tm & ATT_ATTITUDE_IGNORE
        use_thrust = not tm & ATT_THROTTLE_IGNORE
        rate_used = [not tm & (1 << k) for k in range(3)]
        if tm & ATT_THRUST_BODY_SET:
            return self._reject_sp(t_s, link, "thrust_body (type_mask bit 32) is not supported: send normalized thrust")
        q_nwu = None
        if use_att:
            q = [float(x) for x in msg.q]
            n = math.sqrt(sum(x * x for x in q)) if all(math.isfinite(x) for x in q) else NAN
            if not (math.isfinite(n) and abs(n - 1.0) < 0.1):
                return self._reject_sp(t_s, link, f"attitude quaternion {q} is not a unit quaternion")
            q_nwu = tuple(frames.q_ned_frd_to_nwu_flu([x / n for x in q]).tolist())
        rates_frd = [float(msg.body_roll_rate), float(msg.body_pitch_rate), float(msg.body_yaw_rate)]
        if any(u and not math.isfinite(r) for u, r in zip(rate_used, rates_frd)):
            return self._reject_sp(t_s, link, "NaN body rate marked as used")
        rates_frd = [r if u else NAN for u, r in zip(rate_used, rates_frd)]
        rates_flu = tuple(frames.frd_to_flu(rates_frd).tolist())
        if not use_att and not any(rate_used):
            return self._reject_sp(t_s, link, "type_mask ignores both attitude and body rates")
        prev = self.ap.offboard
        thrust = prev.thrust_norm if (prev is not None and prev.kind != "trajectory") else 0.0
        if use_thrust:
            thrust = float(msg.thrust)
            if not math.isfinite(thrust):
                return self._reject_sp(t_s, link, "NaN thrust")
            if thrust < 0.0 or thrust > 1.0:
                if t_s - self._thrust_clip_logged_s > 1.0:
                    self._thrust_clip_logged_s = t_s
                    self._log(t_s, link.id, f"thrust {thrust:g} outside 0..1: clipped")
                thrust = min(1.0, max(0.0, thrust))
        kind = "attitude" if use_att else "rates"
        self.ap.set_offboard(OffboardSetpoint(kind, t_s, q_wxyz=q_nwu, thrust_norm=thrust, body_rates_flu_rad_s=rates_flu))
        link.stats.setpoints_accepted += 1
        self._note_not_offboard(t_s, link)

    # --- other messages ----------------------------------------------------------------------
    def _on_timesync(self, t_s, link, msg, src):
        if msg.tc1 == 0:  # a request: answer with our clock (ns) and the requester's stamp
            link.send(link.mav.timesync_encode(int(t_s * 1e9), msg.ts1))

    def _params(self) -> list[tuple[str, float, int]]:
        c = self.ap.commander.cfg
        obl = {"land": 0, "hold": 1, "hold_then_land": 1}[c.offboard_loss_action]
        real32, int32 = M.MAV_PARAM_TYPE_REAL32, M.MAV_PARAM_TYPE_INT32
        return [
            ("COM_OF_LOSS_T", c.offboard_loss_timeout_s, real32),
            ("COM_OBL_ACT", float(obl), int32),
            ("COM_DISARM_LAND", c.disarm_land_s, real32),
            ("COM_DISARM_PRFLT", c.disarm_preflight_s, real32),
            ("MIS_TAKEOFF_ALT", c.takeoff_alt_m, real32),
            ("MPC_LAND_SPEED", c.land_speed_m_s, real32),
            ("MPC_THR_HOVER", self.ap.af.hover_thrust_norm, real32),
            ("MC_YAW_WEIGHT", self.ap.att_ctl.yaw_weight, real32),
            ("MAV_SYS_ID", float(SYSTEM_ID), int32),
            ("SYS_AUTOSTART", 4001.0, int32),
        ]

    _SETTABLE = {"COM_OF_LOSS_T": "offboard_loss_timeout_s", "COM_DISARM_LAND": "disarm_land_s",
                 "COM_DISARM_PRFLT": "disarm_preflight_s", "MIS_TAKEOFF_ALT": "takeoff_alt_m",
                 "MPC_LAND_SPEED": "land_speed_m_s"}

    def _send_param(self, link: Link, index: int) -> None:
        plist = self._params()
        name, value, ptype = plist[index]
        link.send(link.mav.param_value_encode(name.encode(), float(value), ptype, len(plist), index))

    def _on_param_request_list(self, t_s, link, msg, src):
        if self._for_us(msg.target_system, msg.target_component):
            for i in range(len(self._params())):
                self._send_param(link, i)

    def _on_param_request_read(self, t_s, link, msg, src):
        if not self._for_us(msg.target_system, msg.target_component):
            return
        names = [p[0] for p in self._params()]
        pid = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
        pid = pid.rstrip("\x00")
        if msg.param_index >= 0 and msg.param_index < len(names):
            self._send_param(link, msg.param_index)
        elif pid in names:
            self._send_param(link, names.index(pid))

    def _on_param_set(self, t_s, link, msg, src):
        if not self._for_us(msg.target_system, msg.target_component):
            return
        pid = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
        pid = pid.rstrip("\x00")
        names = [p[0] for p in self._params()]
        if pid not in names:
            self._log(t_s, link.id, f"PARAM_SET {pid}: unknown parameter, ignored")
            return
        if pid in self._SETTABLE and math.isfinite(msg.param_value) and msg.param_value >= 0:
            cmdr = self.ap.commander
            cmdr.cfg = replace(cmdr.cfg, **{self._SETTABLE[pid]: float(msg.param_value)})
        elif pid == "COM_OBL_ACT" and msg.param_value in (0.0, 1.0):
            cmdr = self.ap.commander
            cmdr.cfg = replace(cmdr.cfg, offboard_loss_action="land" if msg.param_value == 0.0 else "hold")
        else:
            self._log(t_s, link.id, f"PARAM_SET {pid}={msg.param_value}: read-only or invalid here, unchanged")
        self._send_param(link, names.index(pid))

    # --- output ------------------------------------------------------------------------------
    def poll(self, t_s: float) -> list[tuple[str, bytes]]:
        """Everything due by t_s: heartbeats, streams, STATUSTEXT for new autopilot events, replies."""
        if len(self.ap.commander.events) != self._commander_events_sent:  # called every physics step
            self._statustext(t_s)
        out: list[tuple[str, bytes]] = []
        if t_s + 1e-9 < self._next_any_due_s:
            for link in self.links.values():  # only replies / STATUSTEXT queued since the last poll
                if link.sink.buf:
                    out.append((link.id, link.take()))
            return out
        builders = self._builder_table
        nxt = math.inf
        for link in self.links.values():
            if t_s + 1e-9 >= link.next_heartbeat_s:
                link.send(self._heartbeat(link))
                link.next_heartbeat_s = self._advance(link.next_heartbeat_s, 1.0, t_s)
            for mid, iv in list(link.interval_s.items()):
                due = link.next_due_s.get(mid, 0.0)
                if t_s + 1e-9 >= due:
                    msg = builders[mid](link, t_s)
                    if msg is not None:
                        link.send(msg)
                    link.next_due_s[mid] = self._advance(due, iv, t_s)
            if link.last_rx_s is not None and not link.lost_reported and t_s - link.last_rx_s > self.link_timeout_s:
                link.lost_reported = True
                self._log(t_s, link.id, f"link lost: nothing received for {self.link_timeout_s:.0f} s")
            data = link.take()
            if data:
                out.append((link.id, data))
            nxt = min(nxt, link.next_heartbeat_s, min(link.next_due_s.values(), default=math.inf))
            if link.last_rx_s is not None and not link.lost_reported:
                nxt = min(nxt, link.last_rx_s + self.link_timeout_s + 1e-6)
        self._next_any_due_s = nxt
        return out

    @staticmethod
    def _advance(due: float, iv: float, t_s: float) -> float:
        """Next due time on the nominal grid (no drift); skip ahead if we fell a whole period behind."""
        nxt = due + iv
        return nxt if nxt > t_s - iv else t_s + iv

    def _send_now(self, t_s: float, link: Link, mid: int) -> None:
        if mid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            link.send(self._autopilot_version(link))
        elif mid == M.MAVLINK_MSG_ID_HEARTBEAT:
            link.send(self._heartbeat(link))
        else:
            msg = self._builders()[mid](link, t_s)
            if msg is not None:
                link.send(msg)

    def _statustext(self, t_s: float) -> None:
        events = self.ap.commander.events
        if self._commander_events_sent > len(events):
            self._commander_events_sent = 0  # the commander trimmed its log
        for ev in events[self._commander_events_sent:]:
            for link in self.links.values():
                link.send(link.mav.statustext_encode(ev.severity, ev.text[:50].encode()))
        self._commander_events_sent = len(events)

    # --- message builders (NWU/FLU -> NED/FRD here, through companion.mavlink.frames) ----------
    def _builders(self):
        return self._builder_table

    def _make_builders(self):
        return {
            M.MAVLINK_MSG_ID_ATTITUDE: self._attitude,
            M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self._attitude_quaternion,
            M.MAVLINK_MSG_ID_HIGHRES_IMU: self._highres_imu,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._local_position_ned,
            M.MAVLINK_MSG_ID_ODOMETRY: self._odometry,
            M.MAVLINK_MSG_ID_ATTITUDE_TARGET: self._attitude_target,
            M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: self._position_target,
            M.MAVLINK_MSG_ID_SYS_STATUS: self._sys_status,
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self._extended_sys_state,
            M.MAVLINK_MSG_ID_HOME_POSITION: self._home_position,
        }

    def _heartbeat(self, link: Link):
        c = self.ap.commander
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if c.mode in ("POSCTL", "ALTCTL", "MANUAL", "STABILIZED"):
            base |= M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
            if c.mode == "POSCTL":
                base |= M.MAV_MODE_FLAG_GUIDED_ENABLED
        else:
            base |= M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED
        if c.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        status = M.MAV_STATE_CRITICAL if c.failsafe else (M.MAV_STATE_ACTIVE if c.armed else M.MAV_STATE_STANDBY)
        return link.mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base, c.custom_mode, status)

    def _est(self):
        return self.ap.estimate

    @staticmethod
    def _ms(t_s: float) -> int:
        return int(t_s * 1000.0) & 0xFFFFFFFF

    def _attitude(self, link, t_s):
        e = self._est()
        if e is None:
            return None
        q = frames.q_nwu_flu_to_ned_frd(e.q_wxyz)
        r, p, y = qm.euler_of(tuple(q.tolist()))
        w = frames.flu_to_frd(e.omega_flu_rad_s)
        return link.mav.attitude_encode(self._ms(t_s), r, p, y, w[0], w[1], w[2])

    def _attitude_quaternion(self, link, t_s):
        e = self._est()
        if e is None:
            return None
        q = frames.q_nwu_flu_to_ned_frd(e.q_wxyz).tolist()
        w = frames.flu_to_frd(e.omega_flu_rad_s)
        return link.mav.attitude_quaternion_encode(self._ms(t_s), q[0], q[1], q[2], q[3], w[0], w[1], w[2], [0.0] * 4)

    def _highres_imu(self, link, t_s):
        imu, e = self.imu, self._est()
        if imu is None or e is None:
            return None
        a = frames.flu_to_frd(imu.accel_flu_m_s2)
        g = frames.flu_to_frd(imu.gyro_flu_rad_s)
        # Earth field (~0.21 G north, 0.43 G down), seen in the body frame; baro from the altitude.
        mag = frames.flu_to_frd(qm.qrotate_inv(e.q_wxyz, (0.21, 0.0, -0.43)))
        alt = e.pos_nwu_m[2]
        pressure_hpa = 1013.25 * (1.0 - 2.25577e-5 * alt) ** 5.25588
        return link.mav.highres_imu_encode(
            int(t_s * 1e6), a[0], a[1], a[2], g[0], g[1], g[2], mag[0], mag[1], mag[2],
            pressure_hpa, 0.0, alt, 25.0, 0x1FFF,
        )

    def _local_position_ned(self, link, t_s):
        e = self._est()
        if e is None:
            return None
        p = frames.nwu_to_ned(e.pos_nwu_m)
        v = frames.nwu_to_ned(e.vel_nwu_m_s)
        return link.mav.local_position_ned_encode(self._ms(t_s), p[0], p[1], p[2], v[0], v[1], v[2])

    def _odometry(self, link, t_s):
        e = self._est()
        if e is None:
            return None
        p = frames.nwu_to_ned(e.pos_nwu_m)
        q = frames.q_nwu_flu_to_ned_frd(e.q_wxyz).tolist()
        v_body = frames.flu_to_frd(qm.qrotate_inv(e.q_wxyz, e.vel_nwu_m_s))  # PX4: velocity in body FRD
        w = frames.flu_to_frd(e.omega_flu_rad_s)
        cov = [NAN] * 21
        return link.mav.odometry_encode(
            int(t_s * 1e6), M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD, p[0], p[1], p[2], q,
            v_body[0], v_body[1], v_body[2], w[0], w[1], w[2], cov, cov, 0, M.MAV_ESTIMATOR_TYPE_AUTOPILOT, 100,
        )

    def _attitude_target(self, link, t_s):
        ap = self.ap
        q = frames.q_nwu_flu_to_ned_frd(ap.q_sp).tolist()
        r = frames.flu_to_frd(ap.rate_sp)
        return link.mav.attitude_target_encode(self._ms(t_s), 0, q, r[0], r[1], r[2], float(ap.thrust_sp_norm))

    def _position_target(self, link, t_s):
        sp = self.ap.traj_sp
        p = frames.nwu_to_ned(sp.pos_nwu_m)
        v = frames.nwu_to_ned(sp.vel_nwu_m_s)
        a = frames.nwu_to_ned(sp.acc_nwu_m_s2)
        tm = 0
        for k, x in enumerate(list(p) + list(v) + list(a)):
            if not math.isfinite(x):
                tm |= 1 << k
        yaw = frames.yaw_nwu_to_ned(sp.yaw_rad) if math.isfinite(sp.yaw_rad) else NAN
        if not math.isfinite(yaw):
            tm |= YAW_IGNORE
        yr = frames.yaw_nwu_to_ned(sp.yawrate_rad_s) if math.isfinite(sp.yawrate_rad_s) else NAN
        if not math.isfinite(yr):
            tm |= YAWRATE_IGNORE
        return link.mav.position_target_local_ned_encode(
            self._ms(t_s), M.MAV_FRAME_LOCAL_NED, tm, p[0], p[1], p[2], v[0], v[1], v[2], a[0], a[1], a[2], yaw, yr,
        )

    def _sys_status(self, link, t_s):
        c = self.ap.commander
        est_ok = self.ap.estimate is not None and self.ap.estimate.valid
        # Subsystems we do not have are reported healthy-but-absent (no geofence: MAVProxy would
        # otherwise announce a "fence breach" on every connect).
        health = SENSORS_PRESENT | M.MAV_SYS_STATUS_GEOFENCE
        if not est_ok:
            health &= ~(M.MAV_SYS_STATUS_SENSOR_VISION_POSITION | M.MAV_SYS_STATUS_PREARM_CHECK)
        if not c.landed and not c.armed:
            health &= ~M.MAV_SYS_STATUS_PREARM_CHECK
        return link.mav.sys_status_encode(SENSORS_PRESENT, SENSORS_PRESENT, health, 250, 16000, 1200, 90,
                                          0, 0, 0, 0, 0, 0)

    def _extended_sys_state(self, link, t_s):
        c = self.ap.commander
        if c.landed:
            ls = M.MAV_LANDED_STATE_ON_GROUND
        elif c.mode == "TAKEOFF":
            ls = M.MAV_LANDED_STATE_TAKEOFF
        elif c.mode == "LAND":
            ls = M.MAV_LANDED_STATE_LANDING
        else:
            ls = M.MAV_LANDED_STATE_IN_AIR
        return link.mav.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED, ls)

    def _home_position(self, link, t_s):
        h = self.ap.commander.home_nwu_m
        if h is None:
            return None
        p = frames.nwu_to_ned(h)
        # No GNSS indoors: a local home (lat/lon 0, altitude 0 mm AMSL), as PX4 reports with mocap only.
        return link.mav.home_position_encode(0, 0, 0, p[0], p[1], p[2], [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(t_s * 1e6))

    def _autopilot_version(self, link):
        caps = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT)
        if link.mav.signing.secret_key is not None:
            caps |= M.MAV_PROTOCOL_CAPABILITY_MAVLINK2  # signing implies MAVLink 2
        version = (1 << 24) | (14 << 16) | (0 << 8) | 255  # reports itself as PX4 v1.14.0 (release)
        return link.mav.autopilot_version_encode(caps, version, version, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0x4152510000000001)

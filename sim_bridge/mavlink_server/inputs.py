"""The other messages PX4's mavlink_receiver handles that the emulator answers: PING, MANUAL_CONTROL,
SET_POSITION_TARGET_GLOBAL_INT (mavlink_receiver.cpp's handle_message_ping / _manual_control /
_set_position_target_global_int) and MAVLink FTP, which the emulator does not have: every request is
refused with the NAK PX4's MavlinkFTP sends for a missing file or an unknown opcode, so a client
(MAVProxy fetches parameters over FTP first) falls back at once instead of timing out.
Each handler is `(t_s, link, msg, src)`, registered by the endpoint."""
from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink2

from arq_contracts.px4 import MavFrame, PositionTargetIgnore

from .. import geo
from ..autopilot import Autopilot
from ..autopilot.autopilot import ManualInput
from . import setpoints
from .links import COMPONENT_ID, SYSTEM_ID, Link

M = mavlink2
NAN = float("nan")

_GLOBAL_ALT_FRAMES = {M.MAV_FRAME_GLOBAL: False, M.MAV_FRAME_GLOBAL_INT: False,
                      M.MAV_FRAME_GLOBAL_RELATIVE_ALT: True, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: True}


def on_ping(t_s: float, link: Link, msg: mavlink2.MAVLink_ping_message, src: tuple[int, int]) -> None:
    """A ping request (target 0/0) is returned to its sender with its time and sequence; a reply to our
    own ping is only counted (PX4 measures the round trip)."""
    if msg.target_system == 0 and msg.target_component == 0:
        link.send(link.mav.ping_encode(msg.time_usec, msg.seq, src[0], src[1]))


def manual_input(t_s: float, msg: mavlink2.MAVLink_manual_control_message) -> ManualInput:
    """MANUAL_CONTROL -> PX4's manual_control_setpoint: x pitch, y roll, r yaw in -1000..1000 -> -1..1,
    z throttle 0..1000 -> -1..1 (500 centred); a value out of its range leaves that axis at 0."""

    def axis(v: int, lo: int = -1000, hi: int = 1000) -> float | None:
        return v if lo <= v <= hi else None

    pitch, roll, yaw, thr = axis(msg.x), axis(msg.y), axis(msg.r), axis(msg.z, 0, 1000)
    return ManualInput(t_s, pitch=(pitch or 0) / 1000.0, roll=(roll or 0) / 1000.0,
                       throttle=(thr / 500.0 - 1.0) if thr is not None else 0.0, yaw=(yaw or 0) / 1000.0)


def make_manual_control(ap: Autopilot) -> Callable:
    def on_manual_control(t_s: float, link: Link, msg, src: tuple[int, int]) -> None:
        if msg.target not in (0, SYSTEM_ID):
            link.stats.ignored_other_target += 1
            return
        ap.set_manual(manual_input(t_s, msg))

    return on_manual_control


def local_from_global_target(msg: mavlink2.MAVLink_set_position_target_global_int_message, origin: geo.GlobalOrigin,
                             home_z_nwu_m: float | None) -> SimpleNamespace | setpoints.Rejected:
    """SET_POSITION_TARGET_GLOBAL_INT as the equivalent SET_POSITION_TARGET_LOCAL_NED (lat/lon projected
    about the origin, the altitude AMSL or above home), for setpoints.decode_position_target."""
    frame = int(msg.coordinate_frame)
    if frame not in _GLOBAL_ALT_FRAMES:
        return setpoints.Rejected(f"SET_POSITION_TARGET_GLOBAL_INT frame {frame} not supported (GLOBAL_INT, GLOBAL_RELATIVE_ALT_INT)")
    tm = int(msg.type_mask)
    x = y = z = NAN
    if not tm & (PositionTargetIgnore.X | PositionTargetIgnore.Y):
        lat, lon = msg.lat_int * 1e-7, msg.lon_int * 1e-7
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            return setpoints.Rejected(f"SET_POSITION_TARGET_GLOBAL_INT lat {lat:g} lon {lon:g}: not a position")
        x, y = geo.project(origin, lat, lon)
    if not tm & PositionTargetIgnore.Z:
        alt = float(msg.alt)
        if not math.isfinite(alt):
            return setpoints.Rejected("NaN altitude marked as used")
        if _GLOBAL_ALT_FRAMES[frame]:
            z = -(alt + (home_z_nwu_m or 0.0))  # NED down of home + alt
        else:
            z = origin.alt_m - alt
    return SimpleNamespace(coordinate_frame=MavFrame.LOCAL_NED, type_mask=tm, x=x, y=y, z=z, vx=msg.vx, vy=msg.vy,
                           vz=msg.vz, afx=msg.afx, afy=msg.afy, afz=msg.afz, yaw=msg.yaw, yaw_rate=msg.yaw_rate,
                           target_system=msg.target_system, target_component=msg.target_component)


#: MAVLink FTP (mavlink_ftp.h): opcodes, the NAK/ACK response opcodes, error codes.
FTP_TERMINATE_SESSION, FTP_RESET_SESSIONS = 1, 2
FTP_FILE_OPCODES = {3, 4, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15}  # list, open, create, write, remove, ..., calc CRC
FTP_RSP_ACK, FTP_RSP_NAK = 128, 129
FTP_ERR_UNKNOWN_COMMAND, FTP_ERR_FILE_NOT_FOUND = 7, 10


def ftp_reply(payload: bytes) -> bytes | None:
    """The FTP response payload to a request payload (None: not a request): ACK for ending sessions
    (there are none), NAK FileNotFound for file operations, NAK UnknownCommand for anything else."""
    if len(payload) < 12:
        return None
    seq = payload[0] | payload[1] << 8
    session, opcode = payload[2], payload[3]
    if opcode >= FTP_RSP_ACK:
        return None
    if opcode in (FTP_TERMINATE_SESSION, FTP_RESET_SESSIONS):
        rsp, size, data = FTP_RSP_ACK, 0, b""
    else:
        err = FTP_ERR_FILE_NOT_FOUND if opcode in FTP_FILE_OPCODES else FTP_ERR_UNKNOWN_COMMAND
        rsp, size, data = FTP_RSP_NAK, 1, bytes([err])
    nxt = (seq + 1) & 0xFFFF
    head = bytes([nxt & 0xFF, nxt >> 8, session, rsp, size, opcode, 0, 0]) + payload[8:12]
    return (head + data).ljust(251, b"\x00")


def on_ftp(t_s: float, link: Link, msg: mavlink2.MAVLink_file_transfer_protocol_message, src: tuple[int, int]) -> None:
    if msg.target_system not in (0, SYSTEM_ID) or msg.target_component not in (0, COMPONENT_ID):
        return
    rsp = ftp_reply(bytes(msg.payload))
    if rsp is not None:
        link.send(link.mav.file_transfer_protocol_encode(0, src[0], src[1], list(rsp)))

"""The mission protocol as PX4's MavlinkMissionManager answers it (src/modules/mavlink/mavlink_mission.cpp).

Upload (MISSION_COUNT -> MISSION_REQUEST_INT/MISSION_REQUEST -> MISSION_ITEM_INT/MISSION_ITEM ... ->
MISSION_ACK), download (MISSION_REQUEST_LIST -> MISSION_COUNT -> requests -> items -> the client's
MISSION_ACK), MISSION_CLEAR_ALL, MISSION_SET_CURRENT, for the three mission types PX4 keeps: the
mission, the geofence and the rally points (MAVProxy's `wp`, `fence` and `rally` use the same protocol).
PX4's rules, each with PX4's answer:
- one transfer at a time (IDLE / SENDLIST / GETLIST); a request while busy is refused with the
  STATUSTEXT and MISSION_ACK PX4 sends; items must come, and be requested, in order (a repeated
  request of the last item is answered again, any other out-of-order request aborts with MAV_MISSION_ERROR);
- the int or float variant follows what the client uses (MISSION_REQUEST switches to MISSION_ITEM);
- the vehicle re-requests an item every 250 ms during an upload and gives up after 5 s of silence
  ("Operation timeout");
- items are checked as PX4's parse_mavlink_mission_item does: frames GLOBAL(_INT), GLOBAL_RELATIVE_ALT
  (_INT) and MISSION, the commands PX4 knows (others MAV_MISSION_UNSUPPORTED, another frame
  MAV_MISSION_UNSUPPORTED_FRAME); fence or rally items in a mission, and polygons of fewer than three
  vertices, are MAV_MISSION_ERROR; more items than PX4 SITL stores, MAV_MISSION_NO_SPACE;
- an accepted mission replaces the navigator's (sim_bridge.autopilot.navigator) from the item flagged
  current, its positions projected about the global origin (sim_bridge.geo); MISSION_CURRENT goes out
  when the current item changes and MISSION_ITEM_REACHED when one is reached (then 10 more times at
  1 Hz), on every link. The geofence and rally points are stored and returned; the emulator does not
  enforce the fence nor use the rally points for RTL.

Download returns the items as they were uploaded; PX4 normalizes some parameters on storage (e.g. a
waypoint's param3 reads back 0), which the emulator does not.
"""
from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Callable, Iterable

from pymavlink.dialects.v20 import common as mavlink2

from .. import geo, ned
from ..autopilot import Autopilot
from ..autopilot.navigator import ItemKind, NavItem
from .links import COMPONENT_ID, SYSTEM_ID, Link

M = mavlink2
Log = Callable[[float, str, str], None]  # (t_s, link_id, text)

RETRY_S = 0.25  # MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT
TIMEOUT_S = 5.0  # MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT
REACHED_REPEATS = 10  # MISSION_ITEM_REACHED re-sent this many times at 1 Hz
MISSION_STATE_NO_MISSION, MISSION_STATE_NOT_STARTED, MISSION_STATE_ACTIVE, MISSION_STATE_PAUSED, MISSION_STATE_COMPLETE = 1, 2, 3, 4, 5
MISSION_MODE_ACTIVE, MISSION_MODE_SUSPENDED = 1, 2


class MissionType(IntEnum):
    MISSION = M.MAV_MISSION_TYPE_MISSION
    FENCE = M.MAV_MISSION_TYPE_FENCE
    RALLY = M.MAV_MISSION_TYPE_RALLY
    ALL = M.MAV_MISSION_TYPE_ALL


#: How many items PX4 SITL stores (CONFIG_NUM_MISSION_ITMES_SUPPORTED, DM_KEY_FENCE_POINTS_MAX, DM_KEY_SAFE_POINTS_MAX).
MAX_COUNT = {MissionType.MISSION: 10000, MissionType.FENCE: 64, MissionType.RALLY: 32}

_GLOBAL_FRAMES = {M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT}
_GLOBAL_INT_FRAMES = {M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
_RELATIVE_FRAMES = {M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
_FENCE_CMDS = {M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
               M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION}
#: Commands PX4 accepts with global coordinates (parse_mavlink_mission_item's first switch).
_POSITION_CMDS = {
    M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TIME, M.MAV_CMD_NAV_LAND,
    M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LOITER_TO_ALT, M.MAV_CMD_NAV_ROI, M.MAV_CMD_DO_SET_ROI,
    M.MAV_CMD_DO_SET_ROI_LOCATION, M.MAV_CMD_NAV_VTOL_TAKEOFF, M.MAV_CMD_NAV_VTOL_LAND, M.MAV_CMD_CONDITION_GATE,
    M.MAV_CMD_NAV_FENCE_RETURN_POINT, *_FENCE_CMDS, M.MAV_CMD_NAV_RALLY_POINT, M.MAV_CMD_COMPONENT_ARM_DISARM,
    M.MAV_CMD_DO_AUTOTUNE_ENABLE,
}
#: Commands PX4 accepts in MAV_FRAME_MISSION (the second switch).
_MISSION_FRAME_CMDS = {
    M.MAV_CMD_DO_JUMP, M.MAV_CMD_NAV_ROI, M.MAV_CMD_DO_SET_ROI, M.MAV_CMD_DO_WINCH, M.MAV_CMD_DO_GRIPPER,
    M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_CMD_DO_SET_HOME, M.MAV_CMD_DO_LAND_START, M.MAV_CMD_DO_TRIGGER_CONTROL,
    M.MAV_CMD_DO_DIGICAM_CONTROL, M.MAV_CMD_DO_MOUNT_CONFIGURE, M.MAV_CMD_DO_MOUNT_CONTROL,
    M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, M.MAV_CMD_SET_CAMERA_FOCUS, M.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE,
    M.MAV_CMD_IMAGE_START_CAPTURE, M.MAV_CMD_IMAGE_STOP_CAPTURE, M.MAV_CMD_VIDEO_START_CAPTURE,
    M.MAV_CMD_VIDEO_STOP_CAPTURE, M.MAV_CMD_DO_CONTROL_VIDEO, M.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
    M.MAV_CMD_OBLIQUE_SURVEY, M.MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL, M.MAV_CMD_SET_CAMERA_MODE,
    M.MAV_CMD_SET_CAMERA_SOURCE, M.MAV_CMD_DO_VTOL_TRANSITION, M.MAV_CMD_NAV_DELAY, M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    M.MAV_CMD_DO_SET_ROI_WPNEXT_OFFSET, M.MAV_CMD_DO_SET_ROI_NONE, M.MAV_CMD_CONDITION_DELAY,
    M.MAV_CMD_CONDITION_DISTANCE, M.MAV_CMD_DO_SET_ACTUATOR, M.MAV_CMD_DO_AUTOTUNE_ENABLE,
    M.MAV_CMD_COMPONENT_ARM_DISARM,
}


@dataclass(frozen=True)
class Item:
    """One stored item: MISSION_ITEM(_INT)'s fields; lat/lon in degrees for global frames (the int
    variant's 1e7 scaling undone), x/y as sent for MAV_FRAME_MISSION."""

    frame: int
    command: int
    current: int
    autocontinue: int
    params: tuple[float, float, float, float]
    x: float
    y: float
    z: float

    @property
    def is_global(self) -> bool:
        return self.frame in _GLOBAL_FRAMES or self.frame in _GLOBAL_INT_FRAMES


def item_from_message(msg: mavlink2.MAVLink_mission_item_message | mavlink2.MAVLink_mission_item_int_message,
                      int_mode: bool) -> Item:
    frame = int(msg.frame)
    if int_mode and frame in (_GLOBAL_INT_FRAMES | _GLOBAL_FRAMES):
        x, y = msg.x * 1e-7, msg.y * 1e-7
    else:
        x, y = float(msg.x), float(msg.y)
    # the int variant's global frames are the same frames as the float ones: keep one spelling
    frame = {M.MAV_FRAME_GLOBAL_INT: M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: M.MAV_FRAME_GLOBAL_RELATIVE_ALT}.get(frame, frame)
    return Item(frame, int(msg.command), int(msg.current), int(msg.autocontinue),
                (float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4)), x, y, float(msg.z))


def check_item(msg: mavlink2.MAVLink_mission_item_message | mavlink2.MAVLink_mission_item_int_message, int_mode: bool,
               mission_type: int) -> int:
    """MAV_MISSION_ACCEPTED or the MAV_MISSION_RESULT PX4 answers for this item."""
    frame, cmd = int(msg.frame), int(msg.command)
    if frame in _GLOBAL_FRAMES or (int_mode and frame in _GLOBAL_INT_FRAMES):
        if cmd not in _POSITION_CMDS:
            return M.MAV_MISSION_UNSUPPORTED
        if cmd in (M.MAV_CMD_NAV_ROI, M.MAV_CMD_DO_SET_ROI) and int(msg.param1) not in (M.MAV_ROI_LOCATION, M.MAV_ROI_NONE):
            return M.MAV_MISSION_INVALID_PARAM1
    elif frame == M.MAV_FRAME_MISSION:
        if cmd not in _MISSION_FRAME_CMDS:
            return M.MAV_MISSION_UNSUPPORTED
        if cmd in (M.MAV_CMD_NAV_ROI, M.MAV_CMD_DO_SET_ROI) and int(msg.param1) not in (
                M.MAV_ROI_NONE, M.MAV_ROI_WPNEXT, M.MAV_ROI_WPINDEX):
            return M.MAV_MISSION_INVALID_PARAM1
    else:
        return M.MAV_MISSION_UNSUPPORTED_FRAME
    if mission_type == MissionType.MISSION and (cmd in _FENCE_CMDS or cmd == M.MAV_CMD_NAV_RALLY_POINT):
        return M.MAV_MISSION_ERROR
    if mission_type == MissionType.FENCE and cmd in (M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                                                    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION):
        if int(msg.param1 + 0.5) < 3:
            return M.MAV_MISSION_ERROR
    return M.MAV_MISSION_ACCEPTED


def _yaw_nwu(deg: float) -> float:
    return ned.heading_nwu_from_ned(math.radians(deg)) if math.isfinite(deg) else math.nan


def nav_items(items: Iterable[Item], origin: geo.GlobalOrigin) -> list[NavItem]:
    """The mission in the navigator's local terms: positions projected about the origin, altitudes
    relative to home or converted from AMSL to the world frame's z (up)."""
    out = []
    for it in items:
        p1, p2, _, p4 = it.params
        xy = None
        z, rel = math.nan, True
        if it.is_global:
            if math.isfinite(it.x) and math.isfinite(it.y) and not (it.x == 0.0 and it.y == 0.0):
                n, e = geo.project(origin, it.x, it.y)
                xy = (n, -e)  # NED -> NWU
            rel = it.frame in _RELATIVE_FRAMES
            z = it.z if rel else it.z - origin.alt_m
        c = it.command
        if c == M.MAV_CMD_NAV_WAYPOINT:
            out.append(NavItem(ItemKind.WAYPOINT, xy, z, rel, hold_s=max(0.0, p1) if math.isfinite(p1) else 0.0,
                               acceptance_radius_m=p2, yaw_rad=_yaw_nwu(p4)))
        elif c == M.MAV_CMD_NAV_TAKEOFF:
            out.append(NavItem(ItemKind.TAKEOFF, None, z, rel, yaw_rad=_yaw_nwu(p4)))
        elif c == M.MAV_CMD_NAV_LAND:
            out.append(NavItem(ItemKind.LAND, xy, z, rel, yaw_rad=_yaw_nwu(p4)))
        elif c == M.MAV_CMD_NAV_LOITER_TIME:
            out.append(NavItem(ItemKind.LOITER_TIME, xy, z, rel, hold_s=max(0.0, p1) if math.isfinite(p1) else 0.0))
        elif c in (M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TO_ALT):
            kind = ItemKind.LOITER_UNLIM if c == M.MAV_CMD_NAV_LOITER_UNLIM else ItemKind.WAYPOINT
            out.append(NavItem(kind, xy, z, rel))
        elif c == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            out.append(NavItem(ItemKind.RTL))
        elif c == M.MAV_CMD_DO_CHANGE_SPEED:
            out.append(NavItem(ItemKind.CHANGE_SPEED, speed_m_s=p2 if int(p1) != 2 and int(p1) != 3 else math.nan))
        elif c in (M.MAV_CMD_NAV_DELAY, M.MAV_CMD_CONDITION_DELAY):
            out.append(NavItem(ItemKind.DELAY, hold_s=max(0.0, p1) if math.isfinite(p1) else 0.0))
        elif c == M.MAV_CMD_DO_JUMP:
            out.append(NavItem(ItemKind.JUMP, jump_to=int(p1), repeat=int(p2)))
        else:
            out.append(NavItem(ItemKind.NOOP))
    return out


def _crc(items: list[Item]) -> int:
    """An opaque id of the stored items (PX4: a CRC32 over them), for MISSION_ACK / MISSION_COUNT."""
    return zlib.crc32(repr(items).encode()) & 0xFFFFFFFF


@dataclass
class _Transfer:
    state: str = "idle"  # "idle" | "sendlist" | "getlist"
    mission_type: int = MissionType.MISSION
    seq: int = 0
    count: int = 0
    partner: tuple[int, int] | None = None
    link: Link | None = None
    int_mode: bool = True
    buf: list[Item] = field(default_factory=list)
    last_sent_s: float = -math.inf
    last_recv_s: float = -math.inf


class MissionManager:
    """The vehicle's mission, fence and rally storage and the transfer state machine (one for all
    links, as PX4 allows one transfer at a time across its instances)."""

    def __init__(self, ap: Autopilot, origin: geo.GlobalOrigin, log: Log):
        self.ap = ap
        self.origin = origin
        self._log = log
        self.store: dict[int, list[Item]] = {t: [] for t in MAX_COUNT}
        self.tr = _Transfer()
        self._sent_current: int | None = None
        self._sent_reached: int | None = None
        self._reached_repeats = 0
        self._next_repeat_s = 0.0

    # --- helpers ---------------------------------------------------------------------------------
    def _text(self, link: Link, text: str, severity: int = M.MAV_SEVERITY_CRITICAL) -> None:
        link.send(link.mav.statustext_encode(severity, text[:50].encode()))

    def _ack(self, link: Link, to: tuple[int, int], result: int, mission_type: int | None = None) -> None:
        mt = self.tr.mission_type if mission_type is None else mission_type
        link.send(link.mav.mission_ack_encode(to[0], to[1], result, mt))

    def _request(self, t_s: float) -> None:
        tr = self.tr
        if tr.link is None or tr.partner is None:
            return
        tr.last_sent_s = t_s
        enc = tr.link.mav.mission_request_int_encode if tr.int_mode else tr.link.mav.mission_request_encode
        tr.link.send(enc(tr.partner[0], tr.partner[1], tr.seq, tr.mission_type))

    def _idle(self) -> None:
        self.tr.state = "idle"

    @staticmethod
    def _for_us(msg) -> bool:
        """PX4's CHECK_SYSID_COMPID_MISSION: our system, our component, the mission planner or all."""
        return msg.target_system == SYSTEM_ID and msg.target_component in (COMPONENT_ID, M.MAV_COMP_ID_MISSIONPLANNER, 0)

    def count(self, mission_type: int) -> int:
        return len(self.store.get(mission_type, []))

    # --- download ----------------------------------------------------------------------------------
    def on_request_list(self, t_s: float, link: Link, msg: mavlink2.MAVLink_mission_request_list_message,
                        src: tuple[int, int]) -> None:
        if not self._for_us(msg):
            return
        tr = self.tr
        if tr.state == "sendlist" and tr.seq == tr.count:
            self._idle()  # all sent, no ACK seen: a new request may start
        mt = int(msg.mission_type)
        if tr.state == "idle" or (tr.state == "sendlist" and tr.mission_type == mt and tr.partner == src):
            tr.state, tr.mission_type, tr.seq, tr.partner, tr.link = "sendlist", mt, 0, src, link
            tr.count = self.count(mt)
            tr.last_recv_s = t_s
            link.send(link.mav.mission_count_encode(src[0], src[1], tr.count, mt))
        else:
            self._text(link, "Mission download request ignored, already active", M.MAV_SEVERITY_INFO)

    def on_request(self, t_s: float, link: Link,
                   msg: mavlink2.MAVLink_mission_request_message | mavlink2.MAVLink_mission_request_int_message,
                   src: tuple[int, int], int_mode: bool) -> None:
        if not self._for_us(msg):
            return
        tr = self.tr
        tr.int_mode = int_mode
        if src != tr.partner:
            self._text(link, "WPM: REJ. CMD: partner id mismatch")
            return
        if tr.state == "idle":
            return  # PX4 ignores it silently (some OSDs send stray requests)
        if tr.state != "sendlist":
            self._text(link, "WPM: REJ. CMD: Busy")
            return
        if int(msg.mission_type) != tr.mission_type:
            return
        tr.last_recv_s = t_s
        seq = int(msg.seq)
        if seq == tr.seq and tr.seq < tr.count:
            tr.seq += 1
        elif seq != tr.seq - 1:
            self._idle()
            self._ack(link, src, M.MAV_MISSION_ERROR)
            self._text(link, "WPM: REJ. CMD: Req. WP was unexpected")
            return
        items = self.store.get(tr.mission_type, [])
        if seq >= len(items):
            self._idle()
            self._ack(link, src, M.MAV_MISSION_ERROR)
            self._text(link, "WPM: REJ. CMD: Req. WP was unexpected")
            return
        link.send(self._item_message(link, src, seq, items[seq], tr.mission_type, int_mode))

    def _item_message(self, link: Link, to: tuple[int, int], seq: int, it: Item, mission_type: int, int_mode: bool):
        current = 1 if seq == self.ap.navigator.progress.current else 0  # PX4 compares every type with the mission's
        autocontinue = 0 if mission_type == MissionType.FENCE else it.autocontinue  # a fence point does not store it
        frame = it.frame
        if int_mode:
            if it.is_global:
                frame = {M.MAV_FRAME_GLOBAL: M.MAV_FRAME_GLOBAL_INT,
                         M.MAV_FRAME_GLOBAL_RELATIVE_ALT: M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}[frame]
                x, y = int(round(it.x * 1e7)), int(round(it.y * 1e7))
            else:
                x, y = int(round(it.x)), int(round(it.y))
            return link.mav.mission_item_int_encode(to[0], to[1], seq, frame, it.command, current, autocontinue,
                                                    *it.params, x, y, it.z, mission_type)
        return link.mav.mission_item_encode(to[0], to[1], seq, frame, it.command, current, autocontinue,
                                            *it.params, float(it.x), float(it.y), it.z, mission_type)

    def on_ack(self, t_s: float, link: Link, msg: mavlink2.MAVLink_mission_ack_message, src: tuple[int, int]) -> None:
        if not self._for_us(msg):
            return
        tr = self.tr
        if src != tr.partner:
            self._text(link, "REJ. WP CMD: partner id mismatch")
            return
        if tr.state == "sendlist" and int(msg.mission_type) == tr.mission_type:
            tr.last_recv_s = t_s
            self._idle()
        elif tr.state == "getlist":
            if msg.type == M.MAV_MISSION_UNSUPPORTED:  # the client wants the other variant
                tr.int_mode = not tr.int_mode
                self._request(t_s)
            elif msg.type == M.MAV_MISSION_OPERATION_CANCELLED:
                self._idle()

    # --- upload ------------------------------------------------------------------------------------
    def on_count(self, t_s: float, link: Link, msg: mavlink2.MAVLink_mission_count_message,
                 src: tuple[int, int]) -> None:
        if not self._for_us(msg):
            return
        tr = self.tr
        mt, n = int(msg.mission_type), int(msg.count)
        if tr.state == "idle":
            tr.partner, tr.link, tr.mission_type, tr.last_recv_s = src, link, mt, t_s
            if mt not in MAX_COUNT:
                self._log(t_s, link.id, f"MISSION_COUNT: mission type {mt} not handled")
                self._ack(link, src, M.MAV_MISSION_ACCEPTED if n == 0 else M.MAV_MISSION_INVALID)
                return
            if n > MAX_COUNT[MissionType(mt)]:
                self._ack(link, src, M.MAV_MISSION_NO_SPACE)
                return
            if n == 0:
                self._commit(t_s, MissionType(mt), [], link.id)
                self._ack(link, src, M.MAV_MISSION_ACCEPTED)
                return
            tr.state, tr.seq, tr.count, tr.buf = "getlist", 0, n, []
        elif tr.state == "getlist":
            tr.last_recv_s = t_s
            if src != tr.partner:
                self._ack(link, src, M.MAV_MISSION_ERROR)
                return
            if tr.seq != 0:
                self._text(link, "WPM: REJ. CMD: Busy")
                self._ack(link, src, M.MAV_MISSION_ERROR)
                return
            # our first MISSION_REQUEST was lost: ask again
        else:
            self._text(link, "WPM: IGN MISSION_COUNT: Busy")
            self._ack(link, src, M.MAV_MISSION_ERROR)
            return
        self._request(t_s)

    def on_item(self, t_s: float, link: Link,
                msg: mavlink2.MAVLink_mission_item_message | mavlink2.MAVLink_mission_item_int_message,
                src: tuple[int, int], int_mode: bool) -> None:
        if not self._for_us(msg):
            return
        tr = self.tr
        tr.int_mode = int_mode
        if src != tr.partner:
            self._text(link, "REJ. MIS ITEM: partner id mismatch")
            return
        if int(msg.mission_type) != tr.mission_type:
            self._ack(link, src, M.MAV_MISSION_ERROR)
            return
        seq = int(msg.seq)
        if tr.state == "idle":
            if tr.seq == seq + 1:  # the last item again: our ACK was lost
                self._ack(link, src, M.MAV_MISSION_ACCEPTED)
            else:
                self._text(link, "IGN MISSION_ITEM: No transfer")
                self._ack(link, src, M.MAV_MISSION_ERROR)
            return
        if tr.state != "getlist":
            self._text(link, "IGN MISSION_ITEM: Busy")
            self._ack(link, src, M.MAV_MISSION_ERROR)
            return
        tr.last_recv_s = t_s
        if seq != tr.seq:
            return  # not the one we asked for: ignored
        result = check_item(msg, int_mode, tr.mission_type)
        if result != M.MAV_MISSION_ACCEPTED:
            if result != M.MAV_MISSION_ERROR:
                self._text(link, "IGN MISSION_ITEM: Invalid item")
            self._ack(link, src, result)
            self._idle()
            return
        tr.buf.append(item_from_message(msg, int_mode))
        tr.seq = seq + 1
        if tr.seq < tr.count:
            self._request(t_s)
            return
        self._idle()
        self._commit(t_s, MissionType(tr.mission_type), tr.buf, link.id)
        self._ack(link, src, M.MAV_MISSION_ACCEPTED)

    def _commit(self, t_s: float, mission_type: MissionType, items: list[Item], link_id: str = "") -> None:
        self.store[mission_type] = list(items)
        if mission_type == MissionType.MISSION:
            current = next((i for i, it in enumerate(items) if it.current), 0)
            self.ap.navigator.set_mission(nav_items(items, self.origin), current)
            self._sent_current = None
        self._log(t_s, link_id, f"{mission_type.name.lower()}: {len(items)} items stored")

    def on_clear_all(self, t_s: float, link: Link, msg: mavlink2.MAVLink_mission_clear_all_message,
                     src: tuple[int, int]) -> None:
        if not self._for_us(msg):
            return
        if self.tr.state != "idle":
            self._text(link, "WPM: IGN CLEAR CMD: Busy")
            return
        mt = int(msg.mission_type)
        self.tr.mission_type = mt
        kinds = list(MAX_COUNT) if mt == MissionType.ALL else ([MissionType(mt)] if mt in MAX_COUNT else [])
        for k in kinds:
            self._commit(t_s, k, [], link.id)
        self._ack(link, src, M.MAV_MISSION_ACCEPTED, mt)

    def on_set_current(self, t_s: float, link: Link, msg: mavlink2.MAVLink_mission_set_current_message,
                       src: tuple[int, int]) -> None:
        if not self._for_us(msg):
            return
        if self.tr.state != "idle":
            self._text(link, "WPM: IGN WP CURR CMD: Busy")
        elif not self.ap.navigator.set_current(int(msg.seq)):
            self._text(link, "WPM: WP CURR CMD: Not in list")

    # --- periodic ----------------------------------------------------------------------------------
    def poll(self, t_s: float, links: Iterable[Link]) -> None:
        """Upload retries and timeouts; MISSION_CURRENT / MISSION_ITEM_REACHED when they change, else
        MISSION_CURRENT at 1 Hz with the reached item again (10 times), on every link, as PX4's
        MavlinkMissionManager::send."""
        tr = self.tr
        if tr.state == "getlist" and t_s - tr.last_sent_s > RETRY_S:
            self._request(t_s)
        elif tr.state != "idle" and t_s - tr.last_recv_s > TIMEOUT_S:
            if tr.link is not None:
                self._text(tr.link, "Operation timeout")
            self._idle()
        prog = self.ap.navigator.progress
        n = self.count(MissionType.MISSION)
        changed = False
        if prog.current != self._sent_current:
            self._sent_current = prog.current
            changed = True
            if n > 0:
                for lk in links:
                    lk.send(mission_current(lk.mav, self.ap, n))
        if prog.reached != self._sent_reached:
            self._sent_reached = prog.reached
            self._reached_repeats = 0
            changed = True
            if n > 0 and prog.reached >= 0:
                for lk in links:
                    lk.send(lk.mav.mission_item_reached_encode(prog.reached))
        if not changed and t_s + 1e-9 >= self._next_repeat_s:
            self._next_repeat_s = t_s + 1.0
            repeat = n > 0 and prog.reached >= 0 and self._reached_repeats < REACHED_REPEATS
            if repeat:
                self._reached_repeats += 1
            for lk in links:
                lk.send(mission_current(lk.mav, self.ap, n))
                if repeat:
                    lk.send(lk.mav.mission_item_reached_encode(prog.reached))

    def next_event_s(self) -> float:
        """When poll has something timed to do next (retries, timeouts, the 1 Hz MISSION_CURRENT)."""
        tr = self.tr
        nxt = self._next_repeat_s
        if tr.state == "getlist":
            nxt = min(nxt, tr.last_sent_s + RETRY_S + 1e-6)
        if tr.state != "idle":
            nxt = min(nxt, tr.last_recv_s + TIMEOUT_S + 1e-6)
        return nxt


def mission_state(ap: Autopilot, count: int) -> tuple[int, int]:
    """(mission_state, mission_mode) of MISSION_CURRENT as PX4's update_mission_state sets them."""
    mode = ap.commander.mode
    mission_mode = MISSION_MODE_ACTIVE if mode in ("MISSION", "TAKEOFF", "LAND") else MISSION_MODE_SUSPENDED
    p = ap.navigator.progress
    if count == 0:
        return MISSION_STATE_NO_MISSION, mission_mode
    if p.finished:
        return MISSION_STATE_COMPLETE, mission_mode
    if mode == "MISSION":
        return MISSION_STATE_ACTIVE, mission_mode
    if p.reached >= 0:
        return MISSION_STATE_PAUSED, mission_mode
    return MISSION_STATE_NOT_STARTED, mission_mode


def mission_current(mav: M.MAVLink, ap: Autopilot, count: int) -> mavlink2.MAVLink_mission_current_message:
    state, mode = mission_state(ap, count)
    return mav.mission_current_encode(ap.navigator.progress.current, count if count > 0 else 0xFFFF, state, mode)

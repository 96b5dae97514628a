"""Which messages a link streams, how often, and when each is next due (PX4's stream set and rates)."""
from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink2

from arq_contracts.px4 import MavResult

M = mavlink2

#: PX4's "onboard" (companion) stream set and rates [Hz] (mavlink_main.cpp, MAVLINK_MODE_ONBOARD), for
#: the messages the emulator has; HEARTBEAT is always 1 Hz. GPS_RAW_INT is "unlimited" on PX4 (every new
#: fix): here the receiver's 10 Hz; without a receiver it sends nothing, as PX4. MISSION_CURRENT (1 Hz,
#: and on change) is the mission manager's, not a stream (mission.py).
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
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 50.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 10.0,
    M.MAVLINK_MSG_ID_VFR_HUD: 10.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    M.MAVLINK_MSG_ID_PING: 1.0,
}
#: PX4's "normal" (ground station) set, lower rates (MAVLINK_MODE_NORMAL).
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
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0,
    M.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    M.MAVLINK_MSG_ID_PING: 0.1,
}
PROFILES = {"onboard": ONBOARD_RATES_HZ, "normal": NORMAL_RATES_HZ}
#: Fastest rate SET_MESSAGE_INTERVAL can ask for.
MAX_STREAM_RATE_HZ = 1000.0
HEARTBEAT_PERIOD_S = 1.0
#: A message is due at t_s if t_s + DUE_EPS_S >= its due time (float grid of sim time).
DUE_EPS_S = 1e-9


def advance(due_s: float, interval_s: float, t_s: float) -> float:
    """Next due time on the nominal grid (no drift); skip ahead if we fell a whole period behind."""
    nxt = due_s + interval_s
    return nxt if nxt > t_s - interval_s else t_s + interval_s


class StreamSchedule:
    """One link's streams: {message id: interval}, each message's next due time, the heartbeat's."""

    def __init__(self, profile: str):
        self.default_rates_hz = dict(PROFILES[profile])
        self.interval_s: dict[int, float] = {mid: 1.0 / hz for mid, hz in self.default_rates_hz.items()}
        self.next_due_s: dict[int, float] = {mid: 0.0 for mid in self.interval_s}
        self.next_heartbeat_s = 0.0

    def take_due(self, t_s: float) -> tuple[bool, list[int]]:
        """(heartbeat due, stream ids due in schedule order) at t_s; moves each to its next slot."""
        heartbeat = t_s + DUE_EPS_S >= self.next_heartbeat_s
        if heartbeat:
            self.next_heartbeat_s = advance(self.next_heartbeat_s, HEARTBEAT_PERIOD_S, t_s)
        due_ids = []
        next_due = self.next_due_s
        for mid, iv in self.interval_s.items():
            due = next_due.get(mid, 0.0)
            if t_s + DUE_EPS_S >= due:
                due_ids.append(mid)
                next_due[mid] = advance(due, iv, t_s)
        return heartbeat, due_ids

    def next_event_s(self) -> float:
        """Earliest time anything on this link is due."""
        return min(self.next_heartbeat_s, min(self.next_due_s.values(), default=math.inf))

    def set_interval(self, t_s: float, mid: int, interval_us: float) -> tuple[MavResult, str]:
        """MAV_CMD_SET_MESSAGE_INTERVAL for a message the caller knows it can build:
        -1 stops it, 0 restores its default rate (stops it if it has none), > 0 sets the interval.
        A changed stream is due at once."""
        if interval_us == -1:
            self.interval_s.pop(mid, None)
            self.next_due_s.pop(mid, None)
        elif interval_us == 0:
            hz = self.default_rates_hz.get(mid)
            if hz:
                self.interval_s[mid] = 1.0 / hz
                self.next_due_s[mid] = t_s
            else:
                self.interval_s.pop(mid, None)
                self.next_due_s.pop(mid, None)
        elif interval_us > 0:
            self.interval_s[mid] = max(interval_us * 1e-6, 1.0 / MAX_STREAM_RATE_HZ)
            self.next_due_s[mid] = t_s
        else:
            return MavResult.DENIED, f"SET_MESSAGE_INTERVAL: interval {interval_us} us is invalid"
        return MavResult.ACCEPTED, ""

"""A scripted PX4 behind the companion's MavlinkPort, in memory, on a shared ManualClock (unit tests only).

It answers what the companion sends through real MAVLink 2 packets (the companion's `mav` packs them,
this side parses them): DO_SET_MODE and ARM_DISARM are acknowledged (or refused, for the commands in
`deny`) and change the reported mode and armed state. Every `recv` returns a HEARTBEAT, a level
pose on the ground and an ATTITUDE_QUATERNION, unless the link is `silent` at the clock's time.
"""
from __future__ import annotations

from pymavlink.dialects.v20 import common as M

from arq_contracts.px4 import Px4Mode
from companion.mavlink import codec


class _Sink:
    def __init__(self) -> None:
        self.buf = bytearray()

    def write(self, data) -> None:
        self.buf += data


class FakeAutopilot:
    def __init__(self, clock, deny: frozenset[int] = frozenset(), silent_from_s: float | None = None,
                 flies: bool = False, fly_height_m: float = 1.0, stuck_at_m: float = 0.0) -> None:
        self.clock = clock
        self.deny = deny
        self.silent_from_s = silent_from_s
        self.flies, self.fly_height_m, self.stuck_at_m = flies, fly_height_m, stuck_at_m
        self.z_m, self.landed, self._t_model, self._t_landed = 0.0, True, None, None
        self._sink = _Sink()
        self.mav = M.MAVLink(self._sink, srcSystem=1, srcComponent=191)  # the companion's side
        self._px4 = M.MAVLink(None, srcSystem=1, srcComponent=1)
        self._rx = M.MAVLink(None)  # parses what the companion sent
        self._tx_parser = M.MAVLink(None)  # parses what this side sends (gives messages their header)
        self.mode, self.armed = "POSCTL", False
        self.sent: list[tuple[float, object]] = []  # (clock time, message) the companion sent
        self._acks: list = []
        self.recv_calls = 0

    # ---- MavlinkPort ----------------------------------------------------------------------------
    def send(self, msg) -> None:
        self.mav.send(msg)
        data, self._sink.buf = bytes(self._sink.buf), bytearray()
        for m in self._rx.parse_buffer(data) or ():
            self.sent.append((self.clock.now_s(), m))
            if m.get_type() == "COMMAND_LONG":
                self._on_command(m)

    def _move(self) -> None:
        t = self.clock.now_s()
        dt, self._t_model = (0.0 if self._t_model is None else t - self._t_model), t
        if not self.flies:
            return
        if self.armed and self.landed and self.mode != "LAND" and self._t_landed is None:
            self.z_m, self.landed = self.fly_height_m, False  # took off
        elif self.armed and not self.landed and self.mode == "LAND":
            self.z_m = max(self.z_m - 0.7 * dt, self.stuck_at_m)
            if self.z_m <= 0.0:
                self.landed, self._t_landed = True, t
        if self.armed and self._t_landed is not None and t - self._t_landed >= 2.0:
            self.armed = False  # COM_DISARM_LAND

    def recv(self) -> list:
        self.recv_calls += 1
        if self.silent_from_s is not None and self.clock.now_s() >= self.silent_from_s:
            return []
        self._move()
        p = self._px4
        mode = Px4Mode(self.mode) if self.mode in Px4Mode.__members__ else Px4Mode.POSCTL
        base = codec.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (codec.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
        out = [p.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base, mode.custom.word, M.MAV_STATE_ACTIVE),
               p.local_position_ned_encode(0, 0.0, 0.0, -self.z_m, 0.0, 0.0, 0.0),
               p.attitude_quaternion_encode(0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), *self._acks]
        if self.flies:
            out.append(p.extended_sys_state_encode(0, M.MAV_LANDED_STATE_ON_GROUND if self.landed
                                                   else M.MAV_LANDED_STATE_IN_AIR))
        self._acks = []
        return self._tx_parser.parse_buffer(b"".join(m.pack(p) for m in out)) or []

    def close(self) -> None:
        pass

    # ---- the autopilot --------------------------------------------------------------------------
    def _on_command(self, m) -> None:
        if m.command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = M.MAV_RESULT_ACCEPTED
        elif m.command in self.deny:
            result = M.MAV_RESULT_DENIED
        elif m.command == M.MAV_CMD_DO_SET_MODE:
            result = M.MAV_RESULT_ACCEPTED
            self.mode = codec.mode_name(int(m.param2) << 16 | int(m.param3) << 24)
        elif m.command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if m.param1 < 0.5 and self.flies and not self.landed:
                result = M.MAV_RESULT_TEMPORARILY_REJECTED  # PX4: "Disarming denied: not landed"
            else:
                result = M.MAV_RESULT_ACCEPTED
                self.armed = m.param1 > 0.5
        elif m.command == M.MAV_CMD_NAV_LAND:
            result = M.MAV_RESULT_ACCEPTED
            self.mode = "LAND"
        else:
            result = M.MAV_RESULT_UNSUPPORTED
        self._acks.append(self._px4.command_ack_encode(m.command, result))

    def sent_of(self, kind: str) -> list[tuple[float, object]]:
        return [(t, m) for t, m in self.sent if m.get_type() == kind]

"""A pymavlink client of a lockstep vehicle in the empty world, for the auto-mode and log-tool tests."""
from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as M

from sim_bridge import geo
from sim_bridge.lockstep import Lockstep
from sim_bridge.world_option import resolve_world

O = geo.DEFAULT_ORIGIN
NAN = float("nan")
FR = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def latlon_e7(north_m: float, west_m: float) -> tuple[int, int]:
    lat, lon = geo.reproject(O, north_m, -west_m)
    return int(round(lat * 1e7)), int(round(lon * 1e7))


class Client:
    """A pymavlink client of the lockstep vehicle: sends, steps, keeps what came back and the truth."""

    def __init__(self, **kw):
        self.ls = Lockstep(robot="arq", walls=resolve_world("empty"), **kw)
        self.mav = M.MAVLink(None, 255, 190)
        self.msgs: list = []
        self.truth: list[tuple[float, tuple[float, float, float]]] = []

    def send(self, msg) -> None:
        self.ls.mavlink_in(msg.pack(self.mav))

    def step(self, dt_s: float = 0.01) -> list:
        self.ls.advance(dt_s)
        self.ls.hall_out()
        new = self.mav.parse_buffer(self.ls.mavlink_out()) or []
        self.msgs += new
        self.truth.append((self.ls.t_s, self.ls.truth.pos_nwu_m))
        return new

    def run(self, seconds: float, until=None) -> None:
        end = self.ls.t_s + seconds
        while self.ls.t_s < end - 1e-9:
            self.step()
            if until is not None and until():
                return

    def command(self, cmd, *p) -> int | None:
        p = list(p) + [0.0] * (7 - len(p))
        self.send(self.mav.command_long_encode(1, 1, cmd, 0, *p))
        new = self.step()
        acks = [m.result for m in new if m.get_type() == "COMMAND_ACK" and m.command == cmd]
        return acks[0] if acks else None

    def upload(self, items, mission_type=M.MAV_MISSION_TYPE_MISSION) -> int:
        """The mission protocol as a GCS speaks it: answer each MISSION_REQUEST_INT, return the ACK type."""
        self.send(self.mav.mission_count_encode(1, 1, len(items), mission_type))
        for _ in range(200):
            for m in self.step():
                if m.get_type() == "MISSION_REQUEST_INT":
                    frame, cmd, p1, p2, p3, p4, x, y, z = items[m.seq]
                    self.send(self.mav.mission_item_int_encode(1, 1, m.seq, frame, cmd, 0, 1, p1, p2, p3, p4, x, y, z,
                                                               mission_type))
                elif m.get_type() == "MISSION_ACK":
                    return m.type
        raise AssertionError("no MISSION_ACK")

    def of_type(self, name: str) -> list:
        return [m for m in self.msgs if m.get_type() == name]

    @property
    def ap(self):
        return self.ls.autopilot

    def min_distance(self, p, t0: float = 0.0) -> float:
        return min(math.dist(p, q) for t, q in self.truth if t >= t0)

"""A pymavlink client flies `arq-sim serve` by hand, as it would fly PX4 SITL."""
from __future__ import annotations

import math
import time

import pytest

pytestmark = pytest.mark.e2e

from pymavlink import mavutil  # noqa: E402

from _serve_helpers import serve  # noqa: E402

M = mavutil.mavlink


class Client:
    """Minimal hand-written offboard client: it keeps the latest of each message type."""

    def __init__(self, port: int):
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
        self.last: dict[str, object] = {}
        self.acks: list = []
        self.texts: list[str] = []

    def pump(self, duration_s: float = 0.0) -> None:
        t_end = time.monotonic() + duration_s
        while True:
            msg = self.conn.recv_match(blocking=duration_s > 0, timeout=max(0.0, t_end - time.monotonic()) or 0.01)
            if msg is not None:
                t = msg.get_type()
                self.last[t] = msg
                if t == "COMMAND_ACK":
                    self.acks.append(msg)
                elif t == "STATUSTEXT":
                    self.texts.append(msg.text)
            if time.monotonic() >= t_end:
                return

    def command(self, cmd: int, *params: float, timeout_s: float = 3.0) -> int:
        p = list(params) + [0.0] * (7 - len(params))
        n0 = len(self.acks)
        self.conn.mav.command_long_send(1, 1, cmd, 0, *p)
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            self.pump(0.05)
            for a in self.acks[n0:]:
                if a.command == cmd:
                    return a.result
        raise AssertionError(f"no COMMAND_ACK for {cmd}")

    def pos_sp(self, x: float, y: float, z_ned: float) -> None:
        self.conn.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x09F8, x, y, z_ned,
                                                         0, 0, 0, 0, 0, 0, 0.0, 0)

    def att_sp(self, q, thrust: float) -> None:
        self.conn.mav.set_attitude_target_send(0, 1, 1, 0x07, q, 0, 0, 0, thrust)

    def fly(self, seconds: float, sp) -> list:
        """Send setpoints at 25 Hz for `seconds`; returns LOCAL_POSITION_NED samples seen."""
        out = []
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            sp()
            self.pump(0.04)
            lp = self.last.get("LOCAL_POSITION_NED")
            if lp is not None:
                out.append(lp)
        return out

    def mode(self) -> str:
        hb = self.last.get("HEARTBEAT")
        return mavutil.interpret_px4_mode(hb.base_mode, hb.custom_mode) if hb else ""


def test_pymavlink_client_flies_offboard_position_then_attitude_then_lands(tmp_path):
    with serve(robot="quad", duration_s=60, tmp_path=tmp_path) as (proc, port, _):
        c = Client(port)
        hb = c.conn.wait_heartbeat(timeout=10)
        assert hb is not None, "no HEARTBEAT within 10 s"
        assert hb.autopilot == M.MAV_AUTOPILOT_PX4 and hb.type == M.MAV_TYPE_QUADROTOR
        assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
        assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 10_000) == M.MAV_RESULT_ACCEPTED
        # hover thrust: what the thrust model says (PARAM MPC_THR_HOVER)
        c.conn.mav.param_request_read_send(1, 1, b"MPC_THR_HOVER", -1)
        c.pump(0.5)
        hover = c.last["PARAM_VALUE"].param_value
        assert 0.3 < hover < 0.7

        # OFFBOARD before any setpoint: refused like PX4
        assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0) == M.MAV_RESULT_TEMPORARILY_REJECTED
        c.fly(0.5, lambda: c.pos_sp(0, 0, -1.5))
        assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0) == M.MAV_RESULT_ACCEPTED
        t_end = time.monotonic() + 12.0
        while time.monotonic() < t_end:  # climb until within 5 cm
            lp = c.fly(0.2, lambda: c.pos_sp(0, 0, -1.5))
            if lp and abs(lp[-1].z + 1.5) < 0.05:
                break
        assert c.mode() == "OFFBOARD" and c.last["HEARTBEAT"].base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        held = c.fly(2.0, lambda: c.pos_sp(0, 0, -1.5))
        assert len(held) > 20
        assert max(abs(s.z + 1.5) for s in held) < 0.1, [round(s.z, 3) for s in held[::10]]

        # attitude setpoints: level, hover thrust -> stays up (the thrust model is consistent)
        att = c.fly(1.5, lambda: c.att_sp([1, 0, 0, 0], hover))
        assert abs(att[-1].z + 1.5) < 0.3 and abs(att[-1].vz) < 0.5
        # a small pitch-forward attitude moves the vehicle north (NED x grows)
        q_pitch = [math.cos(math.radians(-5) / 2), 0, math.sin(math.radians(-5) / 2), 0]  # FRD pitch -5 deg: nose down
        x0 = att[-1].x
        moved = c.fly(1.0, lambda: c.att_sp(q_pitch, hover / math.cos(math.radians(5))))
        assert moved[-1].x - x0 > 0.1

        assert c.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
        t_end = time.monotonic() + 15
        while time.monotonic() < t_end:
            c.pump(0.2)
            hb = c.last["HEARTBEAT"]
            ess = c.last.get("EXTENDED_SYS_STATE")
            if not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and ess and ess.landed_state == M.MAV_LANDED_STATE_ON_GROUND:
                break
        else:
            raise AssertionError(f"not landed+disarmed: mode {c.mode()}, texts {c.texts[-5:]}")
        assert abs(c.last["LOCAL_POSITION_NED"].z) < 0.15
        assert any("Landing detected" in t for t in c.texts)
    assert proc.returncode == 0, proc.stderr_text

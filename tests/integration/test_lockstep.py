"""Lockstep: the emulated PX4 + dynamics + Nano stepped in process, driven with real MAVLink bytes."""
from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as M

from arq_contracts.errors import UserError
from companion.hall.codec import decode_all
from sim_bridge.autopilot import AutopilotConfig, CommanderConfig
from sim_bridge.geo import DEFAULT_ORIGIN
from sim_bridge.lockstep import Lockstep


class ScriptedClient:
    """A scripted offboard client, clocked by vehicle time (so the same script runs in lockstep and
    against `serve` in real time). Setpoints at 25 Hz; `plan(t) -> (x, y, z) NED or None`."""

    SP_PERIOD_S = 0.04

    def __init__(self, plan, arm_at_s: float = 0.5, offboard_at_s: float = 0.7):
        self.mav = M.MAVLink(None, 255, 190)
        self.plan = plan
        self.arm_at_s, self.offboard_at_s = arm_at_s, offboard_at_s
        self.armed_sent = self.offboard_sent = False
        self.next_sp_s = 0.3
        self.acks: list = []
        self.last: dict = {}

    def feed(self, data: bytes) -> None:
        for m in self.mav.parse_buffer(data) or []:
            self.last[m.get_type()] = m
            if m.get_type() == "COMMAND_ACK":
                self.acks.append((m.command, m.result))

    def due(self, t_s: float) -> list[bytes]:
        out = []
        if t_s + 1e-9 >= self.next_sp_s:
            self.next_sp_s += self.SP_PERIOD_S
            p = self.plan(t_s)
            if p is not None:
                out.append(self.mav.set_position_target_local_ned_encode(
                    int(t_s * 1e3), 1, 1, M.MAV_FRAME_LOCAL_NED, 0x09F8, p[0], p[1], p[2], 0, 0, 0, 0, 0, 0, 0.0, 0).pack(self.mav))
        if t_s + 1e-9 >= self.arm_at_s and not self.armed_sent:
            self.armed_sent = True
            out.append(self.mav.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(self.mav))
        if t_s + 1e-9 >= self.offboard_at_s and not self.offboard_sent:
            self.offboard_sent = True
            out.append(self.mav.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0).pack(self.mav))
        return out


def run_lockstep(ls: Lockstep, client: ScriptedClient, t_end_s: float, dt_s: float = 0.002, on_step=None) -> None:
    while ls.t_s < t_end_s - 1e-9:
        for pkt in client.due(ls.t_s):
            ls.mavlink_in(pkt)
        ls.advance(dt_s)
        client.feed(ls.mavlink_out())
        ls.hall_out()
        if on_step is not None:
            on_step(ls)


def hover_then_step(t: float):
    return (0.0, 0.0, -1.0) if t < 3.0 else (0.5, 0.0, -1.0)


def test_api_checks_steps_and_gives_heartbeats_and_hall_bytes():
    with pytest.raises(UserError, match="whole number of physics steps"):
        Lockstep(robot="quad").advance(0.0015)
    with pytest.raises(UserError, match="integer multiple"):
        Lockstep(robot="quad", physics_hz=1000, control_hz=300)
    ls = Lockstep(robot="arq", seed=1)
    ls.advance(0.1)
    assert ls.t_s == pytest.approx(0.1)
    msgs = M.MAVLink(None, 255, 190).parse_buffer(ls.mavlink_out())
    assert [m for m in msgs if m.get_type() == "HEARTBEAT"]
    frames, dec = decode_all(ls.hall_out())
    # 1 kHz Nano; with the arms still, bytes are handed over every hall_idle_s (10 ms in lockstep)
    assert 90 <= len(frames) <= 101 and dec.bad_frames == 0
    assert [f.seq for f in frames] == list(range(frames[0].seq, frames[0].seq + len(frames)))
    assert ls.hall_out() == b""  # drained
    ls.advance(0.1)
    more, _ = decode_all(ls.hall_out())
    assert more[0].seq == frames[-1].seq + 1 and 190 <= len(frames) + len(more) <= 201
    quad = Lockstep(robot="quad")
    quad.advance(0.01)
    assert quad.hall_out() == b""


def test_offboard_hover_holds_within_a_decimetre_and_telemetry_matches_truth():
    ls = Lockstep(robot="quad", seed=0)
    client = ScriptedClient(lambda t: (0.0, 0.0, -1.0))
    zs = []
    run_lockstep(ls, client, 6.0, on_step=lambda s: zs.append(s.truth.pos_nwu_m[2]) if s.t_s > 4.0 else None)
    assert (M.MAV_CMD_COMPONENT_ARM_DISARM, 0) in client.acks and (M.MAV_CMD_DO_SET_MODE, 0) in client.acks
    assert ls.autopilot.commander.mode == "OFFBOARD"
    assert max(abs(z - 1.0) for z in zs) < 0.1
    lp = client.last["LOCAL_POSITION_NED"]
    assert -lp.z == pytest.approx(ls.truth.pos_nwu_m[2], abs=0.01)  # NED z down, mocap noise ~1 mm


def test_lost_client_triggers_hold_then_land_then_disarm():
    cfg = AutopilotConfig(commander=CommanderConfig(failsafe_hold_s=1.0))
    ls = Lockstep(robot="quad", seed=0, autopilot=cfg)
    client = ScriptedClient(lambda t: (0.0, 0.0, -1.0) if t < 3.0 else None)  # vanishes at 3 s
    modes = []
    run_lockstep(ls, client, 10.0, dt_s=0.01, on_step=lambda s: modes.append(s.autopilot.commander.mode))
    seq = [m for i, m in enumerate(modes) if i == 0 or modes[i - 1] != m]
    # PX4: OFFBOARD -> (offboard loss) HOLD -> (failsafe hold time) LAND; disarmed after landing
    assert seq == ["POSCTL", "OFFBOARD", "HOLD", "LAND", "HOLD"], seq
    t_loss = next(e.t_s for e in ls.log[1] if "offboard signal lost" in e.text)
    assert t_loss == pytest.approx(3.0 + 1.0, abs=0.05)  # last setpoint just before 3 s + COM_OF_LOSS_T
    texts = [e.text for e in ls.log[1]]
    assert any("offboard signal lost" in t for t in texts) and any("Landing detected" in t for t in texts)
    assert not ls.autopilot.commander.armed and ls.truth.pos_nwu_m[2] < 0.05


def test_wall_impact_compresses_the_arms_and_the_emulator_keeps_serving():
    ls = Lockstep(robot="arq", seed=0)
    # hover at 1 m, then a setpoint beyond the wall (x = 2.75 m): the robot flies into it
    client = ScriptedClient(lambda t: (0.0, 0.0, -1.0) if t < 2.5 else (3.5, 0.0, -1.0))
    min_arm = [1.0]
    run_lockstep(ls, client, 6.0, dt_s=0.01, on_step=lambda s: min_arm.__setitem__(0, min(min_arm[0], *s.truth.arm_length_m)))
    tr = ls.truth
    assert tr.first_contact_t_s is not None and tr.first_contact_t_s > 2.5
    assert "wall" in tr.first_contact_by_wall_t_s
    assert min_arm[0] < 0.19 - 0.001  # the springs give
    assert tr.max_body_accel_after_contact_m_s2 > 10.0
    hb = client.last["HEARTBEAT"]
    assert hb.custom_mode == 6 << 16  # still OFFBOARD, still talking


def test_takeoff_command_climbs_then_holds_and_land_lands():
    ls = Lockstep(robot="quad", seed=0)
    mav = M.MAVLink(None, 255, 190)
    acks, texts = [], []

    def cmd(c, *p):
        p = list(p) + [0.0] * (7 - len(p))
        ls.mavlink_in(mav.command_long_encode(1, 1, c, 0, *p).pack(mav))
        ls.advance(0.01)
        for m in mav.parse_buffer(ls.mavlink_out()) or []:
            if m.get_type() == "COMMAND_ACK":
                acks.append((m.command, m.result))
            elif m.get_type() == "STATUSTEXT":
                texts.append(m.text)

    ls.advance(0.2)
    cmd(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), float("nan"), float("nan"), 1.2)
    assert acks[-1] == (M.MAV_CMD_NAV_TAKEOFF, M.MAV_RESULT_TEMPORARILY_REJECTED)  # disarmed
    assert any("disarmed" in t for t in texts)  # PX4 says why
    cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    # param7 is AMSL (PX4): home is on the floor at the origin, PX4 SITL's home altitude
    cmd(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), float("nan"), float("nan"), DEFAULT_ORIGIN.alt_m + 1.2)
    assert acks[-1] == (M.MAV_CMD_NAV_TAKEOFF, M.MAV_RESULT_ACCEPTED)
    assert ls.autopilot.commander.mode == "TAKEOFF"
    for _ in range(60):
        ls.advance(0.1)
        if ls.autopilot.commander.mode == "HOLD":
            break
    assert ls.autopilot.commander.mode == "HOLD"  # PX4 switches to Hold when the takeoff altitude is reached
    assert ls.truth.pos_nwu_m[2] == pytest.approx(1.2, abs=0.1)
    cmd(M.MAV_CMD_NAV_LAND)
    ls.advance(5.0)
    assert ls.autopilot.commander.landed and not ls.autopilot.commander.armed


def test_same_seed_same_bytes():
    def run(seed):
        ls = Lockstep(robot="quad", seed=seed)
        c = ScriptedClient(lambda t: (0.0, 0.0, -1.0))
        out = bytearray()
        run_lockstep(ls, c, 1.5, dt_s=0.01, on_step=lambda s: None)
        ls.advance(0.01)
        out += ls.mavlink_out()
        return ls.truth.pos_nwu_m, bytes(out)

    a, b, c = run(3), run(3), run(4)
    assert a == b
    assert a[0] != c[0]
    assert math.isfinite(a[0][2])

"""Px4Endpoint: PX4's MAVLink behaviour, bytes in / bytes out, no sockets, time passed in."""
import math

import pytest
from pymavlink.dialects.v20 import common as M

from arq_contracts.types import ImuSample
from sim_bridge.autopilot import Airframe, Autopilot, Estimate
from sim_bridge.gnss import GnssSample
from sim_bridge.mavlink_server import ONBOARD_RATES_HZ, Px4Endpoint

AF = Airframe(mass_kg=1.4, inertia_diag_kg_m2=(0.012, 0.013, 0.022), arm_length_m=0.19, c_tau_m=0.016,
              max_thrust_per_motor_N=6.0)


class Rig:
    """An endpoint around a real Autopilot fed a fixed estimate, and a pymavlink 'client'."""

    def __init__(self, key: bytes | None = None, pos=(0.0, 0.0, 0.0), gnss: bool = False):
        self.ap = Autopilot(AF)
        self.ep = Px4Endpoint(self.ap, links={"companion": "onboard", "gcs": "normal"}, signing_key=key, has_gnss=gnss)
        self.gnss = gnss
        self.cli = M.MAVLink(None, 255, 190)
        if key is not None:
            self.cli.signing.secret_key = key
            self.cli.signing.sign_outgoing = True
        self.pos = pos
        self.t = 0.0
        self.msgs: list = []
        self.tick(0.0)

    def tick(self, t: float) -> list:
        self.t = t
        est = Estimate(t, self.pos, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), True)
        self.ap.update(t, est, None)
        self.ep.update_sensors(ImuSample(t, (0.0, 0.0, 9.81), (0.0, 0.0, 0.0)))
        if self.gnss and abs(t * 10 - round(t * 10)) < 1e-6:  # a 10 Hz receiver
            self.ep.update_gnss(GnssSample(t, self.pos, (0.0, 0.0, 0.0), 3, 10, 0.4, 0.5, 0.05, 0.7, 1.1))
        new = []
        for lid, data in self.ep.poll(t):
            if lid == "companion":
                new += self.cli.parse_buffer(data) or []
        self.msgs += new
        return new

    def run(self, t_end: float, dt: float = 0.001) -> list:
        out = []
        n = round((t_end - self.t) / dt)
        t0 = self.t
        for k in range(1, n + 1):
            out += self.tick(t0 + k * dt)
        return out

    def send(self, msg, link="companion") -> list:
        self.ep.receive(self.t, msg.pack(self.cli), link)
        return self.tick(self.t)

    def command(self, cmd, *p, target=(1, 1)):
        p = list(p) + [0.0] * (7 - len(p))
        new = self.send(self.cli.command_long_encode(target[0], target[1], cmd, 0, *p))
        acks = [m for m in new if m.get_type() == "COMMAND_ACK" and m.command == cmd]
        return acks[0].result if acks else None


def of_type(msgs, name):
    return [m for m in msgs if m.get_type() == name]


def test_heartbeat_identifies_a_px4_quadrotor_in_posctl():
    r = Rig()
    hb = of_type(r.msgs, "HEARTBEAT")[0]
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
    assert hb.type == M.MAV_TYPE_QUADROTOR and hb.autopilot == M.MAV_AUTOPILOT_PX4
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.custom_mode == 3 << 16 and hb.system_status == M.MAV_STATE_STANDBY


def test_default_onboard_stream_rates():
    r = Rig(gnss=True)  # GPS_RAW_INT needs a receiver
    msgs = r.run(10.0)
    counts = {}
    for m in msgs:
        counts[m.get_msgId()] = counts.get(m.get_msgId(), 0) + 1
    assert counts[M.MAVLINK_MSG_ID_HEARTBEAT] == pytest.approx(10, abs=1)
    for mid, hz in ONBOARD_RATES_HZ.items():
        assert counts.get(mid, 0) == pytest.approx(10 * hz, rel=0.05, abs=1), M.mavlink_map[mid].msgname


def test_set_message_interval_raises_disables_and_restores_rates():
    r = Rig()
    mid = M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
    assert r.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 4000) == M.MAV_RESULT_ACCEPTED  # 250 Hz
    n = len(of_type(r.run(r.t + 2.0), "ATTITUDE_QUATERNION"))
    assert n == pytest.approx(500, abs=2)
    assert r.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, -1) == M.MAV_RESULT_ACCEPTED
    assert of_type(r.run(r.t + 1.0), "ATTITUDE_QUATERNION") == []
    assert r.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 0) == M.MAV_RESULT_ACCEPTED
    assert len(of_type(r.run(r.t + 1.0), "ATTITUDE_QUATERNION")) == pytest.approx(50, abs=1)
    assert r.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 1000) == M.MAV_RESULT_FAILED  # as PX4 SITL answers


def test_commands_other_targets_unknown_commands_and_requests():
    r = Rig()
    assert r.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=(42, 1)) is None  # another system: silent
    assert not r.ap.commander.armed
    assert r.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0) == M.MAV_RESULT_TEMPORARILY_REJECTED  # no setpoints
    assert r.command(M.MAV_CMD_DO_SET_MODE, 1, 99, 0) == M.MAV_RESULT_TEMPORARILY_REJECTED  # no such mode
    assert r.command(M.MAV_CMD_DO_SET_MODE, 0, 4, 3) == M.MAV_RESULT_DENIED  # no custom-mode flag
    assert r.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 3) == M.MAV_RESULT_ACCEPTED and r.ap.commander.mode == "HOLD"
    assert r.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0.5) == M.MAV_RESULT_DENIED
    assert r.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=(0, 0)) == M.MAV_RESULT_ACCEPTED  # broadcast
    assert r.ap.commander.armed
    assert r.command(M.MAV_CMD_DO_FENCE_ENABLE, 1) == M.MAV_RESULT_UNSUPPORTED
    new = r.send(r.cli.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0))
    assert of_type(new, "COMMAND_ACK")[0].result == M.MAV_RESULT_ACCEPTED
    assert len(of_type(new, "HOME_POSITION")) == 1
    new = r.send(r.cli.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0))
    assert of_type(new, "AUTOPILOT_VERSION")[0].capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    # the ACK goes back to the requester's ids, and only on its link
    ack = of_type(new, "COMMAND_ACK")[0]
    assert (ack.target_system, ack.target_component) == (255, 190)


def test_malformed_truncated_and_unknown_input_keeps_the_endpoint_running():
    r = Rig()
    pkt = r.cli.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(r.cli)
    r.ep.receive(0.0, b"\xfd\x09garbage\x00\xff" * 20, "companion")
    bad = bytearray(pkt)
    bad[-1] ^= 0xFF  # CRC broken
    r.ep.receive(0.0, bytes(bad), "companion")
    assert not r.ap.commander.armed
    assert r.ep.links["companion"].stats.rx_bad > 0
    r.ep.receive(0.0, pkt[:7], "companion")  # truncated: the rest comes in the next datagram/read
    r.ep.receive(0.0, pkt[7:], "companion")
    assert r.ap.commander.armed
    r.send(r.cli.debug_encode(0, 1, 2.0))  # valid MAVLink, not handled
    assert r.ep.links["companion"].stats.rx_unknown >= 1
    assert len(of_type(r.run(r.t + 1.0), "HEARTBEAT")) == 1


def _pos(r, tm, x=0.0, y=0.0, z=-1.0, vx=0.0, frame=M.MAV_FRAME_LOCAL_NED):
    return r.cli.set_position_target_local_ned_encode(0, 1, 1, frame, tm, x, y, z, vx, 0, 0, 0, 0, 0, 0.0, 0)


def test_position_setpoints_follow_px4_type_mask_rules_and_convert_ned_to_nwu():
    r = Rig()
    r.send(_pos(r, 0x09F8, 1.0, 2.0, -3.0))  # MAVSDK position
    sp = r.ap.offboard.trajectory
    assert sp.pos_nwu_m == (1.0, -2.0, 3.0) and all(math.isnan(v) for v in sp.vel_nwu_m_s + sp.acc_nwu_m_s2)
    r.send(_pos(r, 0x09C7, vx=0.5))  # MAVSDK velocity
    sp = r.ap.offboard.trajectory
    assert all(math.isnan(v) for v in sp.pos_nwu_m) and sp.vel_nwu_m_s == (0.5, -0.0, -0.0)
    for tm in (0x09C0, 2048):
        assert r.send(_pos(r, tm)) is not None and r.ap.offboard.t_s == r.t
    n0 = r.ep.links["companion"].stats.setpoints_rejected
    r.send(_pos(r, 0x0FFE))  # only x: not a complete setpoint
    r.send(_pos(r, 0x09F8, x=float("nan")))  # NaN in a used field
    r.send(_pos(r, 0x09F8, frame=M.MAV_FRAME_GLOBAL_INT))  # frame PX4 does not take here
    assert r.ep.links["companion"].stats.setpoints_rejected == n0 + 3
    r.send(_pos(r, 0x09F8 | 0x38, vx=float("nan")))  # NaN only in an ignored field: fine
    assert r.ep.links["companion"].stats.setpoints_rejected == n0 + 3
    assert any("NaN" in e.text for e in r.ep.log)


def test_attitude_setpoints_thrust_range_quaternion_frames_and_signing_free_default():
    r = Rig()
    q_ned = [math.cos(0.1), 0.0, math.sin(0.1), 0.0]  # pitch +0.2 rad FRD (nose up)
    r.send(r.cli.set_attitude_target_encode(0, 1, 1, 0x07, q_ned, 0, 0, 0, 0.6))
    ob = r.ap.offboard
    assert ob.kind == "attitude" and ob.thrust_norm == pytest.approx(0.6)  # float32 on the wire
    assert ob.q_wxyz == pytest.approx((math.cos(0.1), 0.0, -math.sin(0.1), 0.0))  # FLU: pitch -0.2 rad is nose up
    r.send(r.cli.set_attitude_target_encode(0, 1, 1, 0x07, q_ned, 0, 0, 0, 1.7))
    assert r.ap.offboard.thrust_norm == 1.0 and any("clipped" in e.text for e in r.ep.log)
    n0 = r.ep.links["companion"].stats.setpoints_rejected
    r.send(r.cli.set_attitude_target_encode(0, 1, 1, 0x07, q_ned, 0, 0, 0, float("nan")))
    r.send(r.cli.set_attitude_target_encode(0, 1, 1, 0x07, [0.0, 0.0, 0.0, 0.0], 0, 0, 0, 0.5))
    assert r.ep.links["companion"].stats.setpoints_rejected == n0 + 2
    r.send(r.cli.set_attitude_target_encode(0, 1, 1, 0x80, [1, 0, 0, 0], 0.1, 0.2, -0.3, 0.5))  # rates only
    assert r.ap.offboard.kind == "rates" and r.ap.offboard.body_rates_flu_rad_s == pytest.approx((0.1, -0.2, 0.3))


def test_offboard_flow_and_the_failsafe_when_the_client_vanishes():
    r = Rig(pos=(0.0, 0.0, 1.0))
    r.ap.commander.landed = False  # flying (the estimate says 1 m above home)
    r.ap.commander.home_nwu_m = (0.0, 0.0, 0.0)
    for k in range(10):
        r.send(_pos(r, 0x09F8, z=-1.0))
        r.run(r.t + 0.05)
    assert r.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196) == M.MAV_RESULT_ACCEPTED  # forced: in the air
    assert r.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0) == M.MAV_RESULT_ACCEPTED
    hb = of_type(r.run(r.t + 1.0), "HEARTBEAT")[-1]
    assert hb.custom_mode == 6 << 16 and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    # client stops sending: after COM_OF_LOSS_T the vehicle holds, and says so
    new = r.run(r.t + 2.0)
    hb = of_type(new, "HEARTBEAT")[-1]
    assert hb.custom_mode == (4 << 16) | (3 << 24) and hb.system_status == M.MAV_STATE_CRITICAL
    assert any("offboard signal lost" in m.text for m in of_type(r.msgs, "STATUSTEXT"))


def test_signing_signs_output_and_drops_unsigned_input():
    key = bytes(range(32))
    r = Rig(key=key)
    assert r.cli.signing.goodsig_count > 0 and r.cli.signing.badsig_count == 0
    unsigned = M.MAVLink(None, 255, 190)
    pkt = unsigned.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(unsigned)
    r.ep.receive(r.t, pkt, "companion")
    assert not r.ap.commander.armed
    assert r.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED  # signed with the key: accepted


def test_params_list_read_and_set():
    r = Rig()
    new = r.send(r.cli.param_request_list_encode(1, 1))
    names = {m.param_id for m in of_type(new, "PARAM_VALUE")}
    assert {"COM_OF_LOSS_T", "MPC_THR_HOVER", "MIS_TAKEOFF_ALT"} <= names
    new = r.send(r.cli.param_set_encode(1, 1, b"COM_OF_LOSS_T", 2.5, M.MAV_PARAM_TYPE_REAL32))
    assert of_type(new, "PARAM_VALUE")[0].param_value == 2.5
    assert r.ap.commander.cfg.offboard_loss_timeout_s == 2.5
    new = r.send(r.cli.timesync_encode(0, 123456))
    assert of_type(new, "TIMESYNC")[0].ts1 == 123456

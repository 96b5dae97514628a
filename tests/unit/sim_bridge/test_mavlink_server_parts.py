"""The pieces of the emulated PX4's MAVLink module: parameter table, command table, stream schedule,
setpoint decoding, strict mode."""
import math
import struct

import pytest
from pymavlink.dialects.v20 import common as M

from arq_contracts.px4 import MavCmd, MavResult, ParamType
from sim_bridge.autopilot import Airframe, Autopilot, Estimate
from sim_bridge.lockstep import Lockstep
from sim_bridge.mavlink_server import Px4Endpoint, parameters, setpoints
from sim_bridge.mavlink_server.streams import StreamSchedule

AF = Airframe(mass_kg=1.4, inertia_diag_kg_m2=(0.012, 0.013, 0.022), arm_length_m=0.19, c_tau_m=0.016,
              max_thrust_per_motor_N=6.0)
CLI = M.MAVLink(None, 255, 190)


def endpoint(strict=None):
    ap = Autopilot(AF)
    ap.update(0.0, Estimate(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), True))
    return ap, Px4Endpoint(ap, links={"companion": "onboard"}, strict=strict)


def replies(ep, msg, t=0.0):
    ep.receive(t, msg.pack(CLI), "companion")
    return [m for _, d in ep.poll(t) for m in CLI.parse_buffer(d) or []]


# --- parameters --------------------------------------------------------------------------------
def test_fresh_emulator_parameters_are_px4_mains_defaults():
    ap = Autopilot(AF)
    with_default = [p for p in parameters.PARAMS if p.default is not None]
    assert len(with_default) >= 6
    for p in with_default:
        assert p.read(ap) == pytest.approx(p.default), p.name
        assert p.px4_min is None or p.read(ap) >= p.px4_min
        assert p.px4_max is None or p.read(ap) <= p.px4_max


def test_every_parameter_has_a_px4_type_and_integers_are_integral():
    ap = Autopilot(AF)
    assert len({p.name for p in parameters.PARAMS}) == len(parameters.PARAMS)
    for p in parameters.PARAMS:
        assert p.type in (ParamType.INT32, ParamType.REAL32) and len(p.name) <= 16
        if p.type == ParamType.INT32:
            assert float(p.read(ap)).is_integer(), p.name


def test_param_set_applies_what_the_table_allows_and_answers_the_value_in_force():
    ap, ep = endpoint()
    (pv,) = [m for m in replies(ep, CLI.param_set_encode(1, 1, b"COM_OF_LOSS_T", -1.0, M.MAV_PARAM_TYPE_REAL32))
             if m.get_type() == "PARAM_VALUE"]
    assert pv.param_value == 1.0 and ap.commander.cfg.offboard_loss_timeout_s == 1.0  # negative: refused
    hover = ap.af.hover_thrust_norm
    (pv,) = [m for m in replies(ep, CLI.param_set_encode(1, 1, b"MPC_THR_HOVER", 0.3, M.MAV_PARAM_TYPE_REAL32))
             if m.get_type() == "PARAM_VALUE"]
    assert pv.param_value == pytest.approx(hover)  # read-only here
    replies(ep, CLI.param_set_encode(1, 1, b"COM_OBL_ACT", 0.0, M.MAV_PARAM_TYPE_INT32))
    assert ap.commander.cfg.offboard_loss_action == "land"
    assert [m for m in replies(ep, CLI.param_set_encode(1, 1, b"NO_SUCH_PARAM", 1.0, M.MAV_PARAM_TYPE_REAL32))
            if m.get_type() == "PARAM_VALUE"] == []
    assert sum("read-only or invalid" in e.text for e in ep.log) == 2
    (pv,) = [m for m in replies(ep, CLI.param_request_read_encode(1, 1, b"MAV_SYS_ID", -1)) if m.get_type() == "PARAM_VALUE"]
    # PX4's bytewise encoding: the int32 1's bytes in the float's place (not the C-cast 1.0)
    assert (struct.pack("<f", pv.param_value), pv.param_type, pv.param_index, pv.param_count) == (
        struct.pack("<i", 1), M.MAV_PARAM_TYPE_INT32, parameters.INDEX["MAV_SYS_ID"], len(parameters.PARAMS))


# --- commands ----------------------------------------------------------------------------------
def test_command_table_is_keyed_on_mav_cmd_and_acks_every_command():
    ap, ep = endpoint()
    assert set(ep.commands.table) <= set(MavCmd) and all(isinstance(k, MavCmd) for k in ep.commands.table)
    for cmd in (M.MAV_CMD_DO_FENCE_ENABLE, 31999):  # not in the table: UNSUPPORTED, still answered
        acks = [m for m in replies(ep, CLI.command_long_encode(1, 1, cmd, 0, 0, 0, 0, 0, 0, 0, 0)) if m.get_type() == "COMMAND_ACK"]
        assert [(a.command, a.result) for a in acks] == [(cmd, MavResult.UNSUPPORTED)]
    # COMMAND_INT carries the same commands
    acks = [m for m in replies(ep, CLI.command_int_encode(1, 1, 0, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 1, 0, 0, 0, 0, 0, 0))
            if m.get_type() == "COMMAND_ACK"]
    assert acks[0].result == MavResult.ACCEPTED and ap.commander.armed


def test_get_message_interval_answers_before_the_ack():
    ap, ep = endpoint()
    got = replies(ep, CLI.command_long_encode(1, 1, M.MAV_CMD_GET_MESSAGE_INTERVAL, 0, M.MAVLINK_MSG_ID_ODOMETRY, 0, 0, 0, 0, 0, 0))
    kinds = [m.get_type() for m in got if m.get_type() in ("MESSAGE_INTERVAL", "COMMAND_ACK")]
    assert kinds == ["MESSAGE_INTERVAL", "COMMAND_ACK"]
    mi = [m for m in got if m.get_type() == "MESSAGE_INTERVAL"][0]
    assert mi.interval_us == int(1e6 / 30.0)  # ODOMETRY at PX4's onboard 30 Hz


# --- streams -----------------------------------------------------------------------------------
def test_stream_schedule_keeps_a_fixed_grid_and_drops_a_stopped_stream_entirely():
    s = StreamSchedule("onboard")
    mid = M.MAVLINK_MSG_ID_HOME_POSITION  # 0.5 Hz
    assert mid in s.take_due(0.0)[1] and mid not in s.take_due(1.999)[1] and mid in s.take_due(2.0)[1]
    assert s.set_interval(2.0, mid, -1)[0] == MavResult.ACCEPTED
    assert mid not in s.interval_s and mid not in s.next_due_s
    assert s.set_interval(2.0, mid, -5)[0] == MavResult.DENIED
    # 0 = default rate; for a message without one it stops it, leaving no due time behind
    assert s.set_interval(2.0, M.MAVLINK_MSG_ID_ODOMETRY, 1000)[0] == MavResult.ACCEPTED
    del s.default_rates_hz[M.MAVLINK_MSG_ID_ODOMETRY]
    assert s.set_interval(2.0, M.MAVLINK_MSG_ID_ODOMETRY, 0)[0] == MavResult.ACCEPTED
    assert M.MAVLINK_MSG_ID_ODOMETRY not in s.next_due_s


# --- setpoints ---------------------------------------------------------------------------------
def test_body_ned_velocity_is_turned_by_the_heading():
    s = math.sin(math.pi / 4)
    msg = CLI.set_position_target_local_ned_encode(0, 1, 1, M.MAV_FRAME_BODY_NED, 0x09C7, 0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0)
    sp = setpoints.decode_position_target(msg, (s, 0.0, 0.0, s))  # nose west: "forward" is west
    assert sp.vel_nwu_m_s == pytest.approx((0.0, 1.0, 0.0), abs=1e-12)
    assert setpoints.decode_position_target(msg, None).vel_nwu_m_s == pytest.approx((1.0, 0.0, 0.0))


def test_attitude_target_keeps_the_previous_thrust_when_throttle_is_ignored():
    msg = CLI.set_attitude_target_encode(0, 1, 1, 0x07 | 0x40, [1, 0, 0, 0], 0, 0, 0, 0.9)
    sp, note = setpoints.decode_attitude_target(msg, 1.0, 0.42)
    assert sp.kind == "attitude" and sp.thrust_norm == 0.42 and note is None
    bad = CLI.set_attitude_target_encode(0, 1, 1, 0x07 | 0x20, [1, 0, 0, 0], 0, 0, 0, 0.5)
    assert isinstance(setpoints.decode_attitude_target(bad, 1.0, 0.0), setpoints.Rejected)


# --- strict mode -------------------------------------------------------------------------------
def _arm_packet():
    return CLI.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(CLI)


def test_strict_mode_reraises_handler_errors_lenient_mode_logs_and_drops_them(monkeypatch):
    def broken(*a, **kw):
        raise RuntimeError("emulator bug")

    ap, lenient = endpoint(strict=False)
    monkeypatch.setattr(ap, "cmd_arm", broken)
    lenient.receive(0.0, _arm_packet(), "companion")
    assert any("COMMAND_LONG handling failed and was dropped: RuntimeError: emulator bug" in e.text for e in lenient.log)

    ap, strict = endpoint(strict=True)
    monkeypatch.setattr(ap, "cmd_arm", broken)
    with pytest.raises(RuntimeError, match="emulator bug"):
        strict.receive(0.0, _arm_packet(), "companion")
    strict.receive(0.0, b"\xfd\x09garbage\x00\xff" * 5, "companion")  # bad input is not a bug: still dropped


def test_the_test_suite_and_lockstep_run_strict_and_serve_does_not():
    assert Px4Endpoint.STRICT_DEFAULT is True  # tests/conftest.py
    assert endpoint()[1].strict is True
    assert Lockstep(robot="quad").world.endpoint.strict is True
    assert Lockstep(robot="quad", strict=False).world.endpoint.strict is False

"""OffboardSession: requests -> commands, ACK tracking, retries, refusals, heartbeat, link loss."""
import io

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from companion.config import default_config
from companion.mavlink.session import OffboardSession
from arq_contracts.types import AttitudeTarget, CoreOutputs, PositionTarget, Request


def make():
    tx = mavlink2.MAVLink(io.BytesIO(), srcSystem=1, srcComponent=191)
    px4 = mavlink2.MAVLink(io.BytesIO(), srcSystem=1, srcComponent=1)
    rx = mavlink2.MAVLink(io.BytesIO(), srcSystem=1, srcComponent=1)
    return OffboardSession(tx, default_config("arq")), px4, rx


def deliver(sess, t, src, msg):
    (m,) = mavlink2.MAVLink(io.BytesIO()).parse_buffer(msg.pack(src))
    sess.receive(t, m)


def test_outputs_become_setpoints_and_commands():
    sess, px4, _ = make()
    out = CoreOutputs(attitude=AttitudeTarget(0.0, (1, 0, 0, 0), 13.0), requests=(Request.OFFBOARD, Request.ARM))
    msgs = sess.apply(0.0, out)
    assert [m.get_type() for m in msgs] == ["SET_ATTITUDE_TARGET", "COMMAND_LONG", "COMMAND_LONG"]
    assert msgs[1].command == 176 and msgs[1].param2 == 6 and msgs[2].command == 400 and msgs[2].param1 == 1
    assert set(sess.pending) == {176, 400}
    msgs = sess.apply(0.0, CoreOutputs(position=PositionTarget(0.0, pos_nwu_m=(0, 0, 0))), stream=False)
    assert msgs == []


def test_ack_accepted_clears_and_denied_is_a_failure():
    sess, px4, _ = make()
    sess.apply(0.0, CoreOutputs(requests=(Request.OFFBOARD, Request.ARM)))
    deliver(sess, 0.1, px4, px4.command_ack_encode(400, 0))
    assert set(sess.pending) == {176} and not sess.failures
    deliver(sess, 0.2, px4, px4.command_ack_encode(176, 2))
    assert sess.failures == ["autopilot refused mode OFFBOARD (MAV_RESULT_DENIED)"]


def test_unacknowledged_command_is_retried_then_fails():
    sess, _, _ = make()
    sess.apply(0.0, CoreOutputs(requests=(Request.ARM,)))
    t_out = sess.cfg.link.command_timeout_s
    first = [m for m in sess.due(t_out + 0.01) if m.get_type() == "COMMAND_LONG"]
    assert len(first) == 1 and first[0].confirmation == 1
    second = [m for m in sess.due(2 * t_out + 0.02) if m.get_type() == "COMMAND_LONG"]
    assert len(second) == 1 and second[0].confirmation == 2
    sess.due(3 * t_out + 0.03)
    assert sess.failures == ["autopilot did not acknowledge arm (3 attempts)"]


def test_core_re_requests_count_towards_the_attempt_limit():
    # The core asks again every second; an autopilot that never answers must still be reported.
    sess, _, _ = make()
    for t in (0.0, 1.0, 2.0):
        sess.apply(t, CoreOutputs(requests=(Request.ARM,)))
    assert sess.failures == []
    sess.apply(3.0, CoreOutputs(requests=(Request.ARM,)))
    assert sess.failures == ["autopilot did not acknowledge arm (3 attempts)"]


def test_a_different_command_with_the_same_id_starts_its_own_count():
    sess, _, _ = make()
    sess.apply(0.0, CoreOutputs(requests=(Request.ARM,)))
    sess.apply(0.1, CoreOutputs(requests=(Request.ARM,)))
    msg = sess.request_message(0.2, Request.DISARM)
    assert msg.confirmation == 0 and sess.failures == []


def test_heartbeat_once_a_second():
    sess, _, _ = make()
    beats = sum(m.get_type() == "HEARTBEAT" for t in range(0, 300) for m in sess.due(t / 100))
    assert beats == 3


def test_link_loss_after_silence_only_once_heard():
    sess, px4, _ = make()
    assert not sess.link_lost(100.0)
    deliver(sess, 1.0, px4, px4.heartbeat_encode(2, 12, 1, 3 << 16, 3))
    assert sess.autopilot_seen and not sess.link_lost(2.0)
    assert sess.link_lost(1.0 + sess.cfg.link.link_loss_s + 0.01)


def test_other_systems_and_gcs_are_ignored():
    sess, _, _ = make()
    other = mavlink2.MAVLink(io.BytesIO(), srcSystem=7, srcComponent=1)
    deliver(sess, 1.0, other, other.heartbeat_encode(2, 12, 129, 6 << 16, 4))
    gcs = mavlink2.MAVLink(io.BytesIO(), srcSystem=1, srcComponent=190)
    deliver(sess, 1.0, gcs, gcs.heartbeat_encode(6, 8, 0, 0, 4))
    assert sess.tel.status() is None and not sess.autopilot_seen


def test_stream_requests_use_set_message_interval():
    sess, _, _ = make()
    msgs = sess.stream_requests()
    ids = {int(m.param1): m.param2 for m in msgs}
    assert all(m.command == 511 for m in msgs)
    assert ids[32] == pytest.approx(1e6 / sess.cfg.link.telemetry_hz)
    assert {31, 32, 105, 245} <= set(ids)


def test_accepted_ack_is_reflected_before_the_next_heartbeat():
    sess, px4, _ = make()
    deliver(sess, 0.0, px4, px4.heartbeat_encode(2, 12, 1, 3 << 16, 3))  # POSCTL, disarmed
    sess.apply(0.1, CoreOutputs(requests=(Request.OFFBOARD,)))
    deliver(sess, 0.2, px4, px4.command_ack_encode(176, 0))
    st = sess.tel.status()
    assert st.mode == "OFFBOARD" and not st.armed and st.t_s == 0.2
    sess.apply(0.3, CoreOutputs(requests=(Request.ARM,)))
    deliver(sess, 0.4, px4, px4.command_ack_encode(400, 0))
    assert sess.tel.status().armed
    deliver(sess, 1.0, px4, px4.heartbeat_encode(2, 12, 1, 3 << 16, 3))  # the heartbeat has the last word
    assert sess.tel.status().mode == "POSCTL" and not sess.tel.status().armed

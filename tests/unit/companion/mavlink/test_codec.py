"""MAVLink codec: frames and thrust normalization through real packed bytes, PX4 mode encoding."""
import io
import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from companion.mavlink import codec
from arq_contracts.types import AttitudeTarget, PositionTarget


def pair():
    """A sender (companion ids) and a receiver, connected by bytes."""
    tx = mavlink2.MAVLink(io.BytesIO(), srcSystem=1, srcComponent=191)
    rx = mavlink2.MAVLink(io.BytesIO(), srcSystem=1, srcComponent=1)
    return tx, rx


def through(tx, rx, msg):
    buf = msg.pack(tx)
    msgs = rx.parse_buffer(buf)
    assert len(msgs) == 1
    return msgs[0]


def test_attitude_target_frames_and_thrust():
    tx, rx = pair()
    # 30 deg nose-down pitch in FLU/NWU (rotation +30 deg about body y, which points west)
    h = math.radians(15)
    q_flu = (math.cos(h), 0.0, math.sin(h), 0.0)
    m = through(tx, rx, codec.encode_attitude_target(tx, AttitudeTarget(1.5, q_flu, 13.0), 26.0, 1, 1))
    assert m.get_type() == "SET_ATTITUDE_TARGET"
    assert m.type_mask == codec.ATT_IGNORE_BODY_RATES
    assert math.isclose(m.thrust, 0.5, rel_tol=1e-6)
    # in NED/FRD the same physical attitude is a +30 deg pitch about body y (east... right): nose down
    assert np.allclose(m.q, [math.cos(h), 0.0, -math.sin(h), 0.0], atol=1e-6)
    assert m.time_boot_ms == 1500 and m.target_system == 1 and m.target_component == 1


def test_thrust_clipped_and_nan_safe():
    assert codec.thrust_to_normalized(100.0, 26.0) == 1.0
    assert codec.thrust_to_normalized(-1.0, 26.0) == 0.0
    assert codec.thrust_to_normalized(float("nan"), 26.0) == 0.0
    assert math.isclose(codec.normalized_to_thrust(codec.thrust_to_normalized(7.0, 26.0), 26.0), 7.0)


def test_position_target_masks_and_frames():
    tx, rx = pair()
    m = through(tx, rx, codec.encode_position_target(tx, PositionTarget(0.0, pos_nwu_m=(1.0, 2.0, 3.0), yaw_rad=0.5), 1, 1))
    assert m.type_mask == 0x09F8  # MAVSDK's position-only mask (yaw used, yaw rate ignored)
    assert (m.x, m.y, m.z) == (1.0, -2.0, -3.0) and math.isclose(m.yaw, -0.5, rel_tol=1e-6)
    assert m.coordinate_frame == 1
    m = through(tx, rx, codec.encode_position_target(tx, PositionTarget(0.0, pos_nwu_m=(0, 0, 1), vel_nwu_m_s=(1, 1, 0)), 1, 1))
    assert m.type_mask == codec.POS_IGNORE_ACC | codec.POS_IGNORE_YAW | codec.POS_IGNORE_YAW_RATE
    assert (m.vx, m.vy, m.vz) == (1.0, -1.0, 0.0)


@pytest.mark.parametrize("mode,main,sub", [("OFFBOARD", 6, 0), ("POSCTL", 3, 0), ("HOLD", 4, 3), ("LAND", 4, 6),
                                           ("TAKEOFF", 4, 2)])
def test_px4_modes(mode, main, sub):
    assert codec.mode_name(main << 16 | sub << 24) == mode
    assert codec.set_mode_params(mode) == (1.0, float(main), float(sub))
    tx, rx = pair()
    m = through(tx, rx, codec.encode_set_mode(tx, mode, 1, 1))
    assert (m.command, m.param1, m.param2, m.param3) == (176, 1.0, main, sub)


def test_unknown_mode_is_named():
    assert codec.mode_name(9 << 16) == "UNKNOWN(9/0)"


def test_telemetry_to_vehicle_state():
    tx, rx = pair()
    tel = codec.TelemetryState()
    assert tel.vehicle() is None
    tel.update(1.0, through(tx, rx, tx.local_position_ned_encode(0, 1.0, 2.0, -3.0, 0.1, 0.2, -0.3)))
    h = math.radians(10)
    q_ned = [math.cos(h), 0.0, 0.0, math.sin(h)]  # yaw 20 deg east of north (NED)
    tel.update(1.01, through(tx, rx, tx.attitude_quaternion_encode(0, *q_ned, 0.1, 0.2, 0.3)))
    v = tel.vehicle()
    assert v.t_s == 1.0
    assert np.allclose(v.pos_nwu_m, (1, -2, 3)) and np.allclose(v.vel_nwu_m_s, (0.1, -0.2, 0.3))
    assert np.allclose(v.q_wxyz, (math.cos(h), 0, 0, -math.sin(h)))  # yaw -20 deg about up = 20 deg east
    assert np.allclose(v.omega_flu_rad_s, (0.1, -0.2, -0.3))
    hb = through(tx, rx, tx.heartbeat_encode(2, 12, 1 | 128, 6 << 16, 4))
    tel.update(1.02, hb)
    st = tel.status()
    assert st.armed and st.mode == "OFFBOARD"
    tel.update(1.03, through(tx, rx, tx.extended_sys_state_encode(0, 2)))
    assert not tel.status().landed


def test_highres_imu_frd_to_flu():
    tx, rx = pair()
    m = through(tx, rx, tx.highres_imu_encode(0, 1.0, 2.0, -9.81, 0.1, 0.2, 0.3, 0, 0, 0, 0, 0, 0, 0, 0))
    s = codec.TelemetryState().update(2.0, m)
    assert s.t_s == 2.0
    assert np.allclose(s.accel_flu_m_s2, (1.0, -2.0, 9.81), atol=1e-6)
    assert np.allclose(s.gyro_flu_rad_s, (0.1, -0.2, -0.3), atol=1e-6)

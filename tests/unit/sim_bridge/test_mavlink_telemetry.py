"""What the emulated PX4 reports for a known state, against values worked out by hand from PX4's
conventions (world NED, body FRD, heading from north towards east): the telemetry builders and
sim_bridge.ned together, through real MAVLink bytes."""
import math

import pytest
from pymavlink.dialects.v20 import common as M

from arq_contracts.types import ImuSample
from sim_bridge.autopilot import Airframe, Autopilot, Estimate
from sim_bridge.mavlink_server import Px4Endpoint

AF = Airframe(mass_kg=1.4, inertia_diag_kg_m2=(0.012, 0.013, 0.022), arm_length_m=0.19, c_tau_m=0.016,
              max_thrust_per_motor_N=6.0)
S45 = math.sin(math.pi / 4)
YAW_WEST_Q = (S45, 0.0, 0.0, S45)  # NWU/FLU: +90 deg about up, nose towards west


def first_messages(pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0), q=(1.0, 0.0, 0.0, 0.0), omega=(0.0, 0.0, 0.0),
                   accel=(0.0, 0.0, 9.81), gyro=(0.0, 0.0, 0.0)) -> dict:
    """Everything due at t = 0 for an estimate and an IMU sample, by message type."""
    ap = Autopilot(AF)
    ap.estimate = Estimate(0.0, pos, vel, (0.0, 0.0, 0.0), q, omega, True)
    ap.commander.home_nwu_m = pos
    ep = Px4Endpoint(ap, links={"companion": "onboard"})
    ep.update_sensors(ImuSample(0.0, accel, gyro))
    cli = M.MAVLink(None, 255, 190)
    msgs = {}
    for _, data in ep.poll(0.0):
        for m in cli.parse_buffer(data) or []:
            msgs[m.get_type()] = m
    return msgs


def approx(v, rel=1e-6, abs=1e-6):
    return pytest.approx(v, rel=rel, abs=abs)  # float32 on the wire


def test_position_and_velocity_are_north_east_down():
    # 1 m north, 2 m west, 3 m up; moving north at 0.5 m/s and climbing at 1 m/s
    m = first_messages(pos=(1.0, 2.0, 3.0), vel=(0.5, 0.0, 1.0))
    lp = m["LOCAL_POSITION_NED"]
    assert (lp.x, lp.y, lp.z) == approx((1.0, -2.0, -3.0))
    assert (lp.vx, lp.vy, lp.vz) == approx((0.5, 0.0, -1.0))
    hp = m["HOME_POSITION"]
    assert (hp.x, hp.y, hp.z) == approx((1.0, -2.0, -3.0))
    od = m["ODOMETRY"]
    assert (od.x, od.y, od.z) == approx((1.0, -2.0, -3.0))
    assert (od.frame_id, od.child_frame_id) == (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD)


def test_heading_towards_west_is_270_degrees():
    m = first_messages(q=YAW_WEST_Q, vel=(0.0, 1.0, 0.0))  # nose west, flying west at 1 m/s
    assert m["ATTITUDE"].yaw == approx(-math.pi / 2)
    assert math.degrees(m["ATTITUDE"].yaw) % 360 == approx(270.0)
    aq = m["ATTITUDE_QUATERNION"]
    assert (aq.q1, aq.q2, aq.q3, aq.q4) == approx((S45, 0.0, 0.0, -S45))
    od = m["ODOMETRY"]
    assert (od.vx, od.vy, od.vz) == approx((1.0, 0.0, 0.0))  # body FRD: straight ahead
    # the magnetometer sees north on the vehicle's right (FRD +y) and the field's dip downwards (+z)
    hi = m["HIGHRES_IMU"]
    assert (hi.xmag, hi.ymag, hi.zmag) == approx((0.0, 0.21, 0.43))


def test_nose_up_pitch_and_rates_are_frd():
    th = math.radians(10)
    q_flu = (math.cos(th / 2), 0.0, -math.sin(th / 2), 0.0)  # FLU: nose up is negative about the left axis
    m = first_messages(q=q_flu, omega=(0.1, 0.2, 0.3))
    at = m["ATTITUDE"]
    assert (at.roll, at.pitch, at.yaw) == approx((0.0, th, 0.0))  # PX4: positive pitch = nose up
    assert (at.rollspeed, at.pitchspeed, at.yawspeed) == approx((0.1, -0.2, -0.3))


def test_imu_at_rest_reads_minus_g_on_frd_z():
    m = first_messages(accel=(0.0, 0.0, 9.81), gyro=(0.01, 0.02, 0.03))
    hi = m["HIGHRES_IMU"]
    assert (hi.xacc, hi.yacc, hi.zacc) == approx((0.0, 0.0, -9.81))
    assert (hi.xgyro, hi.ygyro, hi.zgyro) == approx((0.01, -0.02, -0.03))
    assert (hi.xmag, hi.ymag, hi.zmag) == approx((0.21, 0.0, 0.43))  # level, nose north


def test_position_target_reports_the_setpoint_in_ned_with_unset_fields_masked():
    from sim_bridge.autopilot import TrajectorySetpoint

    ap = Autopilot(AF)
    ap.traj_sp = TrajectorySetpoint(pos_nwu_m=(1.0, 2.0, 3.0), yaw_rad=math.pi / 2)
    ep = Px4Endpoint(ap, links={"companion": "onboard"})
    cli = M.MAVLink(None, 255, 190)
    pt = [m for _, d in ep.poll(0.0) for m in cli.parse_buffer(d) or [] if m.get_type() == "POSITION_TARGET_LOCAL_NED"][0]
    assert (pt.x, pt.y, pt.z) == approx((1.0, -2.0, -3.0)) and pt.yaw == approx(-math.pi / 2)
    assert pt.type_mask == 0x09F8  # velocity (bits 3-5), acceleration (6-8) and yaw rate (11) unset

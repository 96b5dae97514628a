"""The HIL codec against known vectors: units, FRD/NED, fields_updated bits, and the bytes PX4 parses."""
import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from arq_contracts.types import GRAVITY_M_S2
from sim_bridge.autopilot.sensors import ImuConfig, ImuModel
from sim_bridge.px4sitl import hil_codec as hc
from sim_bridge.px4sitl.mocap import MocapStream, MocapStreamConfig

M = mavlink2
LEVEL = (1.0, 0.0, 0.0, 0.0)
YAW90 = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))  # FLU x -> NWU y (west)


def roundtrip(msg):
    """Pack as PX4 would receive it and parse back (catches field order and type errors)."""
    mav = M.MAVLink(None, srcSystem=1, srcComponent=51)
    (out,) = M.MAVLink(None).parse_buffer(msg.pack(mav))
    return out


def test_fields_updated_bits_are_px4s_groups():
    assert (hc.ACCEL_BITS, hc.GYRO_BITS, hc.MAG_BITS, hc.BARO_BITS) == (0x7, 0x38, 0x1C0, 0x1A00)


def test_hil_sensor_level_at_rest_reads_minus_g_on_frd_z():
    # at rest the accelerometer measures +g up (FLU z) = -g on FRD z; a roll rate about FLU x stays
    m = roundtrip(hc.hil_sensor(1_234_000, (0.0, 0.0, GRAVITY_M_S2), (0.1, 0.2, 0.3)))
    assert m.time_usec == 1_234_000 and m.id == 0
    assert (m.xacc, m.yacc, m.zacc) == pytest.approx((0.0, 0.0, -GRAVITY_M_S2), abs=1e-6)
    assert (m.xgyro, m.ygyro, m.zgyro) == pytest.approx((0.1, -0.2, -0.3), abs=1e-6)
    assert m.fields_updated == 0x3F  # IMU only: PX4 must not take zeros for mag / baro


def test_hil_sensor_with_mag_and_baro_sets_their_bits_and_units():
    b = hc.baro_at(0.0)
    m = roundtrip(hc.hil_sensor(0, (0, 0, 9.81), (0, 0, 0), (0.2, -0.1, 0.4), b))
    assert m.fields_updated == 0x3F | 0x1C0 | 0x1A00
    assert (m.xmag, m.ymag, m.zmag) == pytest.approx((0.2, -0.1, 0.4), abs=1e-6)
    assert m.abs_pressure == pytest.approx(b.abs_pressure_hPa, rel=1e-6)
    assert 900.0 < m.abs_pressure < 1013.25  # hPa at 488 m AMSL, not Pa
    assert m.pressure_alt == pytest.approx(488.0, abs=1e-3)


def test_baro_is_px4s_standard_atmosphere():
    # sea level: 1013.25 hPa, 15 degC; 1 m up is ~0.12 hPa less; PX4's altitude formula inverts it
    assert hc.baro_at(0.0, hc.Site(alt_amsl_m=0.0)).abs_pressure_hPa == pytest.approx(1013.25)
    assert hc.baro_at(0.0, hc.Site(alt_amsl_m=0.0)).temperature_degC == pytest.approx(15.0)
    dp = hc.baro_at(0.0).abs_pressure_hPa - hc.baro_at(1.0).abs_pressure_hPa
    assert dp == pytest.approx(0.114, abs=0.005)
    p_pa = hc.baro_at(2.5).abs_pressure_hPa * 100.0
    T1, a, R, g = 288.15, -0.0065, 287.05, 9.80665  # lib/atmosphere getAltitudeFromPressure
    alt = ((p_pa / 101325.0) ** (-(a * R) / g) * T1 - T1) / a
    assert alt == pytest.approx(488.0 + 2.5, abs=1e-6)


def test_mag_is_earth_field_in_body_frd():
    site = hc.Site(mag_strength_gauss=0.5, mag_inclination_deg=60.0)
    n, e, d = site.mag_ned_gauss
    assert (n, e, d) == pytest.approx((0.25, 0.0, 0.5 * math.sin(math.radians(60))))
    # level, facing north: body FRD = NED
    assert hc.mag_body_frd_gauss(LEVEL, site) == pytest.approx((n, 0.0, d))
    # yawed 90 deg left (to the west, NWU yaw +90 = NED yaw -90): north is on the body's right
    assert hc.mag_body_frd_gauss(YAW90, site) == pytest.approx((0.0, n, d), abs=1e-12)


def test_odometry_is_vision_in_local_ned_with_variances():
    m = roundtrip(hc.odometry(5_000, (1.0, 2.0, 3.0), YAW90, (0.1, 0.2, 0.3), 0.001, 0.01, 0.02))
    assert m.estimator_type == M.MAV_ESTIMATOR_TYPE_VISION  # MOCAP would go to a topic EKF2 ignores
    assert (m.frame_id, m.child_frame_id) == (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_NED)
    assert (m.x, m.y, m.z) == pytest.approx((1.0, -2.0, -3.0))
    assert (m.vx, m.vy, m.vz) == pytest.approx((0.1, -0.2, -0.3))
    # body FRD -> NED: yaw -90 deg in NED
    w, x, y, z = m.q
    assert math.degrees(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))) == pytest.approx(-90.0, abs=1e-4)
    assert [m.pose_covariance[i] for i in (0, 6, 11)] == pytest.approx([1e-6] * 3)
    assert [m.pose_covariance[i] for i in (15, 18, 20)] == pytest.approx([1e-4] * 3)
    assert [m.velocity_covariance[i] for i in (0, 6, 11)] == pytest.approx([4e-4] * 3)
    assert all(math.isnan(v) for v in (m.rollspeed, m.pitchspeed, m.yawspeed))  # mocap has no rates
    assert m.time_usec == 5_000 and m.quality == 100


def test_odometry_without_velocity_leaves_it_unset():
    m = roundtrip(hc.odometry(0, (0, 0, 0), LEVEL, None, 0.001, 0.01, 0.01))
    assert all(math.isnan(v) for v in (m.vx, m.vy, m.vz))


def test_hil_gps_units():
    site = hc.Site()
    m = roundtrip(hc.hil_gps(7, (111.19, 0.0, 2.0), (1.0, -1.0, 0.5), site))
    assert m.lat == pytest.approx(round((site.lat_deg + 0.001) * 1e7), abs=2)  # 111.19 m north ~ 0.001 deg
    assert m.alt == round((site.alt_amsl_m + 2.0) * 1000)  # mm
    assert (m.vn, m.ve, m.vd) == (100, 100, -50)  # cm/s NED (west -1 m/s = east +1)
    assert m.cog == 4500 and m.fix_type == 3


def test_hil_state_quaternion_units():
    m = roundtrip(hc.hil_state_quaternion(9, (0, 0, 1.0), (0.5, 0, 0), LEVEL, (0, 0, 0.1), (0, 0, 0)))
    assert list(m.attitude_quaternion) == pytest.approx([1, 0, 0, 0])
    assert m.yawspeed == pytest.approx(-0.1)
    assert m.vx == 50 and m.alt == round((hc.Site().alt_amsl_m + 1.0) * 1000)
    assert m.zacc == -1000  # mG, FRD: hovering specific force is -1 g on z


def test_actuator_controls_decode_and_motor_thrust():
    controls = [0.5, 1.2, -0.1, float("nan")] + [0.0] * 12
    msg = roundtrip(M.MAVLink_hil_actuator_controls_message(42_000, controls, 129, 1))
    cmd = hc.actuator_command(msg)
    assert cmd.time_us == 42_000 and cmd.armed and cmd.lockstep
    assert cmd.motors_norm == (0.5, 1.0, 0.0, 0.0)  # clipped, NaN -> 0
    assert hc.motor_thrusts_N(cmd, 6.0) == [3.0, 6.0, 0.0, 0.0]
    disarmed = hc.actuator_command(M.MAVLink_hil_actuator_controls_message(0, [0.0] * 16, 1, 0))
    assert not disarmed.armed and not disarmed.lockstep


def test_imu_model_saturates_where_px4s_fifo_does():
    # PX4's simulated IMU 0: +-16 g, +-2000 deg/s; our IMU model clips at the same ranges
    cfg = ImuConfig()
    assert cfg.accel_range_m_s2 == pytest.approx(16 * 9.81, rel=1e-3)
    assert cfg.gyro_range_rad_s == pytest.approx(math.radians(2000))
    imu = ImuModel(cfg, np.random.default_rng(0))
    s = imu.sample(0.0, LEVEL, (-330.0, 0.0, 0.0), (0.0, 0.0, 50.0))  # a wall impact: -34 g
    m = roundtrip(hc.hil_sensor(0, s.accel_flu_m_s2, s.gyro_flu_rad_s))
    assert imu.saturated and m.xacc == pytest.approx(-cfg.accel_range_m_s2, rel=1e-3)
    assert m.zgyro == pytest.approx(-cfg.gyro_range_rad_s, rel=1e-3)
    # what PX4 does with IMU 0 (SimulatorMavlink::update_sensors): float32 value / scale -> int16 counts.
    # 16 * 9.81 m/s^2 is 32779 counts of g/2048 and would wrap to +32757: the impact would read as a push
    counts = lambda v, scale: int(np.float32(v) / np.float32(scale))  # noqa: E731 - C's truncation
    acc_scale, gyro_scale = 9.80665 / 2048.0, math.radians(2000.0 / 32768.0)
    assert -32768 <= counts(m.xacc, acc_scale) <= -32766
    assert -32768 <= counts(m.zgyro, gyro_scale) <= -32766
    assert counts(-16 * GRAVITY_M_S2, acc_scale) < -32768  # why the codec clips


def test_mocap_stream_latency_rate_and_mean_delay():
    cfg = MocapStreamConfig(latency_s=0.005, rate_hz=200.0)
    s = MocapStream(cfg, np.random.default_rng(1))
    s.capture(0.0, (0, 0, 0), (0, 0, 0), LEVEL)
    assert s.due(0.004) == []  # not before its latency
    (got,) = s.due(0.008)
    assert got.t_capture_s == 0.0
    # captures every 5 ms delivered on a 4 ms grid: delays 8-0, 12-5, 16-10, 20-15 -> mean 6.5 ms
    assert cfg.mean_delay_s(0.004) == pytest.approx(0.0065)
    assert cfg.mean_delay_s(0.001) == pytest.approx(0.005)

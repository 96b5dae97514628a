"""Attitude (reduced/full, yaw weight), rate PID and position control of the emulated PX4."""
import math

import pytest

from sim_bridge.autopilot import qmath as qm
from sim_bridge.autopilot.attitude import AttitudeControl, RateControl, RateGains
from sim_bridge.autopilot.position import NAN, PositionControl, TrajectorySetpoint, body_z_to_attitude, dcm_to_q

LEVEL = (1.0, 0.0, 0.0, 0.0)


def test_attitude_error_gives_rates_of_the_right_sign_and_zero_at_the_setpoint():
    ctl = AttitudeControl()
    assert ctl.update(LEVEL, LEVEL) == pytest.approx((0.0, 0.0, 0.0))
    r = ctl.update(LEVEL, qm.q_from_euler(0.1, 0.0, 0.0))
    assert r[0] == pytest.approx(6.5 * 2 * math.sin(0.05), rel=1e-6) and abs(r[1]) < 1e-9
    r = ctl.update(LEVEL, qm.q_from_euler(0.0, -0.1, 0.0))
    assert r[1] < 0 and abs(r[0]) < 1e-9


def test_yaw_weight_prioritizes_tilt_and_is_compensated_for_small_yaw_errors():
    mixed, full, reduced = AttitudeControl(mode="mixed"), AttitudeControl(mode="full"), AttitudeControl(mode="reduced")
    small_yaw = qm.q_from_euler(0.0, 0.0, 0.02)
    # small pure yaw error: the 1/yaw_weight gain compensation makes mixed ~= full
    assert mixed.update(LEVEL, small_yaw)[2] == pytest.approx(full.update(LEVEL, small_yaw)[2], rel=1e-3)
    assert reduced.update(LEVEL, small_yaw) == pytest.approx((0.0, 0.0, 0.0))
    # large combined error: mixed spends less of the rate budget on yaw than full does
    sp = qm.q_from_euler(0.3, 0.0, 2.5)
    assert abs(mixed.update(LEVEL, sp)[2]) <= abs(full.update(LEVEL, sp)[2])
    r = reduced.update(LEVEL, sp)
    # reduced: only the tilt (0.3 rad about a horizontal axis at heading 2.5 rad), no yaw
    assert abs(r[2]) < 1e-9
    assert math.hypot(r[0], r[1]) == pytest.approx(6.5 * 2 * math.sin(0.15), rel=1e-9)
    assert math.atan2(r[1], r[0]) == pytest.approx(2.5, abs=1e-9)


def test_attitude_rates_are_limited():
    r = AttitudeControl().update(LEVEL, qm.q_from_euler(2.5, 0.0, 0.0))
    assert abs(r[0]) == pytest.approx(math.radians(220))


def test_rate_pid_proportional_integral_and_ground_freeze():
    g = RateGains()
    ctl = RateControl(g)
    u = ctl.update((1.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.002, landed=False, saturated=False)
    assert u[0] == pytest.approx(g.p[0] * 1.0)
    for _ in range(5000):
        ctl.update((1.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.002, landed=False, saturated=False)
    assert ctl.integral[0] == pytest.approx(g.int_lim[0])  # integrator limit
    ctl.reset()
    for _ in range(100):
        ctl.update((1.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.002, landed=True, saturated=False)
    assert ctl.integral == [0.0, 0.0, 0.0]


def test_position_control_hovers_at_the_setpoint_and_tilts_towards_an_error():
    pc = PositionControl(0.55)
    bz, thr = pc.update(TrajectorySetpoint(pos_nwu_m=(0, 0, 1), yaw_rad=0.0), (0, 0, 1), (0, 0, 0), (0, 0, 0), 0.002)
    assert bz == pytest.approx((0.0, 0.0, 1.0)) and thr == pytest.approx(0.55)
    bz, _ = pc.update(TrajectorySetpoint(pos_nwu_m=(1, 0, 1)), (0, 0, 1), (0, 0, 0), (0, 0, 0), 0.002)
    assert bz[0] > 0.1 and abs(bz[1]) < 1e-12
    bz, _ = pc.update(TrajectorySetpoint(pos_nwu_m=(100, 0, 1)), (0, 0, 1), (0, 0, 0), (0, 0, 0), 0.002)
    assert math.degrees(math.acos(bz[2])) == pytest.approx(45.0)  # MPC_TILTMAX_AIR


def test_velocity_and_acceleration_only_setpoints_and_px4_validity_rules():
    pc = PositionControl(0.5)
    sp = TrajectorySetpoint(vel_nwu_m_s=(0.0, 0.0, 1.0))
    assert sp.valid()
    _, thr = pc.update(sp, (0, 0, 1), (0, 0, 0), (0, 0, 0), 0.002)
    assert thr > 0.5  # climb
    pc.reset()
    bz, thr = pc.update(TrajectorySetpoint(acc_nwu_m_s2=(0.0, 0.0, 0.0)), (0, 0, 1), (0, 0, 0), (0, 0, 0), 0.002)
    assert thr == pytest.approx(0.5)
    assert not TrajectorySetpoint(pos_nwu_m=(1.0, NAN, 1.0)).valid()  # x without y
    assert not TrajectorySetpoint(pos_nwu_m=(1.0, 1.0, NAN)).valid()  # nothing on z


def test_body_z_to_attitude_keeps_the_yaw_and_the_thrust_axis():
    for bz, yaw in (((0.0, 0.0, 1.0), 0.7), ((0.3, -0.2, 0.9), -2.0), ((0.5, 0.5, 0.2), 3.0)):
        q = body_z_to_attitude(bz, yaw)
        n = qm.norm(bz)
        assert qm.dcm_z(q) == pytest.approx(tuple(c / n for c in bz), abs=1e-12)
        if abs(bz[0]) < 1e-9 and abs(bz[1]) < 1e-9:
            assert qm.yaw_of(q) == pytest.approx(yaw)
    q = qm.q_from_euler(0.3, -0.4, 1.2)
    cols = [qm.qrotate(q, e) for e in ((1, 0, 0), (0, 1, 0), (0, 0, 1))]
    assert dcm_to_q(*cols) == pytest.approx(qm.qcanonical(q), abs=1e-12)

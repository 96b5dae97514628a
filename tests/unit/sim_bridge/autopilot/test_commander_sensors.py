"""Mode/arming state machine (PX4 semantics), IMU model and mocap estimator."""
import math

import numpy as np
import pytest

from arq_contracts.types import GRAVITY_M_S2
from sim_bridge.autopilot import CmdResult, CommanderConfig, ImuModel, MocapEstimator, custom_mode_of
from sim_bridge.autopilot.commander import Commander
from sim_bridge.autopilot.sensors import ImuConfig

ORIGIN = (0.0, 0.0, 0.0)
STILL = (0.0, 0.0, 0.0)


def test_px4_custom_mode_encoding():
    assert custom_mode_of("OFFBOARD") == 6 << 16
    assert custom_mode_of("POSCTL") == 3 << 16
    assert custom_mode_of("HOLD") == (4 << 16) | (3 << 24)
    assert custom_mode_of("LAND") == (4 << 16) | (6 << 24)


def _ready(cfg=CommanderConfig()) -> Commander:
    c = Commander(cfg)
    c.update(0.0, ORIGIN, STILL, True)
    return c


def test_offboard_needs_a_fresh_setpoint_and_arming_needs_an_estimate():
    c = Commander()
    c.update(0.0, ORIGIN, STILL, False)
    assert c.request_arm(0.0, True, False, ORIGIN)[0] == CmdResult.TEMPORARILY_REJECTED
    c = _ready()
    res, why = c.request_mode(0.1, "OFFBOARD")
    assert res == CmdResult.TEMPORARILY_REJECTED and "setpoint" in why
    c.offboard_setpoint_received(0.2)
    assert c.request_mode(0.3, "OFFBOARD")[0] == CmdResult.ACCEPTED
    assert c.request_mode(0.3, "STABILIZED")[0] == CmdResult.TEMPORARILY_REJECTED  # needs RC, not emulated
    assert c.request_arm(0.3, True, False, ORIGIN)[0] == CmdResult.ACCEPTED and c.armed


def test_offboard_loss_holds_then_lands_and_disarm_in_air_is_refused():
    c = _ready(CommanderConfig(failsafe_hold_s=2.0))
    c.offboard_setpoint_received(0.0)
    c.request_arm(0.0, True, False, ORIGIN)
    c.request_mode(0.0, "OFFBOARD")
    c.update(0.5, (0, 0, 1.0), STILL, True)  # flying
    assert not c.landed
    assert c.request_arm(0.5, False, False, (0, 0, 1.0))[0] == CmdResult.TEMPORARILY_REJECTED
    c.update(1.0, (0, 0, 1.0), STILL, True)
    assert c.mode == "OFFBOARD"
    c.update(1.001, (0, 0, 1.0), STILL, True)  # > COM_OF_LOSS_T since the last setpoint
    assert c.mode == "HOLD" and c.failsafe
    c.update(3.0, (0, 0, 1.0), STILL, True)
    assert c.mode == "HOLD"
    c.update(3.002, (0, 0, 1.0), STILL, True)
    assert c.mode == "LAND"
    assert any("offboard signal lost" in e.text for e in c.events)


def test_land_detection_then_auto_disarm_and_preflight_auto_disarm():
    c = _ready()
    c.request_arm(0.0, True, False, ORIGIN)
    c.update(1.0, (0, 0, 1.0), STILL, True)
    c.request_mode(1.0, "LAND")
    t = 1.0
    while c.armed and t < 10:
        t += 0.01
        c.update(t, (0, 0, 0.02), STILL, True)
    assert c.landed and not c.armed
    assert t == pytest.approx(1.0 + 0.5 + 2.0, abs=0.05)  # maybe-landed 0.5 s, COM_DISARM_LAND 2 s
    c = _ready()
    c.request_arm(0.0, True, False, ORIGIN)
    c.update(9.99, ORIGIN, STILL, True)
    assert c.armed
    c.update(10.0, ORIGIN, STILL, True)
    assert not c.armed  # COM_DISARM_PRFLT


def test_imu_reads_gravity_as_upward_specific_force_and_saturates():
    imu = ImuModel(ImuConfig(), np.random.default_rng(3))
    samples = [imu.sample(k * 0.002, (1, 0, 0, 0), (0, 0, 0), (0, 0, 0)) for k in range(500)]
    az = np.mean([s.accel_flu_m_s2[2] for s in samples])
    assert az == pytest.approx(GRAVITY_M_S2, abs=0.02 + 3 * 0.025 / math.sqrt(500))
    # upside down: gravity reads along body -z
    s = imu.sample(0.0, (0, 1, 0, 0), (0, 0, 0), (0, 0, 0))
    assert s.accel_flu_m_s2[2] < -9
    s = imu.sample(0.0, (1, 0, 0, 0), (400.0, 0, 0), (0, 0, 50.0))
    assert s.accel_flu_m_s2[0] == pytest.approx(16 * GRAVITY_M_S2) and imu.saturated
    assert s.gyro_flu_rad_s[2] == pytest.approx(math.radians(2000))
    a = ImuModel(ImuConfig(), np.random.default_rng(7)).sample(0.0, (1, 0, 0, 0), (0, 0, 0), (0, 0, 0))
    b = ImuModel(ImuConfig(), np.random.default_rng(7)).sample(0.0, (1, 0, 0, 0), (0, 0, 0), (0, 0, 0))
    assert a == b


def test_mocap_estimate_updates_at_200_hz_and_is_held_between():
    est = MocapEstimator(rng=np.random.default_rng(0))
    imu = ImuModel(rng=np.random.default_rng(1)).sample(0.0, (1, 0, 0, 0), (0, 0, 0), (0, 0, 0))
    changes = 0
    prev = None
    for k in range(1000):  # 1 s at 1 kHz, truth moving
        e = est.update(k * 0.001, (k * 0.001, 0.0, 1.0), (1.0, 0, 0), (1, 0, 0, 0), imu)
        if e.pos_nwu_m != prev:
            changes += 1
            prev = e.pos_nwu_m
    assert changes == 200
    assert abs(e.pos_nwu_m[0] - 0.995) < 0.01  # held at most one mocap period (5 ms) behind

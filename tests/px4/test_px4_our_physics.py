"""The companion on real PX4 with our ARQ and Quad physics, in lockstep (simulated time: load-independent).

PX4 gets only what a robot's Pixhawk gets: our IMU model, magnetometer and barometer, and the motion
capture as ODOMETRY (VISION) at 200 Hz with its latency; the ground truth is for its log only.
"""
import numpy as np
import pytest

from companion.config import CompanionConfig, config_from_dict
from arq_experiments.px4_lockstep import px4_lockstep_run
from sim_bridge.px4sitl.session import Px4Sitl, Px4SitlConfig

pytestmark = [pytest.mark.px4, pytest.mark.slow]


def fly(sitl, mission: str, cfg, t_max_s: float = 60.0):
    run = px4_lockstep_run(sitl, mission, cfg)
    try:
        return run.run(t_max_s)
    finally:
        run.ls.close()


@pytest.fixture
def sitl(px4_build, tmp_path):
    with Px4Sitl(px4_build, Px4SitlConfig(robot="arq", instances=(1, 9)), tmp_path / "px4") as s:
        yield s


def test_hover_holds_height_within_5_cm(sitl):
    assert sitl.boot_s < 30.0
    r = fly(sitl, "hover", CompanionConfig(), 40.0)
    assert r.summary["completed"] is True and not r.failures
    tr = r.trace
    hold = np.isin(tr["phase"], ("mission", "hover_post"))
    assert hold.sum() > 250  # > 1 s at 250 Hz
    err = tr["pos"][hold, 2] - np.asarray(tr["ref_pos"], dtype=float)[hold, 2]  # truth minus setpoint
    assert np.abs(err).max() <= 0.05
    assert tr["tilt_deg"][hold].max() < 5.0
    # one time base: PX4's time_boot_ms is our simulation time (lockstep), so the pose each cycle used
    # is from the last few ms of that cycle's simulation time (docs/companion.md, "Logs")
    ok = np.isfinite(tr["t_autopilot_s"])
    age = tr["t_s"][ok] - tr["t_autopilot_s"][ok]
    # measured 4 / 12 / 20 ms (min / median / max): PX4 stamps a pose with its estimate's time, runs one
    # 4 ms lockstep step behind our clock and streams at the 100 Hz asked for
    assert ok.mean() > 0.9 and age.min() >= 0.0 and age.max() <= 2 / CompanionConfig().link.telemetry_hz + 0.005


def test_wall_mission_hall_detection_recovery_landing_disarm(sitl):
    r = fly(sitl, "wall", CompanionConfig())
    s = r.summary
    assert s["completed"] is True and not r.failures
    assert len(s["impacts"]) == 1
    imp = s["impacts"][0]
    assert imp["direction_nwu"][0] > 0.95  # the wall is at +x
    assert 1.5 < imp["speed_m_s"] < 2.5
    assert r.first_contact_t_s is not None and 0.0 <= imp["t_s"] - r.first_contact_t_s < 0.010  # Hall, < 10 ms
    assert s["final_pos_nwu_m"][2] < 0.1 and sitl.world.state.pos_nwu_m[2] < 0.1  # landed (estimate and truth)
    assert 1.5 < s["final_pos_nwu_m"][0] < 2.7  # short of the wall (2.75 m), not bounced away
    # PX4's land detector disarms on its own (COM_DISARM_LAND = 2 s)
    for _ in range(int(5.0 / sitl.cfg.bridge.step_s)):
        if not sitl.world.armed:
            break
        sitl.world.advance(sitl.cfg.bridge.step_s)
    assert not sitl.world.armed


def test_quad_wall_mission_with_imu_detection(px4_build, tmp_path):
    from sim_bridge.dynamics import QUAD

    cfg = config_from_dict({"vehicle": {"robot": "quad", "mass_kg": QUAD.mass_kg,
                                        "max_total_thrust_N": 4 * QUAD.max_thrust_per_motor_N}})
    with Px4Sitl(px4_build, Px4SitlConfig(robot="quad", instances=(1, 9)), tmp_path / "px4") as sitl:
        r = fly(sitl, "wall", cfg)
    s = r.summary
    assert s["completed"] is True and not r.failures
    # from PX4's HIGHRES_IMU: the rigid robot has no Hall sensors. The first detection is the contact; on
    # PX4 the Quad may touch the wall again while EKF2 rejects the mocap after the clipped impact (S4 in 7
    # of 10 seeds of docs/results.md's PX4 matrix; PX4 runs are not bit-reproducible), and every further
    # detection must then point at the wall too.
    imp = s["impacts"][0]
    assert imp["direction_nwu"][0] > 0.95 and 1.5 < imp["speed_m_s"] < 2.5
    assert 0.0 <= imp["t_s"] - r.first_contact_t_s < 0.05
    assert all(i["direction_nwu"][0] > 0.8 for i in s["impacts"]), s["impacts"]
    assert s["final_pos_nwu_m"][2] < 0.1 and 1.5 < s["final_pos_nwu_m"][0] < 2.7

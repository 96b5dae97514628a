"""Trajectories: continuity, derivatives consistent with positions, the wall plan's contact state."""
import math

import numpy as np
import pytest

from companion.control.trajectory import Circle, MinJerk, StepSetpoints, WallApproach
from arq_contracts.errors import UserError


def numdiff(traj, t, h=1e-5):
    p1 = np.array(traj.update(t - h).pos_nwu_m)
    p2 = np.array(traj.update(t + h).pos_nwu_m)
    return (p2 - p1) / (2 * h)


def test_minjerk_endpoints_and_rest():
    mj = MinJerk(1.0, (0, 0, 0), (0, 0, 1), 2.0)
    assert mj.update(0.0).pos_nwu_m == (0, 0, 0)
    assert np.allclose(mj.update(3.5).pos_nwu_m, (0, 0, 1))
    assert np.allclose(mj.update(1.0).vel_nwu_m_s, 0) and np.allclose(mj.update(3.0).vel_nwu_m_s, 0)
    assert np.allclose(mj.update(2.0).vel_nwu_m_s, numdiff(mj, 2.0), atol=1e-6)
    assert math.isclose(max(mj.update(1 + k / 100).vel_nwu_m_s[2] for k in range(201)), 1.875 / 2, rel_tol=1e-3)


def test_step_setpoints_switch_every_interval():
    s = StepSetpoints(10.0, ((0, 0, 2), (1, 0, 2), (1, 1, 2)), 5.0)
    assert s.update(9.0).pos_nwu_m == (0, 0, 2)
    assert s.update(14.99).pos_nwu_m == (0, 0, 2)
    assert s.update(15.0).pos_nwu_m == (1, 0, 2)
    assert s.update(100).pos_nwu_m == (1, 1, 2)
    assert s.end_time() == 25.0


@pytest.mark.parametrize("period", [2 * math.pi, math.pi])
def test_circle_radius_speed_and_derivatives(period):
    c = Circle(0.0, (0, 0, 1), 1.0, period, laps=1)
    for t in np.linspace(0.01, period - 0.01, 17):
        r = c.update(t)
        assert math.isclose(np.hypot(r.pos_nwu_m[0], r.pos_nwu_m[1]), 1.0, rel_tol=1e-12)
        assert math.isclose(np.linalg.norm(r.vel_nwu_m_s), 2 * math.pi / period, rel_tol=1e-12)
        assert np.allclose(r.vel_nwu_m_s, numdiff(c, t), atol=1e-5)
    assert np.allclose(c.update(0.0).pos_nwu_m, (1, 0, 1))
    assert np.allclose(c.update(period + 1).vel_nwu_m_s, 0)


@pytest.mark.parametrize("pitch", [-45, -30, -15, 0, 15, 30])
@pytest.mark.parametrize("speed", [2.0, 3.5])
def test_wall_plan_reaches_speed_and_pitch_at_plan_point(speed, pitch):
    start = (-3.0, 0.0, 1.0)
    w = WallApproach(2.0, start, 2.5, speed, pitch, accel_m_s2=5.0, lead_s=0.2)
    r = w.update(w.t_plan_s)
    # the plan is integrated on a 1 ms grid: the cruise length is quantized to one grid step
    assert math.isclose(r.pos_nwu_m[0], 2.5, abs_tol=speed * WallApproach.GRID_S)
    assert math.isclose(r.vel_nwu_m_s[0], speed, rel_tol=1e-9)
    assert math.isclose(math.degrees(math.atan2(r.acc_nwu_m_s2[0], 9.81)), pitch, abs_tol=0.01)
    # continuous position and velocity everywhere, ends at rest, never moves backwards
    ts = np.linspace(1.9, w.end_time() + 0.5, 1000)
    xs = np.array([w.update(t).pos_nwu_m[0] for t in ts])
    vs = np.array([w.update(t).vel_nwu_m_s[0] for t in ts])
    assert np.all(np.diff(xs) >= -1e-12) and np.all(vs >= -1e-9)
    assert np.max(np.abs(np.diff(vs))) < 15.0 * (ts[1] - ts[0]) + 1e-9
    # smooth where the attitude must follow: the run-up and the contact blend have no acceleration jump
    # (bounded jerk: smoothstep's slope is 1.5 / lead, sin^2's is pi / T_r; plus one 1 ms grid step)
    t_a = np.linspace(2.0, w.t_plan_s, 800)
    acc = np.array([w.update(t).acc_nwu_m_s2[0] for t in t_a])
    T_r = 2 * w.v_cruise / w.a_r
    jerk_max = max(1.5 * abs(w.a_c) / w.lead_s, math.pi * w.a_r / T_r)
    assert np.max(np.abs(np.diff(acc))) <= jerk_max * ((t_a[1] - t_a[0]) + WallApproach.GRID_S)
    assert w.update(w.end_time() + 1).vel_nwu_m_s == (0.0, 0.0, 0.0)
    assert math.isclose(np.max(np.abs(np.diff(xs) / np.diff(ts) - vs[:-1])), 0, abs_tol=0.02)


def test_required_runup_matches_plan():
    need = WallApproach.required_runup_m(2.0, -45, 4.0, 0.3)
    WallApproach(0.0, (0, 0, 1), need + 0.01, 2.0, -45, accel_m_s2=4.0, lead_s=0.3)
    with pytest.raises(UserError):
        WallApproach(0.0, (0, 0, 1), need - 0.01, 2.0, -45, accel_m_s2=4.0, lead_s=0.3)


def test_wall_plan_too_short_is_a_user_error():
    with pytest.raises(UserError, match="too short"):
        WallApproach(0.0, (0, 0, 1), 0.5, 3.5, 0.0)

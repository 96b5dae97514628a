"""SE(3) controller: attitude construction, saturation, large angles, and a closed loop on an ideal plant."""
import math

import numpy as np
from scipy.spatial.transform import Rotation

from companion.control.se3 import SE3Controller, SE3Gains
from companion.rotation import pitch_of, quat_to_matrix, tilt_of, yaw_of
from arq_contracts.types import FlatOutput, VehicleState

G = SE3Gains(kx_N_m=14.0, kv_N_s_m=7.0, max_tilt_rad=math.radians(75), min_thrust_N=0.5, max_thrust_N=25.0)


def state(p=(0, 0, 1), v=(0, 0, 0), q=(1, 0, 0, 0)):
    return VehicleState(0.0, tuple(map(float, p)), tuple(map(float, v)), tuple(map(float, q)))


def test_hover_at_reference_gives_weight_and_level_attitude():
    c = SE3Controller(1.3, G)
    cmd = c.update(state(), FlatOutput((0, 0, 1)), 0.004)
    assert math.isclose(cmd.thrust_N, 1.3 * 9.81, rel_tol=1e-9)
    assert np.allclose(cmd.q_wxyz, (1, 0, 0, 0), atol=1e-12)


def test_yaw_reference_sets_heading():
    c = SE3Controller(1.3, G)
    cmd = c.update(state(), FlatOutput((0, 0, 1), yaw_rad=0.7), 0.004)
    assert math.isclose(yaw_of(cmd.q_wxyz), 0.7, abs_tol=1e-9)


def test_position_error_north_pitches_nose_down_towards_it():
    # target 1 m north (+x NWU): thrust must tilt to +x, i.e. positive pitch in FLU (nose down)
    c = SE3Controller(1.3, G)
    cmd = c.update(state(), FlatOutput((1, 0, 1)), 0.004)
    R = quat_to_matrix(cmd.q_wxyz)
    assert R[0, 2] > 0 and pitch_of(cmd.q_wxyz) > 0
    assert math.isclose(math.atan2(R[0, 2], R[2, 2]), math.atan2(14.0, 1.3 * 9.81), rel_tol=1e-9)


def test_tilt_limit_keeps_vertical_force():
    c = SE3Controller(1.3, G)
    cmd = c.update(state(), FlatOutput((100, 0, 1)), 0.004)
    assert math.isclose(tilt_of(cmd.q_wxyz), math.radians(75), abs_tol=1e-6) or np.hypot(*cmd.force_nwu_N[:2]) <= 25
    assert cmd.force_nwu_N[2] >= 1.3 * 9.81 - 1e-9
    assert np.linalg.norm(cmd.force_nwu_N) <= 25.0 + 1e-9


def test_thrust_projects_on_current_body_axis():
    # body z pointing 60 deg away from the desired force: thrust shrinks by cos(60)
    c = SE3Controller(1.3, G)
    q = Rotation.from_euler("y", 60, degrees=True).as_quat()
    cmd = c.update(state(q=(q[3], q[0], q[1], q[2])), FlatOutput((0, 0, 1)), 0.004)
    assert math.isclose(cmd.thrust_N, 1.3 * 9.81 * 0.5, rel_tol=1e-6)


def test_large_angle_attitude_is_well_defined():
    # a horizontal acceleration of 2 g asks for ~63 deg of tilt; R_des stays orthonormal
    c = SE3Controller(1.3, SE3Gains(14, 7, max_tilt_rad=math.radians(85), max_thrust_N=40))
    cmd = c.update(state(), FlatOutput((0, 0, 1), acc_nwu_m_s2=(-2 * 9.81, 0, 0)), 0.004)
    R = quat_to_matrix(cmd.q_wxyz)
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert math.isclose(math.degrees(pitch_of(cmd.q_wxyz)), -math.degrees(math.atan(2)), abs_tol=1e-6)


def test_integral_is_clamped_and_resettable():
    g = SE3Gains(14, 7, ki_N_m_s=5.0, integral_limit_N=1.0, integral_zone_m=1.0)
    c = SE3Controller(1.3, g)
    for _ in range(1000):
        c.update(state(p=(0, 0, 0.5)), FlatOutput((0, 0, 1)), 0.01)
    assert np.allclose(c.integral_N, [0, 0, 1.0])
    c.reset_integral()
    assert np.allclose(c.integral_N, 0)


def test_closed_loop_step_converges_on_ideal_plant():
    """Point mass with perfect attitude tracking: a 1 m step settles without steady-state error."""
    m, dt = 1.3, 0.004
    c = SE3Controller(m, G)
    p, v = np.array([0.0, 0, 1]), np.zeros(3)
    q = (1.0, 0, 0, 0)
    for k in range(int(6 / dt)):
        cmd = c.update(state(p, v, q), FlatOutput((1, 1, 2)), dt)
        q = cmd.q_wxyz
        a = quat_to_matrix(q)[:, 2] * cmd.thrust_N / m - [0, 0, 9.81]
        v = v + a * dt
        p = p + v * dt
    assert np.allclose(p, [1, 1, 2], atol=0.01) and np.linalg.norm(v) < 0.02


def test_saturated_vertical_demand_keeps_a_horizontal_margin():
    """Far below and beside the reference: vertical first, but 30 % of the thrust stays horizontal."""
    g = SE3Gains(14, 7, max_tilt_rad=math.radians(75), max_thrust_N=25.0, xy_margin_N=7.5)
    F = SE3Controller(1.3, g).update(state(p=(0, 0, 0)), FlatOutput((5, 0, 5)), 0.004).force_nwu_N
    assert math.isclose(math.hypot(F[0], F[1]), 7.5, rel_tol=1e-9)
    assert math.isclose(F[2], math.sqrt(25.0 ** 2 - 7.5 ** 2), rel_tol=1e-9)
    none = SE3Controller(1.3, SE3Gains(14, 7, max_thrust_N=25.0)).update(state(p=(0, 0, 0)), FlatOutput((5, 0, 5)), 0.004)
    assert math.hypot(*none.force_nwu_N[:2]) < 1e-9  # without the margin: no horizontal force at all

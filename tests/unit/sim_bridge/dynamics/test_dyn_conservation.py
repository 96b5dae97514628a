"""Conservation laws of the compliant model: they hold only if the Euler-Lagrange derivation is right."""
import numpy as np
import pytest

from sim_bridge.dynamics import ARQ, make_robot

TUMBLE = dict(pos_nwu_m=(0.0, 0.0, 1.0), vel_nwu_m_s=(0.3, -0.2, 1.0), q_wxyz=(0.9, 0.3, -0.2, 0.1),
              omega_flu_rad_s=(6.0, -9.0, 4.0), arm_length_m=[0.17, 0.20, 0.185, 0.16],
              arm_rate_m_s=[0.3, -0.2, 0.0, 0.5])


def run(robot, s, t_end, dt=1e-3):
    for _ in range(int(round(t_end / dt))):
        s = robot.step(s, np.zeros(4), dt)
    return s


def test_energy_conserved_tumbling_with_oscillating_arms():
    robot = make_robot(ARQ.with_(b_l_N_s_m=0.0), rtol=1e-10, atol=1e-11)
    s0 = robot.initial_state(**TUMBLE)
    s1 = run(robot, s0, 2.0)
    e0, e1 = robot.energy_J(s0), robot.energy_J(s1)
    # The motion is not trivial: it tumbled, arms oscillated and exchanged energy with the body.
    assert abs(s1.pos_nwu_m[2] - s0.pos_nwu_m[2]) > 1.0
    assert np.ptp(s1.arm_length_m) > 1e-3
    assert abs(e1 - e0) / abs(e0) < 1e-6


def test_damping_only_removes_energy():
    robot = make_robot(ARQ)
    s = robot.initial_state(**TUMBLE)
    e_prev = robot.energy_J(s)
    for _ in range(100):
        s = robot.step(s, np.zeros(4), 2e-3)
        e = robot.energy_J(s)
        assert e <= e_prev + 1e-9
        e_prev = e
    assert e_prev < robot.energy_J(robot.initial_state(**TUMBLE)) - 0.01


@pytest.mark.parametrize("b_l", [0.0, 90.0])
def test_momentum_conserved_without_gravity(b_l):
    robot = make_robot(ARQ.with_(gravity_m_s2=0.0, b_l_N_s_m=b_l))
    s0 = robot.initial_state(**TUMBLE)
    s1 = run(robot, s0, 1.0)
    np.testing.assert_allclose(robot.linear_momentum(s1), robot.linear_momentum(s0), atol=1e-10)
    np.testing.assert_allclose(robot.angular_momentum(s1), robot.angular_momentum(s0), atol=1e-10)
    # ...while the body's own rate changed (the arms moved inertia around).
    assert np.linalg.norm(s1.omega_flu_rad_s - s0.omega_flu_rad_s) > 0.1


def test_mass_matrix_is_the_kinetic_energy_hessian():
    # T = 1/2 nu^T M(l) nu with nu = (R^T v, omega, ldot): M must reproduce the kinetic energy of eq. (5).
    from sim_bridge.dynamics.compliant import energy_compliant, mass_matrix

    p = ARQ.with_(gravity_m_s2=0.0, k_l_N_m=1e-9)  # energy_compliant is then kinetic only
    robot = make_robot(p)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.normal(size=4)
        s = robot.initial_state(vel_nwu_m_s=rng.normal(size=3), q_wxyz=q, omega_flu_rad_s=rng.normal(size=3) * 5,
                                arm_length_m=0.19 + 0.03 * rng.uniform(-1, 1, 4), arm_rate_m_s=rng.normal(size=4))
        M = mass_matrix(s.x, robot._P)
        nu = np.concatenate([s.R.T @ s.vel_nwu_m_s, s.omega_flu_rad_s, s.arm_rate_m_s])
        np.testing.assert_allclose(M, M.T, atol=1e-15)
        assert np.linalg.eigvalsh(M).min() > 0
        spring = 0.5 * 1e-9 * np.sum((0.19 - s.arm_length_m) ** 2)
        assert 0.5 * nu @ M @ nu == pytest.approx(energy_compliant(s.x, robot._P) - spring, rel=1e-12)

"""integrate.walls_in_reach drops only walls that cannot act: the model and the contact check give
bit-identical results with the shorter wall list, at random states near and far from the walls."""
import numpy as np
import pytest

from sim_bridge.dynamics import ARQ, QUAD, Wall, floor, make_robot
from sim_bridge.dynamics import integrate as I
from sim_bridge.dynamics.contact import max_penetration
from sim_bridge.dynamics.contact import P_R0
from sim_bridge.dynamics.state import POS, QUAT

WALLS = [floor(), Wall((1.0, 0.0, 0.0), 1.0, name="wall"), Wall((0.6, -0.8, 0.0), 1.5, name="oblique"),
         Wall((0.0, 0.0, 1.0), 2.0, name="ceiling")]


@pytest.mark.parametrize("params", [ARQ, QUAD])
def test_culled_walls_change_nothing(params):
    robot = make_robot(params, walls=WALLS)
    P, W = robot._P, robot._W
    rng = np.random.default_rng(4)
    u = np.full(4, params.hover_thrust_per_motor_N)
    reach = params.arm_length_m + P[P_R0]
    kept_counts = set()
    for n in range(3000):
        x = robot.initial_state(
            pos_nwu_m=rng.uniform([-0.5, -1.0, -0.1], [1.0 + reach, 1.0, 2.0]),
            vel_nwu_m_s=rng.normal(0, 2, 3), q_wxyz=rng.normal(0, 1, 4), omega_flu_rad_s=rng.normal(0, 5, 3),
            arm_length_m=params.arm_length_m - rng.uniform(0, 0.03, 4), arm_rate_m_s=rng.normal(0, 1, 4)).x
        x[QUAT] *= 1.0 + rng.uniform(-0.15, 0.15)  # stage quaternions are not exactly unit (beyond 0.1: no cull)
        Wk = I.walls_in_reach(x, P, W, np.empty_like(W))
        kept_counts.add(Wk.shape[0])
        model = 0 if not params.compliant else 1
        assert np.array_equal(I.deriv(model, x, u, P, Wk), I.deriv(model, x, u, P, W))
        assert (max_penetration(x, P, Wk) > 0.0) == (max_penetration(x, P, W) > 0.0)
    assert {0, 1, 2}.issubset(kept_counts)  # far from all, near one, near two


def test_nan_or_non_unit_quaternion_keeps_every_wall():
    robot = make_robot(ARQ, walls=WALLS)
    x = robot.initial_state(pos_nwu_m=(0.0, 0.0, 1.0)).x
    x[QUAT] *= 1.2
    assert I.walls_in_reach(x, robot._P, robot._W, np.empty_like(robot._W)).shape[0] == len(WALLS)
    x[QUAT] /= 1.2
    x[POS.start] = np.nan
    assert I.walls_in_reach(x, robot._P, robot._W, np.empty_like(robot._W)).shape[0] == len(WALLS)


def test_integrate_into_equals_integrate():
    robot = make_robot(ARQ, walls=WALLS)
    P, W = robot._P, robot._W
    s = robot.initial_state(pos_nwu_m=(0.7, 0.0, 0.5), vel_nwu_m_s=(2.0, 0.0, -1.0))
    u = np.full(4, ARQ.hover_thrust_per_motor_N)
    for dt in (1e-3, 0.05, 0.3):  # free flight, then into the wall at x = 1
        x1, n_acc, _ = I.integrate(s.x, u, dt, P, W)
        out = np.empty(21)
        assert I.integrate_into(s.x, u, dt, P, W, out) == n_acc > 0
        assert np.array_equal(out, x1)
    bad = u.copy()
    bad[2] = np.nan
    out = np.empty(21)
    assert I.integrate_into(s.x, bad, 1e-3, P, W, out) == -1 and np.array_equal(out, s.x)

"""Cross-check against an independent engine: MuJoCo integrates the same compliant robot."""
import numpy as np
import pytest

from sim_bridge.dynamics import ARQ, make_robot
from sim_bridge.dynamics.state import ARM_LEN, OMEGA, POS, QUAT

mujoco = pytest.importorskip("mujoco")
from dyn_mujoco_twin import get_x, mjcf, set_state  # noqa: E402

START = dict(pos_nwu_m=(0.1, -0.2, 1.0), vel_nwu_m_s=(0.5, -0.3, 2.0), q_wxyz=(0.8, 0.4, -0.3, 0.33),
             omega_flu_rad_s=(9.0, -12.0, 5.0), arm_length_m=[0.17, 0.20, 0.185, 0.15],
             arm_rate_m_s=[0.4, -0.3, 0.0, 0.6])


@pytest.mark.parametrize("b_l", [0.0, 90.0])
def test_tumbling_compliant_robot_matches_mujoco(b_l):
    params = ARQ.with_(b_l_N_s_m=b_l)
    robot = make_robot(params, rtol=1e-11, atol=1e-13)
    s = robot.initial_state(**START)
    dt = 1e-4  # MuJoCo's fixed-step RK4: local error ~ (omega dt)^5 with omega ~ 316 rad/s (arms)
    model = mujoco.MjModel.from_xml_string(mjcf(params, dt))
    data = mujoco.MjData(model)
    set_state(model, data, s)
    mujoco.mj_forward(model, data)
    worst = np.zeros(4)
    for i in range(1, 11):  # compare every 0.1 s over 1 s
        for _ in range(1000):
            mujoco.mj_step(model, data)
        s = robot.step(s, np.zeros(4), 0.1)
        xm = get_x(data)
        # Both describe the same rotation; quaternion sign is conventional.
        if np.dot(xm[QUAT], s.x[QUAT]) < 0:
            xm[QUAT] *= -1
        worst = np.maximum(worst, [np.abs(xm[POS] - s.x[POS]).max(), np.abs(xm[QUAT] - s.x[QUAT]).max(),
                                   np.abs(xm[OMEGA] - s.x[OMEGA]).max(), np.abs(xm[ARM_LEN] - s.x[ARM_LEN]).max()])
    # It really tumbled and the arms really moved.
    assert np.linalg.norm(s.omega_flu_rad_s) > 1.0
    # Measured: 5e-9 m, 2e-9 (quaternion), 2e-6 rad/s, 1e-7 m at dt = 1e-4 without arm damping, and
    # 4x smaller dt shrinks them 250x (MuJoCo's RK4 error, ~dt^4): the two models are the same ODE.
    # Halving one term (the Coriolis moment of the sliding arms) gives 4e-2 in the quaternion.
    # Bounds: 20x above the measured differences.
    assert worst[0] < 1e-7, worst
    assert worst[1] < 1e-7, worst
    assert worst[2] < 3e-5, worst
    assert worst[3] < 3e-6, worst

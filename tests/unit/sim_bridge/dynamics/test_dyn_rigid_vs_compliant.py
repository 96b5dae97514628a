"""The compliant equations with locked arms are the rigid robot (eq. 1-2); very stiff arms converge to it."""
import numpy as np

from sim_bridge.dynamics import ARQ, Wall, make_robot
from sim_bridge.dynamics.robot import Robot
from sim_bridge.dynamics.state import OMEGA, POS, VEL

START = dict(pos_nwu_m=(0.0, 0.0, 1.0), vel_nwu_m_s=(1.5, 0.3, 0.2), q_wxyz=(0.95, 0.1, -0.2, 0.2),
             omega_flu_rad_s=(2.0, -1.0, 3.0))
THRUST = np.array([3.9, 3.1, 3.6, 3.3])  # unequal: rolls, pitches and yaws the robot


def trajectory(robot, t_end=0.6, dt=1e-3, touched=None):
    s = robot.initial_state(**START)
    out = []
    for _ in range(int(round(t_end / dt))):
        s = robot.step(s, THRUST, dt)
        out.append(s.x.copy())
        if touched is not None and robot.contacts(s):
            touched.append(s.t_s)
    return np.array(out)


def test_locked_compliant_equals_rigid_with_wall_contact():
    wall = [Wall((1.0, 0.0, 0.0), 1.0, c_a=0.3, mu=0.5)]
    rigid = make_robot(ARQ, walls=wall, rigid=True)
    locked = Robot(ARQ, walls=wall, model="locked")
    touched = []
    a, b = trajectory(rigid, touched=touched), trajectory(locked)
    assert len(touched) > 5  # it hit the wall (several ms of contact)
    np.testing.assert_allclose(b[:, :OMEGA.stop], a[:, :OMEGA.stop], atol=1e-7)


def test_stiff_arms_converge_to_rigid():
    rigid = trajectory(make_robot(ARQ, rigid=True))
    errs = []
    for k in (1e5, 1e6, 1e7):
        p = ARQ.with_(k_l_N_m=k, b_l_N_s_m=2.0 * np.sqrt(k * ARQ.arm_mass_kg))
        comp = trajectory(make_robot(p, rtol=1e-9, atol=1e-11))
        errs.append(np.max(np.abs(comp[:, POS] - rigid[:, POS])))
    # The difference shrinks roughly in proportion to 1/k (static arm deflection ~ load / k).
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 1e-5
    assert errs[0] / errs[2] > 30.0


def test_thrust_torques_follow_eq_2():
    robot = make_robot(ARQ.with_(gravity_m_s2=0.0), rigid=True)
    s = robot.initial_state()
    f = np.array([1.0, 2.0, 3.0, 5.0])
    dx = robot.derivative(s, f)
    Ls = ARQ.arm_length_m / np.sqrt(2.0)
    c = ARQ.c_tau_m
    tau = np.array([Ls * (f[0] - f[1] - f[2] + f[3]), Ls * (-f[0] - f[1] + f[2] + f[3]), c * (-f[0] + f[1] - f[2] + f[3])])
    np.testing.assert_allclose(ARQ.inertia_kg_m2 @ dx[OMEGA], tau, rtol=1e-12)
    np.testing.assert_allclose(dx[VEL], [0, 0, f.sum() / ARQ.mass_kg], rtol=1e-12)

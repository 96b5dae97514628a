"""The named layout of the state vector is the one the compiled kernels index with literals."""
import numpy as np

from sim_bridge.dynamics import ARQ, Wall, make_robot
from sim_bridge.dynamics import integrate as I
from sim_bridge.dynamics.state import ARM_LEN, ARM_RATE, FIELDS, N_STATE, OMEGA, POS, QUAT, VEL


def test_fields_tile_the_vector():
    covered = [i for _, sl in FIELDS for i in range(N_STATE)[sl]]
    assert covered == list(range(N_STATE)) == list(range(I.N_STATE))
    assert [sl for _, sl in FIELDS] == [POS, VEL, QUAT, OMEGA, ARM_LEN, ARM_RATE]


def test_kernels_read_and_write_the_named_slots():
    robot = make_robot(ARQ, walls=[Wall((1.0, 0.0, 0.0), 5.0)])
    s = robot.initial_state(pos_nwu_m=(1.0, 2.0, 3.0), vel_nwu_m_s=(0.4, -0.5, 0.6), q_wxyz=(1.0, 0.0, 0.0, 0.0),
                            omega_flu_rad_s=(0.0, 0.0, 0.7), arm_length_m=[0.18, 0.185, 0.19, 0.2],
                            arm_rate_m_s=[0.1, -0.2, 0.3, -0.4])
    for name, sl in FIELDS:
        assert np.array_equal(getattr(s, name), s.x[sl])
    dx = robot.derivative(s, np.zeros(4))
    assert np.array_equal(dx[POS], s.x[VEL])  # dp/dt = v
    assert np.array_equal(dx[ARM_LEN], s.x[ARM_RATE])  # dl/dt = the arm rates
    assert np.allclose(dx[QUAT], [0.0, 0.0, 0.0, 0.35])  # 1/2 q (0, omega) about z
    assert dx[VEL][2] < -9.0  # free fall (arm springs stretched and compressed add a little)

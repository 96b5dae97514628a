"""Thrust model, control allocation (eq. 2 / eq. 10) and motor model of the emulated PX4."""
import math

import numpy as np
import pytest

from arq_contracts.errors import UserError
from arq_contracts.types import ARM_DIRS_FLU, GRAVITY_M_S2
from sim_bridge.autopilot import Airframe
from sim_bridge.autopilot.mixer import Mixer, MotorModel, effectiveness
from sim_bridge.dynamics import ARQ, QUAD

AF = Airframe(mass_kg=1.4, inertia_diag_kg_m2=(0.012, 0.013, 0.022), arm_length_m=0.19, c_tau_m=0.016,
              max_thrust_per_motor_N=6.0)


def test_thrust_model_is_linear_in_total_max_thrust_and_hovers_near_half():
    assert AF.max_total_thrust_N == 24.0
    assert AF.thrust_N_from_norm(0.5) == 12.0
    assert AF.thrust_N_from_norm(1.7) == 24.0 and AF.thrust_N_from_norm(-0.2) == 0.0
    assert AF.thrust_norm_from_N(AF.thrust_N_from_norm(0.37)) == pytest.approx(0.37)
    assert AF.hover_thrust_norm == pytest.approx(1.4 * GRAVITY_M_S2 / 24.0)
    for params in (ARQ, QUAD):
        h = Airframe.from_params(params).hover_thrust_norm
        assert 0.45 < h < 0.65, (params.name, h)


def test_airframe_rejects_bad_numbers_naming_the_field():
    with pytest.raises(UserError, match="mass_kg"):
        Airframe(mass_kg=float("nan"), inertia_diag_kg_m2=(1, 1, 1), arm_length_m=0.2, c_tau_m=0.01, max_thrust_per_motor_N=5)
    with pytest.raises(UserError, match="cannot lift"):
        Airframe(mass_kg=3.0, inertia_diag_kg_m2=(1, 1, 1), arm_length_m=0.2, c_tau_m=0.01, max_thrust_per_motor_N=5)


def test_effectiveness_is_eq2_and_equals_the_cross_product_of_rotor_positions():
    B = effectiveness([0.19] * 4, 0.016)
    ls = 0.19 / math.sqrt(2)
    expected = np.array([[1, 1, 1, 1], [ls, -ls, -ls, ls], [-ls, -ls, ls, ls], [-0.016, 0.016, -0.016, 0.016]])
    np.testing.assert_allclose(B, expected, atol=1e-15)
    # eq. 10 with other lengths: torque = sum_j (l_j e_j) x (0, 0, f_j)
    lengths = [0.17, 0.19, 0.18, 0.16]
    f = np.array([1.0, 2.0, 3.0, 4.0])
    B10 = effectiveness(lengths, 0.016)
    tau = sum(np.cross(lengths[j] * ARM_DIRS_FLU[j], [0, 0, f[j]]) for j in range(4))
    np.testing.assert_allclose((B10 @ f)[1:3], tau[:2], atol=1e-12)


def test_mix_reproduces_the_wrench_when_nothing_saturates():
    mixer = Mixer(0.016, 6.0, 0.19)
    for lengths in ([0.19] * 4, [0.16, 0.19, 0.185, 0.17]):
        mixer.set_arm_lengths(lengths)
        f, sat = mixer.mix(12.0, (0.3, -0.2, 0.05))
        assert not sat
        np.testing.assert_allclose(effectiveness(lengths, 0.016) @ np.array(f), [12.0, 0.3, -0.2, 0.05], atol=1e-9)


def test_mix_saturation_keeps_motor_limits_and_sacrifices_yaw_before_roll_pitch():
    mixer = Mixer(0.016, 6.0, 0.19)
    B = effectiveness([0.19] * 4, 0.016)
    f, sat = mixer.mix(12.0, (0.4, 0.0, 0.2))  # yaw demand far beyond what fits on top of the roll
    assert sat
    assert min(f) >= 0.0 and max(f) <= 6.0
    w = B @ np.array(f)
    assert w[1] == pytest.approx(0.4, abs=1e-9)  # roll kept
    assert abs(w[3]) < 0.2  # yaw cut
    f, sat = mixer.mix(23.5, (1.0, 1.0, 0.0))  # near full collective: thrust gives way to attitude
    w = B @ np.array(f)
    assert sat and max(f) <= 6.0 and w[0] < 23.5
    assert w[1] == pytest.approx(w[2]) and w[1] > 0  # direction of the roll/pitch demand kept


def test_motor_model_first_order_lag_and_limits():
    m = MotorModel(0.03, 6.0)
    f = None
    for _ in range(30):  # 30 ms = one time constant
        f = m.step([4.0, 8.0, -1.0, 2.0], 0.001)
    assert f[0] == pytest.approx(4.0 * (1 - math.exp(-1)), rel=1e-9)
    assert f[1] == pytest.approx(6.0 * (1 - math.exp(-1)), rel=1e-9)  # command clipped at f_max
    assert f[2] == 0.0

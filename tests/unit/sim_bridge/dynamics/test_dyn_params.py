"""Parameters: the readings of Table I/II and validation of bad input."""
import numpy as np
import pytest

from arq_contracts.errors import UserError
from sim_bridge.dynamics import ARQ, ARQ_SLIDER, QUAD, QUAD_SLIDER, Wall, battery_mass_from_flight_times, make_robot


def test_battery_from_flight_time_ratio():
    b = battery_mass_from_flight_times()
    assert b == pytest.approx(0.374, abs=0.002)
    # The inferred battery makes the hover-power model reproduce the flight-time ratio.
    ratio = ((0.844 + b) / (1.034 + b)) ** 1.5
    assert ratio == pytest.approx(461 / 573, rel=1e-12)


def test_masses_and_thrust_limits():
    assert ARQ_SLIDER.mass_kg == pytest.approx(2.082)
    assert QUAD_SLIDER.mass_kg == pytest.approx(1.892)
    assert ARQ.mass_kg - QUAD.mass_kg == pytest.approx(1.034 - 0.844)
    assert 4 * ARQ.max_thrust_per_motor_N == pytest.approx((1.034 + 1.38) * 9.81)
    assert 4 * QUAD.max_thrust_per_motor_N == pytest.approx((0.844 + 1.64) * 9.81)
    # Hover needs well under the maximum thrust.
    assert ARQ.hover_thrust_per_motor_N < 0.7 * ARQ.max_thrust_per_motor_N


def test_inertia_split_reassembles_table_one():
    np.testing.assert_allclose(ARQ_SLIDER.inertia_at_kg_m2(0.19), np.diag([0.0100, 0.0116, 0.0197]), atol=1e-15)
    # Compressed arms lower the roll/pitch/yaw inertia.
    assert np.all(np.diag(ARQ.inertia_at_kg_m2(0.15)) < np.diag(ARQ.inertia_kg_m2))


@pytest.mark.parametrize("field,value,word", [
    ("body_mass_kg", -1.0, "body_mass_kg"),
    ("arm_mass_kg", 0.0, "arm_mass_kg"),
    ("k_l_N_m", 0.0, "k_l_N_m"),
    ("b_l_N_s_m", -2.0, "b_l_N_s_m"),
    ("arm_length_m", float("nan"), "arm_length_m"),
])
def test_bad_robot_params_name_the_field(field, value, word):
    with pytest.raises(UserError, match=word):
        ARQ.with_(**{field: value})


def test_bad_wall_and_thrust():
    with pytest.raises(UserError, match="normal_nwu"):
        Wall((0, 0, 0), 1.0)
    with pytest.raises(UserError, match="k_c_N_m"):
        Wall((1, 0, 0), 1.0, k_c_N_m=0.0)
    w = Wall((2, 0, 0), 1.0)
    assert w.normal_nwu == (1.0, 0.0, 0.0)
    r = make_robot(QUAD)
    s = r.initial_state()
    with pytest.raises(UserError, match="rotor_thrusts_N"):
        r.step(s, [1, 1, float("nan"), 1], 1e-3)
    with pytest.raises(UserError, match="rotor_thrusts_N"):
        r.step(s, [1, 1, 1], 1e-3)
    with pytest.raises(UserError, match="dt_s"):
        r.step(s, [1, 1, 1, 1], 0.0)
    with pytest.raises(UserError, match="rigid"):
        make_robot(QUAD, rigid=False)


def test_params_from_toml(tmp_path):
    from sim_bridge.dynamics import load_params

    f = tmp_path / "robot.toml"
    f.write_text('[robot]\nbase = "arq"\nbody_mass_kg = 1.3\ninertia_diag_kg_m2 = [0.011, 0.012, 0.021]\n')
    p = load_params(str(f))
    assert p.body_mass_kg == 1.3 and p.compliant and p.k_l_N_m == ARQ.k_l_N_m
    assert p.inertia_diag_kg_m2 == (0.011, 0.012, 0.021)


@pytest.mark.parametrize("body,word", [
    ('[robot]\nbody_mass = 1.3\n', "robot.body_mass: unknown key"),
    ('[robot]\nbody_mass_kg = "heavy"\n', "robot.body_mass_kg must be a number"),
    ('[robot]\nbody_mass_kg = -1.0\n', "body_mass_kg must be > 0"),
    ('[robot]\nbase = "hexa"\n', "robot.base"),
    ('[robot]\ninertia_diag_kg_m2 = [1, 2]\n', "inertia_diag_kg_m2 must be a list of 3"),
    ('[robt]\n', "no [robot] table"),
    ('[robot\n', "not valid TOML"),
])
def test_bad_toml_names_file_and_key(tmp_path, body, word):
    from sim_bridge.dynamics import load_params

    f = tmp_path / "robot.toml"
    f.write_text(body)
    with pytest.raises(UserError) as exc:
        load_params(str(f))
    assert word in str(exc.value) and str(f) in str(exc.value)
    with pytest.raises(UserError, match="cannot read"):
        load_params(str(tmp_path / "missing.toml"))


def test_impact_beyond_the_arm_stroke_is_an_error_not_nonsense():
    robot = make_robot(ARQ.with_(gravity_m_s2=0.0, k_l_N_m=50.0, b_l_N_s_m=0.0), walls=[Wall((1, 0, 0), 0.31)])
    s = robot.initial_state(vel_nwu_m_s=(8.0, 0.0, 0.0), q_wxyz=(np.cos(-np.pi / 8), 0, 0, np.sin(-np.pi / 8)))
    with pytest.raises(UserError, match="zero length"):
        for _ in range(200):
            s = robot.step(s, np.zeros(4), 1e-3)

"""Contact: closed-form Hunt-Crossley COR, a calm floor, several cages and walls at once, never pulling."""
import numpy as np
import pytest

from arq_contracts.errors import UserError
from sim_bridge.dynamics import ARQ, QUAD, QUAD_SLIDER, Wall, floor, make_robot
from arq_experiments.validation import calibrate_c_a, hunt_crossley_cor, run_impact, surface


@pytest.mark.parametrize("c_a,v0", [(0.05, 0.1), (0.2, 0.1), (0.4682, 1.85)])
def test_rigid_cor_matches_closed_form(c_a, v0):
    run = run_impact(QUAD_SLIDER, surface("wall", c_a), v0, record=False, dt_s=1e-3)
    assert run.cor == pytest.approx(hunt_crossley_cor(c_a, v0), abs=2e-6)


def test_low_speed_limit_of_hunt_crossley():
    # e = 1 - c_a v0 + O((c_a v0)^2): the classic Hunt-Crossley damping-restitution relation.
    for x in (1e-3, 3e-3, 1e-2):
        e = hunt_crossley_cor(0.1, x / 0.1)
        assert abs(e - (1.0 - x)) < x * x
    run = run_impact(QUAD_SLIDER, surface("wall", 0.1), 0.05, record=False, dt_s=1e-3)
    assert run.cor == pytest.approx(1.0 - 0.1 * 0.05, abs=(0.1 * 0.05) ** 2)


def test_calibration_inverts_the_closed_form():
    c_a = calibrate_c_a(QUAD_SLIDER, surface("wall", 0.1), 0.526)
    assert hunt_crossley_cor(c_a, 1.85) == pytest.approx(0.526, abs=1e-5)


@pytest.mark.parametrize("params", [ARQ, QUAD])
def test_robot_resting_on_a_floor_is_calm(params):
    robot = make_robot(params, walls=[floor()])
    s = robot.resting_state()
    zero = np.zeros(4)
    e0 = robot.energy_J(s)
    zs, vmax = [], 0.0
    for _ in range(2000):  # 2 s at 1 kHz
        s = robot.step(s, zero, 1e-3)
        zs.append(s.pos_nwu_m[2])
        vmax = max(vmax, np.linalg.norm(s.vel_nwu_m_s), np.linalg.norm(s.omega_flu_rad_s), np.abs(s.arm_rate_m_s).max())
    assert vmax < 1e-8
    assert np.ptp(zs) < 1e-10
    assert robot.energy_J(s) <= e0 + 1e-12
    # All four cages carry the weight, under the motors.
    cs = robot.contacts(s)
    assert sorted(c.arm for c in cs) == [1, 2, 3, 4]
    np.testing.assert_allclose(sum(c.force_nwu_N for c in cs), [0, 0, params.mass_kg * 9.81], atol=1e-6)
    np.testing.assert_allclose(s.q_wxyz, [1, 0, 0, 0], atol=1e-12)


@pytest.mark.parametrize("params", [ARQ, QUAD])
def test_drop_on_floor_settles_without_energy_gain(params):
    robot = make_robot(params, walls=[floor()])
    s = robot.initial_state(pos_nwu_m=(0.0, 0.0, 0.01), q_wxyz=(1.0, 0.01, -0.02, 0.0))
    zero = np.zeros(4)
    e_prev = robot.energy_J(s)
    for _ in range(4000):  # fall 1 cm slightly tilted, 1 kHz steps
        s = robot.step(s, zero, 1e-3)
        e = robot.energy_J(s)
        assert e <= e_prev + 1e-9
        e_prev = e
    assert np.linalg.norm(s.vel_nwu_m_s) < 1e-3 and np.linalg.norm(s.omega_flu_rad_s) < 1e-2
    rest = robot.resting_state()
    assert s.pos_nwu_m[2] == pytest.approx(rest.pos_nwu_m[2], abs=1e-5)
    assert abs(s.R[2, 2] - 1.0) < 1e-6  # it ends level, on four cages


def test_corner_two_walls_and_several_cages():
    walls = [Wall((1.0, 0.0, 0.0), 0.5, c_a=0.3, mu=0.5), Wall((0.0, -1.0, 0.0), 0.5, c_a=0.3, mu=0.5)]
    robot = make_robot(ARQ.with_(gravity_m_s2=0.0), walls=walls)
    s = robot.initial_state(vel_nwu_m_s=(2.0, -2.0, 0.0))
    zero = np.zeros(4)
    seen = set()
    e_prev = robot.energy_J(s)
    for _ in range(400):
        s = robot.step(s, zero, 5e-4)
        cs = robot.contacts(s)
        for c in cs:
            seen.add((c.wall_index, c.arm))
            n = np.asarray(walls[c.wall_index].normal_nwu)
            assert c.normal_force_N >= 0.0
            assert float(c.force_nwu_N @ n) <= 1e-12  # pushes out of the wall, never pulls
        e = robot.energy_J(s)
        assert e <= e_prev + 1e-7
        e_prev = e
    assert {w for w, _ in seen} == {0, 1}
    assert len(seen) >= 3
    # It bounced out of the corner.
    assert s.vel_nwu_m_s[0] < 0.0 and s.vel_nwu_m_s[1] > 0.0


def test_elastic_frictionless_contact_conserves_energy():
    wall = [Wall((1.0, 0.0, 0.0), 0.5, c_a=0.0, mu=0.0)]
    robot = make_robot(ARQ.with_(gravity_m_s2=0.0, b_l_N_s_m=0.0), walls=wall, rtol=1e-10, atol=1e-12)
    s = robot.initial_state(vel_nwu_m_s=(2.0, 0.3, 0.0), q_wxyz=(0.98, 0.05, 0.1, 0.15))
    e0 = robot.energy_J(s)
    touched = False
    for _ in range(300):
        s = robot.step(s, np.zeros(4), 1e-3)
        touched = touched or bool(robot.contacts(s))
    assert touched
    assert s.vel_nwu_m_s[0] < 0.0
    assert abs(robot.energy_J(s) - e0) / e0 < 1e-6


def test_friction_opposes_sliding():
    # A cage pressed on the floor while the robot slides west: friction points east, magnitude mu f_n.
    robot = make_robot(QUAD, walls=[floor(mu=0.8)])
    s = robot.initial_state(pos_nwu_m=(0.0, 0.0, -0.002), vel_nwu_m_s=(0.0, 1.0, 0.0))
    cs = robot.contacts(s)
    assert len(cs) == 4
    for c in cs:
        assert c.force_nwu_N[1] < 0.0
        assert abs(c.force_nwu_N[1]) == pytest.approx(0.8 * c.normal_force_N, rel=1e-3)


def test_rocking_on_the_floor_is_conservative():
    # Elastic, frictionless floor; the tilted robot lands on one cage, rocks onto others: the smoothed
    # ring contact must act at the gradient point of its penetration, or energy drifts.
    robot = make_robot(ARQ.with_(b_l_N_s_m=0.0), walls=[floor(c_a=0.0, mu=0.0)], rtol=1e-10, atol=1e-12)
    s = robot.initial_state(pos_nwu_m=(0.0, 0.0, 0.03), q_wxyz=(0.995, 0.06, 0.08, 0.0))
    e0 = robot.energy_J(s)
    arms = set()
    for _ in range(1000):
        s = robot.step(s, np.zeros(4), 1e-3)
        arms.update(c.arm for c in robot.contacts(s))
    assert len(arms) >= 3
    assert abs(robot.energy_J(s) - e0) / e0 < 1e-6


@pytest.mark.parametrize("mu,slides", [(0.2, True), (0.8, False)])
def test_robot_on_an_inclined_plane(mu, slides):
    # A 20 deg slope given as a tilted wall: Coulomb says slide iff mu < tan(20 deg) = 0.364.
    a = np.radians(20.0)
    n = np.array([-np.sin(a), 0.0, -np.cos(a)])
    slope = Wall(tuple(n), 0.0, c_a=0.468, mu=mu, name="slope")
    robot = make_robot(QUAD, walls=[slope])
    s = robot.initial_state(pos_nwu_m=tuple(-n * 0.001), q_wxyz=(np.cos(a / 2), 0.0, np.sin(a / 2), 0.0))
    zero = np.zeros(4)
    for _ in range(500):
        s = robot.step(s, zero, 1e-3)
    down = np.array([np.cos(a), 0.0, -np.sin(a)])
    v0 = float(s.vel_nwu_m_s @ down)
    for _ in range(500):
        s = robot.step(s, zero, 1e-3)
    v1 = float(s.vel_nwu_m_s @ down)
    assert len(robot.contacts(s)) == 4
    if slides:
        assert (v1 - v0) / 0.5 == pytest.approx(9.81 * (np.sin(a) - mu * np.cos(a)), rel=0.02)
    else:
        # Regularized friction creeps: v ~ v_eps * (tangential load / (mu N)) = 0.01 * 0.45 m/s.
        assert 0.0 < v1 < 0.01
        assert abs(v1 - v0) < 1e-3


def test_specific_force_of_a_resting_robot_is_plus_g():
    robot = make_robot(ARQ, walls=[floor()])
    s = robot.resting_state(yaw_rad=0.7)
    np.testing.assert_allclose(robot.specific_force_flu_m_s2(s, np.zeros(4)), [0, 0, 9.81], atol=1e-9)


def test_ring_geometry_against_brute_force():
    # The smoothed support function equals the ring's true deepest point (sampled densely) to within
    # r0 * eps (never deeper) at any attitude, and exactly for a level robot against a vertical wall.
    from arq_contracts.types import ARM_DIRS_FLU
    from sim_bridge.dynamics.contact import cage_contact

    rng = np.random.default_rng(7)
    p = ARQ
    phi = np.linspace(0.0, 2.0 * np.pi, 20001)
    ring = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=1) * p.cage_radius_m
    checked = 0
    for case in range(60):
        q = rng.normal(size=4) if case else np.array([1.0, 0.0, 0.0, 0.0])
        q /= np.linalg.norm(q)
        n = rng.normal(size=3) if case else np.array([1.0, 0.0, 0.0])
        n /= np.linalg.norm(n)
        robot = make_robot(p, walls=[Wall(tuple(n), 0.0)])
        s = robot.initial_state(q_wxyz=q)
        R = s.R
        for j in range(4):
            centre = p.arm_length_m * (R @ ARM_DIRS_FLU[j])
            true_depth = np.max((centre + ring @ R.T) @ n)
            d, _, _, point, _ = cage_contact(s.pos_nwu_m, s.vel_nwu_m_s, R, s.omega_flu_rad_s, p.arm_length_m, 0.0,
                                             np.ascontiguousarray(ARM_DIRS_FLU[j]), p.cage_radius_m, p.ring_eps,
                                             p.friction_v_eps_m_s, robot._W[0])
            if d > -0.05:  # exact region of the kernel (far cages only get a bound)
                checked += 1
                assert true_depth - p.cage_radius_m * p.ring_eps - 1e-9 <= d <= true_depth + 1e-9
            if case == 0 and j in (0, 1):
                assert d == pytest.approx(true_depth, abs=1e-9)
    assert checked > 150


def test_paper_friction_acts_along_world_z_only():
    from sim_bridge.dynamics import paper_friction

    wall = paper_friction(Wall((1.0, 0.0, 0.0), 0.3, mu=0.8))
    robot = make_robot(QUAD, walls=[wall])
    # Pressed into the wall (the cage of arm 1 reaches x = L/sqrt2 + r0 = 0.244 m), sliding west and up.
    s = robot.initial_state(pos_nwu_m=(0.06, 0.0, 0.0), vel_nwu_m_s=(0.0, 1.0, 0.5))
    cs = robot.contacts(s)
    assert cs
    for c in cs:
        assert c.force_nwu_N[1] == 0.0  # no friction along y
        assert c.force_nwu_N[2] < 0.0  # opposes the upward slide
    with pytest.raises(UserError, match="friction_axis_nwu"):
        Wall((1.0, 0.0, 0.0), 0.3, friction_axis_nwu=(1.0, 0.0, 0.0))
    with pytest.raises(UserError, match="friction_axis_nwu"):
        Wall((1.0, 0.0, 0.0), 0.3, friction_axis_nwu=(0.0, 0.0, 0.0))


def test_two_arm_head_on_friction_jams_the_arms():
    # Head-on with arms 1 and 2 at 45 deg, an arm can only compress if its cage slides sideways
    # along the wall: full Coulomb friction (mu = 0.8) resists that; the paper's z-only friction does not.
    from sim_bridge.dynamics import ARQ_SLIDER, paper_friction

    full = run_impact(ARQ_SLIDER, surface("wall", 0.468), arms_in_contact=2)
    paper = run_impact(ARQ_SLIDER, paper_friction(surface("wall", 0.468)), arms_in_contact=2)
    none = run_impact(ARQ_SLIDER, surface("wall", 0.468).with_(mu=0.0), arms_in_contact=2)
    assert paper.metrics() == pytest.approx(none.metrics(), rel=1e-6)
    jam = 0.19 - full.arm_length_m[:, 0].min()
    free = 0.19 - none.arm_length_m[:, 0].min()
    assert jam < 0.3 * free
    assert full.a_max_m_s2 > 1.3 * none.a_max_m_s2

"""Where on the cage a wall pushes (RobotParams.cage_contact_point): the ring's extreme point (default)
and the two readings of eq. (13), against closed forms and energy."""
import math

import numpy as np
import pytest

from arq_contracts.errors import UserError
from arq_contracts.types import ARM_DIRS_FLU
from sim_bridge.dynamics import ARQ, QUAD, Wall, make_robot
from sim_bridge.dynamics.contact import P_CPOINT, cage_contact, cage_contact_point
from sim_bridge.dynamics.params import CageContactPoint, pack_params

MODES = [m.value for m in CageContactPoint]


def _pitched(robot, pitch_deg: float, pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0)):
    """Nose up for pitch_deg < 0 (the paper's sign: + nose down), about body y."""
    a = math.radians(pitch_deg)
    return robot.initial_state(pos_nwu_m=pos, vel_nwu_m_s=vel, q_wxyz=(math.cos(a / 2), 0.0, math.sin(a / 2), 0.0))


def _contact(robot, s, j: int):
    p = robot.params
    return cage_contact_point(s.pos_nwu_m, s.vel_nwu_m_s, s.R, s.omega_flu_rad_s, p.arm_length_m, 0.0,
                              np.ascontiguousarray(ARM_DIRS_FLU[j]), p.cage_radius_m, p.ring_eps, p.friction_v_eps_m_s,
                              robot._W[0], pack_params(p)[P_CPOINT])


def test_default_is_the_ring_extreme_point_and_unchanged():
    assert ARQ.cage_contact_point == QUAD.cage_contact_point == "ring_extreme"
    assert pack_params(ARQ)[P_CPOINT] == 0.0
    robot = make_robot(ARQ, walls=[Wall((1.0, 0.0, 0.0), 0.2)])
    s = _pitched(robot, -30.0, vel=(1.0, 0.0, 0.2))
    p = ARQ
    for j in range(4):
        a = cage_contact(s.pos_nwu_m, s.vel_nwu_m_s, s.R, s.omega_flu_rad_s, p.arm_length_m, 0.0,
                         np.ascontiguousarray(ARM_DIRS_FLU[j]), p.cage_radius_m, p.ring_eps, p.friction_v_eps_m_s,
                         robot._W[0])
        b = _contact(robot, s, j)
        for x, y in zip(a, b):
            assert np.array_equal(np.asarray(x), np.asarray(y))


@pytest.mark.parametrize("mode", MODES[1:])
def test_eq13_depth_is_the_papers_delta(mode):
    # delta_L = p_c . e_X - D with p_c = p_j + ((r0 R e_j) . e_X) e_X (eq. 13), for arm 1 of a pitched robot
    p = ARQ.with_(cage_contact_point=mode)
    D = 0.12  # arm 1's eq. (13) point reaches x = 0.15 m at -45 deg
    robot = make_robot(p, walls=[Wall((1.0, 0.0, 0.0), D)])
    s = _pitched(robot, -45.0)
    R = s.R
    e1 = ARM_DIRS_FLU[0]
    p_j = s.pos_nwu_m + p.arm_length_m * (R @ e1)
    p_c = p_j + ((p.cage_radius_m * R @ e1) @ np.array([1.0, 0.0, 0.0])) * np.array([1.0, 0.0, 0.0])
    d, fn, _, point, _ = _contact(robot, s, 0)
    assert d == pytest.approx(p_c[0] - D, abs=1e-12)
    assert fn > 0.0
    if mode == "eq13_motor_height":
        assert np.allclose(point, p_c, atol=1e-12)
        assert point[2] == pytest.approx(p_j[2], abs=1e-12)  # at the motor's height
    else:
        assert np.allclose(point, p_j + p.cage_radius_m * (R @ e1), atol=1e-12)  # the ring point on the arm line


def test_eq13_never_deeper_than_the_ring_itself():
    # (R e_j).n <= |P n|: eq. (13)'s point is on the ring, never beyond its true extreme point, which the
    # smoothed ring kernel reaches to within r0 * eps (test_dyn_contact)
    rng = np.random.default_rng(3)
    for case in range(40):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        ring = make_robot(ARQ, walls=[Wall(tuple(n), 0.0)])
        eq13 = make_robot(ARQ.with_(cage_contact_point="eq13_arm_point"), walls=[Wall(tuple(n), 0.0)])
        s = ring.initial_state(q_wxyz=q)
        for j in range(4):
            d_ring = _contact(ring, s, j)[0]
            if d_ring > -0.05:
                assert _contact(eq13, s, j)[0] <= d_ring + ARQ.cage_radius_m * ARQ.ring_eps + 1e-12


def test_motor_height_point_lowers_the_lever_of_a_nose_up_contact():
    # At -45 deg (nose up) the ring's extreme point is ~0.17 m above the centre of mass, the motor ~0.095 m
    heights = {}
    for mode in MODES:
        robot = make_robot(ARQ.with_(cage_contact_point=mode), walls=[Wall((1.0, 0.0, 0.0), 0.1)])
        s = _pitched(robot, -45.0)
        heights[mode] = _contact(robot, s, 0)[3][2]
    assert heights["ring_extreme"] == pytest.approx(0.17, abs=0.01)
    assert heights["eq13_motor_height"] == pytest.approx(0.19 / 2 * math.sqrt(2) * math.sin(math.radians(45)), abs=1e-9)
    assert heights["eq13_motor_height"] < heights["eq13_arm_point"] < heights["ring_extreme"] + 0.01


def test_eq13_arm_point_contact_conserves_energy():
    # the force acts at the gradient point of eq. (13)'s depth: an elastic, frictionless tumbling contact
    # keeps the mechanical energy (as the ring kernel does, test_dyn_contact)
    wall = [Wall((1.0, 0.0, 0.0), 0.5, c_a=0.0, mu=0.0)]
    p = ARQ.with_(gravity_m_s2=0.0, b_l_N_s_m=0.0, cage_contact_point="eq13_arm_point")
    robot = make_robot(p, walls=wall, rtol=1e-10, atol=1e-12)
    s = robot.initial_state(vel_nwu_m_s=(2.0, 0.3, 0.0), q_wxyz=(0.98, 0.05, 0.1, 0.15))
    e0 = robot.energy_J(s)
    touched = False
    for _ in range(300):
        s = robot.step(s, np.zeros(4), 1e-3)
        touched = touched or bool(robot.contacts(s))
    assert touched and s.vel_nwu_m_s[0] < 0.0
    assert abs(robot.energy_J(s) - e0) / e0 < 1e-6


def test_motor_height_point_is_not_the_gradient_point():
    # the same tumbling contact with the force at the motor's height: the work of the normal force is not
    # that of a potential, so energy is not kept (documented in contact.py; a property of that reading)
    wall = [Wall((1.0, 0.0, 0.0), 0.5, c_a=0.0, mu=0.0)]
    p = ARQ.with_(gravity_m_s2=0.0, b_l_N_s_m=0.0, cage_contact_point="eq13_motor_height")
    robot = make_robot(p, walls=wall, rtol=1e-10, atol=1e-12)
    s = robot.initial_state(vel_nwu_m_s=(2.0, 0.3, 0.0), q_wxyz=(0.98, 0.05, 0.1, 0.15))
    e0 = robot.energy_J(s)
    for _ in range(300):
        s = robot.step(s, np.zeros(4), 1e-3)
    assert abs(robot.energy_J(s) - e0) / e0 > 1e-4


def test_bad_contact_point_is_refused():
    with pytest.raises(UserError, match="cage_contact_point"):
        ARQ.with_(cage_contact_point="rim")


def test_contacts_precheck_agrees_with_the_per_cage_depths():
    """Robot.contacts skips the per-cage loop when max_penetration <= 0: both compute the same depths,
    so near the contact threshold (and across shapes) the pre-check never hides a contact."""
    from sim_bridge.dynamics.contact import max_penetration
    from sim_bridge.dynamics.shapes import Box, Pole

    rng = np.random.default_rng(5)
    walls = [Wall((0.0, 0.0, -1.0), 0.0, floor=True), Wall((1.0, 0.0, 0.0), 2.75),
             Pole(center_xy_m=(1.0, 1.0), radius_m=0.1, z_max_m=3.0),
             Box(center_nwu_m=(-1.0, -1.0, 1.0), size_m=(0.3, 0.3, 0.3))]
    for params in (ARQ, QUAD):
        robot = make_robot(params, walls=walls)
        seen = 0
        for _ in range(3000):
            k = rng.integers(4)
            centre = [(0.0, 0.0, 0.28), (2.45, 0.0, 1.0), (0.75, 1.0, 1.0), (-1.0, -1.0, 1.0)][k]
            pos = np.add(centre, rng.normal(0.0, 0.08, 3))
            q = rng.normal(size=4) * [1.0, 0.2, 0.2, 1.0]
            s = robot.initial_state(pos_nwu_m=tuple(pos), vel_nwu_m_s=tuple(rng.normal(0.0, 1.0, 3)),
                                    q_wxyz=tuple(q / np.linalg.norm(q)),
                                    arm_length_m=tuple(params.arm_length_m - 0.02 * rng.random(4)))
            contacts = robot.contacts(s)
            deepest = float(max_penetration(s.x, robot._P, robot._W))
            assert bool(contacts) == (deepest > 0.0)
            if contacts:
                seen += 1
                assert max(c.penetration_m for c in contacts) == deepest
        assert seen > 100

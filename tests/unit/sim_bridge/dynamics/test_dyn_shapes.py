"""Finite obstacles (boxes, finite walls, poles): the planes' contact law at the tangent plane of the
minimum-overlap direction. Planes where they are planes, conservative, continuous, known closed forms."""
import numpy as np
import pytest

from arq_contracts.types import ARM_DIRS_FLU
from sim_bridge.dynamics import ARQ, QUAD, Box, FiniteWall, Pole, Wall, make_robot, paper_friction
from sim_bridge.dynamics import integrate as I
from sim_bridge.dynamics.contact import cage_contact, max_penetration
from sim_bridge.dynamics.state import QUAT

ELASTIC = dict(c_a=0.0, mu=0.0)
R0 = ARQ.cage_radius_m


def _contact(robot, s, j, w=0):
    p = robot.params
    return cage_contact(s.pos_nwu_m, s.vel_nwu_m_s, s.R, s.omega_flu_rad_s, s.arm_length_m[j], s.arm_rate_m_s[j],
                        np.ascontiguousarray(ARM_DIRS_FLU[j]), p.cage_radius_m, p.ring_eps, p.friction_v_eps_m_s,
                        robot._W[w])


def _random_state(robot, rng, pos):
    q = rng.normal(size=4)
    return robot.initial_state(pos_nwu_m=pos, vel_nwu_m_s=rng.normal(size=3), q_wxyz=q / np.linalg.norm(q),
                               omega_flu_rad_s=rng.normal(size=3), arm_length_m=0.19 - rng.uniform(0, 0.02, 4),
                               arm_rate_m_s=rng.normal(size=4) * 0.1)


@pytest.mark.parametrize("friction", ["coulomb", "paper"])
def test_finite_wall_far_from_its_edges_is_the_plane_bit_for_bit(friction):
    plane = Wall((1.0, 0.0, 0.0), 2.75)
    panel = FiniteWall(center_nwu_m=(2.75, 0.0, 1.0), normal_nwu=(1.0, 0.0, 0.0), width_m=4.0, height_m=4.0)
    if friction == "paper":
        plane, panel = paper_friction(plane), paper_friction(panel)
    rp, rf = make_robot(ARQ, walls=[plane]), make_robot(ARQ, walls=[panel])
    rng = np.random.default_rng(1)
    touching = 0
    for _ in range(200):
        # cages up to ~3 cm deep (the panel is 10 cm thick), within 1.3 m of the face's centre
        s = _random_state(rp, rng, (2.75 - 0.2 + rng.uniform(-0.05, 0.05), rng.uniform(-1, 1), 1 + rng.uniform(-1, 1)))
        for j in range(4):
            a, b = _contact(rp, s, j), _contact(rf, s, j)
            if a[0] > 0.0:
                touching += 1
                assert a[0] == b[0] and a[1] == b[1]
                for u, v in zip(a[2:], b[2:]):
                    assert np.array_equal(u, v)
            else:
                assert b[0] <= 0.0
    assert touching > 100
    # and a whole impact: both robots fly the same, bit for bit
    s0 = rp.initial_state(pos_nwu_m=(2.4, 0.1, 1.2), vel_nwu_m_s=(2.0, 0.0, 0.0), q_wxyz=(0.99, 0.05, 0.1, 0.0))
    sp, sf = s0, s0
    for _ in range(150):
        sp, sf = rp.step(sp, np.full(4, 3.4), 1e-3), rf.step(sf, np.full(4, 3.4), 1e-3)
    assert rp.contacts(sp) or sp.vel_nwu_m_s[0] < 0.0
    assert np.array_equal(sp.x, sf.x)


def test_a_yawed_box_face_is_the_plane_to_1e12():
    box = Box(center_nwu_m=(3.0, 1.0, 1.0), size_m=(1.0, 6.0, 6.0), yaw_deg=30.0)
    E = box.axes_nwu
    plane = Wall(tuple(E[0]), float(E[0] @ np.asarray(box.center_nwu_m)) - 0.5)  # the face against +E_1
    rp, rb = make_robot(ARQ, walls=[plane]), make_robot(ARQ, walls=[box])
    rng = np.random.default_rng(2)
    touching = 0
    for _ in range(200):
        foot = np.asarray(box.center_nwu_m) - 0.5 * E[0] + E[1] * rng.uniform(-1.5, 1.5) + E[2] * rng.uniform(-1.5, 1.5)
        s = _random_state(rp, rng, foot - E[0] * rng.uniform(0.12, 0.28))
        for j in range(4):
            a, b = _contact(rp, s, j), _contact(rb, s, j)
            if a[0] > 0.0:
                touching += 1
                assert b[0] == pytest.approx(a[0], rel=1e-12, abs=1e-15)
                for u, v in zip(a[1:], b[1:]):
                    np.testing.assert_allclose(v, u, rtol=1e-12, atol=1e-12 * max(1.0, np.max(np.abs(u))))
    assert touching > 50


def test_smoothing_error_is_below_r0_eps_as_for_planes():
    """d with the ring's smoothing (eps = 0.01) lies within r0 eps below the flat disk's d (eps -> 0; the
    flat disk's d is MuJoCo's own penetration depth, test_dyn_shapes_mujoco.py)."""
    from sim_bridge.dynamics.shape_contact import box_penetration, pole_penetration
    from arq_contracts.quat import quat_to_matrix

    box = Box(center_nwu_m=(0.0, 0.0, 0.0), size_m=(0.6, 0.8, 0.4), yaw_deg=20.0)
    pole = Pole(center_xy_m=(0.0, 0.0), radius_m=0.06, z_min_m=-1.0, z_max_m=0.3)
    W = make_robot(ARQ, walls=[box, pole])._W
    rng = np.random.default_rng(5)
    eps = ARQ.ring_eps
    n = 0
    for k in range(3000):
        q = rng.normal(size=4)
        z = quat_to_matrix(q / np.linalg.norm(q))[:, 2]
        if k % 2:
            c = rng.uniform(-1, 1, 3) * (0.3 + R0, 0.4 + R0, 0.2 + R0)
            fn, row = box_penetration, W[0]
        else:
            c = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(-0.3, 0.45)])
            fn, row = pole_penetration, W[1]
        exact = fn(*c, *z, R0, 1e-9, row)[0]
        smooth = fn(*c, *z, R0, eps, row)[0]
        if exact > 0.0 and (fn is box_penetration or exact < 0.04):
            n += 1
            assert exact - R0 * eps - 1e-9 <= smooth <= exact + 1e-9
    assert n > 400


@pytest.mark.parametrize("case", ["pole head-on", "pole tilted and spinning", "finite wall's vertical edge",
                                  "finite wall's top edge", "box corner", "pole top"])
def test_elastic_frictionless_bounces_conserve_energy(case):
    pole = Pole(center_xy_m=(0.5, 0.134), radius_m=0.05, z_max_m=3.0, z_min_m=-3.0, **ELASTIC)
    tilted = dict(q_wxyz=(0.98, 0.05, 0.1, 0.15), omega_flu_rad_s=(1.0, 2.0, 3.0))
    wall, start = {
        "pole head-on": (pole, dict(vel_nwu_m_s=(2.0, 0.0, 0.0))),
        "pole tilted and spinning": (pole, dict(pos_nwu_m=(0.0, 0.05, 0.0), vel_nwu_m_s=(2.0, 0.3, 0.2), **tilted)),
        # the panel's edge at y = 0, then its top edge at z = 0
        "finite wall's vertical edge": (FiniteWall(center_nwu_m=(0.6, 1.0, 0.0), normal_nwu=(1, 0, 0), width_m=2.0,
                                                   height_m=2.0, **ELASTIC), dict(vel_nwu_m_s=(2.0, 0.1, 0.0), **tilted)),
        "finite wall's top edge": (FiniteWall(center_nwu_m=(0.6, 0.0, -1.0), normal_nwu=(1, 0, 0), width_m=2.0,
                                              height_m=2.0, **ELASTIC),
                                   dict(pos_nwu_m=(0.0, 0.0, 0.02), vel_nwu_m_s=(2.0, 0.1, -0.1), **tilted)),
        "box corner": (Box(center_nwu_m=(0.8, 0.8, 0.3), size_m=(0.6, 0.6, 0.6), yaw_deg=45.0, **ELASTIC),
                       dict(pos_nwu_m=(0.0, 0.0, 0.5), vel_nwu_m_s=(2.0, 2.0, -0.3), **tilted)),
        "pole top": (Pole(center_xy_m=(0.0, 0.134), radius_m=0.05, z_max_m=0.0, z_min_m=-3.0, **ELASTIC),
                     dict(pos_nwu_m=(0.0, 0.0, 0.2), vel_nwu_m_s=(0.0, 0.0, -2.0), **tilted)),
    }[case]
    robot = make_robot(ARQ.with_(gravity_m_s2=0.0, b_l_N_s_m=0.0), walls=[wall], rtol=1e-10, atol=1e-12)
    s = robot.initial_state(**start)
    e0 = robot.energy_J(s)
    touched, v0 = 0, s.vel_nwu_m_s
    for _ in range(400):
        s = robot.step(s, np.zeros(4), 1e-3)
        touched += bool(robot.contacts(s))
    assert touched > 10
    assert np.linalg.norm(s.vel_nwu_m_s - v0) > 0.5  # it bounced
    # measured 2e-10 .. 8e-9 (1e-8 on the plane test's rocking robot)
    assert abs(robot.energy_J(s) - e0) / e0 < 1e-7


def test_a_level_cage_on_a_pole_is_the_tangent_plane_at_every_instant():
    """A level robot flies head-on into a pole in front of cage 1: the ring stays level (the impact only
    yaws it), and the pole's contact equals that of the plane tangent to the pole where the line from
    the ring's centre to the axis meets it, at every step of the impact."""
    pole = Pole(center_xy_m=(0.5, 0.134 + 0.03), radius_m=0.05, z_max_m=3.0, z_min_m=-3.0)
    robot = make_robot(ARQ.with_(gravity_m_s2=0.0), walls=[pole])
    axis = np.array([0.5, 0.164])
    s = robot.initial_state(pos_nwu_m=(0.2, 0.0, 0.0), vel_nwu_m_s=(2.0, 0.0, 0.0))
    compared = 0
    for _ in range(300):
        s = robot.step(s, np.zeros(4), 2e-4)
        for j in range(4):
            got = _contact(robot, s, j)
            if got[0] <= 0.0:
                continue
            c = s.pos_nwu_m + s.arm_length_m[j] * (s.R @ ARM_DIRS_FLU[j])
            u = axis - c[:2]
            n = np.array([u[0], u[1], 0.0]) / np.linalg.norm(u)
            tangent = make_robot(ARQ.with_(gravity_m_s2=0.0), walls=[Wall(tuple(n), float(n[:2] @ axis) - 0.05)])
            want = _contact(tangent, s, j)
            compared += 1
            assert got[0] == pytest.approx(want[0], rel=1e-12)
            for a, b in zip(got[1:], want[1:]):
                np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9)
    assert compared > 20
    assert abs(s.R[2, 2] - 1.0) < 1e-12  # still level


@pytest.mark.parametrize("params", [ARQ, QUAD])
def test_robot_resting_on_a_box_sinks_by_the_static_penetration(params):
    """On a box's top face the four cages share the weight: d = (m g / (4 k_c))^(1/n), as on a floor."""
    box = Box(center_nwu_m=(0.3, -0.2, 0.25), size_m=(1.5, 1.2, 0.5), yaw_deg=10.0, floor=True)
    robot = make_robot(params, walls=[box])
    d = (params.mass_kg * params.gravity_m_s2 / (4.0 * box.k_c_N_m)) ** (1.0 / box.exponent)
    s = robot.initial_state(pos_nwu_m=(0.4, -0.1, 0.5 - d), q_wxyz=(np.cos(0.3), 0.0, 0.0, np.sin(0.3)))
    vmax = 0.0
    for _ in range(1000):
        s = robot.step(s, np.zeros(4), 1e-3)
        vmax = max(vmax, np.linalg.norm(s.vel_nwu_m_s), np.linalg.norm(s.omega_flu_rad_s))
    assert vmax < 1e-8
    assert s.pos_nwu_m[2] == pytest.approx(0.5 - d, abs=1e-10)
    cs = robot.contacts(s)
    assert sorted(c.arm for c in cs) == [1, 2, 3, 4]
    for c in cs:
        assert c.penetration_m == pytest.approx(d, rel=1e-8)
    np.testing.assert_allclose(sum(c.force_nwu_N for c in cs), [0, 0, params.mass_kg * 9.81], atol=1e-6)


def _pressed_in(robot, pos, q, normal, depth_m, j=0):
    """pos moved along -normal (or +normal) until cage j+1 is depth_m into robot's wall (bisection on d)."""
    lo, hi = -0.3, 0.3  # shifts along the normal (into the wall: +)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        d = _contact(robot, robot.initial_state(pos_nwu_m=pos + mid * normal, q_wxyz=q), j)[0]
        lo, hi = (mid, hi) if d < depth_m else (lo, mid)
    return pos + 0.5 * (lo + hi) * normal


#: Attitudes: tilted 25 deg; rolled 40 deg (its cage's profile across a horizontal edge is round
#: enough: curvature radius r0 sin^2(40 deg) = 45 mm >> the 5 mm it is pressed in); level.
TILTED, ROLLED, LEVEL = np.array([0.97, 0.12, 0.2, 0.05]), np.array([0.94, 0.34, 0.09, 0.0]), np.array([1.0, 0, 0, 0])


@pytest.mark.parametrize("case, q, force_continuous", [
    ("vertical edge", TILTED, True), ("top edge", ROLLED, True), ("pole top", TILTED, True),
    # a flat cage across a horizontal edge: the shortest way out switches from sideways to up
    # (docs/model.md s.5): d stays continuous, the force turns at once
    ("top edge", LEVEL, False), ("top edge", TILTED, False)])
def test_penetration_and_force_are_continuous_across_face_edge_boundaries(case, q, force_continuous):
    """A cage slides across a border (face -> edge -> off the face, or the pole's side -> its top)
    pressed 5 mm in: d and the force have no jumps (their largest step shrinks with the path's step)."""
    q = q / np.linalg.norm(q)
    probe = make_robot(ARQ, walls=[])
    R = probe.initial_state(q_wxyz=q).R
    c_body = ARQ.arm_length_m * (R @ ARM_DIRS_FLU[0])  # cage 1's centre from the body origin
    if case == "vertical edge":  # panel face x = 0.5 for y < 0 (its edge at y = 0): slide along +y
        wall = FiniteWall(center_nwu_m=(0.5, -1.0, 0.0), normal_nwu=(1, 0, 0), width_m=2.0, height_m=2.0)
        start, normal, direction, span = np.array([0.3, -0.3, 0.0]), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), 0.5
    elif case == "top edge":  # face x = 0.5 below z = 0: slide up
        wall = FiniteWall(center_nwu_m=(0.5, 0.0, -1.0), normal_nwu=(1, 0, 0), width_m=2.0, height_m=2.0)
        start, normal, direction, span = np.array([0.3, 0.0, -0.3]), np.array([1.0, 0, 0]), np.array([0, 0, 1.0]), 0.45
    else:  # pole of radius 0.05 about the z axis, its top at z = 0: slide up past the top
        wall = Pole(center_xy_m=(0.0, 0.0), radius_m=0.05, z_max_m=0.0, z_min_m=-2.0)
        start, normal, direction, span = np.array([-0.3, 0.0, -0.3]), np.array([1.0, 0, 0]), np.array([0, 0, 1.0]), 0.45
    robot = make_robot(ARQ, walls=[wall])
    start = _pressed_in(robot, start - c_body, q, normal, 0.005)

    def sweep(n):
        cs = [_contact(robot, robot.initial_state(pos_nwu_m=start + direction * span * k / n, q_wxyz=q,
                                                  vel_nwu_m_s=(0.1, 0.05, 0.02)), 0) for k in range(n + 1)]
        # (negative values are only clearance bounds: the penetration is max(d, 0))
        return np.array([max(c[0], 0.0) for c in cs]), np.array([c[2] for c in cs])

    d1, f1 = sweep(1000)
    d4, f4 = sweep(4000)
    assert d4[0] == pytest.approx(0.005, abs=1e-9) and d4[-1] == 0.0  # pressed in at the start, clear at the end
    jump = lambda a: np.max(np.abs(np.diff(a, axis=0)))  # noqa: E731
    assert jump(d4) < 0.4 * jump(d1)  # a discontinuity would keep its size
    assert (jump(f4) < 0.4 * jump(f1)) == force_continuous


def test_pole_contact_never_pulls_and_friction_opposes_sliding():
    pole = Pole(center_xy_m=(0.0, 0.0), radius_m=0.05, z_max_m=3.0, z_min_m=-3.0, mu=0.8)
    robot = make_robot(QUAD, walls=[pole])
    # cage 1's centre 0.15 m from the axis (1 cm into the pole), the robot sliding up at 0.5 m/s
    c = QUAD.arm_length_m * ARM_DIRS_FLU[0]
    s = robot.initial_state(pos_nwu_m=np.array([-0.15, 0.0, 1.0]) - c, vel_nwu_m_s=(0.0, 0.0, 0.5))
    (con,) = robot.contacts(s)
    assert con.penetration_m == pytest.approx(0.01, abs=1e-12)
    f = con.force_nwu_N
    assert f[0] == pytest.approx(-con.normal_force_N, rel=1e-12)  # pushes away from the axis
    assert f[2] == pytest.approx(-0.8 * con.normal_force_N, rel=1e-3)  # friction against the slide
    # eq. 14's friction axis: world z on a vertical pole is tangent everywhere
    slide_y = robot.initial_state(pos_nwu_m=np.array([-0.15, 0.0, 1.0]) - c, vel_nwu_m_s=(0.0, 0.5, 0.5))
    (con,) = make_robot(QUAD, walls=[paper_friction(pole)]).contacts(slide_y)
    assert con.force_nwu_N[1] == 0.0 and con.force_nwu_N[2] < 0.0


def test_walls_in_reach_culls_shapes_without_changing_anything():
    walls = [Box(center_nwu_m=(1.0, 0.0, 0.5), size_m=(0.4, 0.4, 1.0)), Pole(center_xy_m=(-0.8, 0.5), radius_m=0.05,
                                                                         z_max_m=2.0),
             FiniteWall(center_nwu_m=(0.0, -1.0, 1.0), normal_nwu=(0, -1, 0), width_m=1.0, height_m=1.0)]
    robot = make_robot(ARQ, walls=walls)
    P, W = robot._P, robot._W
    rng = np.random.default_rng(4)
    u = np.full(4, ARQ.hover_thrust_per_motor_N)
    kept, touching = set(), 0
    for _ in range(2000):
        x = _random_state(robot, rng, rng.uniform([-1.5, -1.8, -0.3], [1.8, 1.2, 2.3])).x
        x[QUAT] *= 1.0 + rng.uniform(-0.15, 0.15)
        Wk = I.walls_in_reach(x, P, W, np.empty_like(W))
        kept.add(Wk.shape[0])
        assert np.array_equal(I.deriv(1, x, u, P, Wk), I.deriv(1, x, u, P, W))
        assert (max_penetration(x, P, Wk) > 0.0) == (max_penetration(x, P, W) > 0.0)
        touching += max_penetration(x, P, W) > 0.0
    assert {0, 1}.issubset(kept) and touching > 20


def test_the_disks_face_on_a_box_corner_is_conservative_too():
    """A tilted robot drops its cage's face onto a box's top corner: the shortest way out is along the
    disk's own normal, which turns with the robot; its gradient point is the box's corner projected onto
    the disk. Energy stays (elastic, frictionless), so that point is the right one."""
    from sim_bridge.dynamics.shape_contact import box_penetration

    box = Box(center_nwu_m=(0.35, 0.35, -0.3), size_m=(0.6, 0.6, 0.6), **ELASTIC)
    robot = make_robot(ARQ.with_(gravity_m_s2=0.0, b_l_N_s_m=0.0), walls=[box], rtol=1e-10, atol=1e-12)
    s = robot.initial_state(pos_nwu_m=(0.0, 0.0, 0.12), vel_nwu_m_s=(0.0, 0.0, -1.0), q_wxyz=(0.97, 0.15, -0.15, 0.0),
                            omega_flu_rad_s=(0.5, 0.3, 0.2))
    e0 = robot.energy_J(s)
    along_normal = 0
    for _ in range(400):
        s = robot.step(s, np.zeros(4), 1e-3)
        for j in range(4):
            c = s.pos_nwu_m + s.arm_length_m[j] * (s.R @ ARM_DIRS_FLU[j])
            d, n0, n1, n2, *_ = box_penetration(*c, *s.R[:, 2], R0, ARQ.ring_eps, robot._W[0])
            along_normal += d > 0.0 and abs(abs(np.dot((n0, n1, n2), s.R[:, 2])) - 1.0) < 1e-12
    assert along_normal >= 3
    assert abs(robot.energy_J(s) - e0) / e0 < 1e-7  # measured 1e-9

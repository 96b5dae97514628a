"""The simulator's own NWU/FLU -> NED/FRD conversion, pinned by vectors worked out by hand from
PX4's conventions (world NED, body FRD, heading from north towards east). Each direction is
checked against absolute values, so an identity (or a wrongly signed) implementation fails;
the rotation matrix below is the textbook one, not the code under test."""
import math

import numpy as np
import pytest

from sim_bridge import ned


def _R(q):
    """Rotation matrix of a unit quaternion (w, x, y, z), Hamilton convention: body -> world."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def test_world_vectors():
    # 1 m north, 2 m west, 3 m up is 1 m north, -2 m east, -3 m down
    assert ned.ned_from_nwu((1.0, 2.0, 3.0)) == (1.0, -2.0, -3.0)
    # 4 m north, 5 m east, 6 m down is 4 m north, -5 m west, -6 m up
    assert ned.nwu_from_ned((4.0, 5.0, 6.0)) == (4.0, -5.0, -6.0)
    # climbing at 1 m/s is a negative NED vz
    assert ned.ned_from_nwu((0.0, 0.0, 1.0))[2] == -1.0


def test_body_vectors():
    assert ned.frd_from_flu((1.0, 2.0, 3.0)) == (1.0, -2.0, -3.0)
    # an accelerometer at rest measures the specific force up: PX4 reports z = -g in FRD
    assert ned.frd_from_flu((0.0, 0.0, 9.81)) == (0.0, 0.0, -9.81)
    # a clockwise turn seen from above is +yaw rate about FRD z (down), -yaw rate about FLU z (up)
    assert ned.flu_from_frd((0.0, 0.0, 0.5)) == (0.0, 0.0, -0.5)
    assert ned.flu_from_frd((0.1, 0.2, 0.0)) == (0.1, -0.2, 0.0)


def test_headings():
    # facing west is +90 deg about up (NWU) and -90 deg, i.e. 270 deg, from north towards east (NED)
    h = ned.heading_ned_from_nwu(math.pi / 2)
    assert h == -math.pi / 2 and math.degrees(h) % 360 == 270
    # facing east in NED (+90 deg) is -90 deg about up
    assert ned.heading_nwu_from_ned(math.pi / 2) == -math.pi / 2


def test_quaternion_of_a_yaw_towards_west():
    s = math.sin(math.pi / 4)
    q_ned = ned.q_ned_frd_from_nwu_flu((s, 0.0, 0.0, s))  # +90 deg about up: nose west
    assert q_ned == pytest.approx((s, 0.0, 0.0, -s))
    assert _R(q_ned) @ [1, 0, 0] == pytest.approx([0.0, -1.0, 0.0])  # the nose points west = -east
    w, x, y, z = q_ned
    assert math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)) == pytest.approx(-math.pi / 2)


def test_quaternion_of_a_nose_up_pitch():
    th = math.radians(20)
    # FLU: nose up is a negative rotation about the left axis (+ would tip the nose down)
    q_flu = (math.cos(th / 2), 0.0, -math.sin(th / 2), 0.0)
    assert _R(q_flu) @ [1, 0, 0] == pytest.approx([math.cos(th), 0.0, math.sin(th)])  # nose up in NWU
    q_frd = ned.q_ned_frd_from_nwu_flu(q_flu)
    # FRD: nose up is a positive rotation about the right axis, PX4's positive pitch
    assert q_frd == pytest.approx((math.cos(th / 2), 0.0, math.sin(th / 2), 0.0))
    assert _R(q_frd) @ [1, 0, 0] == pytest.approx([math.cos(th), 0.0, -math.sin(th)])  # up = -down
    w, x, y, z = q_frd
    assert math.asin(2 * (w * y - z * x)) == pytest.approx(th)
    assert ned.q_nwu_flu_from_ned_frd(q_frd) == pytest.approx(q_flu)


def test_quaternion_of_a_30_degree_roll():
    h = math.radians(15)
    # right wing down: +30 deg about the forward axis in FRD; in FLU the left wing goes up, also +30 deg
    q_frd = ned.q_ned_frd_from_nwu_flu((math.cos(h), math.sin(h), 0.0, 0.0))
    assert q_frd == pytest.approx((math.cos(h), math.sin(h), 0.0, 0.0))
    right_wing_ned = _R(q_frd) @ [0, 1, 0]
    assert right_wing_ned == pytest.approx([0.0, math.cos(math.radians(30)), 0.5])  # +z NED: below the horizon
    assert ned.q_nwu_flu_from_ned_frd((0.5, 0.5, 0.5, 0.5)) == (0.5, 0.5, -0.5, -0.5)


def test_conversions_agree_with_rotating_the_vectors():
    # R_ned_frd v_frd must be the NED form of R_nwu_flu v_flu, for an attitude with all three angles
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        v_flu = rng.normal(size=3)
        lhs = ned.ned_from_nwu(_R(q) @ v_flu)
        rhs = _R(ned.q_ned_frd_from_nwu_flu(q)) @ np.array(ned.frd_from_flu(v_flu))
        assert lhs == pytest.approx(rhs)

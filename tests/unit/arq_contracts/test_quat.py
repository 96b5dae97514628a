"""arq_contracts.quat against an independent oracle (scipy's Rotation), and its numba compilation
(sim_bridge._jit_quat) against the interpreted functions, bit for bit.

scipy stores quaternions x, y, z, w (scalar last) and, like us, as the active rotation body -> world:
Rotation.from_quat([x, y, z, w]).apply(v) = R(q) v. Its Euler "ZYX" (intrinsic, capitals) returns
(yaw, pitch, roll).
"""
import math

import numpy as np
import pytest
from numba import njit
from scipy.spatial.transform import Rotation

from arq_contracts import quat as Q
from sim_bridge import _jit_quat as JQ

RNG_SEED = 20261216


def xyzw(q_wxyz):
    return [q_wxyz[1], q_wxyz[2], q_wxyz[3], q_wxyz[0]]


def wxyz(q_xyzw):
    return (float(q_xyzw[3]), float(q_xyzw[0]), float(q_xyzw[1]), float(q_xyzw[2]))


def scipy_of(q_wxyz):
    return Rotation.from_quat(xyzw(q_wxyz))


def same_rotation(a, b, atol=1e-12):
    """q and -q are the same rotation."""
    a, b = np.asarray(a), np.asarray(b)
    return np.allclose(a, b, atol=atol) or np.allclose(a, -b, atol=atol)


@pytest.fixture(scope="module")
def samples():
    rng = np.random.default_rng(RNG_SEED)
    qs = [tuple(float(c) for c in q / np.linalg.norm(q)) for q in rng.standard_normal((300, 4))]
    qs += [(1.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), (math.sqrt(0.5), 0.0, math.sqrt(0.5), 0.0)]
    vs = [tuple(float(c) for c in v) for v in rng.normal(0.0, 3.0, (len(qs), 3))]
    return qs, vs


def test_known_vectors():
    s = math.sqrt(0.5)
    yaw90 = (s, 0.0, 0.0, s)  # +90 deg about world z: body x (forward) points along world y
    assert Q.qrotate(yaw90, (1.0, 0.0, 0.0)) == pytest.approx((0.0, 1.0, 0.0), abs=1e-15)
    assert Q.qrotate_inv(yaw90, (0.0, 1.0, 0.0)) == pytest.approx((1.0, 0.0, 0.0), abs=1e-15)
    assert Q.yaw_of(yaw90) == pytest.approx(math.pi / 2)
    assert Q.qmul(yaw90, yaw90) == pytest.approx((0.0, 0.0, 0.0, 1.0), abs=1e-15)  # 180 deg about z
    assert Q.quat_to_matrix(yaw90) == pytest.approx(np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]]), abs=1e-15)
    pitch = (math.cos(0.3), 0.0, math.sin(0.3), 0.0)  # 0.6 rad about body y
    assert Q.pitch_of(pitch) == pytest.approx(0.6) and Q.tilt_of(pitch) == pytest.approx(0.6)
    assert Q.dcm_z(pitch) == pytest.approx((math.sin(0.6), 0.0, math.cos(0.6)))
    assert Q.q_from_euler(0.0, 0.0, math.pi / 2) == pytest.approx(yaw90)
    assert Q.qnormalize((0.0, 0.0, 0.0, 0.0)) == (1.0, 0.0, 0.0, 0.0)
    assert Q.qcanonical((-0.5, 0.5, -0.5, 0.5)) == (0.5, -0.5, 0.5, -0.5)
    assert Q.quat_derivative((1.0, 0.0, 0.0, 0.0), (0.2, -0.4, 0.6)) == (0.0, 0.1, -0.2, 0.3)


def test_rotation_and_matrix_match_scipy(samples):
    for q, v in zip(*samples):
        R = scipy_of(q).as_matrix()
        assert np.allclose(Q.quat_to_matrix(q), R, atol=1e-14)
        assert np.allclose(Q.qrotate(q, v), R @ v, atol=1e-13)
        assert np.allclose(Q.qrotate_inv(q, v), R.T @ v, atol=1e-13)
        assert np.allclose(Q.dcm_z(q), R[:, 2], atol=1e-14)


def test_scale_gives_the_rotation_of_a_non_unit_quaternion(samples):
    for q in samples[0][:50]:
        k = 0.7 + 0.6 * abs(q[1])
        qk = tuple(k * c for c in q)
        assert np.allclose(Q.quat_to_matrix(qk, Q.rotation_scale(qk)), scipy_of(q).as_matrix(), atol=1e-14)
        assert Q.yaw_of(qk, Q.rotation_scale(qk)) == pytest.approx(Q.yaw_of(q), abs=1e-12)
    assert Q.rotation_scale((0.0, 0.0, 0.0, 0.0)) == 0.0


def test_product_conjugate_and_normalization_match_scipy(samples):
    qs, _ = samples
    for a, b in zip(qs, qs[1:]):
        ref = wxyz((scipy_of(a) * scipy_of(b)).as_quat())  # scipy: (a * b).apply(v) = a.apply(b.apply(v))
        assert same_rotation(Q.qmul(a, b), ref)
        assert same_rotation(Q.qconj(a), wxyz(scipy_of(a).inv().as_quat()))
        big = tuple(3.0 * c for c in a)
        assert np.allclose(Q.qnormalize(big), a, atol=1e-15)
        c = Q.qcanonical(a)
        assert c[0] >= 0.0 and same_rotation(c, a, atol=0.0)


def test_matrix_to_quaternion_matches_scipy(samples):
    for q, _ in zip(*samples):
        R = scipy_of(q).as_matrix()
        ref = wxyz(Rotation.from_matrix(R).as_quat())
        got = Q.quat_from_matrix(R)
        assert got[0] >= 0.0 and same_rotation(got, ref, atol=1e-12)
        assert Q.quat_from_matrix(R.tolist()) == got  # rows as nested sequences


@pytest.mark.filterwarnings("ignore:Gimbal lock")
def test_euler_angles_match_scipy_zyx(samples):
    for q, _ in zip(*samples):
        yaw, pitch, roll = scipy_of(q).as_euler("ZYX")
        r, p, y = Q.euler_of(q)
        assert p == pytest.approx(pitch, abs=1e-9) and Q.pitch_of(q) == pytest.approx(pitch, abs=1e-9)
        if abs(math.cos(pitch)) > 1e-3:  # roll and yaw are undefined at gimbal lock
            assert math.cos(r - roll) == pytest.approx(1.0, abs=1e-12)
            assert math.cos(y - yaw) == pytest.approx(1.0, abs=1e-12)
            assert math.cos(Q.yaw_of(q) - yaw) == pytest.approx(1.0, abs=1e-12)
        back = Q.q_from_euler(roll, pitch, yaw)
        assert same_rotation(back, q, atol=1e-9)
        z_b = scipy_of(q).as_matrix()[:, 2]
        assert Q.tilt_of(q) == pytest.approx(math.acos(np.clip(z_b[2], -1.0, 1.0)), abs=1e-7)


def test_two_vectors_is_the_shortest_rotation(samples):
    _, vs = samples
    units = [tuple(float(c) for c in np.asarray(v) / np.linalg.norm(v)) for v in vs]
    pairs = list(zip(units, units[1:])) + [(u, tuple(-c for c in u)) for u in units[:20]] + [((1.0, 0.0, 0.0), (-1.0, 0.0, 0.0))]
    for src, dst in pairs:
        q = Q.q_from_two_vectors(src, dst)
        rot = scipy_of(q)
        assert np.allclose(rot.apply(src), dst, atol=1e-7)
        # shortest: the rotation angle is the angle between the vectors
        angle = math.acos(max(-1.0, min(1.0, float(np.dot(src, dst)))))
        assert rot.magnitude() == pytest.approx(angle, abs=1e-6)


def test_angular_velocity_derivative_matches_scipy(samples):
    for q, w in zip(*samples):
        dt = 1e-5  # central difference of q(t) = q(0) * exp(omega_body t): body-frame rate, applied on the right
        ends = []
        for sign in (1.0, -1.0):
            e = np.asarray(wxyz((scipy_of(q) * Rotation.from_rotvec(np.asarray(w) * sign * dt)).as_quat()))
            ends.append(e if np.dot(e, q) > 0 else -e)
        assert np.allclose(np.asarray(Q.quat_derivative(q, w)), (ends[0] - ends[1]) / (2 * dt), atol=1e-7)


# --- compiled (numba) == interpreted, bit for bit ---------------------------------------------------
@njit
def _all_compiled(q, p, v, src, dst, R, angles):
    qk = (2.0 * q[0], 2.0 * q[1], 2.0 * q[2], 2.0 * q[3])
    return (JQ.qmul(q, p), JQ.qconj(q), JQ.qnormalize(qk), JQ.qcanonical(q), JQ.qrotate(q, v), JQ.qrotate_inv(q, v),
            JQ.rotation_scale(qk), JQ.quat_to_matrix(q), JQ.quat_to_matrix(qk, JQ.rotation_scale(qk)),
            JQ.quat_from_matrix(R), JQ.dcm_z(q), JQ.q_from_two_vectors(src, dst),
            JQ.q_from_euler(angles[0], angles[1], angles[2]), JQ.euler_of(q), JQ.yaw_of(q), JQ.pitch_of(q), JQ.tilt_of(q),
            JQ.quat_derivative(q, v))


def _all_interpreted(q, p, v, src, dst, R, angles):
    qk = (2.0 * q[0], 2.0 * q[1], 2.0 * q[2], 2.0 * q[3])
    return (Q.qmul(q, p), Q.qconj(q), Q.qnormalize(qk), Q.qcanonical(q), Q.qrotate(q, v), Q.qrotate_inv(q, v),
            Q.rotation_scale(qk), Q.quat_to_matrix(q), Q.quat_to_matrix(qk, Q.rotation_scale(qk)),
            Q.quat_from_matrix(R), Q.dcm_z(q), Q.q_from_two_vectors(src, dst),
            Q.q_from_euler(angles[0], angles[1], angles[2]), Q.euler_of(q), Q.yaw_of(q), Q.pitch_of(q), Q.tilt_of(q),
            Q.quat_derivative(q, v))


def test_compiled_equals_interpreted_bit_for_bit(samples):
    qs, vs = samples
    rng = np.random.default_rng(RNG_SEED + 1)
    assert set(JQ.__all__) == set(Q.__all__)
    for i, (q, v) in enumerate(zip(qs, vs)):
        p = qs[i - 1]
        n = np.linalg.norm(v)
        src = tuple(float(c) for c in np.asarray(v) / n)
        dst = tuple(-c for c in src) if i % 5 == 0 else tuple(float(c) for c in np.asarray(vs[i - 1]) / np.linalg.norm(vs[i - 1]))
        R = Q.quat_to_matrix(q)
        angles = tuple(float(a) for a in rng.uniform(-3.0, 3.0, 3))
        got = _all_compiled(q, p, v, src, dst, R, angles)
        ref = _all_interpreted(q, p, v, src, dst, R, angles)
        for g, r in zip(got, ref):
            assert np.array_equal(np.asarray(g), np.asarray(r)), (i, g, r)


def test_shared_module_needs_no_numba():
    import subprocess
    import sys
    code = ("import sys; import arq_contracts.quat as q; q.qrotate((1.0, 0.0, 0.0, 0.0), (1.0, 2.0, 3.0)); "
            "assert 'numba' not in sys.modules, sorted(m for m in sys.modules if 'numba' in m)")
    subprocess.run([sys.executable, "-c", code], check=True)

"""companion.rotation against scipy's Rotation (w-first here, x-first in scipy)."""
import math

import numpy as np
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from companion.rotation import (cross3, matrix_to_quat, pitch_of, quat_rotate, quat_rotate_inv, quat_to_matrix,
                                tilt_of, unit3, yaw_of)

quats = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda q: np.linalg.norm(q) > 0.1)
vecs = st.lists(st.floats(-10, 10), min_size=3, max_size=3)


def unit_wxyz(q):
    q = np.asarray(q, float) / np.linalg.norm(q)
    return tuple(float(c) for c in q)


def scipy_of(q_wxyz):
    w, x, y, z = q_wxyz
    return Rotation.from_quat([x, y, z, w])


@given(quats)
@settings(max_examples=200, deadline=None)
def test_matrix_to_quat_matches_scipy(q):
    R = Rotation.from_quat(q).as_matrix()
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    ref = np.array([w, x, y, z]) * (1 if w >= 0 else -1)
    got = np.array(matrix_to_quat(R))
    assert np.allclose(got, ref, atol=1e-9) or (abs(ref[0]) < 1e-9 and np.allclose(got, -ref, atol=1e-9))
    assert np.allclose(quat_to_matrix(got), R, atol=1e-9)


@given(quats)
@settings(max_examples=100, deadline=None)
def test_quat_to_matrix_matches_scipy_and_normalizes(q):
    # not normalized on purpose: quat_to_matrix divides by |q|^2
    assert np.allclose(quat_to_matrix(tuple(q)), scipy_of(unit_wxyz(q)).as_matrix(), atol=1e-12)


@given(quats, vecs)
@settings(max_examples=100, deadline=None)
def test_rotate_and_inverse(q, v):
    q = unit_wxyz(q)
    R = scipy_of(q).as_matrix()
    assert np.allclose(quat_rotate(q, v), R @ v, atol=1e-9)
    assert np.allclose(quat_rotate_inv(q, v), R.T @ v, atol=1e-9)
    assert np.allclose(quat_rotate_inv(q, quat_rotate(q, v)), v, atol=1e-9)


@given(quats)
@settings(max_examples=100, deadline=None)
def test_yaw_pitch_tilt_match_zyx_euler_and_body_z(q):
    q = unit_wxyz(q)
    yaw, pitch, _roll = scipy_of(q).as_euler("ZYX")
    if abs(math.cos(pitch)) > 1e-3:  # yaw is undefined at gimbal lock
        assert math.isclose(math.cos(yaw_of(q) - yaw), 1.0, abs_tol=1e-9)
    assert math.isclose(pitch_of(q), pitch, abs_tol=1e-6)
    z_b = scipy_of(q).as_matrix()[:, 2]
    assert math.isclose(tilt_of(q), math.acos(np.clip(z_b[2], -1, 1)), abs_tol=1e-6)


def test_named_attitudes():
    s = math.sqrt(0.5)
    assert math.isclose(yaw_of((s, 0, 0, s)), math.pi / 2)  # nose to the west (+y NWU)
    assert math.isclose(pitch_of((math.cos(0.3), 0, math.sin(0.3), 0)), 0.6)  # about +y FLU: nose down
    assert math.isclose(tilt_of((s, s, 0, 0)), math.pi / 2)  # on its side
    assert np.allclose(quat_rotate((s, 0, 0, s), (1, 0, 0)), (0, 1, 0), atol=1e-15)


@given(vecs, vecs)
@settings(max_examples=50, deadline=None)
def test_cross3_matches_numpy(a, b):
    assert np.allclose(cross3(a, b), np.cross(a, b), rtol=1e-12, atol=1e-12)


@given(vecs)
@settings(max_examples=50, deadline=None)
def test_unit3(v):
    u = unit3(v)
    if np.linalg.norm(v) < 1e-12:
        assert u is None
    else:
        assert np.allclose(u, np.asarray(v) / np.linalg.norm(v), atol=1e-12) and math.isclose(np.linalg.norm(u), 1.0)


def test_unit3_of_zero_is_none():
    assert unit3((0.0, 0.0, 0.0)) is None and unit3((1e-13, 0.0, 0.0)) is None

"""Round-trips and known values for every NWU/FLU <-> NED/FRD conversion."""
import numpy as np
from hypothesis import given, strategies as st

from companion.mavlink import frames

finite = st.floats(-1e3, 1e3, allow_nan=False)
vec = st.tuples(finite, finite, finite)


def _quat_to_R(q):
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


@given(vec)
def test_vectors_round_trip(v):
    assert np.allclose(frames.ned_to_nwu(frames.nwu_to_ned(v)), v)
    assert np.allclose(frames.frd_to_flu(frames.flu_to_frd(v)), v)


def test_known_vectors():
    # 1 m up in NWU is -1 m (down) in NED; 1 m west is -1 m east.
    assert np.allclose(frames.nwu_to_ned([0, 1, 1]), [0, -1, -1])
    assert np.allclose(frames.flu_to_frd([1, 1, 1]), [1, -1, -1])


@given(st.tuples(finite, finite, finite, finite).filter(lambda q: np.linalg.norm(q) > 1e-3), vec)
def test_quaternion_conversion_is_consistent_with_vectors(q, v_body):
    q = np.asarray(q) / np.linalg.norm(q)
    q_ned = frames.q_nwu_flu_to_ned_frd(q)
    # Rotating a body vector then converting must equal converting then rotating.
    lhs = frames.nwu_to_ned(_quat_to_R(q) @ np.asarray(v_body))
    rhs = _quat_to_R(q_ned) @ frames.flu_to_frd(v_body)
    assert np.allclose(lhs, rhs, atol=1e-9 * (1 + np.linalg.norm(v_body)))
    assert np.allclose(frames.q_ned_frd_to_nwu_flu(q_ned), q)


def test_yaw():
    # Facing west is +90 deg in NWU and -90 deg (i.e. 270) in NED.
    assert frames.yaw_nwu_to_ned(np.pi / 2) == -np.pi / 2
    assert frames.yaw_ned_to_nwu(frames.yaw_nwu_to_ned(0.3)) == 0.3


@given(vec, st.tuples(finite, finite, finite, finite))
def test_sequence_and_array_inputs_give_the_same_arrays(v, q):
    # tuples/lists take an element-wise path, arrays the broadcasting one: same type, same bits
    for f in (frames.nwu_to_ned, frames.ned_to_nwu, frames.flu_to_frd, frames.frd_to_flu):
        ref = np.asarray(v, dtype=float) * np.array([1.0, -1.0, -1.0])
        for x in (v, list(v), np.asarray(v)):
            got = f(x)
            assert isinstance(got, np.ndarray) and got.dtype == float and np.array_equal(got, ref)
    for f in (frames.q_nwu_flu_to_ned_frd, frames.q_ned_frd_to_nwu_flu):
        ref = np.asarray(q, dtype=float) * np.array([1.0, 1.0, -1.0, -1.0])
        for x in (q, list(q), np.asarray(q)):
            got = f(x)
            assert isinstance(got, np.ndarray) and got.dtype == float and np.array_equal(got, ref)


@given(vec, st.tuples(finite, finite, finite, finite))
def test_tuple_variants_are_the_array_conversions(v, q):
    pairs = ((frames.ned_to_nwu_tuple, frames.ned_to_nwu), (frames.frd_to_flu_tuple, frames.frd_to_flu),
             (frames.q_ned_frd_to_nwu_flu_tuple, frames.q_ned_frd_to_nwu_flu))
    for fast, ref in pairs:
        x = q if fast is frames.q_ned_frd_to_nwu_flu_tuple else v
        got = fast(x)
        assert type(got) is tuple and all(type(c) is float for c in got)
        assert np.array_equal(np.array(got), ref(x)) and np.array_equal(np.signbit(got), np.signbit(ref(x)))


def test_batches_of_vectors_still_broadcast():
    assert np.array_equal(frames.nwu_to_ned(np.ones((2, 3))), [[1, -1, -1], [1, -1, -1]])


# Absolute values for every direction (the round trips above would also pass an identity), worked
# out by hand from PX4's conventions: world NED, body FRD, heading from north towards east.
def test_each_direction_against_hand_made_vectors():
    # 1 m north, 2 m west, 3 m up <-> 1 m north, -2 m east, -3 m down
    assert np.array_equal(frames.nwu_to_ned((1.0, 2.0, 3.0)), [1.0, -2.0, -3.0])
    assert np.array_equal(frames.ned_to_nwu((4.0, 5.0, 6.0)), [4.0, -5.0, -6.0])
    # at rest PX4's accelerometer reads z = -g (FRD); the companion's FLU sample must read +g
    assert np.array_equal(frames.frd_to_flu((0.0, 0.0, -9.81)), [0.0, 0.0, 9.81])
    assert np.array_equal(frames.flu_to_frd((0.1, 0.2, 0.3)), [0.1, -0.2, -0.3])
    # facing east in NED (+90 deg) is -90 deg about up
    assert frames.yaw_ned_to_nwu(np.pi / 2) == -np.pi / 2


def test_quaternions_against_hand_made_attitudes():
    s = np.sin(np.pi / 4)
    # nose west: +90 deg about up (NWU) is -90 deg about down (NED); the nose is at -east
    q_ned = frames.q_nwu_flu_to_ned_frd((s, 0.0, 0.0, s))
    assert np.allclose(q_ned, [s, 0.0, 0.0, -s])
    assert np.allclose(_quat_to_R(q_ned) @ [1, 0, 0], [0.0, -1.0, 0.0])
    # nose up 20 deg: +20 deg about FRD's right axis (PX4's positive pitch) is -20 deg about FLU's left axis
    th = np.radians(20)
    q_flu = frames.q_ned_frd_to_nwu_flu((np.cos(th / 2), 0.0, np.sin(th / 2), 0.0))
    assert np.allclose(q_flu, [np.cos(th / 2), 0.0, -np.sin(th / 2), 0.0])
    assert np.allclose(_quat_to_R(q_flu) @ [1, 0, 0], [np.cos(th), 0.0, np.sin(th)])  # nose above the horizon
    # a 30 deg roll, right wing down, is +30 deg about forward in both frames: x is kept, not flipped
    h = np.radians(15)
    assert np.allclose(frames.q_ned_frd_to_nwu_flu((np.cos(h), np.sin(h), 0.0, 0.0)), [np.cos(h), np.sin(h), 0.0, 0.0])
    assert np.allclose(frames.q_nwu_flu_to_ned_frd((0.5, 0.5, 0.5, 0.5)), [0.5, 0.5, -0.5, -0.5])

"""The emulated PX4's inner loop (mixer, rate PID, attitude law) against facts from outside its own code.

test_kernels.py pins the compiled kernels to their Python formulation; a mistake shared by both would
pass there. Here the oracles are independent: the mixer against the airframe's geometry (rotor j at
l_j e_j, arq_contracts.ARM_DIRS_FLU and the robot's params) and the simulator's rigid-body physics;
the rate PID against the defining responses of a PID; the attitude law against rotations built with
scipy's Rotation instead of our quaternion code. Each test's docstring names the fact it checks.
"""
import math
from functools import lru_cache

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from arq_contracts.types import ARM_DIRS_FLU, GRAVITY_M_S2
from sim_bridge.autopilot import Airframe
from sim_bridge.autopilot.attitude import AttitudeControl, AttitudeGains, RateControl, RateGains
from sim_bridge.autopilot.mixer import Mixer
from sim_bridge.dynamics import ARQ, QUAD, make_robot
from sim_bridge.dynamics.state import OMEGA, VEL


# ---- mixer ---------------------------------------------------------------------------------------
def _mixer(params):
    af = Airframe.from_params(params)
    return Mixer(af.c_tau_m, af.max_thrust_per_motor_N, af.arm_length_m)


@lru_cache(maxsize=None)
def _yaw_torque_per_N(params):
    """Body z torque [N m] per newton on each rotor, read from the simulator's rigid-body physics."""
    robot = make_robot(params.with_(gravity_m_s2=0.0), rigid=True)
    s = robot.initial_state()
    return np.array([(params.inertia_kg_m2 @ robot.derivative(s, np.eye(4)[j])[OMEGA])[2] for j in range(4)])


def _wrench(params, arm_lengths_m, f):
    """(collective [N], tau_x, tau_y, tau_z [N m]) of rotor thrusts f: rotor j at l_j e_j pushes (0, 0, f_j)
    in body FLU; its drag reaction about z as the physics has it."""
    tau = sum(np.cross(arm_lengths_m[j] * ARM_DIRS_FLU[j], [0.0, 0.0, f[j]]) for j in range(4))
    return np.array([sum(f), tau[0], tau[1], _yaw_torque_per_N(params) @ np.asarray(f)])


@pytest.mark.parametrize("params", [ARQ, QUAD], ids=lambda p: p.name)
def test_unsaturated_mix_gives_the_requested_thrust_and_torque_in_the_simulated_airframe(params):
    """Rotor thrusts from the mixer, applied to the simulator's rigid body at rest, give the requested
    collective (m (a_z + g)) and body torque (I dot-omega), with every rotor inside [0, f_max]."""
    mixer = _mixer(params)
    robot = make_robot(params, rigid=True)
    s = robot.initial_state()
    m, g, fmax = params.mass_kg, GRAVITY_M_S2, params.max_thrust_per_motor_N
    rng = np.random.default_rng(5)
    for _ in range(200):
        thrust = float(rng.uniform(0.8, 1.2)) * m * g
        torque = rng.uniform(-1.0, 1.0, 3) * [0.2, 0.2, 0.03]
        f, sat = mixer.mix(thrust, tuple(torque.tolist()))
        assert not sat and all(0.0 <= fi <= fmax for fi in f)
        dx = robot.derivative(s, f)
        assert m * (dx[VEL][2] + g) == pytest.approx(thrust, rel=1e-12)
        np.testing.assert_allclose(params.inertia_kg_m2 @ dx[OMEGA], torque, rtol=0, atol=1e-12)


def test_mix_with_measured_arm_lengths_reproduces_the_wrench_of_the_compressed_geometry():
    """Eq. 10: with arm lengths l_j the rotor thrusts give the requested wrench about rotors at l_j e_j."""
    mixer = _mixer(ARQ)
    rng = np.random.default_rng(6)
    for _ in range(50):
        lengths = rng.uniform(0.15, 0.19, 4)
        mixer.set_arm_lengths(lengths)
        want = np.array([float(rng.uniform(10.0, 18.0)), *(rng.uniform(-1.0, 1.0, 3) * [0.15, 0.15, 0.02])])
        f, sat = mixer.mix(want[0], tuple(want[1:].tolist()))
        assert not sat
        np.testing.assert_allclose(_wrench(ARQ, lengths, f), want, rtol=0, atol=1e-12)


def test_saturated_flag_is_raised_exactly_when_the_wrench_cannot_be_delivered_and_motors_stay_in_range():
    """Whatever is asked (negative or excessive thrust, any torque), every rotor stays in [0, f_max], and
    the mixer reports saturation exactly when the delivered wrench differs from the requested one."""
    mixer = _mixer(ARQ)
    fmax = ARQ.max_thrust_per_motor_N
    L = [ARQ.arm_length_m] * 4
    rng = np.random.default_rng(7)
    counts = [0, 0]
    for _ in range(3000):
        want = np.array([float(rng.uniform(-2.0, 26.0)), *rng.normal(0.0, [0.6, 0.6, 0.08])])
        f, sat = mixer.mix(want[0], tuple(want[1:].tolist()))
        assert all(0.0 <= fi <= fmax for fi in f)
        delivered = np.max(np.abs(_wrench(ARQ, L, f) - want)) < 1e-9
        assert delivered != sat, (want, f, sat)
        counts[sat] += 1
    assert min(counts) > 300  # both cases exercised


def test_yaw_gives_way_first():
    """Yaw is allocated last: a yaw demand that does not fit is cut (same sign, smaller, one rotor at a
    limit) while the collective and the roll/pitch torques are delivered exactly."""
    mixer = _mixer(ARQ)
    fmax = ARQ.max_thrust_per_motor_N
    thrust, torque = 0.5 * 4 * fmax, (0.3, -0.2, 0.4)
    f, sat = mixer.mix(thrust, torque)
    w = _wrench(ARQ, [ARQ.arm_length_m] * 4, f)
    assert sat
    np.testing.assert_allclose(w[:3], [thrust, 0.3, -0.2], rtol=0, atol=1e-12)
    assert 0.0 < w[3] < 0.4
    assert min(f) == pytest.approx(0.0, abs=1e-12) or max(f) == pytest.approx(fmax, abs=1e-12)


@pytest.mark.parametrize("thrust_frac, bound", [(0.97, "max"), (0.01, "min")])
def test_collective_gives_way_to_roll_and_pitch(thrust_frac, bound):
    """Roll/pitch that fit within the motor range but not on top of the collective shift the collective
    (down near full thrust, up near zero) so the torques are delivered exactly; the extreme rotor sits
    at the limit."""
    mixer = _mixer(ARQ)
    fmax = ARQ.max_thrust_per_motor_N
    thrust, torque = thrust_frac * 4 * fmax, (0.4, 0.25, 0.0)
    f, sat = mixer.mix(thrust, torque)
    w = _wrench(ARQ, [ARQ.arm_length_m] * 4, f)
    assert sat
    np.testing.assert_allclose(w[1:], torque, rtol=0, atol=1e-12)
    if bound == "max":
        assert w[0] < thrust and max(f) == pytest.approx(fmax, abs=1e-12)
    else:
        assert w[0] > thrust and min(f) == pytest.approx(0.0, abs=1e-12)


def test_roll_pitch_beyond_the_motor_range_keep_their_direction_over_the_full_range():
    """Roll/pitch torques that alone exceed the motor range are scaled down in magnitude, not direction:
    the delivered torque is parallel to the requested one and the rotors span exactly [0, f_max]."""
    mixer = _mixer(ARQ)
    fmax = ARQ.max_thrust_per_motor_N
    f, sat = mixer.mix(0.5 * 4 * fmax, (5.0, 3.0, 0.0))
    w = _wrench(ARQ, [ARQ.arm_length_m] * 4, f)
    assert sat
    assert w[1] / w[2] == pytest.approx(5.0 / 3.0, rel=1e-12) and w[1] > 0.0
    assert min(f) == pytest.approx(0.0, abs=1e-12) and max(f) == pytest.approx(fmax, abs=1e-12)


# ---- rate PID ------------------------------------------------------------------------------------
RATE_SP, RATE = (0.5, -0.3, 0.2), (0.1, 0.1, -0.1)


def test_rate_pid_first_output_is_the_proportional_gain_times_the_error():
    """A rate error step on a fresh controller: output = P * e (no integral yet, no derivative without
    a previous sample)."""
    g = RateGains()
    out = RateControl(g).update(RATE_SP, RATE, 0.002, False, False)
    e = np.subtract(RATE_SP, RATE)
    np.testing.assert_allclose(out, np.multiply(g.p, e), rtol=1e-15, atol=0)


def test_rate_pid_integral_accumulates_ki_e_dt_and_adds_to_the_output():
    """A constant small error e: after n steps of dt the integral is n * I * e * dt (PX4's i_factor
    1 - (e / 400 deg/s)^2 is above 1 - 1e-7 here), and the next output is P * e + that integral."""
    g = RateGains()
    ctl = RateControl(g)
    e = np.array([1e-3, -2e-3, 1.5e-3])
    rate = (0.2, -0.1, 0.3)
    sp = tuple((np.array(rate) + e).tolist())
    dt, n = 0.002, 100
    for _ in range(n):
        ctl.update(sp, rate, dt, False, False)
    expected = n * np.multiply(g.i, e) * dt
    np.testing.assert_allclose(ctl.integral, expected, rtol=1e-6)
    out = ctl.update(sp, rate, dt, False, False)
    np.testing.assert_allclose(out, np.multiply(g.p, e) + expected, rtol=1e-6)


def test_rate_pid_integral_slows_for_large_errors_freezes_on_ground_or_saturation_and_is_limited():
    """PX4 mc_rate_control: i_factor = 1 - (e / 400 deg/s)^2 (3/4 at 200 deg/s); no integration when
    landed or when the mixer saturated; |integral| <= MC_*R_INT_LIM."""
    g = RateGains()
    e = math.radians(200.0)
    ctl = RateControl(g)
    ctl.update((e, 0.0, 0.0), (0.0, 0.0, 0.0), 0.002, False, False)
    assert ctl.integral[0] == pytest.approx(0.75 * g.i[0] * e * 0.002, rel=1e-12)
    for landed, saturated in ((True, False), (False, True)):
        ctl = RateControl(g)
        for _ in range(10):
            ctl.update(RATE_SP, RATE, 0.002, landed, saturated)
        assert ctl.integral == [0.0, 0.0, 0.0]
    ctl = RateControl(g)
    for _ in range(3000):  # the yaw integral reaches its limit after ~1600 steps
        ctl.update((1.0, -1.0, 1.0), (0.0, 0.0, 0.0), 0.002, False, False)
    assert ctl.integral == pytest.approx([g.int_lim[0], -g.int_lim[1], g.int_lim[2]], rel=1e-12)


def test_rate_pid_derivative_acts_on_the_measured_rate():
    """D opposes the measured angular acceleration: following a rate ramp of alpha with zero error, the
    output settles at -D * alpha; a setpoint step changes the output by P * step only (no D kick)."""
    g = RateGains()
    ctl = RateControl(g)
    alpha, dt = np.array([2.0, -3.0, 1.5]), 0.002
    out = None
    for k in range(400):  # 0.8 s, >100 time constants of the 30 Hz low-pass
        rate = tuple((alpha * k * dt).tolist())
        out = ctl.update(rate, rate, dt, False, False)
    np.testing.assert_allclose(out, -np.multiply(g.d, alpha), rtol=1e-6, atol=1e-15)

    ctl = RateControl(g)
    for _ in range(5):
        before = ctl.update(RATE, RATE, dt, True, False)  # landed: the integral stays 0
    step = np.array([0.3, -0.2, 0.1])
    after = ctl.update(tuple((np.array(RATE) + step).tolist()), RATE, dt, True, False)
    np.testing.assert_allclose(np.subtract(after, before), np.multiply(g.p, step), rtol=1e-12)


# ---- attitude law --------------------------------------------------------------------------------
def _q_wxyz(rot: Rotation):
    x, y, z, w = rot.as_quat()
    return (float(w), float(x), float(y), float(z))


def _attitudes(n, seed):
    rots = Rotation.random(n, rng=np.random.default_rng(seed))
    return [rots[i] for i in range(n)]


@pytest.mark.parametrize("mode", ["mixed", "reduced", "full"])
def test_attitude_law_commands_no_rate_at_zero_error(mode):
    """q_sp = q: the rate setpoint is zero (whatever the attitude)."""
    ctl = AttitudeControl(mode=mode)
    for r in _attitudes(200, 11):
        q = _q_wxyz(r)
        np.testing.assert_allclose(ctl.update(q, q), 0.0, rtol=0, atol=1e-12)


@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("angle_rad", [0.01, -0.02])
def test_attitude_law_small_rotation_about_one_body_axis_commands_gain_times_angle_along_it(axis, angle_rad):
    """q_sp = q rotated by a small angle about one body axis: the rate setpoint points along that axis,
    towards the setpoint, with magnitude MC_{ROLL,PITCH,YAW}_P * angle (the yaw gain after PX4's
    compensation of the yaw weight)."""
    gains = AttitudeGains()
    ctl = AttitudeControl(gains)
    v = np.zeros(3)
    v[axis] = angle_rad
    for r in _attitudes(50, 12):
        q, q_sp = _q_wxyz(r), _q_wxyz(r * Rotation.from_rotvec(v))
        rate = np.array(ctl.update(q, q_sp))
        want = np.zeros(3)
        want[axis] = gains.p_rad_s_per_rad[axis] * angle_rad
        np.testing.assert_allclose(rate, want, rtol=0, atol=1e-4 * abs(want[axis]))


def test_attitude_law_full_mode_small_rotation_about_any_axis_is_the_per_axis_gain_times_the_rotation_vector():
    """With one quaternion error (yaw weight 1), a small body-frame rotation vector phi gives the rate
    setpoint diag(P) phi."""
    gains = AttitudeGains()
    ctl = AttitudeControl(gains, mode="full")
    rng = np.random.default_rng(13)
    for r in _attitudes(50, 13):
        phi = rng.normal(0.0, 0.01, 3)
        rate = np.array(ctl.update(_q_wxyz(r), _q_wxyz(r * Rotation.from_rotvec(phi))))
        want = np.multiply(gains.p_rad_s_per_rad, phi)
        np.testing.assert_allclose(rate, want, rtol=0, atol=1e-4 * np.max(np.abs(want)))


def test_attitude_law_reduced_mode_ignores_yaw_errors():
    """'reduced' controls the thrust axis only: a pure yaw error commands no rate."""
    ctl = AttitudeControl(mode="reduced")
    for r in _attitudes(50, 14):
        q_sp = _q_wxyz(r * Rotation.from_rotvec([0.0, 0.0, 0.3]))
        np.testing.assert_allclose(ctl.update(_q_wxyz(r), q_sp), 0.0, rtol=0, atol=1e-12)


def test_attitude_law_limits_the_rate_setpoint():
    """A large error saturates the rate setpoint at MC_ROLLRATE_MAX (here about body x)."""
    gains = AttitudeGains()
    ctl = AttitudeControl(gains)
    r = Rotation.from_euler("ZYX", [0.4, 0.1, -0.2])
    rate = ctl.update(_q_wxyz(r), _q_wxyz(r * Rotation.from_rotvec([1.0, 0.0, 0.0])))
    assert rate[0] == gains.rate_max_rad_s[0]
    assert rate[1] == pytest.approx(0.0, abs=1e-12) and rate[2] == pytest.approx(0.0, abs=1e-12)


def test_attitude_law_yaw_rate_feed_forward_is_a_rate_about_world_z():
    """At zero attitude error the yaw-rate feed-forward alone is commanded, as a rotation about world z:
    the body rate setpoint seen in the world frame is (0, 0, ff)."""
    ctl = AttitudeControl()
    for r in _attitudes(50, 15):
        q = _q_wxyz(r)
        rate = ctl.update(q, q, 0.5)
        np.testing.assert_allclose(r.apply(rate), [0.0, 0.0, 0.5], rtol=0, atol=1e-12)

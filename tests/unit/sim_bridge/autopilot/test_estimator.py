"""The IMU-propagated estimator (after EKF2 with external vision): tracking, the clipped-impact failure and
its reset, gating, configuration, and the rate low-pass."""
import math

import numpy as np
import pytest

from arq_contracts.errors import UserError
from arq_contracts.types import GRAVITY_M_S2, ImuSample
from sim_bridge.autopilot import ImuConfig, MocapConfig, MocapEstimator
from sim_bridge.autopilot.estimator import (Ekf2LikeEstimator, EkfConfig, EstimatorConfig, EstimatorKind, LowPass2p,
                                            make_estimator)

DT = 0.002  # the emulated autopilot's 500 Hz control tick, where the IMU is sampled
RANGE = 16.0 * GRAVITY_M_S2


def fly(est, t_end_s: float, accel_x, pitch_rad=lambda t: 0.0, v0=(0.0, 0.0, 0.0), clip=RANGE):
    """Level (or pitched) flight along x with the given acceleration profile; exact IMU samples clipped at `clip`.

    Returns arrays of t, true v_x, estimated v_x, true x, estimated x, estimated pitch."""
    v = np.array(v0, dtype=float)
    p = np.array([0.0, 0.0, 1.0])
    out = []
    for k in range(int(round(t_end_s / DT)) + 1):
        t = k * DT
        a = np.array([accel_x(t), 0.0, 0.0])
        th = pitch_rad(t)
        q = (math.cos(th / 2), 0.0, math.sin(th / 2), 0.0)
        R = np.array([[math.cos(th), 0, math.sin(th)], [0, 1, 0], [-math.sin(th), 0, math.cos(th)]])
        f_b = R.T @ (a + np.array([0.0, 0.0, GRAVITY_M_S2]))
        f_b = np.clip(f_b, -clip, clip)
        w_y = (pitch_rad(t + 0.5 * DT) - pitch_rad(t - 0.5 * DT)) / DT  # body rate of the pitch profile
        imu = ImuSample(t, tuple(f_b), (0.0, w_y, 0.0))
        e = est.update(t, tuple(p), tuple(v), q, imu)
        out.append((t, v[0], e.vel_nwu_m_s[0], p[0], e.pos_nwu_m[0], 2 * math.asin(e.q_wxyz[2]), e.valid))
        p = p + v * DT + 0.5 * a * DT * DT
        v = v + a * DT
    return np.array(out)


def ekf(**kw) -> Ekf2LikeEstimator:
    return Ekf2LikeEstimator(EkfConfig(**kw), MocapConfig(), ImuConfig(), np.random.default_rng(5))


def test_tracks_a_smooth_flight():
    # 1 m/s^2 for 1 s, then cruise: the estimate follows to mocap-noise level, and stays valid
    r = fly(ekf(), 4.0, lambda t: 1.0 if 1.0 <= t < 2.0 else 0.0)
    after = r[:, 0] > 0.5
    assert np.abs(r[after, 2] - r[after, 1]).max() < 0.03
    assert np.abs(r[after, 4] - r[after, 3]).max() < 0.01
    assert r[:, 6].all()


def test_follows_a_pitched_acceleration():
    # the robot pitches over 0.5 s (gyro) and accelerates along its tilt (pitch atan(a / g)): attitude from
    # the gyro, velocity from the tilted specific force, both agree with the truth
    a = 3.0
    th = math.atan2(a, GRAVITY_M_S2)
    ramp = lambda t: min(max((t - 1.0) / 0.5, 0.0), 1.0)  # noqa: E731
    r = fly(ekf(), 3.0, lambda t: GRAVITY_M_S2 * math.tan(th * ramp(t)), pitch_rad=lambda t: th * ramp(t))
    assert np.abs(r[:, 2] - r[:, 1]).max() < 0.05
    assert r[-1, 5] == pytest.approx(th, abs=math.radians(0.5))


def pulse(t0=2.0, dv=-3.0, width=0.01):
    return lambda t: dv / width if t0 <= t < t0 + width else 0.0


def test_a_clipped_impact_corrupts_the_velocity_until_the_reset():
    # 2 m/s into a 300 m/s^2 (31 g) stop for 10 ms: the 16 g accelerometer misses 1.43 m/s; the mocap
    # velocity and position are then rejected by their gates until EKF2's 1 s timeout resets them
    est = ekf()
    r = fly(est, 5.0, pulse(), v0=(2.0, 0.0, 0.0))
    t, v, ve = r[:, 0], r[:, 1], r[:, 2]
    just_after = (t > 2.02) & (t < 2.2)
    missed = 3.0 - RANGE * 0.01
    assert np.abs(ve[just_after] - v[just_after]).min() > 0.8 * missed
    resets = [e for e in est.events if e.kind == "reset"]
    assert [e.source for e in resets] == ["vel", "pos"]
    c = est.cfg
    assert resets[0].t_s == pytest.approx(2.0 + c.fusion_timeout_s, abs=0.03)  # the filter's (delayed) time
    # the velocity is right at once; the position keeps what the output predictor integrated with the wrong
    # velocity over the horizon (~0.15 m) until its complementary filter (EKF2_TAU_POS) has taken it out
    late = t > 2.0 + c.horizon_s + c.fusion_timeout_s + 0.5
    assert np.abs(ve[late] - v[late]).max() < 0.05
    assert np.abs(r[late, 4] - r[late, 3]).max() < 0.03
    assert est.sources["vel"].rejected > 50


def test_the_same_impact_unclipped_is_fused():
    # a 40 g accelerometer sees the whole stop: the innovations stay inside the gates, nothing is reset
    est = Ekf2LikeEstimator(EkfConfig(), MocapConfig(), ImuConfig(accel_range_m_s2=40 * GRAVITY_M_S2),
                            np.random.default_rng(5))
    r = fly(est, 4.0, pulse(), v0=(2.0, 0.0, 0.0), clip=40 * GRAVITY_M_S2)
    assert est.resets == 0
    after = r[:, 0] > 2.02
    assert np.abs(r[after, 2] - r[after, 1]).max() < 0.05


def test_inhibited_accelerometer_bias_keeps_the_covariance_a_covariance():
    # short 4.5 g bumps, as a touchdown on the floor gives (above EKF2_ABL_ACCLIM, unclipped), inhibit
    # accelerometer-bias learning for ~1 s each; the fusions meanwhile must not make P indefinite (they did,
    # with the gain zeroed but the bias still correlated: P lost positive-definiteness, the attitude swung
    # to 170 deg and the emulated PX4 flipped the landed robot). EKF2 uncorrelates an inhibited axis.
    est = ekf()
    bumps = lambda t: 45.0 if any(t0 <= t < t0 + 0.006 for t0 in (1.0, 1.6, 2.2, 2.8)) else 0.0  # noqa: E731
    lowest, inhibited = [], []
    v = np.zeros(3)
    p = np.array([0.0, 0.0, 0.5])
    for k in range(int(4.0 / DT)):
        t = k * DT
        a = np.array([0.0, 0.0, bumps(t)])
        imu = ImuSample(t, (0.0, 0.0, GRAVITY_M_S2 + a[2]), (0.0, 0.0, 0.0))
        e = est.update(t, tuple(p), tuple(v), (1.0, 0.0, 0.0, 0.0), imu)
        lowest.append(np.linalg.eigvalsh(0.5 * (est.P + est.P.T)).min())
        inhibited.append(bool(est._inhibit[14]))
        p = p + v * DT + 0.5 * a * DT * DT
        v = v + a * DT
    assert 0.2 < np.mean(inhibited) < 0.9  # the bumps inhibit the vertical axis for a while, then release it
    assert min(lowest) > -1e-12
    assert abs(2 * math.asin(e.q_wxyz[1])) < math.radians(1.0) and abs(2 * math.asin(e.q_wxyz[2])) < math.radians(1.0)
    assert abs(e.vel_nwu_m_s[2] - v[2]) < 0.05


def test_without_resets_the_source_stops_and_restarts():
    est = ekf(resets_available=0)
    fly(est, 5.0, pulse(), v0=(2.0, 0.0, 0.0))
    kinds = [(e.source, e.kind) for e in est.events]
    assert ("vel", "stopped") in kinds and ("vel", "restarted") in kinds


def test_a_source_out_of_resets_starts_again_with_a_reset_as_ekf2_does():
    # EKF2 stops a vision source whose resets are used up, and starts it again at the next sample with a reset
    # to the measurement and its counter refilled; the estimate must come back to the truth, not drift (with no
    # resets left the position source used to stay stopped for good while the position was off)
    est = ekf(resets_available=0)
    r = fly(est, 6.0, pulse(), v0=(2.0, 0.0, 0.0))
    kinds = [(e.source, e.kind) for e in est.events]
    assert ("pos", "stopped") in kinds and ("pos", "restarted") in kinds and ("pos", "reset") in kinds
    # the position restarts with its reset (~1.4 m) at ~3.06 s; the velocity, restarted while the position was
    # fused, is not reset but fused back (measured: 0.2 m/s off at 4.5 s). Before: the position stayed 1.36 m off.
    late = r[:, 0] > 5.5
    assert np.abs(r[late, 4] - r[late, 3]).max() < 0.06  # position
    assert np.abs(r[late, 2] - r[late, 1]).max() < 0.06  # velocity
    assert all(s.active for s in est.sources.values())


def test_an_outlier_frame_is_rejected_by_the_gate():
    est = ekf()
    fly(est, 1.0, lambda t: 0.0)
    imu = ImuSample(1.002, (0.0, 0.0, GRAVITY_M_S2), (0.0, 0.0, 0.0))
    before = est.sources["pos"].rejected
    for k in range(1, 200):  # mocap jumps 0.5 m for 10 ms (a swapped marker), truth does not
        t = 1.0 + k * DT
        jump = 0.5 if k < 6 else 0.0
        est.update(t, (jump, 0.0, 1.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), ImuSample(t, imu.accel_flu_m_s2, imu.gyro_flu_rad_s))
    e = est.update(1.4, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), imu)
    assert est.sources["pos"].rejected > before
    assert abs(e.pos_nwu_m[0]) < 0.01 and est.resets == 0


def test_default_kind_is_the_ekf_and_bad_config_is_refused():
    rng = np.random.default_rng(0)
    assert EstimatorConfig().kind == EstimatorKind.EKF
    assert isinstance(make_estimator(EstimatorConfig(kind="mocap"), MocapConfig(), ImuConfig(), rng), MocapEstimator)
    assert isinstance(make_estimator(EstimatorConfig(kind=EstimatorKind.EKF), MocapConfig(), ImuConfig(), rng),
                      Ekf2LikeEstimator)
    with pytest.raises(UserError, match="estimator kind"):
        EstimatorConfig(kind="kalman")
    with pytest.raises(UserError, match="horizon_s"):
        EkfConfig(horizon_s=-0.1)
    with pytest.raises(UserError, match="gyro_cutoff_hz"):
        EstimatorConfig(gyro_cutoff_hz=0.0)


def test_ekf_draws_the_mocap_noise_as_the_mocap_estimator():
    # the same seed gives the same mocap frames, so switching the estimator changes nothing else
    a = MocapEstimator(MocapConfig(), np.random.default_rng(9))
    b = Ekf2LikeEstimator(EkfConfig(), MocapConfig(), ImuConfig(), np.random.default_rng(9))
    imu = ImuSample(0.0, (0.0, 0.0, GRAVITY_M_S2), (0.0, 0.0, 0.0))
    ea = a.update(0.0, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), imu)
    eb = b.update(0.0, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), imu)
    assert ea.pos_nwu_m == eb.pos_nwu_m and ea.q_wxyz == eb.q_wxyz


@pytest.mark.parametrize("f_hz, gain", [(0.0, 1.0), (40.0, math.sqrt(0.5)), (160.0, None)])
def test_rate_lowpass_is_a_butterworth(f_hz, gain):
    lp = LowPass2p(40.0)
    t = np.arange(0.0, 1.0, DT)
    x = np.cos(2 * math.pi * f_hz * t) if f_hz else np.ones_like(t)
    y = np.array([lp.apply((float(xi), 0.0, 0.0), DT)[0] for xi in x])
    amp = np.abs(y[len(y) // 2:]).max()
    if gain is None:
        assert amp < 0.1  # two octaves above the cutoff: -24 dB for a second-order filter
    else:
        assert amp == pytest.approx(gain, rel=0.03)

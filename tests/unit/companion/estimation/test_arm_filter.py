"""The stacked closed-form arm filter equals four filterpy KalmanFilters on the same model and data."""
import numpy as np

from companion.estimation.arm_filter import ArmFilter, ArmFilterConfig, ref_predict, reference_filter


def test_equals_filterpy_with_gaps_varying_noise_and_skipped_arms():
    rng = np.random.default_rng(7)
    cfg = ArmFilterConfig()
    fast = ArmFilter(0.19, cfg)
    refs = [reference_filter(0.19, cfg) for _ in range(4)]
    t = 0.0
    for k in range(1200):
        dt = 1e-3 * (1 + (k % 97 == 0) * 3)  # some sequence gaps: predict across 4 periods
        t += dt
        truth = 0.19 - 0.02 * max(0.0, np.sin(7 * t))
        z = truth + rng.normal(0, 5e-5, 4)
        r = (rng.uniform(0.5, 20.0, 4) * 5e-5) ** 2
        use = rng.random(4) > 0.05  # missed measurements on single arms
        fast.predict(dt)
        fast.update(z.tolist(), r.tolist(), use.tolist())
        for j, kf in enumerate(refs):
            ref_predict(kf, dt, cfg.accel_psd_m2_s3)
            if use[j]:
                kf.update(z[j], R=r[j])
    for j, kf in enumerate(refs):
        assert np.isclose(fast.l[j], kf.x[0, 0], rtol=0, atol=1e-12)
        assert np.isclose(fast.ldot[j], kf.x[1, 0], rtol=1e-9, atol=1e-10)
        P = np.array([[fast.p00[j], fast.p01[j]], [fast.p01[j], fast.p11[j]]])
        assert np.allclose(P, kf.P, rtol=1e-8, atol=1e-16)


def test_one_predict_across_a_gap_equals_several_without_update():
    cfg = ArmFilterConfig()
    a, b = ArmFilter(0.19, cfg), ArmFilter(0.19, cfg)
    for f in (a, b):
        f.update([0.189] * 4, [1e-9] * 4, [True] * 4)
        f.predict(1e-3)
        f.update([0.188] * 4, [1e-9] * 4, [True] * 4)
    a.predict(5e-3)
    for _ in range(5):
        b.predict(1e-3)
    assert np.allclose(a.l, b.l, atol=1e-15) and np.allclose(a.ldot, b.ldot, atol=1e-12)
    assert np.allclose([a.p00, a.p01, a.p11], [b.p00, b.p01, b.p11], rtol=1e-12)


def test_tracks_a_compression_ramp_with_small_lag():
    rng = np.random.default_rng(1)
    f = ArmFilter(0.19)
    for k in range(200):
        f.predict(1e-3)
        f.update([0.19 + rng.normal(0, 5e-5)] * 4, [(5e-5) ** 2] * 4, [True] * 4)
    for k in range(1, 6):  # 1 m/s compression for 5 ms
        f.predict(1e-3)
        f.update([0.19 - 1e-3 * k] * 4, [(5e-5) ** 2] * 4, [True] * 4)
    assert -1.1 < f.ldot[0] < -0.6  # rate picked up within 5 ms
    assert abs(f.l[0] - 0.185) < 1e-3

"""The CUSUM design of benchmarks/hall_pipeline.py's sequential-detection study (issue 3 follow-up).

The study's conclusion (docs/results.md) rests on the threshold h given for a design false-alarm run
length, so the formula is checked against a seeded Monte Carlo, and the streaming CUSUM against a step.
"""
import importlib.util
from pathlib import Path

import numpy as np

_spec = importlib.util.spec_from_file_location(
    "hall_pipeline_bench", Path(__file__).resolve().parents[4] / "benchmarks" / "hall_pipeline.py")
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)


def test_cusum_threshold_gives_the_design_run_length_on_iid_gaussian_noise():
    k_ref, arl0 = 1.0, 200.0
    h = bench.cusum_h_for_arl(k_ref, arl0)
    rng = np.random.default_rng(7)
    n = 4000
    g = np.zeros(n)
    run = np.zeros(n, dtype=int)
    alive = np.ones(n, dtype=bool)
    step = 0
    while alive.any():
        step += 1
        g[alive] = np.maximum(0.0, g[alive] + rng.standard_normal(alive.sum()) - k_ref)
        hit = alive & (g > h)
        run[hit] = step
        alive &= ~hit
    # Standard error of the mean run length ~ arl0 / sqrt(n) = 1.6 %; Siegmund's formula is good to a few %.
    assert abs(run.mean() / arl0 - 1.0) < 0.08


def test_streaming_cusum_is_quiet_on_noise_and_fires_on_a_step():
    rng = np.random.default_rng(3)
    t = np.arange(6000) * 1e-3
    x = 0.5 * rng.standard_normal(t.size) + 2.0  # offset 2, sigma 0.5
    x[5000:] += 1.5  # +3 sigma from frame 5000
    h = bench.cusum_h_for_arl(1.0, 1e9)
    alarms = bench.cusum_alarms(t, x, 1.0, h, warm=1000, sigma0=0.5)
    assert alarms, "the step was not detected"
    assert all(i >= 5000 for i in alarms)
    # Drift 2 sigma per frame past the reference: h / 2 frames plus the noise.
    assert alarms[0] - 5000 <= int(h / 2.0) + 4

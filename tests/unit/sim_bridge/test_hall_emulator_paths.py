"""HallEmulator's scalar (per-frame, plain-float) path gives exactly the frames of its numpy path."""
import numpy as np
import pytest

from sim_bridge.hall_emulator import FAULT_HIGH, FAULT_LOW, HallEmulator
from sim_bridge.hall_sensor import HallSensor


def _calls(seed: int, n: int = 400):
    """Irregular call times (0-12 ms apart, repeats included) and arm lengths across the whole range."""
    rng = np.random.default_rng(seed)
    t, out = 0.0, []
    for _ in range(n):
        t += float(rng.choice([0.0, 0.0005, 0.001, 0.002, 0.0037, 0.012]))
        out.append((t, rng.uniform(0.10, 0.21, 4)))
    return out


@pytest.mark.parametrize("kw", [dict(), dict(noise_volts=0.0), dict(noise_volts=0.05, clock_ppm=-300.0, t0_us=4_294_000_000),
                                dict(seq0=65_000, rate_hz=800.0),
                                dict(sensors=[HallSensor(quiescent_volts=2.4), HallSensor(gap_free_m=0.011),
                                              HallSensor(sensitivity_V_per_T=12.0), HallSensor(free_length_m=0.2)])])
def test_scalar_path_equals_numpy_path(kw):
    fast, ref = HallEmulator(seed=11, **kw), HallEmulator(seed=11, **kw)
    for e in (fast, ref):
        e.set_fault(3, FAULT_LOW)
    for i, (t, lengths) in enumerate(_calls(2)):
        if i == 200:  # faults change mid-run
            for e in (fast, ref):
                e.set_fault(3, None)
                e.set_fault(1, FAULT_HIGH)
        got = fast._sample_scalar(t, lengths)
        assert got == ref._sample_numpy(t, lengths)
    assert fast.frames_emitted == ref.frames_emitted > 400


def test_numpy_path_serves_frame_drops():
    e = HallEmulator(drop_prob=0.2, seed=3)
    frames = e.sample(0.0, [0.19] * 4) + e.sample(0.1, [0.19] * 4)
    assert e.frames_dropped > 0 and e.frames_dropped + len(frames) == 101

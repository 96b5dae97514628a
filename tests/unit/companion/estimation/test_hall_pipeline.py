"""HallPipeline: detection, direction, gaps, duplicates, staleness, sensor faults, Nano resets."""
import math

import numpy as np
import pytest

from companion.estimation.pipeline import HallPipeline
from arq_contracts.types import StampedHallFrame
from sim_bridge.hall_emulator import FAULT_LOW, HallEmulator

L = 0.19
YAW90 = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))


def angle_deg(a, b):
    return math.degrees(math.acos(min(1.0, float(np.dot(a, b)) / np.linalg.norm(a) / np.linalg.norm(b))))


def compress(t, t0, speed, depth=0.03):
    """Arm length for a compression at `speed` from t0, held at `depth`, released after 60 ms."""
    if t < t0:
        return L
    if t < t0 + 0.06:
        return L - min(depth, speed * (t - t0))
    return L - max(0.0, min(depth, speed * (t - t0)) - speed * (t - t0 - 0.06))


def run(profile, t_end=1.5, seed=0, q=(1, 0, 0, 0), vel=None, emu=None, pipe=None, drop=None):
    emu = emu or HallEmulator(seed=seed)
    pipe = pipe or HallPipeline()
    events, states = [], []
    for i in range(int(t_end * 1000) + 1):
        t = i * 1e-3
        for f in emu.sample(t, profile(t)):
            if drop is not None and drop(f):
                continue
            st, ev = pipe.update(StampedHallFrame(t, f), q, vel)
            states.append(st)
            if ev is not None:
                events.append(ev)
    return events, states, pipe


@pytest.mark.parametrize("speed", [1.0, 3.0, 6.0])
def test_two_arm_impact_detected_once_within_5_ms(speed):
    prof = lambda t: [compress(t, 1.0, speed)] * 2 + [L, L]
    events, _, pipe = run(prof)
    assert len(events) == 1
    ev = events[0]
    assert 1.0 < ev.t_s <= 1.005
    assert ev.arms == (1, 2)
    assert angle_deg(ev.direction_flu, (1, 0, 0)) < 2.0  # noise makes the two arm forces differ slightly
    assert ev.force_N > 20.0
    assert ev.speed_m_s == 0.0  # unknown without the vehicle velocity


def test_no_detection_from_noise_inertial_loads_and_drift():
    # Body accelerations load opposite arms oppositely (here 1 mm, ~7x what the 60 s free flight of
    # benchmarks/hall_pipeline.py shows); a slow common drift (Hall quiescent voltage with temperature)
    # of 0.6 mm over 20 s; 5 mV sensor noise. None of it is a contact.
    def prof(t):
        a, b = 1e-3 * math.sin(2 * math.pi * 2 * t), 1e-3 * math.cos(2 * math.pi * 3 * t)
        drift = 0.6e-3 * t / 20.0
        return [L - drift - a, L - drift - b, L - drift + a, L - drift + b]

    events, states, pipe = run(prof, t_end=20.0, seed=11)
    assert events == []
    assert len(states) == 20001
    assert 6.0 < pipe.detector.threshold_N < 12.0  # 6 sigma of the measured noise, not the loads


def test_noise_threshold_follows_the_sensor_noise():
    quiet = run(lambda t: [L] * 4, t_end=10.0, emu=HallEmulator(seed=1, noise_volts=0.002))[2].detector.threshold_N
    noisy = run(lambda t: [L] * 4, t_end=10.0, emu=HallEmulator(seed=1, noise_volts=0.01))[2].detector.threshold_N
    assert noisy > 1.5 * quiet


def test_single_arm_direction_hall_only_and_with_velocity_prior():
    prof = lambda t: [compress(t, 0.5, 2.0), L, L, L]
    ev = run(prof, t_end=0.6)[0][0]
    assert ev.arms == (1,) and np.allclose(ev.direction_flu, (math.sqrt(0.5), math.sqrt(0.5), 0), atol=1e-9)
    # Approaching at yaw 20 deg, pitched down 10 deg: inside arm 1's cone, so the prior is kept.
    v = 2.0 * np.array([math.cos(math.radians(20)) * math.cos(math.radians(10)),
                        math.sin(math.radians(20)) * math.cos(math.radians(10)), -math.sin(math.radians(10))])
    ev = run(prof, t_end=0.6, vel=v)[0][0]
    assert np.allclose(ev.direction_flu, v / 2.0, atol=1e-9)
    assert abs(ev.speed_m_s - 2.0) < 1e-9
    # A prior outside the cone (yaw -30 deg, but only arm 1 loaded) is clipped to the cone edge (yaw 0).
    vc = (math.cos(math.radians(-30)), math.sin(math.radians(-30)), 0.0)
    ev = run(prof, t_end=0.6, vel=vc)[0][0]
    assert np.allclose(ev.direction_flu, (1, 0, 0), atol=1e-9)


def test_world_direction_uses_the_attitude():
    prof = lambda t: [compress(t, 0.5, 2.0)] * 2 + [L, L]
    ev = run(prof, t_end=0.6, q=YAW90)[0][0]
    assert angle_deg(ev.direction_flu, (1, 0, 0)) < 2.0
    assert angle_deg(ev.direction_nwu, (0, 1, 0)) < 2.0 and abs(ev.direction_nwu[2]) < 1e-9  # body forward = world west


def test_dropped_frames_are_missed_measurements():
    prof = lambda t: [compress(t, 1.0, 2.0)] * 2 + [L, L]
    events, states, pipe = run(prof, drop=lambda f: f.seq % 10 == 3)
    assert pipe.stats.missed_frames == 150
    assert len(events) == 1 and events[0].t_s <= 1.005


def test_duplicates_are_ignored_and_stale_is_flagged():
    emu = HallEmulator(seed=0)
    pipe = HallPipeline()
    frames = emu.sample(0.0, [L] * 4) + emu.sample(0.1, [L] * 4)
    assert len(frames) == 101
    for i, f in enumerate(frames):
        pipe.update(StampedHallFrame(i * 1e-3, f))
        pipe.update(StampedHallFrame(i * 1e-3, f))
    assert pipe.stats.duplicates == len(frames) and pipe.stats.frames == len(frames)
    t_last = (len(frames) - 1) * 1e-3
    assert not pipe.arm_state(t_last + 0.01).stale
    assert pipe.arm_state(t_last + 0.05).stale
    assert HallPipeline().arm_state(0.0).stale  # nothing received yet


def test_stuck_channel_is_a_fault_and_excluded_from_detection():
    emu = HallEmulator(seed=2)
    emu.set_fault(1, FAULT_LOW)  # 0 V would read as a huge compression of arm 1
    prof = lambda t: [L, compress(t, 1.0, 2.0), L, L]
    events, states, _ = run(prof, emu=emu)
    assert all(s.faulty == (True, False, False, False) for s in states[5:])
    assert not any(states[i].faulty[0] for i in range(4))  # declared after fault_frames
    assert len(events) == 1 and events[0].arms == (2,)
    assert all(s.deflection_m[0] == 0.0 for s in states[5:])


def test_fault_clears_after_good_frames():
    emu = HallEmulator(seed=2)
    pipe = HallPipeline()
    emu.set_fault(3, "high")
    for i in range(100):
        for f in emu.sample(i * 1e-3, [L] * 4):
            st, _ = pipe.update(StampedHallFrame(i * 1e-3, f))
    assert st.faulty[2]
    emu.set_fault(3, None)
    for i in range(100, 200):
        for f in emu.sample(i * 1e-3, [L] * 4):
            st, _ = pipe.update(StampedHallFrame(i * 1e-3, f))
    assert not st.faulty[2] and abs(st.deflection_m[2]) < 5e-4


def test_nano_reset_restarts_the_filter():
    pipe = HallPipeline()
    emu = HallEmulator(seed=0, t0_us=5_000_000, seq0=4000)
    for f in emu.sample(0.0, [L] * 4) + emu.sample(0.05, [L] * 4):
        pipe.update(StampedHallFrame(0.0, f))
    emu2 = HallEmulator(seed=1)  # clock and sequence start again from 0
    for f in emu2.sample(0.0, [L] * 4) + emu2.sample(0.05, [L] * 4):
        st, ev = pipe.update(StampedHallFrame(0.1, f))
    assert pipe.stats.restarts == 1 and ev is None and not st.stale

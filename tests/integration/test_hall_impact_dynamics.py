"""The Hall chain on the project's compliant dynamics: wall impacts seen through the emulated Nano.

Ground truth is robot.contacts (first contact); frames are stamped at their Nano sample time.
Latency here is simulated time (deterministic), not a wall-clock timing.
"""
import math

import numpy as np
import pytest

from companion.estimation.pipeline import HallPipeline
from arq_contracts.types import ARM_DIRS_FLU, StampedHallFrame
from sim_bridge import dynamics as dyn
from sim_bridge.hall_emulator import HallEmulator


def q_yaw_pitch(yaw, pitch):
    cy, sy, cp, sp = math.cos(yaw / 2), math.sin(yaw / 2), math.cos(pitch / 2), math.sin(pitch / 2)
    return (cy * cp, -sy * sp, cy * sp, sy * cp)


def impact(speed, yaw_deg=0.0, pitch_deg=0.0, seed=0, with_velocity=True, noise_volts=0.005):
    """Fly into the wall x = 1 with the wall normal at (yaw, pitch) in the body frame; returns (latency_s, event, truth)."""
    robot = dyn.make_robot(dyn.ARQ, walls=[dyn.Wall((1, 0, 0), 1.0)])
    q = q_yaw_pitch(math.radians(-yaw_deg), math.radians(pitch_deg))
    R = robot.initial_state(q_wxyz=q).R
    z_b = R[:, 2]
    reach = max((R @ (0.19 * e))[0] + 0.11 * np.linalg.norm(np.array([1.0, 0, 0]) - z_b * z_b[0]) for e in ARM_DIRS_FLU)
    x0 = 1.0 - reach - speed * (0.010 + 0.001 * np.random.default_rng(seed).random())
    s = robot.initial_state(pos_nwu_m=(x0, 0, 1), vel_nwu_m_s=(speed, 0, 0), q_wxyz=q)
    thrust = [robot.params.mass_kg * 9.81 / 4] * 4
    emu = HallEmulator(seed=seed, noise_volts=noise_volts)
    pipe = HallPipeline()
    vel = (speed, 0.0, 0.0) if with_velocity else None
    for f in emu.sample(0.0, s.arm_length_m) + emu.sample(0.5, s.arm_length_m):  # warm, noise estimate settled
        pipe.update(StampedHallFrame(emu.sample_time_s(f.seq), f), q, vel)
    t_contact, event, t = None, None, 0.5
    while t < 0.55 and event is None:
        s = robot.step(s, thrust, 2e-4)
        t = 0.5 + s.t_s
        if t_contact is None and robot.contacts(s):
            t_contact = t - 1e-4
        for f in emu.sample(t, s.arm_length_m):
            _, ev = pipe.update(StampedHallFrame(emu.sample_time_s(f.seq), f), tuple(s.q_wxyz),
                                tuple(s.vel_nwu_m_s) if with_velocity else None)
            event = event or ev
    assert t_contact is not None, "the robot never touched the wall"
    return (event.t_s - t_contact if event else None), event, robot.contacts(s)


def angle_deg(a, b):
    return math.degrees(math.acos(min(1.0, float(np.dot(a, b)) / np.linalg.norm(a) / np.linalg.norm(b))))


@pytest.mark.parametrize("speed", [2.0, 4.0, 6.0])
def test_head_on_wall_impact_detected_within_5_ms(speed):
    lat, ev, _ = impact(speed, seed=int(speed))
    assert ev is not None and 0.0 < lat <= 5e-3
    assert ev.arms == (1, 2)
    assert angle_deg(ev.direction_nwu, (1, 0, 0)) < 10.0
    assert abs(ev.speed_m_s - speed) < 0.05 * speed  # pre-impact speed from the velocity window


def test_slow_impact_is_detected():
    lat, ev, _ = impact(1.0, seed=1)
    assert ev is not None and 0.0 < lat < 0.01  # 5.5-7 ms at 5 mV noise: docs/hall.md


@pytest.mark.parametrize("yaw, pitch", [(45, 0), (20, -45), (30, 30)])
def test_direction_in_yaw_and_pitch_with_the_velocity_prior(yaw, pitch):
    lat, ev, _ = impact(2.0, yaw, pitch, seed=yaw + pitch + 100)
    assert ev is not None and lat <= 5e-3 and ev.arms == (1,)
    assert angle_deg(ev.direction_nwu, (1, 0, 0)) < 10.0
    # Body frame: the wall normal as the robot sees it.
    n_body = np.array([math.cos(math.radians(yaw)) * math.cos(math.radians(pitch)),
                       math.sin(math.radians(yaw)) * math.cos(math.radians(pitch)), math.sin(math.radians(pitch))])
    assert angle_deg(ev.direction_flu, n_body) < 10.0


def test_hall_only_direction_is_the_loaded_arm():
    _, ev, _ = impact(2.0, 20, 0, seed=7, with_velocity=False)
    assert ev.arms == (1,) and ev.speed_m_s == 0.0
    assert angle_deg(ev.direction_flu, ARM_DIRS_FLU[0]) < 10.0  # along arm 1: 25 deg from the true normal

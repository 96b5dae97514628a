"""ImuImpactDetector: free flight quiet, wall impact detected once, direction towards the contact."""
import math

import numpy as np

from companion.estimation.imu_impact import ImuImpactConfig, ImuImpactDetector
from arq_contracts.types import ImuSample

PITCH20 = (math.cos(math.radians(10)), 0.0, math.sin(math.radians(10)), 0.0)  # nose down 20 deg about +y (FLU)


def test_free_flight_is_quiet_and_impact_detected_once():
    rng = np.random.default_rng(0)
    det = ImuImpactDetector(ImuImpactConfig(mass_kg=1.2))
    events = []
    for k in range(2000):
        t = k * 4e-3
        a = [rng.normal(0, 1.0), rng.normal(0, 1.0), 9.81 + 5 * math.sin(t)]  # thrust along +z body
        if 4.0 <= t < 4.03:  # wall ahead pushes back at ~15 g
            a[0] -= 150.0
        ev = det.update(ImuSample(t, tuple(a), (0, 0, 0)), (1, 0, 0, 0), vel_nwu_m_s=(2.0, 0, 0))
        if ev:
            events.append(ev)
    assert len(events) == 1
    ev = events[0]
    assert 4.0 <= ev.t_s < 4.005 and ev.source.value == "imu"
    assert ev.direction_flu[0] > 0.99 and abs(ev.speed_m_s - 2.0) < 0.05
    assert 150 < ev.force_N < 200


def test_direction_with_known_thrust_and_attitude():
    det = ImuImpactDetector()
    # Body pitched; the wall normal (world +x) seen in the body frame pushes back along -R^T x.
    th = math.radians(20)
    push_body = -np.array([math.cos(th), 0.0, math.sin(th)]) * 100.0
    a = push_body + np.array([0, 0, 12.0])
    ev = det.update(ImuSample(0.0, tuple(a), (0, 0, 0)), PITCH20, thrust_per_mass_m_s2=12.0)
    assert ev is not None
    assert np.allclose(ev.direction_nwu, (1, 0, 0), atol=1e-9)


def test_speed_is_the_approach_speed_before_the_contact_slowed_the_robot():
    # 250 Hz samples: flying at 2 m/s towards +x, the contact starts at t = 1.0 s and decelerates the
    # robot at 150 m/s^2; the accelerometer fires at the first sample above 3 g. The velocity at that
    # instant is already lower (and a real estimate lags); the event must report the approach speed.
    det = ImuImpactDetector(ImuImpactConfig(mass_kg=1.2))
    g = 9.81
    ev = None
    for k in range(300):
        t = k / 250.0
        in_contact = t >= 1.0
        vx = 2.0 - 150.0 * (t - 1.0) if in_contact else 2.0
        acc = (-150.0 if in_contact else 0.0, 0.0, g)
        ev = det.update(ImuSample(t, acc, (0.0, 0.0, 0.0)), (1.0, 0.0, 0.0, 0.0), g, (vx, 0.0, 0.0))
        if ev is not None:
            break
    assert ev is not None and math.isclose(ev.direction_nwu[0], 1.0, abs_tol=1e-9)
    assert math.isclose(ev.speed_m_s, 2.0, abs_tol=1e-9)


def test_speed_forgets_velocities_older_than_the_window():
    det = ImuImpactDetector(ImuImpactConfig(prior_window_s=0.05))
    g = 9.81
    det.update(ImuSample(0.0, (0.0, 0.0, g), (0.0, 0.0, 0.0)), (1.0, 0.0, 0.0, 0.0), g, (5.0, 0.0, 0.0))
    det.update(ImuSample(0.5, (0.0, 0.0, g), (0.0, 0.0, 0.0)), (1.0, 0.0, 0.0, 0.0), g, (1.0, 0.0, 0.0))
    ev = det.update(ImuSample(0.504, (-100.0, 0.0, g), (0.0, 0.0, 0.0)), (1.0, 0.0, 0.0, 0.0), g, (0.8, 0.0, 0.0))
    assert ev is not None and math.isclose(ev.speed_m_s, 1.0, abs_tol=1e-9)

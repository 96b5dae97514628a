"""HallImpactDetector re-arming: one event per contact, and no lock-out when the noise prior is far too low."""
import numpy as np

from companion.estimation.impact import HallImpactDetector, ImpactConfig
from arq_contracts.types import ArmState

Q = (1.0, 0.0, 0.0, 0.0)
K_L = ImpactConfig().k_l_N_m


def state(t_s, force_sum_N):
    """Arms at rest whose spring forces sum to force_sum_N, split over the four arms (S = force_sum_N)."""
    d = force_sum_N / K_L / 4.0
    return ArmState(t_s=t_s, length_m=(0.19 - d,) * 4, rate_m_s=(0.0,) * 4, deflection_m=(d,) * 4)


def feed(det, t0_s, forces_N):
    events = []
    for i, f in enumerate(forces_N):
        ev = det.update(state(t0_s + i * 1e-3, float(f)), Q)
        if ev is not None:
            events.append(t0_s + i * 1e-3)
    return events


def test_a_sustained_contact_gives_one_event_and_the_next_contact_another():
    rng = np.random.default_rng(5)
    det = HallImpactDetector()
    quiet = lambda n: 1.4 * rng.standard_normal(n)  # noqa: E731
    assert feed(det, 0.0, quiet(3000)) == []
    # Resting against a wall for 3 s (40 N + noise): one event at its start, none while it lasts.
    contact = feed(det, 3.0, 40.0 + quiet(3000))
    assert contact == [3.0]
    assert feed(det, 6.0, quiet(1000)) == []
    assert feed(det, 7.0, 40.0 + quiet(100)) == [7.0]


def test_detector_re_arms_when_its_noise_prior_was_far_too_low():
    # S noise 3.8 N rms against the 1.5 N prior (arm filter q = 1 at 5 mV): the detector fires on noise
    # early, and with the noise estimate frozen while disarmed S never stays below half the threshold
    # for 0.3 s. The block-mean rule re-arms it, the estimate then follows the real noise.
    rng = np.random.default_rng(11)
    det = HallImpactDetector()
    early = feed(det, 0.0, 3.8 * rng.standard_normal(8000))
    assert early, "the scenario needs a false alarm from the too-low prior"
    assert det.threshold_N > 6 * 3.0  # the noise estimate converged towards 3.8 N
    assert feed(det, 8.0, 60.0 + 3.8 * rng.standard_normal(50)) == [8.0]

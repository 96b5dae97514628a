"""Recovery supervisor: eq. (17), phase sequence, jump-free handover, timeouts, re-arming."""
import numpy as np

from companion.control.recovery import Phase, RecoveryParams, RecoverySupervisor, recovery_setpoint
from arq_contracts.types import FlatOutput, ImpactEvent, ImpactSource, VehicleState

P = RecoveryParams()


def ev(t, d=(1.0, 0.0, 0.0)):
    return ImpactEvent(t, ImpactSource.HALL, d, d, (1, 2), 40.0, 2.0)


def vs(t, p, v=(0, 0, 0)):
    return VehicleState(t, tuple(p), tuple(v), (1, 0, 0, 0))


def test_eq17_setpoint():
    assert np.allclose(recovery_setpoint((2.5, 0, 1), (1, 0, 0), 0.1), (2.4, 0, 1))
    assert np.allclose(recovery_setpoint((0, 0, 1), (3, 4, 0), 0.5), (-0.3, -0.4, 1))
    assert np.allclose(recovery_setpoint((1, 2, 3), (0, 0, 0), 0.1), (1, 2, 3))


def test_phases_and_handover_without_position_jump():
    sup = RecoverySupervisor(P)
    nominal = FlatOutput((2.6, 0, 1), (2, 0, 0))
    assert sup.update(0.0, vs(0, (2.4, 0, 1)), nominal) is nominal
    ref = sup.update(1.0, vs(1.0, (2.5, 0, 1), (1.9, 0, 0)), nominal, ev(1.0), contact_active=True)
    assert sup.phase is Phase.IMPACT
    assert np.allclose(ref.pos_nwu_m, (2.5, 0, 1)) and np.allclose(ref.vel_nwu_m_s, 0)  # starts where it is
    assert np.allclose(sup.setpoint_nwu_m, (2.4, 0, 1))
    sup.update(1.05, vs(1.05, (2.5, 0, 1)), nominal, None, contact_active=False)
    assert sup.phase is Phase.RECOVER
    t = 1.05
    while sup.phase is Phase.RECOVER and t < 5:
        t += 0.004
        ref = sup.update(t, vs(t, (2.41, 0, 1)), nominal, None, contact_active=False)
    assert sup.phase is Phase.HOVER and not sup.timed_out
    assert t >= 1.0 + P.recovery_duration_s + P.settle_dwell_s - 0.01
    assert np.allclose(ref.pos_nwu_m, (2.4, 0, 1))


def test_imu_detection_leaves_impact_after_max_time():
    sup = RecoverySupervisor(P)
    nominal = FlatOutput((0, 0, 1))
    sup.update(0.0, vs(0, (0, 0, 1)), nominal, ev(0.0), contact_active=None)
    sup.update(P.impact_phase_max_s - 0.01, vs(0, (0, 0, 1)), nominal, None, None)
    assert sup.phase is Phase.IMPACT
    sup.update(P.impact_phase_max_s + 0.001, vs(0, (0, 0, 1)), nominal, None, None)
    assert sup.phase is Phase.RECOVER


def test_recover_timeout_warns_and_hovers():
    sup = RecoverySupervisor(P)
    nominal = FlatOutput((0, 0, 1))
    sup.update(0.0, vs(0, (0, 0, 1)), nominal, ev(0.0), contact_active=False)
    t = 0.0
    while t < P.recover_timeout_s + 0.1:
        t += 0.01
        sup.update(t, vs(t, (1.0, 0, 1)), nominal)  # never gets close
    assert sup.phase is Phase.HOVER and sup.timed_out
    assert any("timed out" in w for w in sup.take_warnings())


def test_second_impact_restarts_but_chatter_is_ignored():
    sup = RecoverySupervisor(P)
    nominal = FlatOutput((0, 0, 1))
    sup.update(0.0, vs(0, (2.5, 0, 1)), nominal, ev(0.0))
    sup.update(0.1, vs(0.1, (2.5, 0, 1)), nominal, ev(0.1))  # within rearm_s: same contact
    assert len(sup.impacts) == 1
    sup.update(1.0, vs(1.0, (2.45, 0, 1)), nominal, ev(1.0))
    assert len(sup.impacts) == 2 and sup.phase is Phase.IMPACT
    assert np.allclose(sup.setpoint_nwu_m, (2.35, 0, 1))

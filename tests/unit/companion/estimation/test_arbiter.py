"""The detector arbiter: modes from the Hall link, pose contradiction, IMU confirmation, no flapping."""
import pytest

from arq_contracts.types import ImpactEvent, ImpactSource
from companion.estimation.arbiter import ArbiterConfig, DetectorMode, ImpactArbiter
from companion.estimation.hall_health import HallHealth

WALL_AHEAD = (1.0, 0.0, 0.0)  # direction towards the contact, NWU and FLU (level, yaw 0)


def _event(t_s, d=WALL_AHEAD, source=ImpactSource.HALL):
    return ImpactEvent(t_s=t_s, source=source, direction_flu=d, direction_nwu=d, arms=(1, 2), force_N=50.0,
                       speed_m_s=2.0)


def _step(arb, t, health=HallHealth.GOOD, hall=None, imu=None, vel=(2.0, 0.0, 0.0), resid=(0.0, 0.0, 0.0),
          silent=0.0, flying=True):
    return arb.update(t, flying=flying, hall_silent_s=silent, health=health,
                      hall_event=hall, imu_event=imu, vel_nwu_m_s=vel, imu_residual_flu_m_s2=resid)


def test_good_stream_passes_a_consistent_hall_event():
    arb = ImpactArbiter()
    for k in range(20):
        _step(arb, k * 0.004)
    res = _step(arb, 0.08, hall=_event(0.08))
    assert res.event is not None and res.event.source is ImpactSource.HALL and res.mode is DetectorMode.HALL


def test_direction_against_the_pre_impact_velocity_is_rejected():
    arb = ImpactArbiter()
    for k in range(20):
        _step(arb, k * 0.004)
    res = _step(arb, 0.08, hall=_event(0.08, d=(-1.0, 0.0, 0.0)))
    assert res.event is None and "points away" in res.rejected[0]
    # hovering (too slow to judge): the same direction is accepted
    arb = ImpactArbiter()
    for k in range(20):
        _step(arb, k * 0.004, vel=(0.05, 0.0, 0.0))
    assert _step(arb, 0.08, hall=_event(0.08, d=(-1.0, 0.0, 0.0)), vel=(0.05, 0.0, 0.0)).event is not None


def test_degraded_stream_needs_imu_confirmation():
    arb = ImpactArbiter()
    t = 0.0
    res = _step(arb, t, health=HallHealth.DEGRADED)
    assert res.mode is DetectorMode.HALL_CONFIRMED and res.warnings == ()  # said once it has settled
    assert _step(arb, 0.004, health=HallHealth.DEGRADED, hall=_event(0.004)).event is None  # pending
    res = _step(arb, 0.008, health=HallHealth.DEGRADED, resid=(-30.0, 0.0, 0.0))  # pushed back: -d
    assert res.event is not None and res.event.source is ImpactSource.HALL
    warnings = [w for k in range(3, 60) for w in _step(arb, 0.004 * k, health=HallHealth.DEGRADED).warnings]
    assert len(warnings) == 1 and "degraded" in warnings[0]
    # unconfirmed: rejected after the window
    arb = ImpactArbiter()
    _step(arb, 0.0, health=HallHealth.DEGRADED, hall=_event(0.0))
    res = None
    for k in range(1, 12):
        res = _step(arb, k * 0.004, health=HallHealth.DEGRADED, resid=(0.5, 0.0, 0.0))
        assert res.event is None
        if res.rejected:
            break
    assert res.rejected and "not confirmed" in res.rejected[0]


def test_bad_or_stale_stream_uses_the_imu_only_and_reports_each_change_once():
    arb = ImpactArbiter()
    warnings = []
    for k in range(100):
        t = k * 0.004
        health = HallHealth.BAD if 10 <= k < 80 else HallHealth.GOOD
        res = _step(arb, t, health=health, hall=_event(t) if k == 40 else None,
                    imu=_event(t, source=ImpactSource.IMU) if k == 41 else None)
        warnings += res.warnings
        if k == 40:
            assert res.event is None and res.mode is DetectorMode.IMU
        if k == 41:
            assert res.event is not None and res.event.source is ImpactSource.IMU
    assert len(warnings) == 2 and "bad" in warnings[0] and "again" in warnings[1]
    # stale frames: IMU mode although the health counters look fine
    arb = ImpactArbiter(ArbiterConfig(hall_timeout_s=0.1))
    res = _step(arb, 1.0, silent=0.15)
    assert res.mode is DetectorMode.IMU and "stopped" in res.warnings[0]


def test_no_warning_before_take_off():
    arb = ImpactArbiter()
    res = _step(arb, 0.0, health=HallHealth.DEGRADED, flying=False)
    assert res.warnings == () and arb.mode is DetectorMode.HALL_CONFIRMED
    assert _step(arb, 0.004, health=HallHealth.DEGRADED).warnings == ()  # taking off in that mode: no change


def test_hall_silence_counts_awake_time_only():
    from companion.estimation.arbiter import HallSilence

    sil = HallSilence(max_step_s=0.025)
    assert sil.update(0.0, None) is None  # no frame yet
    assert sil.update(0.004, 0.003) == pytest.approx(0.001)
    for k in range(2, 27):  # a real stop on a loop on schedule: silence grows with the clock
        s = sil.update(0.004 * k, None)
    assert s == pytest.approx(0.104 - 0.003)
    sil = HallSilence(max_step_s=0.025)
    sil.update(1.0, 1.0)
    assert sil.update(1.19, None) == pytest.approx(0.025)  # a 190 ms stall of the companion itself
    assert sil.update(1.194, None) == pytest.approx(0.029)
    assert sil.update(1.198, 1.197) == pytest.approx(0.001)  # the late burst arrives


def test_a_fault_starting_inside_a_health_window_is_one_warning():
    """DEGRADED for one window, then BAD: the mode follows at once, the operator hears of it once."""
    arb = ImpactArbiter()
    warnings, modes = [], []
    for k in range(200):
        t = 0.004 * k
        health = HallHealth.GOOD if k < 50 else HallHealth.DEGRADED if k < 75 else HallHealth.BAD
        res = _step(arb, t, health=health)
        warnings += res.warnings
        modes.append(res.mode)
    assert modes[50] is DetectorMode.HALL_CONFIRMED and modes[75] is DetectorMode.IMU
    assert len(warnings) == 1 and warnings[0].startswith("Hall stream bad")


def test_an_imu_contact_in_the_blind_spot_before_the_fault_is_judged_is_taken_late():
    """The stream fails just before a contact: the Hall misses it while the mode is still HALL, the IMU fires;
    when the health verdict comes (on the trailing window) the IMU's event is passed on then, once."""
    arb = ImpactArbiter()
    for k in range(20):
        _step(arb, k * 0.004)
    imu = _event(0.08, source=ImpactSource.IMU)
    assert _step(arb, 0.08, imu=imu).event is None  # HALL mode: the IMU alone is not believed
    assert _step(arb, 0.084).event is None
    res = _step(arb, 0.1, health=HallHealth.BAD)
    assert res.mode is DetectorMode.IMU and res.event is imu
    assert _step(arb, 0.104, health=HallHealth.BAD).event is None  # once
    # ... but not when the Hall event of the same contact was accepted, nor when it is too old
    arb = ImpactArbiter()
    for k in range(20):
        _step(arb, k * 0.004)
    assert _step(arb, 0.08, hall=_event(0.08)).event is not None
    _step(arb, 0.088, imu=_event(0.088, source=ImpactSource.IMU))
    assert _step(arb, 0.1, health=HallHealth.BAD).event is None
    arb = ImpactArbiter()
    _step(arb, 0.0, imu=_event(0.0, source=ImpactSource.IMU))
    assert _step(arb, 0.2, health=HallHealth.BAD).event is None  # 200 ms > imu_lookback_s

"""Hall link health: levels from counter increments, and the hysteresis."""
from companion.estimation.hall_health import HallCounters, HallHealth, HallHealthConfig, HallHealthMonitor, classify

CFG = HallHealthConfig()


def test_classify_levels():
    assert classify(CFG, HallCounters(frames_ok=100), 0.1)[0] is HallHealth.GOOD
    assert classify(CFG, HallCounters(frames_ok=90, missed_frames=10), 0.1)[0] is HallHealth.DEGRADED
    assert classify(CFG, HallCounters(frames_ok=50, missed_frames=50), 0.1)[0] is HallHealth.BAD
    assert classify(CFG, HallCounters(frames_ok=100, bad_frames=5), 0.1)[0] is HallHealth.DEGRADED
    assert classify(CFG, HallCounters(frames_ok=100, implausible_frames=1), 0.1)[0] is HallHealth.DEGRADED
    assert classify(CFG, HallCounters(frames_ok=0), 0.1)[0] is HallHealth.BAD
    # a late burst after a scheduling gap: 190 frames in a 0.19 s window is no loss
    assert classify(CFG, HallCounters(frames_ok=190), 0.19)[0] is HallHealth.GOOD


def test_worse_at_once_better_after_recover_windows():
    mon = HallHealthMonitor(HallHealthConfig(recover_windows=3))
    t, n = 0.0, 0
    mon.update(t, HallCounters(frames_ok=n))
    def window(frames, missed=0):
        nonlocal t, n
        t += 0.1
        n += frames
        window.missed += missed
        return mon.update(t, HallCounters(frames_ok=n, missed_frames=window.missed))
    window.missed = 0
    assert window(100) is HallHealth.GOOD
    assert window(40, missed=60) is HallHealth.BAD and mon.changed
    assert [window(100) for _ in range(3)] == [HallHealth.BAD, HallHealth.BAD, HallHealth.GOOD]
    assert mon.transitions == 2
    # a single good window inside a fault does not clear it
    window(40, missed=60)
    assert [window(100), window(40, missed=60), window(100), window(100)] == [HallHealth.BAD] * 4
    assert mon.transitions == 3

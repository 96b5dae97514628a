"""Hall link health: levels from counter increments, and the hysteresis."""
from companion.estimation.hall_health import HallCounters, HallHealth, HallHealthConfig, HallHealthMonitor, classify

CFG = HallHealthConfig()


def test_classify_levels():
    assert classify(CFG, HallCounters(frames_ok=100))[0] is HallHealth.GOOD
    assert classify(CFG, HallCounters(frames_ok=90, missed_frames=10))[0] is HallHealth.DEGRADED
    assert classify(CFG, HallCounters(frames_ok=50, missed_frames=50))[0] is HallHealth.BAD
    assert classify(CFG, HallCounters(frames_ok=100, bad_frames=5))[0] is HallHealth.DEGRADED
    assert classify(CFG, HallCounters(frames_ok=100, implausible_frames=1))[0] is HallHealth.DEGRADED
    # nothing at all in the window (the companion did not read, or the Nano stopped): no verdict,
    # staleness judges a silent stream; garbage without a single frame is BAD
    assert classify(CFG, HallCounters(frames_ok=0))[0] is None
    assert classify(CFG, HallCounters(frames_ok=0, bytes_skipped=40))[0] is HallHealth.BAD
    assert classify(CFG, HallCounters(frames_ok=0, bad_frames=3))[0] is HallHealth.BAD
    # frames that have not arrived yet are not loss (only gaps in the sequence numbers are)
    assert classify(CFG, HallCounters(frames_ok=20))[0] is HallHealth.GOOD
    # a late burst after a scheduling gap: 190 frames in a 0.19 s window is no loss
    assert classify(CFG, HallCounters(frames_ok=190))[0] is HallHealth.GOOD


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


def test_an_empty_window_neither_worsens_nor_breaks_a_recovery():
    mon = HallHealthMonitor(HallHealthConfig(recover_windows=3))
    mon.update(0.0, HallCounters())
    assert mon.update(0.1, HallCounters(frames_ok=50, missed_frames=50)) is HallHealth.BAD
    c = HallCounters(frames_ok=150, missed_frames=50)
    assert mon.update(0.2, c) is HallHealth.BAD  # 1st good window
    assert mon.update(0.39, c) is HallHealth.BAD  # a 190 ms gap: nothing read, no verdict
    c = HallCounters(frames_ok=440, missed_frames=50)  # the late burst, complete
    assert [mon.update(0.49, c), mon.update(0.59, HallCounters(frames_ok=540, missed_frames=50))] == \
        [HallHealth.BAD, HallHealth.GOOD]
    assert mon.transitions == 2

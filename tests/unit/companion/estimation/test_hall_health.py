"""Hall link health: levels from counter increments, and the hysteresis."""
from companion.estimation.hall_health import HallCounters, HallHealth, HallHealthConfig, HallHealthMonitor, classify

CFG = HallHealthConfig()


def test_classify_levels():
    assert classify(CFG, HallCounters(frames_ok=100))[0] is HallHealth.GOOD
    assert classify(CFG, HallCounters(frames_ok=90, missed_frames=10))[0] is HallHealth.DEGRADED
    assert classify(CFG, HallCounters(frames_ok=50, missed_frames=50))[0] is HallHealth.BAD
    assert classify(CFG, HallCounters(frames_ok=100, bad_frames=6))[0] is HallHealth.DEGRADED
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


def test_an_empty_window_neither_worsens_nor_counts_towards_a_recovery():
    mon = HallHealthMonitor(HallHealthConfig(recover_windows=3))
    mon.update(0.0, HallCounters())
    assert mon.update(0.1, HallCounters(frames_ok=50, missed_frames=50)) is HallHealth.BAD
    c = HallCounters(frames_ok=150, missed_frames=50)
    assert mon.update(0.2, c) is HallHealth.BAD  # 1st good window
    assert mon.update(0.39, c) is HallHealth.BAD  # a 190 ms gap: nothing read, no verdict (not GOOD either)
    ok = 440  # the late burst, complete: no loss; the recovery counts again from here
    levels = []
    for t in (0.49, 0.59, 0.69, 0.79):
        levels.append(mon.update(t, HallCounters(frames_ok=ok, missed_frames=50)))
        ok += 100
    assert levels == [HallHealth.BAD, HallHealth.BAD, HallHealth.GOOD, HallHealth.GOOD]  # 3 windows after the gap
    assert mon.transitions == 2


def test_judged_every_step_on_the_trailing_window():
    """A fault inside a 100 ms window is seen once the trailing 100 ms are bad, not at a window boundary."""
    mon = HallHealthMonitor()
    ok, bad, t = 0, 0, 0.0
    for k in range(100):  # 0.4 s clean, 4 frames per 4 ms step
        t, ok = t + 0.004, ok + 4
        mon.update(t, HallCounters(frames_ok=ok))
    seen = None
    for k in range(50):  # then every frame damaged (2 failed candidates each), none received
        t, bad = t + 0.004, bad + 8
        if mon.update(t, HallCounters(frames_ok=ok, bad_frames=bad)) is HallHealth.BAD and seen is None:
            seen = k + 1
    # damage per frame over the trailing 100 ms passes 0.5 after 24 ms (the clean frames still in it dilute it)
    assert seen is not None and seen * 0.004 <= 0.03


def test_a_fault_hovering_around_a_threshold_does_not_flap():
    """Loss alternating 3 % / 7 % around the 5 % threshold: DEGRADED from the first 7 % window on, for good
    (a window must be below half the threshold, 2.5 %, to count towards clearing it)."""
    mon = HallHealthMonitor(HallHealthConfig(recover_windows=3))
    t, ok, missed = 0.0, 0, 0
    mon.update(t, HallCounters())
    levels = []
    for k in range(40):
        m = 7 if k % 2 else 3
        t, ok, missed = t + 0.1, ok + 100 - m, missed + m
        levels.append(mon.update(t, HallCounters(frames_ok=ok, missed_frames=missed)))
    assert levels[0] is HallHealth.GOOD and set(levels[1:]) == {HallHealth.DEGRADED} and mon.transitions == 1
    for _ in range(3):  # cleared: below half the threshold for recover_windows
        t, ok, missed = t + 0.1, ok + 99, missed + 1
        mon.update(t, HallCounters(frames_ok=ok, missed_frames=missed))
    assert mon.level is HallHealth.GOOD and mon.transitions == 2

"""Scheduling gaps of the companion itself, injected through its clock: no false Hall fallback.

The real-time loop (`fly`) runs on a ManualClock with the scripted autopilot; a fake Nano emits one
frame per millisecond of that clock into a "kernel buffer", which the Hall port reads one poll late
after a stall (the serial reader thread is stalled with the process, so the first cycle after a gap
often finds nothing yet, the next one the whole burst). A 190 ms stall (what issue 12 measured at
load 7) must not read as a stopped Nano; a real stop must still be seen within hall_timeout_s.
"""
from __future__ import annotations

import pytest

from _fake_autopilot import FakeAutopilot
from arq_contracts.hall_wire import encode_frame
from arq_contracts.types import HallFrame
from companion.clock import ManualClock
from companion.config import default_config
from companion.core import CompanionCore
from companion.cycle import CompanionCycle
from companion.estimation.arbiter import DetectorMode
from companion.hall.link import HallBytesPort
from companion.mavlink.session import OffboardSession
from companion.runtime import fly


class FakeNano:
    """1 kHz frames on the clock; bytes reach the reader one read late when the reader was away."""

    def __init__(self, clock: ManualClock, stop_at_s: float | None = None) -> None:
        self.clock, self.stop_at_s = clock, stop_at_s
        self.seq, self.t_read = 0, None
        self.kernel = b""

    def read(self) -> bytes:
        t = self.clock.now_s()
        n_due = int(t * 1000) - self.seq
        if self.stop_at_s is not None:
            n_due = min(n_due, int(self.stop_at_s * 1000) - self.seq)
        new = b"".join(encode_frame(HallFrame((self.seq + i) % 65536, ((self.seq + i) * 1000) % 2**32, (500, 510, 520, 530)))
                       for i in range(max(n_due, 0)))
        self.seq += max(n_due, 0)
        stalled = self.t_read is not None and t - self.t_read > 0.05
        self.t_read = t
        if stalled:  # the reader thread was stalled too: this read finds what was there before
            out, self.kernel = self.kernel, new
            return out
        out, self.kernel = self.kernel + new, b""
        return out


def _fly(gaps: dict[float, float], stop_at_s: float | None = None, duration_s: float = 9.0):
    clock_gaps = dict(gaps)

    def on_sleep(t_s, dt_s):
        for at in list(clock_gaps):
            if t_s >= at:
                return clock_gaps.pop(at)
        return 0.0

    clock = ManualClock(on_sleep=on_sleep)
    cfg = default_config("arq", mission={"settle_s": 1.0, "hover_s": 30.0})
    px4 = FakeAutopilot(clock, flies=True)
    nano = FakeNano(clock, stop_at_s)
    hall = HallBytesPort(nano.read, clock.now_s)
    cycle = CompanionCycle(CompanionCore(cfg, "hover"), OffboardSession(px4.mav, cfg), px4, hall)
    cycle.open(clock.now_s())
    warnings, modes = [], []

    def on_cycle(res):
        warnings.extend((res.t_s, w) for w in res.outputs.warnings)
        modes.append((res.t_s, cycle.core.detector_mode))

    fly(cycle, clock, max_duration_s=duration_s, on_cycle=on_cycle)
    return cycle, warnings, modes


def test_190_ms_stalls_of_the_companion_are_not_a_stopped_nano():
    gaps = {3.0 + k * 0.7: 0.19 for k in range(8)}  # in flight (armed at ~1 s), eight 190 ms stalls
    cycle, warnings, modes = _fly(gaps)
    assert cycle.core.took_off
    steps = [b[0] - a[0] for a, b in zip(modes, modes[1:])]
    assert sum(s > 0.19 for s in steps) == 8  # the stalls happened
    assert [w for _, w in warnings if "Hall" in w] == []
    assert {m for t, m in modes if t > 1.5} == {DetectorMode.HALL}
    st = cycle.core.hall.stats
    assert st.missed_frames == 0 and cycle.core.hall_health.transitions == 0  # late, complete bursts


def test_a_real_stop_is_still_seen_within_hall_timeout():
    cfg = default_config("arq")
    cycle, warnings, modes = _fly({}, stop_at_s=4.0, duration_s=6.0)
    fell = [t for t, w in warnings if w == "Hall data stopped: falling back to IMU impact detection"]
    assert len(fell) == 1 and 4.0 < fell[0] <= 4.0 + cfg.recovery.hall_timeout_s + 2 / cfg.control.rate_hz
    assert cycle.core.hall_fallback


def test_a_stop_during_stalls_is_seen_after_hall_timeout_of_awake_time():
    """Each stalled step counts for at most a quarter of the timeout: still detected, a little later."""
    gaps = {4.0 + k * 0.2: 0.19 for k in range(10)}
    cycle, warnings, modes = _fly(gaps, stop_at_s=4.0, duration_s=8.0)
    fell = [t for t, w in warnings if "stopped" in w]
    assert len(fell) == 1 and 4.0 < fell[0] < 5.0
    assert cycle.core.hall_fallback

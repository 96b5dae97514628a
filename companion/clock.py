"""The companion's clock, injected: the monotonic clock in flight, a hand-driven one in tests.

Every time the companion uses (input stamps, the control schedule, command timeouts, the impact
times of the summary) is mission time from one `Clock`. The real-time shell paces itself with
`sleep_s`; a test drives a `ManualClock` instead, so a late cycle (a scheduling gap, a stalled
process) can be injected at an exact instant and the run stays deterministic. The lockstep runners
pass the simulation's time to `CompanionCycle.step` directly and need no clock object.
"""
from __future__ import annotations

import time
from typing import Callable, Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    def now_s(self) -> float:
        """Mission time [s], never decreasing."""
        ...

    def sleep_s(self, dt_s: float) -> None:
        """Let dt_s [s] pass (the real clock blocks; a manual clock just advances)."""
        ...


class MonotonicClock:
    """time.monotonic() from the moment of construction: what the companion flies on."""

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now_s(self) -> float:
        return time.monotonic() - self._t0

    def sleep_s(self, dt_s: float) -> None:
        if dt_s > 0.0:
            time.sleep(dt_s)


class ManualClock:
    """Time that moves only when told: `sleep_s` and `advance_s` add to it; `on_sleep` may add more.

    on_sleep(t_s, dt_s) -> extra_s is called on every sleep (at the time the sleep starts) and returns
    how much longer than asked the sleeper is kept away: a deterministic scheduling gap.
    """

    def __init__(self, t0_s: float = 0.0, on_sleep: Callable[[float, float], float] | None = None) -> None:
        self.t_s = float(t0_s)
        self.on_sleep = on_sleep

    def now_s(self) -> float:
        return self.t_s

    def sleep_s(self, dt_s: float) -> None:
        extra_s = self.on_sleep(self.t_s, dt_s) if self.on_sleep is not None else 0.0
        self.t_s += max(dt_s, 0.0) + max(extra_s, 0.0)

    def advance_s(self, dt_s: float) -> None:
        if dt_s < 0.0:
            raise ValueError(f"a clock cannot go back ({dt_s} s)")
        self.t_s += dt_s

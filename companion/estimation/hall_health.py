"""Hall link health: is the Nano's stream good enough to detect impacts with?

Staleness (no frame for `hall_timeout_s`) catches a cut cable; it does not catch a stream that still
delivers frames but too few, or with damage around them: a noisy line (bit flips, inserted bytes,
stray sync words) leaves a sparse, irregular stream on which the arm filter's rates are wrong and
the detector either misses the contact or fires on a gap (issue 12). This module judges the stream
from the decoder's and the pipeline's cumulative counters over a trailing window of host time:

- loss: frames missing by sequence number / (received + missing) (seq-based only, so a late but
  complete burst after a scheduling gap is not loss, and neither is a window in which the frames
  have not arrived yet: a window with no bytes at all says nothing, and a stream that stopped is
  the staleness rule's to judge, arbiter.py);
- damage: CRC/reserved-bit failures and skipped bytes per frame received;
- implausible: frames the pipeline rejected as physically impossible (rail values, jumps).

Levels GOOD < DEGRADED < BAD. A worse window takes effect at once (judged every step, on the
last `window_s`); a better level needs `recover_windows` * window_s of windows that are clearly better: below `clear_fraction` of the
thresholds they were entered by (hysteresis in time and in value: a noisy line whose loss hovers
around a threshold stays at the worse level instead of flapping; one change when the fault starts,
one when it has cleared). Loss and damage come together (a damaged frame is a lost one plus one or
two failed candidates), so their thresholds are alike; loss decides BAD. Measured on the
corrupting relay (tests/integration/test_hall_faults.py): 0.1 % of bytes flipped + 0.5 % inserted
loses 7-17 % of the frames per window (DEGRADED), 5 % + 20 % loses 98 % (BAD). Pure: time is passed in.
"""
from __future__ import annotations

import collections
from dataclasses import dataclass
from enum import IntEnum

from arq_contracts.errors import require_positive


class HallHealth(IntEnum):
    GOOD = 0      # Hall detection as designed
    DEGRADED = 1  # Hall events only when the IMU or the pose confirm them
    BAD = 2       # IMU detection only


@dataclass(frozen=True)
class HallHealthConfig:
    window_s: float = 0.1
    #: fraction of the frames sent in a window (received + missing by seq) that were missing, above
    #: which the stream is DEGRADED / BAD
    degraded_loss: float = 0.05
    bad_loss: float = 0.4
    #: damaged candidates (CRC failures) per frame received above which DEGRADED / BAD
    degraded_damage: float = 0.05
    bad_damage: float = 0.5
    #: skipped bytes per frame received (a clean stream skips none once synchronised; a damaged
    #: frame costs its 16 bytes)
    degraded_skip_bytes: float = 1.0
    bad_skip_bytes: float = 8.0
    recover_windows: int = 10
    #: a level is left only for windows below this fraction of the thresholds that led to it
    clear_fraction: float = 0.5

    def __post_init__(self) -> None:
        require_positive("window_s", self.window_s)
        if self.recover_windows < 1:
            raise ValueError("recover_windows must be >= 1")
        if not 0.0 < self.clear_fraction <= 1.0:
            raise ValueError("clear_fraction must be in (0, 1]")


@dataclass(frozen=True)
class HallCounters:
    """Cumulative counters of the decoder (frames_ok, bad_frames, bytes_skipped) and the pipeline."""

    frames_ok: int = 0
    bad_frames: int = 0
    bytes_skipped: int = 0
    missed_frames: int = 0
    implausible_frames: int = 0


# HallHealthMonitor.update subtracts them field by field: a new counter must be added there too
assert tuple(HallCounters.__dataclass_fields__) == ("frames_ok", "bad_frames", "bytes_skipped", "missed_frames",
                                                     "implausible_frames")


@dataclass(frozen=True)
class HealthWindow:
    """One closed window's figures and its level."""

    t_end_s: float
    frames: int
    loss: float
    damage: float
    skip_bytes_per_frame: float
    implausible: int
    level: HallHealth | None  # None: nothing arrived in the window


def classify(cfg: HallHealthConfig, delta: HallCounters, scale: float = 1.0) -> tuple[HallHealth | None, float, float, float]:
    """Level of one window from the counter increments over it: (level, loss, damage, skip per frame).

    The level is None when nothing at all arrived (no frame, no damaged candidate, no skipped byte):
    such a window is a gap in the companion's reading or a stopped Nano, which staleness judges.
    `scale` multiplies every threshold (clear_fraction: is the window clearly below them?).
    """
    frames = delta.frames_ok
    if frames == 0 and delta.bad_frames == 0 and delta.bytes_skipped == 0:
        return None, 0.0, 0.0, 0.0
    # Missed frames are known when a later frame arrives (seq numbers), so lateness is never loss.
    sent = frames + delta.missed_frames
    loss = delta.missed_frames / sent if sent else 1.0
    damage = delta.bad_frames / max(frames, 1)
    skip = delta.bytes_skipped / max(frames, 1)
    if loss > scale * cfg.bad_loss or damage > scale * cfg.bad_damage or skip > scale * cfg.bad_skip_bytes:
        return HallHealth.BAD, loss, damage, skip
    if (loss > scale * cfg.degraded_loss or damage > scale * cfg.degraded_damage
            or skip > scale * cfg.degraded_skip_bytes or delta.implausible_frames > 0):
        return HallHealth.DEGRADED, loss, damage, skip
    return HallHealth.GOOD, loss, damage, skip


class HallHealthMonitor:
    """monitor.update(t_s, counters) -> the current level (with hysteresis); `changed` says if it moved.

    Called every control step; each call judges the trailing `window_s` (the counters' increments
    since the newest snapshot at least window_s old), so a fault is seen as soon as the last
    window_s of the stream is bad, not at the next boundary of a fixed window. Worse: at once.
    Better: once every trailing window over recover_windows * window_s was clearly better (below
    clear_fraction of the thresholds), then the worst of those clear levels.
    """

    def __init__(self, cfg: HallHealthConfig | None = None) -> None:
        self.cfg = cfg or HallHealthConfig()
        self.level = HallHealth.GOOD
        self.changed = False
        self.last_window: HealthWindow | None = None
        self.transitions = 0
        self._snaps: collections.deque[tuple[float, HallCounters]] = collections.deque()
        self._clear_since: float | None = None  # start of the current run of clearly better windows
        self._clear_level = HallHealth.GOOD  # the worst clear level of that run

    def update(self, t_s: float, counters: HallCounters) -> HallHealth:
        cfg = self.cfg
        self.changed = False
        snaps = self._snaps
        snaps.append((t_s, counters))
        horizon = t_s - cfg.window_s + 1e-9  # float sums of control periods
        while len(snaps) > 1 and snaps[1][0] <= horizon:
            snaps.popleft()
        t0, c0 = snaps[0]
        if t0 > horizon:  # less than one window of history yet
            return self.level
        c = counters
        delta = HallCounters(c.frames_ok - c0.frames_ok, c.bad_frames - c0.bad_frames, c.bytes_skipped - c0.bytes_skipped,
                             c.missed_frames - c0.missed_frames, c.implausible_frames - c0.implausible_frames)
        level, loss, damage, skip = classify(cfg, delta)
        self.last_window = HealthWindow(t_s, delta.frames_ok, loss, damage, skip, delta.implausible_frames, level)
        if level is None:  # nothing arrived: no evidence either way (nor towards a recovery: its run restarts)
            self._clear_since = None
            return self.level
        if level > self.level:
            self._set(level)
            self._clear_since = None
            return self.level
        clear = classify(cfg, delta, cfg.clear_fraction)[0]
        if clear < self.level:
            if self._clear_since is None:
                self._clear_since, self._clear_level = t0, clear  # the run starts where this window does
            else:
                self._clear_level = max(clear, self._clear_level)
            if t_s - self._clear_since >= cfg.recover_windows * cfg.window_s - 1e-9:
                self._set(self._clear_level)
                self._clear_since = None
        else:
            self._clear_since = None
        return self.level

    def _set(self, level: HallHealth) -> None:
        self.level = level
        self.changed = True
        self.transitions += 1

"""Hall link health: is the Nano's stream good enough to detect impacts with?

Staleness (no frame for `hall_timeout_s`) catches a cut cable; it does not catch a stream that still
delivers frames but too few, or with damage around them: a noisy line (bit flips, inserted bytes,
stray sync words) leaves a sparse, irregular stream on which the arm filter's rates are wrong and
the detector either misses the contact or fires on a gap (issue 12). This module judges the stream
from the decoder's and the pipeline's cumulative counters over fixed windows of host time:

- loss: frames missing by sequence number / (received + missing) (seq-based only, so a late but
  complete burst after a scheduling gap is not loss, and neither is a window in which the frames
  have not arrived yet: a window with no bytes at all says nothing, and a stream that stopped is
  the staleness rule's to judge, arbiter.py);
- damage: CRC/reserved-bit failures and skipped bytes per frame received;
- implausible: frames the pipeline rejected as physically impossible (rail values, jumps).

Levels GOOD < DEGRADED < BAD. A worse window takes effect at once; a better level needs
`recover_windows` consecutive windows at that level or better (hysteresis: one warning when the
fault starts, one when it has cleared, no flapping in between). Pure: time is passed in.
"""
from __future__ import annotations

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
    degraded_damage: float = 0.02
    bad_damage: float = 0.2
    #: skipped bytes per frame received (a clean stream skips none once synchronised)
    degraded_skip_bytes: float = 0.5
    bad_skip_bytes: float = 4.0
    recover_windows: int = 10

    def __post_init__(self) -> None:
        require_positive("window_s", self.window_s)
        if self.recover_windows < 1:
            raise ValueError("recover_windows must be >= 1")


@dataclass(frozen=True)
class HallCounters:
    """Cumulative counters of the decoder (frames_ok, bad_frames, bytes_skipped) and the pipeline."""

    frames_ok: int = 0
    bad_frames: int = 0
    bytes_skipped: int = 0
    missed_frames: int = 0
    implausible_frames: int = 0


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


def classify(cfg: HallHealthConfig, delta: HallCounters) -> tuple[HallHealth | None, float, float, float]:
    """Level of one window from the counter increments over it: (level, loss, damage, skip per frame).

    The level is None when nothing at all arrived (no frame, no damaged candidate, no skipped byte):
    such a window is a gap in the companion's reading or a stopped Nano, which staleness judges.
    """
    frames = delta.frames_ok
    if frames == 0 and delta.bad_frames == 0 and delta.bytes_skipped == 0:
        return None, 0.0, 0.0, 0.0
    # Missed frames are known when a later frame arrives (seq numbers), so lateness is never loss.
    sent = frames + delta.missed_frames
    loss = delta.missed_frames / sent if sent else 1.0
    damage = delta.bad_frames / max(frames, 1)
    skip = delta.bytes_skipped / max(frames, 1)
    if loss > cfg.bad_loss or damage > cfg.bad_damage or skip > cfg.bad_skip_bytes:
        return HallHealth.BAD, loss, damage, skip
    if (loss > cfg.degraded_loss or damage > cfg.degraded_damage or skip > cfg.degraded_skip_bytes
            or delta.implausible_frames > 0):
        return HallHealth.DEGRADED, loss, damage, skip
    return HallHealth.GOOD, loss, damage, skip


class HallHealthMonitor:
    """monitor.update(t_s, counters) -> the current level (with hysteresis); `changed` says if it moved."""

    def __init__(self, cfg: HallHealthConfig | None = None) -> None:
        self.cfg = cfg or HallHealthConfig()
        self.level = HallHealth.GOOD
        self.changed = False
        self.last_window: HealthWindow | None = None
        self.transitions = 0
        self._t0: float | None = None
        self._c0 = HallCounters()
        self._better_run = 0

    def update(self, t_s: float, counters: HallCounters) -> HallHealth:
        self.changed = False
        if self._t0 is None:
            self._t0, self._c0 = t_s, counters
            return self.level
        span = t_s - self._t0
        if span < self.cfg.window_s - 1e-9:  # float sums of control periods
            return self.level
        c0 = self._c0
        delta = HallCounters(*(getattr(counters, f) - getattr(c0, f) for f in HallCounters.__dataclass_fields__))
        level, loss, damage, skip = classify(self.cfg, delta)
        self.last_window = HealthWindow(t_s, delta.frames_ok, loss, damage, skip, delta.implausible_frames, level)
        self._t0, self._c0 = t_s, counters
        if level is None:  # nothing arrived: no evidence either way (a recovery run is not broken by it)
            return self.level
        if level > self.level:
            self._set(level)
            self._better_run = 0
        elif level < self.level:
            self._better_run += 1
            if self._better_run >= self.cfg.recover_windows:
                self._set(level)
                self._better_run = 0
        else:
            self._better_run = 0
        return self.level

    def _set(self, level: HallHealth) -> None:
        self.level = level
        self.changed = True
        self.transitions += 1

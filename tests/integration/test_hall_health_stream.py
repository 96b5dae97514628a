"""Hall link health on the real decoder, fed the firmware's frames through a corrupting line."""
import pytest

from arq_contracts.hall_wire import encode_frame
from arq_contracts.types import HallFrame
from arq_experiments.faults import ByteCorruption, CorruptingRelay
from companion.estimation.hall_health import HallCounters, HallHealth, HallHealthMonitor
from companion.hall.codec import FrameDecoder, seq_delta

STEP_S = 0.004  # one companion cycle at 250 Hz: four 1 kHz frames


class _Stream:
    """1 kHz frames -> relay -> FrameDecoder -> counters -> HallHealthMonitor, one call per control step."""

    def __init__(self) -> None:
        self.mon, self.dec = HallHealthMonitor(), FrameDecoder()
        self.seq, self.t_s, self.prev_seq, self.missed = 0, 0.0, None, 0

    def run(self, relay: CorruptingRelay, duration_s: float) -> list[HallHealth]:
        levels = []
        for _ in range(round(duration_s / STEP_S)):
            chunk = b"".join(encode_frame(HallFrame(s % 65536, s * 1000, (500, 510, 520, 530)))
                             for s in range(self.seq, self.seq + 4))
            self.seq += 4
            for f in self.dec.feed(relay(chunk)):
                if self.prev_seq is not None:
                    self.missed += seq_delta(self.prev_seq, f.seq) - 1
                self.prev_seq = f.seq
            self.t_s += STEP_S
            d = self.dec
            levels.append(self.mon.update(self.t_s, HallCounters(d.frames_ok, d.bad_frames, d.bytes_skipped, self.missed)))
        return levels


CLEAN = ByteCorruption()


@pytest.mark.parametrize("flip, insert, sync", [(0.02, 0.15, 0.01), (0.05, 0.2, 0.0), (0.005, 0.0, 0.0), (0.0, 0.02, 0.0)])
def test_corrupted_stream_is_flagged_and_cleared_without_flapping(flip, insert, sync):
    s = _Stream()
    assert set(s.run(CorruptingRelay(CLEAN), 1.0)) == {HallHealth.GOOD}
    levels = s.run(CorruptingRelay(ByteCorruption(flip_prob=flip, insert_prob=insert, sync_prob=sync), seed=1), 3.0)
    assert max(levels) > HallHealth.GOOD
    assert s.mon.transitions <= 2  # at most GOOD -> DEGRADED -> BAD while the fault lasts, never back
    levels = s.run(CorruptingRelay(CLEAN), 3.0)
    assert levels[-1] is HallHealth.GOOD
    assert levels.index(HallHealth.GOOD) * STEP_S >= 0.9  # held for recover_windows (1 s) after it cleared
    assert s.mon.transitions <= 4


def test_clean_stream_never_leaves_good():
    s = _Stream()
    assert set(s.run(CorruptingRelay(CLEAN), 5.0)) == {HallHealth.GOOD} and s.mon.transitions == 0

"""End to end on a real pseudo-terminal: HallEmulator -> PtyHallPort -> HallLink (serial_for_url) -> HallPipeline.

Also unplug/replug: the pty is closed and a new one appears behind the same symlink; the link
reconnects by itself and reports the gap.
"""
import time

import pytest

from companion.estimation.pipeline import HallPipeline
from companion.hall.link import HallLink
from sim_bridge.hall_emulator import HallEmulator, PtyHallPort

L = 0.19


def lengths(t):
    if t < 0.3:
        return [L] * 4
    d = min(0.02, 2.0 * (t - 0.3))  # arms 1 and 2 pushed in at 2 m/s
    return [L - d, L - d, L, L]


def pump(port, emu, t0_s, t1_s, sent):
    """Write the frames of (t0, t1] in 5 ms bursts, paced at ~real time."""
    t = t0_s
    while t < t1_s - 1e-9:
        t = round(t + 0.005, 6)
        frames = emu.sample(t, lengths(t))
        from companion.hall.codec import encode_frame

        port.write(b"".join(encode_frame(f) for f in frames))
        sent.extend(frames)
        time.sleep(0.004)


@pytest.mark.e2e
def test_emulator_pty_link_pipeline_with_replug(tmp_path):
    link_path = tmp_path / "arq-nano"
    emu = HallEmulator(seed=3)
    port = PtyHallPort(link_path)
    link = HallLink(str(link_path), backoff_initial_s=0.02, backoff_max_s=0.1).start(require_connection=True)
    pipe = HallPipeline()
    sent, received, events = [], [], []
    try:
        emu.sample(0.0, lengths(0.0))
        pump(port, emu, 0.0, 0.2, sent)
        time.sleep(0.05)
        received += link.poll()
        port.close()  # unplug
        deadline = time.monotonic() + 5
        while link.stats.connected and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not link.stats.connected
        skipped = emu.sample(0.25, lengths(0.25))  # the Nano keeps sampling while unplugged
        port = PtyHallPort(link_path)  # replug: new pty behind the same path
        while not link.stats.connected and time.monotonic() < deadline:
            time.sleep(0.01)
        assert link.stats.connected
        time.sleep(0.05)
        pump(port, emu, 0.25, 0.5, sent)
        time.sleep(0.05)
        received += link.poll()
    finally:
        link.stop()
        port.close()
    assert [s.frame for s in received] == sent  # every frame written to a connected pty arrives intact
    assert link.stats.bad_frames == 0 and link.stats.reconnects == 1
    gap = link.stats.gaps[0]
    assert gap.duration_s > 0
    for sf in received:
        st, ev = pipe.update(sf)
        if ev:
            events.append((sf.frame.t_us, ev))
    assert pipe.stats.missed_frames == len(skipped)  # the outage appears as missed measurements
    assert len(events) == 1
    t_us, ev = events[0]
    assert 300_000 < t_us <= 305_000 and ev.arms == (1, 2)

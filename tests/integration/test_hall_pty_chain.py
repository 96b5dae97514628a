"""End to end on a real pseudo-terminal: HallEmulator -> PtyHallPort -> HallLink (serial_for_url) -> HallPipeline.

Also unplug/replug: the pty is closed and a new one appears behind the same symlink; the link
reconnects by itself and reports the gap.
"""
import time

import pytest

from companion.estimation.pipeline import HallPipeline
from companion.hall.codec import encode_frame
from companion.hall.link import HallLink
from sim_bridge.hall_emulator import HallEmulator, PtyHallPort

L = 0.19


def lengths(t):
    if t < 0.3:
        return [L] * 4
    d = min(0.02, 2.0 * (t - 0.3))  # arms 1 and 2 pushed in at 2 m/s
    return [L - d, L - d, L, L]


def wait_for(cond, timeout_s=30.0):
    """Poll `cond` until true; the generous timeout only bounds a hang (a loaded CI core is slow)."""
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.002)
    return True


def pump(port, link, emu, t0_s, t1_s, sent):
    """Write the frames of (t0, t1] in 5 ms bursts; each burst once the link has read the last one
    (a pty holds a few kB: writing ahead of a starved reader would drop bytes, not test the link)."""
    t = t0_s
    while t < t1_s - 1e-9:
        t = round(t + 0.005, 6)
        frames = emu.sample(t, lengths(t))
        data = b"".join(encode_frame(f) for f in frames)
        target = link.stats.bytes_read + len(data)
        assert port.write(data) == len(data)
        sent.extend(frames)
        assert wait_for(lambda: link.stats.bytes_read >= target)


def receive(link, received, n):
    """Poll until `n` frames were received in all."""
    return wait_for(lambda: received.extend(link.poll()) or len(received) >= n)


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
        pump(port, link, emu, 0.0, 0.2, sent)
        assert receive(link, received, len(sent))
        port.close()  # unplug
        assert wait_for(lambda: not link.stats.connected)
        skipped = emu.sample(0.25, lengths(0.25))  # the Nano keeps sampling while unplugged
        port = PtyHallPort(link_path)  # replug: new pty behind the same path
        # connected is set after the link flushed its input on open: bytes written from now on are read
        assert wait_for(lambda: link.stats.connected)
        pump(port, link, emu, 0.25, 0.5, sent)
        assert receive(link, received, len(sent))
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

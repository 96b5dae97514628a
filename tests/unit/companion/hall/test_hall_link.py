"""HallLink: decoding off a fake and a loop:// port, injectable clock, socket:// unplug/replug with the gap."""
import socket
import threading
import time

import serial

from companion.hall.codec import encode_frame
from companion.hall.link import HallLink
from arq_contracts.types import HallFrame

FRAMES = [HallFrame(i, 1000 * i, (500 + i % 7, 600, 700, 800)) for i in range(300)]
DATA = b"".join(encode_frame(f) for f in FRAMES)


def wait_for(cond, timeout_s=30.0):
    """Poll `cond` until true; the generous timeout only bounds a hang (a loaded CI core is slow)."""
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > timeout_s:
            return False
        time.sleep(0.005)
    return True


def drain(link, n, got=None):
    """Poll until `n` frames were received in all (the reader counts a chunk's frames in stats
    before it queues them, so stats.frames_ok alone does not mean poll() has them all)."""
    got = [] if got is None else got
    wait_for(lambda: got.extend(link.poll()) or len(got) >= n)
    return got


class FakePort:
    """Serves `chunks` one read at a time, then raises as an unplugged adapter does."""

    def __init__(self, chunks):
        self.chunks = list(chunks)
        self.in_waiting = 0

    def reset_input_buffer(self):
        pass

    def read(self, n):
        if self.chunks:
            return self.chunks.pop(0)
        raise serial.SerialException("device disconnected")

    def close(self):
        pass


def test_fake_port_chunks_garbage_and_clock_stamps():
    chunks = [b"\x00\xa5junk", DATA[:7], DATA[7:2000], DATA[2000:]]
    ticks = iter(range(1, 1000))
    opened = []

    def opener(url, baud, timeout):
        opened.append((url, baud))
        if len(opened) > 1:
            raise serial.SerialException("gone")
        return FakePort(chunks)

    link = HallLink("fake://", clock=lambda: float(next(ticks)), opener=opener, backoff_initial_s=0.01)
    link.start()
    try:
        got = drain(link, len(FRAMES))
        # the read error after the last chunk and the failed reopen come after the frames
        assert wait_for(lambda: link.stats.open_failures >= 1)
    finally:
        link.stop()
    assert [s.frame for s in got] == FRAMES
    assert all(a.t_s <= b.t_s for a, b in zip(got, got[1:]))  # stamped by the injected clock
    assert link.stats.bytes_skipped >= 5 and opened[0][1] == 1_000_000
    assert link.stats.open_failures >= 1 and "gone" in link.stats.last_error


def test_loop_url_and_poll_never_blocks():
    link = HallLink("loop://")
    link.start(require_connection=True)
    try:
        assert link.poll() == []  # returns at once while the reader sits in read()
        link._port.write(DATA)  # loop:// echoes what is written
        assert [s.frame for s in drain(link, len(FRAMES))] == FRAMES
    finally:
        link.stop()


def test_queue_is_bounded():
    ports = iter([FakePort([DATA])])
    link = HallLink("fake://", opener=lambda *a: next(ports), max_queue=100)
    link.start()
    try:
        # frames_dropped reaches 200 only once the whole chunk is queued and the queue trimmed
        assert wait_for(lambda: link.stats.frames_dropped == 200)
        assert len(link.poll()) == 100 and link.stats.frames_dropped == 200
    finally:
        link.stop()


def test_socket_unplug_replug_reports_the_gap():
    srv = socket.socket()
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", 0))
    srv.listen(2)
    port = srv.getsockname()[1]
    conns = []

    def accept_two():
        for _ in range(2):
            c, _ = srv.accept()
            conns.append(c)

    th = threading.Thread(target=accept_two, daemon=True)
    th.start()
    link = HallLink(f"socket://127.0.0.1:{port}", backoff_initial_s=0.02, backoff_max_s=0.1)
    link.start()
    try:
        # accepted is not enough: the link flushes its input once connected (reset_input_buffer),
        # so send only after it counts the connection, or the bytes may be flushed
        assert wait_for(lambda: len(conns) == 1 and link.stats.connects == 1)
        conns[0].sendall(DATA[: 150 * 18 + 5])  # 150 frames and a partial one
        got = drain(link, 150)
        conns[0].close()  # unplug
        assert wait_for(lambda: len(conns) == 2 and link.stats.reconnects == 1)  # reconnected by itself
        conns[1].sendall(DATA[150 * 18:])
        got = [s.frame for s in drain(link, 300, got)]
    finally:
        link.stop()
        for c in conns:
            c.close()
        srv.close()
    assert got == FRAMES  # the partial frame before the unplug was discarded, nothing else lost
    assert link.stats.reconnects == 1 and len(link.stats.gaps) == 1
    assert link.stats.last_gap_s >= 0.0 and "read" in link.stats.gaps[0].reason

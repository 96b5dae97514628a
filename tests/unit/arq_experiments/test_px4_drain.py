"""The PX4 lockstep's telemetry drain: what is queued when the answer is in, plus what a still
runnable PX4 MAVLink sender thread sends, read through a preallocated buffer; and the thread probe."""
import socket
import subprocess
import sys
import threading
import time

import pytest

from arq_experiments.px4_lockstep import drain_udp
from sim_bridge.px4sitl.process import ThreadProbe


@pytest.fixture
def udp_pair():
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.setblocking(False)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    yield tx, rx, rx.getsockname()
    tx.close()
    rx.close()


def test_drain_takes_what_is_queued_without_waiting(udp_pair):
    tx, rx, addr = udp_pair
    for k in range(3):
        tx.sendto(bytes([k]) * 100, addr)
    time.sleep(0.01)
    t0 = time.monotonic()
    data = drain_udp(rx, sender_busy=lambda: False, buf=bytearray(64))  # datagrams larger than buf: cut, as recv(64) would
    assert data == b"".join(bytes([k]) * 64 for k in range(3))
    assert time.monotonic() - t0 < 0.0005  # no quiet window
    assert drain_udp(rx, sender_busy=lambda: False) == b""


def test_drain_waits_while_a_sender_is_busy(udp_pair):
    tx, rx, addr = udp_pair
    calls = []

    def busy() -> bool:  # the sender still runs once, and sends meanwhile
        calls.append(1)
        if len(calls) == 1:
            tx.sendto(b"late", addr)
            return True
        return False

    assert drain_udp(rx, sender_busy=busy) == b"late" and len(calls) == 2


def test_drain_without_a_probe_waits_for_a_quiet_socket(udp_pair):
    tx, rx, addr = udp_pair
    threading.Timer(0.0002, lambda: tx.sendto(b"b", addr)).start()
    tx.sendto(b"a", addr)
    assert drain_udp(rx, quiet_s=0.02) == b"ab"


def _named_child(name: str, body: str) -> subprocess.Popen:
    code = f"import ctypes, sys, time; ctypes.CDLL(None).prctl(15, {name.encode()!r}, 0, 0, 0); print(flush=True); {body}"
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE)
    p.stdout.readline()  # named
    return p


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc thread states are Linux's")
def test_thread_probe_tells_a_runnable_thread_from_a_sleeping_one():
    spinning = _named_child("probe_spin", "\nwhile True: pass")
    sleeping = _named_child("probe_sleep", "time.sleep(30)")
    try:
        busy, idle = ThreadProbe(spinning.pid, "probe_"), ThreadProbe(sleeping.pid, "probe_")
        assert busy.names == ["probe_spin"] and idle.names == ["probe_sleep"]
        assert all(busy.runnable() for _ in range(20))  # running or waiting for a core: R either way
        t_end = time.monotonic() + 2.0
        while idle.runnable() and time.monotonic() < t_end:  # from its print into its sleep
            time.sleep(0.01)
        assert not any(idle.runnable() for _ in range(20))
        assert not ThreadProbe(spinning.pid, "no_such_thread")
        spinning.kill()
        spinning.wait()
        assert not busy.runnable()  # an exited thread is not runnable (its stat reads fail or say Z)
        busy.close()
        idle.close()
    finally:
        for p in (spinning, sleeping):
            p.kill()
            p.wait()

"""Who `arq-sim serve` answers: strangers, garbage and truncated datagrams on real UDP sockets.

Like PX4, a link answers the sender of its first valid MAVLink message (its partner). A datagram
from another local port must change nothing the partner receives: garbage never re-targets the
link, valid messages from a stranger are handled (and logged) but replies keep going to the
partner, and with signing a stranger's datagrams are dropped. A truncated datagram costs at most
itself: the commands in the datagrams after it are all answered.
"""
from __future__ import annotations

import os
import random
import socket
import time

import pytest
from pymavlink import mavutil

from _serve_helpers import serve

pytestmark = pytest.mark.e2e
M = mavutil.mavlink
KEY = bytes(range(32))


class _Client:
    """A pymavlink client listening where serve sends (as MAVSDK/pymavlink do with PX4 SITL)."""

    def __init__(self, port: int, key: bytes | None = None):
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
        if key is not None:
            self.conn.setup_signing(key, sign_outgoing=True)
        self.acks: list = []
        self.lpos_t: list[float] = []  # arrival times of LOCAL_POSITION_NED
        self.hb = None

    def pump(self, seconds: float) -> None:
        t_end = time.monotonic() + seconds
        while True:
            m = self.conn.recv_match(blocking=True, timeout=max(0.001, t_end - time.monotonic()))
            if m is not None:
                t = m.get_type()
                if t == "COMMAND_ACK":
                    self.acks.append(m)
                elif t == "LOCAL_POSITION_NED":
                    self.lpos_t.append(time.monotonic())
                elif t == "HEARTBEAT":
                    self.hb = m
            if time.monotonic() >= t_end:
                return

    def command(self, cmd: int, *params: float, timeout_s: float = 3.0) -> int:
        p = list(params) + [0.0] * (7 - len(params))
        n0 = len(self.acks)
        self.conn.mav.command_long_send(1, 1, cmd, 0, *p)
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            self.pump(0.05)
            for a in self.acks[n0:]:
                if a.command == cmd:
                    return a.result
        raise AssertionError(f"no COMMAND_ACK for {cmd}")

    def hover(self, seconds: float) -> None:
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            self.conn.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x09F8, 0, 0, -1.0,
                                                             0, 0, 0, 0, 0, 0, 0.0, 0)
            self.pump(0.04)

    def serve_address(self) -> tuple[str, int]:
        (addr,) = self.conn.clients  # pymavlink's udpin: the senders it heard (serve's one link socket)
        return addr

    def take_off(self) -> None:
        assert self.conn.wait_heartbeat(timeout=10) is not None
        self.hover(0.6)
        assert self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        assert self.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0) == M.MAV_RESULT_ACCEPTED
        self.hover(2.0)

    def flying_offboard(self) -> bool:
        hb = self.hb
        return bool(hb and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
                    and mavutil.interpret_px4_mode(hb.base_mode, hb.custom_mode) == "OFFBOARD")


def _stranger(source_system: int = 42, key: bytes | None = None):
    """A UDP socket on another local port with its own MAVLink encoder."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)

    class _Buf:
        def write(self, b):  # pymavlink's send() target; we send the packed bytes ourselves
            pass

    mav = M.MAVLink(_Buf(), srcSystem=source_system, srcComponent=190)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = int((time.time() - 1420070400) * 100_000)
    return sock, mav


def _received(sock: socket.socket) -> int:
    n = 0
    while True:
        try:
            n += len(sock.recv(65535))
        except BlockingIOError:
            return n


def _max_gap_s(times: list[float], t0: float, t1: float) -> float:
    sel = [t0] + [t for t in times if t0 <= t <= t1] + [t1]
    return max(b - a for a, b in zip(sel, sel[1:]))


def test_a_stranger_and_garbage_change_nothing_the_partner_receives(tmp_path):
    rng = random.Random(7)
    with serve(robot="quad", duration_s=60, tmp_path=tmp_path) as (proc, port, _):
        c = _Client(port)
        c.take_off()
        assert c.flying_offboard()
        sock, mav = _stranger()
        target = c.serve_address()
        n_before = len(c.lpos_t)
        t0 = time.monotonic()
        t_end = t0 + 3.0
        sent = 0
        while time.monotonic() < t_end:  # 3 s of a stranger: garbage, truncated packets, valid heartbeats
            hb = mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(mav)
            for data in (os.urandom(rng.randint(1, 300)), hb[: rng.randint(1, len(hb) - 1)], hb,
                         bytes([0xFD, 0xFF]) + os.urandom(8)):
                sock.sendto(data, target)
                sent += 1
            c.hover(0.04)
        t1 = time.monotonic()
        c.hover(0.5)
        # the partner kept its telemetry: LOCAL_POSITION_NED at its rate, no gap, still flying
        during = [t for t in c.lpos_t[n_before:] if t0 <= t <= t1]
        assert len(during) >= 0.7 * 30 * (t1 - t0), (len(during), t1 - t0)
        assert _max_gap_s(c.lpos_t, t0, t1) < 0.3
        assert c.flying_offboard()
        # ... and the stranger got nothing, though its heartbeats were valid
        assert sent > 100 and _received(sock) == 0
        sock.close()
        # a stranger's valid command is handled as PX4 handles it: the reply goes to the partner
        sock, mav = _stranger(source_system=43)
        n0 = len(c.acks)
        sock.sendto(mav.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0).pack(mav), target)
        c.hover(0.5)
        assert [(a.command, a.target_system) for a in c.acks[n0:]] == [(M.MAV_CMD_REQUEST_MESSAGE, 43)]
        assert _received(sock) == 0 and c.flying_offboard()
        sock.close()
    err = proc.stderr_text
    assert err.count("not the partner") == 2, err[-2000:]  # one line per stranger, not per datagram
    assert "offboard signal lost" not in err


def test_a_truncated_datagram_costs_at_most_itself(tmp_path):
    with serve(robot="quad", duration_s=30, tmp_path=tmp_path) as (proc, port, _):
        c = _Client(port)
        assert c.conn.wait_heartbeat(timeout=10) is not None
        c.pump(0.3)
        target = c.serve_address()
        for truncated in (bytes([0xFD, 0xFF, 0, 0, 0, 255, 190, 0x4C, 0, 0]) + bytes(10),  # says 255 bytes follow
                          os.urandom(7), bytes([0xFE, 0xFF, 0, 255, 190])):  # MAVLink 1, 255 bytes
            n0 = len(c.acks)
            c.conn.port.sendto(truncated, target)
            for _ in range(6):  # six commands, one datagram each, right after it
                c.conn.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                             M.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)
                c.pump(0.02)
            c.pump(0.5)
            acks = [a for a in c.acks[n0:] if a.command == M.MAV_CMD_REQUEST_MESSAGE]
            assert len(acks) == 6, (truncated.hex(), len(acks))
    assert proc.returncode == 0


def test_with_signing_a_stranger_is_dropped_even_with_the_key(tmp_path):
    key_file = tmp_path / "key"
    key_file.write_bytes(KEY)
    with serve("--signing-key", str(key_file), robot="quad", duration_s=30, tmp_path=tmp_path) as (proc, port, _):
        c = _Client(port, key=KEY)
        assert c.conn.wait_heartbeat(timeout=10) is not None
        assert c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION) == M.MAV_RESULT_ACCEPTED
        target = c.serve_address()
        for key in (KEY, None):  # an authenticated stranger and an unsigned one
            sock, mav = _stranger(source_system=44, key=key)
            n0 = len(c.acks)
            for _ in range(3):
                sock.sendto(mav.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                                    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0).pack(mav),
                            target)
            c.pump(0.6)
            assert [a for a in c.acks[n0:] if a.target_system == 44] == []
            assert _received(sock) == 0
            sock.close()
        # the partner still commands it
        assert c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION) == M.MAV_RESULT_ACCEPTED
    assert "(signing on)" in proc.stderr_text

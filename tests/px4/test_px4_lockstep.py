"""Lockstep with real PX4: its clock is ours (it stops when we stop), and its failures are one line."""
import os
import signal
import socket
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from sim_bridge.px4sitl.process import Px4Error
from sim_bridge.px4sitl.session import Px4Sitl, Px4SitlConfig
from sim_bridge.px4sitl.ulog import read_topic

pytestmark = [pytest.mark.px4]


def _boot_ms(sock: socket.socket, parser, wall_s: float) -> list[int]:
    """time_boot_ms of every message PX4 sends on its offboard link within wall_s."""
    out = []
    t_end = time.monotonic() + wall_s
    while time.monotonic() < t_end:
        sock.settimeout(max(0.001, t_end - time.monotonic()))
        try:
            data = sock.recv(65535)
        except socket.timeout:
            break
        for m in parser.parse_buffer(data) or ():
            if hasattr(m, "time_boot_ms"):
                out.append(int(m.time_boot_ms))
    return out


def test_px4_time_is_our_time_and_stops_with_us(px4_build, tmp_path):
    with Px4Sitl(px4_build, Px4SitlConfig(robot="quad", instances=(1, 9)), tmp_path / "px4") as s:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)  # 1 s of telemetry unread
        sock.bind(("127.0.0.1", s.offboard_port))
        parser = mavlink2.MAVLink(None)
        try:
            s.world.advance(0.5)
            # our clock stops: PX4's stops too (its MAVLink thread sleeps on its clock, so it sends
            # nothing new, or nothing later than our last HIL_SENSOR)
            _boot_ms(sock, parser, 0.3)  # what was in flight
            t_ours_ms = s.world.t_s * 1000.0
            paused = _boot_ms(sock, parser, 1.5)
            assert all(v <= t_ours_ms + 1 for v in paused), (max(paused), t_ours_ms)
            # and moves with ours again: 1 s of our time is 1 s of PX4's
            s.world.advance(1.0)
            after = _boot_ms(sock, parser, 1.0)
            assert after and t_ours_ms + 950 <= max(after) <= t_ours_ms + 1000 + 1
            assert s.bridge.last.time_us == pytest.approx(s.world.t_s * 1e6 - 4000, abs=4000)
        finally:
            sock.close()
    # PX4's log runs on the same clock
    st = read_topic(s.process.ulogs[0], "sensor_combined", ("accelerometer_m_s2[2]",))
    assert st["t_s"][-1] == pytest.approx(s.world.t_s, abs=0.05)


def test_px4_killed_mid_run_is_a_clear_error(px4_build, tmp_path):
    with Px4Sitl(px4_build, Px4SitlConfig(robot="quad", instances=(1, 9)), tmp_path / "px4") as s:
        s.world.advance(0.2)
        os.kill(s.process.proc.pid, signal.SIGKILL)
        t0 = time.monotonic()
        with pytest.raises(Px4Error) as e:
            s.world.advance(10.0)
        assert time.monotonic() - t0 < 15.0  # no hang
        msg = str(e.value)
        assert "\n" not in msg and ("exited with code -9" in msg or "closed the simulator link" in msg)
        assert "px4.log" in msg


def test_two_runs_at_once_get_their_own_instances(px4_build, tmp_path):
    cfg = Px4SitlConfig(robot="quad", instances=(1, 9))
    with Px4Sitl(px4_build, cfg, tmp_path / "a") as a, Px4Sitl(px4_build, cfg, tmp_path / "b") as b:
        assert a.instance != b.instance and a.offboard_port != b.offboard_port
        a.world.advance(0.2)
        b.world.advance(0.2)
        assert a.bridge.stats.answers > 0 and b.bridge.stats.answers > 0

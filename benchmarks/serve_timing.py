"""Real-time pacing of `arq-sim serve` with a companion streaming setpoints at 250 Hz.

Starts `arq-sim serve --robot arq` (real sockets, real pty), connects a pymavlink client that asks
for ATTITUDE_QUATERNION, LOCAL_POSITION_NED and HIGHRES_IMU at 250 Hz (SET_MESSAGE_INTERVAL),
arms, enters OFFBOARD and streams SET_POSITION_TARGET_LOCAL_NED at 250 Hz while hovering, and
drains the Hall pty. Prints the telemetry rates the client measured against their nominal rates,
the inter-arrival jitter, and the server's own report of how far physics steps ran behind the wall
clock (percentiles). Usage: python benchmarks/serve_timing.py [--seconds 20] [--robot arq]
"""
from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as M

REPO = Path(__file__).resolve().parents[1]
FAST = {M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 250.0, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 250.0,
        M.MAVLINK_MSG_ID_HIGHRES_IMU: 250.0}
NOMINAL = {"HEARTBEAT": 1.0, "ATTITUDE": 100.0, "ATTITUDE_QUATERNION": 250.0, "LOCAL_POSITION_NED": 250.0,
           "HIGHRES_IMU": 250.0, "ODOMETRY": 30.0, "SYS_STATUS": 5.0, "EXTENDED_SYS_STATE": 5.0}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--robot", choices=["arq", "quad"], default="arq")
    args = ap.parse_args()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    link = f"/tmp/arq_serve_timing_{os.getpid()}.pty"
    cmd = [sys.executable, "-m", "arq_experiments.cli", "serve", "--robot", args.robot, "--mavlink", f"udp://127.0.0.1:{port}",
           "--mavlink-bind", "udp://127.0.0.1:0", "--gcs", "none", "--hall-link", link,
           "--duration", str(args.seconds + 4.0)]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    mav = M.MAVLink(None, 255, 190)
    sock.settimeout(20)
    data, peer = sock.recvfrom(65535)
    sock.setblocking(False)
    hall_fd = None
    for _ in range(50):
        if os.path.exists(link):
            hall_fd = os.open(link, os.O_RDONLY | os.O_NONBLOCK)
            break
        time.sleep(0.05)

    def send(msg):
        sock.sendto(msg.pack(mav), peer)

    for mid, hz in FAST.items():
        send(mav.command_long_encode(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mid, 1e6 / hz, 0, 0, 0, 0, 0))
    arrivals: dict[str, list[float]] = {}
    hall_bytes = 0
    t0 = time.monotonic()
    next_sp = t0
    armed = offboard = False
    t_measure0 = t0 + 3.0  # after arming/climb start and the rate changes took effect
    while time.monotonic() - t0 < args.seconds + 3.0:
        now = time.monotonic()
        if now >= next_sp:
            send(mav.set_position_target_local_ned_encode(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x09F8, 0, 0, -1.0,
                                                          0, 0, 0, 0, 0, 0, 0.0, 0))
            next_sp += 1.0 / 250.0
            if not armed and now - t0 > 0.3:
                send(mav.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
                armed = True
            if not offboard and now - t0 > 0.5:
                send(mav.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0))
                offboard = True
        try:
            data, _ = sock.recvfrom(65535)
            t_rx = time.monotonic()
            if t_rx >= t_measure0:
                for m in mav.parse_buffer(data) or []:
                    arrivals.setdefault(m.get_type(), []).append(t_rx)
            else:
                mav.parse_buffer(data)
        except BlockingIOError:
            time.sleep(0.0002)
        if hall_fd is not None:
            try:
                hall_bytes += len(os.read(hall_fd, 65536))
            except BlockingIOError:
                pass
    window = time.monotonic() - t_measure0
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=15)
    sock.close()
    if hall_fd is not None:
        os.close(hall_fd)

    print(f"serve_timing: robot {args.robot}, companion streaming 250 Hz position setpoints, window {window:.1f} s")
    print(f"{'message':22s} {'nominal Hz':>10s} {'measured Hz':>11s} {'error %':>8s} {'gap p50 ms':>10s} {'gap p99 ms':>10s} {'gap max ms':>10s}")
    for name, hz in NOMINAL.items():
        ts = np.array(arrivals.get(name, []))
        rate = len(ts) / window
        gaps = np.diff(ts) * 1e3 if len(ts) > 2 else np.array([np.nan])
        print(f"{name:22s} {hz:10.1f} {rate:11.2f} {100 * (rate - hz) / hz:8.2f} {np.percentile(gaps, 50):10.2f} "
              f"{np.percentile(gaps, 99):10.2f} {np.max(gaps):10.2f}")
    print(f"Hall bytes read from the pty: {hall_bytes} ({hall_bytes / 18 / (args.seconds + 3.0):.0f} frames/s incl. start-up)")
    last = [l for l in out.splitlines() if l.startswith("arq-sim serve: stopped")]
    print("server:", last[-1] if last else out.strip()[-300:])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

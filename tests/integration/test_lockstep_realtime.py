"""The same scripted flight in lockstep and against `arq-sim serve` in real time gives the same flight.

Both runs use one World configuration and seed; the client script is clocked by vehicle time (the
time_boot_ms of the telemetry), so the only difference is when the bytes arrive: a few ms of
transport and scheduling in real time. The trajectories must agree to a few centimetres.
"""
from __future__ import annotations

import csv
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as M

from arq_experiments.demo import free_udp_port
from sim_bridge.lockstep import Lockstep
from test_lockstep import ScriptedClient, hover_then_step, run_lockstep

REPO = Path(__file__).resolve().parents[2]
T_END_S = 6.0


def _realtime_run(tmp_path: Path) -> np.ndarray:
    port = free_udp_port()
    truth = tmp_path / "truth.csv"
    cmd = [sys.executable, "-m", "arq_experiments.cli", "serve", "--robot", "quad", "--seed", "0",
           "--mavlink", f"udp://127.0.0.1:{port}", "--mavlink-bind", "udp://127.0.0.1:0", "--gcs", "none",
           "--truth-log", str(truth), "--duration", str(T_END_S + 5)]
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.settimeout(180.0)  # start-up: imports and the JIT warm-up (a numba cache rebuild can take a minute)
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    client = ScriptedClient(hover_then_step)
    try:
        data, peer = sock.recvfrom(65535)  # first HEARTBEAT: now we know the vehicle's address
        client.feed(data)
        # fine vehicle clock: ATTITUDE_QUATERNION at 500 Hz (every physics step pair)
        sock.sendto(client.mav.command_long_encode(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                   M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, 2000, 0, 0, 0, 0, 0).pack(client.mav), peer)
        t_vehicle = 0.0
        sock.setblocking(False)
        t_wall_end = time.monotonic() + T_END_S + 10
        while t_vehicle < T_END_S and time.monotonic() < t_wall_end:
            try:
                data, peer = sock.recvfrom(65535)
            except BlockingIOError:
                time.sleep(0.0005)
                continue
            for m in client.mav.parse_buffer(data) or []:
                client.last[m.get_type()] = m
                if hasattr(m, "time_boot_ms"):
                    t_vehicle = max(t_vehicle, m.time_boot_ms / 1000.0)
            for pkt in client.due(t_vehicle):
                sock.sendto(pkt, peer)
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=10)
        sock.close()
    assert proc.returncode == 0, proc.stderr.read()
    with open(truth) as f:
        rows = list(csv.reader(f))
    return np.array([[float(v) for v in r] for r in rows[1:]])


@pytest.mark.e2e
@pytest.mark.slow  # ~13 s: 6 s of real-time flight plus start-up; the lockstep == serve evidence
def test_lockstep_and_real_time_runs_of_the_same_script_agree(tmp_path):
    rt = _realtime_run(tmp_path)
    ls = Lockstep(robot="quad", seed=0)
    samples = {}
    run_lockstep(ls, ScriptedClient(hover_then_step), T_END_S, dt_s=0.002,
                 on_step=lambda s: samples.__setitem__(round(s.t_s, 3), s.truth.pos_nwu_m) if round(s.t_s * 1000) % 100 == 0 else None)
    worst = 0.0
    n = 0
    for row in rt:
        t = round(row[0], 3)
        if t in samples and t <= T_END_S:
            worst = max(worst, float(np.max(np.abs(np.array(samples[t]) - row[1:4]))))
            n += 1
    print(f"lockstep vs real time: {n} samples, max |dp| = {worst * 1000:.1f} mm")
    assert n >= 50  # compared every 0.1 s over the flight
    final_ls = np.array(samples[T_END_S])
    assert final_ls[2] == pytest.approx(1.0, abs=0.1) and final_ls[0] > 0.3  # it flew the script
    assert worst < 0.03, f"lockstep vs real time differ by up to {worst * 100:.1f} cm"

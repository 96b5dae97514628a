"""PX4's own lockstep floor: how fast PX4 SITL steps with an instant simulator.

PX4 boots on our physics as usual (Px4Sitl: parameters, EKF2 aligned on the mocap), then gets N
pre-encoded steps of the resting robot (HIL_SENSOR with our IMU model's noise, ODOMETRY at 200 Hz,
ground truth at 50 Hz: what the bridge sends, computed before the clock starts) and each step
waits for PX4's HIL_ACTUATOR_CONTROLS. PX4's telemetry is drained unparsed. Prints PX4's
turnaround per step (HIL_SENSOR sent -> answer in), its CPU per simulated second (by thread, from
/proc; 10 ms clock ticks) and the real-time factor PX4 alone allows on this machine.

    .venv/bin/python benchmarks/px4_instant.py [--px4 DIR] [--steps N] [--instances FIRST-LAST]
"""
from __future__ import annotations

import argparse
import glob
import os
import select
import socket
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from arq_contracts.errors import UserError  # noqa: E402
from sim_bridge.dynamics.state import OMEGA, POS, QUAT, VEL  # noqa: E402
from sim_bridge.px4sitl.locate import locate_px4  # noqa: E402
from sim_bridge.px4sitl.session import MocapRoute, Px4Sitl, Px4SitlConfig  # noqa: E402


def thread_cpu_s(pid: int) -> dict[tuple[str, str], float]:
    out = {}
    for task in glob.glob(f"/proc/{pid}/task/*"):
        try:
            with open(f"{task}/stat") as f:
                st = f.read()
        except OSError:
            continue
        fields = st.rsplit(")", 1)[1].split()
        out[(st[st.index("(") + 1:st.rindex(")")], task)] = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--px4")
    ap.add_argument("--steps", type=int, default=10000)
    ap.add_argument("--instances", default="0-9", help="PX4 instance indices to choose from, FIRST-LAST")
    a = ap.parse_args()
    try:
        build = locate_px4(a.px4)
    except UserError as exc:
        print(f"px4_instant: skipped: {exc}")
        return 0
    first, last = (int(v) for v in a.instances.split("-"))
    cfg = Px4SitlConfig(robot="arq", instances=(first, last), mocap_route=MocapRoute.DIRECT)
    with Px4Sitl(build, cfg, Path(tempfile.mkdtemp(prefix="arq-px4-instant-"))) as s:
        w, b = s.world, s.bridge
        tel = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        tel.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        tel.bind(("127.0.0.1", s.offboard_port))
        tel.setblocking(False)
        x, t, dt = w.state.x.copy(), w.t_s, b.cfg.step_s
        hz = w.cfg.physics_hz
        sub = round(dt * hz)
        frames = []
        for k in range(a.steps):  # what the bridge would send for the robot at rest
            tk = t + k * dt
            for j in range(sub):
                if (w.k + sub * k + j) % w._mocap_div == 0:
                    b.mocap.capture(tk + j / hz, x[POS].tolist(), x[VEL].tolist(), x[QUAT].tolist())
            imu = w.imu.sample(tk, x[QUAT], np.zeros(3), x[OMEGA])
            frames.append((int(round(tk * 1e6)), b.link.encode(b.sensor_messages(tk, imu, x, np.zeros(3)))))
            b._k += 1
        conn, parser, pid = b.link.conn, b.link._parser, s.process.proc.pid
        turn, tel_bytes = [], 0
        th0, c0, w0 = thread_cpu_s(pid), time.process_time(), time.monotonic()
        for t_us, data in frames:
            a0 = time.perf_counter()
            conn.sendall(data)
            answered = False
            while not answered:
                if not select.select([conn], [], [], 3.0)[0]:
                    raise UserError("PX4 stopped answering")
                for m in parser.parse_buffer(conn.recv(65536)) or ():
                    answered |= m.get_type() == "HIL_ACTUATOR_CONTROLS" and m.time_usec >= t_us
            turn.append(time.perf_counter() - a0)
            try:
                while True:
                    tel_bytes += len(tel.recv(65536))
            except BlockingIOError:
                pass
        wall, ours = time.monotonic() - w0, time.process_time() - c0
        th1 = thread_cpu_s(pid)
        tel.close()
    sim = a.steps * dt
    px4 = sum(v - th0.get(k, 0.0) for k, v in th1.items())
    by_name: dict[str, float] = {}
    for k, v in th1.items():
        by_name[k[0]] = by_name.get(k[0], 0.0) + v - th0.get(k, 0.0)
    tr = np.asarray(turn) * 1e6
    print(f"PX4 with an instant simulator: {a.steps} steps = {sim:.1f} s simulated in {wall:.2f} s wall = "
          f"{sim / wall:.1f}x real time")
    print(f"  PX4's turnaround (HIL_SENSOR sent -> HIL_ACTUATOR_CONTROLS in): median {np.median(tr):.0f} us, "
          f"p90 {np.percentile(tr, 90):.0f} us, p99 {np.percentile(tr, 99):.0f} us "
          f"-> at most {1e6 * dt / np.median(tr):.1f}x real time with a simulator that costs nothing")
    print(f"  PX4 CPU {1000 * px4 / sim:.0f} ms per simulated s ({1e6 * px4 / a.steps:.0f} us per step); "
          f"this process {1000 * ours / sim:.0f} ms per simulated s; PX4's telemetry {tel_bytes / sim / 1000:.1f} kB/s")
    print("  PX4 CPU by thread [ms per simulated s]: " + ", ".join(
        f"{n} {1000 * v / sim:.0f}" for n, v in sorted(by_name.items(), key=lambda kv: -kv[1]) if v > 0))
    print(f"  machine load (1 min): {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

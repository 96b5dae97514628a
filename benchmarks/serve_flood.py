"""`arq-sim serve` under a MAVLink flood: does the simulation keep real time, and does the offboard
failsafe stay quiet while the client's setpoints never stop? (issue 12, item 3)

Starts `arq-sim serve --robot quad --world empty`, a normal offboard client (pymavlink, 20 Hz
SET_POSITION_TARGET_LOCAL_NED hover at 1 m, armed in OFFBOARD), and once it hovers a flooding sender
process: valid MAVLink at --rate messages/s (0: as fast as it can) for --seconds. `--from client`
floods from the client's own address (the flooder shares the client's socket, as in the issue),
`--from stranger` from another port. `--message setpoint` floods the client's own hover setpoint,
`heartbeat` a GCS heartbeat (then only the client's 20 Hz setpoints keep the offboard signal alive).
Prints the sim's real-time factor during the flood (from ATTITUDE.time_boot_ms), the heartbeat rate
the client saw, any failsafe or mode change, and serve's own pacing summary.

Usage: python benchmarks/serve_flood.py [--seconds 10] [--rate 100000] [--from client|stranger]
       [--message setpoint|heartbeat] [--json]
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as M

REPO = Path(__file__).resolve().parents[1]
OFFBOARD_WORD = 6 << 16  # PX4 custom_mode: main mode 6, sub 0
HOVER_NED = (0.0, 0.0, -1.0)
SETPOINT_HZ = 20.0


def _packed(kind: str, mav: M.MAVLink) -> bytes:
    if kind == "setpoint":
        return mav.set_position_target_local_ned_encode(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x09F8, *HOVER_NED,
                                                        0, 0, 0, 0, 0, 0, 0.0, 0).pack(mav)
    return mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE).pack(mav)


def flooder(fd: int, host: str, port: int, rate: float, seconds: float, kind: str) -> None:
    """The flooding process: `fd` >= 0 is the client's socket (its address), -1 a socket of its own.
    Prints how many datagrams it sent and over how long."""
    sock = socket.socket(fileno=fd) if fd >= 0 else socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    data = _packed(kind, M.MAVLink(None, 255, 190))
    dest = (host, port)
    sent = 0
    t0 = time.monotonic()
    t_end = t0 + seconds
    while True:
        now = time.monotonic()
        if now >= t_end:
            break
        due = 200 if rate <= 0 else int(rate * (now - t0)) - sent
        if due <= 0:
            time.sleep(0.0002)
            continue
        for _ in range(min(due, 1000)):
            try:
                sock.sendto(data, dest)
                sent += 1
            except (BlockingIOError, ConnectionRefusedError):
                pass  # the socket is shared and non-blocking, or serve is gone: keep the pace
    print(json.dumps({"sent": sent, "seconds": time.monotonic() - t0}), flush=True)


class Client:
    """The normal offboard client: 20 Hz setpoints; records what serve sends."""

    def __init__(self, sock: socket.socket):
        self.sock = sock
        self.mav = M.MAVLink(None, 255, 190)
        self.peer: tuple[str, int] | None = None
        self.heartbeats: list[tuple[float, int, int]] = []  # (wall, custom_mode, base_mode)
        self.attitude: list[tuple[float, int]] = []  # (wall, time_boot_ms)
        self.statustext: list[tuple[float, str]] = []
        self.acks: list = []
        self._next_sp = time.monotonic()

    def send(self, msg) -> None:
        if self.peer is not None:
            self.sock.sendto(msg.pack(self.mav), self.peer)

    def pump(self, seconds: float) -> None:
        t_end = time.monotonic() + seconds
        while True:
            now = time.monotonic()
            if now >= t_end:
                return
            if now >= self._next_sp and self.peer is not None:
                self.sock.sendto(_packed("setpoint", self.mav), self.peer)
                self._next_sp = max(self._next_sp + 1.0 / SETPOINT_HZ, now - 0.5 / SETPOINT_HZ)
            try:
                data, addr = self.sock.recvfrom(65535)
            except BlockingIOError:
                time.sleep(0.0005)
                continue
            self.peer = self.peer or addr[:2]
            t = time.monotonic()
            for m in self.mav.parse_buffer(data) or []:
                typ = m.get_type()
                if typ == "HEARTBEAT":
                    self.heartbeats.append((t, m.custom_mode, m.base_mode))
                elif typ == "ATTITUDE":
                    self.attitude.append((t, m.time_boot_ms))
                elif typ == "STATUSTEXT":
                    self.statustext.append((t, m.text))
                elif typ == "COMMAND_ACK":
                    self.acks.append(m)

    def command(self, cmd: int, *p: float) -> int | None:
        n0 = len(self.acks)
        for _ in range(3):
            self.send(self.mav.command_long_encode(1, 1, cmd, 0, *(list(p) + [0.0] * (7 - len(p)))))
            self.pump(0.5)
            for a in self.acks[n0:]:
                if a.command == cmd:
                    return a.result
        return None


def _cpu_s(pid: int) -> float:
    """User + system CPU time of a process [s] (Linux /proc; 0.0 elsewhere)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return 0.0


def _rtf(att: list[tuple[float, int]], t0: float, t1: float) -> tuple[float, float]:
    """(real-time factor over [t0, t1], lowest over 1 s windows) from ATTITUDE.time_boot_ms."""
    pts = [(w, ms) for w, ms in att if t0 <= w <= t1]
    if len(pts) < 2:
        return 0.0, 0.0
    whole = (pts[-1][1] - pts[0][1]) / 1e3 / max(pts[-1][0] - pts[0][0], 1e-9)
    lows = []
    i = 0
    for j in range(len(pts)):
        while pts[j][0] - pts[i][0] > 1.0:
            i += 1
        if pts[j][0] - pts[i][0] >= 0.9 and j > i:
            lows.append((pts[j][1] - pts[i][1]) / 1e3 / (pts[j][0] - pts[i][0]))
    return whole, min(lows) if lows else whole


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="flood duration [s]")
    ap.add_argument("--rate", type=float, default=100_000.0, help="flood rate [messages/s]; 0: as fast as it can")
    ap.add_argument("--from", dest="source", choices=["client", "stranger"], default="client")
    ap.add_argument("--message", choices=["setpoint", "heartbeat"], default="setpoint")
    ap.add_argument("--after", type=float, default=4.0, help="seconds watched after the flood")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--_flood", nargs=6, help=argparse.SUPPRESS)  # the flooder process: fd host port rate s kind
    args = ap.parse_args()
    if args._flood:
        fd, host, port, rate, secs, kind = args._flood
        flooder(int(fd), host, int(port), float(rate), float(secs), kind)
        return 0

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    port = sock.getsockname()[1]
    duration = 12.0 + args.seconds + args.after
    cmd = [sys.executable, "-m", "arq_experiments.cli", "serve", "--robot", "quad", "--world", "empty",
           "--mavlink", f"udp://127.0.0.1:{port}", "--mavlink-bind", "udp://127.0.0.1:0", "--gcs", "none",
           "--duration", str(duration)]
    serve = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    result: dict = {"flood": {"from": args.source, "message": args.message, "seconds": args.seconds,
                              "rate_asked": args.rate}}
    try:
        cli = Client(sock)
        t_start = time.monotonic()
        while cli.peer is None:
            if serve.poll() is not None or time.monotonic() - t_start > 180:
                raise SystemExit(f"serve did not start: {serve.stderr.read()[-2000:]}")
            cli.pump(0.1)
        cli.pump(1.0)  # setpoints streaming
        arm = cli.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        mode = cli.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0)
        if arm != 0 or mode != 0:
            raise SystemExit(f"arming/OFFBOARD refused: {arm}, {mode}")
        cli.pump(3.0)  # climb to the hover
        fd = sock.fileno() if args.source == "client" else -1
        flood = subprocess.Popen([sys.executable, __file__, "--_flood", str(fd), cli.peer[0], str(cli.peer[1]), str(args.rate),
                                  str(args.seconds), args.message], stdout=subprocess.PIPE, text=True,
                                 pass_fds=(fd,) if fd >= 0 else ())
        t_flood0, cpu0 = time.monotonic(), _cpu_s(serve.pid)
        cli.pump(args.seconds)
        t_flood1, cpu1 = time.monotonic(), _cpu_s(serve.pid)
        flood_out, _ = flood.communicate(timeout=30)
        cli.pump(args.after)
        t_end = time.monotonic()
    finally:
        if serve.poll() is None:
            serve.send_signal(signal.SIGTERM)
        out, err = serve.communicate(timeout=30)
        sock.close()
    fl = json.loads(flood_out.strip().splitlines()[-1])
    rtf, rtf_low = _rtf(cli.attitude, t_flood0, t_flood1)
    hb_flood = [h for h in cli.heartbeats if t_flood0 <= h[0] <= t_flood1]
    hb_t = [t_flood0] + [h[0] for h in hb_flood] + [t_flood1]
    after_flood = [h for h in cli.heartbeats if h[0] >= t_flood0]
    modes = sorted({h[1] for h in after_flood})
    lost = [txt for t, txt in cli.statustext if t >= t_flood0 and "offboard signal lost" in txt]
    summary = [l for l in out.splitlines() if l.startswith("arq-sim serve: stopped")]
    result["flood"].update(sent=fl["sent"], rate_msg_s=round(fl["sent"] / max(fl["seconds"], 1e-9)))
    sim_s = rtf * (t_flood1 - t_flood0)
    result.update(
        rtf_flood=round(rtf, 3), rtf_flood_lowest_1s=round(rtf_low, 3),
        serve_cpu_per_sim_s_flood=round((cpu1 - cpu0) / max(sim_s, 1e-9), 3),
        load_avg_1min=round(os.getloadavg()[0], 2), cpus=os.cpu_count(),
        rtf_after=round(_rtf(cli.attitude, t_flood1, t_end)[0], 3),
        heartbeat_hz_flood=round(len(hb_flood) / (t_flood1 - t_flood0), 3),
        heartbeat_max_gap_s=round(max(b - a for a, b in zip(hb_t, hb_t[1:])), 3),
        failsafe=bool(lost), statustext_lost=lost, offboard_throughout=modes == [OFFBOARD_WORD],
        custom_modes_seen=modes, armed_throughout=all(h[2] & M.MAV_MODE_FLAG_SAFETY_ARMED for h in after_flood),
        serve_pace_log=[l.strip() for l in err.splitlines() if "real time" in l and "serve:" in l][:6],
        serve_summary=summary[-1] if summary else out.strip()[-400:],
    )
    if args.json:
        print(json.dumps(result))
    else:
        f = result["flood"]
        print(f"serve_flood: {f['message']} flood from the {f['from']}'s address, {f['sent']} datagrams in "
              f"{args.seconds:g} s ({f['rate_msg_s']} msg/s), a 20 Hz offboard client")
        print(f"  real-time factor during the flood {result['rtf_flood']:.2f} (lowest over 1 s "
              f"{result['rtf_flood_lowest_1s']:.2f}), after it {result['rtf_after']:.2f}; serve used "
              f"{result['serve_cpu_per_sim_s_flood']:.2f} s of CPU per simulated s during the flood "
              f"(load average {result['load_avg_1min']:.1f} on {result['cpus']} CPUs)")
        print(f"  heartbeats seen by the client during the flood {result['heartbeat_hz_flood']:.2f} Hz "
              f"(longest gap {result['heartbeat_max_gap_s']:.2f} s)")
        print(f"  failsafe: {'YES: ' + '; '.join(lost) if lost else 'none'}; OFFBOARD throughout: "
              f"{result['offboard_throughout']}; armed throughout: {result['armed_throughout']}")
        for line in result["serve_pace_log"]:
            print("  serve log:", line)
        print("  server:", result["serve_summary"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Companion control-loop compute per 250 Hz cycle (target: p99 <= 0.4 ms here), against the old code in the same run.

What is timed is one `CompanionCycle.step` (companion/cycle.py), exactly what the companion does per
control cycle in flight: parse the autopilot's MAVLink datagram, decode the Hall frames that arrived
(4 per cycle at 1 kHz), run the Hall pipeline, the IMU detector and the link health, CompanionCore.step
(mission, supervisor, SE(3)), and encode the setpoint and commands. The inputs are a recorded stream:
per cycle, the emulated PX4's datagram and the emulated Nano's bytes (every 1 ms, as the Nano sends
them) of a lockstep ARQ wall mission (take-off, 2 m/s impact, recovery, landing), replayed at the
recorded cycle times. The companion is
deterministic, so the replay takes the recorded flight's decisions and sends its bytes again: the
benchmark checks that every version it times sends exactly the recorded bytes.

The robot's computer has only the companion-only install (no numba, no simulator), so the stream is
recorded once with the full install and replayed anywhere:

    .venv/bin/python benchmarks/companion_loop.py record [--out FILE]          # needs the simulator
    .venv-companion/bin/python benchmarks/companion_loop.py [--stream FILE] [--runs 5] [--baseline REV]

FILE defaults to benchmarks/data/companion_stream.npz (committed). `--baseline REV` (default: the last
commit before the speed work of issue 11) checks REV out into a temporary git worktree and replays the
same stream with its companion, alternating with this tree's, each run a fresh process, so both see the
same machine load; `--baseline none` skips it. `--parser pymavlink` parses with pymavlink's
parse_buffer instead of companion/mavlink/fastparse.py (what the lockstep port used before, and
close to what `arq-companion run` pays over UDP through mavutil today: docs/deploy.md).
Prints per version the medians over runs of p50 / p90 / p99 / max per cycle, and new/old ratios.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
DEFAULT_STREAM = HERE / "data" / "companion_stream.npz"
#: main just before issue 11's per-trial speed work (the code docs/results.md's 0.95 ms p99 was measured on)
BASELINE_REV = "807814d"
ROBOT, SPEED_M_S, ANGLE_DEG, SEED = "arq", 2.0, 0.0, 0
BUDGET_MS = 0.4


# --- recording (full install: the simulator) -------------------------------------------------------
def record(out: Path) -> None:
    from arq_experiments.collision import plan_for
    from arq_experiments.runner import LockstepRun
    from companion.config import default_config

    plan_x, start_x = plan_for(ROBOT, SPEED_M_S, ANGLE_DEG)
    cfg = default_config(ROBOT, mission={"wall_plan_x_m": plan_x})
    # the Nano's bytes every 1 ms, as on the robot (4 frames per cycle); the simulator's default samples
    # still arms only every 10 ms (the same frames, delivered in bursts of 10: not what the companion sees)
    run = LockstepRun(ROBOT, "wall", cfg, seed=SEED, start_pos_nwu_m=(start_x, 0.0, 0.0), hall_idle_s=0.001)
    t, mav, hall, sent = [], [], [], []
    mavlink_out, hall_bytes, take_sent = run.ls.mavlink_out, run.hall._read, run.mavlink.take_sent
    run.ls.mavlink_out = lambda *a: _keep(mav, mavlink_out(*a))
    run.hall._read = lambda: _keep(hall, hall_bytes())
    run.mavlink.take_sent = lambda: _keep(sent, take_sent())
    orig_step = run.companion.step
    run.companion.step = lambda t_s: (t.append(t_s), orig_step(t_s))[1]
    res = run.run(60.0)
    assert len(t) == len(mav) == len(hall) == len(sent) - 1, (len(t), len(mav), len(hall), len(sent))
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out, t_s=np.array(t), plan_x_m=plan_x, **_pack("mav", mav), **_pack("hall", hall),
                        **_pack("sent", sent))
    print(f"recorded {len(t)} cycles ({t[-1]:.1f} s simulated, completed={res.summary['completed']}) to {out} "
          f"({out.stat().st_size / 1e3:.0f} kB)")


def _keep(store: list, data: bytes) -> bytes:
    store.append(bytes(data))
    return data


def _pack(name: str, chunks: list[bytes]) -> dict:
    return {name: np.frombuffer(b"".join(chunks), dtype=np.uint8),
            name + "_end": np.cumsum([len(c) for c in chunks], dtype=np.int64)}


def _unpack(z, name: str) -> list[bytes]:
    data, end = z[name].tobytes(), z[name + "_end"].tolist()
    return [data[a:b] for a, b in zip([0] + end[:-1], end)]


# --- replay (any install with the companion; imports whatever `companion` is on sys.path) -----------
class _ReplayMavlink:
    """The companion's MavlinkPort over the recorded datagrams: recv parses the current one."""

    def __init__(self, system_id: int, component_id: int, parser: str) -> None:
        from pymavlink.dialects.v20 import common as mavlink2

        self.out = bytearray()
        self.mav = mavlink2.MAVLink(self, srcSystem=system_id, srcComponent=component_id)
        self.mav.robust_parsing = True
        self.datagram = b""
        self._parse = lambda data: self.mav.parse_buffer(data) or []
        if parser == "fast":
            try:
                from companion.mavlink.fastparse import parse_datagram
            except ImportError:  # code from before the fast path: pymavlink's parser is what it used
                parse_datagram = None
            if parse_datagram is not None:
                self._parse = lambda data: parse_datagram(self.mav, data)

    def write(self, data) -> None:  # the pymavlink MAVLink object's file
        self.out += data

    def recv(self) -> list:
        return [m for m in self._parse(self.datagram) if m.get_type() != "BAD_DATA"]

    def send(self, msg) -> None:
        self.mav.send(msg)

    def close(self) -> None:
        pass


def replay(stream: Path, parser: str, passes: int = 2) -> dict:
    """Per-cycle compute [ms] of the last of `passes` replays (the first warms caches), and the check."""
    from companion.config import default_config
    from companion.core import CompanionCore
    from companion.cycle import CompanionCycle
    from companion.hall.link import HallBytesPort
    from companion.mavlink.session import OffboardSession

    z = np.load(stream)
    t_s = z["t_s"].tolist()
    mav, hall, sent = _unpack(z, "mav"), _unpack(z, "hall"), _unpack(z, "sent")
    cfg = default_config(ROBOT, mission={"wall_plan_x_m": float(z["plan_x_m"])})
    for _ in range(passes):
        port = _ReplayMavlink(cfg.link.system_id, cfg.link.component_id, parser)
        now = {"t": t_s[0], "hall": b""}
        hall_port = HallBytesPort(lambda: now["hall"], lambda: now["t"])
        cycle = CompanionCycle(CompanionCore(cfg, "wall"), OffboardSession(port.mav, cfg), port, hall_port)
        cycle.open(t_s[0])
        same = bytes(port.out) == sent[0]
        port.out.clear()
        dt, cpu = [], []
        perf, thread = time.perf_counter, time.thread_time
        for i, t in enumerate(t_s):
            port.datagram, now["t"], now["hall"] = mav[i], t, hall[i]
            c0 = thread()
            t0 = perf()
            cycle.step(t)
            t1 = perf()
            cpu.append(thread() - c0)
            dt.append(t1 - t0)
            same = same and bytes(port.out) == sent[i + 1]
            port.out.clear()
    import companion

    out = {"code": str(Path(companion.__file__).resolve().parents[1]), "parser": parser, "cycles": len(dt),
           "same_bytes": bool(same)}
    for key, xs in (("", dt), ("cpu_", cpu)):  # wall time, and this thread's CPU time (time not running excluded)
        ms = np.asarray(xs) * 1e3
        out.update({key + "p50": float(np.percentile(ms, 50)), key + "p90": float(np.percentile(ms, 90)),
                    key + "p99": float(np.percentile(ms, 99)), key + "max": float(ms.max()),
                    key + "mean": float(ms.mean()), key + "over_budget": float(np.mean(ms > BUDGET_MS))})
    return out


# --- the comparison ------------------------------------------------------------------------------------
def _one_run(stream: Path, parser: str, code_dir: Path | None) -> dict:
    env = dict(os.environ)
    if code_dir is not None:
        env["PYTHONPATH"] = str(code_dir) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    out = subprocess.run([sys.executable, str(Path(__file__).resolve()), "_replay", "--stream", str(stream),
                          "--parser", parser], env=env, check=True, capture_output=True, text=True, cwd=tempfile.gettempdir())
    return json.loads(out.stdout)


def _baseline_tree(rev: str, tmp: str) -> Path:
    path = Path(tmp) / "baseline"
    subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", "--quiet", str(path), rev], check=True)
    return path


def _load() -> str:
    return "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


def compare(stream: Path, runs: int, baseline: str, parser: str) -> None:
    versions = [("this tree", parser, REPO)]
    if parser == "fast":
        versions.append(("this tree, pymavlink's parser", "pymavlink", REPO))
    tmp = tempfile.mkdtemp(prefix="arq-bench-")
    base_dir = None
    try:
        if baseline != "none":
            try:
                base_dir = _baseline_tree(baseline, tmp)
                versions.append((f"baseline {baseline}", "pymavlink", base_dir))
            except (subprocess.CalledProcessError, FileNotFoundError) as exc:  # no git, or not a clone
                print(f"  (baseline {baseline} not available: {exc}; timing this tree only)")
        print(f"companion cycle, {ROBOT} wall mission replayed from {stream.name}; {runs} runs per version, "
              f"alternating; {_load()} at the start")
        results: dict[str, list[dict]] = {name: [] for name, _, _ in versions}
        for _ in range(runs):
            for name, p, code in versions:
                results[name].append(_one_run(stream, p, code))
        print(f"  ({_load()} at the end)")
        keys = [k + s for k in ("", "cpu_") for s in ("p50", "p90", "p99", "max", "mean", "over_budget")]
        med = {name: {k: statistics.median(r[k] for r in results[name]) for k in keys} for name, _, _ in versions}
        for key, what in (("", "wall time"), ("cpu_", "CPU time of the thread (excludes time it was not running)")):
            print(f"  per cycle, {what}, medians over the runs [ms]:")
            for name, _, _ in versions:
                m, rs = med[name], results[name]
                same = all(r["same_bytes"] for r in rs)
                print(f"    {name:30s} p50 {m[key + 'p50']:.3f}  p90 {m[key + 'p90']:.3f}  p99 {m[key + 'p99']:.3f}  "
                      f"max {m[key + 'max']:.3f}  mean {m[key + 'mean']:.3f}  over {BUDGET_MS} ms: "
                      f"{100 * m[key + 'over_budget']:.2f} %  (sends the recorded bytes: {'yes' if same else 'NO'})")
            if base_dir is not None:
                base = med[f"baseline {baseline}"]
                for name, _, _ in versions[:-1]:
                    m = med[name]
                    print(f"    old / {name}: p50 {base[key + 'p50'] / m[key + 'p50']:.2f}x  "
                          f"p99 {base[key + 'p99'] / m[key + 'p99']:.2f}x  mean {base[key + 'mean'] / m[key + 'mean']:.2f}x")
        m = med["this tree"]
        print(f"  target p99 <= {BUDGET_MS} ms here: wall {m['p99']:.3f} ms ({'met' if m['p99'] <= BUDGET_MS else 'NOT met'}), "
              f"CPU {m['cpu_p99']:.3f} ms ({'met' if m['cpu_p99'] <= BUDGET_MS else 'NOT met'}); "
              f"250 Hz = 4 ms per cycle, the Odroid XU4 is ~5-8x slower per thread (docs/deploy.md)")
    finally:
        if base_dir is not None:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(base_dir)], check=False)
        shutil.rmtree(tmp, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("mode", nargs="?", default="compare", choices=("compare", "record", "_replay"))
    ap.add_argument("--stream", type=Path, default=DEFAULT_STREAM)
    ap.add_argument("--out", type=Path, default=DEFAULT_STREAM)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--baseline", default=BASELINE_REV, help="git revision to compare with, or none")
    ap.add_argument("--parser", choices=("fast", "pymavlink"), default="fast")
    a = ap.parse_args()
    if a.mode == "record":
        record(a.out)
    elif a.mode == "_replay":
        print(json.dumps(replay(a.stream, a.parser)))
    else:
        if not a.stream.exists():
            sys.exit(f"no stream {a.stream}: record one with the full install (benchmarks/companion_loop.py record)")
        compare(a.stream, a.runs, a.baseline, a.parser)


if __name__ == "__main__":
    main()

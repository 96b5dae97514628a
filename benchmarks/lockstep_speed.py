"""Lockstep speed: 10 s of flight with one wall impact, wall-clock time per robot and where it goes.

The flight: take off to 1 m in OFFBOARD, hover, at t = 2.5 s a position setpoint beyond the wall at
x = 2.75 m (the robot hits it at ~2.4 m/s at t = 3.9 s), at t = 4.2 s back to x = 1 m. A scripted pymavlink
client sends setpoints at 25 Hz and parses all telemetry (the companion's cost is shown apart).
Target (issue 4): under 1 s of wall time for the 10 s. Usage: python benchmarks/lockstep_speed.py
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "integration"))

from test_lockstep import ScriptedClient  # noqa: E402

from sim_bridge.lockstep import Lockstep  # noqa: E402


def plan(t: float):
    """NED position setpoints: hover, then beyond the wall (it hits at ~3.9 s), then back off."""
    if t < 2.5:
        return (0.0, 0.0, -1.0)
    return (3.5, 0.0, -1.0) if t < 4.2 else (1.0, 0.0, -1.0)


def timed(cost: dict, key: str, obj, name: str) -> None:
    """Wrap obj.name to add its wall time to cost[key]."""
    fn = getattr(obj, name)

    def wrapper(*a, **kw):
        t0 = time.perf_counter()
        try:
            return fn(*a, **kw)
        finally:
            cost[key] += time.perf_counter() - t0

    setattr(obj, name, wrapper)


def run(robot: str, control_hz: int, breakdown: bool) -> tuple[float, dict, object]:
    ls = Lockstep(robot=robot, seed=0, control_hz=control_hz)
    ls.world.warm_up()
    cost: dict = defaultdict(float)
    if breakdown:
        w = ls.world
        timed(cost, "dynamics", w.robot, "step")
        timed(cost, "autopilot", w.autopilot, "update")
        timed(cost, "imu+estimator", w.imu, "sample")
        timed(cost, "imu+estimator", w.estimator, "update")
        timed(cost, "mavlink endpoint", w.endpoint, "poll")
        timed(cost, "mavlink endpoint", w.endpoint, "receive")
        if w.hall is not None:
            timed(cost, "hall emulator", w.hall, "sample_bytes")
        timed(cost, "contact tracking", w, "_track_contacts")
    client = ScriptedClient(plan)
    cpu0 = time.process_time()
    t0 = time.perf_counter()
    while ls.t_s < 10.0 - 1e-9:
        c0 = time.perf_counter()
        pkts = client.due(ls.t_s)
        cost["client (not the sim)"] += time.perf_counter() - c0
        for p in pkts:
            ls.mavlink_in(p)
        ls.advance(0.01)
        out = ls.mavlink_out()
        ls.hall_out()
        c0 = time.perf_counter()
        client.feed(out)
        cost["client (not the sim)"] += time.perf_counter() - c0
    total = time.perf_counter() - t0
    cost["(process CPU time)"] = time.process_time() - cpu0
    return total, cost, ls.truth, ls


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-breakdown", action="store_true", help="time the run without per-component wrappers")
    args = ap.parse_args()
    print("lockstep_speed: 10 s flight, one wall impact, physics 1000 Hz; load average %.2f %.2f %.2f" % os.getloadavg())
    for robot in ("quad", "arq"):
        for control_hz in (500, 250):
            total, cost, tr, ls = run(robot, control_hz, breakdown=not args.no_breakdown)
            cpu = cost.pop("(process CPU time)")
            sim_only = total - cost.get("client (not the sim)", 0.0)
            print(f"\n{robot} control {control_hz} Hz: {total:.2f} s wall for 10 s ({10.0 / total:.1f}x real time); "
                  f"CPU {cpu:.2f} s; sim alone {sim_only:.2f} s; first wall contact t={tr.first_contact_t_s}, "
                  f"peak body accel {tr.max_body_accel_after_contact_m_s2:.0f} m/s^2, final x {tr.pos_nwu_m[0]:.2f} m, "
                  f"mode {tr.mode}")
            for k, v in sorted(cost.items(), key=lambda kv: -kv[1]):
                print(f"   {k:22s} {v:6.3f} s  {100 * v / total:5.1f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

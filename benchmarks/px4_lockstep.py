"""Real PX4 SITL in lockstep with our physics: boot-to-ready, wall time of a wall-collision trial
(the companion's `wall` mission on ARQ) against its simulated time, CPU of our process and PX4's,
and how old PX4's telemetry is when the companion reads it. Needs --px4 DIR or $ARQ_PX4_DIR.

    .venv/bin/python benchmarks/px4_lockstep.py [--px4 DIR] [--robot arq|quad] [--mission wall|hover]
"""
from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from arq_contracts.errors import UserError  # noqa: E402
from arq_experiments.px4_lockstep import px4_lockstep_run  # noqa: E402
from companion.config import config_from_dict  # noqa: E402
from sim_bridge.px4sitl.locate import locate_px4  # noqa: E402
from sim_bridge.px4sitl.session import Px4Sitl, Px4SitlConfig  # noqa: E402


def _cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--px4")
    ap.add_argument("--robot", choices=["arq", "quad"], default="arq")
    ap.add_argument("--mission", choices=["wall", "hover"], default="wall")
    ap.add_argument("--instances", default="0-9", help="PX4 instance indices to choose from, FIRST-LAST")
    a = ap.parse_args()
    first, last = (int(v) for v in a.instances.split("-"))
    try:
        build = locate_px4(a.px4)
    except UserError as exc:
        print(f"px4_lockstep: skipped: {exc}")
        return 0
    from sim_bridge.dynamics import ARQ, QUAD

    p = ARQ if a.robot == "arq" else QUAD
    cfg = config_from_dict({"vehicle": {"robot": a.robot, "mass_kg": p.mass_kg,
                                        "max_total_thrust_N": 4 * p.max_thrust_per_motor_N}})
    work = Path(tempfile.mkdtemp(prefix="arq-px4-lockstep-"))
    with Px4Sitl(build, Px4SitlConfig(robot=a.robot, instances=(first, last)), work) as s:
        pid = s.process.proc.pid
        cpu_ours0, cpu_px4_0 = time.process_time(), _cpu_s(pid)
        run = px4_lockstep_run(s, a.mission, cfg, measure_telemetry_age=True)
        w0, t0 = time.monotonic(), s.world.t_s
        r = run.run(60.0)
        wall_s, sim_s = time.monotonic() - w0, s.world.t_s - t0
        cpu_ours, cpu_px4 = time.process_time() - cpu_ours0, _cpu_s(pid) - cpu_px4_0
        run.ls.close()
    age = np.asarray(run.ls.telemetry_age_ms)
    st = s.bridge.stats
    print(f"PX4 boot to ready: {s.boot_s:.1f} s wall ({st.first_answer_t_s:.3f} s sim to PX4's first answer)")
    print(f"{a.robot} {a.mission} on PX4 in lockstep: completed {r.summary['completed']}, impacts "
          f"{[round(i['speed_m_s'], 2) for i in r.summary['impacts']]} m/s; {sim_s:.1f} s simulated in "
          f"{wall_s:.1f} s wall = {sim_s / wall_s:.2f}x real time")
    print(f"  CPU: ours {cpu_ours:.1f} s, PX4 {cpu_px4:.1f} s -> {sim_s / (cpu_ours + cpu_px4):.2f}x real time "
          f"per CPU second of all processes; waiting for PX4's answers {st.wait_s:.1f} s wall; PX4 answered "
          f"{st.answers}/{st.steps} steps")
    print(f"  telemetry age at the companion: median {np.median(age):.1f} ms, p99 {np.percentile(age, 99):.1f} ms, "
          f"max {age.max():.1f} ms ({len(age)} messages)")
    tr = r.trace
    hold = np.isin(tr["phase"], ("mission", "hover_post") if a.mission == "hover" else ("hover_pre",))
    if hold.any():
        e = tr["pos"][hold, 2] - np.asarray(tr["ref_pos"], dtype=float)[hold, 2]
        print(f"  hover height error (truth - setpoint) in {'the hold' if a.mission == 'hover' else 'hover_pre'}: "
              f"max {np.abs(e).max():.4f} m, mean |e| {np.abs(e).mean():.4f} m, max tilt {tr['tilt_deg'][hold].max():.2f} deg")
    print(f"  machine load (1 min): {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; logs: {work}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

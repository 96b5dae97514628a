"""Real PX4 SITL in lockstep with our physics: wall time of a wall-collision trial (the companion's
`wall` mission on ARQ) against its simulated time, CPU of our process and of PX4 per simulated
second, PX4 boot to ready, and (with --telemetry-age) how old PX4's telemetry is at the companion.

Each round flies the trial once per path, alternately, each with its own PX4, so that the paths
see the same machine load:
  new  the telemetry drain that watches PX4's MAVLink sender threads (arq_experiments.px4_lockstep)
  old  the path before: the 0.5 ms quiet-window drain of every step (probe_senders=False) and
       pymavlink's objects and parser on the simulator link (BridgeConfig(fast_codec=False))
and prints the new/old ratio of wall time per simulated second. PX4's own floor, with an instant
simulator, is benchmarks/px4_instant.py. Needs --px4 DIR or $ARQ_PX4_DIR.

    .venv/bin/python benchmarks/px4_lockstep.py [--px4 DIR] [--robot arq|quad] [--mission wall|hover]
        [--paths new,old] [--rounds N] [--instances FIRST-LAST] [--telemetry-age]
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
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


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process (all its threads), from /proc."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def trial(build, robot: str, mission: str, cfg, instances: tuple[int, int], path: str, telemetry_age: bool) -> dict:
    work = Path(tempfile.mkdtemp(prefix=f"arq-px4-lockstep-{path}-"))
    sitl_cfg = Px4SitlConfig(robot=robot, instances=instances)
    sitl_cfg = dataclasses.replace(sitl_cfg, bridge=dataclasses.replace(sitl_cfg.bridge, fast_codec=path == "new"))
    with Px4Sitl(build, sitl_cfg, work) as s:
        pid = s.process.proc.pid
        run = px4_lockstep_run(s, mission, cfg, measure_telemetry_age=telemetry_age, probe_senders=path == "new")
        load = os.getloadavg()[0]
        cpu_ours0, cpu_px4_0 = time.process_time(), cpu_s(pid)
        w0, t0 = time.monotonic(), s.world.t_s
        r = run.run(60.0)
        wall_s, sim_s = time.monotonic() - w0, s.world.t_s - t0
        cpu_ours, cpu_px4 = time.process_time() - cpu_ours0, cpu_s(pid) - cpu_px4_0
        run.ls.close()
    st = s.bridge.stats
    tr = r.trace
    hold = np.isin(tr["phase"], ("mission", "hover_post") if mission == "hover" else ("hover_pre",))
    e = tr["pos"][hold, 2] - np.asarray(tr["ref_pos"], dtype=float)[hold, 2] if hold.any() else np.zeros(1)
    return dict(path=path, sim_s=sim_s, wall_s=wall_s, ours_s=cpu_ours, px4_s=cpu_px4, load=load,
                completed=r.summary["completed"], impacts=[round(i["speed_m_s"], 2) for i in r.summary["impacts"]],
                boot_s=s.boot_s, answers=st.answers, steps=st.steps, wait_s=st.wait_s,
                busy_polls=run.ls.sender_busy_polls, age_ms=np.asarray(run.ls.telemetry_age_ms),
                hover_err_max_m=float(np.abs(e).max()), work=work)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--px4")
    ap.add_argument("--robot", choices=["arq", "quad"], default="arq")
    ap.add_argument("--mission", choices=["wall", "hover"], default="wall")
    ap.add_argument("--paths", default="new,old", help="comma-separated: new, old")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--instances", default="0-9", help="PX4 instance indices to choose from, FIRST-LAST")
    ap.add_argument("--telemetry-age", action="store_true",
                    help="also parse every telemetry message for its age (costs our CPU: not for timing)")
    a = ap.parse_args()
    try:
        build = locate_px4(a.px4)
        paths = [p.strip() for p in a.paths.split(",") if p.strip()]
        if not paths or any(p not in ("new", "old") for p in paths):
            raise UserError(f"--paths {a.paths!r}: give new, old or both")
        first, last = (int(v) for v in a.instances.split("-"))
    except UserError as exc:
        print(f"px4_lockstep: skipped: {exc}")
        return 0
    from sim_bridge.dynamics import ARQ, QUAD

    p = ARQ if a.robot == "arq" else QUAD
    cfg = config_from_dict({"vehicle": {"robot": a.robot, "mass_kg": p.mass_kg,
                                        "max_total_thrust_N": 4 * p.max_thrust_per_motor_N}})
    results = []
    print(f"{a.robot} {a.mission} on PX4 in lockstep, per simulated second: wall, our CPU, PX4's CPU "
          f"({os.cpu_count()} cores)")
    for k in range(a.rounds):
        for path in paths:
            t = trial(build, a.robot, a.mission, cfg, (first, last), path, a.telemetry_age)
            results.append(t)
            sim = t["sim_s"]
            print(f"  round {k} {path}: {sim:.1f} s simulated in {t['wall_s']:.1f} s wall = "
                  f"{sim / t['wall_s']:.2f}x real time; wall {1000 * t['wall_s'] / sim:.0f} ms, ours "
                  f"{1000 * t['ours_s'] / sim:.0f} ms, PX4 {1000 * t['px4_s'] / sim:.0f} ms per simulated s; "
                  f"waiting for answers {1000 * t['wait_s'] / sim:.0f} ms/s; load {t['load']:.1f}; completed "
                  f"{t['completed']}, impacts {t['impacts']} m/s, hover height error max {t['hover_err_max_m']:.4f} m; "
                  f"boot {t['boot_s']:.1f} s; PX4 answered {t['answers']}/{t['steps']}; busy-sender polls "
                  f"{t['busy_polls']}")
            if a.telemetry_age and len(t["age_ms"]):
                age = t["age_ms"]
                print(f"    telemetry age at the companion: median {np.median(age):.1f} ms, p99 "
                      f"{np.percentile(age, 99):.1f} ms, max {age.max():.1f} ms ({len(age)} messages)")

    def med(path: str, key: str) -> float:
        return statistics.median(t[key] / t["sim_s"] for t in results if t["path"] == path)

    for path in paths:
        print(f"{path}: median {1 / med(path, 'wall_s'):.2f}x real time; per simulated second wall "
              f"{1000 * med(path, 'wall_s'):.0f} ms, ours {1000 * med(path, 'ours_s'):.0f} ms, PX4 "
              f"{1000 * med(path, 'px4_s'):.0f} ms")
    if len(paths) == 2:
        print(f"new / old wall time per simulated second: {med('new', 'wall_s') / med('old', 'wall_s'):.2f}")
    print(f"machine load (1 min): {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; logs: {results[-1]['work'].parent}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

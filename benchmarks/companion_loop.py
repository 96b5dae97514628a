"""Companion control-loop compute per cycle at 250 Hz (target: p99 <= 1 ms on this machine).

Flies the ARQ wall mission in lockstep and times, per control cycle, exactly what the companion
does in flight: parse the MAVLink bytes, decode the Hall frames (4 per cycle at 1 kHz), run the Hall
pipeline and the IMU detector, CompanionCore.step (mission, supervisor, SE(3)), and encode the
setpoint and commands. Prints percentiles; the simulator's own time is excluded.

    .venv/bin/python benchmarks/companion_loop.py
"""
import time

import numpy as np

from companion.config import default_config
from arq_experiments.collision import plan_for
from arq_experiments.runner import LockstepRun


def main() -> None:
    plan_x, start_x = plan_for("arq", 2.0, 0.0)
    cfg = default_config("arq", mission={"wall_plan_x_m": plan_x})
    run = LockstepRun("arq", "wall", cfg, seed=0, start_pos_nwu_m=(start_x, 0.0, 0.0))
    run.companion_s = []
    t0 = time.perf_counter()
    res = run.run(60.0)
    wall = time.perf_counter() - t0
    c = np.asarray(run.companion_s) * 1e3
    budget_ms = 1e3 / cfg.control.rate_hz
    print(f"companion loop, ARQ wall mission ({len(c)} cycles at {cfg.control.rate_hz:g} Hz, "
          f"completed={res.summary['completed']}):")
    print(f"  compute per cycle [ms]: p50 {np.percentile(c, 50):.3f}  p90 {np.percentile(c, 90):.3f}  "
          f"p99 {np.percentile(c, 99):.3f}  max {c.max():.3f}   (target p99 <= 1 ms; period {budget_ms:g} ms)")
    print(f"  cycles over 1 ms: {np.mean(c > 1.0) * 100:.2f} %;  lockstep wall time {wall:.1f} s "
          f"for {run.ls.t_s:.1f} s simulated")


if __name__ == "__main__":
    main()

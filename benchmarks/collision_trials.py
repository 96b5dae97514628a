"""Wall time of 10 lockstep collision trials (target: < 30 s), per robot, 2 m/s at 0 deg.

Each trial: take-off, hover, run-up, impact, recovery and a 6 s scoring window, with the real
companion over MAVLink bytes and the emulated Nano's bytes (arq_experiments.collision).

    .venv/bin/python benchmarks/collision_trials.py [TRIALS]
"""
import sys
import time

from arq_experiments.collision import run_trial


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 10
    run_trial("quad", 2.0, 0.0, 0)  # warm-up: numba compiles the dynamics kernels once
    for robot in ("arq", "quad"):
        t0 = time.perf_counter()
        ok, sim_s = 0, 0.0
        for seed in range(n):
            tr = run_trial(robot, 2.0, 0.0, seed)
            ok += tr.success
            sim_s += tr.contact_t_s + 6.0 if tr.contact_t_s else 0.0
        wall = time.perf_counter() - t0
        print(f"{robot}: {n} trials in {wall:.1f} s wall ({wall / n:.2f} s/trial, ~{sim_s / n:.1f} s simulated each, "
              f"{ok}/{n} successes; target 10 trials < 30 s)")


if __name__ == "__main__":
    main()

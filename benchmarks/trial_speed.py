"""Wall and CPU time of one seeded collision trial (target: >= 12x real time), against the old code in the same run.

The trial of `arq-sim experiment collision --robot arq --speed 2 --angle 0 --trials 1 --seed 1` (take-off,
approach, impact, the 6 s window: 12.18 s simulated). Each version runs in a fresh process: a warm-up
trial (numba's cache, imports), then `--trials` timed ones; the versions alternate `--rounds` times so
they share the machine's load. `--baseline REV` (default: the commit before issue 11's speed work) is
checked out into a temporary git worktree; `none` times this tree only.

    .venv/bin/python benchmarks/trial_speed.py [--trials 3] [--rounds 2] [--baseline REV]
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

from companion_loop import BASELINE_REV, REPO, _baseline_tree, _load

ROBOT, SPEED_M_S, ANGLE_DEG, SEED = "arq", 2.0, 0.0, 1


def _trials(n: int) -> dict:
    from arq_experiments.collision import run_trial

    run_trial(ROBOT, SPEED_M_S, ANGLE_DEG, 0)  # warm-up
    wall, cpu, sim = [], [], 0.0
    for _ in range(n):
        t0, c0 = time.perf_counter(), time.process_time()
        tr = run_trial(ROBOT, SPEED_M_S, ANGLE_DEG, SEED)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        sim = tr.contact_t_s + 6.0
    return {"wall": wall, "cpu": cpu, "sim_s": sim, "a_max": tr.a_max_m_s2, "settle": tr.settle_time_s}


def _one(code_dir: Path, n: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(code_dir))
    out = subprocess.run([sys.executable, str(Path(__file__).resolve()), "_run", "--trials", str(n)], env=env,
                         check=True, capture_output=True, text=True, cwd=tempfile.gettempdir())
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("mode", nargs="?", default="compare", choices=("compare", "_run"))
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--baseline", default=BASELINE_REV)
    a = ap.parse_args()
    if a.mode == "_run":
        print(json.dumps(_trials(a.trials)))
        return
    tmp = tempfile.mkdtemp(prefix="arq-bench-")
    versions = [("this tree", REPO)]
    base_dir = None
    try:
        if a.baseline != "none":
            try:
                base_dir = _baseline_tree(a.baseline, tmp)
                versions.append((f"baseline {a.baseline}", base_dir))
            except (subprocess.CalledProcessError, FileNotFoundError) as exc:
                print(f"(baseline {a.baseline} not available: {exc}; timing this tree only)")
        print(f"collision trial {ROBOT} {SPEED_M_S:g} m/s {ANGLE_DEG:g} deg seed {SEED}; {_load()} at the start")
        res: dict[str, list[dict]] = {name: [] for name, _ in versions}
        for _ in range(a.rounds):
            for name, code in versions:
                res[name].append(_one(code, a.trials))
        print(f"({_load()} at the end)")
        med = {}
        for name, _ in versions:
            rs = res[name]
            wall = statistics.median(x for r in rs for x in r["wall"])
            cpu = statistics.median(x for r in rs for x in r["cpu"])
            sim = rs[0]["sim_s"]
            med[name] = wall, cpu
            print(f"  {name:20s} wall {wall:.3f} s ({sim / wall:.1f}x real time), CPU {cpu:.3f} s ({sim / cpu:.1f}x); "
                  f"a_max {rs[0]['a_max']:.2f} m/s^2, settle {rs[0]['settle']} s   (target >= 12x)")
        if base_dir is not None:
            (w1, c1), (w0, c0) = med["this tree"], med[f"baseline {a.baseline}"]
            print(f"  old / new: wall {w0 / w1:.2f}x, CPU {c0 / c1:.2f}x")
    finally:
        if base_dir is not None:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(base_dir)], check=False)
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()

"""`arq-sim sweep-report` of 10,000 synthetic trial rows (target: < 10 s, figures and tables included).

The rows have the sweep's full schema (arq_experiments.sweep_store): 2 robots x 10 speeds x 10 pitches
x 5 seeds x 10 k_l values = 10,000 trials in 20 part files, outcomes drawn at random (seeded). Timed:
the whole `arq_experiments.sweep_report.report` (DuckDB queries, the 4 heatmaps, summary.md and
summary.csv), the queries alone, and a filtered report over k_l x b_l.

    .venv/bin/python benchmarks/sweep_report.py [ROWS]
"""
import os
import random
import sys
import tempfile
import time

from arq_experiments import sweep_report, sweep_store
from arq_experiments.collision import PAPER_LIKE, STRICT
from arq_experiments.grid import Grid


def synthetic(n_rows: int, folder: str, parts: int = 20) -> int:
    rng = random.Random(0)
    k_l = [1e3 * (1 + i) for i in range(10)]
    specs = Grid(robots=("arq", "quad"), speeds_m_s=tuple(0.5 + 0.5 * i for i in range(10)),
                 pitches_deg=tuple(-45.0 + 10.0 * i for i in range(10)), seeds=5,
                 params=tuple({"k_l_N_m": k, "b_l_N_s_m": 90.0} for k in k_l)).trials()[:n_rows]
    rows = []
    for s in specs:
        ok = rng.random() < (0.95 if s.robot == "arq" else 0.9 - 0.15 * s.speed_m_s)
        rows.append({**s.coords(), "seed": s.seed, "trial_id": sweep_store.sweep_key(s, "bench"),
                     "grid_trial_id": s.trial_id(), "code_version": "bench", "autopilot": "emulated",
                     "success": ok, "success_strict": ok and rng.random() < 0.6,
                     "criteria": {c.value: ok for c in PAPER_LIKE + STRICT},
                     "a_max_m_s2": rng.uniform(100, 300) * s.speed_m_s, "settle_time_s": rng.uniform(0.3, 3) if ok else None,
                     "pitch_range_deg": [s.pitch_deg - 10, s.pitch_deg + 20], "wall_contacts": rng.randint(1, 3),
                     "detection_latency_ms": rng.uniform(1, 8), "detector": "hall" if s.robot == "arq" else "imu",
                     "error": None if rng.random() > 0.002 else "RuntimeError: synthetic", "wall_s": rng.uniform(2, 3),
                     "worker": "bench:0"})
    step = -(-len(rows) // parts)
    for i in range(0, len(rows), step):
        sweep_store.write_part(folder, rows[i:i + step])
    return len(rows)


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 10_000
    with tempfile.TemporaryDirectory() as tmp:
        data, plots = os.path.join(tmp, "data"), os.path.join(tmp, "plots")
        os.mkdir(data)
        rows = synthetic(n, data)
        t0 = time.perf_counter()
        rep = sweep_report.report(data, plots=plots)
        full_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        sweep_report.report(data, x="param_k_l_N_m", y="speed_m_s", where=["robot=arq"])
        filt_s = time.perf_counter() - t0
    print(f"sweep-report of {rows} rows in 20 part files: "
          f"{full_s:.2f} s with {len(rep['figures'])} figures and {len(rep['tables'])} tables "
          f"(queries {rep['query_s']:.2f} s; {len(rep['cells'])} cells); a filtered k_l x speed report without "
          f"figures {filt_s:.2f} s; target < 10 s; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()

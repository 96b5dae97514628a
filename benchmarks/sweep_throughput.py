"""Sweep throughput with 2 local Dask workers against 1 (target: >= 1.8x on this 2-core machine).

For each worker count: start a LocalCluster (arq_experiments.sweep._start_local), warm every worker up
with one trial (imports, numba's cached kernels), then time 3 sweeps of real collision trials (Quad,
2 m/s, 0 deg, distinct seeds; 4 trials per worker each) through arq_experiments.sweep.run_sweep
into fresh folders: trials per second from submission to the last part file, cluster start-up
excluded. Prints the median of the 3 and the load average (other processes share the cores: on a
loaded machine 2 workers cannot reach 2x).

    .venv/bin/python benchmarks/sweep_throughput.py [TRIALS_PER_WORKER]
"""
import os
import statistics
import sys
import tempfile
import time

from arq_experiments.grid import TrialSpec
from arq_experiments.sweep import _start_local, run_sweep


def throughput(workers: int, per_worker: int, runs: int = 3) -> tuple[float, list[float]]:
    cluster, client = _start_local(workers)
    try:
        seed = 1000 * workers
        with tempfile.TemporaryDirectory() as tmp:
            warm = [TrialSpec("quad", 2.0, 0.0, seed + k) for k in range(workers)]
            run_sweep(warm, os.path.join(tmp, "warm"), client=client, progress=False)
            seed += workers
            rates = []
            for r in range(runs):
                specs = [TrialSpec("quad", 2.0, 0.0, seed + k) for k in range(per_worker * workers)]
                seed += len(specs)
                t0 = time.perf_counter()
                s = run_sweep(specs, os.path.join(tmp, f"run{r}"), client=client, progress=False)
                assert s.trials_done == len(specs), s
                rates.append(len(specs) / (time.perf_counter() - t0))
    finally:
        client.close()
        cluster.close()
    return statistics.median(rates), rates


def main() -> None:
    per_worker = int(sys.argv[1]) if len(sys.argv) > 1 else 4
    load0 = os.getloadavg()
    one, r1 = throughput(1, per_worker)
    two, r2 = throughput(2, per_worker)
    load1 = os.getloadavg()
    print(f"sweep throughput, Quad 2 m/s trials, {per_worker} per worker per run, median of 3 (start-up excluded): "
          f"1 worker {one:.3f} trials/s {[round(x, 3) for x in r1]}, 2 workers {two:.3f} trials/s "
          f"{[round(x, 3) for x in r2]}: {two / one:.2f}x (target >= 1.8x); load average {load0[0]:.1f} before, "
          f"{load1[0]:.1f} after, on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()

"""`arq-sim sweep SPEC.toml --out DIR [--workers N | --scheduler ADDRESS] [--json]`: collision trials on Dask.

The unit of work is arq_experiments.grid.run_trial (one TrialSpec -> one scored row), submitted to a
Dask distributed cluster: by default a LocalCluster of N single-threaded worker processes started by
this driver (one per core), or, with --scheduler, a running cluster (`dask scheduler` + `dask worker`
on other machines, dask-jobqueue on SLURM: docs/sweeps.md). The driver

- skips every trial already recorded under DIR (identity: coordinates + seed + code version,
  arq_experiments.sweep_store.sweep_key), so the same command resumes an interrupted sweep;
- keeps at most a few trials per worker thread queued on the scheduler and writes each batch of
  finished trials as an atomic Parquet part file as soon as it arrives: a `kill -9` of the driver
  loses the trials in flight only. The local cluster's worker processes watch a pipe from the driver
  and exit when it dies (distributed.process.AsyncProcess), so none is left behind;
- records a trial that raises as a row with its error; a worker that dies is replaced by its nanny
  and the scheduler runs its trial again (up to distributed.scheduler.allowed-failures = 3 deaths,
  then the trial is recorded as failed with KilledWorker);
- shows a progress bar with ETA on stderr (tqdm; a log line every 30 s when stderr is not a
  terminal) and ends with the summary (docs/architecture.md s.6 keys + trials_per_s, startup_s, code_version).
"""
from __future__ import annotations

import argparse
import contextlib
import itertools
import logging
import math
import os
import socket
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence, TYPE_CHECKING

from arq_contracts.errors import UserError
from arq_experiments import sweep_store
from arq_experiments.grid import TrialSpec, _error_row, run_trial

if TYPE_CHECKING:
    from distributed import Client

log = logging.getLogger(__name__)

#: queued trials per worker thread: enough to keep every worker busy, few enough that the scheduler
#: holds a small window of a large sweep
QUEUE_PER_THREAD = 2
#: how long --scheduler waits for the connection and for a first worker [s]
CONNECT_TIMEOUT_S = 30.0
PROGRESS_LOG_S = 30.0


def local_workers_default() -> int:
    """One worker process per core this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


class CodeVersionMismatch(RuntimeError):
    """A worker runs other code than the driver: its results would be filed under the driver's identity."""


def run_on_worker(spec: TrialSpec, key: str, version: str,
                  trial_fn: Callable[[TrialSpec], dict] = run_trial) -> dict:
    """The task: fly one trial on a worker and return its row (an exception becomes the row's error)."""
    t0 = time.perf_counter()
    mine = sweep_store.code_version()
    if mine != version:  # not a result: the driver stops, nothing is recorded
        raise CodeVersionMismatch(f"worker {socket.gethostname()}:{os.getpid()} runs code version {mine}, the driver "
                                  f"{version}: install the same code on every worker")
    try:
        row = trial_fn(spec)
    except Exception as exc:  # recorded, not lost
        row = _error_row(spec, exc)
    row["grid_trial_id"] = spec.trial_id()
    row["trial_id"] = key
    row["code_version"] = version
    row["git_describe"] = sweep_store.git_describe()
    row.setdefault("wall_s", time.perf_counter() - t0)
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return row


@dataclass
class SweepSummary:
    trials_total: int
    trials_done: int = 0  # run now, recorded without error
    trials_skipped: int = 0  # already recorded under DIR
    trials_failed: int = 0  # run now, recorded with an error
    wall_s: float = 0.0  # the whole command
    workers: int = 0  # worker threads the trials ran on
    startup_s: float = 0.0  # starting (or connecting to) the cluster
    trials_per_s: float = 0.0  # (done + failed) / (wall_s - startup_s)
    scheduler: str = "local"
    out: str = ""
    code_version: str = ""
    part_files: int = 0

    def as_json(self) -> dict:
        return {k: (round(v, 3) if isinstance(v, float) else v) for k, v in vars(self).items()}


class _Progress:
    """tqdm bar with ETA on a terminal's stderr; otherwise a log line every PROGRESS_LOG_S."""

    def __init__(self, total: int, enabled: bool):
        self.total, self.n, self.failed = total, 0, 0
        self.t0 = self.t_log = time.monotonic()
        self.bar = None
        if enabled and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="trial", file=sys.stderr, dynamic_ncols=True, smoothing=0.1)
        self.log_lines = enabled and self.bar is None

    def update(self, n: int, failed: int) -> None:
        self.n += n
        self.failed += failed
        if self.bar is not None:
            self.bar.update(n)
            if self.failed:
                self.bar.set_postfix(failed=self.failed)
        elif self.log_lines and (time.monotonic() - self.t_log >= PROGRESS_LOG_S or self.n == self.total):
            self.t_log = time.monotonic()
            el = self.t_log - self.t0
            rate = self.n / el if el > 0 else 0.0
            eta = (self.total - self.n) / rate if rate > 0 else math.inf
            log.info("sweep: %d/%d trials (%d failed), %.2f trials/s, ETA %s", self.n, self.total, self.failed, rate,
                     "-" if math.isinf(eta) else f"{eta / 60:.1f} min")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _start_local(workers: int):
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                           scheduler_port=0, dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)
    return cluster, Client(cluster)


def _connect(address: str):
    from distributed import Client

    try:
        client = Client(address, timeout=f"{CONNECT_TIMEOUT_S}s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise UserError(f"--scheduler {address!r}: cannot connect ({type(exc).__name__}: {exc})".splitlines()[0]) from None
    try:
        client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
    except (TimeoutError, OSError):
        client.close()
        raise UserError(f"--scheduler {address!r}: no worker joined within {CONNECT_TIMEOUT_S:g} s") from None
    return client


def _check_versions(client, version: str) -> None:
    """Every worker must run the driver's code (else its rows would be filed under the wrong identity)."""
    versions = client.run(sweep_store.code_version)
    bad = {w: v for w, v in versions.items() if v != version}
    if bad:
        w, v = next(iter(bad.items()))
        raise UserError(f"worker {w} runs code version {v}, this driver {version}: install the same code on every "
                        f"worker ({len(bad)} of {len(versions)} differ)")


def _row_of(fut, spec: TrialSpec, key: str, version: str) -> dict:
    """The finished future's row; a task that could not finish (its worker died every time) as an error row."""
    if fut.status == "finished":
        return fut.result()
    row = _error_row(spec, fut.exception())
    row.update(grid_trial_id=spec.trial_id(), trial_id=key, code_version=version,
               git_describe=sweep_store.git_describe())
    return row


def _not_a_result(fut) -> str | None:
    """Why a finished task holds no result to record (None: it does): cancelled, or other code on its worker."""
    if fut.cancelled():
        return "cancelled"
    if fut.status == "error" and isinstance(fut.exception(), CodeVersionMismatch):
        return str(fut.exception())
    return None


def run_sweep(trials: Sequence[TrialSpec], out: str, workers: int | None = None, scheduler: str | None = None,
              trial_fn: Callable[[TrialSpec], dict] = run_trial, progress: bool = True,
              spec_copy: tuple[bytes, str] | None = None, client: Client | None = None) -> SweepSummary:
    """Run every trial not yet recorded under `out` and record each as it finishes; the summary.

    workers: local worker processes (None: one per core); scheduler: a running Dask scheduler's address
    instead; client: a distributed.Client to use as it is (left open; a notebook's, a benchmark's warm
    cluster). trial_fn: the task (a picklable TrialSpec -> row function; arq_experiments.grid.run_trial).
    """
    from arq_contracts.cli_checks import ensure_out_dir

    t_start = time.perf_counter()
    if workers is not None and scheduler is not None:
        raise UserError("--workers and --scheduler do not go together (the scheduler's cluster has its workers)")
    ensure_out_dir(out, "--out")
    version = sweep_store.code_version()
    summary = SweepSummary(trials_total=len(trials), out=str(out), code_version=version,
                           scheduler=scheduler or "local")
    with sweep_store.FolderLock(out):
        sweep_store.remove_stale_temps(out)
        if spec_copy is not None:
            sweep_store.save_spec_copy(out, *spec_copy)
        done = sweep_store.finished_ids(out)
        todo: dict[str, TrialSpec] = {}
        for spec in trials:
            key = sweep_store.sweep_key(spec, version)
            if key in done:
                summary.trials_skipped += 1
            elif key not in todo:
                todo[key] = spec
        if todo:
            with _cluster(client, scheduler, workers, len(todo)) as c:
                _check_versions(c, version)
                summary.startup_s = time.perf_counter() - t_start
                summary.workers = sum(c.nthreads().values())
                log.info("sweep: %d trials to run (%d already recorded), %d workers%s", len(todo),
                         summary.trials_skipped, summary.workers, "" if scheduler is None else f" at {scheduler}")
                _drive(c, todo, out, trial_fn, summary, progress)
        sweep_store.compact(out)
        summary.part_files = len(sweep_store.part_files(out))
    summary.wall_s = time.perf_counter() - t_start
    ran = summary.trials_done + summary.trials_failed
    run_s = summary.wall_s - summary.startup_s
    summary.trials_per_s = ran / run_s if ran and run_s > 0 else 0.0
    return summary


@contextlib.contextmanager
def _cluster(given, scheduler: str | None, workers: int | None, n_todo: int):
    """The client to submit to: `given` as it is, one connected to `scheduler`, or a LocalCluster's."""
    # the client logs a traceback per failed reconnect when the scheduler goes away; the driver says it in one
    # line (the cancelled trials, _drive) instead (after the import: it sets its loggers' levels)
    import distributed  # noqa: F401

    client_log = logging.getLogger("distributed.client")
    level = client_log.level
    client_log.setLevel(logging.CRITICAL)
    cluster = None
    try:
        if given is not None:
            client = given
        elif scheduler is not None:
            client = _connect(scheduler)
        else:
            n = workers if workers is not None else local_workers_default()
            cluster, client = _start_local(min(n, n_todo))
        try:
            yield client
        finally:
            if given is None:
                client.close()
            if cluster is not None:
                cluster.close()
    finally:
        client_log.setLevel(level)


def _drive(client, todo: dict[str, TrialSpec], out: str, trial_fn, summary: SweepSummary, progress: bool) -> None:
    """Keep QUEUE_PER_THREAD trials per worker thread submitted; write each batch of results as it arrives."""
    from distributed import as_completed

    version = summary.code_version
    pending = iter(todo.items())
    meta: dict = {}

    def submit(k: int) -> list:
        futs = []
        for key, spec in itertools.islice(pending, max(k, 0)):
            f = client.submit(run_on_worker, spec, key, version, trial_fn, key=f"arq-trial-{key}", pure=False)
            meta[f.key] = (spec, key)
            futs.append(f)
        return futs

    bar = _Progress(len(todo), progress)
    try:
        ac = as_completed(submit(max(QUEUE_PER_THREAD * summary.workers, 2)))
        lost, mismatch = 0, None
        for batch in ac.batches():
            # a cancelled task (the scheduler went away, or dropped this client) or one refused by a worker with
            # other code is not a result: not recorded, so the next run flies it
            why = [_not_a_result(f) for f in batch]
            lost += sum(1 for w in why if w is not None)
            mismatch = mismatch or next((w for w in why if w not in (None, "cancelled")), None)
            rows = [_row_of(f, *meta.pop(f.key), version) for f, w in zip(batch, why) if w is None]
            if rows:
                sweep_store.write_part(out, rows)
                failed = [r for r in rows if r.get("error")]
                summary.trials_done += len(rows) - len(failed)
                summary.trials_failed += len(failed)
                bar.update(len(rows), len(failed))
                for r in failed:
                    log.warning("sweep: trial %s (%s %g m/s %+g deg seed %d) failed: %s", r["trial_id"], r["robot"],
                                r["speed_m_s"], r["pitch_deg"], r["seed"], r["error"])
            if lost:
                break
            window = max(QUEUE_PER_THREAD * sum(client.nthreads().values()), 2)
            for f in submit(window - ac.count()):
                ac.add(f)
    finally:
        bar.close()
    recorded = summary.trials_done + summary.trials_failed
    if mismatch:
        raise UserError(f"{mismatch} ({recorded} trials recorded)")
    if lost:
        raise UserError(f"{lost} trial(s) were cancelled by the cluster (scheduler lost?) after {recorded} were "
                        "recorded; run the same command again to fly the rest")


def cli_sweep(args: argparse.Namespace) -> int:
    from arq_contracts.cli import print_json
    from arq_experiments.sweep_spec import load_spec

    px4 = getattr(args, "px4", None)
    inst = getattr(args, "px4_instances", None)
    # a bad spec, PX4 folder or instance range fails here, before a cluster starts
    spec = load_spec(args.spec, px4_dir=str(Path(px4).expanduser().absolute()) if px4 else None,
                     px4_instances=tuple(inst) if inst else None)
    # for good in this process: the client's reconnect tracebacks can come after run_sweep returned (imported
    # first: importing distributed sets its loggers' levels from its config)
    import distributed  # noqa: F401

    logging.getLogger("distributed.client").setLevel(logging.CRITICAL)
    quiet = getattr(args, "quiet", 0) > 0
    s = run_sweep(spec.trials, args.out, workers=args.workers, scheduler=args.scheduler, progress=not quiet,
                  spec_copy=(spec.raw, spec.text_sha256))
    if args.json:
        print_json(s.as_json())
    else:
        ran = s.trials_done + s.trials_failed
        print(f"sweep {args.spec}: {s.trials_total} trials: {ran} run ({s.trials_failed} failed), {s.trials_skipped} "
              f"already recorded; {s.workers} workers, {s.wall_s:.0f} s ({s.trials_per_s:.2f} trials/s after a "
              f"{s.startup_s:.1f} s start-up); results: {s.out} ({s.part_files} part files; arq-sim sweep-report "
              f"{s.out})")
    return 1 if s.trials_failed else 0

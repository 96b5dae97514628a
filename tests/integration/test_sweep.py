"""`arq-sim sweep` on Dask with real collision trials: kill -9 of the driver and resume (nothing lost,
nothing run twice, no orphan workers), a worker that dies mid-trial, a trial that raises, a bad spec,
and the scheduler and a worker as separate processes (`dask scheduler` + `dask worker`, localhost)."""
from __future__ import annotations

import functools
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import cloudpickle
import psutil
import pyarrow.parquet as pq
import pytest

from arq_experiments import sweep_store
from arq_experiments.cli import main
from arq_experiments.grid import TrialSpec
from arq_experiments.sweep import run_sweep

BIN = Path(sys.executable).parent
pytestmark = pytest.mark.slow

SPEC4 = """
[grid]
robot = "quad"
speed_m_s = 2.0
pitch_deg = [0.0, 15.0, -15.0, 30.0]
seeds = 1
"""


def _raw_ids(out: Path) -> list[str]:
    """trial_id of every row of every part file, duplicates included (what was really written)."""
    return [i for f in sweep_store.part_files(out) for i in pq.read_table(f, columns=["trial_id"])["trial_id"].to_pylist()]


def _wait(cond, timeout_s: float, what: str) -> None:
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > timeout_s:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(0.2)


def test_kill_9_of_the_driver_loses_only_trials_in_flight_and_leaves_no_workers(tmp_path):
    spec, out = tmp_path / "spec.toml", tmp_path / "out"
    spec.write_text(SPEC4)
    cmd = [str(BIN / "arq-sim"), "sweep", str(spec), "--out", str(out), "--workers", "2"]
    driver = subprocess.Popen(cmd + ["-q"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    try:
        _wait(lambda: out.is_dir() and sweep_store.part_files(out), 300, "the first part file")
        workers = psutil.Process(driver.pid).children(recursive=True)
        assert workers, "the local cluster's worker processes are the driver's children"
        os.kill(driver.pid, signal.SIGKILL)
        driver.wait(10)
    finally:
        if driver.poll() is None:
            driver.kill()
    _wait(lambda: not any(w.is_running() and w.status() != psutil.STATUS_ZOMBIE for w in workers), 30,
          "the worker processes to exit after the driver's death")
    first = {f.name: f.stat().st_mtime_ns for f in sweep_store.part_files(out)}
    ids_first = _raw_ids(out)
    assert 1 <= len(ids_first) < 4 and len(set(ids_first)) == len(ids_first)

    res = subprocess.run(cmd + ["--json"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)  # --json: stdout is the one JSON object
    assert summary["trials_total"] == 4 and summary["trials_failed"] == 0
    assert summary["trials_skipped"] == len(ids_first) and summary["trials_done"] == 4 - len(ids_first)
    assert summary["workers"] >= 1 and summary["trials_per_s"] > 0
    ids = _raw_ids(out)
    assert len(ids) == 4 and len(set(ids)) == 4  # nothing lost, nothing run twice
    assert all((out / name).stat().st_mtime_ns == t for name, t in first.items())  # the first run's parts untouched
    rows = sweep_store.iter_rows(out)
    assert sorted(r["pitch_deg"] for r in rows) == [-15.0, 0.0, 15.0, 30.0]
    assert all(r["error"] is None and r["code_version"] == sweep_store.code_version() for r in rows)
    assert all(r["detector"] == "imu" and r["a_max_m_s2"] > 0 for r in rows)  # real trials, scored

    again = subprocess.run(cmd + ["--json"], capture_output=True, text=True, timeout=120)
    assert json.loads(again.stdout)["trials_skipped"] == 4 and _raw_ids(out) == ids  # a finished sweep: no work


def _kill_worker_once(marker: str, spec: TrialSpec) -> dict:
    """The first call kills its worker process mid-trial; later calls fly the trial."""
    from arq_experiments.grid import run_trial

    if not os.path.exists(marker):
        Path(marker).write_text(str(os.getpid()))
        os._exit(17)
    return run_trial(spec)


def test_a_dead_worker_is_retried_and_a_raising_trial_is_recorded(tmp_path):
    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers need not import this test
    marker = tmp_path / "killed"
    good = TrialSpec("quad", 2.0, 0.0, 0)
    bad = TrialSpec("arq", 2.0, 0.0, 0, params=(("no_such_field", 1.0),))  # built past the spec's checks
    s = run_sweep([good, bad], str(tmp_path / "out"), workers=1, trial_fn=functools.partial(_kill_worker_once, str(marker)),
                  progress=False)
    assert marker.exists(), "the first trial killed its worker"
    assert (s.trials_total, s.trials_done, s.trials_failed, s.trials_skipped) == (2, 1, 1, 0)
    rows = {r["robot"]: r for r in sweep_store.iter_rows(tmp_path / "out")}
    assert rows["quad"]["error"] is None and rows["quad"]["success"] is True
    assert rows["arq"]["error"].startswith("UserError: unknown robot parameter no_such_field")
    killed_pid = marker.read_text()
    assert all(r["worker"].split(":")[1] != killed_pid for r in rows.values())  # finished by a new process


def test_a_bad_spec_fails_in_one_line_before_any_work(tmp_path, capsys):
    spec, out = tmp_path / "spec.toml", tmp_path / "out"
    spec.write_text(SPEC4.replace("speed_m_s = 2.0", "speed_m_s = 9.0"))
    assert main(["sweep", str(spec), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "speed_m_s must be in [0.1, 6]" in err and not out.exists()
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "not allowed with" in capsys.readouterr().err


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _dask_cluster(address: str) -> list[subprocess.Popen]:
    """`dask scheduler` and one single-threaded `dask worker`, each its own process (and session)."""
    port = address.rsplit(":", 1)[1]
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "start_new_session": True}
    return [subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", port, "--no-dashboard"],
                             **quiet),
            subprocess.Popen([str(BIN / "dask"), "worker", address, "--nworkers", "1", "--nthreads", "1",
                              "--no-dashboard", "--death-timeout", "60"], **quiet)]


def _stop(procs: list[subprocess.Popen]) -> None:
    for p in reversed(procs):
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(20)
        except subprocess.TimeoutExpired:
            p.kill()


def test_scheduler_and_worker_as_separate_processes(tmp_path):
    """Trials run in the worker's processes; when the scheduler dies mid-sweep the driver says so in one
    line and keeps what it recorded, and the same command against a new cluster flies only the rest."""
    spec, out = tmp_path / "spec.toml", tmp_path / "out"
    spec.write_text(SPEC4.replace("[0.0, 15.0, -15.0, 30.0]", "[0.0, 15.0, -15.0]"))
    procs: list[subprocess.Popen] = []
    try:
        address = f"tcp://127.0.0.1:{_free_port()}"
        procs = _dask_cluster(address)
        cmd = [str(BIN / "arq-sim"), "sweep", str(spec), "--out", str(out), "--scheduler", address, "--json"]
        driver = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        _wait(lambda: out.is_dir() and sweep_store.part_files(out), 300, "the first part file")
        worker_pids = {str(p.pid) for p in psutil.Process(procs[1].pid).children(recursive=True)}
        procs[0].kill()  # the scheduler dies mid-sweep
        stdout, stderr = driver.communicate(timeout=120)
        assert driver.returncode == 2 and stdout == ""
        assert stderr.strip().splitlines()[-1].startswith("arq-sim: error: ") and "run the same command again" in stderr
        assert "Traceback" not in stderr
        first = sweep_store.iter_rows(out)
        assert 1 <= len(first) < 3 and all(r["worker"].split(":")[1] in worker_pids for r in first)  # run over there
        _stop(procs)

        address = f"tcp://127.0.0.1:{_free_port()}"
        procs = _dask_cluster(address)
        cmd[cmd.index("--scheduler") + 1] = address
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr
        summary = json.loads(res.stdout)
        assert (summary["trials_skipped"], summary["trials_done"]) == (len(first), 3 - len(first))
        assert (summary["workers"], summary["scheduler"]) == (1, address)
        ids = _raw_ids(out)
        assert len(ids) == 3 and len(set(ids)) == 3
    finally:
        _stop(procs)

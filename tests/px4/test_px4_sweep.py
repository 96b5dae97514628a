"""`arq-sim sweep` with `autopilot = "px4"`: a trial on real PX4 SITL (its own instance on the worker), two
workers each with its own PX4, a PX4 killed mid-trial recorded as that trial's error, and no PX4 or worker
process left after the sweep or after a kill -9 of the driver mid-trial.

The PX4s take instance indices 30..39 (px4_instances): clear of the other PX4 tests' 1..9, and of other users
of this machine."""
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import psutil
import pytest

from arq_experiments import sweep_store

pytestmark = [pytest.mark.px4, pytest.mark.slow]
BIN = Path(sys.executable).parent


INSTANCES = range(30, 40)


def _spec(tmp_path: Path, px4_root: Path, robot: str = "quad", seeds: int = 1) -> Path:
    p = tmp_path / "spec.toml"
    p.write_text(f'[grid]\nrobot = "{robot}"\nspeed_m_s = 2.0\npitch_deg = 0.0\nseeds = {seeds}\nautopilot = "px4"\n'
                 f'px4_dir = "{px4_root}"\npx4_instances = [{INSTANCES[0]}, {INSTANCES[-1]}]\n')
    return p


def _instance(p: psutil.Process) -> int | None:
    """The -i argument of a px4 command line (None: gone, or not PX4)."""
    try:
        cmd = p.cmdline()
    except psutil.Error:
        return None
    return int(cmd[cmd.index("-i") + 1]) if "-i" in cmd[:-1] else None


def _our_px4s() -> list[psutil.Process]:
    """Every running PX4 with an instance index of ours (any parent: a PX4 left behind has lost its own)."""
    out = []
    for p in psutil.process_iter(["name"]):
        try:
            if p.info["name"] == "px4" and p.status() != psutil.STATUS_ZOMBIE and _instance(p) in INSTANCES:
                out.append(p)
        except psutil.Error:
            pass
    return out


def _px4_children(pid: int) -> list[psutil.Process]:
    """The px4 processes among pid's descendants. A child can exit between children() and name() (a PX4 or
    the sweep's short-lived helpers ending): it is skipped, not an error."""
    out = []
    for k in psutil.Process(pid).children(recursive=True):
        try:
            if k.name() == "px4":
                out.append(k)
        except psutil.NoSuchProcess:
            pass
    return out


def _first_px4s(driver_pid: int, poll_s: float) -> list[psutil.Process]:
    """Wait (at most 180 s) until the driver has a px4 descendant; return them."""
    t0 = time.monotonic()
    while not (px4 := _px4_children(driver_pid)):
        assert time.monotonic() - t0 < 180, "no PX4 process started"
        time.sleep(poll_s)
    return px4


class _Px4Watch:
    """Samples the driver's px4 descendants while it runs: {pid: instance} and the most seen alive at once."""

    def __init__(self, driver_pid: int):
        self.seen: dict[int, int | None] = {}
        self.most_at_once = 0
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, args=(driver_pid,), daemon=True)
        self._t.start()

    def _run(self, pid: int) -> None:
        while not self._stop.is_set():
            try:
                kids = _px4_children(pid)
            except psutil.Error:
                return
            alive = {k.pid: _instance(k) for k in kids}
            self.seen.update({k: i for k, i in alive.items() if i is not None})
            self.most_at_once = max(self.most_at_once, len(alive))
            time.sleep(0.2)

    def stop(self) -> None:
        self._stop.set()
        self._t.join(5)


def test_two_workers_fly_on_their_own_px4_and_leave_none(px4_build, tmp_path):
    """ARQ 2 m/s 0 deg, seeds 0-1, on 2 workers: each trial on a PX4 of its own, rows complete, no PX4 left."""
    out = tmp_path / "out"
    driver = subprocess.Popen([str(BIN / "arq-sim"), "sweep", str(_spec(tmp_path, px4_build.root, "arq", seeds=2)),
                               "--out", str(out), "--workers", "2", "--json", "-q"], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, start_new_session=True)
    watch = _Px4Watch(driver.pid)
    try:
        stdout, stderr = driver.communicate(timeout=300)
    finally:
        watch.stop()
        if driver.poll() is None:
            driver.kill()
    assert driver.returncode == 0, stderr
    summary = json.loads(stdout)
    assert (summary["trials_done"], summary["trials_failed"], summary["workers"]) == (2, 0, 2)
    rows = sorted(sweep_store.iter_rows(out), key=lambda r: r["seed"])
    assert [(r["robot"], r["speed_m_s"], r["pitch_deg"], r["seed"]) for r in rows] == [("arq", 2.0, 0.0, 0),
                                                                                      ("arq", 2.0, 0.0, 1)]
    for r in rows:
        assert r["autopilot"] == "px4" and r["error"] is None, r["error"]
        assert isinstance(r["success"], bool) and isinstance(r["success_strict"], bool)
        assert set(r["criteria"]) and all(isinstance(v, bool) for v in r["criteria"].values())
        assert r["detector"] == "hall" and r["contact_speed_m_s"] > 1.0 and r["a_max_m_s2"] > 0
    # a PX4 identity of its own: never an emulated trial's
    assert len({r["trial_id"] for r in rows}) == 2
    assert len(watch.seen) >= 2 and set(watch.seen.values()) <= set(INSTANCES), watch.seen
    if watch.most_at_once >= 2:  # side by side (the usual case): the lock gave them different indices
        assert len(set(watch.seen.values())) >= 2, watch.seen
    assert not _still_running(watch.seen) and not _our_px4s(), _our_px4s()


def _still_running(pids) -> list[int]:
    """The pids that still run (a zombie has exited: its parent, gone, cannot reap it yet)."""
    left = []
    for pid in pids:
        try:
            if psutil.Process(pid).status() != psutil.STATUS_ZOMBIE:
                left.append(pid)
        except psutil.NoSuchProcess:
            pass
    return left


def test_a_sweep_trial_on_px4(px4_build, tmp_path):
    out = tmp_path / "out"
    res = subprocess.run([str(BIN / "arq-sim"), "sweep", str(_spec(tmp_path, px4_build.root)), "--out", str(out),
                          "--workers", "1", "--json"], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["trials_done"] == 1
    (row,) = sweep_store.iter_rows(out)
    assert row["autopilot"] == "px4" and row["error"] is None and row["detector"] == "imu"
    assert 200 < row["a_max_m_s2"] < 700  # the same physics as the emulated autopilot's trial


def test_kill_9_of_the_driver_leaves_no_px4(px4_build, tmp_path):
    driver = subprocess.Popen([str(BIN / "arq-sim"), "sweep", str(_spec(tmp_path, px4_build.root)), "--out",
                               str(tmp_path / "out"), "--workers", "1", "-q"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        _first_px4s(driver.pid, 0.3)
        time.sleep(2.0)  # PX4 booting or flying: mid-trial
        kids = psutil.Process(driver.pid).children(recursive=True)
        os.kill(driver.pid, signal.SIGKILL)
        driver.wait(10)
    finally:
        if driver.poll() is None:
            driver.kill()
    t0 = time.monotonic()
    while any(k.is_running() and k.status() != psutil.STATUS_ZOMBIE for k in kids):
        assert time.monotonic() - t0 < 30, [k for k in kids if k.is_running()]
        time.sleep(0.3)
    assert not _our_px4s(), _our_px4s()


def test_a_px4_killed_mid_trial_is_that_trials_error_and_the_sweep_goes_on(px4_build, tmp_path):
    out = tmp_path / "out"
    driver = subprocess.Popen([str(BIN / "arq-sim"), "sweep", str(_spec(tmp_path, px4_build.root, "quad", seeds=2)),
                               "--out", str(out), "--workers", "1", "--json", "-q"], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        px4 = _first_px4s(driver.pid, 0.2)
        time.sleep(3.0)  # booted (about 1-2 s) and flying
        px4[0].kill()
        stdout, stderr = driver.communicate(timeout=300)
    finally:
        if driver.poll() is None:
            driver.kill()
    assert driver.returncode == 1, stderr  # the sweep finished, with a failed trial
    summary = json.loads(stdout)
    assert (summary["trials_done"], summary["trials_failed"]) == (1, 1)
    failed, flown = sorted(sweep_store.iter_rows(out), key=lambda r: r["error"] is None)
    assert failed["autopilot"] == "px4" and re.match(r"Px4Error: PX4 \(instance 3\d, ", failed["error"]), failed["error"]
    assert "\n" not in failed["error"] and failed["success"] is None
    assert flown["error"] is None and flown["seed"] != failed["seed"] and isinstance(flown["success"], bool)
    assert not _our_px4s(), _our_px4s()

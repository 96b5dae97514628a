"""`arq-sim sweep` with `autopilot = "px4"`: a trial on real PX4 SITL (its own instance on the worker), and
no PX4 or worker process left after a kill -9 of the driver mid-trial."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from arq_experiments import sweep_store

pytestmark = [pytest.mark.px4, pytest.mark.slow]
BIN = Path(sys.executable).parent


def _spec(tmp_path: Path, px4_root: Path) -> Path:
    p = tmp_path / "spec.toml"
    p.write_text(f'[grid]\nrobot = "quad"\nspeed_m_s = 2.0\npitch_deg = 0.0\nautopilot = "px4"\npx4_dir = "{px4_root}"\n')
    return p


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
        t0, px4 = time.monotonic(), []
        while not px4:
            assert time.monotonic() - t0 < 180, "no PX4 process started"
            time.sleep(0.3)
            kids = psutil.Process(driver.pid).children(recursive=True)
            px4 = [k for k in kids if k.name() == "px4"]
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

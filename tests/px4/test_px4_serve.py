"""`arq-sim serve --autopilot px4` as a user runs it: PX4's MAVLink where PX4 SITL has it, the Nano's
pty, a clean stop on SIGTERM with PX4's ULog collected."""
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

pytestmark = [pytest.mark.px4, pytest.mark.e2e, pytest.mark.slow]
REPO = Path(__file__).resolve().parents[2]


def test_serve_px4_speaks_like_px4_sitl_and_stops_cleanly(px4_build, tmp_path):
    link = tmp_path / "nano"
    cmd = [sys.executable, "-m", "arq_experiments.cli", "serve", "--autopilot", "px4", "--px4", str(px4_build.root),
           "--robot", "arq", "--hall-link", str(link), "--px4-log", str(tmp_path / "px4"), "--duration", "60"]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        banner = []
        t_end = time.monotonic() + 120
        while not any("udpin://" in ln for ln in banner):
            line = proc.stdout.readline()
            assert line and time.monotonic() < t_end, f"no banner: {banner} {proc.stderr.read()[-1500:]}"
            banner.append(line)
        port = int(re.search(r"udpin://127\.0\.0\.1:(\d+)", "".join(banner)).group(1))
        assert "autopilot px4" in banner[0] and 14540 <= port <= 14549
        m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}")
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=20)
        assert hb is not None and hb.get_srcSystem() == 1  # MAV_SYS_ID 1, as on the robot
        assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4
        m.close()
        time.sleep(1.0)  # the Nano's frames reach the pty
        assert link.is_symlink() and os.path.exists(os.readlink(link))
    finally:
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err[-1500:]
    last = out.strip().splitlines()[-1]
    assert "PX4 answered" in last and ".ulg" in last, last
    ulog = Path(last.split("ULog: ")[1].split(",")[0].strip())
    assert ulog.is_file() and ulog.stat().st_size > 0

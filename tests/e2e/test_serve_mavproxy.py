"""MAVProxy (unmodified, no console/map) connects to `arq-sim serve`, names the PX4 mode and arms."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.e2e

from _serve_helpers import serve  # noqa: E402

MAVPROXY = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent)) or shutil.which("mavproxy.py")


@pytest.mark.skipif(MAVPROXY is None, reason="mavproxy.py not installed (pip install mavproxy)")
def test_mavproxy_shows_mode_by_name_and_arms(tmp_path):
    with serve(robot="quad", duration_s=30, tmp_path=tmp_path) as (proc, port, _):
        # stdin is a pipe: MAVProxy reads its commands from it, no terminal needed
        mp = subprocess.Popen([MAVPROXY, f"--master=udpin:127.0.0.1:{port}", f"--state-basedir={tmp_path}"],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              cwd=tmp_path)
        os.set_blocking(mp.stdout.fileno(), False)
        out = ""
        sent = False
        t_end = time.monotonic() + 15
        try:
            while time.monotonic() < t_end and "ARMED" not in out.replace("DISARMED", ""):
                try:
                    out += os.read(mp.stdout.fileno(), 65536).decode(errors="replace")
                except BlockingIOError:
                    pass
                if "Mode POSCTL" in out and not sent:
                    mp.stdin.write("arm throttle\n")
                    mp.stdin.flush()
                    sent = True
                time.sleep(0.1)
        finally:
            try:
                mp.stdin.write("exit\n")
                mp.stdin.flush()
                mp.wait(timeout=5)
            except (OSError, subprocess.TimeoutExpired):
                mp.kill()
                mp.wait()
    assert "Detected vehicle 1:1" in out, out
    assert "Mode POSCTL" in out, out  # PX4's custom_mode decoded by name
    assert "COMPONENT_ARM_DISARM: ACCEPTED" in out, out
    assert "ARMED" in out.replace("DISARMED", ""), out
    assert "Armed by external command" in proc.stderr_text

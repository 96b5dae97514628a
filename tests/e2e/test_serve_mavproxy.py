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
from sim_bridge.mavlink_server.parameters import PARAMS  # noqa: E402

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


class _Mavproxy:
    """MAVProxy driven through its stdin, its output collected."""

    def __init__(self, port: int, tmp_path: Path):
        self.p = subprocess.Popen([MAVPROXY, f"--master=udpin:127.0.0.1:{port}", f"--state-basedir={tmp_path}"],
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                  cwd=tmp_path)
        os.set_blocking(self.p.stdout.fileno(), False)
        self.out = ""

    def read(self) -> str:
        try:
            self.out += os.read(self.p.stdout.fileno(), 65536).decode(errors="replace")
        except BlockingIOError:
            pass
        return self.out

    def wait_for(self, text: str, timeout_s: float = 15.0, after: int = 0) -> bool:
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            if text in self.read()[after:]:
                return True
            time.sleep(0.1)
        return False

    def cmd(self, line: str) -> int:
        mark = len(self.read())
        self.p.stdin.write(line + "\n")
        self.p.stdin.flush()
        return mark

    def close(self) -> None:
        try:
            self.cmd("exit")
            self.p.wait(timeout=5)
        except (OSError, subprocess.TimeoutExpired):
            self.p.kill()
            self.p.wait()


WPL = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.0\t1
1\t0\t3\t22\t0\t0\t0\t0\t47.397742\t8.545594\t3.0\t1
2\t0\t3\t16\t0\t0\t0\t0\t47.397790\t8.545594\t3.0\t1
3\t0\t3\t21\t0\t0\t0\t0\t47.397742\t8.545594\t0.0\t1
"""


@pytest.mark.skipif(MAVPROXY is None, reason="mavproxy.py not installed (pip install mavproxy)")
def test_mavproxy_params_missions_fence_rally_and_modes_as_with_px4(tmp_path):
    """What MAVProxy prints against PX4 SITL SIH for the same commands (recorded there, docs/mavlink.md):
    integer parameters as set (PX4's bytewise encoding), `wp load` then `wp list` round-trip a mission,
    `fence list` / `rally list` get an empty list, `mode` lists PX4's modes."""
    (tmp_path / "m.txt").write_text(WPL)
    with serve(robot="quad", duration_s=90, tmp_path=tmp_path) as (proc, port, _):
        mp = _Mavproxy(port, tmp_path)
        try:
            assert mp.wait_for("Mode POSCTL", 30), mp.out
            assert mp.wait_for(f"Received {len(PARAMS)} parameters", 30), mp.out  # all of them, none by FTP
            mark = mp.cmd("param show SYS_AUTOSTART")
            assert mp.wait_for("SYS_AUTOSTART    4001", after=mark), mp.out[mark:]
            mp.cmd("param set RTL_CONE_ANG 30")
            time.sleep(1.0)
            mark = mp.cmd("param show RTL_CONE_ANG")
            assert mp.wait_for("RTL_CONE_ANG     30", after=mark), mp.out[mark:]
            mark = mp.cmd("param show MIS_TAKEOFF_ALT")
            assert mp.wait_for("MIS_TAKEOFF_ALT  2.5", after=mark), mp.out[mark:]
            mark = mp.cmd("wp load m.txt")
            assert mp.wait_for("Sent all 4 waypoints", after=mark), mp.out[mark:]
            assert mp.wait_for("Got MISSION_ACK: TYPE_MISSION: ACCEPTED", after=mark), mp.out[mark:]
            mark = mp.cmd("wp list")
            assert mp.wait_for("Saved 4 waypoints", after=mark), mp.out[mark:]
            listed = mp.out[mark:]
            assert "Requesting 4 waypoints" in listed
            assert "16 6 47.3977900000 8.5455940000 3.000000" in listed and "21 6 47.3977420000" in listed
            for what in ("fence", "rally"):
                mark = mp.cmd(f"{what} list")
                assert mp.wait_for(f"Requesting 0 {what} items", after=mark), (what, mp.out[mark:])
            mark = mp.cmd("mode")
            assert mp.wait_for("Available modes:  MANUAL, STABILIZED, ACRO", after=mark), mp.out[mark:]
            assert "POSCTL, LOITER, MISSION, RTL, LAND" in mp.out[mark:]
        finally:
            mp.close()
    assert "mavlink/companion: mission: 4 items stored" in proc.stderr_text

"""MAVLink 2 signing end to end: `arq-sim serve --signing-key FILE` and `arq-companion run` with
`[link].signing_key_hex` in its config.

The emulator behaves like PX4 with MAV_SIGN_CFG set (sim_bridge/mavlink_server.py): it signs what it
sends and drops unsigned or badly signed input. So
- the same key: the hover mission flies and completes;
- a different key: the companion's pymavlink rejects every (wrongly signed) autopilot message, sees
  no heartbeat and exits 2 with the one-line "no autopilot heartbeat" error;
- no key: the companion hears the autopilot (pymavlink without a key parses signed input), but its
  unsigned commands and setpoints are dropped: after three unacknowledged attempts (the core's
  re-requests included) it exits 3 with one line saying so; the emulator never armed.
Real processes in real time: marked e2e + slow.
"""
from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from arq_experiments import demo

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

KEY = bytes(range(32))
OTHER_KEY = bytes(range(100, 132))


def _serve_signed(tmp_path: Path):
    """serve with --signing-key (demo.start_serve waits for the banner and the pty)."""
    key_file = tmp_path / "mavlink.key"
    key_file.write_text(KEY.hex() + "\n")
    port = demo.free_udp_port()
    proc, link = demo.start_serve(tmp_path, "arq", port, 120.0, ("--signing-key", str(key_file)))
    return proc, port, link


def _companion(tmp_path: Path, port: int, hall: Path, key: bytes | None, timeout_s: float = 90.0):
    cfg = tmp_path / "companion.toml"
    signing = f'signing_key_hex = "{key.hex()}"\n' if key is not None else ""
    cfg.write_text(f"[mission]\nhover_s = 1.0\nsettle_s = 0.5\n\n[link]\nconnect_timeout_s = 5.0\n{signing}")
    return subprocess.run(demo.companion_cmd(port, hall, cfg, "hover", tmp_path / "logs"),
                          capture_output=True, text=True, timeout=timeout_s)


def _fly(tmp_path: Path, key: bytes | None):
    serve, port, hall = _serve_signed(tmp_path)
    try:
        comp = _companion(tmp_path, port, hall, key)
    finally:
        demo.stop(serve)
    return comp, (tmp_path / "serve.log").read_text()


def test_same_key_flies_the_hover_mission(tmp_path):
    comp, serve_log = _fly(tmp_path, KEY)
    assert comp.returncode == 0, comp.stderr
    summary = json.loads(comp.stdout)
    assert summary["mission"] == "hover" and summary["completed"] is True
    assert "Armed by external command" in serve_log and "-> OFFBOARD" in serve_log
    # what the companion logged was signed: every MAVLink 2 packet in its tlog carries the signature flag
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(str(Path(summary["log_dir"]) / "flight.tlog"))
    flags = []
    while (msg := m.recv_match()) is not None:
        buf = msg.get_msgbuf()
        if buf[0] == 0xFD:
            flags.append(buf[2] & 0x01)
    assert flags and all(flags)


def test_wrong_key_never_hears_the_autopilot(tmp_path):
    comp, serve_log = _fly(tmp_path, OTHER_KEY)
    assert comp.returncode == 2
    err = comp.stderr.strip().splitlines()
    assert len(err) == 1 and "no autopilot heartbeat" in err[0] and "Traceback" not in comp.stderr
    assert "Armed by external command" not in serve_log


def test_unsigned_companion_cannot_take_control(tmp_path):
    comp, serve_log = _fly(tmp_path, None)
    # The autopilot drops unsigned messages, as PX4 does: the companion's commands go unanswered,
    # which it reports as such (exit 3, docs/companion.md) after MAVSDK's three attempts.
    assert comp.returncode == 3, comp.stderr
    err = comp.stderr.strip().splitlines()
    assert len(err) == 1 and "did not acknowledge" in err[0]
    assert json.loads(comp.stdout)["completed"] is False
    assert "Armed by external command" not in serve_log and "-> OFFBOARD" not in serve_log

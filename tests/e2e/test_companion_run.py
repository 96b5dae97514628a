"""arq-companion run against a real `arq-sim serve` subprocess: UDP MAVLink + the emulated Nano's pty.

Real time and real processes, so these take tens of seconds: marked e2e + slow.
"""
from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from arq_experiments import demo

pytestmark = [pytest.mark.e2e, pytest.mark.slow]


def _tlog_types(path: Path) -> list[str]:
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(str(path))
    out = []
    while (msg := m.recv_match()) is not None:
        out.append(msg.get_type())
    return out


def test_wall_mission_over_sockets_matches_lockstep(tmp_path):
    code, summary, out = demo.run_demo(tmp_path, "arq", "wall", 2.0, timeout_s=150)
    assert code == 0, (out / "companion.log").read_text()
    assert summary["mission"] == "wall" and summary["completed"] is True
    assert len(summary["impacts"]) == 1
    imp = summary["impacts"][0]
    assert imp["direction_nwu"][0] > 0.95  # the wall is north (+x)
    assert 1.5 < imp["speed_m_s"] < 2.5
    log_dir = Path(summary["log_dir"])
    types = set(_tlog_types(log_dir / "flight.tlog"))
    assert {"HEARTBEAT", "LOCAL_POSITION_NED", "SET_ATTITUDE_TARGET", "COMMAND_LONG", "COMMAND_ACK"} <= types
    rows = (log_dir / "signals.csv").read_text().splitlines()
    assert rows[0].startswith("t_s,phase") and len(rows) > 1000
    assert any(",recover," in r for r in rows) and rows[-1].count(",") == rows[0].count(",")
    _check_one_time_base(log_dir, out / "truth.csv")

    # docs/architecture.md s.5: the same experiment in lockstep gives the same outcome
    from companion.config import load_config
    from arq_experiments.runner import LockstepRun

    cfg = load_config(out / "companion.toml")
    res = LockstepRun("arq", "wall", cfg, seed=0).run(60.0)
    assert res.summary["completed"] is True and len(res.summary["impacts"]) == 1
    # both recover to (and land at) the eq. (17) setpoint, 0.1 m back from where the impact was seen
    assert np.allclose(res.summary["final_pos_nwu_m"][:2], summary["final_pos_nwu_m"][:2], atol=0.05)


def _check_one_time_base(log_dir: Path, truth_csv: Path) -> None:
    """docs/companion.md, "Logs": signals.csv joins the simulator's truth.csv through t_autopilot_s,
    and the tlog through the messages' time_boot_ms (the poses': t_autopilot_s; the setpoints': t_s)."""
    from pymavlink import mavutil

    sig = {k: np.asarray(v) for k, v in demo._read_csv(log_dir / "signals.csv").items()}
    truth = {k: np.asarray(v) for k, v in demo._read_csv(truth_csv).items()}
    t_ap = sig["t_autopilot_s"]
    ok = np.isfinite(t_ap)
    assert ok.mean() > 0.9
    # the estimate at its autopilot time is the truth at that simulation time, from take-off through the
    # 2 m/s approach to the wall (10 ms off would be 2 cm there; after the impact the EKF-like estimate
    # is wrong for a while, a matter of the estimator, not of the clocks)
    t_hit = truth["t_s"][int(np.argmin(np.diff(truth["vx_nwu_m_s"])))]
    approach = ok & (t_ap < t_hit - 0.02)
    err = sig["x_nwu_m"][approach] - np.interp(t_ap[approach], truth["t_s"], truth["x_nwu_m"])
    fast = np.interp(t_ap[approach], truth["t_s"], truth["vx_nwu_m_s"]) > 1.5
    assert fast.sum() > 50 and np.sqrt(np.mean(err ** 2)) < 0.005, np.sqrt(np.mean(err ** 2))
    assert np.abs(err[fast]).max() < 0.015, np.abs(err[fast]).max()
    boot_ms: dict[str, set] = {"pose": set(), "setpoint": set()}
    m = mavutil.mavlink_connection(str(log_dir / "flight.tlog"))
    while (msg := m.recv_match(type=["LOCAL_POSITION_NED", "ATTITUDE_QUATERNION", "SET_ATTITUDE_TARGET"])) is not None:
        boot_ms["setpoint" if msg.get_type() == "SET_ATTITUDE_TARGET" else "pose"].add(msg.time_boot_ms)
    assert {round(t * 1000) for t in t_ap[ok]} <= boot_ms["pose"]
    setpoint_rows = {int(t * 1000 + 1e-6) for t in sig["t_s"][np.isfinite(sig["thrust_N"])]}
    assert len(boot_ms["setpoint"] & setpoint_rows) > 0.99 * len(boot_ms["setpoint"]) > 1000


def _serve(tmp_path, duration_s):
    port = demo.free_udp_port()
    proc, hall = demo.start_serve(tmp_path, "arq", port, duration_s)
    return port, proc, hall


def _companion(tmp_path, port, hall, mission="hover", hover_s=30.0):
    cfg = tmp_path / "c.toml"
    cfg.write_text(f"[mission]\nhover_s = {hover_s}\nsettle_s = 0.5\n")
    return subprocess.Popen(demo.companion_cmd(port, hall, cfg, mission, tmp_path / "logs"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for(path_glob_dir: Path, text: str, timeout_s: float, proc=None) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"companion exited early ({proc.returncode}): {proc.stderr.read()}")
        for p in path_glob_dir.glob("logs/*/signals.csv"):
            if text in p.read_text():
                return True
        time.sleep(0.2)
    return False


def test_sigterm_in_flight_leaves_offboard_and_closes_logs(tmp_path):
    port, serve, hall = _serve(tmp_path, 90)
    try:
        comp = _companion(tmp_path, port, hall)
        assert _wait_for(tmp_path, ",hover_pre,", 60, comp), "companion never reached the hover"
        comp.send_signal(signal.SIGTERM)
        out, err = comp.communicate(timeout=20)
        assert comp.returncode == 143, err
        summary = json.loads(out)
        assert summary["completed"] is False and summary["final_pos_nwu_m"][2] > 0.5
        assert "stopped by SIGTERM" in err and summary["armed_in_air"] is True  # left in HOLD, as documented
        assert err.strip().splitlines()[-1].startswith("arq-companion: WARNING: the vehicle is still ARMED")
        log_dir = Path(summary["log_dir"])
        rows = (log_dir / "signals.csv").read_text().splitlines()
        assert rows[-1].count(",") == rows[0].count(",")  # closed cleanly: no torn last row
        assert "COMMAND_LONG" in _tlog_types(log_dir / "flight.tlog")
    finally:
        demo.stop(serve)
    assert "OFFBOARD -> HOLD" in (tmp_path / "serve.log").read_text()


def test_link_loss_stops_streaming_and_reports(tmp_path):
    port, serve, hall = _serve(tmp_path, 90)
    try:
        comp = _companion(tmp_path, port, hall)
        assert _wait_for(tmp_path, ",hover_pre,", 60, comp), "companion never reached the hover"
        demo.stop(serve)  # the autopilot vanishes mid-flight
        out, err = comp.communicate(timeout=20)
    finally:
        demo.stop(serve)
    assert comp.returncode == 4, err
    # the reason, then, last, where the vehicle was when last heard (armed in the air: said so, never silent)
    *_, reason, last = err.strip().splitlines()
    assert reason.startswith("arq-companion: MAVLink link lost: nothing from the autopilot for"), err
    assert last.startswith("arq-companion: WARNING: the vehicle is still ARMED and in the air"), err
    summary = json.loads(out)
    assert summary["completed"] is False and summary["armed_in_air"] is True and summary["safe_landing"] is None
    # declared after link_loss_s (1 s, as documented), not after the pose timeout plus another second
    silent_s = float(re.search(r"nothing from the autopilot for ([0-9.]+) s", err).group(1))
    assert 0.9 <= silent_s <= 1.2, err


def test_link_check_against_serve(tmp_path):
    port, serve, hall = _serve(tmp_path, 60)
    try:
        r = subprocess.run([sys.executable, "-m", "companion.cli", "link-check", "--mavlink",
                            f"udpin://127.0.0.1:{port}", "--timeout", "10", "--json"],
                           capture_output=True, text=True, timeout=60)
    finally:
        demo.stop(serve)
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["ok"] and rep["autopilot"]["autopilot"] == 12 and rep["autopilot"]["mode"] == "POSCTL"
    assert rep["rates_hz"]["LOCAL_POSITION_NED"] > 50  # asked for 100 Hz with SET_MESSAGE_INTERVAL
    # the failsafe parameters were read; the emulator's defaults are safe
    assert rep["params"]["COM_OF_LOSS_T"] == 1.0 and rep["params"]["COM_DISARM_LAND"] == 2.0
    assert rep["param_warnings"] == []

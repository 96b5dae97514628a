"""`arq-companion run` against a scripted fake PX4 on loopback UDP: a refused OFFBOARD ends the run
with one line naming it, exit 3, and complete logs."""
from __future__ import annotations

import threading
import time

from pymavlink import mavutil

from companion.cli import main
from arq_experiments.demo import free_udp_port


def _fake_px4(port: int, stop: threading.Event) -> None:
    """Heartbeat + a level pose at 50 Hz to 127.0.0.1:port; every DO_SET_MODE is DENIED."""
    px4 = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    t_hb = 0.0
    while not stop.is_set():
        now = time.monotonic()
        if now - t_hb > 0.2:
            px4.mav.heartbeat_send(2, 12, 1, 3 << 16, 3)
            t_hb = now
        px4.mav.local_position_ned_send(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        px4.mav.attitude_quaternion_send(0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        while (m := px4.recv_msg()) is not None:
            if m.get_type() == "COMMAND_LONG":
                px4.mav.command_ack_send(m.command, 2 if m.command == 176 else 0)
        time.sleep(0.02)
    px4.close()


def test_refused_offboard_is_one_line_and_exit_3(tmp_path, capsys):
    port = free_udp_port()
    stop = threading.Event()
    th = threading.Thread(target=_fake_px4, args=(port, stop), daemon=True)
    th.start()
    try:
        rc = main(["run", "--mavlink", f"udpin://127.0.0.1:{port}", "--hall", "loop://", "--config",
                   str(_quad_cfg(tmp_path)), "--mission", "hover", "--log", str(tmp_path / "logs"), "--json"])
    finally:
        stop.set()
        th.join(5)
    cap = capsys.readouterr()
    assert rc == 3
    assert cap.err.strip().splitlines()[-1] == "arq-companion: autopilot refused mode OFFBOARD (MAV_RESULT_DENIED)"
    assert '"completed": false' in cap.out
    (run_dir,) = (tmp_path / "logs").iterdir()
    rows = (run_dir / "signals.csv").read_text().splitlines()
    assert len(rows) > 10 and ",prestream," in rows[-1]


def _quad_cfg(tmp_path):
    # quad: IMU detection, so no Hall port is opened (loop:// would be fine too)
    p = tmp_path / "q.toml"
    p.write_text('[vehicle]\nrobot = "quad"\n[link]\nconnect_timeout_s = 5.0\n')
    return p

"""hall-monitor / hall-calibrate: bad input -> one line + exit 2; calibrate end to end over socket://."""
import socket
import threading

import numpy as np
import pytest

from companion.cli import main
from companion.hall.calibration import Calibration
from companion.hall.tools import parse_lengths
from sim_bridge.hall_emulator import HallEmulator
from sim_bridge.hall_sensor import HallSensor, sensor_volts


@pytest.mark.parametrize("argv, match", [
    (["hall-calibrate", "--hall", "loop://", "--lengths", "0.19,abc,0.15", "--out", "x.toml"], "--lengths must be comma-separated numbers"),
    (["hall-calibrate", "--hall", "loop://", "--lengths", "0.19,0.18", "--out", "x.toml"], "at least 3 distinct"),
    (["hall-calibrate", "--hall", "loop://", "--lengths", "0.19,0.18,0.5", "--out", "x.toml"], "outside the arm's range"),
    (["hall-calibrate", "--hall", "loop://", "--lengths", "0.19,0.18,0.17", "--out", "/nonexistent/dir/x.toml"], "--out"),
    (["hall-monitor", "--hall", "bogus://nowhere", "--duration", "0.1"], "cannot open --hall 'bogus://nowhere'"),
    (["hall-monitor", "--hall", "/dev/arq-no-such-port", "--duration", "0.1"], "cannot open --hall"),
    (["hall-monitor", "--hall", "loop://", "--calibration", "/nonexistent/cal.toml"], "does not exist"),
    (["hall-monitor", "--hall", "loop://", "--duration", "-1"], "--duration"),
])
def test_bad_input_one_line_exit_2(capsys, argv, match):
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert match in err and err.count("\n") == 1 and "Traceback" not in err and out == ""


def test_parse_lengths():
    assert parse_lengths(" 0.19, 0.17 ,0.15,") == [0.19, 0.17, 0.15]


def test_monitor_runs_on_loop_url(capsys):
    assert main(["hall-monitor", "--hall", "loop://", "--duration", "0.2"]) == 0
    assert "hall-monitor: loop://" in capsys.readouterr().out


def test_calibrate_over_socket_recovers_the_emulator_calibration(tmp_path, capsys):
    # the simulated Nano's four sensors with manufacturing spread (quiescent volts, magnet gap)
    truth = [HallSensor(quiescent_volts=v, gap_free_m=g) for v, g in zip((2.45, 2.5, 2.55, 2.52), (0.011, 0.012, 0.013, 0.0125))]
    emu = HallEmulator(truth, noise_volts=0.003, seed=4)
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    stop = threading.Event()

    def serve():  # a Nano whose arms sit at the lengths in order, 600 frames each
        c, _ = srv.accept()
        t = 0.0
        emu.sample(t, [0.19] * 4)
        try:
            while not stop.is_set():
                t += 0.01
                c.sendall(emu.sample_bytes(t, [0.19] * 4))
                stop.wait(0.01)  # ~real time, so little queues up in the socket
        except OSError:
            pass
        c.close()

    # Lengths change while recording: drive the emulator from a shared schedule instead. Which
    # frames belong to a length is decided by their Nano timestamp, not by how fast the threads run:
    # frames of the previous length still in flight (socket, reader, queue) are never counted.
    schedule = [0.19, 0.18, 0.17, 0.16]
    state = {"i": 0}
    started_s = {}  # schedule index -> emulator time of the first chunk at that length
    lock = threading.Lock()
    orig = emu.sample_bytes

    def scheduled(t, _lengths):
        with lock:
            i = min(state["i"], 3)
            started_s.setdefault(i, t)
        return orig(t, [schedule[i]] * 4)

    emu.sample_bytes = scheduled
    import companion.hall.tools as tools
    real_collect = tools._collect
    settle_s = 0.1  # 100 frames after the change, as the tool's user waits for the arm to settle

    def collect(link, n, timeout_s=3.0):
        i = state["i"]
        real_poll = link.poll

        def poll_this_length():
            frames = real_poll()
            with lock:
                t0 = started_s.get(i)
            if t0 is None:
                return []
            return [f for f in frames if f.frame.t_us >= (t0 + settle_s) * 1e6]

        link.poll = poll_this_length
        try:
            out = real_collect(link, n)
        finally:
            del link.poll
        with lock:
            state["i"] += 1
        return out

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    out = tmp_path / "cal.toml"
    tools._collect = collect
    try:
        state["i"] = 0
        rc = main(["hall-calibrate", "--hall", f"socket://127.0.0.1:{srv.getsockname()[1]}",
                   "--lengths", ",".join(map(str, schedule)), "--samples", "200", "--out", str(out), "--yes"])
    finally:
        tools._collect = real_collect
        stop.set()
        th.join(2)
        srv.close()
    assert rc == 0, capsys.readouterr().err
    fit = Calibration.load(out)
    test_l = np.linspace(0.165, 0.19, 20)[:, None] * np.ones(4)
    assert np.max(np.abs(fit.length_m(sensor_volts(truth, test_l)) - test_l)) < 5e-4

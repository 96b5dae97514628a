"""The real Nano firmware in simavr: what it sends is what was injected, at the intended rate.

Each run simulates well under a second (simavr runs this firmware faster than real time here).
"""
from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

import fwsim
from companion.cli import main as companion_main
from companion.hall.codec import FRAME_LEN, NOMINAL_RATE_HZ, decode_all

pytestmark = pytest.mark.firmware

CYCLES_PER_SAMPLE = fwsim.F_CPU_HZ // NOMINAL_RATE_HZ  # 16000
US_PER_SAMPLE = 1_000_000 // NOMINAL_RATE_HZ

CONST_MV = {0: ("const", 0), 1: ("const", 1234), 2: ("const", 2500), 3: ("const", 5000)}
VARYING = {
    0: ("ramp", 100, 4900, 0.05, 0.45),  # arm 1: slow full-range ramp
    1: ("sine", 2500, 2400, 7.0, 0.0),  # arm 2: 7 Hz, near full range
    2: ("sine", 2500, 800, 60.0, 90.0),  # arm 3: 60 Hz, like a fast arm oscillation
    3: ("const", 2501),  # arm 4: at rest
}


@pytest.fixture(scope="module")
def const_run(fw_build, tmp_path_factory):
    return fwsim.run(fw_build["harness"], fw_build["firmware"], 0.3, tmp_path_factory.mktemp("const"), CONST_MV)


@pytest.fixture(scope="module")
def varying_run(fw_build, tmp_path_factory):
    d = tmp_path_factory.mktemp("varying")
    return fwsim.run(fw_build["harness"], fw_build["firmware"], 0.6, d, VARYING), d


def test_firmware_encoder_matches_shared_vectors(fw_build, tmp_path):
    sim = fwsim.run(fw_build["harness"], fw_build["vector_check"], 0.02, tmp_path, {})
    vectors = json.loads(fwsim.VECTORS_JSON.read_text())["frames"]
    expected = b"".join(bytes.fromhex(v["hex"]) for v in vectors)
    assert sim.uart[: len(expected)] == expected
    assert int.from_bytes(sim.uart[len(expected) :], "little") == 0x29B1  # CRC check value on the AVR


def test_portable_header_branch_matches_shared_vectors(fw_build):
    out = subprocess.run([str(fw_build["vector_check_host"])], capture_output=True, text=True, check=True).stdout.split()
    vectors = json.loads(fwsim.VECTORS_JSON.read_text())["frames"]
    assert out == [v["hex"] for v in vectors] + ["29b1"]


def test_constant_inputs_decode_exactly(const_run):
    frames, dec = decode_all(const_run.uart)
    assert dec.bad_frames == 0
    assert dec.bytes_skipped < FRAME_LEN  # at most the frame cut off by the end of the simulation
    assert len(frames) >= 0.3 * NOMINAL_RATE_HZ - 2
    want = tuple(int(c) for c in fwsim.simavr_counts([CONST_MV[j][1] for j in range(4)]))
    assert want == (0, 252, 511, 1023)
    assert all(f.adc == want for f in frames)
    assert [f.seq for f in frames] == list(range(len(frames)))
    assert all(b.t_us - a.t_us == US_PER_SAMPLE for a, b in zip(frames, frames[1:]))


def test_time_varying_inputs_decode_exactly(varying_run):
    sim, _ = varying_run
    frames, dec = decode_all(sim.uart)
    assert dec.bad_frames == 0 and dec.bytes_skipped < FRAME_LEN
    cyc, mv = fwsim.samples(sim)
    n = len(frames)
    assert n >= 0.6 * NOMINAL_RATE_HZ - 2 and len(cyc) >= n
    assert [f.seq for f in frames] == list(range(n))  # sample k of the ADC log is frame seq k
    adc = np.array([f.adc for f in frames])
    # Every count is simavr's conversion of the voltage applied at that channel's conversion start ...
    assert np.array_equal(adc, fwsim.simavr_counts(mv[:n]))
    # ... and that voltage is the schedule at that instant (computed here independently).
    for ch, (kind, *params) in VARYING.items():
        ideal = fwsim.wave_mv(kind, tuple(params), cyc[:n, ch] / fwsim.F_CPU_HZ)
        assert np.max(np.abs(mv[:n, ch] - ideal)) <= 0.5 + 1e-6, ch
    # The signals really moved: the ramp climbs, the sines swing.
    assert adc[-1, 0] - adc[0, 0] > 900 and np.all(np.diff(adc[:, 0]) >= 0)
    assert np.ptp(adc[:, 1]) > 900 and np.ptp(adc[:, 2]) > 300
    assert set(adc[:, 3]) == {511}


def test_frame_rate_and_timestamps_follow_the_crystal(varying_run):
    sim, _ = varying_run
    frames, _ = decode_all(sim.uart)
    cyc, _ = fwsim.samples(sim)
    n = len(frames)
    t_us = np.array([f.t_us for f in frames], dtype=np.int64)
    assert np.all(np.diff(t_us) == US_PER_SAMPLE)
    # Arm-1 sampling instants: one every 16000 cycles on average (1 kHz) ...
    d0 = np.diff(cyc[:, 0])
    assert abs(d0.mean() - CYCLES_PER_SAMPLE) < 0.05
    # ... with the hardware trigger's jitter: simavr dispatches timer events at instruction
    # boundaries, a few cycles; anything near an interrupt latency (~50+ cycles) would be a regression.
    assert np.max(np.abs(d0 - CYCLES_PER_SAMPLE)) <= 8
    # t_us is the arm-1 instant on the Nano's clock: a constant offset from the CPU cycle count.
    offset_us = t_us - cyc[:n, 0] / 16.0
    assert np.ptp(offset_us) <= 1.0
    # Arms 2..4 follow back to back, one conversion (13 ADC clocks = 1664 cycles) plus the ISR apart.
    for j in (1, 2, 3):
        lag = cyc[:, j] - cyc[:, j - 1]
        assert np.all((lag >= 1664) & (lag < 1664 + 160)), j


def test_every_frame_leaves_before_the_next_sample(varying_run):
    sim, _ = varying_run
    frames, _ = decode_all(sim.uart)
    cyc, _ = fwsim.samples(sim)
    assert sim.uart.startswith(b"\xa5\x5a")  # no banner or boot noise before the first frame
    n = len(frames)
    last_byte = sim.uart_cycles[FRAME_LEN - 1 :: FRAME_LEN][:n].astype(np.int64)
    latency = last_byte - cyc[:n, 0]
    # No backlog: each frame is on the wire within its own sample period.
    assert np.all(latency > 0) and np.all(latency < CYCLES_PER_SAMPLE)


def test_hall_decode_cli_on_a_firmware_capture(varying_run, capsys):
    sim, d = varying_run
    assert companion_main(["hall-decode", str(d / "uart.bin"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    frames, dec = decode_all(sim.uart)
    assert out["frames"] == [{"seq": f.seq, "t_us": f.t_us, "adc": list(f.adc)} for f in frames]
    assert out["bad_frames"] == 0 and out["bytes_skipped"] == dec.bytes_skipped


def test_make_upload_runs_avrdude_on_the_port(fw_tools, tmp_path):
    # Dry run (make -n): the command a user gets from `make upload PORT=/dev/ttyUSB0`. arduino-mk
    # refuses a port that does not exist; FORCE_MONITOR_PORT skips that check here only.
    res = subprocess.run(
        ["make", "-n", "-C", str(fwsim.FIRMWARE_DIR), "upload", "PORT=/dev/ttyUSB0", "FORCE_MONITOR_PORT=1", f"OBJDIR={tmp_path}"],
        capture_output=True, text=True, check=True,
    )
    lines = res.stdout.replace("\\\n", " ").splitlines()  # join the recipe's continuation lines
    avrdude = [line for line in lines if "avrdude" in line and "-U flash:w:" in line]
    assert avrdude, res.stdout
    cmd = avrdude[0]
    for part in ("-p atmega328p", "-c arduino", "-b 115200", "-P /dev/ttyUSB0", "arduino_hall.hex"):
        assert part in cmd, (part, cmd)
    assert "ard-reset-arduino" in res.stdout and "/dev/ttyUSB0" in res.stdout

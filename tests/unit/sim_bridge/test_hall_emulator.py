"""HallEmulator: rate on the Nano clock, the sensor model's counts, faults, drops; PtyHallPort."""
import json
import os
from pathlib import Path

import numpy as np
import pytest

from companion.hall.codec import FrameDecoder, encode_frame
from sim_bridge.hall_emulator import FAULT_HIGH, FAULT_LOW, HallEmulator, PtyHallPort
from sim_bridge.hall_sensor import HallSensor

RECORDED = Path(__file__).resolve().parents[2] / "data" / "hall_emulator_counts.json"


def test_emits_one_frame_per_millisecond_whatever_the_call_rate():
    emu = HallEmulator(noise_volts=0.0)
    frames = []
    for i in range(0, 1001, 4):  # called at 250 Hz
        frames += emu.sample(i * 1e-3, [0.19] * 4)
    assert len(frames) == 1001
    assert [f.seq for f in frames] == list(range(1001))
    assert np.all(np.diff([f.t_us for f in frames]) == 1000)


def test_noise_free_counts_are_the_sensor_model_quantized():
    # free length, 5, 10 and 20 mm compressed: 3.2261, 2.8528, 2.6964, 2.5788 V (tests/unit/sim_bridge/test_hall_sensor.py)
    emu = HallEmulator(noise_volts=0.0)
    f = emu.sample(0.0, [0.19, 0.185, 0.18, 0.17])[0]
    assert f.adc == (660, 584, 552, 528)
    spread = [HallSensor(quiescent_volts=2.45), HallSensor(), HallSensor(), HallSensor(quiescent_volts=2.55)]
    f = HallEmulator(spread, noise_volts=0.0).sample(0.0, [0.19] * 4)[0]
    assert f.adc == (int((3.22611647212 - 0.05) * 204.8), 660, 660, int((3.22611647212 + 0.05) * 204.8))


@pytest.mark.parametrize("path", ["scalar_noise", "scalar_quiet", "numpy_drops"])
def test_counts_equal_the_recorded_trace(path):
    """Frames recorded before the sensor model moved to sim_bridge/hall_sensor.py (then the inverse of the
    companion's Calibration): the same physics and floating-point operations give the same counts."""
    rec = json.loads(RECORDED.read_text())
    ref = rec[path]
    emu = HallEmulator(**ref["kwargs"])
    frames = [f for t, lengths in rec["calls"] for f in emu.sample(t, lengths)]
    assert [f.seq for f in frames] == ref["seq"]
    assert [list(f.adc) for f in frames] == ref["adc"]


def test_lengths_are_interpolated_between_calls():
    emu = HallEmulator(noise_volts=0.0)
    emu.sample(0.0, [0.19] * 4)
    frames = emu.sample(0.01, [0.18] * 4)
    c = [f.adc[0] for f in frames]
    assert len(frames) == 10 and all(a >= b for a, b in zip(c, c[1:])) and c[0] > c[-1]


def test_noise_is_seeded():
    def run(seed):
        emu = HallEmulator(seed=seed)
        return emu.sample(0.0, [0.19] * 4) + emu.sample(0.1, [0.19] * 4)

    a, b, c = run(5), run(5), run(6)
    assert a == b and a != c
    assert np.std([f.adc[0] for f in a]) > 0.3


def test_faults_drops_and_clock_error():
    emu = HallEmulator(noise_volts=0.0, drop_prob=0.1, clock_ppm=1000.0, seed=1)
    emu.set_fault(2, FAULT_LOW)
    emu.set_fault(4, FAULT_HIGH)
    frames = emu.sample(0.0, [0.19] * 4) + emu.sample(1.0, [0.19] * 4)
    assert all(f.adc[1] == 0 and f.adc[3] == 1023 for f in frames)
    assert emu.frames_dropped + len(frames) == 1002  # a 0.1 % fast crystal sends one frame more per second
    assert 50 < emu.frames_dropped < 150
    with pytest.raises(ValueError):
        emu.set_fault(5, FAULT_LOW)
    with pytest.raises(ValueError):
        emu.sample(0.5, [0.19] * 4)


def test_pty_carries_the_exact_bytes_and_symlink(tmp_path):
    link = tmp_path / "nano"
    emu = HallEmulator(seed=0)
    with PtyHallPort(link) as port:
        assert os.path.realpath(link) == port.path
        fd = os.open(port.path, os.O_RDONLY | os.O_NOCTTY | os.O_NONBLOCK)
        frames = emu.sample(0.0, [0.19] * 4) + emu.sample(0.05, [0.19] * 4)
        data = b"".join(encode_frame(f) for f in frames)
        assert port.write(data) == len(data)
        got = b""
        while len(got) < len(data):
            try:
                got += os.read(fd, 4096)
            except BlockingIOError:
                pass
        os.close(fd)
        assert got == data and FrameDecoder().feed(got) == frames
    assert not link.exists()


def test_pty_write_never_blocks_when_nobody_reads():
    with PtyHallPort() as port:
        n = port.write(b"\x00" * 1_000_000)
        assert n < 1_000_000 and port.bytes_dropped == 1_000_000 - n


@pytest.mark.parametrize("faults", [(None, None, None, None), (FAULT_LOW, None, FAULT_HIGH, None)])
def test_sample_bytes_are_the_encoded_frames(faults):
    """The byte path packs the fields directly: the same bytes as encode_frame of each sampled frame."""
    a, b = HallEmulator(noise_volts=0.01, seed=7), HallEmulator(noise_volts=0.01, seed=7)
    a.faults = b.faults = list(faults)
    rng = np.random.default_rng(3)
    t = 0.0
    for _ in range(300):
        t += float(rng.choice([0.001, 0.002, 0.0037, 0.01]))
        lengths = 0.19 - 0.03 * rng.random(4)
        assert a.sample_bytes(t, lengths) == b"".join(encode_frame(f) for f in b.sample(t, lengths))

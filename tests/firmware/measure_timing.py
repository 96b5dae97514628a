"""Measure the firmware's sampling and output timing in simavr and print the figures.

    .venv/bin/python tests/firmware/measure_timing.py [--seconds 2]

Sampling instants are the ADC conversion starts the harness logs (CPU cycles at 16 MHz); output
times are the cycles at which simavr emitted each UART byte. The tests assert bounds on the same
quantities; this script prints the numbers quoted in docs/protocol.md.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import fwsim  # noqa: E402
from companion.hall.codec import FRAME_LEN, decode_all  # noqa: E402

US_PER_CYCLE = 1e6 / fwsim.F_CPU_HZ


def _stats_us(x_cycles: np.ndarray) -> str:
    x = np.asarray(x_cycles, dtype=float) * US_PER_CYCLE
    return f"mean {x.mean():9.3f} us  std {x.std():6.3f}  min {x.min():9.3f}  max {x.max():9.3f}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="simulated time")
    args = ap.parse_args()
    missing = fwsim.missing_tools()
    if missing:
        print("cannot measure, missing: " + ", ".join(missing))
        return 1
    with tempfile.TemporaryDirectory(prefix="arq_fw_timing_") as tmp:
        d = Path(tmp)
        elf = fwsim.build_firmware(d / "obj")
        harness = fwsim.build_harness(d)
        chans = {0: ("ramp", 100, 4900, 0.0, args.seconds), 1: ("sine", 2500, 2400, 7.0, 0.0),
                 2: ("sine", 2500, 800, 60.0, 90.0), 3: ("const", 2501)}
        t0 = time.perf_counter()
        sim = fwsim.run(harness, elf, args.seconds, d / "run", chans)
        wall = time.perf_counter() - t0
    frames, dec = decode_all(sim.uart)
    cyc, _ = fwsim.samples(sim)
    n = len(frames)
    t_us = np.array([f.t_us for f in frames], dtype=np.int64)
    d0 = np.diff(cyc[:, 0])
    dev = d0 - fwsim.F_CPU_HZ // 1000
    last = sim.uart_cycles[FRAME_LEN - 1 :: FRAME_LEN][:n].astype(np.int64)
    first = sim.uart_cycles[0::FRAME_LEN][:n].astype(np.int64)
    byte_gap = np.diff(sim.uart_cycles.astype(np.int64).reshape(-1)[: n * FRAME_LEN].reshape(n, FRAME_LEN), axis=1)

    print(f"simulated {args.seconds:.2f} s in {wall:.2f} s wall ({args.seconds / wall:.1f}x real time)")
    print(f"frames {n}, bad {dec.bad_frames}, bytes skipped {dec.bytes_skipped} (the frame cut off at the end)")
    print(f"frame rate (Nano clock, t_us)      {1e6 * (n - 1) / (t_us[-1] - t_us[0]):.3f} Hz; t_us steps {sorted(set(np.diff(t_us).tolist()))}")
    print(f"frame rate (simulated CPU cycles)  {fwsim.F_CPU_HZ / d0.mean():.3f} Hz")
    print(f"arm-1 sampling interval            {_stats_us(d0)}")
    print(f"arm-1 sampling jitter              peak {np.abs(dev).max() * US_PER_CYCLE:.3f} us, rms {dev.std() * US_PER_CYCLE:.3f} us "
          f"({np.abs(dev).max()} cycles)")
    off = t_us - cyc[:n, 0] * US_PER_CYCLE
    print(f"t_us - arm-1 instant               constant to {np.ptp(off):.3f} us (offset {off.mean():.1f} us: Timer1 starts after boot)")
    for j in (1, 2, 3):
        print(f"arm {j + 1} sampled after arm 1         {_stats_us(cyc[:, j] - cyc[:, 0])}")
    print(f"trigger -> first byte on the wire  {_stats_us(first - cyc[:n, 0])}")
    print(f"trigger -> last byte (frame done)  {_stats_us(last - cyc[:n, 0])}")
    print(f"frame arrival interval             {_stats_us(np.diff(last))}")
    print(f"byte spacing inside a frame        {_stats_us(byte_gap)} (10 us = line rate)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

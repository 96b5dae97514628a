"""Build the Hall firmware and the simavr harness, run the firmware, and read back what it did.

Used by the firmware tests (conftest.py) and by measure_timing.py. Paths are absolute; every build
and run goes into a directory the caller chooses (a pytest tmp dir), never into the source tree.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
FIRMWARE_DIR = ROOT / "firmware" / "arduino_hall"
HERE = Path(__file__).resolve().parent
VECTORS_JSON = ROOT / "tests" / "data" / "hall_vectors.json"
ARDUINO_MK = Path("/usr/share/arduino/Arduino.mk")
SIMAVR_HEADER = Path("/usr/include/simavr/sim_avr.h")
F_CPU_HZ = 16_000_000
VREF_MV = 5000


def missing_tools() -> list[str]:
    """What is missing to build and run the firmware here (empty when everything is present)."""
    missing = [t for t in ("avr-gcc", "avr-objcopy", "make", "cc") if shutil.which(t) is None]
    if not ARDUINO_MK.exists():
        missing.append(f"arduino-mk ({ARDUINO_MK})")
    if not SIMAVR_HEADER.exists():
        missing.append(f"libsimavr-dev ({SIMAVR_HEADER})")
    return missing


def _run(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    res = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if res.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))} failed ({res.returncode}):\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}")
    return res


def build_firmware(objdir: Path) -> Path:
    """`make -C firmware/arduino_hall OBJDIR=objdir` (arduino-mk, the user's build); returns the ELF."""
    _run(["make", "-C", str(FIRMWARE_DIR), f"OBJDIR={objdir}"])
    elf = objdir / "arduino_hall.elf"
    if not elf.exists():
        raise RuntimeError(f"arduino-mk did not produce {elf}")
    return elf


def build_harness(outdir: Path) -> Path:
    exe = outdir / "harness"
    _run(["cc", "-O2", "-Wall", "-Wextra", "-o", str(exe), str(HERE / "harness.c"), "-lsimavr", "-lelf", "-lm"])
    return exe


def build_vector_check(outdir: Path) -> Path:
    """The AVR program that encodes the shared vectors with the firmware's hall_protocol.h."""
    vectors = json.loads(VECTORS_JSON.read_text())["frames"]
    rows = ",\\\n".join(f"{{{v['seq']}u, {v['t_us']}UL, {{{', '.join(f'{a}u' for a in v['adc'])}}}}}" for v in vectors)
    (outdir / "hall_vectors.h").write_text(f"#define HALL_VECTORS \\\n{rows}\n")
    elf = outdir / "vector_check.elf"
    _run(
        ["avr-gcc", "-mmcu=atmega328p", f"-DF_CPU={F_CPU_HZ}UL", "-Os", "-std=gnu11", "-Wall", "-Wextra", "-Werror",
         f"-I{outdir}", f"-I{FIRMWARE_DIR}", "-o", str(elf), str(HERE / "vector_check.c")]
    )
    return elf


def build_vector_check_host(outdir: Path) -> Path:
    """The same vectors through hall_protocol.h's portable branch, compiled for this machine.

    Call after build_vector_check (which writes hall_vectors.h into outdir).
    """
    exe = outdir / "vector_check_host"
    _run(["cc", "-O2", "-std=c11", "-Wall", "-Wextra", "-Werror", f"-I{outdir}", f"-I{FIRMWARE_DIR}", "-o", str(exe),
          str(HERE / "vector_check_host.c")])
    return exe


@dataclass(frozen=True)
class SimRun:
    """What the firmware did in simavr: UART bytes with their emission cycles, and ADC conversion starts."""

    uart: bytes
    uart_cycles: np.ndarray  # uint64, CPU cycle per byte
    adc_cycle: np.ndarray  # int64, CPU cycle of each conversion start
    adc_ch: np.ndarray  # channel of each conversion
    adc_mv: np.ndarray  # millivolts the harness applied to it


def run(harness: Path, elf: Path, seconds: float, outdir: Path, channels: dict[int, tuple]) -> SimRun:
    """Run `elf` for `seconds` of simulated time; channels: {ch: ("const", mv) | ("ramp", ...) | ("sine", ...)}."""
    outdir.mkdir(parents=True, exist_ok=True)
    args = [str(harness), str(elf), repr(float(seconds)), str(outdir)]
    for ch, (kind, *params) in sorted(channels.items()):
        args += [str(ch), kind, *(repr(float(p)) for p in params)]
    _run(args)
    text = (outdir / "adc.csv").read_text()
    adc = np.loadtxt(text.splitlines(), dtype=np.int64, ndmin=2).reshape(-1, 3) if text.strip() else np.zeros((0, 3), np.int64)
    return SimRun(
        uart=(outdir / "uart.bin").read_bytes(),
        uart_cycles=np.fromfile(outdir / "uart_cycles.bin", dtype="<u8"),
        adc_cycle=adc[:, 0],
        adc_ch=adc[:, 1],
        adc_mv=adc[:, 2],
    )


def simavr_counts(mv) -> np.ndarray:
    """simavr's converter: floor(mV * 1023 / vref) (the datasheet's ideal is mV * 1024 / vref)."""
    return (np.asarray(mv, dtype=np.int64) * 1023) // VREF_MV


def wave_mv(kind: str, params: tuple, t_s: np.ndarray) -> np.ndarray:
    """The harness's waveforms, evaluated independently in Python [mV]."""
    t = np.asarray(t_s, dtype=float)
    if kind == "const":
        return np.full_like(t, params[0])
    if kind == "ramp":
        mv0, mv1, t0, t1 = params
        return np.interp(t, [t0, t1], [mv0, mv1])
    if kind == "sine":
        off, amp, f_hz, phase_deg = params
        return off + amp * np.sin(2 * np.pi * f_hz * t + np.deg2rad(phase_deg))
    raise ValueError(kind)


def samples(sim: SimRun, n_ch: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Group the conversion starts into samples of n_ch channels.

    The firmware makes one throw-away conversion of A0 at start-up (before the timer runs); it is
    the first row. Returns (cycles [n, n_ch], millivolts [n, n_ch]) for the complete samples.
    """
    ch, cyc, mv = sim.adc_ch[1:], sim.adc_cycle[1:], sim.adc_mv[1:]
    n = len(ch) // n_ch
    ch = ch[: n * n_ch].reshape(n, n_ch)
    if not np.all(ch == np.arange(n_ch)):
        raise AssertionError(f"conversions out of order: {ch[np.any(ch != np.arange(n_ch), axis=1)][:3]}")
    return cyc[: n * n_ch].reshape(n, n_ch), mv[: n * n_ch].reshape(n, n_ch)


def env_ci() -> bool:
    return os.environ.get("CI", "").lower() == "true"

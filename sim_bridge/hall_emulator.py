"""The emulated Arduino Nano: arm lengths -> A1302 volts -> 10-bit counts -> the firmware's frames on a pty.

`HallEmulator` is pure (time is passed in): `sample(t_s, arm_length_m)` returns every frame the
firmware would have produced since the previous call, at its own clock (NOMINAL_RATE_HZ, optional
crystal error in ppm), with the arm lengths linearly interpolated between calls, the simulator's
own sensor model (sim_bridge/hall_sensor.py: magnet field, A1302, one HallSensor per arm),
Gaussian sensor noise (seeded), output clipped to the A1302's swing, and the ATmega328P's
quantization floor(V * 1024 / 5 V). Faults (a channel stuck at 0 V or at the rail) and lost frames
can be injected.

`PtyHallPort` is the imperative shell: a real pseudo-terminal (os.openpty) in raw mode whose slave
path the companion opens like /dev/ttyUSB0; writes never block (bytes that do not fit in the pty
buffer are dropped and counted, like a USB-serial adapter nobody reads); an optional symlink gives a
stable path, as socat's link= does.
"""
from __future__ import annotations

import logging
import math
import os
import termios
import tty
from typing import Sequence, TYPE_CHECKING

import numpy as np
from numba import njit

from arq_contracts.hall_wire import (ADC_MAX, ADC_REF_VOLTS, NOMINAL_RATE_HZ, SEQ_MODULUS, T_US_MODULUS, encode_frame,
                                     pack_frame)
from arq_contracts.types import N_ARMS, HallFrame
from sim_bridge.hall_sensor import (A1302_VOUT_HIGH_VOLTS, A1302_VOUT_LOW_VOLTS, HallSensor, adc_counts, as_sensors,
                                    output_volts, sensor_volts)

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

log = logging.getLogger(__name__)

FAULT_LOW = "low"    # channel stuck at 0 V (broken wire, shorted output)
FAULT_HIGH = "high"  # channel stuck at the 5 V rail (lost ground, short to Vcc)
#: standard normals drawn per block on the scalar path (numpy's per-call cost dominates at 1 kHz)
_NOISE_BLOCK = 1024


@njit(cache=True)
def _counts_kernel(k0, k1, t0_s, period_s, t_prev_s, t_s, l_prev_m, l_m, arm_consts, consts, noise, i0):
    """ADC counts (frames k0..k1, 4 arms) of the scalar path: lengths interpolated between
    (t_prev_s, l_prev_m) and (t_s, l_m), HallSensor.volts, noise sigma * noise[i0 + 4 f + j], the
    A1302 swing, floor(V * 1024 / Vref). The operations and their order are those of the numpy path
    (hall_sensor: HallSensor.volts, output_volts, adc_counts): the counts are identical. arm_consts
    rows, per arm: (gap_free_m, quiescent_volts, gain_volts, free_length_m, magnet radius^2 [m^2],
    magnet length [m]); consts: (sigma_volts, A1302 low and high volts, ADC counts per volt, ADC_MAX)."""
    sigma_volts, v_lo, v_hi, adc_per_volt, adc_max = consts[0], consts[1], consts[2], consts[3], int(consts[4])
    n = k1 - k0 + 1
    out = np.empty((n, 4), np.int64)
    moving = t_s > t_prev_s
    dt_prev = t_s - t_prev_s
    w = 0.0
    w1 = 1.0
    for f in range(n):
        if moving:
            w = ((t0_s + (k0 + f) * period_s) - t_prev_s) / dt_prev
            w1 = 1.0 - w
        for j in range(4):
            length = l_prev_m[j] * w1 + l_m[j] * w if moving else l_m[j]
            g = arm_consts[j, 0] + (arm_consts[j, 3] - length)
            gt = g + arm_consts[j, 5]
            r2 = arm_consts[j, 4]
            v = arm_consts[j, 1] + arm_consts[j, 2] * (gt / math.sqrt(gt * gt + r2) - g / math.sqrt(g * g + r2))
            if sigma_volts > 0.0:
                v = v + (0.0 + sigma_volts * noise[i0 + 4 * f + j])
            v = v_hi if v > v_hi else (v_lo if v < v_lo else v)
            c = math.floor(v * adc_per_volt)
            out[f, j] = 0 if c < 0 else (adc_max if c > adc_max else c)
    return out


class HallEmulator:
    """emu.sample(t_s, arm_length_m) -> list[HallFrame] at the firmware's rate (see module docstring).

    sensors: one HallSensor for all arms, four (arms 1..4: manufacturing spread), or None (datasheet
    typical values, docs/hall.md's magnet).
    """

    def __init__(self, sensors: HallSensor | Sequence[HallSensor] | None = None, noise_volts: float = 0.005,
                 seed: int = 0, rate_hz: float = NOMINAL_RATE_HZ, clock_ppm: float = 0.0, t0_us: int = 0,
                 seq0: int = 0, drop_prob: float = 0.0) -> None:
        if not rate_hz > 0 or noise_volts < 0 or not 0.0 <= drop_prob < 1.0:
            raise ValueError("rate_hz > 0, noise_volts >= 0 and 0 <= drop_prob < 1 required")
        self.sensors = as_sensors(sensors)
        self.noise_volts = float(noise_volts)
        self.rate_hz = float(rate_hz)
        #: Nano clock period per frame [us], and the true (sim) period [s] with the crystal error.
        self.period_us = 1e6 / self.rate_hz
        self.period_s = 1.0 / (self.rate_hz * (1.0 + clock_ppm * 1e-6))
        self.t0_us = int(t0_us)
        self.seq0 = int(seq0)
        self.drop_prob = float(drop_prob)
        self._rng = np.random.default_rng(seed)
        self._k = 0  # index of the next frame to emit
        self._t_origin: float | None = None
        self._prev: tuple[float, np.ndarray] | None = None
        self.faults: list[str | None] = [None] * N_ARMS
        self.frames_emitted = 0
        self.frames_dropped = 0
        self._noise = np.empty(0)  # prefetched standard normals (scalar path)
        self._noise_k = 0
        # The compiled per-frame path's constants (the operations of HallSensor.volts, output_volts and
        # adc_counts in the same order: bit-identical counts).
        self._arm_consts = np.array([[s.gap_free_m, s.quiescent_volts, s.gain_volts, s.free_length_m,
                                      s.magnet.radius_m * s.magnet.radius_m, s.magnet.length_m] for s in self.sensors],
                                    dtype=float)
        self._consts = np.array([self.noise_volts, A1302_VOUT_LOW_VOLTS, A1302_VOUT_HIGH_VOLTS,
                                 (ADC_MAX + 1) / ADC_REF_VOLTS, ADC_MAX], dtype=float)

    def set_fault(self, arm: int, kind: str | None) -> None:
        """Inject (FAULT_LOW / FAULT_HIGH) or clear (None) a stuck channel on arm 1..4."""
        if arm not in (1, 2, 3, 4) or kind not in (None, FAULT_LOW, FAULT_HIGH):
            raise ValueError(f"bad fault arm={arm!r} kind={kind!r}")
        self.faults[arm - 1] = kind

    def warm_up(self) -> None:
        """Load/compile the per-frame kernel (a throwaway emulator samples once); no state changes."""
        HallEmulator(self.sensors, noise_volts=self.noise_volts).sample(0.0, [s.free_length_m for s in self.sensors])

    def sample_time_s(self, k: int) -> float:
        """Simulation time [s] at which frame k (0-based since the first call) is sampled."""
        return (self._t_origin or 0.0) + k * self.period_s

    def counts(self, arm_length_m: ArrayLike) -> np.ndarray:
        """ADC counts for arm lengths (shape (..., 4)): sensor model, noise, A1302 swing, quantization."""
        v = sensor_volts(self.sensors, arm_length_m)
        if self.noise_volts > 0:
            v = v + self._rng.normal(0.0, self.noise_volts, size=v.shape)
        c = adc_counts(output_volts(v))
        for j, kind in enumerate(self.faults):
            if kind == FAULT_LOW:
                c[..., j] = 0
            elif kind == FAULT_HIGH:
                c[..., j] = 1023
        return c

    def sample(self, t_s: float, arm_length_m: ArrayLike) -> list[HallFrame]:
        """All frames sampled in (previous call, t_s]; the first call emits the frame at t_s."""
        if self.drop_prob > 0.0:
            return self._sample_numpy(t_s, arm_length_m)
        return self._sample_scalar(t_s, arm_length_m)

    def _sample_numpy(self, t_s: float, arm_length_m) -> list[HallFrame]:
        """Vectorized path (frame drops): one rng draw of noise per call, then drops."""
        lengths = np.asarray(arm_length_m, dtype=float).reshape(N_ARMS)
        if self._t_origin is None:
            self._t_origin = float(t_s)
            self._prev = (float(t_s), lengths)
        t_prev, l_prev = self._prev
        l_prev = np.asarray(l_prev, dtype=float)
        if t_s < t_prev:
            raise ValueError(f"time went backwards: {t_s} < {t_prev}")
        k_end = int(np.floor((t_s - self._t_origin) / self.period_s + 1e-9))
        frames: list[HallFrame] = []
        if k_end >= self._k:
            ks = np.arange(self._k, k_end + 1)
            ts = self._t_origin + ks * self.period_s
            if t_s > t_prev:
                w = ((ts - t_prev) / (t_s - t_prev))[:, None]
                ls = l_prev[None, :] * (1.0 - w) + lengths[None, :] * w
            else:
                ls = np.repeat(lengths[None, :], len(ks), axis=0)
            counts = self.counts(ls)
            drops = self._rng.random(len(ks)) < self.drop_prob if self.drop_prob > 0 else np.zeros(len(ks), bool)
            for i, k in enumerate(ks):
                if drops[i]:
                    self.frames_dropped += 1
                    continue
                t_us = (self.t0_us + int(round(k * self.period_us))) % T_US_MODULUS
                frames.append(HallFrame(seq=(self.seq0 + int(k)) % SEQ_MODULUS, t_us=t_us,
                                        adc=tuple(int(c) for c in counts[i])))
            self._k = k_end + 1
            self.frames_emitted += len(frames)
        self._prev = (float(t_s), lengths)
        return frames

    def _sample_scalar(self, t_s: float, arm_length_m) -> list[HallFrame]:
        """Compiled per-frame path for the usual 1-10 frames per call (no drops).

        Same frames as `_sample_numpy`: the noise comes from the same generator in the same order
        (drawn in blocks of standard normals; numpy's normal(0, s) is 0 + s * standard normal).
        """
        return [HallFrame(seq=seq, t_us=t_us, adc=tuple(adc)) for seq, t_us, adc in self._sample_fields(t_s, arm_length_m)]

    def _sample_fields(self, t_s: float, arm_length_m) -> list[tuple[int, int, list[int]]]:
        """`_sample_scalar`'s frames as (seq, t_us, adc counts): valid wire fields (wrapped, 0..ADC_MAX)."""
        if type(arm_length_m) is np.ndarray and arm_length_m.shape == (N_ARMS,):
            lengths = arm_length_m.tolist()
        else:
            lengths = np.asarray(arm_length_m, dtype=float).reshape(N_ARMS).tolist()
        t_s = float(t_s)
        if self._t_origin is None:
            self._t_origin = t_s
            self._prev = (t_s, lengths)
        t_prev, l_prev = self._prev
        if t_s < t_prev:
            raise ValueError(f"time went backwards: {t_s} < {t_prev}")
        t0, period_s = self._t_origin, self.period_s
        k_end = math.floor((t_s - t0) / period_s + 1e-9)
        frames: list[tuple[int, int, list[int]]] = []
        k = self._k
        if k_end >= k:
            n = k_end - k + 1
            sigma = self.noise_volts
            i0 = 0
            if sigma > 0.0:
                i0 = self._noise_k
                if i0 + N_ARMS * n > len(self._noise):
                    self._refill_noise(N_ARMS * n)
                    i0 = 0
                self._noise_k = i0 + N_ARMS * n
            if self._consts[0] != sigma:  # noise_volts is a public attribute
                self._consts[0] = sigma
            counts = _counts_kernel(k, k_end, self._t_origin, self.period_s, t_prev, t_s, tuple(l_prev), tuple(lengths),
                                    self._arm_consts, self._consts, self._noise, i0).tolist()
            faults = self.faults
            any_fault = any(f is not None for f in faults)
            t0_us, period_us, seq0 = self.t0_us, self.period_us, self.seq0
            for k, adc in zip(range(k, k_end + 1), counts):
                if any_fault:
                    for j, kind in enumerate(faults):
                        if kind is not None:
                            adc[j] = 0 if kind == FAULT_LOW else ADC_MAX
                t_us = (t0_us + int(round(k * period_us))) % T_US_MODULUS
                frames.append(((seq0 + k) % SEQ_MODULUS, t_us, adc))
            self._k = k_end + 1
            self.frames_emitted += len(frames)
        self._prev = (t_s, lengths)
        return frames

    def _refill_noise(self, need: int) -> None:
        """At least `need` standard normals ahead: the unused tail of the old block comes first
        (the same stream as drawing them one call at a time)."""
        rest = self._noise[self._noise_k:]
        self._noise = np.concatenate((rest, self._rng.standard_normal(max(_NOISE_BLOCK, need))))
        self._noise_k = 0

    def sample_bytes(self, t_s: float, arm_length_m: ArrayLike) -> bytes:
        """`sample` encoded as the firmware's bytes."""
        if self.drop_prob > 0.0:
            return b"".join(encode_frame(f) for f in self.sample(t_s, arm_length_m))
        return b"".join([pack_frame(seq, t_us, *adc) for seq, t_us, adc in self._sample_fields(t_s, arm_length_m)])


class PtyHallPort:
    """A real pseudo-terminal the emulated Nano writes to; `path` is what the companion opens.

    port = PtyHallPort(link_path=None); port.path; port.write(bytes) -> bytes written; port.close()
    """

    def __init__(self, link_path: str | os.PathLike | None = None) -> None:
        self._master, self._slave = os.openpty()
        # Raw mode on the slave (no echo, no line discipline, 8-bit clean), like a USB CDC port.
        tty.setraw(self._slave, termios.TCSANOW)
        os.set_blocking(self._master, False)
        self.path = os.ttyname(self._slave)
        self.link_path = os.fspath(link_path) if link_path is not None else None
        self.bytes_written = 0
        self.bytes_dropped = 0
        self._link_owned = False
        if self.link_path is not None:
            if os.path.islink(self.link_path):
                os.unlink(self.link_path)
            elif os.path.exists(self.link_path):
                self.close()
                raise FileExistsError(f"--hall-link {self.link_path!r} exists and is not a symlink")
            os.symlink(self.path, self.link_path)
            self._link_owned = True

    @property
    def closed(self) -> bool:
        return self._master < 0

    def write(self, data: bytes) -> int:
        """Write without blocking; returns the bytes accepted (the rest is dropped and counted)."""
        if self._master < 0:
            raise ValueError("PtyHallPort is closed")
        view = memoryview(data)
        done = 0
        while done < len(view):
            try:
                n = os.write(self._master, view[done:])
            except BlockingIOError:
                break
            if n <= 0:
                break
            done += n
        self.bytes_written += done
        self.bytes_dropped += len(view) - done
        return done

    def close(self) -> None:
        """Close the pty (the reader sees the device vanish, as on unplug) and remove the symlink."""
        for attr in ("_master", "_slave"):
            fd = getattr(self, attr)
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
                setattr(self, attr, -1)
        link, self._link_owned = (self.link_path if self._link_owned else None), False
        if link is not None and os.path.islink(link):
            try:
                if os.readlink(link) == self.path:
                    os.unlink(link)
            except OSError:
                pass

    def __enter__(self) -> "PtyHallPort":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception as exc:  # interpreter shutdown: os may already be torn down
            log.debug("pty close at exit: %s", exc)

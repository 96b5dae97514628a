"""The emulated Nano's analog front end: arm length -> magnet gap -> field -> A1302 volts -> ADC count.

The simulator's own model of the hardware, written from the datasheets and the magnet's closed-form
field; it shares no code with the companion's calibration (companion/hall/calibration.py), so a wrong
calibration on the companion's side shows up as a wrong arm length in the closed loop instead of
cancelling out. The assumptions (magnet, gap) are those of docs/hall.md s.1.

- Magnet: an axially magnetized N42 NdFeB cylinder, 12.7 mm diameter x 12.7 mm long (1/2" x 1/2"),
  remanence Br = 1.32 T, on the sliding part of the arm with its axis along the arm, facing the
  sensor across a gap g. Compressing the arm by delta = L - l moves it away: g = g_free + delta,
  with g_free = 12 mm at the free length L = 0.19 m (Table I).
- Its on-axis field at distance g from the pole face (radius R, length T; the field of the
  equivalent surface current, i.e. a finite solenoid):
      B(g) = Br/2 * [ (g + T) / sqrt((g + T)^2 + R^2) - g / sqrt(g^2 + R^2) ]
- Allegro A1302 at Vcc = 5 V (datasheet, typical): ratiometric linear output V = V_q + S B with
  V_q = Vcc/2 = 2.5 V and S = 1.3 mV/G = 13 V/T; the output saturates at VOUT(low) = 0.2 V and
  VOUT(high) = 4.7 V.
- ATmega328P ADC, AREF = AVcc = 5 V (datasheet, "ADC Conversion Result"): count = floor(V 1024 / Vref),
  0..1023.

Floating point: volts() computes V_q + (S Br / 2) b(g), the constant factor first, and adc_counts
multiplies by 1024 / Vref; the emulator's compiled per-frame kernel does the same operations in the
same order, so both paths give the same counts.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence, TYPE_CHECKING

import numpy as np

from arq_contracts.hall_wire import ADC_MAX, ADC_REF_VOLTS
from arq_contracts.types import N_ARMS
from sim_bridge.dynamics.params import ARM_LENGTH_M

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

#: A1302 typical quiescent output at Vcc = 5 V [V] (Vcc / 2) and sensitivity [V/T] (1.3 mV/G).
A1302_QUIESCENT_VOLTS = 2.5
A1302_SENSITIVITY_V_PER_T = 13.0
#: A1302 typical output swing at Vcc = 5 V [V].
A1302_VOUT_LOW_VOLTS = 0.2
A1302_VOUT_HIGH_VOLTS = 4.7
#: N42 NdFeB remanence [T] and the assumed 1/2" x 1/2" cylinder [m].
N42_REMANENCE_T = 1.32
MAGNET_DIAMETER_M = 12.7e-3
MAGNET_LENGTH_M = 12.7e-3
#: Assumed gap between magnet face and sensor at the free arm length [m].
GAP_AT_FREE_LENGTH_M = 12e-3


@dataclass(frozen=True)
class Magnet:
    """Axially magnetized cylinder: remanence [T], radius and length along the axis [m]."""

    remanence_T: float = N42_REMANENCE_T
    radius_m: float = MAGNET_DIAMETER_M / 2.0
    length_m: float = MAGNET_LENGTH_M

    def __post_init__(self) -> None:
        for name in ("remanence_T", "radius_m", "length_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"Magnet.{name} must be a finite number > 0, got {v!r}")

    def field_shape(self, gap_m: ArrayLike) -> np.ndarray:
        """B / (Br / 2) on the axis at `gap_m` [m] from the pole face (dimensionless, 0..1 for gap >= 0)."""
        g = np.asarray(gap_m, dtype=float)
        gt = g + self.length_m
        r2 = self.radius_m * self.radius_m
        return gt / np.sqrt(gt * gt + r2) - g / np.sqrt(g * g + r2)

    def field_T(self, gap_m: ArrayLike) -> np.ndarray:
        """On-axis flux density [T] at `gap_m` [m] from the pole face."""
        return (self.remanence_T / 2.0) * self.field_shape(gap_m)


@dataclass(frozen=True)
class HallSensor:
    """One arm's A1302 and magnet. Per-arm manufacturing spread: build four with different values."""

    quiescent_volts: float = A1302_QUIESCENT_VOLTS
    sensitivity_V_per_T: float = A1302_SENSITIVITY_V_PER_T
    gap_free_m: float = GAP_AT_FREE_LENGTH_M
    free_length_m: float = ARM_LENGTH_M
    magnet: Magnet = Magnet()

    def __post_init__(self) -> None:
        for name in ("quiescent_volts", "sensitivity_V_per_T", "gap_free_m", "free_length_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"HallSensor.{name} must be a finite number > 0, got {v!r}")

    @property
    def gain_volts(self) -> float:
        """S Br / 2 [V]: the output swing above V_q for the full field shape (8.58 V by default)."""
        return self.sensitivity_V_per_T * self.magnet.remanence_T / 2.0

    def gap_m(self, length_m: ArrayLike) -> np.ndarray:
        """Magnet face <-> sensor [m] at arm length `length_m` [m]."""
        return self.gap_free_m + (self.free_length_m - np.asarray(length_m, dtype=float))

    def volts(self, length_m: ArrayLike) -> np.ndarray:
        """The sensor's output [V] at arm length `length_m` [m], before the output stage saturates."""
        return self.quiescent_volts + self.gain_volts * self.magnet.field_shape(self.gap_m(length_m))


def as_sensors(sensors: HallSensor | Sequence[HallSensor] | None) -> tuple[HallSensor, ...]:
    """The four arms' sensors: None -> the datasheet default on every arm; one sensor -> four copies."""
    if sensors is None:
        sensors = HallSensor()
    if isinstance(sensors, HallSensor):
        return (sensors,) * N_ARMS
    out = tuple(sensors)
    if len(out) != N_ARMS or not all(isinstance(s, HallSensor) for s in out):
        raise ValueError(f"sensors must be one HallSensor or {N_ARMS} of them (arms 1..4), got {sensors!r}")
    return out


def sensor_volts(sensors: Sequence[HallSensor], length_m: ArrayLike) -> np.ndarray:
    """Unsaturated output [V] of the four arms' sensors for arm lengths of shape (..., 4)."""
    lengths = np.asarray(length_m, dtype=float)
    out = np.empty(np.broadcast_shapes(lengths.shape, (N_ARMS,)))
    lb = np.broadcast_to(lengths, out.shape)
    for j, s in enumerate(sensors):
        out[..., j] = s.volts(lb[..., j])
    return out


def output_volts(volts: ArrayLike) -> np.ndarray:
    """The A1302's output stage: volts clipped to its swing [VOUT(low), VOUT(high)]."""
    return np.clip(np.asarray(volts, dtype=float), A1302_VOUT_LOW_VOLTS, A1302_VOUT_HIGH_VOLTS)


def adc_counts(volts: ArrayLike, vref_volts: float = ADC_REF_VOLTS) -> np.ndarray:
    """The ATmega328P's conversion: floor(V * 1024 / Vref), clipped to 0..1023, as int64."""
    counts = np.floor(np.asarray(volts, dtype=float) * ((ADC_MAX + 1) / vref_volts))
    return np.clip(counts, 0, ADC_MAX).astype(np.int64)

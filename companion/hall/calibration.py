"""Hall calibration: A1302 output volts <-> arm length l_j [m], per arm, vectorized over the 4 arms.

Physics of the default (docs/hall.md has the derivation and the numbers):

- Each arm carries an axially magnetized cylinder magnet (radius R, thickness T, remanence Br)
  facing the A1302 across a gap g. Compressing the arm by delta = L - l moves the magnet away:
  g = g_free + (L - l). The on-axis field of the cylinder at distance g from its face is

      B(g) = Br/2 * [ (g + T) / sqrt((g + T)^2 + R^2) - g / sqrt(g^2 + R^2) ].

- The A1302 is ratiometric: V = V_q + S * B, with V_q ~ Vcc/2 = 2.5 V and S ~ 1.3 mV/G at 5 V; its
  output swings 0.2 V .. 4.7 V. The Nano's ADC uses the same 5 V as reference, so supply drift
  cancels in the counts.

So V(l) = V_q + G * b(g_free + L - l) with G = S * Br / 2 [V] and b the bracket above. The
magnet is placed so that the gap is smallest at free length: resolution is highest where an
impact begins (~24 ADC counts per mm) and falls as ~1/g^4 with compression (~0.5 count/mm at
30 mm), which the arm filter takes into account through `length_sigma_m`.

A fit (`Calibration.fit`) estimates V_q, G and g_free per arm from samples at known lengths, with
the magnet geometry fixed; `save`/`load` use TOML.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from arq_contracts.cli_checks import parse_toml_bytes, read_regular_file
from arq_contracts.errors import UserError
from companion.hall.codec import ADC_MAX, ADC_REF_VOLTS
from arq_contracts.types import N_ARMS

if TYPE_CHECKING:
    import os
    from numpy.typing import ArrayLike

#: Free arm length L [m] (Table I).
FREE_LENGTH_M = 0.19
#: A1302 typical sensitivity at Vcc = 5 V [V/G] and quiescent output [V] (datasheet).
A1302_SENSITIVITY_V_PER_G = 1.3e-3
A1302_QUIESCENT_VOLTS = 2.5
#: A1302 output swing [V] (datasheet typical VOUT(low), VOUT(high) at 5 V).
A1302_VOUT_LOW_VOLTS = 0.2
A1302_VOUT_HIGH_VOLTS = 4.7
#: Assumed magnet: N42 NdFeB cylinder 12.7 mm x 12.7 mm (1/2" x 1/2"), Br = 1.32 T = 13200 G.
MAGNET_BR_GAUSS = 13200.0
MAGNET_RADIUS_M = 6.35e-3
MAGNET_THICKNESS_M = 12.7e-3
#: Assumed gap magnet face <-> sensor at free length [m].
GAP_FREE_M = 12e-3

_TABLE_POINTS = 4001

Arm4 = tuple[float, float, float, float]


def adc_to_volts(counts: ArrayLike, vref_volts: float = ADC_REF_VOLTS) -> np.ndarray:
    """Raw 10-bit counts -> volts at the centre of the ADC bin, (counts + 0.5) * Vref / 1024.

    The ATmega328P reports floor(V * 1024 / Vref); the bin centre is the unbiased reconstruction.
    """
    return (np.asarray(counts, dtype=float) + 0.5) * (vref_volts / (ADC_MAX + 1))


def volts_to_adc(volts: ArrayLike, vref_volts: float = ADC_REF_VOLTS) -> np.ndarray:
    """Volts -> the count the ATmega328P reports: floor(V * 1024 / Vref), clipped to 0..1023."""
    counts = np.floor(np.asarray(volts, dtype=float) * ((ADC_MAX + 1) / vref_volts))
    return np.clip(counts, 0, ADC_MAX).astype(np.int64)


def cylinder_field_shape(gap_m: ArrayLike, radius_m: float, thickness_m: float) -> np.ndarray:
    """Dimensionless on-axis field of an axially magnetized cylinder, B / (Br/2), at `gap_m` from its face."""
    g = np.asarray(gap_m, dtype=float)
    gt = g + thickness_m
    return gt / np.sqrt(gt * gt + radius_m * radius_m) - g / np.sqrt(g * g + radius_m * radius_m)


def _arm4(name: str, value) -> Arm4:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (N_ARMS,))
    if not np.all(np.isfinite(arr)):
        raise UserError(f"calibration {name} must be finite, got {value!r}")
    return tuple(float(v) for v in arr)  # type: ignore[return-value]


@dataclass(frozen=True)
class Calibration:
    """Per-arm map between A1302 volts and arm length l_j [m] (body frame, along e_j).

    V_j(l) = quiescent_volts[j] + gain_volts[j] * b(gap_free_m[j] + free_length_m - l), with b the
    cylinder field shape. Valid for l in [min_length_m, max_length_m]; outside, `length_m` clips.
    """

    quiescent_volts: Arm4 = (A1302_QUIESCENT_VOLTS,) * 4
    gain_volts: Arm4 = (A1302_SENSITIVITY_V_PER_G * MAGNET_BR_GAUSS / 2.0,) * 4
    gap_free_m: Arm4 = (GAP_FREE_M,) * 4
    free_length_m: float = FREE_LENGTH_M
    magnet_radius_m: float = MAGNET_RADIUS_M
    magnet_thickness_m: float = MAGNET_THICKNESS_M
    #: Compression range covered by the inverse table [m] (beyond it the field is < 1 ADC count/10 mm).
    max_compression_m: float = 0.08
    vref_volts: float = ADC_REF_VOLTS
    source: str = "physical-default"
    #: RMS residual of the fit per arm [V] (0 for the physical default).
    fit_rms_volts: Arm4 = (0.0, 0.0, 0.0, 0.0)
    _tables: tuple = field(default=(), init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("quiescent_volts", "gain_volts", "gap_free_m", "fit_rms_volts"):
            object.__setattr__(self, name, _arm4(name, getattr(self, name)))
        for name in ("free_length_m", "magnet_radius_m", "magnet_thickness_m", "max_compression_m", "vref_volts"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise UserError(f"calibration {name} must be a number > 0, got {v!r}")
        if min(self.gain_volts) <= 0 or min(self.gap_free_m) <= 0:
            raise UserError("calibration gain_volts and gap_free_m must be > 0 for every arm")
        # Inverse tables: lengths ascending -> volts ascending (gap shrinks as l grows).
        lengths = np.linspace(self.min_length_m, self.max_length_m, _TABLE_POINTS)
        volts = self.volts(lengths[:, None] * np.ones(N_ARMS)).T  # (4, n)
        object.__setattr__(self, "_tables", (lengths, volts))

    # --- geometry ---------------------------------------------------------------------------
    @property
    def min_length_m(self) -> float:
        """Shortest arm length the calibration covers [m]."""
        return self.free_length_m - self.max_compression_m

    @property
    def max_length_m(self) -> float:
        """Longest arm length covered [m]: the magnet 1 mm from the sensor."""
        return self.free_length_m + min(self.gap_free_m) - 1e-3

    def _gap_m(self, length_m) -> np.ndarray:
        return np.asarray(self.gap_free_m) + (self.free_length_m - np.asarray(length_m, dtype=float))

    # --- forward and inverse maps -------------------------------------------------------------
    def volts(self, length_m: ArrayLike) -> np.ndarray:
        """Sensor output [V] for arm lengths [m]; shape (..., 4), arm j in column j-1. Not clipped to the rails."""
        b = cylinder_field_shape(self._gap_m(length_m), self.magnet_radius_m, self.magnet_thickness_m)
        return np.asarray(self.quiescent_volts) + np.asarray(self.gain_volts) * b

    def slope_volts_per_m(self, length_m: ArrayLike) -> np.ndarray:
        """dV/dl [V/m] at the given arm lengths, shape (..., 4) (central difference, 10 um)."""
        h = 1e-5
        length_m = np.asarray(length_m, dtype=float)
        return (self.volts(length_m + h) - self.volts(length_m - h)) / (2 * h)

    def length_m(self, volts: ArrayLike) -> np.ndarray:
        """Arm lengths [m] for sensor volts, shape (..., 4); clipped to [min_length_m, max_length_m]."""
        volts = np.asarray(volts, dtype=float)
        lengths, vtab = self._tables
        out = np.empty(np.broadcast_shapes(volts.shape, (N_ARMS,)))
        vb = np.broadcast_to(volts, out.shape)
        for j in range(N_ARMS):
            out[..., j] = np.interp(vb[..., j], vtab[j], lengths)
        return out

    def deflection_m(self, volts: ArrayLike) -> np.ndarray:
        """Compression delta_j = L - l_j [m] for sensor volts, shape (..., 4)."""
        return self.free_length_m - self.length_m(volts)

    def adc_tables(self, noise_volts: float) -> tuple[np.ndarray, np.ndarray]:
        """Per-count lookup tables for the per-frame path, each shape (4, ADC_MAX + 1).

        Returns (length_m, length_sigma_m): the arm length at each count's bin centre and the
        1-sigma length uncertainty there, from sensor noise and quantization (Vref/1024/sqrt(12))
        divided by the local slope |dV/dl|. Where the field is flat the sigma is large and the
        filter all but ignores the measurement.
        """
        counts = np.arange(ADC_MAX + 1)
        v = adc_to_volts(counts, self.vref_volts)
        length = self.length_m(v[:, None] * np.ones(N_ARMS))  # (1024, 4)
        lsb = self.vref_volts / (ADC_MAX + 1)
        sigma_v = math.sqrt(noise_volts**2 + lsb**2 / 12.0)
        slope = np.abs(self.slope_volts_per_m(length))
        # At the clip limits the slope is meaningless: mark those counts as (almost) uninformative.
        sigma = sigma_v / np.maximum(slope, 1e-3)
        clipped = (length <= self.min_length_m + 1e-9) | (length >= self.max_length_m - 1e-9)
        sigma = np.where(clipped, 1.0, np.minimum(sigma, 1.0))
        return length.T.copy(), sigma.T.copy()

    # --- constructors ---------------------------------------------------------------------------
    @classmethod
    def physical_default(cls) -> "Calibration":
        """The datasheet + assumed-magnet model, identical for the four arms (used by the simulator)."""
        return cls()

    @classmethod
    def fit(cls, lengths_m: ArrayLike, volts: ArrayLike, base: "Calibration | None" = None) -> "Calibration":
        """Fit V_q, G and g_free per arm to mean volts recorded at known arm lengths.

        `lengths_m`: shape (n,) lengths [m] (all arms set to the same length) or (n, 4);
        `volts`: shape (n, 4). Needs >= 3 distinct lengths per arm; the magnet geometry and L come
        from `base` (default: the physical default). Raises UserError on unusable data.
        """
        from scipy.optimize import least_squares

        base = base or cls.physical_default()
        volts = np.asarray(volts, dtype=float)
        if volts.ndim != 2 or volts.shape[1] != N_ARMS:
            raise UserError(f"calibration volts must have shape (n, 4), got {volts.shape}")
        lengths = np.asarray(lengths_m, dtype=float)
        if lengths.ndim == 1:
            lengths = np.repeat(lengths[:, None], N_ARMS, axis=1)
        if lengths.shape != volts.shape:
            raise UserError(f"calibration lengths shape {lengths.shape} does not match volts {volts.shape}")
        if not (np.all(np.isfinite(lengths)) and np.all(np.isfinite(volts))):
            raise UserError("calibration samples must be finite")
        R, T, L = base.magnet_radius_m, base.magnet_thickness_m, base.free_length_m
        vq, gain, gap, rms = [], [], [], []
        for j in range(N_ARMS):
            lj, vj = lengths[:, j], volts[:, j]
            if len(np.unique(np.round(lj, 6))) < 3:
                raise UserError(f"calibration of arm {j + 1} needs samples at >= 3 distinct lengths")
            if np.any(lj > L + min(base.gap_free_m)) or np.any(lj <= L - base.max_compression_m):
                raise UserError(f"calibration lengths of arm {j + 1} must lie in ({L - base.max_compression_m:.3f}, {L:.3f}] m")

            def resid(p, lj=lj, vj=vj):
                return p[0] + p[1] * cylinder_field_shape(p[2] + L - lj, R, T) - vj

            p0 = [base.quiescent_volts[j], base.gain_volts[j], base.gap_free_m[j]]
            sol = least_squares(resid, p0, bounds=([0.0, 1e-3, 1e-4], [base.vref_volts, 1e3, 0.1]), x_scale=[1.0, 1.0, 1e-2])
            if not sol.success:
                raise UserError(f"calibration fit of arm {j + 1} did not converge: {sol.message}")
            vq.append(sol.x[0])
            gain.append(sol.x[1])
            gap.append(sol.x[2])
            rms.append(float(np.sqrt(np.mean(sol.fun**2))))
        return replace(base, quiescent_volts=tuple(vq), gain_volts=tuple(gain), gap_free_m=tuple(gap),
                       source="fit", fit_rms_volts=tuple(rms))

    # --- persistence ----------------------------------------------------------------------------
    _SCALARS = ("free_length_m", "magnet_radius_m", "magnet_thickness_m", "max_compression_m", "vref_volts")
    _ARRAYS = ("quiescent_volts", "gain_volts", "gap_free_m", "fit_rms_volts")

    def to_toml(self) -> str:
        """The calibration as a TOML document (keys with units, one value per arm in arrays)."""
        lines = ["# ARQ Hall calibration: V_j(l) = quiescent_volts + gain_volts * b(gap_free_m + free_length_m - l)",
                 "# b(g) = (g+T)/sqrt((g+T)^2+R^2) - g/sqrt(g^2+R^2); R = magnet_radius_m, T = magnet_thickness_m",
                 f'source = "{self.source}"']
        lines += [f"{k} = {getattr(self, k)!r}" for k in self._SCALARS]
        lines += [f"{k} = [{', '.join(repr(float(v)) for v in getattr(self, k))}]" for k in self._ARRAYS]
        return "\n".join(lines) + "\n"

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the calibration to `path` (TOML)."""
        Path(path).write_text(self.to_toml())

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> "Calibration":
        """Read a calibration written by `save`; UserError naming the file or key on bad content."""
        p = Path(path)
        what = f"calibration file {str(p)!r}"
        try:
            data = parse_toml_bytes(read_regular_file(p, what), what)
        except FileNotFoundError:
            raise UserError(f"{what} does not exist") from None
        except OSError as exc:
            raise UserError(f"{what} cannot be read: {exc.strerror or exc}") from None
        known = {f.name for f in fields(cls) if f.init}
        unknown = set(data) - known
        if unknown:
            raise UserError(f"calibration file {str(p)!r}: unknown key {sorted(unknown)[0]!r}")
        for k in cls._ARRAYS:
            if k in data and (not isinstance(data[k], list) or len(data[k]) != N_ARMS
                              or not all(isinstance(v, (int, float)) for v in data[k])):
                raise UserError(f"calibration file {str(p)!r}: key {k!r} must be a list of 4 numbers")
        for k in cls._SCALARS:
            if k in data and not isinstance(data[k], (int, float)):
                raise UserError(f"calibration file {str(p)!r}: key {k!r} must be a number")
        for k in ("quiescent_volts", "gain_volts", "gap_free_m"):
            if k not in data:
                raise UserError(f"calibration file {str(p)!r}: missing key {k!r}")
        try:
            return cls(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in data.items()})
        except UserError as exc:
            raise UserError(f"calibration file {str(p)!r}: {exc}") from None

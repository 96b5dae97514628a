"""Flight logs: a MAVLink telemetry log (.tlog) and a CSV of the companion's own signals.

- `.tlog`: each message as an 8-byte big-endian microsecond Unix timestamp followed by the raw
  MAVLink packet, both directions (what MAVProxy writes; mavlogdump.py and QGroundControl read it).
- CSV: one row per control cycle (CoreSignals, plus the shell's `cycle_us`), empty when unknown,
  flushed at least every `flush_s` seconds (<= 1 s), so a crash loses at most the last second.
  Plain text, no pandas needed. The columns are derived from CoreSignals' fields.

Time bases (docs/companion.md, "Logs"): `t_s` is the companion's clock; `t_autopilot_s` is the
autopilot's (time_boot_ms of the pose used), which is the simulator's time under arq-sim serve and
PX4 SITL in lockstep. `companion_to_autopilot_s` puts any companion-clock time on the autopilot's.
"""
from __future__ import annotations

import csv
import dataclasses
import math
import struct
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from arq_contracts.errors import UserError
from arq_contracts.types import CoreSignals

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

_SIGNAL_FIELDS = dataclasses.fields(CoreSignals)


def _field_columns(f: dataclasses.Field) -> tuple[str, ...]:
    """One column for a scalar field; one per component for a tuple (types.components metadata)."""
    comp = f.metadata.get("components")
    if comp is None:
        return (f.name,)
    word, labels = comp
    return tuple(f.name.replace(word, label, 1) for label in labels)


_FIELD_COLUMNS = tuple((f.name, _field_columns(f), "components" in f.metadata) for f in _SIGNAL_FIELDS)
SIGNAL_COLUMNS: tuple[str, ...] = tuple(c for _, cols, _ in _FIELD_COLUMNS for c in cols)
CSV_COLUMNS: tuple[str, ...] = SIGNAL_COLUMNS + ("cycle_us",)  # cycle_us: the shell's compute time of the step
#: times [s] are written to the microsecond (6 significant digits would be 10 ms after 1000 s of boot time)
TIME_COLUMNS = frozenset(c for c in SIGNAL_COLUMNS if c == "t_s" or c.startswith("t_") or c.endswith("_t_s"))


def signal_values(signals: CoreSignals) -> dict[str, object]:
    """CoreSignals as {column: value}, flattened like the CSV; unknown (None) fields are left out."""
    out: dict[str, object] = {}
    for name, cols, is_tuple in _FIELD_COLUMNS:
        v = getattr(signals, name)
        if v is None:
            continue
        if is_tuple:
            out.update(zip(cols, v))
        else:
            out[cols[0]] = int(v) if isinstance(v, bool) else v
    return out


def make_log_dir(path: str | Path) -> Path:
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--log: cannot create directory {p}: {exc.strerror}") from None
    if not p.is_dir():
        raise UserError(f"--log: {p} is not a directory")
    return p


class TlogWriter:
    def __init__(self, path: Path, flush_s: float = 0.5):
        self.path = Path(path)
        self._fh = open(self.path, "wb")
        self._flush_s = flush_s
        self._t_flush = -math.inf
        self.count = 0

    def write(self, t_unix_s: float, packet: bytes) -> None:
        if self._fh is None or not packet:
            return
        self._fh.write(struct.pack(">Q", int(t_unix_s * 1e6)) + bytes(packet))
        self.count += 1
        if t_unix_s - self._t_flush >= self._flush_s:
            self._fh.flush()
            self._t_flush = t_unix_s

    def close(self) -> None:
        if self._fh is not None:
            self._fh.flush()
            self._fh.close()
            self._fh = None


class SignalCsv:
    """Fixed-column CSV of the core's signals (CSV_COLUMNS); `flush_s` bounds what a crash can lose."""

    def __init__(self, path: Path, flush_s: float = 0.5):
        self.path = Path(path)
        self._fh = open(self.path, "w", newline="")
        self._w = csv.writer(self._fh)
        self._w.writerow(CSV_COLUMNS)
        self._fh.flush()
        self._flush_s = flush_s
        self._t_flush = -math.inf
        self.rows = 0

    def write(self, t_s: float, signals: CoreSignals | Mapping[str, object] | None,
              cycle_us: float | None = None) -> None:
        """One row: `signals` as CoreOutputs.signals, or already flattened as {column: value}."""
        if self._fh is None:
            return
        # a Mapping: companion/runtime.py's flattened `core.signals` with its own "cycle_us"
        values = signal_values(signals) if isinstance(signals, CoreSignals) else dict(signals or {})
        if cycle_us is not None:
            values["cycle_us"] = cycle_us
        row = []
        for c in CSV_COLUMNS:
            v = values.get(c, "")
            row.append((f"{v:.6f}" if c in TIME_COLUMNS else f"{v:.6g}") if isinstance(v, float) else v)
        self._w.writerow(row)
        self.rows += 1
        if t_s - self._t_flush >= self._flush_s:
            self._fh.flush()
            self._t_flush = t_s

    def close(self) -> None:
        if self._fh is not None:
            self._fh.flush()
            self._fh.close()
            self._fh = None


def companion_to_autopilot_s(t_query_s: ArrayLike, t_s: ArrayLike, t_autopilot_s: ArrayLike, window_s: float = 1.0,
                             percentile: float = 5.0) -> np.ndarray:
    """Companion-clock times `t_query_s` on the autopilot's clock, from signals.csv's columns.

    Each row's t_s - t_autopilot_s is the clock offset plus the age of that cycle's pose (>= 0:
    sending, transport, waiting for the cycle; up to one telemetry period). A low percentile of it
    within +-window_s of a row is taken as the offset there (a lower envelope that follows a slow drift
    between the clocks and ignores the odd cycle stamped late by its process being descheduled),
    interpolated in t_s: early by about the freshest poses' transport latency plus a millisecond or
    two (the percentile); 0 in lockstep, where every pose is read the cycle it is sent.

    While the autopilot (a simulator on a loaded machine) or the link runs behind, that nominal time
    is ahead of the autopilot's: it is capped at the newest pose received by then plus one telemetry
    period (the median step of t_autopilot_s) and the time since that row, so the result is never
    more than about a period late or early.
    """
    t = np.asarray(t_s, dtype=float)
    t_ap = np.asarray(t_autopilot_s, dtype=float)
    lag = t - t_ap
    ok = np.isfinite(lag)
    if not ok.any():
        raise ValueError("no row has t_autopilot_s: the autopilot's clock is unknown")
    t, lag, t_ap = t[ok], lag[ok], t_ap[ok]
    grid = np.arange(t[0], t[-1] + window_s / 4, window_s / 4)  # a slow drift needs no finer grid
    lo = np.searchsorted(t, grid - window_s)
    hi = np.searchsorted(t, grid + window_s, side="right")
    keep = hi > lo  # a gap in the log (no rows near a grid point): interpolate across it
    grid, lo, hi = grid[keep], lo[keep], hi[keep]
    offset = np.array([np.percentile(lag[a:b], percentile) for a, b in zip(lo, hi)])
    q = np.asarray(t_query_s, dtype=float)
    nominal = q - np.interp(q, grid, offset)
    steps = np.diff(np.unique(t_ap))
    period = float(np.median(steps)) if steps.size else 0.0
    newest = np.maximum.accumulate(t_ap)  # the newest pose received by each row
    i = np.searchsorted(t, q, side="right") - 1
    before = i < 0  # before the first pose: nothing to cap with
    i = np.clip(i, 0, None)
    cap = newest[i] + period + (q - t[i])
    return np.where(before | np.isnan(q), nominal, np.minimum(nominal, cap))

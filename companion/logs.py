"""Flight logs: a MAVLink telemetry log (.tlog) and a CSV of the companion's own signals.

- `.tlog`: each message as an 8-byte big-endian microsecond Unix timestamp followed by the raw
  MAVLink packet, both directions (what MAVProxy writes; mavlogdump.py and QGroundControl read it).
- CSV: one row per control cycle with fixed columns (empty when unknown), flushed at least every
  `flush_s` seconds (<= 1 s), so a crash loses at most the last second. Plain text, no pandas needed.
"""
from __future__ import annotations

import csv
import math
import struct
from pathlib import Path

from arq_contracts.errors import UserError

CSV_COLUMNS = (
    "t_s", "phase", "px", "py", "pz", "vx", "vy", "vz", "pitch_deg", "tilt_deg",
    "ref_px", "ref_py", "ref_pz", "ref_vx", "ref_vy", "ref_vz",
    "thrust_N", "qd_w", "qd_x", "qd_y", "qd_z",
    "adc1", "adc2", "adc3", "adc4", "l1_m", "l2_m", "l3_m", "l4_m",
    "defl1_m", "defl2_m", "defl3_m", "defl4_m", "hall_fallback", "impacts", "cycle_us",
)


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
    """Fixed-column CSV of CompanionCore.signals; `flush_s` bounds what a crash can lose."""

    def __init__(self, path: Path, flush_s: float = 0.5):
        self.path = Path(path)
        self._fh = open(self.path, "w", newline="")
        self._w = csv.writer(self._fh)
        self._w.writerow(CSV_COLUMNS)
        self._fh.flush()
        self._flush_s = flush_s
        self._t_flush = -math.inf
        self.rows = 0

    def write(self, t_s: float, signals: dict) -> None:
        if self._fh is None:
            return
        row = []
        for c in CSV_COLUMNS:
            v = signals.get(c, "")
            row.append(f"{v:.6g}" if isinstance(v, float) else v)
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

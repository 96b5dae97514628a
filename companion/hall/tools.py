"""`arq-companion hall-monitor` and `hall-calibrate`: the imperative shells around HallLink + HallPipeline."""
from __future__ import annotations

import logging
import math
import os
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from arq_contracts.errors import UserError
from companion.estimation.impact import arm_forces_N
from companion.estimation.pipeline import HallPipeline
from companion.hall.calibration import Calibration, adc_to_volts
from companion.hall.link import HallLink

if TYPE_CHECKING:
    import argparse

log = logging.getLogger(__name__)

#: Give up when no frame arrives for this long [s] (a wrong port, a Nano not running the firmware).
NO_DATA_TIMEOUT_S = 3.0


def parse_lengths(text: str) -> list[float]:
    """'0.19,0.17,0.15' -> [0.19, 0.17, 0.15]; UserError naming --lengths on anything else."""
    parts = [p.strip() for p in str(text).split(",") if p.strip()]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise UserError(f"--lengths must be comma-separated numbers in m, got {text!r}") from None
    if not values or not all(math.isfinite(v) and v > 0 for v in values):
        raise UserError(f"--lengths must be positive finite numbers in m, got {text!r}")
    if len(set(round(v, 6) for v in values)) < 3:
        raise UserError(f"--lengths needs at least 3 distinct lengths for the fit, got {text!r}")
    return values


def _load_calibration(path: str | None) -> Calibration:
    if not path:
        return Calibration.physical_default()
    try:
        return Calibration.load(path)
    except UserError as exc:
        raise UserError(f"--calibration: {exc}") from None


def _open(url: str) -> HallLink:
    return HallLink(url).start(require_connection=True)


def cli_monitor(args: argparse.Namespace) -> int:
    """Print volts, length, deflection and force per arm ~5 times a second, and every impact."""
    cal = _load_calibration(args.calibration)
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise UserError(f"--duration must be > 0 s, got {args.duration!r}")
    pipe = HallPipeline(cal)
    link = _open(args.hall)
    t0 = time.monotonic()
    last_print = t0
    last_frame_t = t0
    n_frames = 0
    try:
        print(f"hall-monitor: {args.hall} ({cal.source} calibration); Ctrl-C to stop", flush=True)
        while args.duration is None or time.monotonic() - t0 < args.duration:
            time.sleep(0.01)
            frames = link.poll()
            now = time.monotonic()
            for sf in frames:
                state, event = pipe.update(sf)
                if event is not None:
                    print(f"IMPACT t={event.t_s - t0:8.3f}s arms={list(event.arms)} force={event.force_N:6.1f}N "
                          f"dir_flu=({event.direction_flu[0]:+.2f},{event.direction_flu[1]:+.2f},{event.direction_flu[2]:+.2f}) "
                          f"speed~{event.speed_m_s:.2f}m/s", flush=True)
            if frames:
                n_frames += len(frames)
                last_frame_t = now
            elif now - last_frame_t > NO_DATA_TIMEOUT_S and link.stats.connected:
                log.warning("hall-monitor: no frames for %.1f s (bytes read %d, bad frames %d)",
                            now - last_frame_t, link.stats.bytes_read, link.stats.bad_frames)
                last_frame_t = now
            if now - last_print >= 0.2 and frames:
                st = pipe.arm_state(now)
                volts = adc_to_volts(frames[-1].frame.adc, cal.vref_volts)
                forces = arm_forces_N(st, pipe.cfg.impact)
                rate = n_frames / (now - last_print)
                cells = []
                for j in range(4):
                    flag = " FAULT" if st.faulty[j] else ""
                    cells.append(f"arm{j + 1} {volts[j]:.3f}V {st.length_m[j] * 1e3:6.1f}mm d={st.deflection_m[j] * 1e3:+5.1f}mm "
                                 f"f={forces[j]:+6.1f}N{flag}")
                s = link.stats
                print(" | ".join(cells) + f" | {rate:5.0f} fr/s bad={s.bad_frames} gaps={len(s.gaps)}", flush=True)
                last_print, n_frames = now, 0
    finally:
        link.stop()
    return 0


def _collect(link: HallLink, n: int, timeout_s: float = NO_DATA_TIMEOUT_S) -> np.ndarray:
    """n frames' counts (n, 4) from the link; UserError if the data stops."""
    rows: list[tuple[int, int, int, int]] = []
    link.poll()  # discard what queued up while the user was adjusting the arms
    last = time.monotonic()
    while len(rows) < n:
        time.sleep(0.005)
        frames = link.poll()
        if frames:
            rows.extend(f.frame.adc for f in frames)
            last = time.monotonic()
        elif time.monotonic() - last > timeout_s:
            raise UserError(f"no frames from --hall {link.url!r} for {timeout_s:.0f} s "
                            f"(got {len(rows)} of {n}; bytes read {link.stats.bytes_read})")
    return np.asarray(rows[:n])


def cli_calibrate(args: argparse.Namespace) -> int:
    """Record the mean volts at each known length, fit the calibration and write it to --out."""
    lengths = parse_lengths(args.lengths)
    if args.samples < 10:
        raise UserError(f"--samples must be >= 10, got {args.samples}")
    out = Path(args.out)
    if not out.parent.exists() or not os.access(out.parent if str(out.parent) else ".", os.W_OK):
        raise UserError(f"--out {str(out)!r}: directory does not exist or is not writable")
    base = Calibration.physical_default()
    lo, hi = base.min_length_m, base.free_length_m + min(base.gap_free_m)
    for v in lengths:
        if not lo < v <= hi:
            raise UserError(f"--lengths value {v} m is outside the arm's range ({lo:.3f}, {hi:.3f}] m")
    link = _open(args.hall)
    means = []
    try:
        for v in lengths:
            if not args.yes:
                input(f"Set all four arms to {v * 1e3:.1f} mm and press Enter ")
            counts = _collect(link, args.samples)
            volts = adc_to_volts(counts, base.vref_volts)
            if np.any(counts.min(axis=0) <= 10) or np.any(counts.max(axis=0) >= 1013):
                raise UserError(f"at {v} m a channel reads at 0 V or the rail: check the sensor wiring")
            means.append(volts.mean(axis=0))
            print(f"{v * 1e3:6.1f} mm: " + "  ".join(f"arm{j + 1} {means[-1][j]:.4f} V (sd {volts[:, j].std() * 1e3:.1f} mV)"
                                                    for j in range(4)), flush=True)
    finally:
        link.stop()
    cal = Calibration.fit(lengths, np.asarray(means), base=base)
    cal.save(out)
    print(f"wrote {out}: fit rms " + ", ".join(f"arm{j + 1} {cal.fit_rms_volts[j] * 1e3:.2f} mV" for j in range(4)))
    return 0

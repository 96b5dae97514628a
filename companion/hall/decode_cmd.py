"""`arq-companion hall-decode FILE [--json]`: decode a raw capture of the Nano's serial bytes.

JSON contract (docs/architecture.md s.6): {"frames": [{"seq", "t_us", "adc": [4 counts, arms 1-4]}...],
"bad_frames": n, "bytes_skipped": n}. Bytes left over at the end of the file count as skipped.
"""
from __future__ import annotations

import argparse
import os
import stat
from pathlib import Path

from arq_contracts.cli import print_json
from arq_contracts.errors import UserError
from companion.hall.codec import FrameDecoder, seq_delta, t_us_delta

_CHUNK = 1 << 20
#: A capture larger than this is refused: 256 MiB is hours of the Nano's 1 kHz frames.
MAX_CAPTURE_BYTES = 256 << 20


def _read_decode(path: Path, max_bytes: int = MAX_CAPTURE_BYTES) -> tuple[list, FrameDecoder]:
    """Decode the regular file at `path`, at most `max_bytes` of it (what its size was when opened).

    Devices and FIFOs are refused: /dev/zero or a serial port never ends (hall-monitor reads a live port).
    """
    name = f"FILE {str(path)!r}"
    if not path.exists():
        raise UserError(f"{name} does not exist")
    if path.is_dir():
        raise UserError(f"{name} is a directory, expected a raw capture file")
    dec = FrameDecoder()
    frames = []
    try:
        # O_NONBLOCK: opening a FIFO must not wait for a writer (no effect on a regular file's reads)
        with os.fdopen(os.open(path, os.O_RDONLY | os.O_NONBLOCK), "rb", buffering=0) as fh:
            st = os.fstat(fh.fileno())
            if not stat.S_ISREG(st.st_mode):
                raise UserError(f"{name} is not a regular file (a device, FIFO or socket); hall-decode reads a "
                                "capture file, hall-monitor a live port")
            if st.st_size > max_bytes:
                raise UserError(f"{name} is too large ({st.st_size} bytes; at most {max_bytes})")
            left = st.st_size  # a file still being written is decoded as it was when opened
            while left > 0 and (chunk := fh.read(min(_CHUNK, left))):
                left -= len(chunk)
                frames += dec.feed(chunk)
    except OSError as exc:
        raise UserError(f"{name} cannot be read: {exc.strerror or exc}") from None
    dec.flush()
    return frames, dec


def summarize(frames: list) -> dict:
    """Frame-rate and gap figures of a decoded capture (Nano clock), for the human-readable output."""
    out = {"frames": len(frames)}
    if len(frames) >= 2:
        dts = [t_us_delta(a.t_us, b.t_us) for a, b in zip(frames, frames[1:])]
        steps = [seq_delta(a.seq, b.seq) for a, b in zip(frames, frames[1:])]
        gaps = sum(d - 1 for d in steps if d > 1)
        span_us = sum(dts)
        out.update(
            span_s=span_us * 1e-6,
            # sample rate of the Nano: sequence steps (dropped frames included) per second of its clock
            rate_hz=sum(steps) / (span_us * 1e-6) if span_us else float("nan"),
            dt_min_us=min(dts),
            dt_max_us=max(dts),
            missing_frames=gaps,
        )
    return out


def cli_decode(args: argparse.Namespace) -> int:
    frames, dec = _read_decode(Path(args.file))
    if args.json:
        print_json(
            {
                "frames": [{"seq": f.seq, "t_us": f.t_us, "adc": list(f.adc)} for f in frames],
                "bad_frames": dec.bad_frames,
                "bytes_skipped": dec.bytes_skipped,
            }
        )
        return 0
    s = summarize(frames)
    print(f"{args.file}: {dec.frames_ok} frames, {dec.bad_frames} bad frames, {dec.bytes_skipped} bytes skipped")
    if len(frames) >= 2:
        print(
            f"span {s['span_s']:.3f} s, rate {s['rate_hz']:.1f} Hz, frame interval {s['dt_min_us']}..{s['dt_max_us']} us, "
            f"{s['missing_frames']} missing (sequence gaps)"
        )
    if frames:
        print("first frames (seq, t_us, counts and volts of arms 1-4):")
        from companion.hall.calibration import adc_to_volts  # the project's one counts -> volts rule

        for f in frames[:5]:
            volts = " ".join(f"{a:4d} ({v:.3f} V)" for a, v in zip(f.adc, adc_to_volts(f.adc)))
            print(f"  {f.seq:5d} {f.t_us:10d}  {volts}")
    return 0

"""Hall decoder throughput: frames/s of companion.hall.codec.FrameDecoder on this machine.

    .venv/bin/python benchmarks/hall_decode.py

Target (issue 3): >= 200,000 frames/s in Python. Prints clean streams at several read sizes
(a serial read at 1 kHz returns ~1-4 frames; a file decode reads 1 MiB) and a stream with 1 % of
its bytes corrupted. Best of 5 repetitions, to report the machine rather than the neighbours' load.
"""
from __future__ import annotations

import random
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from companion.hall.codec import FRAME_LEN, FrameDecoder, encode_frame  # noqa: E402
from arq_contracts.types import HallFrame  # noqa: E402

TARGET_FPS = 200_000
N_FRAMES = 100_000


def _stream(n: int, rng: random.Random) -> bytes:
    return b"".join(
        encode_frame(HallFrame(i & 0xFFFF, 1000 * i, tuple(rng.randrange(1024) for _ in range(4)))) for i in range(n)
    )


def _best_fps(data: bytes, chunk: int, reps: int = 5) -> tuple[float, int]:
    best = 0.0
    got = 0
    for _ in range(reps):
        dec = FrameDecoder()
        feed = dec.feed
        t0 = time.perf_counter()
        got = 0
        for i in range(0, len(data), chunk):
            got += len(feed(data[i : i + chunk]))
        dt = time.perf_counter() - t0
        best = max(best, got / dt)
    return best, got


def main() -> int:
    rng = random.Random(1)
    clean = _stream(N_FRAMES, rng)
    print(f"FrameDecoder, {N_FRAMES} frames of {FRAME_LEN} bytes, best of 5 (target >= {TARGET_FPS:,} frames/s)")
    ok = True
    for chunk in (FRAME_LEN, 64, 4096, 1 << 20):
        fps, got = _best_fps(clean, chunk)
        assert got == N_FRAMES
        ok &= fps >= TARGET_FPS if chunk >= 4096 else True
        print(f"  clean, {chunk:>8} B reads: {fps:>12,.0f} frames/s  ({1e6 / fps:.2f} us/frame)")
    noisy = bytearray(clean)
    for pos in rng.sample(range(len(noisy)), len(noisy) // 100):
        noisy[pos] ^= 1 << rng.randrange(8)
    fps, got = _best_fps(bytes(noisy), 4096)
    print(f"  1 % bytes corrupted, 4096 B reads: {fps:>12,.0f} frames/s of intact frames ({got} of {N_FRAMES} frames recovered)")
    print("target met" if ok else "TARGET NOT MET (bulk reads below 200,000 frames/s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Hall link under CPU load: false Hall fallbacks in a hover, and the companion's cycle gaps.

Starts `arq-sim serve --robot arq` and `arq-companion run --mission hover` (two processes, real UDP and
a real pty, as `make demo`), plus CPU hogs (busy loops, `--hogs`, default 5: with serve and the
companion the load average reaches ~7 on a 2-core machine), hovers `--seconds` (default 60) and
prints: the load average, every Hall warning the companion gave (a false fallback is one that says
the Hall data stopped or the stream went bad: the emulated Nano never stops), the detector-mode
changes in signals.csv, and the gaps between the companion's control cycles (p50/p99/max; 4 ms
nominal at 250 Hz). Issue 12 measured 14 false "Hall data stopped" fallbacks, gaps up to 190 ms.

    python benchmarks/hall_under_load.py [--seconds 60] [--hogs 5]

A benchmark, not a test: what it prints depends on the machine and what else runs on it.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from arq_experiments import demo  # noqa: E402

HOG = "import signal, sys; signal.signal(signal.SIGTERM, lambda *a: sys.exit(0))\nwhile True: pass\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="hover duration [s]")
    ap.add_argument("--hogs", type=int, default=5, help="busy-loop processes beside serve and the companion")
    args = ap.parse_args()
    out = Path(tempfile.mkdtemp(prefix="arq_hall_load_"))
    port = demo.free_udp_port()
    cfg = out / "companion.toml"
    cfg.write_text(f'[vehicle]\nrobot = "arq"\n[mission]\nhover_s = {args.seconds:g}\nsettle_s = 1.0\n')
    serve, hall = demo.start_serve(out, "arq", port, args.seconds + 120)
    hogs = [subprocess.Popen([sys.executable, "-c", HOG]) for _ in range(args.hogs)]
    loads = []
    try:
        t0 = time.monotonic()
        with open(out / "companion.log", "w") as err:
            comp = subprocess.Popen(demo.companion_cmd(port, hall, cfg, "hover", out / "logs"),
                                    stdout=subprocess.PIPE, stderr=err, text=True)
            while comp.poll() is None and time.monotonic() - t0 < args.seconds + 90:
                loads.append(os.getloadavg()[0])
                time.sleep(1.0)
            if comp.poll() is None:
                comp.kill()
            stdout = comp.communicate()[0]
    finally:
        for h in hogs:
            h.terminate()
        for h in hogs:
            h.wait(5)
        demo.stop(serve)
    summary = json.loads(stdout) if stdout.strip() else {}
    log = (out / "companion.log").read_text()
    hall_warnings = [ln for ln in log.splitlines() if "Hall" in ln]
    false_fallbacks = [ln for ln in hall_warnings if "falling back" in ln or "need IMU confirmation" in ln]
    rows = list(csv.DictReader(open(next((out / "logs").glob("*/signals.csv")), newline="")))
    t = np.array([float(r["t_s"]) for r in rows])
    hover = [r for r in rows if r["phase"] in ("hover_pre", "mission", "hover_post")]
    t_hover = np.array([float(r["t_s"]) for r in hover])
    gaps_ms = np.diff(t) * 1e3
    gaps_hover_ms = np.diff(t_hover) * 1e3 if len(t_hover) > 1 else np.array([0.0])
    modes = [r.get("detector_mode", r["hall_fallback"]) for r in hover]  # older logs: hall_fallback only
    mode_changes = sum(a != b for a, b in zip(modes, modes[1:]))
    print(f"hover {args.seconds:g} s with {args.hogs} CPU hogs; load average (1 min) during the run: "
          f"median {np.median(loads):.1f}, max {max(loads):.1f}; companion exit {comp.returncode}, "
          f"completed {summary.get('completed')}")
    print(f"  cycle gap [ms], whole run: p50 {np.percentile(gaps_ms, 50):.1f}  p99 {np.percentile(gaps_ms, 99):.1f}  "
          f"max {gaps_ms.max():.1f}  ({len(t)} cycles)")
    print(f"  cycle gap [ms], in the hover: p50 {np.percentile(gaps_hover_ms, 50):.1f}  "
          f"p99 {np.percentile(gaps_hover_ms, 99):.1f}  max {gaps_hover_ms.max():.1f}; gaps > 100 ms: "
          f"{int((gaps_hover_ms > 100).sum())}")
    print(f"  false Hall fallbacks (the emulated Nano never stops): {len(false_fallbacks)}; "
          f"detector-mode changes in flight: {mode_changes}")
    for ln in hall_warnings:
        print(f"    {ln}")
    print(f"  logs: {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

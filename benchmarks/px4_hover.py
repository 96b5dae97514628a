"""Real PX4 SITL: boot-to-ready time and the companion's hover on PX4 (a) with our ARQ physics
(`arq-sim serve --autopilot px4`) and (b) on PX4's own SIH quadrotor; height error = ground truth
(PX4's ULog, vehicle_local_position_groundtruth) minus the companion's setpoint, in the hover.
Needs a PX4 SITL build: --px4 DIR or $ARQ_PX4_DIR (prints why and exits 0 without one).

    .venv/bin/python benchmarks/px4_hover.py [--px4 DIR] [--only arq|sih]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from arq_contracts.errors import UserError  # noqa: E402
from arq_experiments.px4check import hover_height_error  # noqa: E402
from sim_bridge.px4sitl.locate import locate_px4  # noqa: E402
from sim_bridge.px4sitl.session import Px4Sih  # noqa: E402

PY = sys.executable
SIH_TOML = '[vehicle]\nrobot = "quad"\nmass_kg = 1.0\nmax_total_thrust_N = 20.0\n'  # PX4's sihsim_quadx


def companion(port: int, hall: str, log: Path, config: Path | None = None, mission: str = "hover",
              timeout_s: float = 150.0) -> dict:
    cmd = [PY, "-m", "companion.cli", "run", "--mavlink", f"udpin://127.0.0.1:{port}", "--hall", hall,
           "--mission", mission, "--log", str(log), "--json"]
    if config is not None:
        cmd += ["--config", str(config)]
    out = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=timeout_s)
    if out.returncode != 0:
        raise RuntimeError(f"companion exit {out.returncode}: {out.stderr[-800:]}")
    return json.loads(out.stdout)


def run_sih(build, work: Path) -> dict:
    cfg = work / "sih.toml"
    cfg.write_text(SIH_TOML)
    with Px4Sih(build, work / "px4-sih") as sih:
        boot = sih.boot_s
        summary = companion(sih.offboard_port, "loop://", work / "clog-sih", cfg)
    ulog = sih.process.ulogs[0]
    sig = Path(summary["log_dir"]) / "signals.csv"
    return {"boot_s": boot, "completed": summary["completed"], "hover": hover_height_error(sig, ulog)}


def run_arq(build, work: Path) -> dict:
    link = work / "nano"
    cmd = [PY, "-m", "arq_experiments.cli", "serve", "--autopilot", "px4", "--px4", str(build.root), "--robot", "arq",
           "--hall-link", str(link), "--px4-log", str(work / "px4-arq"), "--duration", "90"]
    serve = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        banner = []
        t_end = time.monotonic() + 120
        port = None
        while port is None:
            line = serve.stdout.readline()
            if not line or time.monotonic() > t_end:
                raise RuntimeError(f"serve did not start: {''.join(banner)} {serve.stderr.read()[-800:]}")
            banner.append(line)
            if "udpin://127.0.0.1:" in line:
                port = int(line.split("udpin://127.0.0.1:")[1].split(")")[0])
        boot = float(banner[0].split("ready after ")[1].split(" s")[0])
        summary = companion(port, str(link), work / "clog-arq")
    finally:
        serve.terminate()
        rest = serve.communicate(timeout=30)[0]
    ulog = Path(rest.split("ULog: ")[1].split(",")[0].strip())
    sig = Path(summary["log_dir"]) / "signals.csv"
    return {"boot_s": boot, "completed": summary["completed"], "hover": hover_height_error(sig, ulog),
            "serve": rest.strip().splitlines()[-1]}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--px4")
    ap.add_argument("--only", choices=["arq", "sih"])
    a = ap.parse_args()
    try:
        build = locate_px4(a.px4)
    except UserError as exc:
        print(f"px4_hover: skipped: {exc}")
        return 0
    work = Path(tempfile.mkdtemp(prefix="arq-px4-hover-"))
    runs = {"arq": run_arq, "sih": run_sih}
    for name, fn in runs.items():
        if a.only and a.only != name:
            continue
        r = fn(build, work)
        h = r["hover"]
        print(f"{name:4s} on PX4: boot to ready {r['boot_s']:.1f} s, mission completed {r['completed']}, "
              f"hover height error (truth - setpoint) max {h.max_m:.3f} m, mean |e| {h.mean_abs_m:.3f} m, "
              f"mean {h.mean_m:+.3f} m, max tilt {h.max_tilt_deg:.1f} deg ({h.samples} samples)")
        if "serve" in r:
            print(f"     {r['serve']}")
    print(f"logs: {work}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

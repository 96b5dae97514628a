"""Where the companion takes its state from, on real PX4 SITL: each cell with the autopilot's estimate and
with the motion capture (collision.run_trial(..., autopilot="px4", companion_state=...)), docs/results.md
("Where the companion takes its state from").

    ARQ_PX4_DIR=... .venv/bin/python benchmarks/px4_companion_state.py [--seeds 3] [--instances 20,29]
        [--cells arq:3.5:0,quad:3.5:0] [--out out/px4-companion-state.json]

Rows go to the JSON one trial at a time (an interrupted run resumes: trials already there are not flown).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from arq_experiments.collision import run_trial, trial_detail  # noqa: E402


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--instances", default="20,29", help="PX4 instance index range lo,hi")
    p.add_argument("--cells", default="arq:3.5:0,quad:3.5:0")
    p.add_argument("--states", default="autopilot,mocap",
                   help="autopilot, mocap (the stream's velocity), mocap-diff (velocity differenced from the poses)")
    p.add_argument("--out", default="out/px4-companion-state.json")
    a = p.parse_args()
    lo, hi = (int(x) for x in a.instances.split(","))
    out = Path(a.out)
    rows = json.loads(out.read_text()) if out.exists() else []
    done = {(r["robot"], r["speed_m_s"], r["pitch_deg"], r["companion_state"], r["seed"]) for r in rows}
    # seeds outermost: an interrupted run still has every cell and state
    for seed in range(a.seeds):
        for cell in a.cells.split(","):
            robot, v, ang = cell.split(":")
            for state in a.states.split(","):
                key = (robot, float(v), float(ang), state, seed)
                if key in done:
                    continue
                t0 = time.perf_counter()
                try:
                    tr = run_trial(robot, float(v), float(ang), seed, autopilot="px4",
                                   companion_state="mocap" if state.startswith("mocap") else state,
                                   companion_mocap_velocity="difference" if state == "mocap-diff" else "stream",
                                   px4_options={"instances": (lo, hi)})
                    row = {**trial_detail(tr), "error": None}
                except Exception as exc:  # noqa: BLE001 - a PX4 boot failure is recorded, not fatal
                    row = {"seed": seed, "error": f"{type(exc).__name__}: {exc}"}
                row.update(robot=robot, speed_m_s=float(v), pitch_deg=float(ang), companion_state=state, seed=seed,
                           wall_s=time.perf_counter() - t0)
                rows.append(row)
                out.parent.mkdir(parents=True, exist_ok=True)
                out.write_text(json.dumps(rows, indent=1))
                print(f"{robot} {v} m/s {ang} deg {state} seed {seed}: "
                      f"{row.get('error') or ('ok' if row['success'] else 'FAIL') + '/' + ('ok' if row['success_strict'] else 'FAIL')}"
                      f" {row.get('failure_reason') or ''} ({row['wall_s']:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Ablation rows on real PX4 SITL: the physics switches of arq_experiments/ablation.py (wall friction law,
contact point, thrust margin: they change our simulated world, which drives PX4) on the cells that differ
from the paper, a few seeds each, beside the default physics (issue 10: "on real PX4, run the ablation for
the cells that differ"). Switches of the emulated autopilot (estimator, rate limits, gyro filter) have no
meaning here: PX4 runs its own EKF2 and controllers with docs/deploy/px4-params.txt.

    .venv/bin/python benchmarks/px4_ablation.py [--px4 DIR] [--rows default,eq14_and_tw] [--seeds 3]
                                                [--cells arq:3.5:0,quad:3.5:0] [--out docs/figures/ablation]

Writes OUT/px4_ablation.json (one row per trial, as ablation.json) and prints the table; resumable (trials
already in the file are not flown again).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from arq_contracts.errors import UserError  # noqa: E402
from arq_experiments.ablation import ROWS, SWITCHES, AblationSpec, switch_config, table_markdown  # noqa: E402

PHYSICS_ONLY = {k for k, s in SWITCHES.items() if s.estimator is None and s.gyro_cutoff_hz is None
                and s.rate_max_deg_s is None}


def fly(spec: AblationSpec, px4_dir: str | None) -> dict:
    from arq_experiments.collision import run_trial, trial_detail

    t0 = time.perf_counter()
    try:
        trial = run_trial(spec.robot, spec.speed_m_s, spec.pitch_deg, spec.seed, autopilot="px4", px4_dir=px4_dir,
                          **switch_config(spec.robot, spec.switches))
        row = trial_detail(trial)
        err = None
    except UserError as exc:
        row, err = {}, str(exc)
    return {**row, **spec.coords(), "seed": spec.seed, "trial_id": spec.trial_id() + "-px4", "autopilot": "px4",
            "error": err, "wall_s": round(time.perf_counter() - t0, 1)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--px4")
    ap.add_argument("--rows", default="default,eq14_and_tw")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--cells", default="arq:3.5:0,quad:3.5:0,arq:2:-45")
    ap.add_argument("--out", default=str(REPO / "docs/figures/ablation"))
    a = ap.parse_args()
    rows = a.rows.split(",")
    for r in rows:
        bad = set(ROWS.get(r, ("?",))) - PHYSICS_ONLY
        if r not in ROWS or bad:
            print(f"px4_ablation: row {r!r} is unknown or switches the emulated autopilot ({', '.join(sorted(bad))})",
                  file=sys.stderr)
            return 2
    cells = [(c.split(":")[0], float(c.split(":")[1]), float(c.split(":")[2])) for c in a.cells.split(",")]
    out = Path(a.out) / "px4_ablation.json"
    done = json.loads(out.read_text())["rows"] if out.exists() else []
    have = {d["trial_id"] for d in done if not d.get("error")}
    done = [d for d in done if d["trial_id"] in have]
    for r in rows:
        for robot, v, p in cells:
            for seed in range(a.seeds):
                spec = AblationSpec(robot, v, p, seed, r, ROWS[r])
                if spec.trial_id() + "-px4" in have:
                    continue
                d = fly(spec, a.px4)
                done.append(d)
                out.parent.mkdir(parents=True, exist_ok=True)
                out.write_text(json.dumps({"seeds": a.seeds, "rows": done}, indent=1))
                ok = "error: " + d["error"] if d["error"] else f"{'ok' if d['success'] else 'FAIL'}/{'ok' if d['success_strict'] else 'FAIL'}"
                print(f"{r}: {robot} {v:g} m/s {p:+g} deg seed {seed}: {ok} ({d['wall_s']} s)", flush=True)
    print(table_markdown([d for d in done if not d.get("error")], cells, rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

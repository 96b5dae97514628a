"""The Section V-B collision matrix and Table IV on real PX4 SITL, beside the emulator's: `make px4-matrix`.

Every cell of arq_experiments.collision.PAPER_CONDITIONS for both robots is flown with the same seeds
and scored by the same code (collision.run_trial, autopilot "px4"); each trial boots its own PX4.
Results go to OUT/px4_matrix.json one trial at a time, so an interrupted run resumes where it stopped
(a cell's seeds already there are not flown again). The emulator's numbers for the same seeds come
from docs/figures/experiments/collision_matrix.json (the emulator is bit-reproducible; --emulated
re-flies them instead). --free-flight adds Table IV (step and circle) on PX4 for both robots.

    .venv/bin/python benchmarks/px4_matrix.py [--px4 DIR] [--trials 10] [--cells arq_2_0,quad_2_-45]
                                              [--route companion|direct] [--out docs/figures/px4]
                                              [--free-flight] [--report]

A 10-trial matrix is 140 PX4 trials: about 25 min on a quiet 2-core machine, 1-3 h on a loaded one.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from arq_contracts.errors import UserError  # noqa: E402
from arq_experiments.collision import PAPER_CONDITIONS, run_trial, trial_detail  # noqa: E402
from sim_bridge.px4sitl.process import Px4Error  # noqa: E402

EMULATED_MATRIX = REPO / "docs/figures/experiments/collision_matrix.json"


def cell_key(robot: str, speed: float, angle: float) -> str:
    return f"{robot}_{speed:g}_{angle:g}"


def all_cells() -> list[tuple[str, float, float]]:
    return [(r, v, a) for r in ("arq", "quad") for v, a in PAPER_CONDITIONS]


def _load(path: Path) -> dict:
    return json.loads(path.read_text()) if path.exists() else {}


def _save(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1, allow_nan=True))
    tmp.replace(path)


def matrix_file(out: Path, route: str) -> Path:
    return out / ("px4_matrix.json" if route == "direct" else f"px4_matrix_{route}.json")


def fly_matrix(out: Path, cells, trials: int, px4_dir: str | None, autopilot: str = "px4",
               route: str = "companion") -> dict:
    from sim_bridge.px4sitl.session import MocapRoute

    path = matrix_file(out, route) if autopilot == "px4" else out / "emulated_matrix.json"
    opts = {"mocap_route": MocapRoute(route)} if autopilot == "px4" else None
    data = _load(path)
    for robot, speed, angle in cells:
        key = cell_key(robot, speed, angle)
        cell = data.setdefault(key, {"robot": robot, "speed_m_s": speed, "angle_deg": angle, "trials_detail": []})
        done = {d["seed"] for d in cell["trials_detail"]}
        for seed in range(trials):
            if seed in done:
                continue
            t0 = time.monotonic()
            try:
                tr = run_trial(robot, speed, angle, seed, autopilot=autopilot, px4_dir=px4_dir, px4_options=opts)
            except Px4Error as exc:  # a stalled boot under heavy load: once more, and say so
                print(f"{key} seed {seed}: retrying once ({str(exc)[:160]})", flush=True)
                tr = run_trial(robot, speed, angle, seed, autopilot=autopilot, px4_dir=px4_dir, px4_options=opts)
            d = trial_detail(tr)
            d["wall_s"] = time.monotonic() - t0
            d["min_pitch_deg"], d["max_pitch_deg"] = tr.min_pitch_deg, tr.max_pitch_deg
            cell["trials_detail"].append(d)
            cell["trials_detail"].sort(key=lambda x: x["seed"])
            _save(path, data)
            print(f"{key} seed {seed}: paper-like {d['success']}, strict {d['success_strict']}, "
                  f"settle {d['settle_time_s']}, {d['failure_reason_strict'] or ''} ({d['wall_s']:.0f} s wall)",
                  flush=True)
    return data


def _stats(vals) -> str:
    v = np.asarray([x for x in vals if x is not None and math.isfinite(x)], dtype=float)
    if not len(v):
        return "-"
    return f"{v.mean():.2f} ± {v.std():.2f}" if len(v) > 1 else f"{v[0]:.2f}"


def _reasons(details, key: str) -> str:
    from collections import Counter

    c = Counter()
    for d in details:
        r = d.get(key)
        if r:
            for part in r.split("; "):
                c[part.split(" ")[0]] += 1
    return ", ".join(f"{k} x{n}" for k, n in sorted(c.items())) or "-"


def report(px4: dict, emulated: dict) -> str:
    """Markdown: one row per cell, the emulator and PX4 on the same seeds."""
    rows = ["| robot | speed | angle | seeds | paper-like emu / PX4 | strict emu / PX4 | settle [s] emu / PX4 "
            "| pitch range [deg] emu / PX4 | a_max [m/s^2] emu / PX4 | detection [ms] emu / PX4 "
            "| failed (PX4): paper-like; strict |",
            "|---|---|---|---|---|---|---|---|---|---|---|"]
    for robot, speed, angle in all_cells():
        key = cell_key(robot, speed, angle)
        if key not in px4 or not px4[key]["trials_detail"]:
            continue
        p = px4[key]["trials_detail"]
        seeds = [d["seed"] for d in p]
        e = [d for d in emulated.get(key, {}).get("trials_detail", []) if d["seed"] in seeds]

        def count(ds, k):
            return f"{sum(bool(d[k]) for d in ds)}/{len(ds)}"

        def prange(ds):
            lo = [d["pitch_range_deg"][0] for d in ds]
            hi = [d["pitch_range_deg"][1] for d in ds]
            return f"{min(lo):.0f} .. {max(hi):+.0f}" if ds else "-"

        def amax(ds):
            return f"{np.mean([d['a_max_m_s2'] for d in ds]):.0f}" if ds else "-"

        rows.append(
            f"| {robot.upper()} | {speed:g} | {angle:+g} | {min(seeds)}-{max(seeds)} | {count(e, 'success')} / "
            f"**{count(p, 'success')}** | {count(e, 'success_strict')} / **{count(p, 'success_strict')}** | "
            f"{_stats([d['settle_time_s'] for d in e])} / {_stats([d['settle_time_s'] for d in p])} | "
            f"{prange(e)} / {prange(p)} | {amax(e)} / {amax(p)} | "
            f"{_stats([d['detection_latency_ms'] for d in e])} / {_stats([d['detection_latency_ms'] for d in p])} | "
            f"{_reasons(p, 'failure_reason')}; {_reasons(p, 'failure_reason_strict')} |")
    return "\n".join(rows)


def free_flight(out: Path, px4_dir: str | None) -> dict:
    from arq_experiments.freeflight import circle_experiment, step_experiment

    path = out / "px4_table4.json"
    data = _load(path)
    for robot in ("arq", "quad"):
        for name, fn in (("step", step_experiment), ("circle", circle_experiment)):
            for ap in ("emulated", "px4"):
                key = f"{robot}_{name}_{ap}"
                if key in data:
                    continue
                r = fn(robot, 0, ap, px4_dir if ap == "px4" else None)
                r.pop("_trace", None)
                r.pop("_traces", None)
                data[key] = {k: v for k, v in r.items() if not k.startswith("_")}
                _save(path, data)
                print(f"{key}: {json.dumps(data[key])}", flush=True)
    return data


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--px4")
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--cells", help="comma-separated cell keys (robot_speed_angle), default all 14")
    ap.add_argument("--out", default=str(REPO / "docs/figures/px4"))
    ap.add_argument("--free-flight", action="store_true", help="also Table IV (step, circle) on PX4 and emulated")
    ap.add_argument("--report", action="store_true", help="only print the table from OUT/px4_matrix.json")
    ap.add_argument("--emulated", action="store_true", help="fly the emulator's trials too instead of reading them")
    ap.add_argument("--route", choices=["companion", "direct"], default="companion",
                    help="how the mocap reaches PX4 after boot (docs/px4.md); results go to px4_matrix[_ROUTE].json")
    a = ap.parse_args()
    out = Path(a.out)
    cells = all_cells()
    if a.cells:
        want = set(a.cells.split(","))
        cells = [c for c in cells if cell_key(*c) in want]
        if not cells:
            print(f"px4_matrix: no cell among {sorted(want)}", file=sys.stderr)
            return 2
    if not a.report:
        try:
            from sim_bridge.px4sitl.locate import locate_px4

            locate_px4(a.px4)
        except UserError as exc:
            print(f"px4_matrix: skipped: {exc}")
            return 0
        if a.emulated:
            fly_matrix(out, cells, a.trials, None, autopilot="emulated")
        fly_matrix(out, cells, a.trials, a.px4, route=a.route)
        if a.free_flight:
            free_flight(out, a.px4)
    emu_path = out / "emulated_matrix.json" if (out / "emulated_matrix.json").exists() else EMULATED_MATRIX
    print(report(_load(matrix_file(out, a.route)), _load(emu_path)))
    t4 = _load(out / "px4_table4.json")
    if t4:
        print(json.dumps(t4, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

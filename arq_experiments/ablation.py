"""The issue-10 ablation: which candidate cause of the paper-vs-simulation differences moves which Section
V-B cell, one switch at a time and all together (`make ablation`; the table is in docs/results.md).

Every switch is a field of the world, the robot or the autopilot configuration, and every value it
takes cites its source (the paper, a datasheet, a PX4 default or parameter range, a measurement). The
switches were written down with their values before the first ablation trial was flown; none is
adjusted to make a cell flip. A row is the emulator's default plus the row's switches, so "default" is
the emulator as it ships (its estimator is the IMU-propagated one since this ablation measured it closer
to PX4) and "estimator: mocap-held" is the emulator before.

    python -m arq_experiments.ablation run --out docs/figures/ablation [--seeds 3] [--workers 2]
        [--cells arq:2:-45,quad:3.5:0] [--rows default,mocap_estimator]
    python -m arq_experiments.ablation fidelity     # both estimators against the real-PX4 measurements

The unit of work is `run_ablation_trial(AblationSpec)`, flown by arq_experiments.grid.run_grid; rows go
to ablation.json as they finish (`--resume` keeps an interrupted run's trials and flies the rest).
"""
from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from arq_contracts.errors import UserError
from arq_contracts.types import GRAVITY_M_S2


def _payload_over_battery_thrust_N(robot: str) -> float:
    """Max thrust per motor [N] with Table I's maximum payload carried on top of the battery:
    (mass without battery + battery + payload) g / 4, from the simulator's own Table I numbers."""
    from sim_bridge.dynamics.params import BATTERY_KG, TABLE1_MASS_NO_BATTERY_KG, TABLE1_MAX_PAYLOAD_KG

    return (TABLE1_MASS_NO_BATTERY_KG[robot] + BATTERY_KG + TABLE1_MAX_PAYLOAD_KG[robot]) * GRAVITY_M_S2 / 4.0


@dataclass(frozen=True)
class Switch:
    """One candidate cause, at one value. family: the issue's grouping; source: where the value comes from."""

    key: str
    family: str
    label: str
    source: str
    estimator: str | None = None  # EstimatorKind value
    gyro_cutoff_hz: float | None = None
    friction: str | None = None  # collision.FRICTION_LAWS
    wall_mu: float | None = None
    #: RobotParams overrides, the same for both robots
    params: tuple[tuple[str, object], ...] = ()
    #: roll/pitch rate limit [deg/s] of the emulated PX4 (MC_ROLLRATE_MAX, MC_PITCHRATE_MAX)
    rate_max_deg_s: float | None = None
    #: max thrust per motor from "maximum payload" read as carried on top of the battery (per robot)
    payload_over_battery: bool = False
    #: the companion's state source (collision.run_trial's companion_state; None: the default, the autopilot's)
    companion_state: str | None = None
    #: with companion_state "mocap": where its velocity comes from ([estimation].mocap_velocity)
    companion_mocap_velocity: str = "stream"


SWITCHES: dict[str, Switch] = {s.key: s for s in (
    Switch("mocap_estimator", "estimator realism", "estimator: mocap-held (the emulator before)",
           "sensors.MocapEstimator: mocap at 200 Hz (Section V-A) held, rates from the gyro", estimator="mocap"),
    Switch("gyro_lpf", "estimator realism", "body rates low-passed at 40 Hz",
           "PX4 IMU_GYRO_CUTOFF default 40 Hz (second-order Butterworth)", gyro_cutoff_hz=40.0),
    Switch("eq14_friction", "contact law and cage", "wall friction along world z only (eq. 14)",
           "the paper's eq. (14): v_t = (v_c . e_Z) e_Z", friction="paper"),
    Switch("frictionless_wall", "contact law and cage", "wall mu 0 (cages slide freely)",
           "the frictionless limit of Table II's mu = 0.8 (a bound, no material data for carbon fibre on wood)",
           wall_mu=0.0),
    Switch("sticking_cages", "contact law and cage", "Coulomb regularization 1 mm/s (cages stick)",
           "a tenth of the model's 10 mm/s friction regularization: nearer the ideal Coulomb stick",
           params=(("friction_v_eps_m_s", 0.001),)),
    Switch("eq13_motor_height", "contact law and cage", "contact at eq. (13)'s point (motor height)",
           "the paper's eq. (13) p_c = p_j + ((r0 R e_j) . e_X) e_X, as a point",
           params=(("cage_contact_point", "eq13_motor_height"),)),
    Switch("eq13_arm_point", "contact law and cage", "eq. (13)'s depth, force at the ring point on the arm",
           "the paper's eq. (13) with eq. (12)/(16)'s contact power (force at c_j + r0 R e_j)",
           params=(("cage_contact_point", "eq13_arm_point"),)),
    Switch("rate_1800", "attitude authority and thrust margin", "roll/pitch rate limit 1800 deg/s",
           "PX4 MC_ROLLRATE_MAX / MC_PITCHRATE_MAX upper bound 1800 deg/s (parameter metadata; default 220)",
           rate_max_deg_s=1800.0),
    Switch("tw_payload_over_battery", "attitude authority and thrust margin",
           "T/W with the payload on top of the battery",
           "Table I's maximum payload read as carried in addition to the battery: f_max = (m + battery + "
           "payload) g / 4 (ARQ T/W 1.98, Quad 2.35; the default reading counts the battery in the payload)",
           payload_over_battery=True),
    Switch("companion_on_mocap", "estimator realism", "companion's controller on motion capture (p, v, yaw)",
           "the paper (Section IV: the controller \"reads estimated current states (p, v, psi)\"; Section V: \"the "
           "project relies on motion capture for state estimation\"): the 200 Hz mocap stream, 5 ms latency, fed "
           "to the companion's controller and recovery; tilt and rates from the autopilot",
           companion_state="mocap"),
    Switch("companion_on_mocap_diff", "estimator realism",
           "companion's controller on motion capture, velocity differenced from the poses",
           "as companion_on_mocap, but the velocity a Vicon pose stream gives (none: the companion differences the "
           "200 Hz poses, low-passed at 20 Hz; docs/companion.md) instead of the stream's own",
           companion_state="mocap", companion_mocap_velocity="difference"),
)}

#: Rows of the table: a label and the switches on top of the emulator's default.
TOGETHER = ("gyro_lpf", "eq14_friction", "eq13_motor_height", "rate_1800", "tw_payload_over_battery")
ROWS: dict[str, tuple[str, ...]] = {
    "mocap_estimator": ("mocap_estimator",),
    "default": (),
    **{k: (k,) for k in SWITCHES if k != "mocap_estimator"},
    "together": TOGETHER,
    "together_mocap": ("mocap_estimator", *TOGETHER),
    # leave one out: which of the switches that act only together does the combination need?
    **{f"together_but_{k}": tuple(x for x in TOGETHER if x != k) for k in TOGETHER},
    # the switches the leave-one-out rows found necessary for ARQ at 3.5 m/s, without the others
    "eq14_and_tw": ("eq14_friction", "tw_payload_over_battery"),
    "physics": ("eq14_friction", "eq13_motor_height", "tw_payload_over_battery"),
    "physics_on_mocap": ("eq14_friction", "eq13_motor_height", "tw_payload_over_battery", "companion_on_mocap"),
}
ROW_LABELS = {"default": "default (EKF2-like estimator)",
              "together": "all switches (eq. 14, eq. 13 motor height, 40 Hz, 1800 deg/s, T/W) on the default",
              "together_mocap": "all switches with the mocap-held estimator",
              **{f"together_but_{k}": f"all switches but: {SWITCHES[k].label}" for k in TOGETHER},
              "eq14_and_tw": "eq. 14's wall friction and T/W with the payload on top of the battery",
              "physics": "the three physics switches: eq. 14's friction, eq. 13's contact point, T/W",
              "physics_on_mocap": "the three physics switches, the companion on motion capture",
              **{k: SWITCHES[k].label for k in SWITCHES}}

#: Section V-B cells (robot, speed m/s, contact pitch deg) for the ablation. In docs/results.md's current matrix
#: four differ from the paper with one estimator or both: ARQ at -45 deg (0/10 with both), ARQ at 3.5 m/s (0/10
#: with the EKF2-like one), Quad at 3.5 m/s (10/10 with the mocap-held one; the paper 0/10) and Quad at -45 deg
#: (0/10 with the mocap-held one, 10/10 with the EKF2-like one; the paper "lower"). ARQ at -30 deg is 10/10 with
#: both, as in the paper: a cell that agrees, so a switch that breaks it shows.
CELLS = (("arq", 3.5, 0.0), ("arq", 2.0, -45.0), ("arq", 2.0, -30.0), ("quad", 3.5, 0.0), ("quad", 2.0, -45.0))


def switch_config(robot: str, keys: Sequence[str]) -> dict:
    """collision.run_trial's keyword arguments for the switches `keys` on `robot` (UserError on a bad key,
    or on two switches that set the same thing)."""
    from sim_bridge.autopilot import AutopilotConfig
    from sim_bridge.autopilot.attitude import AttitudeGains
    from sim_bridge.autopilot.estimator import EstimatorConfig, EstimatorKind

    kw: dict = {}
    params: dict = {}
    est_kind, cutoff, rate = None, None, None
    for k in keys:
        s = SWITCHES.get(k)
        if s is None:
            raise UserError(f"unknown ablation switch {k!r} (known: {', '.join(SWITCHES)})")
        for name, value in s.params:
            if name in params:
                raise UserError(f"ablation switches {keys} set {name} twice")
            params[name] = value
        if s.payload_over_battery:
            params["max_thrust_per_motor_N"] = _payload_over_battery_thrust_N(robot)
        if s.friction is not None:
            kw["friction"] = s.friction
        if s.wall_mu is not None:
            kw["wall_mu"] = s.wall_mu
        if s.companion_state is not None:
            if "companion_state" in kw:
                raise UserError(f"ablation switches {keys} set the companion's state source twice")
            kw["companion_state"] = s.companion_state
            kw["companion_mocap_velocity"] = s.companion_mocap_velocity
        est_kind = s.estimator or est_kind
        cutoff = s.gyro_cutoff_hz or cutoff
        rate = s.rate_max_deg_s or rate
    if est_kind is not None or cutoff is not None:
        base = EstimatorConfig()
        kw["estimator"] = EstimatorConfig(kind=EstimatorKind(est_kind) if est_kind else base.kind, ekf=base.ekf,
                                          gyro_cutoff_hz=cutoff)
    if rate is not None:
        g = AttitudeGains()
        kw["autopilot"] = AutopilotConfig(attitude=AttitudeGains(
            p_rad_s_per_rad=g.p_rad_s_per_rad, yaw_weight=g.yaw_weight,
            rate_max_rad_s=(math.radians(rate), math.radians(rate), g.rate_max_rad_s[2])))
    if params:
        kw["params"] = params
    return kw


@dataclass(frozen=True)
class AblationSpec:
    """One ablation trial: a cell, a seed and a row of ROWS (picklable; grid.run_grid's unit of work)."""

    robot: str
    speed_m_s: float
    pitch_deg: float
    seed: int
    row: str
    switches: tuple[str, ...] = field(default=())

    def coords(self) -> dict:
        return {"robot": self.robot, "speed_m_s": self.speed_m_s, "pitch_deg": self.pitch_deg, "row": self.row,
                "switches": list(self.switches)}

    def trial_id(self) -> str:
        import hashlib

        text = json.dumps({**self.coords(), "seed": self.seed}, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def run_ablation_trial(spec: AblationSpec) -> dict:
    """Fly and score one ablation trial: its trials_detail row (collision.trial_detail) + coordinates."""
    from arq_experiments.collision import run_trial, trial_detail

    t0 = time.perf_counter()
    trial = run_trial(spec.robot, spec.speed_m_s, spec.pitch_deg, spec.seed, **switch_config(spec.robot, spec.switches))
    row = {**spec.coords(), **trial_detail(trial), "trial_id": spec.trial_id(), "wall_s": time.perf_counter() - t0,
           "error": None}
    return row


def specs_for(cells: Sequence[tuple[str, float, float]], rows: Sequence[str], seeds: int,
              seed0: int = 0) -> list[AblationSpec]:
    """Every (cell, row, seed), validated before any is flown."""
    from arq_experiments.grid import SEEDS_MAX

    if not (isinstance(seeds, int) and 1 <= seeds <= SEEDS_MAX):
        raise UserError(f"--seeds must be an integer in [1, {SEEDS_MAX}], got {seeds!r}")
    out = []
    for row in rows:
        if row not in ROWS:
            raise UserError(f"unknown ablation row {row!r} (known: {', '.join(ROWS)})")
        for robot, v, p in cells:
            switch_config(robot, ROWS[row])  # bad combinations fail here
            out += [AblationSpec(robot, float(v), float(p), seed0 + k, row, ROWS[row]) for k in range(seeds)]
    return out


def summarize(rows: Sequence[dict]) -> dict:
    """{(row, robot, speed, pitch): {"n", "paper_like", "strict", "failures": {reason: count}, "settle_s": [...],
    "pitch_range_deg": [lo, hi]}} over rows without error."""
    out: dict = {}
    for r in rows:
        if r.get("error"):
            continue
        k = (r["row"], r["robot"], r["speed_m_s"], r["pitch_deg"])
        d = out.setdefault(k, {"n": 0, "paper_like": 0, "strict": 0, "failures": {}, "hover_s": [],
                               "pitch_lo": math.inf, "pitch_hi": -math.inf})
        d["n"] += 1
        d["paper_like"] += bool(r["success"])
        d["strict"] += bool(r["success_strict"])
        for c, ok in r["criteria"].items():
            if not ok and c.startswith("P"):
                d["failures"][c[:2]] = d["failures"].get(c[:2], 0) + 1
        if r.get("hover_time_s") is not None:
            d["hover_s"].append(r["hover_time_s"])
        lo, hi = r["pitch_range_deg"]
        if lo is not None:
            d["pitch_lo"], d["pitch_hi"] = min(d["pitch_lo"], lo), max(d["pitch_hi"], hi)
    return out


#: The paper's result in those cells (Section V-B: ARQ "100 %"; Quad fails all at 3.5 m/s, "drops" at -45 deg)
PAPER = {("arq", 2.0, -45.0): "10/10", ("quad", 3.5, 0.0): "0/10", ("quad", 2.0, -45.0): "lower",
         ("arq", 3.5, 0.0): "10/10", ("arq", 2.0, -30.0): "10/10"}


def table_markdown(rows: Sequence[dict], cells: Sequence[tuple[str, float, float]], row_order: Sequence[str]) -> str:
    """The ablation table: one line per row, per cell "paper-like / strict of n (failed criteria)"."""
    s = summarize(rows)
    head = "| row | switches | " + " | ".join(f"{r.upper()} {v:g} m/s {p:+g} deg (paper {PAPER.get((r, v, p), '?')})"
                                              for r, v, p in cells) + " |"
    lines = [head, "|" + "---|" * (2 + len(cells))]
    for row in row_order:
        cellstr = []
        for r, v, p in cells:
            d = s.get((row, r, float(v), float(p)))
            if d is None:
                cellstr.append("-")
                continue
            fails = ", ".join(f"{c} x{n}" for c, n in sorted(d["failures"].items()))
            hov = f"; hover {min(d['hover_s']):.1f}-{max(d['hover_s']):.1f} s" if d["hover_s"] else ""
            cellstr.append(f"**{d['paper_like']}/{d['n']}** ({d['strict']}/{d['n']} strict){hov}"
                           f"; pitch {d['pitch_lo']:+.0f}..{d['pitch_hi']:+.0f}" + (f"; {fails}" if fails else ""))
        lines.append(f"| {ROW_LABELS.get(row, row)} | {', '.join(ROWS[row]) or '-'} | " + " | ".join(cellstr) + " |")
    return "\n".join(lines)


def ablation(out_dir: str, cells: Sequence[tuple[str, float, float]] = CELLS, rows: Sequence[str] = tuple(ROWS),
             seeds: int = 3, workers: int = 2, resume: bool = False) -> dict:
    """Fly every (row, cell, seed); write ablation.json (incrementally) and ablation.md into out_dir.

    resume: keep the error-free trials of an earlier ablation.json in out_dir (same trial_id) and fly the rest."""
    from arq_experiments.grid import run_grid

    all_specs = specs_for(cells, rows, seeds)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    kept: dict[str, dict] = {}
    if resume and (out / "ablation.json").is_file():
        try:
            earlier = json.loads((out / "ablation.json").read_text())["rows"]
        except (ValueError, KeyError) as exc:
            raise UserError(f"--resume: {out / 'ablation.json'} is not an ablation result ({exc})") from None
        wanted = {s.trial_id() for s in all_specs}
        kept = {r["trial_id"]: r for r in earlier if not r.get("error") and r.get("trial_id") in wanted}
    specs = [s for s in all_specs if s.trial_id() not in kept]
    done: list[dict] = list(kept.values())
    t0 = time.perf_counter()

    def progress(row: dict) -> None:
        done.append(row)
        ok = "error: " + row["error"] if row.get("error") else \
            f"{'ok' if row['success'] else 'FAIL'}/{'ok' if row['success_strict'] else 'FAIL'}"
        print(f"[{len(done)}/{len(all_specs)}] {row['row']}: {row['robot']} {row['speed_m_s']:g} m/s "
              f"{row['pitch_deg']:+g} deg seed {row['seed']}: {ok} ({time.perf_counter() - t0:.0f} s)", flush=True)
        (out / "ablation.json").write_text(json.dumps({"seeds": seeds, "cells": [list(c) for c in cells],
                                                       "rows_order": list(rows), "rows": done}, indent=1))

    flown = {r["trial_id"]: r for r in run_grid(specs, workers=workers, on_row=progress, unit=run_ablation_trial)}
    results = [kept.get(s.trial_id()) or flown[s.trial_id()] for s in all_specs]
    md = table_markdown(results, cells, rows)
    (out / "ablation.md").write_text(md + "\n")
    summary = {"seeds": seeds, "cells": [list(c) for c in cells], "rows_order": list(rows), "rows": results,
               "wall_s": time.perf_counter() - t0, "workers": workers}
    (out / "ablation.json").write_text(json.dumps(summary, indent=1))
    summary["table"] = md
    return summary


# ---- the estimator measured against real PX4 ------------------------------------------------------

#: Real PX4 SITL (main of 2026-03-02) with our physics, lockstep, the same companion and trials: docs/px4.md
#: section 6 (hover, step), and its collision rows (ARQ seeds 0-4, Quad seeds 0-2 at 2 m/s, 0 deg).
PX4_MEASURED = {
    "hover_max_m": 0.003, "hover_mean_m": 0.001, "hover_tilt_deg": 0.3,
    "step_rise_s": {"z": 0.71, "x": 0.48, "y": 0.48}, "step_mse_m": {"z": 0.077, "x": 0.086, "y": 0.086},
    "arq": {"seeds": 5, "paper_like": 5, "strict": 4, "settle_s": (2.65, 3.20), "pitch_deg": (-37.0, 53.0)},
    "quad": {"seeds": 3, "paper_like": 3, "strict": 0, "settle_s": (3.1, 3.3), "pitch_deg": (-44.0, 59.0)},
}


def _hover(kind: str) -> dict:
    """The companion's hover mission (10 s hold) on the floor-only world: height error truth - setpoint."""
    import numpy as np

    from arq_experiments.freeflight import _floor_only
    from arq_experiments.runner import LockstepRun
    from companion.config import default_config
    from sim_bridge.autopilot.estimator import EstimatorConfig, EstimatorKind

    run = LockstepRun("arq", "hover", default_config("arq", mission={"hover_s": 10.0}), seed=0, walls=_floor_only(),
                      estimator=EstimatorConfig(kind=EstimatorKind(kind)))
    tr = run.run(60.0).trace
    m = np.isin(tr["phase"], ("mission", "hover_post"))
    e = tr["pos"][m, 2] - tr["ref_pos"][m, 2]
    return {"hover_max_m": float(np.nanmax(np.abs(e))), "hover_mean_m": float(np.nanmean(np.abs(e))),
            "hover_tilt_deg": float(np.max(tr["tilt_deg"][m]))}


def fidelity(out_dir: str, workers: int = 2) -> dict:
    """Both estimators against PX4_MEASURED: hover hold, the Table IV step (ARQ), and the 2 m/s, 0 deg collision
    (ARQ seeds 0-4, Quad seeds 0-2) -- the measurement that decided the emulator's default estimator."""
    from arq_experiments.freeflight import step_experiment
    from arq_experiments.grid import run_grid
    from sim_bridge.autopilot.estimator import EstimatorConfig, EstimatorKind

    out = {"px4": PX4_MEASURED}
    specs = [AblationSpec(robot, 2.0, 0.0, seed, row, ROWS[row])
             for row in ("mocap_estimator", "default") for robot in ("arq", "quad")
             for seed in range(PX4_MEASURED[robot]["seeds"])]
    rows = run_grid(specs, workers=workers, unit=run_ablation_trial)
    for kind, row in (("mocap", "mocap_estimator"), ("ekf", "default")):
        step = step_experiment("arq", world_kw={"estimator": EstimatorConfig(kind=EstimatorKind(kind))})
        d = {**_hover(kind), "step_rise_s": step["rise_time_s"], "step_mse_m": step["mse_m"]}
        for robot in ("arq", "quad"):
            rs = [r for r in rows if r["row"] == row and r["robot"] == robot and not r.get("error")]
            settle = [r["settle_time_s"] for r in rs if r["settle_time_s"] is not None]
            d[robot] = {"seeds": len(rs), "paper_like": sum(r["success"] for r in rs),
                        "strict": sum(r["success_strict"] for r in rs),
                        "settle_s": (min(settle), max(settle)) if settle else None,
                        "pitch_deg": (min(r["pitch_range_deg"][0] for r in rs), max(r["pitch_range_deg"][1] for r in rs))}
        out[kind] = d
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    (Path(out_dir) / "fidelity.json").write_text(json.dumps(out, indent=1))
    out["table"] = fidelity_markdown(out)
    (Path(out_dir) / "fidelity.md").write_text(out["table"] + "\n")
    return out


def fidelity_markdown(f: dict) -> str:
    def col(d: dict) -> list[str]:
        r, m = d["step_rise_s"], d["step_mse_m"]
        cells = [f"{d['hover_max_m']:.3f} / {d['hover_mean_m']:.3f} m, tilt <= {d['hover_tilt_deg']:.1f} deg",
                 f"{r['z']:.2f} / {r['x']:.2f} / {r['y']:.2f} s", f"{m['z']:.3f} / {m['x']:.3f} / {m['y']:.3f}"]
        for robot in ("arq", "quad"):
            c = d[robot]
            st = f"{c['settle_s'][0]:.2f}-{c['settle_s'][1]:.2f} s" if c["settle_s"] else "-"
            cells.append(f"{c['paper_like']}/{c['seeds']} paper-like, {c['strict']}/{c['seeds']} strict; settle {st}; "
                         f"pitch {c['pitch_deg'][0]:+.0f}..{c['pitch_deg'][1]:+.0f} deg")
        return cells

    names = ["hover height error max / mean (ARQ)", "step rise z / x / y (ARQ)", "step MSE z / x / y [m^2] (ARQ)",
             "ARQ 2 m/s, 0 deg (seeds 0-4)", "Quad 2 m/s, 0 deg (seeds 0-2)"]
    cols = [col(f["px4"]), col(f["mocap"]), col(f["ekf"])]
    lines = ["| | real PX4 SITL | emulator, mocap-held estimator | emulator, EKF2-like estimator |", "|---|---|---|---|"]
    lines += [f"| {n} | {a} | {b} | {c} |" for n, a, b, c in zip(names, *cols)]
    return "\n".join(lines)


def ekf2_after_impact(ulog: str, window_s: float = 1.5) -> dict:
    """What real EKF2 did around the first wall contact of a PX4 collision trial, from its ULog: the contact
    (the largest one-sample drop of the true v_x), the largest |estimated - true| velocity and position
    error after it, the times (after the contact) of EKF2's velocity and position resets, the filter's
    delayed-horizon lag, and how long the mocap velocity was rejected by its gate.

    The run folder must be kept: collision.run_trial(..., autopilot="px4") through
    px4_lockstep.open_px4_run(..., run_dir=DIR)."""
    import numpy as np

    from sim_bridge.px4sitl.ulog import read_topic

    gt = read_topic(ulog, "vehicle_local_position_groundtruth", ("x", "vx"))
    lp = read_topic(ulog, "vehicle_local_position", ("x", "vx", "vxy_reset_counter", "xy_reset_counter"))
    ev = read_topic(ulog, "estimator_aid_src_ev_vel", ("innovation_rejected",))
    st = read_topic(ulog, "estimator_states", ("timestamp_sample",))
    tc = float(gt["t_s"][1:][np.argmax(-np.diff(gt["vx"]))])
    t = lp["t_s"]
    sel = (t >= tc) & (t <= tc + window_s)
    ev_err = np.abs(lp["vx"][sel] - np.interp(t[sel], gt["t_s"], gt["vx"]))
    x_err = np.abs(lp["x"][sel] - np.interp(t[sel], gt["t_s"], gt["x"]))

    def resets(key: str) -> list[float]:
        c = lp[key]
        return [float(t[i + 1] - tc) for i in np.flatnonzero(np.diff(c)) if t[i + 1] > tc]

    te = ev["t_s"]
    rej = (te >= tc) & (te <= tc + window_s) & (ev["innovation_rejected"] != 0)
    return {"contact_t_s": tc, "max_vel_error_m_s": float(ev_err.max()), "max_pos_error_m": float(x_err.max()),
            "vel_resets_after_s": resets("vxy_reset_counter"), "pos_resets_after_s": resets("xy_reset_counter"),
            "horizon_s": float(np.median(st["t_s"] - st["timestamp_sample"] * 1e-6)),
            "ev_vel_rejected_s": float(te[rej].max() - te[rej].min()) if rej.any() else 0.0}


def _cells(text: str) -> list[tuple[str, float, float]]:
    out = []
    for item in text.split(","):
        try:
            robot, v, p = item.split(":")
            out.append((robot.strip(), float(v), float(p)))
        except ValueError:
            raise argparse.ArgumentTypeError(f"cells are robot:speed:pitch, comma-separated, got {item!r}") from None
    return out


def cli(args: argparse.Namespace) -> int:
    from arq_experiments.limits import COLLISION_ANGLE_DEG, COLLISION_SPEED_M_S

    for robot, v, p in args.cells:
        if robot not in ("arq", "quad"):
            raise UserError(f"--cells: robot must be arq or quad, got {robot!r}")
        if not (COLLISION_SPEED_M_S[0] <= v <= COLLISION_SPEED_M_S[1] and COLLISION_ANGLE_DEG[0] <= p <= COLLISION_ANGLE_DEG[1]):
            raise UserError(f"--cells: {robot}:{v:g}:{p:g} is outside the collision experiment's speed/pitch range")
    s = ablation(args.out, args.cells, args.rows, args.seeds, args.workers, args.resume)
    errors = sum(1 for r in s["rows"] if r.get("error"))
    print(s["table"])
    print(f"{len(s['rows'])} trials in {s['wall_s']:.0f} s with {args.workers} worker(s), {errors} errors")
    return 1 if errors else 0


def cli_fidelity(args: argparse.Namespace) -> int:
    print(fidelity(args.out, args.workers)["table"])
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    from arq_contracts.cli import add_handler, run_cli

    p = argparse.ArgumentParser(prog="python -m arq_experiments.ablation", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    r = sub.add_parser("run", help="the ablation table (make ablation)")
    r.add_argument("--out", default="docs/figures/ablation", metavar="DIR")
    r.add_argument("--cells", type=_cells, default=list(CELLS), help="robot:speed:pitch,... (default: the differing cells)")
    r.add_argument("--rows", type=lambda t: [x.strip() for x in t.split(",") if x.strip()], default=list(ROWS),
                   help=f"comma-separated rows (default: all: {', '.join(ROWS)})")
    r.add_argument("--seeds", type=int, default=3)
    r.add_argument("--workers", type=int, default=2)
    r.add_argument("--resume", action="store_true", help="keep the trials of an earlier ablation.json in --out")
    add_handler(r, "arq_experiments.ablation:cli")
    f = sub.add_parser("fidelity", help="both estimators against the real-PX4 measurements (make estimator-fidelity)")
    f.add_argument("--out", default="docs/figures/ablation", metavar="DIR")
    f.add_argument("--workers", type=int, default=2)
    add_handler(f, "arq_experiments.ablation:cli_fidelity")
    return run_cli(p, argv)


if __name__ == "__main__":
    raise SystemExit(main())

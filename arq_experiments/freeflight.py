"""Free-flight tests of Section V-C in lockstep: step response and planar circle tracking (Table IV).

Both fly the real companion (CompanionCore + OffboardSession over MAVLink bytes) against the
emulated PX4 and the robot's dynamics, with the paper's references:
- step: hover at [0,0,1], then setpoints [0,0,2], [1,0,2], [1,1,2] at 5 s intervals; per axis the
  rise time is 10 % -> 90 % of the value attained at the end of that axis' interval, and the MSE is
  the mean of (p - p_setpoint)^2 over that axis' 5 s interval [m^2] (our reading of Table IV's "MSE
  [m]": over the whole 15 s the numbers would be three times smaller than the paper's).
- circle: radius 1 m, periods 2 pi s (slow) and pi s (fast), two laps each, from the hover point;
  MSE of px, py [m^2] and vx, vy [m^2/s^2] against the reference over the laps, in units of 1e-3
  as Table IV. The reference starts at the circle's speed at once, as in the paper.
No walls (floor only). Honest numbers: nothing here is tuned to the paper's values.
"""
from __future__ import annotations

import logging
import math
import time
from typing import TYPE_CHECKING

import numpy as np

from companion.config import default_config
from arq_experiments.runner import LockstepRun

if TYPE_CHECKING:
    import argparse

log = logging.getLogger(__name__)

PAPER_STEP = {  # Table IV
    "quad": {"rise_time_s": {"x": 0.649, "y": 0.662, "z": 0.625}, "mse_m": {"x": 0.090, "y": 0.094, "z": 0.059}},
    "arq": {"rise_time_s": {"x": 0.760, "y": 0.782, "z": 0.627}, "mse_m": {"x": 0.098, "y": 0.107, "z": 0.064}},
}
PAPER_CIRCLE = {  # Table IV, x 1e-3
    "quad": {"slow": {"px": 0.88, "py": 3.80, "vx": 1.20, "vy": 23.90}, "fast": {"px": 9.70, "py": 13.80, "vx": 46.10, "vy": 100.80}},
    "arq": {"slow": {"px": 1.10, "py": 6.10, "vx": 1.80, "vy": 23.70}, "fast": {"px": 15.90, "py": 17.00, "vx": 74.50, "vy": 99.50}},
}


def rise_time_s(t: np.ndarray, y: np.ndarray, y0: float, t_step: float) -> float:
    """10 % -> 90 % rise time of y after a step at t_step, relative to the attained final value."""
    y_end = float(y[-1])
    span = y_end - y0
    if abs(span) < 1e-6:
        return float("nan")
    frac = (y - y0) / span
    after = t >= t_step
    tt, ff = t[after], frac[after]
    i10 = int(np.argmax(ff >= 0.1))
    i90 = int(np.argmax(ff >= 0.9))
    if ff[i10] < 0.1 or ff[i90] < 0.9:
        return float("nan")
    return float(tt[i90] - tt[i10])


def _fly(robot: str, mission: str, seed: int, t_max_s: float, autopilot: str = "emulated",
         px4_dir: str | None = None, world_kw: dict | None = None, px4_log: str | None = None, **mission_over):
    """world_kw: the emulated world's options (sensitivity studies, e.g. estimator=...); px4_log: with
    autopilot "px4", keep PX4's run folder below it (collision.px4_log_dir; None: a temporary one)."""
    from arq_experiments.collision import px4_log_dir

    if autopilot == "px4":
        from sim_bridge.px4sitl.locate import locate_px4

        locate_px4(px4_dir)  # a wrong PX4 folder: one line, before --px4-log's folder is created
    px4_log = px4_log_dir(px4_log, autopilot)
    cfg = default_config(robot, mission={"hover_s": 3.0, **mission_over})

    def stop(r) -> bool:
        return r.core.m.stage in ("hover_post", "land", "landing", "done")

    t0 = time.monotonic()
    if autopilot == "px4":  # real PX4 SITL in lockstep with the same world (docs/px4.md)
        from arq_experiments.px4_lockstep import open_px4_run

        with open_px4_run(robot, mission, cfg, seed=seed, walls=_floor_only(), px4_dir=px4_dir,
                          run_dir=px4_log) as run:
            res = run.run(t_max_s, stop=stop)
    else:
        run = LockstepRun(robot, mission, cfg, seed=seed, walls=_floor_only(), **(world_kw or {}))
        res = run.run(t_max_s, stop=stop)
    failure = f", companion failure: {run.core.failure}" if run.core.failure else ""
    log.info("%s 1/1: %s seed %d: flown to stage %s%s, %.1f s simulated, %.1f s", mission, robot, seed,
             run.core.m.stage.value, failure, run.ls.t_s, time.monotonic() - t0)
    return run, res


def _floor_only():
    from sim_bridge.dynamics import floor

    return [floor()]


def step_experiment(robot: str, seed: int = 0, autopilot: str = "emulated", px4_dir: str | None = None,
                    world_kw: dict | None = None, px4_log: str | None = None) -> dict:
    """Table IV step response for one robot. Returns the JSON of docs/architecture.md s.6 plus traces.
    world_kw: options of the emulated world (e.g. estimator=EstimatorConfig(...)); px4_log: _fly's."""
    run, res = _fly(robot, "step", seed, 60.0, autopilot, px4_dir, world_kw, px4_log)
    tr = res.trace
    core = run.core
    t = tr["t_s"]
    ph = tr["phase"]
    start = float(t[np.argmax(ph == "mission")])
    interval = core.cfg.mission.step_interval_s
    o = core.m.origin_nwu_m
    pos = tr["pos"]
    out = {"rise_time_s": {}, "mse_m": {}, "autopilot": autopilot}
    # axis z steps first (1 -> 2 m), then x (0 -> 1), then y (0 -> 1)
    for k, (axis, i, y0, y1) in enumerate((("z", 2, o[2] + 1.0, o[2] + 2.0), ("x", 0, o[0], o[0] + 1.0),
                                            ("y", 1, o[1], o[1] + 1.0))):
        t0 = start + k * interval
        sel = (t >= t0) & (t < t0 + interval)
        out["rise_time_s"][axis] = rise_time_s(t[sel], pos[sel, i], y0, t0)
        out["mse_m"][axis] = float(np.mean((pos[sel, i] - y1) ** 2))
    out["_trace"] = {"t_s": t - start, "pos": pos - o, "ref": tr["ref_pos"] - o,
                     "t_est_s": tr["t_autopilot_s"] - start, "est": tr["est_pos"] - o}
    return out


def circle_experiment(robot: str, seed: int = 0, autopilot: str = "emulated", px4_dir: str | None = None,
                      world_kw: dict | None = None, px4_log: str | None = None) -> dict:
    """Table IV planar circles for one robot (MSE x 1e-3)."""
    run, res = _fly(robot, "circle", seed, 80.0, autopilot, px4_dir, world_kw, px4_log)
    tr = res.trace
    t, ph = tr["t_s"], tr["phase"]
    cfg = run.core.cfg.mission
    start = float(t[np.argmax(ph == "mission")])
    out = {"mse": {}, "autopilot": autopilot}
    traces = {}
    t0 = start
    r = cfg.circle_radius_m
    o = run.core.m.origin_nwu_m
    centre = o + np.array([0.0, 0.0, cfg.takeoff_alt_m]) - np.array([r, 0.0, 0.0])
    for name, period in zip(("slow", "fast"), cfg.circle_periods_s):
        dur = cfg.circle_laps * period
        sel = (t >= t0) & (t < t0 + dur)
        w = 2 * math.pi / period
        ph_ = w * (t[sel] - t0)
        ref_p = centre[:2] + r * np.column_stack([np.cos(ph_), np.sin(ph_)])
        ref_v = r * w * np.column_stack([-np.sin(ph_), np.cos(ph_)])
        p = tr["pos"][sel, :2]
        v = tr["vel"][sel, :2]
        e_p = np.mean((p - ref_p) ** 2, axis=0) * 1e3
        e_v = np.mean((v - ref_v) ** 2, axis=0) * 1e3
        out["mse"][name] = {"px": float(e_p[0]), "py": float(e_p[1]), "vx": float(e_v[0]), "vy": float(e_v[1])}
        traces[name] = {"t_s": t[sel] - t0, "pos": p - centre[:2], "ref": ref_p - centre[:2],
                        "est": tr["est_pos"][sel, :2] - centre[:2], "period_s": period}
        t0 += dur + cfg.hover_s
    out["_trace"] = traces
    return out


def _public(d: dict) -> dict:
    return {k: v for k, v in d.items() if not k.startswith("_")}


def _plot_step(robot: str, res: dict, plots: str) -> str:
    """Table IV's step response: per axis truth, the companion's estimate (at its autopilot time) and
    reference; the title gives the rise times and MSEs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from pathlib import Path

    from arq_experiments import figures as F

    tr = res["_trace"]
    fig, ax = plt.subplots(3, 1, sharex=True, figsize=(9, 7), layout="constrained")
    for i, name in enumerate("xyz"):
        ax[i].plot(tr["t_s"], tr["ref"][:, i], label=F.REFERENCE, **F.REFERENCE_STYLE)
        ax[i].plot(tr["t_s"], tr["pos"][:, i], label=F.TRUTH, **F.TRUTH_STYLE)
        ax[i].plot(tr["t_est_s"], tr["est"][:, i], label=F.ESTIMATE, **F.ESTIMATE_STYLE)
        ax[i].set_ylabel(f"p_{name} [m] (NWU, from the start)")
        ax[i].set_title(f"{name}: rise time {res['rise_time_s'][name]:.3f} s, MSE {res['mse_m'][name]:.3f} m^2",
                        fontsize=9, loc="right")
        ax[i].grid(alpha=0.3)
    ax[0].legend(loc="upper left", fontsize=8)
    ax[-1].set_xlabel("t - start of the steps [s] (simulation time)")
    fig.suptitle(f"{robot.upper()}: step response of Table IV (lockstep, {res.get('autopilot', 'emulated')} PX4); "
                 "rise time 10-90 %, MSE over each axis' 5 s")
    Path(plots).mkdir(parents=True, exist_ok=True)
    path = str(Path(plots) / f"step_{robot}.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _plot_circle(robot: str, res: dict, plots: str) -> str:
    """Table IV's circles, seen from above: truth, the companion's estimate and reference; the titles
    give the MSEs (x 1e-3)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from pathlib import Path

    from arq_experiments import figures as F

    fig, ax = plt.subplots(1, 2, figsize=(11, 5.5), layout="constrained")
    for a, (name, tr) in zip(ax, res["_trace"].items()):
        a.plot(tr["ref"][:, 0], tr["ref"][:, 1], label=F.REFERENCE, **{**F.REFERENCE_STYLE, "lw": 4, "alpha": 0.5})
        a.plot(tr["pos"][:, 0], tr["pos"][:, 1], label=F.TRUTH, **F.TRUTH_STYLE)
        a.plot(tr["est"][:, 0], tr["est"][:, 1], label=F.ESTIMATE, **F.ESTIMATE_STYLE)
        a.set_aspect("equal")
        m = res["mse"][name]
        period = f", period {tr['period_s']:.2f} s" if "period_s" in tr else ""
        a.set_title(f"{name}{period}\nMSE x 1e-3: px {m['px']:.2f}, py {m['py']:.2f} m^2; "
                    f"vx {m['vx']:.2f}, vy {m['vy']:.2f} m^2/s^2", fontsize=9)
        a.set_xlabel("x [m] (NWU, from the circle's centre)")
        a.set_ylabel("y [m] (west)")
        a.grid(alpha=0.3)
    ax[0].legend(loc="center", fontsize=8)
    fig.suptitle(f"{robot.upper()}: circles of Table IV, radius 1 m, two laps each (lockstep, "
                 f"{res.get('autopilot', 'emulated')} PX4)")
    Path(plots).mkdir(parents=True, exist_ok=True)
    path = str(Path(plots) / f"circle_{robot}.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _estimator_kw(args) -> dict:
    from arq_experiments.collision import estimator_option

    return estimator_option(getattr(args, "estimator", None), getattr(args, "autopilot", "emulated"))


def cli_step(args: argparse.Namespace) -> int:
    from arq_contracts.cli import print_json
    from arq_contracts.cli_checks import ensure_out_dir

    if args.plots:
        ensure_out_dir(args.plots, "--plots")  # before the flight, not after it
    res = step_experiment(args.robot, args.seed, getattr(args, "autopilot", "emulated"), getattr(args, "px4", None),
                          _estimator_kw(args), getattr(args, "px4_log", None))
    if args.plots:
        _plot_step(args.robot, res, args.plots)
    pub = _public(res)
    if args.json:
        print_json(pub)
    else:
        paper = PAPER_STEP[args.robot]
        print(f"step response, {args.robot} (lockstep)      sim     paper (Table IV, pre-col)")
        for key, label in (("rise_time_s", "rise time [s]"), ("mse_m", "MSE [m^2]")):
            for axis in "xyz":
                print(f"  {label:14s} {axis}  {pub[key][axis]:8.3f}  {paper[key][axis]:8.3f}")
    return 0


def cli_circle(args: argparse.Namespace) -> int:
    from arq_contracts.cli import print_json
    from arq_contracts.cli_checks import ensure_out_dir

    if args.plots:
        ensure_out_dir(args.plots, "--plots")  # before the flight, not after it
    res = circle_experiment(args.robot, args.seed, getattr(args, "autopilot", "emulated"), getattr(args, "px4", None),
                            _estimator_kw(args), getattr(args, "px4_log", None))
    if args.plots:
        _plot_circle(args.robot, res, args.plots)
    pub = _public(res)
    if args.json:
        print_json(pub)
    else:
        paper = PAPER_CIRCLE[args.robot]
        print(f"circle tracking, {args.robot} (lockstep), MSE x 1e-3: sim (paper)")
        for name in ("slow", "fast"):
            print(f"  {name:5s} " + "  ".join(f"{k} {pub['mse'][name][k]:7.2f} ({paper[name][k]:6.2f})"
                                          for k in ("px", "py", "vx", "vy")))
    return 0

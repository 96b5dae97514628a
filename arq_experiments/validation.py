"""Section V-A as commands: slider impacts (Table III, Fig. 6-7), c_a calibration, Fig. 8 sweep.

The slider test: motors off, the robot constrained to x by a bar that also carries its weight
(gravity 0 in the *_SLIDER params), head-on (two cages touch) at 1.85 m/s into a wall at D = 1.0 m.
Head-on symmetry keeps the free 3-D model on the x axis, so no constraint force is needed.

Only c_a is identified, per surface, from the rigid robot's physical COR (calibrate_c_a);
everything else is predicted.

Metric definitions (docs/model.md):
- cor: |v_after| / |v_before| of the centre of mass, after the last separation (constant then);
- a_max_m_s2: peak |acceleration| of the main body during the impact;
- deformation_mm: peak travel of the main body past its position at first touch (for Quad the
  cage penetration; for ARQ cage penetration plus arm compression);
- contact_time_s: first touch to last separation.
"""
from __future__ import annotations

import argparse
import os
from dataclasses import dataclass, field
from collections.abc import Iterable

import numpy as np
from scipy.optimize import brentq

from arq_contracts.cli import print_json
from arq_contracts.cli_checks import ensure_out_dir
from arq_experiments.limits import SWEEP_SPEED_M_S
from arq_contracts.errors import UserError, require_positive
from sim_bridge.dynamics import (
    ARQ_SLIDER, ARQ_SWEEP, MAT_K_C_N_M, QUAD_SLIDER, QUAD_SWEEP, WALL_K_C_N_M, RobotParams, Wall, make_robot,
)
from sim_bridge.dynamics.state import ARM_LEN, POS, VEL

WALL_D_M = 1.0
IMPACT_SPEED_M_S = 1.85
#: Table III, physical tests (the calibration targets) and the paper's simulated values.
PAPER = {
    "quad": {"sim": {"wall": {"cor": 0.547, "a_max_m_s2": 224.0}, "mat": {"cor": 0.598, "a_max_m_s2": 168.0}},
             "phys": {"wall": {"cor": 0.526, "a_max_m_s2": 235.0}, "mat": {"cor": 0.603, "a_max_m_s2": 177.0}},
             # Section V-A text, read off Fig. 6
             "fig": {"wall": {"deformation_mm": 14.0, "contact_time_s": 0.031},
                     "mat": {"deformation_mm": 18.0, "contact_time_s": 0.037}}},
    "arq": {"sim": {"wall": {"cor": 0.444, "a_max_m_s2": 144.0}, "mat": {"cor": 0.498, "a_max_m_s2": 137.0}},
            "phys": {"wall": {"cor": 0.451, "a_max_m_s2": 146.0}, "mat": {"cor": 0.504, "a_max_m_s2": 142.0}},
            "fig": {"wall": {"deformation_mm": 29.0, "contact_time_s": 0.079},
                    "mat": {"deformation_mm": 33.0, "contact_time_s": 0.083}}},
}
PAPER_FIG8_DIFF_6MS = 493.0
SURFACES = {"wall": WALL_K_C_N_M, "mat": MAT_K_C_N_M}


def surface(name: str, c_a: float) -> Wall:
    """The slider test's obstacle: a plane x = D with the surface's stiffness (Table II)."""
    return Wall((1.0, 0.0, 0.0), WALL_D_M, k_c_N_m=SURFACES[name], c_a=c_a, mu=0.8, name=name)


@dataclass
class ImpactRun:
    """Time series of one slider impact (main body, world x) and its metrics."""

    t_s: np.ndarray
    pos_x_m: np.ndarray
    vel_x_m_s: np.ndarray
    acc_x_m_s2: np.ndarray
    arm_length_m: np.ndarray  # (n, 4)
    normal_force_N: np.ndarray
    t_contact_s: float  # first touch
    cor: float
    a_max_m_s2: float
    deformation_mm: float
    contact_time_s: float
    extra: dict = field(default_factory=dict)

    def metrics(self) -> dict:
        return {"cor": float(self.cor), "a_max_m_s2": float(self.a_max_m_s2),
                "deformation_mm": float(self.deformation_mm), "contact_time_s": float(self.contact_time_s)}


def slider_attitude(arms_in_contact: int) -> tuple[float, float, float, float]:
    """q_wxyz of the robot on the slider: 1 = arm 1 points at the wall (yaw -45 deg), 2 = arms 1, 2 face it."""
    if arms_in_contact == 1:
        return (float(np.cos(-np.pi / 8)), 0.0, 0.0, float(np.sin(-np.pi / 8)))
    if arms_in_contact == 2:
        return (1.0, 0.0, 0.0, 0.0)
    raise UserError(f"arms_in_contact must be 1 or 2, got {arms_in_contact!r}")


def _start_state(robot, speed_m_s: float, gap_m: float, arms_in_contact: int):
    p = robot.params
    # Deepest cage point along +x for a level robot (ring, see contact.py): x + L + r0 with one arm
    # on the wall normal, x + L/sqrt2 + r0 with two arms at 45 deg.
    reach = p.arm_length_m * (1.0 if arms_in_contact == 1 else np.sqrt(0.5)) + p.cage_radius_m
    x0 = robot.walls[0].offset_m - reach - gap_m
    return robot.initial_state(pos_nwu_m=(x0, 0.0, 0.0), vel_nwu_m_s=(speed_m_s, 0.0, 0.0),
                               q_wxyz=slider_attitude(arms_in_contact))


def run_impact(params: RobotParams, wall: Wall, speed_m_s: float = IMPACT_SPEED_M_S, rigid: bool | None = None,
               dt_s: float = 5e-5, gap_m: float = 2e-3, settle_s: float = 0.05, t_max_s: float = 0.6,
               record: bool = True, arms_in_contact: int = 1) -> ImpactRun:
    """Head-on impact at speed_m_s into `wall` (normal +x); sampled every dt_s until settled.

    arms_in_contact: 1 (default, arm 1 on the wall normal) or 2 (arms 1 and 2 at 45 deg); the paper
    does not say which; docs/model.md explains why we read the slider test as one cage.
    """
    require_positive("speed_m_s", speed_m_s)
    robot = make_robot(params, walls=[wall], rigid=rigid)
    s = _start_state(robot, speed_m_s, gap_m, arms_in_contact)
    zero = np.zeros(4)
    ts, xs, vs, acs, ls, fs = [], [], [], [], [], []
    t_first = t_last = None
    x_touch = None
    n_max = int(round(t_max_s / dt_s))
    for _ in range(n_max):
        touching = robot.penetration_m(s) > 0.0
        if record or touching:
            fn = sum(c.normal_force_N for c in robot.contacts(s)) if touching else 0.0
            ts.append(s.t_s)
            xs.append(s.x[POS][0])
            vs.append(s.x[VEL][0])
            acs.append(robot.accel_nwu_m_s2(s, zero)[0])
            ls.append(s.x[ARM_LEN].copy())
            fs.append(fn)
        if touching:
            if t_first is None:
                t_first, x_touch = s.t_s, s.x[POS][0]
            t_last = s.t_s
        elif t_last is not None and s.t_s - t_last > settle_s:
            break
        s = robot.step(s, zero, dt_s)
    if t_first is None:
        raise UserError(f"the robot did not reach the {wall.name} within t_max_s={t_max_s}")
    if s.t_s - t_last <= settle_s:
        raise UserError(f"the robot did not leave the {wall.name} within t_max_s={t_max_s}")
    t = np.asarray(ts)
    inside = (t >= t_first) & (t <= t_last)
    acc = np.asarray(acs)
    x = np.asarray(xs)
    v_after = robot.com_velocity_nwu_m_s(s)[0]
    return ImpactRun(
        t_s=t - t_first, pos_x_m=x, vel_x_m_s=np.asarray(vs), acc_x_m_s2=acc, arm_length_m=np.asarray(ls),
        normal_force_N=np.asarray(fs), t_contact_s=0.0,
        cor=abs(v_after) / speed_m_s,
        a_max_m_s2=float(np.max(np.abs(acc[inside]))) if inside.any() else 0.0,
        deformation_mm=float((np.max(x) - x_touch) * 1e3),
        contact_time_s=float(t_last - t_first + dt_s),
        extra={"v_body_after_m_s": float(s.x[VEL][0]), "t_end_s": float(s.t_s)},
    )


def cor_of(params: RobotParams, wall: Wall, speed_m_s: float, rigid: bool | None = None,
           arms_in_contact: int = 1) -> float:
    """COR of a head-on slider impact (coarser sampling: only the exit velocity matters)."""
    return run_impact(params, wall, speed_m_s, rigid=rigid, dt_s=1e-3, record=False,
                      arms_in_contact=arms_in_contact).cor


def calibrate_c_a(params: RobotParams, wall: Wall, target_cor: float, speed_m_s: float = IMPACT_SPEED_M_S,
                  rigid: bool | None = None, xtol: float = 1e-6, arms_in_contact: int = 1) -> float:
    """c_a [s/m] for which a head-on impact at speed_m_s rebounds with target_cor.

    Reusable with your own slider data: any RobotParams, any Wall (its c_a is replaced), the
    measured COR and approach speed. Root of COR(c_a) - target by Brent's method (COR falls
    monotonically with c_a from 1 at c_a = 0).
    """
    if not 0.0 < target_cor < 1.0:
        raise UserError(f"target_cor must be in (0, 1), got {target_cor!r}")
    require_positive("speed_m_s", speed_m_s)

    def f(c_a: float) -> float:
        return cor_of(params, wall.with_(c_a=c_a), speed_m_s, rigid, arms_in_contact) - target_cor

    hi = 1.0 / speed_m_s
    while f(hi) > 0.0:
        hi *= 2.0
        if hi > 1e3:
            raise UserError(f"no c_a reaches target_cor={target_cor} at {speed_m_s} m/s")
    return float(brentq(f, 0.0, hi, xtol=xtol))


def hunt_crossley_cor(c_a: float, speed_m_s: float) -> float:
    """Closed-form COR of a point mass on f = k d^n (1 + 1.5 c_a d_dot): independent of m, k, n.

    Integrating m v dv / (1 + lam v) = -k d^n dd over the contact (the d^n side integrates to zero
    from touch to separation) gives lam v0 (1 + e) = ln((1 + lam v0) / (1 - lam e v0)), lam = 1.5 c_a,
    valid while the force never clips (lam e v0 < 1). At low speed e = 1 - c_a v0 + O((c_a v0)^2).
    """
    lam = 1.5 * c_a
    if lam == 0.0:
        return 1.0
    v0 = speed_m_s

    def g(e: float) -> float:
        return lam * v0 * (1.0 + e) - np.log((1.0 + lam * v0) / (1.0 - lam * e * v0))

    return float(brentq(g, 1e-12, min(1.0, (1.0 - 1e-12) / (lam * v0))))


def validate(plots_dir: str | None = None, arms_in_contact: int = 1) -> dict:
    """Run Table III for both robots and surfaces; returns the docs/architecture.md s.6 contract + runs."""
    c_a = {name: calibrate_c_a(QUAD_SLIDER, surface(name, 0.1), PAPER["quad"]["phys"][name]["cor"],
                               arms_in_contact=arms_in_contact) for name in SURFACES}
    runs = {"quad": {}, "arq": {}}
    for name in SURFACES:
        runs["quad"][name] = run_impact(QUAD_SLIDER, surface(name, c_a[name]), arms_in_contact=arms_in_contact)
        runs["arq"][name] = run_impact(ARQ_SLIDER, surface(name, c_a[name]), arms_in_contact=arms_in_contact)
    out = {robot: {name: runs[robot][name].metrics() for name in SURFACES} for robot in runs}
    out["c_a"] = c_a
    files = plot_slider(runs, plots_dir) if plots_dir else []
    return {"contract": out, "runs": runs, "files": files}


def impact_sweep(speeds_m_s: Iterable[float], c_a_wall: float | None = None, plots_dir: str | None = None,
                 arms_in_contact: int = 1) -> dict:
    """Fig. 8: peak main-body acceleration vs speed, robot masses only (no bar), rigid wall."""
    speeds = [float(v) for v in speeds_m_s]
    if not speeds:
        raise UserError("--speeds must list at least one speed")
    lo, hi = SWEEP_SPEED_M_S
    for v in speeds:
        require_positive("--speeds", v)
        if not lo <= v <= hi:  # far beyond, the contact integration crawls (and the model means nothing)
            raise UserError(f"--speeds must be in [{lo:g}, {hi:g}] m/s, got {v:g}")
    if c_a_wall is None:
        c_a_wall = calibrate_c_a(QUAD_SLIDER, surface("wall", 0.1), PAPER["quad"]["phys"]["wall"]["cor"],
                                 arms_in_contact=arms_in_contact)
    wall = surface("wall", c_a_wall)
    quad = [run_impact(QUAD_SWEEP, wall, v, record=False, arms_in_contact=arms_in_contact).a_max_m_s2 for v in speeds]
    arq = [run_impact(ARQ_SWEEP, wall, v, record=False, arms_in_contact=arms_in_contact).a_max_m_s2 for v in speeds]
    out = {"speeds_m_s": speeds, "quad_a_max_m_s2": quad, "arq_a_max_m_s2": arq}
    if plots_dir:
        plot_sweep(out, plots_dir)
    return out


def plot_slider(runs: dict, plots_dir: str) -> list[str]:
    """Fig. 6/7-like figures: main-body position (past first touch), velocity, acceleration, arm length."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    colors = {"wall": "tab:blue", "mat": "tab:red"}
    for robot, title in (("quad", "Quad (rigid) on the slider"), ("arq", "ARQ (compliant) on the slider")):
        rows = 4 if robot == "arq" else 3
        fig, axes = plt.subplots(rows, 1, figsize=(6.4, 2.0 * rows + 0.6), sharex=True)
        for name, run in runs[robot].items():
            t_ms = run.t_s * 1e3
            i0 = int(np.argmin(np.abs(run.t_s)))
            lab = f"{name} (k_c {SURFACES[name]:.1e} N/m)"
            axes[0].plot(t_ms, (run.pos_x_m - run.pos_x_m[i0]) * 1e3, color=colors[name], label=lab)
            axes[1].plot(t_ms, run.vel_x_m_s, color=colors[name])
            axes[2].plot(t_ms, run.acc_x_m_s2, color=colors[name])
            if robot == "arq":
                axes[3].plot(t_ms, run.arm_length_m[:, 0] * 1e3, color=colors[name], label=f"arm 1, {name}")
                axes[3].plot(t_ms, run.arm_length_m[:, 1:] * 1e3, color=colors[name], lw=0.7, alpha=0.6)
            for ax in axes:
                ax.axvline(run.contact_time_s * 1e3, color=colors[name], ls="--", lw=0.8)
        axes[0].set_ylabel("x past touch [mm]")
        axes[1].set_ylabel("v_x [m/s]")
        axes[2].set_ylabel("a_x [m/s^2]")
        if robot == "arq":
            axes[3].set_ylabel("arm length [mm]")
            axes[3].legend(fontsize=8, title="thin: arms 2-4", title_fontsize=8)
        for ax in axes:
            ax.axvline(0.0, color="k", ls="--", lw=0.8)
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=8)
        axes[-1].set_xlabel("time from first touch [ms] (dashed: touch and separation)")
        axes[0].set_title(title + ", 1.85 m/s")
        fig.tight_layout()
        path = os.path.join(plots_dir, f"slider_{robot}.png")
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path)
    return files


def plot_sweep(res: dict, plots_dir: str) -> str:
    """Fig. 8-like grouped bars: ARQ, Quad and their difference for each speed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    v = np.asarray(res["speeds_m_s"])
    q = np.asarray(res["quad_a_max_m_s2"])
    a = np.asarray(res["arq_a_max_m_s2"])
    w = 0.25
    idx = np.arange(len(v))
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    ax.bar(idx - w, a, w, color="tab:blue", label="ARQ (compliant)")
    ax.bar(idx, q, w, color="tab:red", label="Quad (rigid)")
    ax.bar(idx + w, q - a, w, color="gold", label="difference")
    ax.set_xticks(idx, [f"{x:g}" for x in v])
    ax.set_xlabel("impact speed [m/s]")
    ax.set_ylabel("max |a| of the main body [m/s^2]")
    ax.set_title("Peak acceleration against a rigid wall (Fig. 8)")
    ax.legend()
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    path = os.path.join(plots_dir, "impact_sweep.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _plots_dir(arg: str | None) -> str | None:
    """Create the --plots folder before the work (UserError naming --plots if it cannot be)."""
    return None if arg is None else ensure_out_dir(arg, "--plots")


def _fmt_table(res: dict) -> str:
    lines = ["Slider impacts at 1.85 m/s (Section V-A), motors off; c_a identified from Quad's physical COR:",
             f"  c_a wall = {res['c_a']['wall']:.4f} s/m, c_a mat = {res['c_a']['mat']:.4f} s/m", ""]
    hdr = f"{'robot':5} {'surface':7} {'metric':16} {'ours':>9} {'paper sim':>10} {'paper phys':>11}"
    lines += [hdr, "-" * len(hdr)]
    for robot in ("quad", "arq"):
        for name in ("wall", "mat"):
            m = res[robot][name]
            for key, unit_fmt in (("cor", "{:.3f}"), ("a_max_m_s2", "{:.1f}"), ("deformation_mm", "{:.1f}"),
                                  ("contact_time_s", "{:.3f}")):
                sim = PAPER[robot]["sim"][name].get(key)
                phys = PAPER[robot]["phys"][name].get(key)
                fig = PAPER[robot]["fig"][name].get(key)
                sim_s = unit_fmt.format(sim) if sim is not None else (unit_fmt.format(fig) + "*" if fig is not None else "-")
                phys_s = unit_fmt.format(phys) if phys is not None else "-"
                lines.append(f"{robot:5} {name:7} {key:16} {unit_fmt.format(m[key]):>9} {sim_s:>10} {phys_s:>11}")
    lines.append("* read from the paper's text for Fig. 6/7 (not split into simulation and physical test)")
    return "\n".join(lines)


def cli_validate(args: argparse.Namespace) -> int:
    res = validate(_plots_dir(args.plots), arms_in_contact=getattr(args, "arms", 1))["contract"]
    if args.json:
        print_json(res)
    else:
        print(_fmt_table(res))
        if args.plots:
            print(f"figures written to {args.plots}")
    return 0


def cli_impact_sweep(args: argparse.Namespace) -> int:
    res = impact_sweep(args.speeds, plots_dir=_plots_dir(args.plots), arms_in_contact=getattr(args, "arms", 1))
    if args.json:
        print_json(res)
    else:
        print("Peak main-body acceleration against a rigid wall (Fig. 8; robot masses only)")
        print(f"{'speed m/s':>9} {'Quad m/s^2':>11} {'ARQ m/s^2':>10} {'difference':>11}")
        for v, q, a in zip(res["speeds_m_s"], res["quad_a_max_m_s2"], res["arq_a_max_m_s2"]):
            print(f"{v:9.2f} {q:11.1f} {a:10.1f} {q - a:11.1f}")
        print(f"paper: difference {PAPER_FIG8_DIFF_6MS:.0f} m/s^2 at 6 m/s")
        if args.plots:
            print(f"figure written to {args.plots}")
    return 0

"""The emulated PX4 checked against real PX4 SITL, side by side, on the same world and seeds (issue 9 item 6).

Sections (all lockstep, simulated time, so the machine's load does not change the figures):

  hover     the companion's `hover` mission, ARQ: height error truth - setpoint in the hold, tilt
  step      Table IV's step (ARQ): rise times and MSE per axis
  failsafe  offboard loss: the companion stops (no setpoints, no heartbeat) 2 s into the hover; when
            the autopilot declares offboard loss, which mode it takes, when it lands and disarms.
            PX4 from its ULog (vehicle_status), COM_OF_LOSS_T as PX4 read it; PX4_SIM_SPEED_FACTOR
            is not set (factor 1), so PX4 keeps our COM_OF_LOSS_T (its rcS scales it by the factor)
  impact    one collision trial (2 m/s, 0 deg; --speed) per seed: EKF2's attitude and velocity error
            against our truth (ULog vehicle_attitude / vehicle_local_position vs the world's state
            at every 4 ms cycle), EV velocity/position rejections and resets, IMU clipping (our model's
            saturated samples; the accelerometer PX4 integrated vs the true velocity change), what the
            companion saw (its pitch and velocity), settle and score; the emulator on the same seed;
            the contact's velocity change as the IMU model's 250 Hz samples give it, clipped at 16 g
            and unclipped, against the truth; and PX4 with EKF2's vision innovation gates opened
            (EKF2_EVV_GATE / EKF2_EVP_GATE --gate-sd: a diagnostic of the chain clipped IMU ->
            velocity error -> mocap rejected, never a default).

    .venv/bin/python benchmarks/px4_vs_emulator.py [--px4 DIR] [--only hover,step,failsafe,impact]
                                                   [--seeds 0,1,2] [--speed 2] [--robot arq] [--gate-sd 100]
                                                   [--estimator mocap|ekf] [--json FILE]

Needs a PX4 SITL build (--px4 DIR or $ARQ_PX4_DIR); without one it says so and exits 0.
"""
from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from arq_contracts.errors import UserError  # noqa: E402
from sim_bridge.ned import ned_from_nwu, q_ned_frd_from_nwu_flu  # noqa: E402

SECTIONS = ("hover", "step", "failsafe", "impact")
NAV_STATE = {0: "MANUAL", 2: "POSCTL", 4: "HOLD", 5: "RTL", 12: "DESCEND", 14: "OFFBOARD", 17: "TAKEOFF", 18: "LAND"}
LOG_ALL_ESTIMATOR = {"SDLOG_PROFILE": 1 + 2 + 16}  # default + estimator replay + high rate


def _companion_cfg(robot: str):
    from companion.config import default_config

    return default_config(robot)


# ---- hover ----------------------------------------------------------------------------------------
def _hold_error(res) -> dict:
    tr = res.trace
    hold = np.isin(tr["phase"], ("mission", "hover_post"))
    e = tr["pos"][hold, 2] - np.asarray(tr["ref_pos"], dtype=float)[hold, 2]
    return {"max_m": float(np.abs(e).max()), "mean_abs_m": float(np.abs(e).mean()),
            "max_tilt_deg": float(tr["tilt_deg"][hold].max()), "samples": int(hold.sum()),
            "completed": bool(res.summary["completed"])}


EMU_KW: dict = {}  # the emulated world's options (--estimator)


def hover(robot: str, seed: int, px4_dir) -> dict:
    from arq_experiments.px4_lockstep import open_px4_run
    from arq_experiments.runner import LockstepRun

    cfg = _companion_cfg(robot)
    emu = _hold_error(LockstepRun(robot, "hover", cfg, seed=seed, **EMU_KW).run(40.0))
    with open_px4_run(robot, "hover", cfg, seed=seed, px4_dir=px4_dir) as run:
        px4 = _hold_error(run.run(40.0))
    return {"emulated": emu, "px4": px4}


# ---- step -----------------------------------------------------------------------------------------
def step(robot: str, seed: int, px4_dir) -> dict:
    from arq_experiments.freeflight import step_experiment

    out = {}
    for ap in ("emulated", "px4"):
        r = step_experiment(robot, seed, ap, px4_dir if ap == "px4" else None, world_kw=EMU_KW if ap == "emulated" else None)
        out[ap] = {"rise_time_s": r["rise_time_s"], "mse_m": r["mse_m"]}
    return out


# ---- failsafe -------------------------------------------------------------------------------------
def _cut_when_hovering(hold_s: float):
    state = {}

    def stop(r) -> bool:
        if r.core.m.stage != "mission":
            return False
        state.setdefault("t0", r.ls.t_s)
        return r.ls.t_s - state["t0"] >= hold_s

    return stop


def _transitions(t, values) -> list[tuple[float, object]]:
    out, prev = [], object()
    for ti, v in zip(t, values):
        if v != prev:
            out.append((float(ti), v))
            prev = v
    return out


def failsafe(robot: str, seed: int, px4_dir, after_s: float = 25.0) -> dict:
    """The companion goes silent 2 s into the hover; both autopilots are then left alone."""
    from arq_experiments.runner import LockstepRun

    cfg = _companion_cfg(robot)
    out = {}
    # emulated
    run = LockstepRun(robot, "hover", cfg, seed=seed, **EMU_KW)
    run.run(60.0, stop=_cut_when_hovering(2.0))
    ls, t_cut = run.ls, run.ls.t_s
    cmd = ls.world.autopilot.commander
    samples = []
    while ls.t_s < t_cut + after_s:
        ls.mavlink_out()
        ls.advance(run.dt_s)
        samples.append((ls.t_s, str(cmd.mode), bool(cmd.armed), float(ls.world.state.pos_nwu_m[2])))
    out["emulated"] = _failsafe_summary(t_cut, samples, None)
    for route in ("direct", "companion"):
        out[f"px4 ({route} mocap)"] = _px4_failsafe(robot, seed, px4_dir, cfg, after_s, route)
    return out


def _px4_failsafe(robot: str, seed: int, px4_dir, cfg, after_s: float, route: str) -> dict:
    """direct: only the setpoints stop. companion: the companion's silence also stops the mocap it
    forwards, as on the robot when the companion dies."""
    from arq_experiments.px4_lockstep import open_px4_run
    from sim_bridge.px4sitl.session import MocapRoute
    from sim_bridge.px4sitl.ulog import read_topic

    work = Path(tempfile.mkdtemp(prefix="arq-px4-failsafe-"))
    try:
        with open_px4_run(robot, "hover", cfg, seed=seed, px4_dir=px4_dir, run_dir=work,
                          sitl_options={"mocap_route": MocapRoute(route)}) as run:
            run.run(60.0, stop=_cut_when_hovering(2.0))
            ls, t_cut = run.ls, run.ls.t_s
            samples = []
            while ls.t_s < t_cut + after_s:
                ls.mavlink_out()  # PX4's telemetry is drained (and its HEARTBEAT read), nothing is sent
                ls.advance(run.dt_s)
                samples.append((ls.t_s, ls.world.autopilot.commander.mode, bool(ls.world.armed),
                                float(ls.world.state.pos_nwu_m[2])))
                if not ls.world.armed and ls.t_s > t_cut + 3.0:
                    break
            sitl_dir = run.ls.sitl.run_dir
        ulog = next(Path(sitl_dir).glob("*.ulg"))
        vs = read_topic(ulog, "vehicle_status", ("nav_state", "failsafe", "arming_state"))
        from pyulog import ULog

        par = ULog(str(ulog), ["vehicle_status"]).initial_parameters
        ulog_states = [(t, NAV_STATE.get(int(n), str(int(n))), bool(f), int(a) == 2)
                       for t, n, f, a in zip(vs["t_s"], vs["nav_state"], vs["failsafe"], vs["arming_state"])]
        px4 = _failsafe_summary(t_cut, samples, ulog_states)
        px4["COM_OF_LOSS_T_s"] = float(par.get("COM_OF_LOSS_T", math.nan))
        px4["COM_FAIL_ACT_T_s"] = float(par.get("COM_FAIL_ACT_T", math.nan))
        px4["COM_OBL_RC_ACT"] = int(par.get("COM_OBL_RC_ACT", -1))
        return px4
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _failsafe_summary(t_cut: float, samples, ulog_states) -> dict:
    """Times after the last setpoint: each mode change, touchdown (truth below 0.05 m), disarm."""
    t = np.array([s[0] for s in samples])
    if ulog_states is not None:  # PX4: vehicle_status at each change (its HEARTBEAT is only 1 Hz)
        modes = [(ts, m) for ts, m, _, _ in ulog_states if ts >= t_cut - 0.5]
        modes = _transitions([m[0] for m in modes], [m[1] for m in modes])
    else:
        modes = _transitions(t, [s[1] for s in samples])
    disarm = next((s[0] for s in samples if not s[2]), None)  # PX4: from its actuator answers (the ULog stops at disarm)
    z = np.array([s[3] for s in samples])
    touchdown = next((float(ti) for ti, zi in zip(t, z) if zi < 0.05), None)
    rel = lambda x: None if x is None else round(float(x) - t_cut, 3)  # noqa: E731
    return {"modes_after_cut_s": [(rel(ts), m) for ts, m in modes if ts > t_cut],
            "touchdown_s": rel(touchdown), "disarm_s": rel(disarm)}


# ---- impact ---------------------------------------------------------------------------------------
class _Recorder:
    """Truth and the companion's view at every control cycle (read only)."""

    def __init__(self):
        self.t, self.q, self.vel, self.pos, self.sig_pitch, self.sig_vel = [], [], [], [], [], []
        self.accel = []

    def __call__(self, r) -> None:
        st = r.ls.world.state
        self.accel.append(np.asarray(r.ls.world._accel, dtype=float))  # what the IMU model samples (read only)
        self.t.append(r.ls.t_s)
        self.pos.append(st.pos_nwu_m)
        self.vel.append(st.vel_nwu_m_s)
        self.q.append(st.q_wxyz)
        s = r.core.last_signals
        self.sig_pitch.append(s.pitch_deg if s is not None and s.pitch_deg is not None else np.nan)
        v = s.vel_nwu_m_s if s is not None and s.vel_nwu_m_s is not None else (np.nan,) * 3
        self.sig_vel.append(np.asarray(v, dtype=float))

    def arrays(self):
        return {k: np.asarray(v) for k, v in self.__dict__.items()}


def _angle_deg(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    dot = np.abs(np.sum(qa * qb, axis=1))
    return np.degrees(2.0 * np.arccos(np.clip(dot, 0.0, 1.0)))


def _pitch_deg_of(q_wxyz: np.ndarray) -> np.ndarray:
    w, x, y, z = q_wxyz.T  # body FLU -> NWU: pitch + = nose down (arq_contracts.quat.pitch_of)
    return np.degrees(np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0)))


def _longest_true_s(t: np.ndarray, m: np.ndarray) -> float:
    best = run = 0.0
    for k in range(1, len(t)):
        run = run + (t[k] - t[k - 1]) if m[k] else 0.0
        best = max(best, run)
    return float(best)


def ulog_impact_errors(ulog: Path, rec: dict, tc: float, window_s: float = 3.0) -> dict:
    """EKF2 (PX4's selected estimate) against truth in [tc - 0.05, tc + window_s]."""
    from sim_bridge.px4sitl.ulog import read_topic

    truth_t = rec["t"]
    att = read_topic(ulog, "vehicle_attitude", ("timestamp_sample", "q[0]", "q[1]", "q[2]", "q[3]"))
    ta = att["timestamp_sample"] * 1e-6
    sel = (ta >= tc - 0.05) & (ta <= tc + window_s)
    q_est = np.stack([att[f"q[{i}]"][sel] for i in range(4)], axis=1).astype(float)
    q_true_ned = np.array([q_ned_frd_from_nwu_flu(q) for q in rec["q"]])
    q_true = np.stack([np.interp(ta[sel], truth_t, q_true_ned[:, i]) for i in range(4)], axis=1)
    q_true /= np.linalg.norm(q_true, axis=1)[:, None]
    att_err = _angle_deg(q_est, q_true)
    lp = read_topic(ulog, "vehicle_local_position", ("timestamp_sample", "vx", "vy", "vz", "x", "y", "z",
                                                     "vxy_reset_counter", "xy_reset_counter", "delta_xy[0]"))
    tl = lp["timestamp_sample"] * 1e-6
    s2 = (tl >= tc - 0.05) & (tl <= tc + window_s)
    v_true = np.array([ned_from_nwu(v) for v in rec["vel"]])
    p_true = np.array([ned_from_nwu(p) for p in rec["pos"]])
    vt = np.stack([np.interp(tl[s2], truth_t, v_true[:, i]) for i in range(3)], axis=1)
    ve = np.linalg.norm(np.stack([lp[k][s2] for k in ("vx", "vy", "vz")], axis=1) - vt, axis=1)
    # EKF2's local frame has the mocap's origin; truth positions are the same frame
    pt = np.stack([np.interp(tl[s2], truth_t, p_true[:, i]) for i in range(3)], axis=1)
    pe = np.linalg.norm(np.stack([lp[k][s2] for k in ("x", "y", "z")], axis=1) - pt, axis=1)
    resets = []
    rc = lp["xy_reset_counter"][s2]
    for k in np.flatnonzero(np.diff(rc.astype(int)) != 0):
        resets.append((round(float(tl[s2][k + 1] - tc), 3), round(float(lp["delta_xy[0]"][s2][k + 1]), 3)))
    ev = read_topic(ulog, "estimator_aid_src_ev_vel", ("innovation_rejected",))
    s3 = (ev["t_s"] >= tc) & (ev["t_s"] <= tc + window_s)
    evp = read_topic(ulog, "estimator_aid_src_ev_pos", ("innovation_rejected",))
    s4 = (evp["t_s"] >= tc) & (evp["t_s"] <= tc + window_s)
    # the accelerometer PX4 integrated over the contact vs the true velocity change (body x ~ world x)
    sc = read_topic(ulog, "sensor_combined", ("accelerometer_m_s2[0]", "accelerometer_integral_dt"))
    s5 = (sc["t_s"] >= tc - 0.004) & (sc["t_s"] <= tc + 0.06)
    dv_imu = float(np.sum(sc["accelerometer_m_s2[0]"][s5] * sc["accelerometer_integral_dt"][s5] * 1e-6))
    i0, i1 = np.searchsorted(truth_t, [tc - 0.004, tc + 0.06])
    dv_true = float(rec["vel"][min(i1, len(truth_t) - 1), 0] - rec["vel"][max(i0 - 1, 0), 0])
    return {
        "att_err_max_deg": float(att_err.max()), "vel_err_max_m_s": float(ve.max()),
        "vel_err_above_0.2_s": _longest_true_s(tl[s2], ve > 0.2), "pos_err_max_m": float(pe.max()),
        "ev_vel_rejected_s": _longest_true_s(ev["t_s"][s3], ev["innovation_rejected"][s3].astype(bool)),
        "ev_pos_rejected_s": _longest_true_s(evp["t_s"][s4], evp["innovation_rejected"][s4].astype(bool)),
        "xy_resets_after_contact": resets,
        "imu_dv_x_m_s": dv_imu, "true_dv_x_m_s": dv_true,
    }


def companion_view(rec: dict, tc: float, window_s: float = 3.0) -> dict:
    """What the companion saw (its signals) against truth, same window."""
    t = rec["t"]
    sel = (t >= tc) & (t <= tc + window_s)
    pe = np.abs(rec["sig_pitch"][sel] - _pitch_deg_of(rec["q"][sel]))
    ve = np.linalg.norm(rec["sig_vel"][sel] - rec["vel"][sel], axis=1)
    return {"pitch_err_max_deg": float(np.nanmax(pe)), "vel_err_max_m_s": float(np.nanmax(ve)),
            "vel_err_above_0.2_s": _longest_true_s(t[sel], np.nan_to_num(ve) > 0.2)}


def contact_dv(rec: dict, tc: float, accel_limit_m_s2: float = 16.0 * 9.80665) -> dict:
    """The contact's velocity change along body x (~ world x near 0 deg), 4 ms before to 60 ms after
    the first contact: true, and as the IMU model's 250 Hz samples of the specific force sum it up
    unclipped and clipped at 16 g (what PX4 can integrate; 9.80665 is PX4's CONSTANTS_ONE_G,
    hil_codec.PX4_G, deliberately not our GRAVITY_M_S2)."""
    from arq_contracts.quat import qrotate_inv

    t = rec["t"]
    sel = (t >= tc - 0.004) & (t <= tc + 0.06)
    dt = np.diff(t, prepend=t[0] - 0.004)[sel]
    f_body = np.array([qrotate_inv(tuple(q), (a[0], a[1], a[2] + 9.80665))
                       for q, a in zip(rec["q"][sel], rec["accel"][sel])])
    i0, i1 = np.flatnonzero(sel)[[0, -1]]
    return {"true_dv_x_m_s": float(rec["vel"][i1, 0] - rec["vel"][max(i0 - 1, 0), 0]),
            "imu_dv_x_unclipped_m_s": float(np.sum(f_body[:, 0] * dt)),
            "imu_dv_x_clipped_m_s": float(np.sum(np.clip(f_body[:, 0], -accel_limit_m_s2, accel_limit_m_s2) * dt)),
            "samples_clipped": int(np.sum(np.abs(f_body) >= accel_limit_m_s2))}


def impact_trial(robot: str, speed: float, seed: int, px4_dir, variant: str, gate_sd: float) -> dict:
    from arq_experiments.collision import run_trial
    from sim_bridge.px4sitl.bridge import BridgeConfig

    rec = _Recorder()
    t0 = time.monotonic()
    if variant == "emulated":
        tr = run_trial(robot, speed, 0.0, seed, observe=rec, **EMU_KW)
        ulog = None
    else:
        opts = {"bridge": BridgeConfig(), "extra_params": dict(LOG_ALL_ESTIMATOR)}
        if variant == "px4-gates":
            opts["extra_params"].update({"EKF2_EVV_GATE": gate_sd, "EKF2_EVP_GATE": gate_sd})
        work = Path(tempfile.mkdtemp(prefix="arq-px4-impact-"))
        tr = run_trial(robot, speed, 0.0, seed, autopilot="px4", px4_dir=px4_dir, observe=rec,
                       px4_run_dir=str(work), px4_options=opts)
        ulog = next(work.glob("*/*.ulg"))
    r = rec.arrays()
    out = {"variant": variant, "seed": seed, "success": tr.success, "success_strict": tr.success_strict,
           "settle_time_s": tr.settle_time_s, "pitch_range_deg": [tr.min_pitch_deg, tr.max_pitch_deg],
           "imu_saturated_samples": tr.imu_saturated_samples, "a_max_m_s2": tr.a_max_m_s2,
           "failure_reason_strict": "; ".join(tr.reasons_strict) or None, "wall_s": time.monotonic() - t0}
    if tr.contact_t_s is not None:
        out["companion"] = companion_view(r, tr.contact_t_s)
        out["contact_dv"] = contact_dv(r, tr.contact_t_s)
        if ulog is not None:
            out["ekf2"] = ulog_impact_errors(ulog, r, tr.contact_t_s)
    if ulog is not None:
        shutil.rmtree(ulog.parent.parent, ignore_errors=True)
    return out


def retry_once(fn, *args):
    """PX4 SITL under heavy load sometimes stalls at boot (both sides waiting): one retry, said aloud."""
    from sim_bridge.px4sitl.process import Px4Error

    try:
        return fn(*args)
    except Px4Error as exc:
        print(f"  (retrying once: {str(exc)[:160]})", flush=True)
        return fn(*args)


def impact(robot: str, speed: float, seeds, px4_dir, gate_sd: float) -> list[dict]:
    out = []
    for seed in seeds:
        for variant in ("emulated", "px4", "px4-gates"):
            r = retry_once(impact_trial, robot, speed, seed, px4_dir, variant, gate_sd)
            out.append(r)
            _print_impact(r, gate_sd)
    return out


def _print_impact(r: dict, gate_sd: float) -> None:
    name = {"px4-gates": f"PX4, EV gates {gate_sd:g} sd"}.get(r["variant"], r["variant"])
    c = r.get("companion", {})
    line = (f"  seed {r['seed']} {name:26s}: paper-like {r['success']}, strict {r['success_strict']}, settle "
            f"{r['settle_time_s'] if r['settle_time_s'] is None else round(r['settle_time_s'], 2)} s, pitch "
            f"{r['pitch_range_deg'][0]:+.0f}..{r['pitch_range_deg'][1]:+.0f} deg, IMU saturated {r['imu_saturated_samples']}; "
            f"companion saw: pitch err max {c.get('pitch_err_max_deg', math.nan):.1f} deg, vel err max "
            f"{c.get('vel_err_max_m_s', math.nan):.2f} m/s (> 0.2 m/s for {c.get('vel_err_above_0.2_s', math.nan):.2f} s)")
    print(line, flush=True)
    d = r.get("contact_dv")
    if d and r["variant"] != "px4-gates":
        print(f"      contact dv_x: true {d['true_dv_x_m_s']:+.2f} m/s; IMU model's samples {d['imu_dv_x_unclipped_m_s']:+.2f} "
              f"unclipped, {d['imu_dv_x_clipped_m_s']:+.2f} clipped at 16 g ({d['samples_clipped']} samples clipped)", flush=True)
    e = r.get("ekf2")
    if e:
        print(f"      EKF2: attitude err max {e['att_err_max_deg']:.2f} deg, velocity err max {e['vel_err_max_m_s']:.2f} m/s "
              f"(> 0.2 m/s for {e['vel_err_above_0.2_s']:.2f} s), position err max {e['pos_err_max_m']:.2f} m; "
              f"EV vel rejected {e['ev_vel_rejected_s']:.2f} s, EV pos rejected {e['ev_pos_rejected_s']:.2f} s; "
              f"xy resets (t after contact, step m) {e['xy_resets_after_contact']}; contact dv_x PX4 integrated "
              f"{e['imu_dv_x_m_s']:+.2f} m/s", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--px4")
    ap.add_argument("--only", default=",".join(SECTIONS))
    ap.add_argument("--robot", choices=["arq", "quad"], default="arq")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--speed", type=float, default=2.0)
    ap.add_argument("--gate-sd", type=float, default=100.0, help="EKF2_EVV_GATE/EKF2_EVP_GATE of the diagnostic run")
    ap.add_argument("--json", help="also write the figures to this JSON file")
    ap.add_argument("--estimator", choices=["mocap", "ekf"], default=None,
                    help="the emulated autopilot's estimator (default: the world's; docs/px4.md's figures: mocap)")
    a = ap.parse_args()
    try:
        from sim_bridge.px4sitl.locate import locate_px4

        locate_px4(a.px4)
    except UserError as exc:
        print(f"px4_vs_emulator: skipped: {exc}")
        return 0
    only = [s for s in a.only.split(",") if s]
    bad = [s for s in only if s not in SECTIONS]
    if bad:
        print(f"px4_vs_emulator: unknown section(s) {bad}; choose from {','.join(SECTIONS)}", file=sys.stderr)
        return 2
    seeds = [int(s) for s in a.seeds.split(",")]
    from arq_experiments.collision import estimator_option

    EMU_KW.update(estimator_option(a.estimator))
    res: dict = {}
    if "hover" in only:
        res["hover"] = h = retry_once(hover, a.robot, seeds[0], a.px4)
        for k, v in h.items():
            print(f"hover {k:8s}: height error max {v['max_m']:.4f} m, mean |e| {v['mean_abs_m']:.4f} m, "
                  f"max tilt {v['max_tilt_deg']:.2f} deg ({v['samples']} samples, completed {v['completed']})", flush=True)
    if "step" in only:
        res["step"] = s = retry_once(step, a.robot, seeds[0], a.px4)
        for k, v in s.items():
            rt, mse = v["rise_time_s"], v["mse_m"]
            print(f"step  {k:8s}: rise z/x/y {rt['z']:.3f}/{rt['x']:.3f}/{rt['y']:.3f} s, "
                  f"MSE z/x/y {mse['z']:.4f}/{mse['x']:.4f}/{mse['y']:.4f} m^2", flush=True)
    if "failsafe" in only:
        res["failsafe"] = f = retry_once(failsafe, a.robot, seeds[0], a.px4)
        for k, v in f.items():
            extra = (f" (PX4 read COM_OF_LOSS_T {v['COM_OF_LOSS_T_s']:g} s, COM_FAIL_ACT_T {v['COM_FAIL_ACT_T_s']:g} s, "
                     f"COM_OBL_RC_ACT {v['COM_OBL_RC_ACT']})") if k.startswith("px4") else ""
            print(f"failsafe {k:22s}: after the last setpoint: modes {v['modes_after_cut_s']}, touchdown "
                  f"{v['touchdown_s']} s, disarm {v['disarm_s']} s{extra}", flush=True)
    if "impact" in only:
        print(f"impact: {a.robot}, {a.speed:g} m/s, 0 deg, seeds {seeds}", flush=True)
        res["impact"] = impact(a.robot, a.speed, seeds, a.px4, a.gate_sd)
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

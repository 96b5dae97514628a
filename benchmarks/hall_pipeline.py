"""Hall chain figures: per-frame cost, detection latency and direction error on the compliant dynamics,
false detections in aggressive free flight. Prints numbers; asserts nothing (tests do that).

    .venv/bin/python benchmarks/hall_pipeline.py [--quick]

Impacts: sim_bridge.dynamics ARQ (compliant, Euler-Lagrange) against a rigid wall x = D (k_c 2e5),
hover thrust, initial velocity along the wall normal, body yawed/pitched; the emulated Nano samples
the true arm lengths at 1 kHz (5 mV noise, 10-bit), frames are stamped at sample time + their
180 us wire time; latency = event stamp - first ground-truth contact (robot.contacts).
Oblique approaches (`oblique_grid`): approach 0/10/20/30 deg off the wall normal x the direction grid,
error of each source (Hall, velocity prior, accelerometer at/after detection) and of the friction-aware
solve companion.estimation.direction.fuse_direction_flu, for wall mu 0.8 and 0.3; rows marked TRUE/REC
use simulator ground truth and are diagnostics only.
Free flight: the same dynamics flown by a small controller of this script (SE(3) position loop of
companion.control.se3 + a PD attitude loop + the eq. 2 mixer) along a 1 m circle of period pi s and
step setpoints, 60 s in all, sensor noise on.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from companion.estimation.direction import fuse_direction_flu  # noqa: E402
from companion.estimation.impact import constrain_to_arm_cone  # noqa: E402
from companion.estimation.pipeline import HallPipeline, PipelineConfig  # noqa: E402
from companion.rotation import quat_rotate, quat_rotate_inv  # noqa: E402
from companion.hall.codec import BAUD, FRAME_LEN  # noqa: E402
from arq_contracts.types import ARM_DIRS_FLU, GRAVITY_M_S2, StampedHallFrame  # noqa: E402
from sim_bridge.hall_emulator import HallEmulator  # noqa: E402

WIRE_S = FRAME_LEN * 10 / BAUD


def q_yaw_pitch(yaw_rad, pitch_rad):
    cy, sy, cp, sp = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2), math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    return (cy * cp, -sy * sp, cy * sp, sy * cp)  # q_yaw * q_pitch


def angle_deg(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return math.degrees(math.acos(float(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


def bench_cost(n=20000):
    emu = HallEmulator(seed=0)
    emu.sample(0.0, [0.19] * 4)
    frames = emu.sample(n * 1e-3, [0.19] * 4)
    pipe = HallPipeline()
    stamped = [StampedHallFrame(i * 1e-3, f) for i, f in enumerate(frames)]
    q = (1.0, 0.0, 0.0, 0.0)
    t0 = time.perf_counter()
    for sf in stamped:
        pipe.update(sf, q)
    return (time.perf_counter() - t0) / len(stamped) * 1e6


def impact_case(speed, yaw_deg, pitch_deg, seed, dt_s=2e-4, noise_volts=0.005, approach_deg=0.0, wall_mu=None,
                refine_s=0.0):
    """One wall impact; approach_deg tilts the velocity away from the wall normal (in world yaw).

    Besides the two pipelines' events, the result has "acc" (the accelerometer residual, specific force
    minus thrust/mass, body FLU, clipped at 16 g, sampled with every Hall frame: an ideal 1 kHz IMU
    without PX4's low-pass) as (t_s, q_wxyz, residual) from 20 ms before the Hall detection to
    `refine_s` after it, "v0_nwu" and "t_det".
    """
    from sim_bridge.dynamics import ARQ, Wall, make_robot

    D = 1.0
    wall = Wall((1, 0, 0), D) if wall_mu is None else Wall((1, 0, 0), D, mu=wall_mu)
    robot = make_robot(ARQ, walls=[wall])
    # Body rotated so the wall normal appears at yaw `yaw_deg` in the body frame: body yaw = -yaw_deg.
    q = q_yaw_pitch(math.radians(-yaw_deg), math.radians(pitch_deg))
    R = robot.initial_state(q_wxyz=q).R
    # Start 3-5 mm (random phase vs the Nano clock) before the extreme cage point reaches the wall.
    reach = 0.0
    for e in ARM_DIRS_FLU:
        c = R @ (0.19 * e)
        z_b = R[:, 2]
        pn = np.array([1.0, 0, 0]) - z_b * z_b[0]
        reach = max(reach, c[0] + 0.11 * np.linalg.norm(pn))
    rng = np.random.default_rng(seed)
    x0 = D - reach - speed * rng.uniform(0.010, 0.011)  # contact 10-11 ms in (random Nano phase)
    a = math.radians(approach_deg)
    v0 = (speed * math.cos(a), speed * math.sin(a), 0.0)
    s = robot.initial_state(pos_nwu_m=(x0, 0, 1), vel_nwu_m_s=v0, q_wxyz=q)
    thrust = [robot.params.mass_kg * GRAVITY_M_S2 / 4] * 4
    emu = HallEmulator(seed=seed, noise_volts=noise_volts)
    cfg = PipelineConfig(noise_volts=noise_volts)
    pipes = {"hall_only": HallPipeline(config=cfg), "with_velocity": HallPipeline(config=cfg)}
    t_contact = None
    events = {}
    imu_err = float("nan")
    sat = 16 * GRAVITY_M_S2  # Pixhawk 4 Mini accelerometer range per axis
    # 1 s of flight before the approach (arms at rest): the pipeline is warm and its noise estimate settled.
    t_pre = 1.0
    trace = []  # per frame: (stamp, true arm lengths [m], counts, S - S_base of the hall_only pipeline [N])
    for f in emu.sample(0.0, s.arm_length_m) + emu.sample(t_pre, s.arm_length_m):
        sf = StampedHallFrame(emu.sample_time_s(f.seq) + WIRE_S, f)
        for p in pipes.values():
            p.update(sf, q, v0)
        trace.append((sf.t_s, s.arm_length_m.copy(), f.adc, pipes["hall_only"].detector.last_stat_N))
    t = t_pre
    acc = []
    t_det = None
    while t < t_pre + 0.05 and (len(events) < 2 or t < t_det + refine_s):
        s = robot.step(s, thrust, dt_s)
        t = t_pre + s.t_s
        if t_contact is None and robot.contacts(s):
            t_contact = t - dt_s / 2  # onset inside this step
        for f in emu.sample(t, s.arm_length_m):
            sf = StampedHallFrame(emu.sample_time_s(f.seq) + WIRE_S, f)
            res = np.clip(robot.specific_force_flu_m_s2(s, thrust), -sat, sat)
            res[2] -= sum(thrust) / robot.params.mass_kg
            cs = robot.contacts(s)
            f_true = sum((c.force_nwu_N for c in cs), np.zeros(3))
            vcp = None
            if cs:  # ground truth: velocity of the (first) touching cage's contact point, world NWU
                c0 = cs[0]
                r_b = s.R.T @ (c0.point_nwu_m - s.pos_nwu_m)
                vcp = s.vel_nwu_m_s + s.R @ (np.cross(s.omega_flu_rad_s, r_b) + s.arm_rate_m_s[c0.arm - 1] *
                                             np.asarray(ARM_DIRS_FLU[c0.arm - 1], float))
            acc.append((sf.t_s, tuple(s.q_wxyz), res, f_true, vcp, s.arm_rate_m_s.copy()))
            for name, p in pipes.items():
                vel = s.vel_nwu_m_s if name == "with_velocity" else None
                _, ev = p.update(sf, tuple(s.q_wxyz), vel)
                if ev is not None and name not in events:
                    events[name] = ev
                    t_det = ev.t_s if t_det is None else t_det
                    if name == "hall_only":  # the accelerometer at the same instant, clipped to its range
                        sf_b = np.clip(robot.specific_force_flu_m_s2(s, thrust), -sat, sat)
                        sf_b[2] -= sum(thrust) / robot.params.mass_kg
                        imu_err = angle_deg(s.R @ (-sf_b), (1, 0, 0))
            trace.append((sf.t_s, s.arm_length_m.copy(), f.adc, pipes["hall_only"].detector.last_stat_N))
    out = {}
    for name, ev in events.items():
        out[name] = ((ev.t_s - t_contact) * 1e3 if t_contact is not None else float("nan"),
                     angle_deg(ev.direction_nwu, (1, 0, 0)), ev.arms, ev.speed_m_s)
    out["imu_err_deg"] = imu_err
    out["events"] = events
    out["acc"] = [r for r in acc if t_det is not None and t_det - 0.02 <= r[0] <= t_det + refine_s]
    out["v0_nwu"] = v0
    out["t_det"] = t_det
    out["t_contact"] = t_contact
    out["trace"] = trace
    return out


def imu_impact_case(speed, imu_hz, seed, dt_s=2e-4):
    """Quad (rigid) into the wall; the accelerometer (16 g range, 0.05 m/s^2 noise) sampled at imu_hz."""
    from companion.estimation.imu_impact import ImuImpactConfig, ImuImpactDetector
    from arq_contracts.types import ImuSample
    from sim_bridge.dynamics import QUAD, Wall, make_robot

    robot = make_robot(QUAD, walls=[Wall((1, 0, 0), 1.0)])
    rng = np.random.default_rng(seed)
    reach = 0.19 * math.sqrt(0.5) + 0.11
    s = robot.initial_state(pos_nwu_m=(1.0 - reach - speed * rng.uniform(0.02, 0.03), 0, 1), vel_nwu_m_s=(speed, 0, 0))
    thrust = [robot.params.mass_kg * GRAVITY_M_S2 / 4] * 4
    det = ImuImpactDetector(ImuImpactConfig(mass_kg=robot.params.mass_kg))
    period = 1.0 / imu_hz
    t_next = rng.uniform(0, period)
    t_contact = None
    while s.t_s < 0.1:
        s = robot.step(s, thrust, dt_s)
        if t_contact is None and robot.contacts(s):
            t_contact = s.t_s - dt_s / 2
        if s.t_s >= t_next:
            t_next += period
            a = np.clip(robot.specific_force_flu_m_s2(s, thrust) + rng.normal(0, 0.05, 3),
                        -16 * GRAVITY_M_S2, 16 * GRAVITY_M_S2)
            ev = det.update(ImuSample(s.t_s, tuple(a), (0, 0, 0)), tuple(s.q_wxyz), sum(thrust) / robot.params.mass_kg,
                            tuple(s.vel_nwu_m_s))
            if ev is not None:
                return (ev.t_s - t_contact) * 1e3, angle_deg(ev.direction_nwu, (1, 0, 0))
    return float("inf"), float("nan")


ACC_ONSET_M_S2 = 30.0  # the IMU detector's 3 g threshold: the first sample of the contact above it


def accel_directions_nwu(r, refine_s):
    """Force directions (unit(-residual), world NWU) the accelerometer offers for one impact_case result:
    at the Hall detection, at the first sample above 3 g (from a 20 ms buffer, before detection) and the
    mean over [detection, detection + refine_s]."""
    acc, t_det = r["acc"], r["t_det"]
    world = [(t, np.asarray(quat_rotate(q, tuple(-res)))) for t, q, res, _, _, _ in acc]
    before = [x for x in world if x[0] <= t_det + 1e-9]
    out = {"det": before[-1][1]}
    onset = [x for x in before if np.linalg.norm(x[1]) > ACC_ONSET_M_S2]
    out["onset"] = onset[0][1] if onset else before[-1][1]
    after = [x[1] for x in world if t_det - 1e-9 <= x[0] <= t_det + refine_s]
    out["mean"] = np.mean(after, axis=0)
    # Diagnostics (simulator ground truth, not available in flight): the true total contact force,
    # negated, at its first frame and at the detection frame.
    touching = [(t, -f) for t, _, _, f, _, _ in acc if np.linalg.norm(f) > 0.0]
    out["TRUE_first"] = touching[0][1]
    # The accelerometer corrected for the arms' axial inertia: F = M r + m_a sum_j l_ddot_j e_j (body),
    # with l_ddot from the simulator's arm rates (frame differences), at the first frame where it
    # exceeds 3 g. Early in a contact the cage's arm is stopped by the wall while the body still moves,
    # so the accelerometer alone misses most of the axial force.
    from sim_bridge.dynamics import ARQ

    E = np.asarray(ARM_DIRS_FLU, float)
    rec = []
    for (t0, _, _, _, _, r0), (t, q, res, _, _, r1) in zip(acc, acc[1:]):
        if t <= t0:
            continue
        f_b = ARQ.mass_kg * res + ARQ.arm_mass_kg * ((r1 - r0) / (t - t0)) @ E
        rec.append((t, np.asarray(quat_rotate(q, tuple(-f_b)))))
    early = [x for x in rec if x[0] <= t_det + 1e-9 and np.linalg.norm(x[1]) > ACC_ONSET_M_S2 * ARQ.mass_kg]
    out["REC_onset"] = early[0][1] if early else out["det"]
    out["TRUE_det"] = [f for t, f in touching if t <= t_det + 1e-9][-1]
    return out


def oblique_errors(speed, yaw_deg, pitch_deg, approach_deg, seed, mu_assumed, wall_mu=None, refine_s=0.005,
                   noise_volts=0.005):
    """Direction error [deg] of each source and of the fused estimate for one oblique impact (None: missed)."""
    r = impact_case(speed, yaw_deg, pitch_deg, seed, noise_volts=noise_volts, approach_deg=approach_deg,
                    wall_mu=wall_mu, refine_s=refine_s)
    if "hall_only" not in r or "with_velocity" not in r:
        return None
    ev = r["events"]["with_velocity"]
    # The fused estimate in the body frame at detection (the Hall sector is a body-frame constraint).
    q_det = next(q for t, q, _, _, _, _ in reversed(r["acc"]) if t <= r["t_det"] + 1e-9)
    v_flu = quat_rotate_inv(q_det, r["v0_nwu"])
    arms = [j - 1 for j in ev.arms]
    unit_f = [1.0 if j in arms else 0.0 for j in range(4)]

    def in_sector(n):
        return angle_deg(constrain_to_arm_cone(n, arms, unit_f), n) < 1e-6

    out = {"hall": r["hall_only"][1], "velocity": r["with_velocity"][1]}
    for name, d_nwu in accel_directions_nwu(r, refine_s).items():
        out["acc_" + name] = angle_deg(d_nwu, (1, 0, 0))
        n_flu = fuse_direction_flu(quat_rotate_inv(q_det, tuple(d_nwu)), v_flu, mu_assumed, in_sector)
        out["fused_" + name] = angle_deg(quat_rotate(q_det, n_flu), (1, 0, 0))
    # Diagnostic: the true force and the true contact-point velocity at detection (model check).
    t_f, f_d, v_d = [(t, -f, v) for t, _, _, f, v, _ in r["acc"] if v is not None and t <= r["t_det"] + 1e-9][-1]
    n_w = fuse_direction_flu(tuple(f_d), tuple(v_d), mu_assumed)
    out["fused_TRUE_det_vcp"] = angle_deg(n_w, (1, 0, 0))
    return out


def oblique_grid(quick=False, mu_assumed=0.8, wall_mu=None, noise_volts=0.005):
    """Errors over approach 0/10/20/30 deg off the normal x wall-normal yaw x pitch in the body, 2 m/s."""
    yaws = (0, 20, 45) if quick else (0, 15, 30, 45)
    pitches = (-45, 0, 30) if quick else (-45, -30, -15, 0, 15, 30)
    rows = {}
    for a in (0, 10, 20, 30):
        for i, y in enumerate(yaws):
            for j, p in enumerate(pitches):
                rows[(a, y, p)] = oblique_errors(2.0, y, p, a, 3000 + 100 * a + 10 * i + j, mu_assumed, wall_mu,
                                                 noise_volts=noise_volts)
    return rows


def bench_fuse_cost(n=20000):
    """Cost of one fuse_direction_flu call [us]."""
    rng = np.random.default_rng(0)
    a = [tuple(x) for x in rng.normal(size=(n, 3))]
    v = [tuple(x) for x in rng.normal(size=(n, 3))]
    t0 = time.perf_counter()
    for i in range(n):
        fuse_direction_flu(a[i], v[i], 0.8)
    return (time.perf_counter() - t0) / n * 1e6


def print_oblique(rows, title):
    keys = ("hall", "velocity", "acc_det", "acc_onset", "acc_mean", "fused_det", "fused_onset", "fused_mean",
            "acc_REC_onset", "fused_REC_onset", "acc_TRUE_first", "fused_TRUE_first", "acc_TRUE_det", "fused_TRUE_det", "fused_TRUE_det_vcp")
    missed = sum(r is None for r in rows.values())
    print(title + (f" ({missed} missed)" if missed else ""))
    print("  source        " + "  ".join(f"appr {a:2d}: med / max" for a in (0, 10, 20, 30)) + "    all: med / max")
    for k in keys:
        cells = []
        for a in (0, 10, 20, 30, None):
            e = [r[k] for (aa, _, _), r in rows.items() if r is not None and (a is None or aa == a)]
            cells.append(f"{np.median(e):13.1f} / {max(e):5.1f}")
        print(f"  {k:12s}" + " ".join(cells))


class FreeFlight:
    """Compliant ARQ flown by SE(3) position control + PD attitude + eq. 2 mixer (benchmark-only)."""

    def __init__(self):
        from companion.control.se3 import SE3Controller, SE3Gains
        from sim_bridge.dynamics import ARQ, make_robot

        self.robot = make_robot(ARQ)
        m = self.robot.params.mass_kg
        self.ctrl = SE3Controller(m, SE3Gains(kx_N_m=8.0 * m, kv_N_s_m=4.0 * m, max_thrust_N=4 * m * GRAVITY_M_S2))
        Lx = 0.19 / math.sqrt(2)
        ct = 0.016
        self.mix_inv = np.linalg.inv(np.array([[1, 1, 1, 1], [Lx, -Lx, -Lx, Lx], [-Lx, -Lx, Lx, Lx], [-ct, ct, -ct, ct]]))
        self.J = np.diag([0.0100, 0.0116, 0.0197])

    def thrusts(self, s, ref):
        from companion.control.se3 import quat_to_matrix
        from arq_contracts.types import VehicleState

        vs = VehicleState(s.t_s, tuple(s.pos_nwu_m), tuple(s.vel_nwu_m_s), tuple(s.q_wxyz), tuple(s.omega_flu_rad_s))
        cmd = self.ctrl.update(vs, ref, 1e-3)
        R, Rd = s.R, quat_to_matrix(cmd.q_wxyz)
        E = 0.5 * (Rd.T @ R - R.T @ Rd)
        e_R = np.array([E[2, 1], E[0, 2], E[1, 0]])
        w = s.omega_flu_rad_s
        tau = self.J @ (-400.0 * e_R - 40.0 * w)
        u = self.mix_inv @ np.array([cmd.thrust_N, *tau])
        return np.clip(u, 0.0, 12.0)


def free_flight(duration_s=60.0, seed=1, noise_volts=0.005, trace=None):
    """trace: a list to append (stamp, None, counts, S - S_base) per frame to (sequential_study)."""
    from arq_contracts.types import FlatOutput

    ff = FreeFlight()
    s = ff.robot.initial_state(pos_nwu_m=(1.0, 0.0, 1.0))
    emu = HallEmulator(seed=seed, noise_volts=noise_volts)
    pipe = HallPipeline(config=PipelineConfig(noise_volts=noise_volts))
    for f in emu.sample(0.0, s.arm_length_m):
        pipe.update(StampedHallFrame(WIRE_S, f), tuple(s.q_wxyz))
    w = 2.0  # period pi s
    half = duration_s / 2

    def ref(t):
        if t < half:  # 1 m circle at period pi s: 2 m/s, 4 m/s^2
            return FlatOutput((math.cos(w * t), math.sin(w * t), 1.0), (-w * math.sin(w * t), w * math.cos(w * t), 0.0),
                              (-w * w * math.cos(w * t), -w * w * math.sin(w * t), 0.0))
        k = int((t - half) / 2.5) % 4  # step setpoints every 2.5 s
        return FlatOutput(((0, 0, 1), (0, 0, 2), (1, 0, 2), (1, 1, 2))[k])

    false, max_f, max_d = 0, 0.0, 0.0
    err2, n_err = 0.0, 0
    t = 0.0
    while t < duration_s:
        r = ref(t)
        if t < half and t > 2.0:
            err2 += float(np.sum((s.pos_nwu_m - np.asarray(r.pos_nwu_m)) ** 2))
            n_err += 1
        u = ff.thrusts(s, r)
        s = ff.robot.step(s, u, 1e-3)
        t = s.t_s
        for f in emu.sample(t, s.arm_length_m):
            st, ev = pipe.update(StampedHallFrame(emu.sample_time_s(f.seq) + WIRE_S, f), tuple(s.q_wxyz), s.vel_nwu_m_s)
            false += ev is not None
            if trace is not None:
                trace.append((st.t_s, None, f.adc, pipe.detector.last_stat_N))
            max_f = max(max_f, max(pipe.detector.last_forces_N))
        max_d = max(max_d, float(np.max(np.abs(0.19 - s.arm_length_m))))
    return false, max_f, max_d, math.sqrt(err2 / max(n_err, 1)), pipe.detector.threshold_N


# --- sequential detection study (issue 3 follow-up; evaluated, not wired in: docs/results.md) -------------
#: Design in-control average run length [frames]: 1e9 frames = one false alarm per 280 h at 1 kHz, the
#: same as the threshold detector's 6-sigma one-sided Gaussian tail per frame (9.9e-10).
ARL0_DESIGN_FRAMES = 1e9


def cusum_h_for_arl(k_ref, arl0_frames=ARL0_DESIGN_FRAMES):
    """Threshold h [sigma] of a one-sided CUSUM with reference k_ref [sigma] whose in-control ARL on i.i.d.
    N(0, 1) input is arl0_frames (Siegmund's approximation, b = h + 1.166)."""
    from scipy.optimize import brentq

    def log_arl(h):
        b = 2 * k_ref * (h + 1.166)
        big = b > 50.0  # log(e^b - b - 1) = b to double precision
        return (b if big else math.log(math.expm1(b) - b)) - math.log(2 * k_ref * k_ref)

    return brentq(lambda h: log_arl(h) - math.log(arl0_frames), 0.01, 200.0)


def cusum_alarms(t_s, x, k_ref, h, warm, tau_s=2.0, sigma0=1.0):
    """Indices where a one-sided CUSUM on x (standardized by a running offset and noise estimate with time
    constant tau_s, both frozen while the CUSUM is above 0, each sample clipped at 6 sigma) exceeds h.
    The CUSUM restarts at 0 after an alarm; alarms before index `warm` are not reported."""
    base, var, g, t_prev, alarms = float(x[0]), sigma0 * sigma0, 0.0, None, []
    for i in range(len(x)):
        dt = 0.0 if t_prev is None else min(max(t_s[i] - t_prev, 0.0), 0.1)
        t_prev = t_s[i]
        z = (x[i] - base) / math.sqrt(var)
        g = max(0.0, g + z - k_ref)
        if g > h:
            if i >= warm:
                alarms.append(i)
            g = 0.0
            continue
        if g == 0.0:
            a = dt / tau_s
            d = x[i] - base
            base += a * d
            var += a * (min(d * d, 36.0 * var) - var)
    return alarms


def raw_spring_sum_N(trace, pipe):
    """sum_j k_l (L - l_j) from the raw counts (calibration table, no filter) per frame [N]."""
    k, L, lut = pipe.cfg.impact.k_l_N_m, pipe.L, pipe._len_lut
    return np.array([k * sum(L - lut[j][c[j]] for j in range(4)) for _, _, c, _ in trace])


def glr_ramp_alarms(t_s, x, sigma, window=8, n_base=32, tests=None, arl0_frames=ARL0_DESIGN_FRAMES):
    """Frames where a matched-filter GLR for a quadratic onset (spring force of a linearly building
    contact force) on x exceeds its threshold; x sampled at 1 kHz, sigma its i.i.d. noise [same unit].

    At frame n and for each onset tau_m = t_{n-m} - 0.5 ms (m < window), the template s_i = (t_i - tau_m)^2
    over frames n-m..n, baseline b = mean of the n_base frames before the window:
        T = sum s_i (x_i - b) / (sigma sqrt(sum s_i^2 + (sum s_i)^2 / n_base))  ~ N(0, 1) under H0.
    The threshold takes a union bound over the `window` onsets per frame: window * Q(z) = 1 / arl0_frames,
    conservative (the tests overlap), so the design false-alarm rate holds.
    """
    from statistics import NormalDist

    z_thr = -NormalDist().inv_cdf(1.0 / (arl0_frames * window))
    x = np.asarray(x, float)
    t = np.asarray(t_s, float)
    n = len(x)
    best = np.full(n, -np.inf)
    for m in range(window):
        for i in range(n_base + window, n):
            seg_t = t[i - m:i + 1]
            tau = t[i - m] - 5e-4
            sgn = (seg_t - tau) ** 2
            b = x[i - window - n_base + 1:i - window + 1].mean()
            den = sigma * math.sqrt(float(sgn @ sgn) + float(sgn.sum()) ** 2 / n_base)
            best[i] = max(best[i], float(sgn @ (x[i - m:i + 1] - b)) / den)
    return np.flatnonzero(best > z_thr), z_thr, best


def _alarm_latency_ms(t, alarms, t_contact: float) -> float:
    """Latency [ms] of the first alarm at or after contact; nan if one came before (a false alarm),
    inf if none came at all."""
    if any(t[i] < t_contact for i in alarms):
        return float("nan")
    post = [i for i in alarms if t[i] >= t_contact]
    return (t[post[0]] - t_contact) * 1e3 if post else float("inf")


def sequential_study(noise_volts=0.005, phases=5, flight_s=60.0):
    """CUSUM on the filtered force sum S and on the raw spring-force sum vs the threshold detector, and the
    clairvoyant matched-filter SNR of the counts within 5 ms of contact (an upper bound for any detector)."""
    from statistics import NormalDist

    pipe = HallPipeline(config=PipelineConfig(noise_volts=noise_volts))
    # refine_s: the trace runs on 10 ms past the threshold detector's event, so a slower CUSUM is timed too.
    cases = {(v, k): impact_case(v, 0, 0, seed=100 * v + k, noise_volts=noise_volts, refine_s=0.01)
             for v in (1, 2, 3, 4, 5, 6) for k in range(phases)}
    ff = []
    free_flight(flight_s, noise_volts=noise_volts, trace=ff)
    z_design = -NormalDist().inv_cdf(1.0 / ARL0_DESIGN_FRAMES)
    z_hour = -NormalDist().inv_cdf(1.0 / 3.6e6)
    print(f"\nsequential detection, {noise_volts * 1e3:.1f} mV: one-sided CUSUM, h from Siegmund's ARL0 = "
          f"{ARL0_DESIGN_FRAMES:.0e} frames (i.i.d. Gaussian)\n  (the current threshold detector: latency max per speed "
          + " ".join(f"{v}:{max(cases[(v, k)]['hall_only'][0] for k in range(phases)):.2f}" for v in range(1, 7)) + " ms)")
    ff_t = np.array([r[0] for r in ff])
    signals = {"S (filtered)": (lambda tr: np.array([r[3] for r in tr]), 1.5),
               "raw spring sum": (lambda tr: raw_spring_sum_N(tr, pipe), 0.5)}
    for name, (sig, sigma0) in signals.items():
        x_ff = sig(ff)
        lag1 = np.corrcoef(x_ff[1000:-1], x_ff[1001:])[0, 1]
        print(f"  {name}: free-flight std {x_ff[1000:].std():.2f} N, lag-1 autocorrelation {lag1:.2f}")
        for k_ref in (0.5, 1.0, 2.0, 3.0):
            h = cusum_h_for_arl(k_ref)
            n_false = len(cusum_alarms(ff_t, x_ff, k_ref, h, warm=1000, sigma0=sigma0))
            cells = []
            for v in range(1, 7):
                lats = []
                for k in range(phases):
                    r = cases[(v, k)]
                    t = np.array([row[0] for row in r["trace"]])
                    al = [i for i in cusum_alarms(t, sig(r["trace"]), k_ref, h, warm=500, sigma0=sigma0)]
                    lats.append(_alarm_latency_ms(t, al, r["t_contact"]))
                cells.append(f"{v}:{max(lats):5.2f}")
            print(f"    k {k_ref:3.1f} h {h:5.2f}: {n_false:4d} false alarms in {flight_s:.0f} s of flight; latency max "
                  "(nan: false alarm before contact) " + " ".join(cells))
    # GLR for a quadratic onset on the raw spring sum, noise sigma from the quiet part of the flight.
    x_ff = raw_spring_sum_N(ff, pipe)
    sigma = float(x_ff[1000:].std())
    al_ff, z_thr, best_ff = glr_ramp_alarms(ff_t, x_ff, sigma)
    al_ff = al_ff[al_ff >= 1000]
    cells = []
    for v in range(1, 7):
        lats = []
        for k in range(phases):
            r = cases[(v, k)]
            t = np.array([row[0] for row in r["trace"]])
            al, _, _ = glr_ramp_alarms(t, raw_spring_sum_N(r["trace"], pipe), sigma)
            al = al[al >= 500]
            lats.append(_alarm_latency_ms(t, al, r["t_contact"]))
        cells.append(f"{v}:{max(lats):5.2f}" + (f" (med {np.median(lats):.2f})" if v == 1 else ""))
    print(f"  GLR quadratic onset on the raw spring sum (sigma {sigma:.2f} N, 8 onsets, union-bound threshold "
          f"{z_thr:.2f}): {len(al_ff)} false alarms in {flight_s:.0f} s (largest statistic {best_ff[1000:].max():.2f}); "
          "latency max " + " ".join(cells))
    print(f"  clairvoyant bound: matched filter on the counts' pair sums g_13, g_24 with the true (noise-free) "
          f"spring-force signal, frames stamped <= 5 ms after contact, noise from the pre-contact counts.\n"
          f"  A detector with a per-frame false-alarm probability of 1e-9 (one per 280 h) needs SNR >= {z_design:.1f} "
          f"for 50 % detection; one per hour needs {z_hour:.1f}.")
    for v in (1, 2, 3):
        snrs = []
        for k in range(phases):
            r = cases[(v, k)]
            tr, tc = r["trace"], r["t_contact"]
            t = np.array([row[0] for row in tr])
            k_l, L = pipe.cfg.impact.k_l_N_m, pipe.L
            raw = np.array([[k_l * (L - pipe._len_lut[j][c[j]]) for j in range(4)] for _, _, c, _ in tr])
            true = np.array([k_l * (L - np.asarray(l)) for _, l, _, _ in tr])
            quiet = (t > 0.5) & (t < tc - 0.002)
            sigma_arm = raw[quiet].std(axis=0)
            g_true = np.stack([true[:, 0] + true[:, 2], true[:, 1] + true[:, 3]], axis=1)
            g_true -= g_true[quiet].mean(axis=0)
            var_g = np.array([sigma_arm[0] ** 2 + sigma_arm[2] ** 2, sigma_arm[1] ** 2 + sigma_arm[3] ** 2])
            win = (t > tc) & (t <= tc + 0.005)
            snrs.append(math.sqrt(float(np.sum(g_true[win] ** 2 / var_g))))
        print(f"    {v} m/s: SNR over {phases} phases " + " ".join(f"{x:4.1f}" for x in snrs)
              + f"   (per-arm count noise {np.mean(sigma_arm):.2f} N)")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer cases, 10 s of free flight")
    ap.add_argument("--noise", type=float, default=0.005, help="sensor noise [V rms] (default 0.005)")
    ap.add_argument("--sequential", action="store_true",
                    help="only the sequential-detection (CUSUM) study and the matched-filter bound")
    args = ap.parse_args()
    if args.sequential:
        sequential_study(args.noise)
        return 0
    print(f"filter + detector per frame: {bench_cost():.1f} us (target <= 50 us); "
          f"fuse_direction_flu per call: {bench_fuse_cost():.1f} us")
    phases = 2 if args.quick else 5
    print(f"\nwall impacts at yaw 0, pitch 0, sensor noise {args.noise * 1e3:.1f} mV: latency from first contact "
          f"[ms] over {phases} Nano clock phases")
    worst = 0.0
    for v in ([1, 3, 6] if args.quick else [1, 2, 3, 4, 5, 6]):
        lats, spd = [], []
        for k in range(phases):
            r = impact_case(v, 0, 0, seed=100 * v + k, noise_volts=args.noise)
            lats.append(r["hall_only"][0] if "hall_only" in r else float("inf"))
            spd.append(r["with_velocity"][3] if "with_velocity" in r else float("nan"))
        worst = max(worst, max(lats))
        print(f"  {v:3.1f} m/s: median {np.median(lats):5.2f}  max {max(lats):5.2f}   speed estimate {np.mean(spd):.2f} m/s")
    print(f"  worst latency {worst:.2f} ms (target <= 5)")
    print("\ndirection error [deg] at 2 m/s, wall normal at (yaw, pitch) in the body frame, approach along the normal:\n"
          "  hall only / with velocity prior / accelerometer at the detection instant")
    yaws = (0, 20, 45) if args.quick else (0, 15, 30, 45)
    pitches = (-45, 0, 30) if args.quick else (-45, -30, -15, 0, 15, 30)
    print("  yaw\\pitch " + " ".join(f"{p:>17d}" for p in pitches))
    e_h, e_v, e_i, lat_d = [], [], [], []
    for i, y in enumerate(yaws):
        cells = []
        for j, p in enumerate(pitches):
            r = impact_case(2.0, y, p, seed=1000 + 10 * i + j, noise_volts=args.noise)
            if "hall_only" not in r:
                cells.append(f"{'missed':>17}")
                e_h.append(float("inf"))
                continue
            e_h.append(r["hall_only"][1])
            e_v.append(r["with_velocity"][1])
            e_i.append(r["imu_err_deg"])
            lat_d.append(r["hall_only"][0])
            cells.append(f"{r['hall_only'][1]:5.1f}/{r['with_velocity'][1]:5.1f}/{r['imu_err_deg']:5.1f}")
        print(f"  {y:9d} " + " ".join(cells))
    print(f"  max error: hall only {max(e_h):.1f} deg, with velocity prior {max(e_v):.1f} deg, accelerometer "
          f"{max(e_i):.1f} deg (target <= 10); latency in these cases max {max(lat_d):.2f} ms")
    print("\noblique approach (velocity off the wall normal), 2 m/s, wall normal at yaw 20 / pitch 0 in the body:")
    for a in (10, 20, 30):
        r = impact_case(2.0, 20, 0, seed=2000 + a, noise_volts=args.noise, approach_deg=a)
        if "hall_only" in r:
            print(f"  approach {a:2d} deg off normal: hall only {r['hall_only'][1]:5.1f}, velocity prior "
                  f"{r['with_velocity'][1]:5.1f}, accelerometer {r['imu_err_deg']:5.1f} deg")
    print("\noblique approaches, 2 m/s: direction error [deg], median / max over wall-normal yaw x pitch in the body.\n"
          "  acc_*: accelerometer (ideal 1 kHz, 16 g) at detection / first sample > 3 g / mean over detection + 5 ms;\n"
          "  fused_*: companion.estimation.direction.fuse_direction_flu on that force direction, the pre-impact\n"
          "  velocity and the Hall sector; *_TRUE_*: the same on simulator ground truth (diagnostic only)")
    for wall_mu, mu_a in ((0.8, 0.8), (0.3, 0.8), (0.3, 0.3)):
        print_oblique(oblique_grid(args.quick, mu_assumed=mu_a, wall_mu=wall_mu, noise_volts=args.noise),
                      f" wall mu {wall_mu}, estimator assumes mu {mu_a}")
    print(f"\nrigid Quad, accelerometer detector (ImuImpactDetector), head-on, {phases} sampling phases: "
          "latency max [ms] / direction error max [deg]")
    for hz in (50, 250, 1000):
        cells = []
        for v in (1, 2, 3.5, 6):
            res = [imu_impact_case(v, hz, seed=k + int(10 * v)) for k in range(phases)]
            hit = [r for r in res if math.isfinite(r[0])]
            miss = len(res) - len(hit)
            cells.append(f"{v:3.1f} m/s " + (f"{max(r[0] for r in hit):5.1f}/{max(r[1] for r in hit):4.1f}" if hit else "  -  /  - ")
                         + (f" ({miss} missed)" if miss else ""))
        print(f"  IMU at {hz:4d} Hz: " + "   ".join(cells))
    dur = 10.0 if args.quick else 60.0
    t0 = time.perf_counter()
    false, max_f, max_d, rms_err, thr = free_flight(dur, noise_volts=args.noise)
    print(f"\nfree flight {dur:.0f} s (circle period pi s, then steps): false detections {false}, "
          f"largest arm force {max_f:.1f} N, largest true |deflection| {max_d * 1e3:.3f} mm, "
          f"circle tracking rms {rms_err:.3f} m, final threshold {thr:.1f} N ({time.perf_counter() - t0:.0f} s wall)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

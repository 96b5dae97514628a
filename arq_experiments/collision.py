"""Wall-collision trials of Section V-B in lockstep: `arq-sim experiment collision`.

Each trial flies the real companion (CompanionCore + OffboardSession over MAVLink bytes, Hall frames
decoded from the emulated Nano's bytes) against the emulated PX4 and the robot's dynamics with a
floor and the paper's wall at x = 2.75 m. The offline plan (the experimenter's, as in the paper)
brings the robot to the wall at the requested speed and contact pitch; the companion's detector and
supervisor never see the wall. Trials differ by their seed (IMU, mocap and Hall noise).

Two scorings (both stated in docs/results.md before their first run), judged on ground truth in the
window from the first wall contact to 6 s later. The headline `success` is the paper's (Section V-B:
the robot survives and returns to a stable hover; later touches of the wall are allowed):
  P1 no floor contact;
  P2 the tilt never reached 90 deg;
  P3 no loss of control: the autopilot stayed armed in OFFBOARD, the companion reported no failure
     and the window ran to its end;
  P4 a stable hover (slower than 0.2 m/s, within 0.15 m of the window's end position, no wall
     contact) from some time <= 5 s after the first contact to the end of the window.
`success_strict` keeps the original criteria:
  S1 the companion detected the impact (Hall for ARQ, IMU for Quad) within 50 ms of the first contact;
  S2 the tilt never exceeded 90 deg;
  S3 no floor contact;
  S4 no second wall contact after the first contact ended (separated for more than 50 ms);
  S5 within 3 s of the first contact the robot is within 0.15 m of the recovery setpoint (eq. 17)
     and slower than 0.2 m/s, and stays so until the end of the window.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from enum import Enum
from collections.abc import Callable, Sequence
from typing import Any, TYPE_CHECKING

import numpy as np

from companion.config import default_config
from companion.control.trajectory import WallApproach
from arq_contracts.errors import UserError
from arq_contracts.types import GRAVITY_M_S2
from arq_experiments.limits import (
    COLLISION_ANGLE_DEG, COLLISION_SPEED_M_S, COMPANION_STATES, CONSECUTIVE, FRICTION_LAWS, TRIALS, WALL_MU_MAX,
)
from arq_experiments.runner import LockstepRun

if TYPE_CHECKING:
    import argparse
    from matplotlib.figure import Figure
    from sim_bridge.dynamics.params import RobotParams

log = logging.getLogger(__name__)

WALL_X_M = 2.75
WINDOW_S = 6.0
SETTLE_LIMIT_S = 3.0
SETTLE_POS_M = 0.15
SETTLE_VEL_M_S = 0.2
DETECT_MAX_S = 0.05
SEPARATION_S = 0.05
HOVER_LIMIT_S = 5.0  # P4: hover reached at most this long after the first contact (>= 1 s of the window)
HOVER_POS_M = 0.15  # P4: within this of the position at the window's end ...
HOVER_VEL_M_S = 0.2  # ... and slower than this


class Criterion(str, Enum):
    """One pass/fail criterion of a trial (docs/results.md); the value is its JSON key."""

    P1_NO_FLOOR = "P1_no_floor_contact"
    P2_TILT = "P2_tilt_below_90deg"
    P3_CONTROL = "P3_no_loss_of_control"
    P4_HOVER = "P4_stable_hover"
    S1_DETECTED = "S1_detected_within_50ms"
    S2_TILT = "S2_tilt_below_90deg"
    S3_NO_FLOOR = "S3_no_floor_contact"
    S4_ONE_CONTACT = "S4_no_second_wall_contact"
    S5_RECOVERED = "S5_settled_at_setpoint_within_3s"


PAPER_LIKE = (Criterion.P1_NO_FLOOR, Criterion.P2_TILT, Criterion.P3_CONTROL, Criterion.P4_HOVER)
STRICT = (Criterion.S1_DETECTED, Criterion.S2_TILT, Criterion.S3_NO_FLOOR, Criterion.S4_ONE_CONTACT,
          Criterion.S5_RECOVERED)

PAPER_SUCCESS = {  # Section V-B, out of 10 ("fairly good" / "drops" are the paper's words for Quad)
    "arq": "10/10 in every case",
    "quad": "good within -30..+30 deg at 2 m/s, lower at -45 deg, 0/10 at 3.5 m/s",
}


@dataclass
class Trial:
    """One scored trial. `success`/`reasons`: paper-like (P1-P4); `success_strict`/`reasons_strict`: S1-S5."""

    seed: int
    success: bool
    reasons: list = field(default_factory=list)
    success_strict: bool = False
    reasons_strict: list = field(default_factory=list)
    criteria: dict = field(default_factory=dict)  # Criterion -> bool
    contact_t_s: float | None = None
    contact_speed_m_s: float | None = None
    contact_pitch_deg: float | None = None
    a_max_m_s2: float | None = None
    detection_latency_ms: float | None = None
    settle_time_s: float | None = None
    #: largest shortening of any arm in the window against its length just before the contact [mm]
    #: (ground truth at the 250 Hz control cycle; None for the rigid Quad)
    arm_compression_mm: float | None = None
    min_pitch_deg: float | None = None
    max_pitch_deg: float | None = None
    imu_saturated_samples: int = 0  # emulated Pixhawk IMU samples at its 16 g / 2000 deg/s limits
    wall_contacts: int = 0  # separate wall contacts in the window (a new one after > SEPARATION_S apart)
    min_height_m: float | None = None  # body centre, window
    max_tilt_deg: float | None = None
    max_body_rate_deg_s: float | None = None  # |omega|, window, at the control cycle
    hover_time_s: float | None = None  # P4: start of the final stable hover, after the first contact
    detector: str | None = None  # source of the first detection ("hall" | "imu"), None if none
    trace: dict | None = None
    setpoint_nwu_m: list | None = None


def plan_for(robot: str, speed: float, angle: float, yaw_deg: float = 0.0,
             robot_params: RobotParams | None = None) -> tuple[float, float]:
    """Plan point (body centre x at contact) and start x, from the robot's geometry (experimenter side).

    The cage ring of radius r0 around a motor at L e_j (45 deg from the body x axis) reaches
    (L / sqrt 2 + r0) cos(pitch) ahead of the body centre (sim_bridge/dynamics/contact.py geometry);
    at a yaw psi the leading motor is max_j cos(45 deg + j 90 deg + psi) L ahead instead of L / sqrt 2.
    The start leaves at least 0.5 s of cruise after the run-up. robot_params: None for Table I's robot.
    """
    from sim_bridge.dynamics import ARQ, QUAD

    p = robot_params if robot_params is not None else (ARQ if robot == "arq" else QUAD)
    if yaw_deg:
        ahead = p.arm_length_m * max(math.cos(math.radians(45.0 + 90.0 * j + yaw_deg)) for j in range(4))
    else:
        ahead = p.arm_length_m / math.sqrt(2)  # written as before: the seeded plan stays bit-identical
    reach = (ahead + p.cage_radius_m) * math.cos(math.radians(angle))
    plan_x = WALL_X_M - reach
    cfg = default_config(robot)
    mc = cfg.mission
    need = WallApproach.required_runup_m(speed, angle, mc.wall_accel_m_s2, mc.wall_lead_s)
    a_c = GRAVITY_M_S2 * math.tan(math.radians(angle))
    v_c = speed - 0.5 * a_c * WallApproach.effective_lead_s(speed, a_c, mc.wall_lead_s)
    start_x = min(0.0, plan_x - need - 0.5 * v_c)
    return plan_x, start_x


def robot_overrides(robot: str, params: dict | None) -> tuple[RobotParams, dict[str, float]]:
    """(RobotParams, companion [vehicle] overrides) for `robot` with RobotParams fields changed.

    What reaches the companion's model: the total mass (as the difference to Table I's, added to the
    companion's weighed mass), the maximum thrust (scaled by the per-motor ratio) and the arm length.
    k_l, b_l, the cage radius, inertia and the rest are the simulated robot's only.
    """
    import dataclasses

    from sim_bridge.dynamics import ARQ, QUAD

    base = ARQ if robot == "arq" else QUAD
    if not params:
        return base, {}
    known = sorted(f.name for f in dataclasses.fields(base) if f.name not in ("name", "compliant"))
    bad = sorted(set(params) - set(known))
    if bad:
        raise UserError(f"unknown robot parameter {', '.join(bad)} (known: {', '.join(known)})")
    try:
        changes = {k: tuple(float(x) for x in v) if isinstance(v, (list, tuple)) else v if isinstance(v, str) else float(v)
                   for k, v in params.items()}  # str: a named choice (e.g. cage_contact_point), RobotParams checks it
    except (TypeError, ValueError):
        raise UserError(f"robot parameters must be numbers, got {params!r}") from None
    p = base.with_(**changes)
    veh = default_config(robot).vehicle
    vehicle = {}
    if p.mass_kg != base.mass_kg:
        vehicle["mass_kg"] = veh.mass_kg + (p.mass_kg - base.mass_kg)
    if p.max_thrust_per_motor_N != base.max_thrust_per_motor_N:
        vehicle["max_total_thrust_N"] = veh.max_total_thrust_N * p.max_thrust_per_motor_N / base.max_thrust_per_motor_N
    if p.arm_length_m != base.arm_length_m:
        vehicle["arm_length_m"] = p.arm_length_m
    return p, vehicle


def trial_walls(friction: str = "coulomb", wall_mu: float | None = None, world: list | None = None) -> list:
    """The trial's floor and wall at WALL_X_M (or `world`'s walls, from --world FILE); every wall but the
    floor gets the friction law and mu (None: Table II's / the file's).

    The floor keeps its own (Coulomb, Table II) friction whatever the wall's law.
    """
    from sim_bridge.dynamics import paper_friction
    from sim_bridge.world import default_walls

    if friction not in FRICTION_LAWS:
        raise UserError(f"--friction must be one of {', '.join(FRICTION_LAWS)}, got {friction!r}")
    if wall_mu is not None and not (math.isfinite(wall_mu) and 0.0 <= wall_mu <= WALL_MU_MAX):
        raise UserError(f"--wall-mu must be in [0, {WALL_MU_MAX:g}], got {wall_mu}")
    walls = list(world) if world is not None else default_walls(WALL_X_M)
    for i, w in enumerate(walls):
        if w.floor:
            continue
        if wall_mu is not None:
            w = w.with_(mu=float(wall_mu))
        walls[i] = paper_friction(w) if friction == "paper" else w
    return walls


def _trial_setup(robot: str, speed: float, angle: float, friction: str, wall_mu: float | None, world: list | None,
                 yaw_deg: float, params: dict | None, world_kw: dict, mission: dict | None = None,
                 companion_state: str = "autopilot", companion_mocap_velocity: str = "stream"):
    """Checked inputs -> (walls, companion config, start x, world options) of a trial (run_trial's docstring);
    mission: extra [mission] keys (the consecutive flight's wall_repeats)."""
    (v_lo, v_hi), (a_lo, a_hi) = COLLISION_SPEED_M_S, COLLISION_ANGLE_DEG
    if not v_lo <= speed <= v_hi:
        raise UserError(f"--speed must be in [{v_lo:g}, {v_hi:g}] m/s, got {speed}")
    if not a_lo <= angle <= a_hi:
        raise UserError(f"--angle must be in [{a_lo:g}, {a_hi:g}] deg, got {angle}")
    if not (math.isfinite(yaw_deg) and -180.0 <= yaw_deg <= 180.0):
        raise UserError(f"yaw must be in [-180, 180] deg, got {yaw_deg}")
    if companion_state not in COMPANION_STATES:
        raise UserError(f"--companion-state must be one of {', '.join(COMPANION_STATES)}, got {companion_state!r}")
    walls = trial_walls(friction, wall_mu, world)
    robot_params, vehicle = robot_overrides(robot, params)
    plan_x, start_x = plan_for(robot, speed, angle, yaw_deg=yaw_deg, robot_params=robot_params)
    sections = {"vehicle": vehicle} if vehicle else {}
    if companion_state != "autopilot":
        sections["estimation"] = {"state_source": companion_state, "mocap_velocity": companion_mocap_velocity}
    cfg = default_config(robot, mission={"settle_s": 1.5, "takeoff_speed_m_s": 1.0, "hover_s": WINDOW_S,
                                         "wall_speed_m_s": speed, "wall_pitch_deg": angle, "wall_plan_x_m": plan_x,
                                         **(mission or {})},
                         **sections)
    if params:
        world_kw["params"] = robot_params
    if yaw_deg:
        world_kw["start_yaw_rad"] = math.radians(yaw_deg)
    return walls, cfg, start_x, world_kw


def px4_run_tag(robot: str, speed: float, angle: float, seed: int, hits: int = 1) -> str:
    """Name of a trial's PX4 run folder (after its date and time, px4_lockstep.open_px4_run), e.g.
    px4-arq-2ms_-45deg-seed3; a consecutive flight adds its hits (px4-arq-2ms_0deg-x10-seed0)."""
    return f"px4-{robot}-{speed:g}ms_{angle:g}deg" + (f"-x{hits}" if hits > 1 else "") + f"-seed{seed}"


def run_trial(robot: str, speed: float, angle: float, seed: int, keep_trace: bool = False, friction: str = "coulomb",
              wall_mu: float | None = None, world: list | None = None, yaw_deg: float = 0.0, params: dict | None = None,
              autopilot: str = "emulated", px4_dir: str | None = None,
              observe: Callable[[LockstepRun], object] | None = None, px4_run_dir: str | None = None,
              px4_options: dict | None = None, companion_state: str = "autopilot",
              companion_mocap_velocity: str = "stream", **world_kw: Any) -> Trial:
    """One trial against the wall with `friction` law and `wall_mu` (None: Table II's 0.8).

    companion_state: where the companion's controller and recovery take their state from
    (limits.COMPANION_STATES, the companion's [estimation].state_source): "autopilot" (its estimate) or
    "mocap" (the motion-capture stream: on the emulated autopilot the world publishes it, on PX4 the
    companion's relay forwards it). companion_mocap_velocity: its [estimation].mocap_velocity ("stream":
    the stream's own velocity; "difference": the low-passed difference of the poses).

    yaw_deg: the robot's heading relative to the wall's normal (0: two cages meet the wall, as in the
    paper). params: robot-parameter overrides, RobotParams field -> value (e.g. {"k_l_N_m": 3e3});
    the mass, maximum thrust and arm length also reach the companion's vehicle model.
    world_kw goes to the simulated world (sensitivity studies only, e.g. autopilot=...).
    autopilot "px4": real PX4 SITL (px4_dir, else $ARQ_PX4_DIR) in lockstep with the same world;
    px4_run_dir keeps PX4's run folder (console, ULog) there (px4_run_tag's name), px4_options are Px4SitlConfig fields
    (arq_experiments.px4_lockstep.open_px4_run's sitl_options). observe(run): called after every
    control cycle (read only; benchmarks record what the trial does not keep).
    """
    walls, cfg, start_x, world_kw = _trial_setup(robot, speed, angle, friction, wall_mu, world, yaw_deg, params,
                                                 world_kw, companion_state=companion_state,
                                                 companion_mocap_velocity=companion_mocap_velocity)
    obs = _Observer()

    def stop(r: LockstepRun) -> bool:
        obs.sample(r)
        if observe is not None:
            observe(r)
        fc = r.ls.world.first_wall_contact_t_s
        if fc is not None:
            return r.ls.t_s > fc + WINDOW_S
        return r.core.m.stage in ("land", "landing", "done")

    if autopilot == "px4":
        from arq_experiments.px4_lockstep import open_px4_run

        with open_px4_run(robot, "wall", cfg, seed=seed, walls=walls, start_pos_nwu_m=(start_x, 0.0, 0.0),
                          px4_dir=px4_dir, run_dir=px4_run_dir, sitl_options=px4_options,
                          run_tag=px4_run_tag(robot, speed, angle, seed), **world_kw) as run:
            res = run.run(60.0, stop=stop)
    else:
        run = LockstepRun(robot, "wall", cfg, seed=seed, walls=walls, start_pos_nwu_m=(start_x, 0.0, 0.0), **world_kw)
        res = run.run(60.0, stop=stop)
    tr = res.trace
    trial = Trial(seed=seed, success=False)
    failures = res.failures + ([run.core.failure] if run.core.failure else [])
    fc = res.first_contact_t_s
    score_window(trial, tr, fc, obs, failures, impacts=run.core.sup.impacts, p_r=run.core.sup.setpoint_nwu_m,
                 a_max_m_s2=res.max_body_accel_after_contact_m_s2, imu_saturated=run.ls.truth.imu_saturated_count,
                 compliant=run.ls.world.params.compliant)
    if keep_trace and fc is not None:
        trial.trace = figure_trace(tr, run, fc)
    return trial


def score_window(trial: Trial, tr: dict, fc: float | None, obs: "_Observer", failures: list[str], impacts: list,
                 p_r: Sequence[float] | None, a_max_m_s2: float, imu_saturated: int, compliant: bool) -> Trial:
    """Score one collision (P1-P4, S1-S5: the module docstring) into `trial`, in place, and return it.

    tr: the run's trace arrays (runner.Trace), which may go on past the window; fc: the collision's first
    wall contact (None: no contact); obs: the run's _Observer; failures: the companion's failures known by
    the end of the window; impacts: the supervisor's impacts that belong to this collision (the first is
    the detection); p_r: its recovery setpoint (eq. 17; None: none); a_max_m_s2: peak body acceleration
    from the contact on; imu_saturated: IMU samples saturated; compliant: the robot has sprung arms.
    One trial of run_trial is one window; a consecutive flight (run_flight) scores each hit with it.
    """
    companion_failed = bool(failures)
    if companion_failed:
        trial.reasons_strict.append("companion: " + "; ".join(failures))
    if fc is None:
        trial.reasons_strict.append("no wall contact")
        trial.reasons.append("no wall contact")
        trial.criteria = {c: False for c in PAPER_LIKE + STRICT}
        return trial
    t = tr["t_s"]
    # the last control-cycle sample before the first contact (<= 4 ms before it: still free flight)
    i0 = max(int(np.searchsorted(t, fc)) - 1, 0)
    trial.contact_t_s = fc
    trial.contact_speed_m_s = float(tr["vel"][i0, 0])
    trial.contact_pitch_deg = float(tr["pitch_deg"][i0])
    trial.a_max_m_s2 = float(a_max_m_s2)
    trial.imu_saturated_samples = int(imu_saturated)
    win = (t >= fc) & (t <= fc + WINDOW_S)
    trial.min_pitch_deg = float(tr["pitch_deg"][win].min())
    trial.max_pitch_deg = float(tr["pitch_deg"][win].max())
    trial.min_height_m = float(tr["pos"][win, 2].min())
    trial.max_tilt_deg = float(tr["tilt_deg"][win].max())
    trial.max_body_rate_deg_s = obs.max_rate_deg_s(fc, fc + WINDOW_S)
    arms = tr["arm_length_m"]
    if compliant:  # the rigid robot's arm coordinates are constants
        trial.arm_compression_mm = float(1e3 * (arms[i0] - arms[win].min(axis=0)).max())
    if impacts:
        trial.detection_latency_ms = 1e3 * (impacts[0].t_s - fc)
        trial.detector = impacts[0].source.value
    tw = t[win]
    wc = tr["wall_contact"][win]
    trial.wall_contacts = _contact_count(tw, wc)
    cut_short = t[-1] < fc + WINDOW_S - 0.01
    floor = bool(tr["floor_contact"][win].any())
    tilted = trial.max_tilt_deg >= 90.0

    # strict S1-S5: exactly the original criteria and their messages
    c = trial.criteria
    c[Criterion.S1_DETECTED] = bool(impacts) and trial.detection_latency_ms <= DETECT_MAX_S * 1e3
    if not c[Criterion.S1_DETECTED]:
        trial.reasons_strict.append("S1 impact not detected within 50 ms")
    c[Criterion.S2_TILT] = not tilted
    if tilted:
        trial.reasons_strict.append(f"S2 tilt reached {trial.max_tilt_deg:.0f} deg")
    c[Criterion.S3_NO_FLOOR] = not floor
    if floor:
        trial.reasons_strict.append("S3 floor contact")
    c[Criterion.S4_ONE_CONTACT] = trial.wall_contacts <= 1
    if not c[Criterion.S4_ONE_CONTACT]:
        trial.reasons_strict.append("S4 second wall contact")
    if cut_short:
        trial.reasons_strict.append(f"window cut short at {t[-1] - fc:.1f} s")
    speed_w = np.linalg.norm(tr["vel"][win], axis=1)
    if p_r is not None:
        trial.setpoint_nwu_m = [float(v) for v in p_r]
        err = np.linalg.norm(tr["pos"][win] - p_r, axis=1)
        ok = (err <= SETTLE_POS_M) & (speed_w <= SETTLE_VEL_M_S)
        trial.settle_time_s = _settle_time(tw - fc, ok)
    c[Criterion.S5_RECOVERED] = trial.settle_time_s is not None and trial.settle_time_s <= SETTLE_LIMIT_S
    if not c[Criterion.S5_RECOVERED]:
        trial.reasons_strict.append("S5 not settled at the recovery setpoint within 3 s" if trial.settle_time_s is None
                                    else f"S5 settled after {trial.settle_time_s:.2f} s")
    trial.success_strict = not trial.reasons_strict

    # paper-like P1-P4 (the headline)
    c[Criterion.P1_NO_FLOOR] = not floor
    if floor:
        t_floor = float(tw[np.argmax(tr["floor_contact"][win])] - fc)
        trial.reasons.append(f"P1 touched the floor {t_floor:.2f} s after the contact")
    c[Criterion.P2_TILT] = not tilted
    if tilted:
        trial.reasons.append(f"P2 tilted to {trial.max_tilt_deg:.0f} deg")
    lost = obs.control_lost_t_s(fc, fc + WINDOW_S)
    c[Criterion.P3_CONTROL] = not (companion_failed or cut_short or lost is not None)
    if lost is not None:
        trial.reasons.append(f"P3 autopilot left OFFBOARD/armed {lost - fc:.2f} s after the contact")
    if companion_failed:
        trial.reasons.append("P3 " + trial.reasons_strict[0])
    if cut_short:
        trial.reasons.append(f"P3 run ended {t[-1] - fc:.1f} s after the contact")
    hover = (speed_w <= HOVER_VEL_M_S) & (np.linalg.norm(tr["pos"][win] - tr["pos"][win][-1], axis=1) <= HOVER_POS_M) & ~wc
    trial.hover_time_s = _settle_time(tw - fc, hover)
    c[Criterion.P4_HOVER] = trial.hover_time_s is not None and trial.hover_time_s <= HOVER_LIMIT_S
    if not c[Criterion.P4_HOVER]:
        trial.reasons.append("P4 no stable hover at the end of the window" if trial.hover_time_s is None
                             else f"P4 stable hover only {trial.hover_time_s:.2f} s after the contact")
    trial.success = not trial.reasons
    return trial


class _Observer:
    """Ground truth the trace lacks, read after every control cycle (read only: the run is unchanged)."""

    def __init__(self):
        self.t_s: list[float] = []
        self.rate_rad_s: list[float] = []
        self.in_control: list[bool] = []

    def sample(self, r: LockstepRun) -> None:
        w = r.ls.world
        cmd = w.autopilot.commander
        self.t_s.append(w.t_s)
        omega = w.state.omega_flu_rad_s
        self.rate_rad_s.append(math.sqrt(float(omega @ omega)))
        self.in_control.append(bool(cmd.armed and cmd.mode == "OFFBOARD"))

    def _window(self, t0_s: float, t1_s: float) -> np.ndarray:
        t = np.asarray(self.t_s)
        return (t >= t0_s) & (t <= t1_s)

    def max_rate_deg_s(self, t0_s: float, t1_s: float) -> float | None:
        sel = self._window(t0_s, t1_s)
        return float(np.degrees(np.asarray(self.rate_rad_s)[sel].max())) if sel.any() else None

    def control_lost_t_s(self, t0_s: float, t1_s: float) -> float | None:
        """First time in [t0, t1] the autopilot was not armed in OFFBOARD (None: never)."""
        sel = self._window(t0_s, t1_s)
        bad = sel & ~np.asarray(self.in_control, dtype=bool)
        return float(np.asarray(self.t_s)[np.argmax(bad)]) if bad.any() else None


def _contact_count(t: np.ndarray, contact: np.ndarray) -> int:
    """Separate contacts: runs of `contact`, merged when apart by at most SEPARATION_S (chatter)."""
    n, last_contact = 0, None
    for ti, c in zip(t, contact):
        if c:
            if last_contact is None or ti - last_contact > SEPARATION_S:
                n += 1
            last_contact = ti
    return n


def _second_contact(t: np.ndarray, contact: np.ndarray) -> bool:
    """True if contact resumes after having been absent for more than SEPARATION_S."""
    return _contact_count(t, contact) > 1


def _settle_time(t_rel: np.ndarray, ok: np.ndarray) -> float | None:
    """Start of the final run of `ok` that lasts to the end of the window (None if not ok at the end)."""
    if len(ok) == 0 or not ok[-1]:
        return None
    bad = np.nonzero(~ok)[0]
    return float(t_rel[0]) if len(bad) == 0 else float(t_rel[bad[-1] + 1])


#: The settle before each approach over which the arm baselines are averaged [s] (the robot hovers at rest).
BASELINE_S = 0.5


@dataclass
class Hit:
    """One collision of a consecutive flight: its scoring (a Trial, as one single trial) and what only
    repeated hits show: where the Hall chain's zero stands before the hit."""

    index: int  # 1-based
    trial: Trial
    approach_t_s: float  # the companion began this approach
    #: per arm, L - l_j averaged over the BASELINE_S before the approach [mm]: ground truth, and the
    #: companion's filtered Hall measurement (the arm filter's zero); None for the rigid Quad
    arm_baseline_true_mm: list | None = None
    arm_baseline_measured_mm: list | None = None
    #: the Hall detector's running offset S_base and threshold on S - S_base when the approach began [N]
    hall_offset_N: float | None = None
    hall_threshold_N: float | None = None
    #: the emulated autopilot's EKF2-like estimator (None with another estimator): its accelerometer-bias
    #: estimate when the approach began (body FLU), the fewest resets any aid source had left then (EKF2
    #: stops fusing a source that runs out), and its resets and source stops from then to the end of the hit's window
    ekf_accel_bias_flu_m_s2: list | None = None
    ekf_resets_left: int | None = None
    ekf_resets: int | None = None
    ekf_sources_stopped: int | None = None


@dataclass
class _ApproachStart:
    """What a consecutive flight notes when the companion begins an approach (run_flight)."""

    t_s: float
    imu_saturated: int
    hall_offset_N: float | None
    hall_threshold_N: float | None
    ekf_accel_bias_flu_m_s2: list | None
    ekf_resets_left: int | None
    n_ekf_events: int | None


def _estimator_of(world):
    """The emulated autopilot's EKF2-like estimator, or None (mocap-held, real PX4)."""
    est = getattr(world, "estimator", None)
    return est if getattr(est, "accel_bias_flu_m_s2", None) is not None else None


@dataclass
class Flight:
    """One flight of `hits_asked` consecutive collisions (run_flight)."""

    seed: int
    hits_asked: int
    hits: list = field(default_factory=list)  # Hit, in flight order
    ended_by: str = ""  # why the flight ended, in words

    @property
    def success(self) -> bool:
        return len(self.hits) == self.hits_asked and all(h.trial.success for h in self.hits)

    @property
    def success_strict(self) -> bool:
        return len(self.hits) == self.hits_asked and all(h.trial.success_strict for h in self.hits)


def _baselines(tr: dict, t0_s: float, t1_s: float, rest_m: float | None) -> tuple[list | None, list | None]:
    """Mean L - l_j over [t0, t1] per arm [mm]: (truth, the companion's measurement); None for a rigid robot."""
    if rest_m is None:
        return None, None
    sel = (tr["t_s"] >= t0_s) & (tr["t_s"] <= t1_s)
    if not sel.any():
        return None, None
    true = 1e3 * (rest_m - tr["arm_length_m"][sel].mean(axis=0))
    meas = 1e3 * np.nanmean(tr["defl_m"][sel], axis=0)
    return [float(v) for v in true], [float(v) for v in meas]


def run_flight(robot: str, speed: float, angle: float, seed: int, hits: int, keep_going: bool = False,
               friction: str = "coulomb", wall_mu: float | None = None, world: list | None = None,
               autopilot: str = "emulated", px4_dir: str | None = None, px4_run_dir: str | None = None,
               **world_kw: Any) -> Flight:
    """`hits` consecutive collisions in one flight (Fig. 10): the companion's wall mission with
    [mission].wall_repeats = hits, flown once; after each recovery it holds the setpoint WINDOW_S, flies
    back to the start point, settles and approaches again, with the same detectors, filter and supervisor.

    Each hit is scored by score_window over its own window (its first wall contact to WINDOW_S later),
    exactly as a single trial. A hit that fails the paper-like criterion ends the flight unless
    `keep_going`; the flight also ends when the companion ends its mission (a missed impact, a timed-out
    recovery: docs/companion.md) or loses control. Arguments as run_trial's.
    """
    walls, cfg, start_x, world_kw = _trial_setup(robot, speed, angle, friction, wall_mu, world, 0.0, None, world_kw,
                                                 mission={"wall_repeats": hits})
    obs = _Observer()
    flight = Flight(seed=seed, hits_asked=hits)
    starts: list[_ApproachStart] = []

    def failures_now(r: LockstepRun) -> list[str]:
        return list(r.session.failures) + ([r.link_lost] if r.link_lost else []) + \
            ([r.core.failure] if r.core.failure else [])

    def score(r: LockstepRun, fc: float | None) -> Hit:
        w, core = r.ls.world, r.core
        st = starts[len(flight.hits)]
        impacts = [e for e in core.sup.impacts if e.t_s >= st.t_s]
        tr = r.trace.arrays()
        trial = score_window(Trial(seed=seed, success=False), tr, fc, obs, failures_now(r), impacts,
                             core.sup.setpoint_nwu_m if impacts else None, w.hit_peak_accel_m_s2,
                             w.truth().imu_saturated_count - st.imu_saturated, w.params.compliant)
        rest = float(w.params.arm_length_m) if w.params.compliant else None
        true, meas = _baselines(tr, st.t_s - BASELINE_S, st.t_s, rest)
        hit = Hit(len(flight.hits) + 1, trial, st.t_s, true, meas, st.hall_offset_N, st.hall_threshold_N,
                  st.ekf_accel_bias_flu_m_s2, st.ekf_resets_left)
        est = _estimator_of(w)
        if est is not None and st.n_ekf_events is not None:
            new = est.events[st.n_ekf_events:]
            hit.ekf_resets = sum(e.kind == "reset" for e in new)
            hit.ekf_sources_stopped = sum(e.kind == "stopped" for e in new)
        flight.hits.append(hit)
        return hit

    def stop(r: LockstepRun) -> bool:
        obs.sample(r)
        w, core = r.ls.world, r.core
        if core.wall_approaches > len(starts):  # an approach began in this cycle: watch for its hit
            w.arm_hit_tracker()
            det = getattr(core.hall, "detector", None)
            est = _estimator_of(w)
            starts.append(_ApproachStart(
                r.ls.t_s, w.truth().imu_saturated_count, getattr(det, "s_base_N", None),
                getattr(det, "threshold_N", None),
                [float(b) for b in est.accel_bias_flu_m_s2] if est is not None else None,
                min((s.resets_left for s in est.sources.values()), default=None) if est is not None else None,
                len(est.events) if est is not None else None))
        fc = w.hit_onset_t_s
        if len(starts) > len(flight.hits) and fc is not None and r.ls.t_s > fc + WINDOW_S:
            hit = score(r, fc)
            if len(flight.hits) == hits:
                flight.ended_by = f"all {hits} hits flown"
                return True
            if not hit.trial.success and not keep_going:
                flight.ended_by = f"hit {hit.index} failed: {'; '.join(hit.trial.reasons)}"
                return True
            if not hit.trial.criteria.get(Criterion.P3_CONTROL, False):
                flight.ended_by = f"hit {hit.index}: control lost"
                return True
        return core.m.stage in ("land", "landing", "done")

    t_max_s = 30.0 + 40.0 * hits  # a hit takes ~16 s of flight (approach, recovery, hold, return, settle)
    if autopilot == "px4":
        from arq_experiments.px4_lockstep import open_px4_run

        with open_px4_run(robot, "wall", cfg, seed=seed, walls=walls, start_pos_nwu_m=(start_x, 0.0, 0.0),
                          px4_dir=px4_dir, run_dir=px4_run_dir, run_tag=px4_run_tag(robot, speed, angle, seed, hits),
                          **world_kw) as run:
            run.run(t_max_s, stop=stop)
    else:
        run = LockstepRun(robot, "wall", cfg, seed=seed, walls=walls, start_pos_nwu_m=(start_x, 0.0, 0.0), **world_kw)
        run.run(t_max_s, stop=stop)
    if len(starts) > len(flight.hits):  # the flight ended inside an approach's window (or before its contact)
        score(run, run.ls.world.hit_onset_t_s)
    if not flight.ended_by:
        why = "; ".join(w for _, w in run.warnings if w.startswith("wall mission"))
        fails = failures_now(run)
        flight.ended_by = (f"the companion ended the mission after {len(flight.hits)} of {hits} hits"
                           + (f": {'; '.join(fails)}" if fails else "") + (f" ({why})" if why else ""))
    return flight


#: How a flight's entry in "trials_detail" sums up its hits (the contract's per-trial keys): the worst hit.
_WORST = {"a_max_m_s2": max, "max_arm_compression_mm": max, "wall_contacts": max, "min_height_m": min,
          "max_tilt_deg": max, "max_body_rate_deg_s": max, "settle_time_s": max, "hover_time_s": max,
          "detection_latency_ms": max, "imu_saturated_samples": sum}


def hit_detail(hit: Hit) -> dict:
    """One entry of a flight's "hits": trial_detail of the hit's scoring plus the hit's own fields."""
    return {"hit": hit.index, **trial_detail(hit.trial), "approach_t_s": hit.approach_t_s,
            "arm_baseline_true_mm": hit.arm_baseline_true_mm, "arm_baseline_measured_mm": hit.arm_baseline_measured_mm,
            "hall_offset_N": hit.hall_offset_N, "hall_threshold_N": hit.hall_threshold_N,
            "ekf_accel_bias_flu_m_s2": hit.ekf_accel_bias_flu_m_s2, "ekf_resets_left": hit.ekf_resets_left,
            "ekf_resets": hit.ekf_resets, "ekf_sources_stopped": hit.ekf_sources_stopped}


def _mean_arms(v: list | None) -> float | None:
    return float(np.mean(v)) if v is not None else None


def flight_detail(flight: Flight) -> dict:
    """A flight's entry of "trials_detail" with --consecutive N > 1 (docs/results.md, "Consecutive collisions")."""
    hits = [hit_detail(h) for h in flight.hits]
    out: dict = {"seed": flight.seed, "success": flight.success, "success_strict": flight.success_strict,
                 "hits_asked": flight.hits_asked, "hits_flown": len(hits),
                 "hits_succeeded": sum(h["success"] for h in hits),
                 "hits_succeeded_strict": sum(h["success_strict"] for h in hits), "ended_by": flight.ended_by}
    bad = next((h for h in hits if not h["success"]), None)
    bad_s = next((h for h in hits if not h["success_strict"]), None)
    short = None if len(hits) == flight.hits_asked else f"flew {len(hits)} of {flight.hits_asked} hits ({flight.ended_by})"
    out["failure_reason"] = f"hit {bad['hit']}: {bad['failure_reason']}" if bad else short
    out["failure_reason_strict"] = f"hit {bad_s['hit']}: {bad_s['failure_reason_strict']}" if bad_s else short
    out["criteria"] = {c.value: bool(hits) and all(h["criteria"][c.value] for h in hits) for c in PAPER_LIKE + STRICT}
    for key, agg in _WORST.items():
        vals = [h[key] for h in hits]
        out[key] = agg(vals) if vals and all(v is not None for v in vals) else None
    first = hits[0] if hits else {}
    for key in ("contact_t_s", "contact_speed_m_s", "contact_pitch_deg"):
        out[key] = first.get(key)  # the flight's first collision
    pr = [h["pitch_range_deg"] for h in hits if h["pitch_range_deg"][0] is not None]
    out["pitch_range_deg"] = [min(p[0] for p in pr), max(p[1] for p in pr)] if pr else [None, None]
    dets = {h["detector"] for h in hits}
    out["detector"] = dets.pop() if len(dets) == 1 else "mixed"
    # drift over the flight: last hit flown against the first
    b = [_mean_arms(h["arm_baseline_measured_mm"]) for h in hits]
    bt = [_mean_arms(h["arm_baseline_true_mm"]) for h in hits]
    lat = [h["detection_latency_ms"] for h in hits]
    out["drift"] = {
        "arm_baseline_measured_mm": b[-1] - b[0] if b and None not in (b[0], b[-1]) else None,
        "arm_baseline_true_mm": bt[-1] - bt[0] if bt and None not in (bt[0], bt[-1]) else None,
        "arm_baseline_error_max_mm": max((abs(m - t) for m, t in zip(b, bt) if m is not None and t is not None),
                                         default=None),
        "detection_latency_ms": lat[-1] - lat[0] if lat and None not in (lat[0], lat[-1]) else None,
    }
    out["hits"] = hits
    return out


def per_hit_summary(flights: list[Flight], n: int) -> list[dict]:
    """Aggregates by hit index over the flights: does hit k differ from hit 1? Lists are per flight (None: not flown)."""
    rows = []
    for k in range(n):
        hs = [f.hits[k] if k < len(f.hits) else None for f in flights]
        d = [hit_detail(h) if h is not None else None for h in hs]

        def col(key, d=d):
            return [x[key] if x is not None else None for x in d]

        rows.append({"hit": k + 1, "flown": sum(h is not None for h in hs),
                     "successes": sum(bool(x and x["success"]) for x in d),
                     "successes_strict": sum(bool(x and x["success_strict"]) for x in d),
                     "detection_latency_ms": col("detection_latency_ms"), "detector": col("detector"),
                     "a_max_m_s2": col("a_max_m_s2"), "settle_time_s": col("settle_time_s"),
                     "hover_time_s": col("hover_time_s"), "contact_pitch_deg": col("contact_pitch_deg"),
                     "max_arm_compression_mm": col("max_arm_compression_mm"),
                     "arm_baseline_true_mm": [_mean_arms(x["arm_baseline_true_mm"]) if x else None for x in d],
                     "arm_baseline_measured_mm": [_mean_arms(x["arm_baseline_measured_mm"]) if x else None for x in d],
                     "hall_offset_N": col("hall_offset_N"), "hall_threshold_N": col("hall_threshold_N"),
                     "ekf_resets": col("ekf_resets"), "ekf_resets_left": col("ekf_resets_left")})
    return rows


def collision_experiment(robot: str, speed: float, angle: float, trials: int, seed: int = 0,
                         keep_first_trace: bool = False, friction: str = "coulomb",
                         wall_mu: float | None = None, world: list | None = None, autopilot: str = "emulated",
                         px4_dir: str | None = None, estimator: str | None = None, consecutive: int = 1,
                         keep_going: bool = False, companion_state: str = "autopilot",
                         px4_log: str | None = None) -> tuple[dict, list]:
    """`trials` seeded trials (seed, seed+1, ...) -> (docs/architecture.md s.6 JSON summary + "friction", "wall_mu"; trials).

    estimator: the emulated autopilot's (limits.ESTIMATORS; None: the world's default).
    consecutive > 1: each trial is one flight of that many collisions (run_flight; keep_going: score
    every hit flown, not only up to the first failure); the results are Flights and the summary is
    consecutive_summary's. 1: single collisions, exactly as ever.
    companion_state: the companion's state source (run_trial).
    px4_log: with autopilot "px4", keep each trial's PX4 run folder (console, ULog) below this folder, one per
    trial, named DATE-TIME-px4_run_tag (None: temporary folders, removed)."""
    from sim_bridge.dynamics.params import MU  # Table II

    if not TRIALS[0] <= trials <= TRIALS[1]:
        raise UserError(f"--trials must be in [{TRIALS[0]}, {TRIALS[1]}], got {trials}")
    trial_walls(friction, wall_mu, world)  # bad --friction/--wall-mu: fail before the first trial is flown
    if companion_state not in COMPANION_STATES:
        raise UserError(f"--companion-state must be one of {', '.join(COMPANION_STATES)}, got {companion_state!r}")
    if autopilot == "px4":
        from sim_bridge.px4sitl.locate import locate_px4

        locate_px4(px4_dir)  # a wrong PX4 folder: fail before the first trial too
    world_kw = estimator_option(estimator, autopilot)
    if not CONSECUTIVE[0] <= consecutive <= CONSECUTIVE[1]:
        raise UserError(f"--consecutive must be in [{CONSECUTIVE[0]}, {CONSECUTIVE[1]}], got {consecutive}")
    if consecutive > 1 and companion_state != "autopilot":
        raise UserError("--consecutive flies the companion on the autopilot's estimate only (no --companion-state)")
    px4_log = px4_log_dir(px4_log, autopilot)  # the last check: it creates the folder
    if consecutive > 1:
        flights = []
        for k in range(trials):
            t0 = time.monotonic()
            flights.append(run_flight(robot, speed, angle, seed + k, consecutive, keep_going=keep_going,
                                      friction=friction, wall_mu=wall_mu, world=world, autopilot=autopilot,
                                      px4_dir=px4_dir, px4_run_dir=px4_log, **world_kw))
            log.info("%s", flight_progress(k + 1, trials, robot, speed, angle, flights[-1], time.monotonic() - t0))
        return consecutive_summary(flights, robot, speed, angle, consecutive, keep_going, friction,
                                   float(MU if wall_mu is None else wall_mu), autopilot), flights
    results = []
    for k in range(trials):
        t0 = time.monotonic()
        results.append(run_trial(robot, speed, angle, seed + k, keep_trace=keep_first_trace and k == 0,
                                 friction=friction, wall_mu=wall_mu, world=world, autopilot=autopilot,
                                 px4_dir=px4_dir, px4_run_dir=px4_log, companion_state=companion_state, **world_kw))
        log.info("%s", trial_progress(k + 1, trials, robot, speed, angle, results[-1], time.monotonic() - t0))
    succ = sum(r.success for r in results)
    succ_strict = sum(r.success_strict for r in results)
    summary = {
        "robot": robot, "speed_m_s": speed, "angle_deg": angle, "trials": trials, "successes": succ,
        "success_rate": succ / trials,
        "a_max_m_s2": [r.a_max_m_s2 for r in results],
        "detection_latency_ms": [r.detection_latency_ms for r in results],
        "settle_time_s": [r.settle_time_s for r in results],
        "friction": friction,
        "wall_mu": float(MU if wall_mu is None else wall_mu),
        "successes_strict": succ_strict,
        "success_rate_strict": succ_strict / trials,
        "trials_detail": [trial_detail(r) for r in results],
        "autopilot": autopilot,
    }
    return summary, results


def consecutive_summary(flights: list[Flight], robot: str, speed: float, angle: float, n: int, keep_going: bool,
                        friction: str, wall_mu: float, autopilot: str) -> dict:
    """The --consecutive N > 1 JSON: the single-trial keys, a trial being one flight (its values: the worst hit,
    flight_detail), plus the hit counts, "per_hit" (per_hit_summary) and each flight's "hits"."""
    details = [flight_detail(f) for f in flights]
    trials = len(flights)
    succ = sum(f.success for f in flights)
    succ_strict = sum(f.success_strict for f in flights)
    flown = sum(d["hits_flown"] for d in details)
    hit_succ = sum(d["hits_succeeded"] for d in details)
    hit_succ_strict = sum(d["hits_succeeded_strict"] for d in details)
    return {
        "robot": robot, "speed_m_s": speed, "angle_deg": angle, "trials": trials, "successes": succ,
        "success_rate": succ / trials,
        "a_max_m_s2": [d["a_max_m_s2"] for d in details],
        "detection_latency_ms": [d["detection_latency_ms"] for d in details],
        "settle_time_s": [d["settle_time_s"] for d in details],
        "friction": friction, "wall_mu": wall_mu,
        "successes_strict": succ_strict, "success_rate_strict": succ_strict / trials,
        "trials_detail": details,
        "autopilot": autopilot,
        "consecutive": n, "keep_going": keep_going,
        "hits_asked": n * trials, "hits_flown": flown,
        "hit_successes": hit_succ, "hit_success_rate": hit_succ / (n * trials),
        "hit_successes_strict": hit_succ_strict, "hit_success_rate_strict": hit_succ_strict / (n * trials),
        "per_hit": per_hit_summary(flights, n),
    }


def estimator_option(estimator: str | None, autopilot: str = "emulated") -> dict:
    """--estimator as world options ({} for None: the world's default); refused with --autopilot px4."""
    if estimator is None:
        return {}
    from arq_experiments.limits import ESTIMATORS
    from sim_bridge.autopilot.estimator import EstimatorConfig, EstimatorKind

    if estimator not in ESTIMATORS:
        raise UserError(f"--estimator must be one of {', '.join(ESTIMATORS)}, got {estimator!r}")
    if autopilot == "px4":
        raise UserError("--estimator chooses the emulated autopilot's estimator: real PX4 runs its own EKF2")
    return {"estimator": EstimatorConfig(kind=EstimatorKind(estimator))}


def _verdict(ok: bool, trial: Trial, criteria: Sequence[Criterion], reasons: list) -> str:
    """"success", or "fail" and the failed criteria ("fail S4", "fail P1, P4"; a failure no criterion names: its reason)."""
    if ok:
        return "success"
    if trial.contact_t_s is None:
        return "fail (no wall contact)"
    failed = [c.value.split("_")[0] for c in criteria if not trial.criteria.get(c, False)]
    return "fail " + ", ".join(failed) if failed else f"fail ({reasons[0] if reasons else 'no reason given'})"


def trial_progress(k: int, n: int, robot: str, speed: float, angle: float, trial: Trial, wall_s: float) -> str:
    """The progress line of trial k of n (logged at INFO as each trial ends), e.g.
    "trial 3/10: arq 2 m/s -45 deg seed 3: success (paper-like), strict fail S4, 4.1 s" (wall time)."""
    return (f"trial {k}/{n}: {robot} {speed:g} m/s {angle:g} deg seed {trial.seed}: "
            f"{_verdict(trial.success, trial, PAPER_LIKE, trial.reasons)} (paper-like), "
            f"strict {_verdict(trial.success_strict, trial, STRICT, trial.reasons_strict)}, {wall_s:.1f} s")


def flight_progress(k: int, n: int, robot: str, speed: float, angle: float, flight: Flight, wall_s: float) -> str:
    """trial_progress for a flight of consecutive collisions: its hits ok of those asked, and how it ended."""
    ok = sum(h.trial.success for h in flight.hits)
    ok_strict = sum(h.trial.success_strict for h in flight.hits)
    return (f"flight {k}/{n}: {robot} {speed:g} m/s {angle:g} deg seed {flight.seed}: {ok}/{flight.hits_asked} hits "
            f"ok (paper-like), {ok_strict} strict, {len(flight.hits)} flown ({flight.ended_by}), {wall_s:.1f} s")


def px4_log_dir(px4_log: str | None, autopilot: str = "emulated") -> str | None:
    """--px4-log DIR, created now (before the first trial; UserError naming it if it cannot be); None: PX4's
    run folders are temporary. Refused without --autopilot px4: the emulated autopilot writes no run folder."""
    from arq_contracts.cli_checks import ensure_out_dir

    if px4_log is None:
        return None
    if autopilot != "px4":
        raise UserError("--px4-log needs --autopilot px4 (it keeps real PX4's run folders: console and ULog)")
    return ensure_out_dir(px4_log, "--px4-log")


def trial_detail(trial: Trial) -> dict:
    """The trial's entry of "trials_detail" (docs/architecture.md s.6; every field documented in docs/results.md)."""
    return {
        "seed": trial.seed,
        "success": trial.success,
        "success_strict": trial.success_strict,
        "failure_reason": "; ".join(trial.reasons) or None,
        "failure_reason_strict": "; ".join(trial.reasons_strict) or None,
        "criteria": {c.value: bool(trial.criteria.get(c, False)) for c in PAPER_LIKE + STRICT},
        "a_max_m_s2": trial.a_max_m_s2,
        "max_arm_compression_mm": trial.arm_compression_mm,
        "contact_t_s": trial.contact_t_s,
        "contact_speed_m_s": trial.contact_speed_m_s,
        "contact_pitch_deg": trial.contact_pitch_deg,
        "pitch_range_deg": [trial.min_pitch_deg, trial.max_pitch_deg],
        "wall_contacts": trial.wall_contacts,
        "min_height_m": trial.min_height_m,
        "max_tilt_deg": trial.max_tilt_deg,
        "max_body_rate_deg_s": trial.max_body_rate_deg_s,
        "settle_time_s": trial.settle_time_s,
        "hover_time_s": trial.hover_time_s,
        "imu_saturated_samples": trial.imu_saturated_samples,
        "detection_latency_ms": trial.detection_latency_ms,
        "detector": trial.detector,
    }


def wall_tag(friction: str = "coulomb", wall_mu: float | None = None) -> str:
    """File-name suffix for a non-default wall ("" for the default coulomb, Table II mu), e.g. "_paper_mu0.3"."""
    return ("" if friction == "coulomb" else f"_{friction}") + ("" if wall_mu is None else f"_mu{wall_mu:g}")


def figure_trace(tr: dict, run: LockstepRun, t_contact_s: float) -> dict:
    """What plot_trial draws: the run's per-cycle trace (truth and the companion's signals, runner.Trace),
    the first wall contact, the true rest arm length (None: rigid), the normal of the wall touched first
    and which detector the supervisor acted on."""
    w = run.ls.world
    out = dict(tr)
    out["t_contact_s"] = t_contact_s
    out["arm_rest_m"] = float(w.params.arm_length_m) if w.params.compliant else None
    floors = {wl.name for wl in w.walls if wl.floor}  # touched before take-off
    by_wall = {k: v for k, v in run.ls.truth.first_contact_by_wall_t_s.items() if k not in floors}
    first = min(by_wall, key=by_wall.get) if by_wall else None
    # planes and finite walls have one normal; a pole's or a box's depends on where it was hit (None: not drawn)
    hit = next((wl for wl in w.walls if wl.name == first), None)
    n = getattr(hit, "normal_nwu", None)
    out["wall_normal_nwu"] = tuple(n) if n is not None else None
    out["wall_name"] = hit.describe() if hit is not None else None
    # the x of the plane the robot flew at, when it is one (normal +x): drawn as the wall line
    out["wall_x_m"] = (float(hit.offset_m) if n is not None and hasattr(hit, "offset_m")
                       and np.allclose(n, (1.0, 0.0, 0.0)) else None)
    impacts = run.core.sup.impacts
    out["used_detector"] = impacts[0].source.value if impacts else None
    if type(w).__module__.startswith("sim_bridge.px4sitl"):
        out["autopilot"] = "real PX4 SITL"
    else:
        est = getattr(getattr(w, "cfg", None), "estimator", None)
        out["autopilot"] = "emulated PX4" + (f", {est.kind.value} estimator" if est is not None else "")
    return out


def _scoring_line(name: str, ok: bool, reasons: list) -> str:
    return f"{name}: {'success' if ok else 'FAIL (' + '; '.join(reasons) + ')'}"


def plot_trial(trial: Trial, robot: str, speed: float, angle: float, out_dir: str, L_m: float = 0.19,
               friction: str = "coulomb", wall_mu: float | None = None) -> str:
    """trial_figure written to OUT_DIR/collision_<robot>_<speed>ms_<angle>deg[<wall>].png; returns the path.

    friction/wall_mu: the wall the trial was flown against (title and file name).
    """
    from pathlib import Path

    fig = trial_figure(trial, robot, speed, angle, L_m, friction, wall_mu)  # selects the Agg backend first
    import matplotlib.pyplot as plt

    Path(out_dir).mkdir(parents=True, exist_ok=True)
    path = str(Path(out_dir) / f"collision_{robot}_{speed:g}ms_{angle:g}deg{wall_tag(friction, wall_mu)}.png")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def trial_figure(trial: Trial, robot: str, speed: float, angle: float, L_m: float = 0.19,
                 friction: str = "coulomb", wall_mu: float | None = None) -> Figure:
    """Fig. 9-like figure of one trial (a trace kept by run_trial), on simulation time relative to the
    first wall contact; returns the matplotlib Figure.

    Left: p_x, v_x, pitch, height: truth, the companion's estimate (the autopilot's, placed at its
    time_boot_ms) and reference. Middle: arm compressions true vs measured by the companion, and the
    e_X-e_Z orientation sketch. Right: the impact direction each detector estimated against the true
    wall normal. The state and arm panels mark the first contact and the Hall and IMU detections.
    """
    import textwrap

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from arq_experiments import figures as F

    tr = trial.trace
    fc = tr["t_contact_s"]
    t = tr["t_s"] - fc
    t_est = tr["t_autopilot_s"] - fc
    win = (-0.5, 3.0)
    sel = (t >= win[0]) & (t <= win[1])
    sel_e = (t_est >= win[0]) & (t_est <= win[1])
    used = tr.get("used_detector")
    dets = (F.detections_from(F.HALL, tr["hall_impact_t_s"], tr["hall_impact_dir_nwu"], used)
            + F.detections_from(F.IMU, tr["imu_impact_t_s"], tr["imu_impact_dir_nwu"], used))

    fig = plt.figure(figsize=(16, 10.5), layout="constrained")
    gs = fig.add_gridspec(4, 3, width_ratios=(1.3, 1.1, 0.75))
    ax = [fig.add_subplot(gs[0, 0])]
    ax += [fig.add_subplot(gs[k, 0], sharex=ax[0]) for k in (1, 2, 3)]
    panels = (
        ("p_x [m] (NWU)", tr["pos"][:, 0], tr["est_pos"][:, 0], tr["ref_pos"][:, 0], F.REFERENCE),
        ("v_x [m/s] (NWU)", tr["vel"][:, 0], tr["est_vel"][:, 0], tr["ref_vel"][:, 0], F.REFERENCE),
        ("pitch [deg] (+ nose down)", tr["pitch_deg"], tr["est_pitch_deg"], tr["ref_pitch_deg"], F.ATTITUDE_SP),
        ("height z [m] (NWU)", tr["pos"][:, 2], tr["est_pos"][:, 2], tr["ref_pos"][:, 2], F.REFERENCE),
    )
    for a, (ylab, y_true, y_est, y_ref, ref_label) in zip(ax, panels):
        a.plot(t[sel], y_ref[sel], label=ref_label, **F.REFERENCE_STYLE)
        a.plot(t[sel], y_true[sel], label=F.TRUTH, **F.TRUTH_STYLE)
        a.plot(t_est[sel_e], y_est[sel_e], label=F.ESTIMATE, **F.ESTIMATE_STYLE)
        F.mark_events(a, dets, fc, t_offset_s=fc, t_range_s=win, legend_labels=a is ax[0])
        a.set_ylabel(ylab)
        a.grid(alpha=0.3)
    wall_x = tr.get("wall_x_m", WALL_X_M)
    if wall_x is not None:
        ax[0].axhline(wall_x, color="r", lw=0.8, label=f"{F.WALL} x = {wall_x:g} m")
    ax[0].set_xlim(*win)
    ax[-1].set_xlabel("t - t_contact [s] (simulation time)")
    ax[0].legend(loc="lower right", fontsize=7)
    ax[0].set_title("state: truth, companion's estimate and reference")

    zoom = (-0.02, 0.2)
    arm = fig.add_subplot(gs[0:2, 1])
    rest = tr.get("arm_rest_m")
    rigid = rest is None
    F.arm_panel(arm, t, None if rigid else rest - tr["arm_length_m"], t, tr["defl_m"], zoom, rigid)
    F.mark_events(arm, dets, fc, t_offset_s=fc, t_range_s=zoom, legend_labels=False)
    arm.set_xlabel("t - t_contact [s] (simulation time; lines as on the left)")
    arm.grid(alpha=0.3)
    if not rigid:
        arm.legend(loc="upper right", fontsize=7, ncol=2)

    sk = fig.add_subplot(gs[2:4, 1])
    _orientation_sketch(sk, tr, t, L_m, arm_marks=True, wall_x_m=wall_x)
    sk.set_aspect("equal", adjustable="datalim")  # fill the panel whatever the motion's extent
    sk.set_xlabel("e_X [m] (world x, north)")
    sk.set_ylabel("e_Z [m] (world z, up)")
    sk.set_title("orientation 0-1.5 s after contact (truth" + ("; red: wall)" if wall_x is not None else ")"))
    sm = plt.cm.ScalarMappable(cmap="viridis", norm=matplotlib.colors.Normalize(0.0, 1.5))
    fig.colorbar(sm, ax=sk, label="t - t_contact [s]", shrink=0.8)

    top, side = fig.add_subplot(gs[0:2, 2]), fig.add_subplot(gs[2:4, 2])
    F.direction_panels(top, side, tr.get("wall_normal_nwu"), F.first_per_source(dets, fc - 0.05, fc + 0.5))

    contact = (f"contact {trial.contact_speed_m_s:.2f} m/s at pitch {trial.contact_pitch_deg:+.0f} deg"
               if trial.contact_speed_m_s is not None else "no wall contact")
    wall = f"wall {friction} friction" + ("" if wall_mu is None else f", mu {wall_mu:g}")
    if tr.get("wall_name") and wall_x != WALL_X_M:  # a walls file: say what was hit
        wall += f"; first touched: {tr['wall_name']}"
    head = (f"{robot.upper()} at {speed:g} m/s into the wall, planned contact angle {angle:g} deg, "
            f"seed {trial.seed} (lockstep, {tr.get('autopilot', 'emulated PX4')}): {contact}; {wall}")
    score = [_scoring_line("paper-like scoring (P1-P4)", trial.success, trial.reasons),
             _scoring_line("strict scoring (S1-S5)", trial.success_strict, trial.reasons_strict)]
    fig.suptitle("\n".join([head] + [ln for s in score for ln in textwrap.wrap(s, 160)]), fontsize=11)
    return fig


def collision_world(world: str | None) -> list | None:
    """--world for the collision experiment: None for `wall` (the paper's, the default), a walls FILE's
    walls (the approach still flies +x to the plane x = WALL_X_M: the file says what is there).
    `empty` is refused: there would be nothing to collide with."""
    from sim_bridge.world_option import WORLD_EMPTY, WORLD_WALL, resolve_world

    if world is None or world == WORLD_WALL:
        return None
    if world == WORLD_EMPTY:
        raise UserError("--world empty: the collision experiment needs a wall (--world wall, the default, or a walls FILE)")
    return resolve_world(world)


def cli_collision(args: argparse.Namespace) -> int:
    from arq_contracts.cli import print_json
    from arq_contracts.cli_checks import ensure_out_dir

    if args.plots:
        ensure_out_dir(args.plots, "--plots")  # before the trials, not after them
    consecutive = getattr(args, "consecutive", 1)
    if getattr(args, "keep_going", False) and consecutive == 1:
        raise UserError("--keep-going needs --consecutive N with N > 1")
    if args.plots and consecutive > 1:
        raise UserError("--plots draws single collisions: use it with --consecutive 1")
    summary, results = collision_experiment(args.robot, args.speed, args.angle, args.trials, args.seed,
                                            keep_first_trace=bool(args.plots) and consecutive == 1, friction=args.friction,
                                            wall_mu=args.wall_mu, world=collision_world(args.world),
                                            autopilot=getattr(args, "autopilot", "emulated"), px4_dir=getattr(args, "px4", None),
                                            estimator=getattr(args, "estimator", None), consecutive=consecutive,
                                            keep_going=getattr(args, "keep_going", False),
                                            companion_state=getattr(args, "companion_state", "autopilot"),
                                            px4_log=getattr(args, "px4_log", None))
    if consecutive > 1:
        return _print_consecutive(args, summary)
    if args.plots:
        plot_trial(results[0], args.robot, args.speed, args.angle, args.plots, friction=args.friction,
                   wall_mu=args.wall_mu)
    if args.json:
        print_json(summary)
        return 0
    print(f"{args.robot} at {args.speed:g} m/s, {args.angle:g} deg, wall friction {summary['friction']} "
          f"mu {summary['wall_mu']:g}: {summary['successes']}/{args.trials} successes paper-like (P1-P4), "
          f"{summary['successes_strict']}/{args.trials} strict (S1-S5) (paper: {PAPER_SUCCESS[args.robot]})"
          + (" on real PX4 SITL" if summary["autopilot"] == "px4" else ""))
    for r in results:
        lat = f"{r.detection_latency_ms:5.1f} ms" if r.detection_latency_ms is not None else "   -    "
        st = f"{r.settle_time_s:4.2f} s" if r.settle_time_s is not None else "  -   "
        cs = f"{r.contact_speed_m_s:4.2f} m/s {r.contact_pitch_deg:+5.1f} deg" if r.contact_speed_m_s is not None else ""
        amax = f"{r.a_max_m_s2:6.0f}" if r.a_max_m_s2 is not None else "   -  "
        arm = f" arm -{r.arm_compression_mm:4.1f} mm" if r.arm_compression_mm is not None else ""
        hv = f"{r.hover_time_s:4.2f} s" if r.hover_time_s is not None else "  -   "
        why = "; ".join(r.reasons + [x for x in r.reasons_strict if x not in r.reasons])
        print(f"  seed {r.seed:3d} {'ok  ' if r.success else 'FAIL'} strict {'ok  ' if r.success_strict else 'FAIL'} "
              f"contact {cs} a_max {amax} m/s^2{arm} detect {lat} settle {st} hover {hv} "
              f"contacts {r.wall_contacts} pitch [{r.min_pitch_deg or 0:+.0f}, {r.max_pitch_deg or 0:+.0f}] {why}")
    return 0


def _print_consecutive(args, summary: dict) -> int:
    from arq_contracts.cli import print_json

    if args.json:
        print_json(summary)
        return 0
    n = summary["consecutive"]
    print(f"{args.robot} at {args.speed:g} m/s, {args.angle:g} deg, {n} consecutive collisions per flight: "
          f"{summary['successes']}/{summary['trials']} flights all hits ok paper-like, "
          f"{summary['hit_successes']}/{summary['hits_asked']} hits (of {summary['hits_flown']} flown), "
          f"{summary['hit_successes_strict']} strict (paper: Fig. 10, ten recoveries in one flight at -45 deg)")
    for f in summary["trials_detail"]:
        print(f"  seed {f['seed']}: {f['hits_succeeded']}/{f['hits_asked']} hits ok ({f['hits_flown']} flown); "
              f"{f['ended_by']}")
        for h in f["hits"]:
            lat = f"{h['detection_latency_ms']:5.1f} ms {h['detector']}" if h["detection_latency_ms"] is not None else "   -        "
            st = f"{h['settle_time_s']:4.2f} s" if h["settle_time_s"] is not None else "  -   "
            pc = f"{h['contact_pitch_deg']:+5.1f} deg" if h["contact_pitch_deg"] is not None else "    -    "
            amax = f"{h['a_max_m_s2']:6.0f}" if h["a_max_m_s2"] is not None else "   -  "
            arm = f" arm -{h['max_arm_compression_mm']:4.1f} mm" if h["max_arm_compression_mm"] is not None else ""
            base = _mean_arms(h["arm_baseline_measured_mm"])
            zero = f" zero {base:+5.2f} mm" if base is not None else ""
            why = "; ".join(x for x in (h["failure_reason"], h["failure_reason_strict"]) if x)
            print(f"    hit {h['hit']:2d} {'ok  ' if h['success'] else 'FAIL'} strict {'ok  ' if h['success_strict'] else 'FAIL'} "
                  f"pitch {pc} a_max {amax} m/s^2{arm}{zero} detect {lat} settle {st} {why}")
    return 0


def _orientation_sketch(sk, tr: dict, t, L_m: float, arm_marks: bool, wall_x_m: float | None = WALL_X_M) -> None:
    """Fig. 9b-like projection on the e_X-e_Z plane, 0-1.5 s after contact, colour = time.

    The arms are drawn with the constant projected length L* = L/sqrt2 (as the paper does), the
    body's e_z axis as a short black line; `arm_marks` adds small circles for the arm tips.
    """
    import matplotlib.pyplot as plt

    Ls = L_m / math.sqrt(2)
    idx = np.nonzero((t >= 0) & (t <= 1.5))[0][::30]
    cmap = plt.get_cmap("viridis")
    for n, i in enumerate(idx):
        x, z = tr["pos"][i, 0], tr["pos"][i, 2]
        th = math.radians(tr["pitch_deg"][i])
        bx = np.array([math.cos(th), -math.sin(th)])  # body x in the x-z plane (pitch + = nose down)
        bz = np.array([math.sin(th), math.cos(th)])
        c = cmap(n / max(len(idx) - 1, 1))
        a1, a2 = np.array([x, z]) + Ls * bx, np.array([x, z]) - Ls * bx
        sk.plot([a1[0], a2[0]], [a1[1], a2[1]], color=c, lw=1)
        if arm_marks:
            sk.plot(*a1, "o", ms=4, mfc="none", color=c)
            sk.plot(*a2, "o", ms=4, mfc="none", color=c)
        sk.plot(x, z, "o", ms=9 if arm_marks else 8, mfc="none", color=c)
        sk.plot([x, x + 0.06 * bz[0]], [z, z + 0.06 * bz[1]], "k-", lw=0.8)
    if wall_x_m is not None:  # None: not a plane normal to x (a walls file's pole, box, ...)
        sk.axvline(wall_x_m, color="r", lw=1.5)
    sk.set_aspect("equal")


def plot_comparison(trials: dict, speed: float, angle: float, out_dir: str, L_m: float = 0.19) -> str:
    """Fig. 11-like: ARQ and Quad at the same condition, states overlaid and both orientation sketches."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from pathlib import Path

    fig = plt.figure(figsize=(12, 6))
    ax = [fig.add_subplot(3, 2, 1), fig.add_subplot(3, 2, 3), fig.add_subplot(3, 2, 5)]
    colours = {"arq": "tab:blue", "quad": "tab:red"}
    for k, (robot, trial) in enumerate(trials.items()):
        tr = trial.trace
        t = tr["t_s"] - tr["t_contact_s"]
        sel = (t >= -0.5) & (t <= 3.0)
        for a, y in zip(ax, (tr["pos"][sel, 0], tr["vel"][sel, 0], tr["pitch_deg"][sel])):
            a.plot(t[sel], y, color=colours[robot], lw=1.5, label=robot.upper())
        sk = fig.add_subplot(2, 2, 2 + 2 * k)
        _orientation_sketch(sk, tr, t, L_m, arm_marks=False)
        sk.set_xlim(1.8, 2.8)
        sk.set_ylim(0.6, 1.4)
        sk.set_ylabel("e_Z [m]")
        sk.set_title(f"{robot.upper()}: orientation 0-1.5 s after contact")
    for a, lab in zip(ax, ("p_x [m]", "v_x [m/s]", "pitch [deg]")):
        a.axvline(0.0, color="k", ls="--", lw=0.8)
        a.set_ylabel(lab)
    ax[0].legend()
    ax[-1].set_xlabel("t - t_contact [s]")
    fig.suptitle(f"ARQ vs Quad at {speed:g} m/s, {angle:g} deg (lockstep, seed {next(iter(trials.values())).seed})")
    fig.tight_layout()
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    path = str(Path(out_dir) / f"fig11_compare_{speed:g}ms_{angle:g}deg.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


#: Section V-B's conditions: (speed m/s, contact angle deg).
PAPER_CONDITIONS = ((2.0, 0.0), (3.5, 0.0), (2.0, -45.0), (2.0, -30.0), (2.0, -15.0), (2.0, 15.0), (2.0, 30.0))


def paper_matrix(out_dir: str, trials: int = 10, seed: int = 0, robots: Sequence[str] = ("arq", "quad")) -> dict:
    """Every condition of Section V-B for both robots; writes one figure per condition and matrix.json.

    `python -m arq_experiments.collision OUT_DIR [TRIALS]` (what docs/results.md's tables come from).
    """
    import json
    from pathlib import Path

    out = {}
    for robot in robots:
        for speed, angle in PAPER_CONDITIONS:
            summary, results = collision_experiment(robot, speed, angle, trials, seed, keep_first_trace=True)
            plot_trial(results[0], robot, speed, angle, out_dir)
            summary["contact_speed_m_s"] = [r.contact_speed_m_s for r in results]
            summary["contact_pitch_deg"] = [r.contact_pitch_deg for r in results]
            summary["pitch_range_deg"] = [[r.min_pitch_deg, r.max_pitch_deg] for r in results]
            summary["imu_saturated_samples"] = [r.imu_saturated_samples for r in results]
            summary["failures"] = [r.reasons for r in results if not r.success]
            summary["failures_strict"] = [r.reasons_strict for r in results if not r.success_strict]
            out[f"{robot}_{speed:g}_{angle:g}"] = summary
            print(f"{robot} {speed:g} m/s {angle:+g} deg: {summary['successes']}/{trials} paper-like, "
                  f"{summary['successes_strict']}/{trials} strict", flush=True)
            Path(out_dir).mkdir(parents=True, exist_ok=True)
            (Path(out_dir) / "matrix.json").write_text(json.dumps(out, indent=1, allow_nan=True))
    return out


#: The paper's Section V-B outcome per (robot, speed, angle), as it states it (docs/results.md).
PAPER_OUTCOME = {("arq", s, a): "10/10" for s, a in PAPER_CONDITIONS} | {
    ("quad", 3.5, 0.0): "0/10", ("quad", 2.0, -45.0): "lower (not given)"} | {
    ("quad", 2.0, a): '"fairly good" (not given)' for a in (0.0, -30.0, -15.0, 15.0, 30.0)}


def _mean_sd(xs, fmt: str = "{:.2f}") -> str:
    import numpy as np

    v = [x for x in xs if x is not None and np.isfinite(x)]
    if not v:
        return "-"
    return f"{fmt.format(float(np.mean(v)))} ± {fmt.format(float(np.std(v)))}"


def _counted(items) -> str:
    from collections import Counter

    c = Counter(items)
    return ", ".join(f"{k} x{n}" for k, n in sorted(c.items())) if c else "-"


def matrix_markdown(matrix: dict) -> str:
    """The Section V-B table of docs/results.md from paper_matrix's matrix.json (one line per cell).

    `python -m arq_experiments.collision table MATRIX_JSON` prints it. Mean ± SD over the seeds; a_max the
    mean peak; IMU saturated samples the fewest of any seed."""
    import statistics

    cols = ["robot", "speed [m/s]", "angle [deg]", "paper", "ours, paper-like (P1-P4)", "ours, strict (S1-S5)",
            "contact speed [m/s]", "contact pitch [deg]", "a_max [m/s^2]", "detection [ms]", "settle [s]",
            "pitch range after contact [deg]", "IMU saturated samples", "wall contacts",
            "failed criteria: paper-like; strict"]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for cell in matrix.values():
        robot, v, a, n = cell["robot"], cell["speed_m_s"], cell["angle_deg"], cell["trials"]
        det = cell["trials_detail"]
        lo = min(d["pitch_range_deg"][0] for d in det)
        hi = max(d["pitch_range_deg"][1] for d in det)
        contacts = sorted({d["wall_contacts"] for d in det})
        wall = str(contacts[0]) if len(contacts) == 1 else _counted(d["wall_contacts"] for d in det)
        sat = min(d["imu_saturated_samples"] for d in det)
        failed_p = _counted(r.split()[0] for rs in cell["failures"] for r in rs)
        failed_s = _counted(r.split()[0] for rs in cell["failures_strict"] for r in rs)
        failed = "-; -" if failed_p == "-" and failed_s == "-" else f"{failed_p}; {failed_s}"
        a_max = statistics.fmean(cell["a_max_m_s2"])
        lines.append("| " + " | ".join([
            robot.upper(), f"{v:g}", f"{a:+g}", PAPER_OUTCOME.get((robot, v, a), "-"),
            f"**{cell['successes']}/{n}**", f"{cell['successes_strict']}/{n}",
            _mean_sd(cell["contact_speed_m_s"]), _mean_sd(cell["contact_pitch_deg"], "{:.1f}"), f"{a_max:.0f}",
            _mean_sd(cell["detection_latency_ms"], "{:.1f}"), _mean_sd(cell["settle_time_s"]),
            f"{lo:+.0f} .. {hi:+.0f}", str(sat), wall, failed]) + " |")
    return "\n".join(lines)


#: The wall-friction study (docs/results.md, "Sensitivity to the wall's friction law"):
#: (friction law, wall mu or None for Table II's, speed m/s, contact angle deg).
FRICTION_CONDITIONS = (
    ("coulomb", None, 2.0, 0.0), ("coulomb", None, 3.5, 0.0),
    ("paper", None, 2.0, 0.0), ("paper", None, 3.5, 0.0), ("paper", None, 2.0, -45.0), ("paper", None, 2.0, 30.0),
    ("coulomb", 0.3, 2.0, 0.0),
)


def friction_study(out_dir: str, trials: int = 10, seed: int = 0, robots: Sequence[str] = ("arq", "quad"),
                   conditions: Sequence[tuple[str, float | None, float, float]] = FRICTION_CONDITIONS) -> dict:
    """Every condition of FRICTION_CONDITIONS for both robots; writes friction_matrix.json (+ per-trial
    arm compression) and friction_2ms_0deg.png (first trial of each 2 m/s, 0 deg wall) into out_dir.

    `python -m arq_experiments.collision friction OUT_DIR [TRIALS]`.
    """
    import json
    from pathlib import Path

    out = {}
    firsts = {}
    for robot in robots:
        for friction, mu, speed, angle in conditions:
            summary, results = collision_experiment(robot, speed, angle, trials, seed, keep_first_trace=True,
                                                    friction=friction, wall_mu=mu)
            if (speed, angle) == (2.0, 0.0):
                firsts[(robot, friction, summary["wall_mu"])] = results[0]
            summary["arm_compression_mm"] = [r.arm_compression_mm for r in results]
            summary["contact_speed_m_s"] = [r.contact_speed_m_s for r in results]
            summary["contact_pitch_deg"] = [r.contact_pitch_deg for r in results]
            summary["pitch_range_deg"] = [[r.min_pitch_deg, r.max_pitch_deg] for r in results]
            summary["failures"] = [r.reasons for r in results if not r.success]
            summary["failures_strict"] = [r.reasons_strict for r in results if not r.success_strict]
            key = f"{robot}_{friction}_mu{summary['wall_mu']:g}_{speed:g}_{angle:g}"
            out[key] = summary
            print(f"{key}: {summary['successes']}/{trials} paper-like, "
                  f"{summary['successes_strict']}/{trials} strict", flush=True)
            Path(out_dir).mkdir(parents=True, exist_ok=True)
            (Path(out_dir) / "friction_matrix.json").write_text(json.dumps(out, indent=1, allow_nan=True))
    if firsts:
        plot_friction(firsts, out_dir)
    return out


def plot_friction(trials: dict, out_dir: str) -> str:
    """v_x and, for ARQ, arm 1's length change (for Quad: pitch) around the 2 m/s, 0 deg contact,
    one curve per wall; trials: {(robot, friction law, wall mu): Trial with trace}."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from pathlib import Path

    fig, ax = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    for (robot, friction, mu), trial in trials.items():
        tr = trial.trace
        t = tr["t_s"] - tr["t_contact_s"]
        sel = (t >= -0.05) & (t <= 0.4)
        col = 0 if robot == "arq" else 1
        lab = f"{friction}, mu {mu:g}: a_max {trial.a_max_m_s2:.0f} m/s^2"
        ax[0, col].plot(t[sel], tr["vel"][sel, 0], lw=1.4, label=lab)
        if robot == "arq":
            i0 = max(int(np.searchsorted(tr["t_s"], tr["t_contact_s"])) - 1, 0)
            ax[1, col].plot(t[sel], 1e3 * (tr["arm_length_m"][sel] - tr["arm_length_m"][i0])[:, 0], lw=1.4, label=lab)
        else:
            ax[1, col].plot(t[sel], tr["pitch_deg"][sel], lw=1.4, label=lab)
        ax[0, col].set_title(f"{robot.upper()} at 2 m/s, 0 deg (seed {trial.seed})")
    ax[0, 0].set_ylabel("v_x [m/s]")
    ax[1, 0].set_ylabel("arm 1 length change [mm]")
    ax[1, 1].set_ylabel("pitch [deg]")
    for a in ax.flat:
        a.axvline(0.0, color="k", ls="--", lw=0.8)
        a.legend(fontsize=8)
    for a in ax[1]:
        a.set_xlabel("t - t_contact [s]")
    fig.suptitle("wall friction law: isotropic Coulomb vs eq. (14) (along world z only)")
    fig.tight_layout()
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    path = str(Path(out_dir) / "friction_2ms_0deg.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


#: docs/results.md "Consecutive collisions": (robot, contact angle deg, estimator or None, keep going), 2 m/s, 10 hits.
CONSECUTIVE_CONDITIONS = tuple((robot, angle, est, keep) for robot in ("arq", "quad") for angle, est, keep in (
    (-45.0, None, False), (-45.0, None, True), (0.0, None, False), (0.0, "mocap", False)))


def consecutive_study(out_dir: str, trials: int = 3, seed: int = 0, hits: int = 10) -> dict:
    """CONSECUTIVE_CONDITIONS, `trials` flights of `hits` collisions each; one JSON per condition in out_dir.

    `python -m arq_experiments.collision consecutive OUT_DIR [FLIGHTS]` (`make consecutive`)."""
    import json
    from pathlib import Path

    Path(out_dir).mkdir(parents=True, exist_ok=True)
    out = {}
    for robot, angle, est, keep in CONSECUTIVE_CONDITIONS:
        summary, _ = collision_experiment(robot, 2.0, angle, trials, seed, estimator=est, consecutive=hits,
                                          keep_going=keep)
        name = f"{robot}_2ms_{angle:g}deg_n{hits}" + ("_keep_going" if keep else "") + (f"_{est}" if est else "")
        (Path(out_dir) / f"{name}.json").write_text(json.dumps(summary, allow_nan=True))
        out[name] = summary
        print(f"{name}: {summary['hit_successes']}/{summary['hits_asked']} hits paper-like "
              f"({summary['hits_flown']} flown), {summary['hit_successes_strict']} strict", flush=True)
    return out


if __name__ == "__main__":
    import sys

    if sys.argv[1] == "table":
        import json

        print(matrix_markdown(json.loads(open(sys.argv[2]).read())))
    elif sys.argv[1] == "consecutive":
        consecutive_study(sys.argv[2], int(sys.argv[3]) if len(sys.argv) > 3 else 3)
    elif sys.argv[1] == "friction":
        friction_study(sys.argv[2], int(sys.argv[3]) if len(sys.argv) > 3 else 10)
    else:
        paper_matrix(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 10)

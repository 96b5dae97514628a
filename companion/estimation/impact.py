"""Hall-based impact detection and characterization, from the filtered arm states (no I/O, no clock).

Force per arm (eq. 6, Kelvin-Voigt): f_j = k_l * delta_j + b_l * ddelta_j/dt, delta_j = L - l_j, along
-e_j (positive when the arm is pushed in).

What the arms feel (measured on sim_bridge.dynamics, docs/hall.md):
- In free flight almost nothing: rotor thrust is perpendicular to the arms, and a body acceleration a
  loads arm j by -m_a a.e_j, equal and opposite on opposite arms (e_3 = -e_1, e_4 = -e_2).
- In a wall contact the cage pushes its arm in, but only the axial share of the contact force goes
  through the spring-damper (the joint takes the rest rigidly), so the arms move little (1-4 mm at
  1-6 m/s) and the force builds over milliseconds; the decelerating body also pushes the opposite arms
  in by inertia.
Hence the statistics, all free of the body's inertial loads:
  pair forces  g_13 = f_1 + f_3, g_24 = f_2 + f_4 (the contact's axial force on the loaded arm of each pair)
  total        S = g_13 + g_24 = sum_j f_j
Detection: S - S_base > max(min_threshold_N, k_sigma * sigma_S) on confirm_frames consecutive frames.
S_base and sigma_S are slow running estimates (time constant noise_tau_s) of the offset (calibration
error, Hall drift with temperature, sustained yaw-rate loads) and of the noise of S, frozen during a
contact: the threshold follows the real sensor noise instead of a number tuned on one robot. After an
event the detector re-arms once S - S_base stayed below rearm_fraction * threshold for rearm_time_s,
or once a block of rearm_time_s had its mean below rearm_fraction * threshold and no sample above the
threshold. The second rule keeps a detector whose noise prior was far too low (a warm-up false alarm,
noise estimate frozen while disarmed) from staying disarmed for good; a contact keeps the mean high.

Direction (unit vector, centre -> contact, as ImpactEvent documents):
- Hall only: per pair the loaded arm (the one facing the approach when the velocity is known, else
  the one with the larger force) carries g along -e_j; the
  normal n solves n || sum g_j e_j / (e_j . n) (fixed point; exact for a contact on one arm's axis
  and for a symmetric two-arm contact). It lies in the body xy plane: the arms cannot see pitch, and
  a one-arm contact reads as along that arm (up to 45 deg yaw error).
- With the vehicle velocity: a robot hits what it flies into, so the approach direction in the body
  frame is the prior, kept if it lies within the loaded arms' normal cone (+-45 deg in yaw about a
  single loaded arm, the sector between two) and otherwise projected onto the cone's edge.
Magnitude: contact normal force sum g_j / (e_j . n). Speed: the largest approach speed along n of
the velocities of the last prior_window_s (the pre-impact speed; the contact only slows the robot);
0 (unknown) without velocity: the arm rates at detection are a small fraction of it.
"""
from __future__ import annotations

import collections
import math
from dataclasses import dataclass
from collections.abc import Sequence

from arq_contracts.errors import require_positive
from companion.rotation import quat_rotate, quat_rotate_inv, unit3  # noqa: F401 (imu_impact imports quat_rotate from here)
from arq_contracts.types import ARM_DIRS_FLU, N_ARMS, ArmState, ImpactEvent, ImpactSource

_E = [tuple(float(c) for c in row) for row in ARM_DIRS_FLU]
_ARM_YAW = [math.atan2(e[1], e[0]) for e in _E]  # 45, -45, -135, 135 deg


@dataclass(frozen=True)
class ImpactConfig:
    """Detector parameters (SI units). k_l, b_l: Table II. Threshold rationale: docs/hall.md."""

    k_l_N_m: float = 5.0e3
    b_l_N_s_m: float = 90.0
    #: Threshold on S - S_base in noise standard deviations (Gaussian tail ~1e-9 per frame).
    k_sigma: float = 6.0
    #: Floor of the threshold [N] (keeps a quantization-only, noise-free channel from firing on 1 count).
    min_threshold_N: float = 3.0
    #: Prior noise of S [N] until the running estimate has seen data (1.4 N at 5 mV, q = 0.05).
    sigma_prior_N: float = 1.5
    #: Time constant of the running offset and noise estimates [s].
    noise_tau_s: float = 2.0
    confirm_frames: int = 1
    #: Arm pairs whose force exceeds this share of the largest pair force count as in contact.
    contact_share: float = 0.25
    rearm_fraction: float = 0.5
    rearm_time_s: float = 0.3
    #: Below this speed the velocity prior is ignored [m/s].
    min_prior_speed_m_s: float = 0.3
    #: The velocity prior is the one this long before detection [s] (the contact has already slowed
    #: the robot by then); the speed is the largest approach speed within the window.
    prior_window_s: float = 0.02
    #: Cage radius r_0 [m] (Table I: 0.11), for the contact point.
    cage_radius_m: float = 0.11

    def __post_init__(self) -> None:
        for name in ("k_l_N_m", "b_l_N_s_m", "k_sigma", "min_threshold_N", "sigma_prior_N", "noise_tau_s",
                     "rearm_time_s", "cage_radius_m"):
            require_positive(name, getattr(self, name))
        if self.confirm_frames < 1:
            raise ValueError("confirm_frames must be >= 1")


def arm_forces_N(arm: ArmState, cfg: ImpactConfig) -> list[float]:
    """Spring + damper force on each arm [N], positive when compressed (eq. 6)."""
    return [cfg.k_l_N_m * arm.deflection_m[j] - cfg.b_l_N_s_m * arm.rate_m_s[j] for j in range(N_ARMS)]


def hall_direction_flu(forces_N: Sequence[float], arms: Sequence[int]) -> tuple[float, float, float]:
    """Contact direction from the arm forces alone (body FLU, unit, in the xy plane).

    The normal force F_n along n loads arm j with F_n,j (e_j . n); if all contacted arms see the same
    plane, n is parallel to sum_j F_n,j e_j = sum_j f_j e_j / (e_j . n). Solved by fixed-point
    iteration from the plain sum (converges in a few steps; for one arm it is e_j).
    """
    n = unit3([sum(forces_N[j] * _E[j][i] for j in arms) for i in range(3)])
    if n is None:
        return _E[arms[0]]
    for _ in range(4):
        acc = [0.0, 0.0, 0.0]
        for j in arms:
            c = max(_E[j][0] * n[0] + _E[j][1] * n[1], 0.2)
            for i in range(2):
                acc[i] += forces_N[j] * _E[j][i] / c
        n = unit3(acc) or n
    return n


def constrain_to_arm_cone(prior_flu: Sequence[float], arms: Sequence[int],
                          forces_N: Sequence[float]) -> tuple[float, float, float]:
    """Keep the body-frame prior direction if its yaw is within +-45 deg of the loaded arms, else clip.

    The cone is the yaw range of normals for which the loaded arms are the robot's extreme points:
    [yaw_min - 45, yaw_max + 45] over the contacted arms (adjacent arms: the sector between them).
    """
    yaw_p = math.atan2(prior_flu[1], prior_flu[0])
    horiz = math.hypot(prior_flu[0], prior_flu[1])
    jmax = max(arms, key=lambda j: forces_N[j])
    # Yaw of each loaded arm relative to the most loaded one, unwrapped to (-pi, pi].
    rel = [math.remainder(_ARM_YAW[j] - _ARM_YAW[jmax], 2 * math.pi) for j in arms]
    lo = min(rel) - math.pi / 4
    hi = max(rel) + math.pi / 4
    if len(arms) > 1:  # two loaded arms: the normal lies between them
        lo, hi = min(rel), max(rel)
    d = math.remainder(yaw_p - _ARM_YAW[jmax], 2 * math.pi)
    d_c = min(max(d, lo), hi)
    if horiz < 1e-9:
        return prior_flu
    yaw = _ARM_YAW[jmax] + d_c
    return (horiz * math.cos(yaw), horiz * math.sin(yaw), prior_flu[2])


class HallImpactDetector:
    """update(arm_state, q_wxyz, vel_nwu_m_s=None, pos_nwu_m=None) -> ImpactEvent | None, once per frame."""

    def __init__(self, config: ImpactConfig | None = None) -> None:
        self.cfg = config or ImpactConfig()
        self.last_forces_N: list[float] = [0.0] * N_ARMS
        #: Running offset and variance of S, and the last detection statistic S - S_base [N].
        self.s_base_N = 0.0
        self.s_var_N2 = self.cfg.sigma_prior_N**2
        self.last_stat_N = 0.0
        self._vel_hist: collections.deque = collections.deque(maxlen=256)
        self.reset()

    def reset(self) -> None:
        """Forget the contact state (after a filter restart); the noise estimates are kept."""
        self._count = 0
        self._armed = True
        self._quiet_since: float | None = None
        self._block_start_disarmed()
        self._t_prev: float | None = None
        if hasattr(self, "_vel_hist"):
            self._vel_hist.clear()

    def _block_start_disarmed(self, t_s: float | None = None) -> None:
        # Block of disarmed frames for the mean re-arm rule: start time, sum and count of z, its max.
        self._blk_t0, self._blk_sum, self._blk_n, self._blk_max = t_s, 0.0, 0, -math.inf

    @property
    def threshold_N(self) -> float:
        """Current detection threshold on S - S_base [N]."""
        return max(self.cfg.min_threshold_N, self.cfg.k_sigma * math.sqrt(self.s_var_N2))

    def update(self, arm: ArmState, q_wxyz: Sequence[float], vel_nwu_m_s: Sequence[float] | None = None,
               pos_nwu_m: Sequence[float] | None = None) -> ImpactEvent | None:
        cfg = self.cfg
        k, b = cfg.k_l_N_m, cfg.b_l_N_s_m
        faulty = arm.faulty
        d, r = arm.deflection_m, arm.rate_m_s
        f = [0.0 if faulty[0] else k * d[0] - b * r[0], 0.0 if faulty[1] else k * d[1] - b * r[1],
             0.0 if faulty[2] else k * d[2] - b * r[2], 0.0 if faulty[3] else k * d[3] - b * r[3]]
        self.last_forces_N = f
        t = arm.t_s
        if vel_nwu_m_s is not None:
            hist = self._vel_hist
            hist.append((t, vel_nwu_m_s))
            window = cfg.prior_window_s
            while hist and t - hist[0][0] > window:
                hist.popleft()
        if arm.stale:
            self._count = 0
            return None
        dt = 0.0 if self._t_prev is None else min(max(t - self._t_prev, 0.0), 0.1)
        self._t_prev = t
        z = f[0] + f[1] + f[2] + f[3] - self.s_base_N
        self.last_stat_N = z
        thr = max(cfg.min_threshold_N, cfg.k_sigma * math.sqrt(self.s_var_N2))  # threshold_N, inline
        if not self._armed:
            if z < cfg.rearm_fraction * thr:
                if self._quiet_since is None:
                    self._quiet_since = arm.t_s
                elif arm.t_s - self._quiet_since >= cfg.rearm_time_s:
                    self._armed = True
                    self._quiet_since = None
            else:
                self._quiet_since = None
            if self._blk_t0 is None:
                self._blk_t0 = arm.t_s
            self._blk_sum += z
            self._blk_n += 1
            self._blk_max = max(self._blk_max, z)
            if arm.t_s - self._blk_t0 >= cfg.rearm_time_s:
                if self._blk_sum / self._blk_n < cfg.rearm_fraction * thr and self._blk_max <= thr:
                    self._armed = True
                    self._quiet_since = None
                self._block_start_disarmed()
            return None
        if z > thr:
            self._count += 1
            if self._count >= cfg.confirm_frames:
                self._count = 0
                self._armed = False
                self._quiet_since = None
                self._block_start_disarmed()
                return self._characterize(arm, f, q_wxyz, vel_nwu_m_s, pos_nwu_m)
            return None
        self._count = 0
        # Quiet frame: track the offset and the noise (each sample clipped so outliers cannot inflate it).
        a = dt / cfg.noise_tau_s if dt > 0 else 0.0
        self.s_base_N += a * z
        zc = min(z * z, thr * thr)
        self.s_var_N2 += a * (zc - self.s_var_N2)
        return None

    def _characterize(self, arm, f, q_wxyz, vel_nwu_m_s, pos_nwu_m) -> ImpactEvent:
        cfg = self.cfg
        vels = [v for _, v in self._vel_hist] if vel_nwu_m_s is not None else []
        u = None  # approach direction in the body frame, from the oldest velocity in the window
        if vels:
            v_flu = quat_rotate_inv(q_wxyz, vels[0])
            if math.sqrt(sum(c * c for c in v_flu)) >= cfg.min_prior_speed_m_s:
                u = unit3(v_flu)
        # Per opposite pair the inertial loads cancel in the sum. The loaded arm of the pair is the one
        # facing the approach when the velocity is known (robust), else the one with the larger force
        # (early in a contact the two differ by little more than the noise).
        pairs = []
        for a, b in ((0, 2), (1, 3)):
            g = f[a] + f[b]
            face = (_E[a][0] * u[0] + _E[a][1] * u[1]) if u is not None else 0.0
            if abs(face) > 0.1:
                j = a if face > 0 else b
            else:
                j = a if f[a] >= f[b] else b
            pairs.append((g, j))
        gmax = max(g for g, _ in pairs)
        loaded = [(g, j) for g, j in pairs if g > 0.0 and g >= cfg.contact_share * gmax]
        arms = [j for _, j in loaded]
        force_on = [0.0] * N_ARMS
        for g, j in loaded:
            force_on[j] = g
        n = hall_direction_flu(force_on, arms)
        if u is not None:
            n = unit3(constrain_to_arm_cone(u, arms, force_on)) or n
        cos = [max(_E[j][0] * n[0] + _E[j][1] * n[1] + _E[j][2] * n[2], 0.3) for j in arms]
        force = sum(force_on[j] / c for j, c in zip(arms, cos))
        n_nwu = unit3(quat_rotate(q_wxyz, n)) or n
        speed = 0.0
        for v in vels:
            speed = max(speed, sum(float(v[i]) * n_nwu[i] for i in range(3)))
        contact = None
        if pos_nwu_m is not None:
            # Mean of the loaded cages' extreme points in the direction n.
            acc = [0.0, 0.0, 0.0]
            for j in arms:
                tip = [arm.length_m[j] * _E[j][i] + cfg.cage_radius_m * n[i] for i in range(3)]
                w = quat_rotate(q_wxyz, tip)
                for i in range(3):
                    acc[i] += w[i] / len(arms)
            contact = tuple(float(pos_nwu_m[i]) + acc[i] for i in range(3))
        return ImpactEvent(
            t_s=arm.t_s,
            source=ImpactSource.HALL,
            direction_flu=tuple(n),
            direction_nwu=tuple(n_nwu),
            arms=tuple(sorted(j + 1 for j in arms)),
            force_N=float(force),
            speed_m_s=float(speed),
            contact_pos_nwu_m=contact,
        )

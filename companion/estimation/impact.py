"""Hall-based impact detection and characterization, from the filtered arm states (no I/O, no clock).

Force per arm (eq. 6, Kelvin-Voigt): f_j = k_l * delta_j + b_l * ddelta_j/dt, delta_j = L - l_j, along
-e_j (positive when the arm is pushed in). In free flight |f_j| stays at a few newtons (the 50 g arm's
inertia); a contact pushes the arm in at the approach speed, and the damper alone gives b_l * v = 90 N
at 1 m/s within the first millisecond.

Detection: some healthy arm has f_j > force_threshold_N and delta_j > min_deflection_m on
confirm_frames consecutive frames. After an event the detector re-arms only when every arm force has
stayed below rearm_force_N for rearm_time_s (one collision gives one event).

Direction (unit vector, centre -> contact, as ImpactEvent documents):
- Hall only: the arm forces bound the contact normal to the arms that carry them; the estimate is
  normalize(sum_j f_j e_j / (e_j . n)) iterated to a fixed point, i.e. the force-weighted normal of
  the contacted arms (exact for a one-arm contact along the arm and a symmetric two-arm contact).
- With the vehicle velocity: a robot hits what it flies into, so the approach direction in the body
  frame is the prior; it is kept if it lies within the contacted arms' normal cone (+-45 deg in yaw
  about the loaded arms) and otherwise projected onto the cone's edge. Pitch comes from the velocity
  alone (the arms lie in the body xy plane and cannot see it). docs/hall.md gives the errors of both.
Magnitude: contact normal force sum_j f_j / (e_j . n) (each arm measures only its axial share).
Speed: approach speed along n from the velocity if given, else from the arm compression rates.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from companion.errors import require_positive
from companion.types import ARM_DIRS_FLU, N_ARMS, ArmState, ImpactEvent, ImpactSource

_E = [tuple(float(c) for c in row) for row in ARM_DIRS_FLU]
_ARM_YAW = [math.atan2(e[1], e[0]) for e in _E]  # 45, -45, -135, 135 deg


@dataclass(frozen=True)
class ImpactConfig:
    """Detector parameters (SI units). k_l, b_l: Table II. Thresholds: docs/hall.md."""

    k_l_N_m: float = 5.0e3
    b_l_N_s_m: float = 90.0
    force_threshold_N: float = 20.0
    min_deflection_m: float = 0.5e-3
    confirm_frames: int = 2
    #: Arms carrying more than this share of the largest arm force count as in contact.
    contact_share: float = 0.25
    rearm_force_N: float = 5.0
    rearm_time_s: float = 0.3
    #: Below this speed the velocity prior is ignored [m/s].
    min_prior_speed_m_s: float = 0.3
    #: Cage radius r_0 [m] (Table I: 0.11), for the contact point.
    cage_radius_m: float = 0.11

    def __post_init__(self) -> None:
        for name in ("k_l_N_m", "b_l_N_s_m", "force_threshold_N", "rearm_time_s", "cage_radius_m"):
            require_positive(name, getattr(self, name))
        if self.confirm_frames < 1:
            raise ValueError("confirm_frames must be >= 1")


def quat_rotate(q_wxyz, v) -> tuple[float, float, float]:
    """Rotate body vector v by the unit quaternion q (w-first, body -> world)."""
    w, x, y, z = (float(c) for c in q_wxyz)
    vx, vy, vz = (float(c) for c in v)
    # v' = v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z)
    cx = y * vz - z * vy
    cy = z * vx - x * vz
    cz = x * vy - y * vx
    return (vx + 2.0 * (w * cx + y * cz - z * cy),
            vy + 2.0 * (w * cy + z * cx - x * cz),
            vz + 2.0 * (w * cz + x * cy - y * cx))


def quat_rotate_inv(q_wxyz, v) -> tuple[float, float, float]:
    """Rotate world vector v into the body frame (by the conjugate of q)."""
    w, x, y, z = (float(c) for c in q_wxyz)
    return quat_rotate((w, -x, -y, -z), v)


def _unit(v) -> tuple[float, float, float] | None:
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if n < 1e-12:
        return None
    return (v[0] / n, v[1] / n, v[2] / n)


def arm_forces_N(arm: ArmState, cfg: ImpactConfig) -> list[float]:
    """Spring + damper force on each arm [N], positive when compressed (eq. 6)."""
    return [cfg.k_l_N_m * arm.deflection_m[j] - cfg.b_l_N_s_m * arm.rate_m_s[j] for j in range(N_ARMS)]


def hall_direction_flu(forces_N, arms) -> tuple[float, float, float]:
    """Contact direction from the arm forces alone (body FLU, unit, in the xy plane).

    The normal force F_n along n loads arm j with F_n,j (e_j . n); if all contacted arms see the same
    plane, n is parallel to sum_j F_n,j e_j = sum_j f_j e_j / (e_j . n). Solved by fixed-point
    iteration from the plain sum (converges in a few steps; for one arm it is e_j).
    """
    n = _unit([sum(forces_N[j] * _E[j][i] for j in arms) for i in range(3)])
    if n is None:
        return _E[arms[0]]
    for _ in range(4):
        acc = [0.0, 0.0, 0.0]
        for j in arms:
            c = max(_E[j][0] * n[0] + _E[j][1] * n[1], 0.2)
            for i in range(2):
                acc[i] += forces_N[j] * _E[j][i] / c
        n = _unit(acc) or n
    return n


def constrain_to_arm_cone(prior_flu, arms, forces_N) -> tuple[float, float, float]:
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
        self._count = 0
        self._armed = True
        self._quiet_since: float | None = None
        self.last_forces_N: list[float] = [0.0] * N_ARMS

    def reset(self) -> None:
        self._count = 0
        self._armed = True
        self._quiet_since = None

    def update(self, arm: ArmState, q_wxyz, vel_nwu_m_s=None, pos_nwu_m=None) -> ImpactEvent | None:
        cfg = self.cfg
        f = arm_forces_N(arm, cfg)
        healthy = [j for j in range(N_ARMS) if not arm.faulty[j]]
        for j in range(N_ARMS):
            if arm.faulty[j]:
                f[j] = 0.0
        self.last_forces_N = f
        if arm.stale:
            self._count = 0
            return None
        fmax = max((f[j] for j in healthy), default=0.0)
        if not self._armed:
            if fmax < cfg.rearm_force_N:
                if self._quiet_since is None:
                    self._quiet_since = arm.t_s
                elif arm.t_s - self._quiet_since >= cfg.rearm_time_s:
                    self._armed = True
                    self._quiet_since = None
            else:
                self._quiet_since = None
            return None
        hit = any(f[j] > cfg.force_threshold_N and arm.deflection_m[j] > cfg.min_deflection_m for j in healthy)
        self._count = self._count + 1 if hit else 0
        if self._count < cfg.confirm_frames:
            return None
        self._count = 0
        self._armed = False
        self._quiet_since = None
        return self._characterize(arm, f, healthy, q_wxyz, vel_nwu_m_s, pos_nwu_m)

    def _characterize(self, arm, f, healthy, q_wxyz, vel_nwu_m_s, pos_nwu_m) -> ImpactEvent:
        cfg = self.cfg
        fmax = max(f[j] for j in healthy)
        arms = [j for j in healthy if f[j] > cfg.contact_share * fmax and f[j] > 0.0]
        n = hall_direction_flu(f, arms)
        speed = 0.0
        if vel_nwu_m_s is not None:
            v_flu = quat_rotate_inv(q_wxyz, vel_nwu_m_s)
            u = _unit(v_flu)
            if u is not None and math.sqrt(sum(c * c for c in v_flu)) >= cfg.min_prior_speed_m_s:
                n = _unit(constrain_to_arm_cone(u, arms, f)) or n
        cos = [max(_E[j][0] * n[0] + _E[j][1] * n[1] + _E[j][2] * n[2], 0.3) for j in arms]
        force = sum(f[j] / c for j, c in zip(arms, cos))
        n_nwu = _unit(quat_rotate(q_wxyz, n)) or n
        if vel_nwu_m_s is not None:
            speed = max(0.0, sum(float(vel_nwu_m_s[i]) * n_nwu[i] for i in range(3)))
        else:
            # The tip stops on the obstacle, so the body closes at ddelta_j/dt * (e_j . n).
            speed = max((-arm.rate_m_s[j]) * c for j, c in zip(arms, cos))
            speed = max(speed, 0.0)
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
            arms=tuple(j + 1 for j in arms),
            force_N=float(force),
            speed_m_s=float(speed),
            contact_pos_nwu_m=contact,
        )

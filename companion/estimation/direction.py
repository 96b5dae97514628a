"""Contact normal from the measured contact force direction, the approach velocity and Coulomb friction.

Pure maths, body frame (FLU), unit vectors, no I/O, no clock. Runs once per detected impact.

Model (docs/hall.md s.4). A wall with outward normal -n (n: unit vector from the robot's centre
towards the contact, as ImpactEvent.direction_* is defined) pushes the robot with
    F = -f_n (n + c t),   t = unit(v_t),  v_t = v - (v.n) n,  0 <= c <= mu,
where v is the contact point's velocity (before the impact: the robot's velocity) and c = mu while
the cage slides (Coulomb), c < mu once it sticks. So the direction a = unit(-F) (the accelerometer's
residual specific force negated, or the Hall arm force direction) is n tilted towards the sliding
direction by atan(c) in the plane spanned by n and v. Given a, v and mu (sliding), n lies on the
great circle through a and v at the angle phi = atan(mu) from a, on one of two sides:
- "away": n is a rotated by phi away from v (the approach is more than phi off the normal);
- "beyond": n is a rotated by phi towards v and past it (the approach is less than phi off the
  normal); only possible when the angle gamma between a and v is below phi.
If a and v are parallel (gamma ~ 0) the approach was along the normal (no sliding, no friction), or
exactly phi off it in an unknown plane: we return a.

`solve_normal_flu` returns both candidates; `fuse_direction_flu` picks one with the approach
velocity (v.n > 0 is required: the robot hits what it flies into) and the Hall arms' yaw sector.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from arq_contracts.types import Vec3


def _unit(v) -> tuple[float, float, float] | None:
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if n < 1e-12:
        return None
    return (v[0] / n, v[1] / n, v[2] / n)


def _dot(a, b) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def angle_rad(a: Sequence[float], b: Sequence[float]) -> float:
    """Angle between two nonzero vectors [rad] (atan2 of |a x b| and a.b: accurate near 0 and pi)."""
    ua, ub = _unit(a), _unit(b)
    if ua is None or ub is None:
        return math.nan
    cx = ua[1] * ub[2] - ua[2] * ub[1]
    cy = ua[2] * ub[0] - ua[0] * ub[2]
    cz = ua[0] * ub[1] - ua[1] * ub[0]
    return math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), _dot(ua, ub))


@dataclass(frozen=True)
class NormalCandidates:
    """Solutions of a || n + mu unit(v_t) for n (body FLU, unit). `beyond` is None when gamma >= phi.

    gamma_rad: angle between the force direction a and the approach velocity v.
    """

    away: tuple[float, float, float]
    beyond: tuple[float, float, float] | None
    gamma_rad: float


#: Below this angle between force direction and velocity [rad] the force is taken as the normal.
PARALLEL_RAD = math.radians(1.0)


def solve_normal_flu(force_dir_flu: Sequence[float], vel_flu: Sequence[float], mu: float) -> NormalCandidates:
    """Contact normal n (unit, towards the contact) from the force direction a = unit(-F_contact), the
    pre-impact velocity v (any units: only its direction matters) and the sliding friction coefficient mu.

    Exact for a sliding contact (friction mu f_n against v_t). Both in the body frame (or both in the
    world frame: the maths is frame-free).
    """
    if mu < 0 or not math.isfinite(mu):
        raise ValueError(f"mu must be finite and >= 0, got {mu!r}")
    a = _unit(force_dir_flu)
    if a is None:
        raise ValueError("force_dir_flu must be nonzero")
    u = _unit(vel_flu)
    if u is None:
        return NormalCandidates(a, None, math.nan)
    ca = _dot(a, u)
    w = _unit((u[0] - ca * a[0], u[1] - ca * a[1], u[2] - ca * a[2]))  # in-plane, from a towards v
    gamma = math.acos(max(-1.0, min(1.0, ca)))
    if w is None or gamma < PARALLEL_RAD:
        return NormalCandidates(a, None, gamma)
    phi = math.atan(mu)
    c, s = math.cos(phi), math.sin(phi)
    away = (c * a[0] - s * w[0], c * a[1] - s * w[1], c * a[2] - s * w[2])
    beyond = None
    if gamma < phi:
        beyond = (c * a[0] + s * w[0], c * a[1] + s * w[1], c * a[2] + s * w[2])
    return NormalCandidates(away, beyond, gamma)


def fuse_direction_flu(force_dir_flu: Sequence[float], vel_flu: Sequence[float], mu: float,
                       in_sector: Callable[[Vec3], bool] | None = None) -> tuple[float, float, float]:
    """One contact normal (body FLU, unit) from the force direction, the approach velocity and mu.

    Among the candidates of `solve_normal_flu` that face the approach (v.n > 0) and, when given, satisfy
    `in_sector(n) -> bool` (the Hall arms' yaw sector), take the one closest to the velocity: an
    approach closer to the normal than atan(mu) ("beyond") is preferred over a grazing one ("away").
    Falls back to the force direction when no candidate qualifies.
    """
    cand = solve_normal_flu(force_dir_flu, vel_flu, mu)
    a = _unit(force_dir_flu)
    u = _unit(vel_flu)
    options = [n for n in (cand.beyond, cand.away) if n is not None]
    if u is not None:
        options = [n for n in options if _dot(n, u) > 0.0]
    if in_sector is not None:
        options = [n for n in options if in_sector(n)]
    if not options:
        return a  # type: ignore[return-value]
    if u is None:
        return options[0]
    return max(options, key=lambda n: _dot(n, u))

"""Reference trajectories: `update(t_s) -> FlatOutput` (world NWU, m, m/s, m/s^2, yaw rad).

All are pure functions of the time passed in; each is built with the time it starts (`t0_s`), so a
phase handover can start a new trajectory exactly where the previous one ended (no reference jump).

- Hover: a fixed point.
- MinJerk: rest-to-rest quintic between two points (take-off, landing, the recovery of eq. 17).
- StepSetpoints: the step-response test of Section V-C: discrete setpoints every interval (the
  reference really jumps: that is the test).
- Circle: the planar circle of Section V-C, radius r, period T, starting at centre + (r, 0, 0) with
  the circle's velocity at once (the paper notes the tracking error caused by that discontinuity).
- WallApproach: the offline-planned collision run of Section V-B: a run-up along a horizontal
  direction to reach speed v at a planned point with acceleration g tan(pitch), so that the robot
  meets an obstacle there at the requested speed and contact pitch. The plan continues past the
  point (the robot does not know where, or whether, the wall is), then stops and holds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from collections.abc import Sequence

import numpy as np

from arq_contracts.errors import UserError
from arq_contracts.types import GRAVITY_M_S2, FlatOutput


def _v(a) -> tuple[float, float, float]:
    return (float(a[0]), float(a[1]), float(a[2]))


@dataclass(frozen=True)
class Hover:
    pos_nwu_m: tuple[float, float, float]
    yaw_rad: float = 0.0

    def update(self, t_s: float) -> FlatOutput:
        return FlatOutput(pos_nwu_m=_v(self.pos_nwu_m), yaw_rad=self.yaw_rad)

    def end_time(self) -> float:
        return -math.inf


@dataclass(frozen=True)
class MinJerk:
    """Rest-to-rest minimum-jerk move from p0 to p1 over duration_s, starting at t0_s."""

    t0_s: float
    p0_nwu_m: tuple[float, float, float]
    p1_nwu_m: tuple[float, float, float]
    duration_s: float
    yaw_rad: float = 0.0

    @staticmethod
    def at_speed(t0_s: float, p0: Sequence[float], p1: Sequence[float], speed_m_s: float, yaw_rad: float = 0.0,
                 min_duration_s: float = 0.5) -> "MinJerk":
        """Duration chosen so the peak speed (1.875 x mean) equals speed_m_s."""
        dist = float(np.linalg.norm(np.subtract(p1, p0)))
        return MinJerk(t0_s, _v(p0), _v(p1), max(min_duration_s, 1.875 * dist / speed_m_s), yaw_rad)

    def end_time(self) -> float:
        return self.t0_s + self.duration_s

    def update(self, t_s: float) -> FlatOutput:
        T = self.duration_s
        s = min(max((t_s - self.t0_s) / T, 0.0), 1.0)
        p0, p1 = _v(self.p0_nwu_m), _v(self.p1_nwu_m)  # per axis, as the array form computed it (same bits)
        d = (p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2])
        pos = 10 * s**3 - 15 * s**4 + 6 * s**5
        vel = (30 * s**2 - 60 * s**3 + 30 * s**4) / T
        acc = (60 * s - 180 * s**2 + 120 * s**3) / T**2
        return FlatOutput(pos_nwu_m=(p0[0] + pos * d[0], p0[1] + pos * d[1], p0[2] + pos * d[2]),
                          vel_nwu_m_s=(vel * d[0], vel * d[1], vel * d[2]),
                          acc_nwu_m_s2=(acc * d[0], acc * d[1], acc * d[2]), yaw_rad=self.yaw_rad)


@dataclass(frozen=True)
class StepSetpoints:
    """Hold `setpoints[k]` during [t0 + k*interval, t0 + (k+1)*interval); the last one forever."""

    t0_s: float
    setpoints_nwu_m: tuple[tuple[float, float, float], ...]
    interval_s: float
    yaw_rad: float = 0.0

    def end_time(self) -> float:
        return self.t0_s + len(self.setpoints_nwu_m) * self.interval_s

    def index(self, t_s: float) -> int:
        k = int(math.floor((t_s - self.t0_s) / self.interval_s))
        return min(max(k, 0), len(self.setpoints_nwu_m) - 1)

    def update(self, t_s: float) -> FlatOutput:
        return FlatOutput(pos_nwu_m=_v(self.setpoints_nwu_m[self.index(t_s)]), yaw_rad=self.yaw_rad)


@dataclass(frozen=True)
class Circle:
    """p(t) = c + r (cos wt, sin wt, 0), w = 2 pi / period, for `laps` laps from t0_s, then hold the start."""

    t0_s: float
    center_nwu_m: tuple[float, float, float]
    radius_m: float
    period_s: float
    laps: float = 1.0
    yaw_rad: float = 0.0

    def end_time(self) -> float:
        return self.t0_s + self.laps * self.period_s

    def update(self, t_s: float) -> FlatOutput:
        c = np.asarray(self.center_nwu_m)
        w = 2 * math.pi / self.period_s
        tau = t_s - self.t0_s
        r = self.radius_m
        if tau < 0 or tau > self.laps * self.period_s:
            ph = w * self.laps * self.period_s if tau > 0 else 0.0
            return FlatOutput(pos_nwu_m=_v(c + r * np.array([math.cos(ph), math.sin(ph), 0.0])), yaw_rad=self.yaw_rad)
        ph = w * tau
        cs, sn = math.cos(ph), math.sin(ph)
        return FlatOutput(
            pos_nwu_m=_v(c + r * np.array([cs, sn, 0.0])),
            vel_nwu_m_s=(-r * w * sn, r * w * cs, 0.0),
            acc_nwu_m_s2=(-r * w * w * cs, -r * w * w * sn, 0.0),
            yaw_rad=self.yaw_rad,
        )


def _smoothstep(u):
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


class WallApproach:
    """Offline collision plan along horizontal unit vector `direction_nwu` (default +x, north).

    Acceleration along the direction, smooth where a quadrotor cannot follow a jump (its attitude,
    i.e. its acceleration direction, has a finite rate):
      run-up   a_r sin^2(pi t / T_r): from rest to the cruise speed v_c = v - a_c lead / 2
      cruise   0
      contact  a_c = g tan(pitch) blended in over `lead_s` (smoothstep), reaching speed v and
               acceleration a_c -- the requested contact pitch -- exactly at the plan point
      after    a_c for `post_s` (until stopped if a_c < 0), a smooth brake to rest, then hold.
    Positions and velocities are integrated numerically (1 ms grid) once, at construction.
    """

    GRID_S = 1e-3

    def __init__(self, t0_s: float, start_nwu_m, plan_point_m: float, speed_m_s: float, pitch_deg: float,
                 accel_m_s2: float = 4.0, lead_s: float = 0.3, post_s: float = 0.3,
                 direction_nwu=(1.0, 0.0, 0.0), yaw_rad: float = 0.0):
        d = np.asarray(direction_nwu, dtype=float).copy()
        d[2] = 0.0
        self.dir = d / np.linalg.norm(d)
        self.t0_s = float(t0_s)
        self.start = np.asarray(start_nwu_m, dtype=float)
        self._start_t, self._dir_t = tuple(self.start.tolist()), tuple(self.dir.tolist())  # update()'s floats
        self.yaw_rad = yaw_rad
        self.speed = float(speed_m_s)
        self.a_c = GRAVITY_M_S2 * math.tan(math.radians(pitch_deg))
        self.a_r = float(accel_m_s2)
        self.lead_s = self.effective_lead_s(self.speed, self.a_c, lead_s)
        self.v_cruise = self.speed - 0.5 * self.a_c * self.lead_s
        self.post_s = post_s
        s_plan = float(plan_point_m - self.start @ self.dir)
        t, a = self._profile(0.0)
        _, s_nc, i_plan = self._integrate(t, a)
        need = s_nc[i_plan]
        if s_plan < need:
            raise UserError(
                f"wall approach: {s_plan:.2f} m to the plan point is too short for {self.speed:g} m/s at "
                f"{pitch_deg:g} deg (needs {need:.2f} m); start farther back or raise wall_accel_m_s2")
        t, a = self._profile((s_plan - need) / self.v_cruise)
        self._t, (self._v, self._s, i_plan) = t, self._integrate(t, a)
        self._a = a
        self.t_plan_rel = float(t[i_plan])

    @staticmethod
    def effective_lead_s(speed_m_s: float, a_c_m_s2: float, lead_s: float) -> float:
        """Duration of the lead segment actually flown, s.

        The contact acceleration `a_c_m_s2` (along the approach direction, m/s^2) is blended in over
        `lead_s` before the plan point, which costs 0.5 * a_c * lead of speed; for a forward (a_c > 0)
        push the lead is shortened to at most 1.6 * speed / a_c so the cruise speed
        speed - 0.5 * a_c * lead stays positive (>= 0.2 * speed). A braking plan (a_c <= 0) keeps `lead_s`.
        """
        return min(lead_s, 1.6 * speed_m_s / a_c_m_s2) if a_c_m_s2 > 0 else lead_s

    def _profile(self, t_cruise_s: float):
        """Acceleration samples on the grid; the plan point is the end of the lead segment."""
        h = self.GRID_S
        T_r = 2.0 * self.v_cruise / self.a_r
        n_r, n_c, n_l = (max(int(round(x / h)), 0) for x in (T_r, t_cruise_s, self.lead_s))
        parts = [self.a_r * np.sin(np.pi * (np.arange(n_r) + 0.5) / max(n_r, 1)) ** 2 * (T_r / h / max(n_r, 1)),
                 np.zeros(n_c),
                 self.a_c * _smoothstep((np.arange(n_l) + 0.5) / max(n_l, 1))]
        self._i_plan = n_r + n_c + n_l
        if self.a_c < 0:
            post = np.full(max(int(math.ceil(self.speed / -self.a_c / h)), 0), self.a_c)
        else:
            post = np.full(int(round(self.post_s / h)), self.a_c)
        v_end = self.speed + self.a_c * len(post) * h
        if v_end > 0:
            T_b = 2.0 * v_end / self.a_r
            n_b = max(int(round(T_b / h)), 1)
            brake = -self.a_r * np.sin(np.pi * (np.arange(n_b) + 0.5) / n_b) ** 2 * (T_b / h / n_b)
        else:
            brake = np.zeros(0)
        a = np.concatenate(parts + [post, brake])
        return np.arange(len(a) + 1) * h, a

    def _integrate(self, t, a):
        h = self.GRID_S
        v = np.concatenate([[0.0], np.cumsum(a) * h])
        v = np.maximum(v, 0.0)  # a braking plan never reverses
        s = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1])) * h])
        return v, s, self._i_plan

    @staticmethod
    def required_runup_m(speed_m_s: float, pitch_deg: float, accel_m_s2: float, lead_s: float = 0.3) -> float:
        """Distance from rest to the plan point with no cruise segment, m."""
        w = WallApproach.__new__(WallApproach)
        w.a_c = GRAVITY_M_S2 * math.tan(math.radians(pitch_deg))
        w.a_r, w.speed, w.post_s = float(accel_m_s2), float(speed_m_s), 0.0
        w.lead_s = WallApproach.effective_lead_s(w.speed, w.a_c, lead_s)
        w.v_cruise = w.speed - 0.5 * w.a_c * w.lead_s
        t, a = w._profile(0.0)
        _, s, i = w._integrate(t, a)
        return float(s[i])

    @property
    def t_plan_s(self) -> float:
        """Time at which the plan expects contact."""
        return self.t0_s + self.t_plan_rel

    def end_time(self) -> float:
        return self.t0_s + float(self._t[-1])

    def update(self, t_s: float) -> FlatOutput:
        tau = t_s - self.t0_s
        h = self.GRID_S
        if tau <= 0:
            s = v = a = 0.0
        elif tau >= self._t[-1]:
            s, v, a = float(self._s[-1]), 0.0, 0.0
        else:
            s = float(np.interp(tau, self._t, self._s))
            v = float(np.interp(tau, self._t, self._v))
            a = float(self._a[min(int(tau / h), len(self._a) - 1)])
        p0, n = self._start_t, self._dir_t  # per axis, as the array form computed it (same bits)
        return FlatOutput(pos_nwu_m=(p0[0] + s * n[0], p0[1] + s * n[1], p0[2] + s * n[2]),
                          vel_nwu_m_s=(v * n[0], v * n[1], v * n[2]), acc_nwu_m_s2=(a * n[0], a * n[1], a * n[2]),
                          yaw_rad=self.yaw_rad)

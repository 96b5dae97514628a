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

import numpy as np

from companion.errors import UserError
from companion.types import GRAVITY_M_S2, FlatOutput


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
    def at_speed(t0_s, p0, p1, speed_m_s, yaw_rad=0.0, min_duration_s=0.5) -> "MinJerk":
        """Duration chosen so the peak speed (1.875 x mean) equals speed_m_s."""
        dist = float(np.linalg.norm(np.subtract(p1, p0)))
        return MinJerk(t0_s, _v(p0), _v(p1), max(min_duration_s, 1.875 * dist / speed_m_s), yaw_rad)

    def end_time(self) -> float:
        return self.t0_s + self.duration_s

    def update(self, t_s: float) -> FlatOutput:
        T = self.duration_s
        s = min(max((t_s - self.t0_s) / T, 0.0), 1.0)
        p0 = np.asarray(self.p0_nwu_m)
        d = np.asarray(self.p1_nwu_m) - p0
        pos = 10 * s**3 - 15 * s**4 + 6 * s**5
        vel = (30 * s**2 - 60 * s**3 + 30 * s**4) / T
        acc = (60 * s - 180 * s**2 + 120 * s**3) / T**2
        return FlatOutput(pos_nwu_m=_v(p0 + pos * d), vel_nwu_m_s=_v(vel * d), acc_nwu_m_s2=_v(acc * d),
                          yaw_rad=self.yaw_rad)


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


class WallApproach:
    """Offline collision plan along horizontal unit vector `direction_nwu` (default +x, north).

    Acceleration profile along the direction (piecewise constant, so the attitude the controller asks
    for is the one a real run-up produces):
      run-up   a_r until the cruise speed v_c = v - a_c * lead, a_c = g tan(pitch)
      cruise   0 until `lead_s` before the plan point
      contact  a_c, reaching speed v exactly at the plan point (pitch there = atan(a_c / g))
      after    a_c for `post_s` (or until stopped if a_c < 0), then brake at a_r to rest, then hold.
    """

    def __init__(self, t0_s: float, start_nwu_m, plan_point_m: float, speed_m_s: float, pitch_deg: float,
                 accel_m_s2: float = 4.0, lead_s: float = 0.2, post_s: float = 0.3,
                 direction_nwu=(1.0, 0.0, 0.0), yaw_rad: float = 0.0):
        d = np.asarray(direction_nwu, dtype=float)
        d[2] = 0.0
        self.dir = d / np.linalg.norm(d)
        self.t0_s = float(t0_s)
        self.start = np.asarray(start_nwu_m, dtype=float)
        self.yaw_rad = yaw_rad
        self.speed = float(speed_m_s)
        self.a_c = GRAVITY_M_S2 * math.tan(math.radians(pitch_deg))
        self.a_r = float(accel_m_s2)
        lead = float(lead_s)
        if self.a_c > 0:  # keep a positive cruise speed when accelerating into the wall
            lead = min(lead, 0.8 * self.speed / self.a_c)
        self.lead_s = lead
        self.v_cruise = self.speed - self.a_c * lead
        s_plan = float((plan_point_m - self.start @ self.dir) if np.isscalar(plan_point_m) else
                       (np.asarray(plan_point_m) - self.start) @ self.dir)
        t_r = self.v_cruise / self.a_r
        s_r = 0.5 * self.a_r * t_r**2
        s_lead = self.v_cruise * lead + 0.5 * self.a_c * lead**2
        s_cruise = s_plan - s_r - s_lead
        if s_cruise < 0:
            raise UserError(
                f"wall approach: {s_plan:.2f} m to the plan point is too short for {self.speed:g} m/s at "
                f"{pitch_deg:g} deg (needs {s_r + s_lead:.2f} m); start farther back or raise wall_accel_m_s2")
        # knots: (time from t0, acceleration) of each constant-acceleration segment
        t_cr = s_cruise / self.v_cruise
        self.t_plan_rel = t_r + t_cr + lead
        if self.a_c < 0:
            post = self.speed / -self.a_c
        else:
            post = post_s
        v_end = self.speed + self.a_c * post
        t_brake = max(v_end, 0.0) / self.a_r
        self._segments = [(t_r, self.a_r), (t_cr, 0.0), (lead + post, self.a_c), (t_brake, -self.a_r)]
        self._table = self._integrate_knots()

    @staticmethod
    def required_runup_m(speed_m_s: float, pitch_deg: float, accel_m_s2: float, lead_s: float) -> float:
        """Distance from rest to the plan point with no cruise segment."""
        a_c = GRAVITY_M_S2 * math.tan(math.radians(pitch_deg))
        lead = min(lead_s, 0.8 * speed_m_s / a_c) if a_c > 0 else lead_s
        v_c = speed_m_s - a_c * lead
        return v_c**2 / (2 * accel_m_s2) + v_c * lead + 0.5 * a_c * lead**2

    @property
    def t_plan_s(self) -> float:
        """Time at which the plan expects contact."""
        return self.t0_s + self.t_plan_rel

    def _integrate_knots(self):
        rows, t, s, v = [], 0.0, 0.0, 0.0
        for dur, a in self._segments:
            rows.append((t, s, v, a))
            s += v * dur + 0.5 * a * dur * dur
            v += a * dur
            t += dur
        rows.append((t, s, max(v, 0.0), 0.0))
        return rows

    def end_time(self) -> float:
        return self.t0_s + self._table[-1][0]

    def update(self, t_s: float) -> FlatOutput:
        tau = t_s - self.t0_s
        if tau <= 0:
            s, v, a = 0.0, 0.0, 0.0
        else:
            row = self._table[-1]
            for r in self._table:
                if r[0] <= tau:
                    row = r
                else:
                    break
            t_k, s_k, v_k, a_k = row
            dt = tau - t_k
            s, v, a = s_k + v_k * dt + 0.5 * a_k * dt * dt, v_k + a_k * dt, a_k
            if row is self._table[-1]:
                s, v, a = s_k, 0.0, 0.0
        return FlatOutput(pos_nwu_m=_v(self.start + s * self.dir), vel_nwu_m_s=_v(v * self.dir),
                          acc_nwu_m_s2=_v(a * self.dir), yaw_rad=self.yaw_rad)

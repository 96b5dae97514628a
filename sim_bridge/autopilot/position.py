"""Position/velocity control after PX4's mc_pos_control (PositionControl.cpp), world NWU, z up.

Setpoint fields may be NaN: NaN means unset, exactly as PX4's trajectory_setpoint. Per axis, a
finite position closes the position loop (its output adds to any velocity feed-forward), a finite
velocity closes the velocity loop, a finite acceleration is feed-forward. x and y come in pairs.
Output: a thrust vector (body z direction in NWU, normalized collective thrust) and, with the yaw
setpoint, an attitude setpoint q_wxyz (body FLU -> world NWU).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from arq_contracts.types import GRAVITY_M_S2

from . import qmath as qm

NAN = float("nan")
NAN3 = (NAN, NAN, NAN)


@dataclass(frozen=True)
class PositionGains:
    """PX4 defaults: MPC_XY_P, MPC_Z_P, MPC_XY_VEL_*_ACC, MPC_Z_VEL_*_ACC, limits."""

    pos_p: tuple[float, float, float] = (0.95, 0.95, 1.0)
    vel_p: tuple[float, float, float] = (1.8, 1.8, 4.0)
    vel_i: tuple[float, float, float] = (0.4, 0.4, 2.0)
    vel_d: tuple[float, float, float] = (0.2, 0.2, 0.0)
    vel_max_xy_m_s: float = 12.0
    vel_max_up_m_s: float = 3.0
    vel_max_down_m_s: float = 1.5
    tilt_max_rad: float = math.radians(45.0)
    thrust_min_norm: float = 0.12
    thrust_max_norm: float = 1.0


@dataclass(frozen=True)
class TrajectorySetpoint:
    """World NWU; NaN = unset (see module docstring). yaw about +z up (0 north, + towards west)."""

    pos_nwu_m: tuple[float, float, float] = NAN3
    vel_nwu_m_s: tuple[float, float, float] = NAN3
    acc_nwu_m_s2: tuple[float, float, float] = NAN3
    yaw_rad: float = NAN
    yaw_rate_rad_s: float = NAN

    def valid(self) -> bool:
        """PX4 _inputValid: every axis has something, x/y in pairs."""
        p, v, a = self.pos_nwu_m, self.vel_nwu_m_s, self.acc_nwu_m_s2
        for i in range(3):
            if not (math.isfinite(p[i]) or math.isfinite(v[i]) or math.isfinite(a[i])):
                return False
        for vec in (p, v, a):
            if math.isfinite(vec[0]) != math.isfinite(vec[1]):
                return False
        return True


def _nz(x: float) -> float:
    return x if math.isfinite(x) else 0.0


def body_z_to_attitude(body_z: qm.Vec, yaw_rad: float) -> qm.Q:
    """Thrust direction (body +z in NWU) and yaw -> attitude quaternion (PX4 bodyzToAttitude)."""
    n = qm.norm(body_z)
    bz = (0.0, 0.0, 1.0) if n < 1e-6 else qm.scale(body_z, 1.0 / n)
    y_c = (-math.sin(yaw_rad), math.cos(yaw_rad), 0.0)
    bx = qm.cross(y_c, bz)
    if bz[2] < 0.0:
        bx = qm.scale(bx, -1.0)  # keep the nose forward when upside down
    nx = qm.norm(bx)
    bx = (0.0, 0.0, 1.0) if nx < 1e-6 else qm.scale(bx, 1.0 / nx)
    by = qm.cross(bz, bx)
    return dcm_to_q(bx, by, bz)


def dcm_to_q(c0: qm.Vec, c1: qm.Vec, c2: qm.Vec) -> qm.Q:
    """Rotation matrix given by its columns -> unit quaternion, w >= 0 (arq_contracts.quat.quat_from_matrix)."""
    return qm.quat_from_matrix(((c0[0], c1[0], c2[0]), (c0[1], c1[1], c2[1]), (c0[2], c1[2], c2[2])))


def limit_tilt(body_z: qm.Vec, tilt_max_rad: float) -> qm.Vec:
    """Rotate body_z towards +z until its angle from vertical is at most tilt_max_rad."""
    bz = qm.scale(body_z, 1.0 / max(qm.norm(body_z), 1e-9))
    angle = math.acos(qm.clamp(bz[2], -1.0, 1.0))
    if angle <= tilt_max_rad:
        return bz
    horiz = math.hypot(bz[0], bz[1])
    if horiz < 1e-9:
        return (0.0, 0.0, 1.0)
    s = math.sin(tilt_max_rad)
    return (bz[0] / horiz * s, bz[1] / horiz * s, math.cos(tilt_max_rad))


class PositionControl:
    """TrajectorySetpoint + estimate -> (body_z NWU, thrust_norm), PX4's cascade with hover thrust."""

    def __init__(self, hover_thrust_norm: float, gains: PositionGains = PositionGains()):
        self.g = gains
        self.hover = float(hover_thrust_norm)
        self.reset()

    def reset(self) -> None:
        self.vel_int = [0.0, 0.0, 0.0]
        self.vel_sp = (0.0, 0.0, 0.0)
        self.acc_sp = (0.0, 0.0, 0.0)

    def update(self, sp: TrajectorySetpoint, pos: qm.Vec, vel: qm.Vec, vel_dot: qm.Vec, dt_s: float) -> tuple[qm.Vec, float]:
        g = self.g
        # position loop -> velocity setpoint (+ velocity feed-forward)
        vel_sp = [NAN, NAN, NAN]
        for i in range(3):
            p_sp, v_sp = sp.pos_nwu_m[i], sp.vel_nwu_m_s[i]
            if math.isfinite(p_sp):
                vel_sp[i] = (p_sp - pos[i]) * g.pos_p[i] + _nz(v_sp)
            elif math.isfinite(v_sp):
                vel_sp[i] = v_sp
        # velocity limits (horizontal norm, vertical up/down)
        if math.isfinite(vel_sp[0]):
            h = math.hypot(vel_sp[0], vel_sp[1])
            if h > g.vel_max_xy_m_s:
                vel_sp[0] *= g.vel_max_xy_m_s / h
                vel_sp[1] *= g.vel_max_xy_m_s / h
        if math.isfinite(vel_sp[2]):
            vel_sp[2] = qm.clamp(vel_sp[2], -g.vel_max_down_m_s, g.vel_max_up_m_s)
        # velocity loop -> acceleration setpoint (+ acceleration feed-forward)
        acc = [0.0, 0.0, 0.0]
        vel_err = [0.0, 0.0, 0.0]
        for i in range(3):
            a_ff = sp.acc_nwu_m_s2[i]
            if math.isfinite(vel_sp[i]):
                vel_err[i] = vel_sp[i] - vel[i]
                acc[i] = vel_err[i] * g.vel_p[i] + self.vel_int[i] - vel_dot[i] * g.vel_d[i] + _nz(a_ff)
            else:
                acc[i] = _nz(a_ff)
        # thrust vector: body z along (a + g), tilt-limited, collective scaled by hover thrust
        body_z = limit_tilt((acc[0], acc[1], acc[2] + GRAVITY_M_S2), g.tilt_max_rad)
        thrust = self.hover * (1.0 + acc[2] / GRAVITY_M_S2) / max(body_z[2], 1e-3)
        thr_sat = thrust > g.thrust_max_norm or thrust < g.thrust_min_norm
        thrust = qm.clamp(thrust, g.thrust_min_norm, g.thrust_max_norm)
        # integrators (PX4: vertical anti-windup when thrust saturates in the error's direction)
        for i in range(3):
            if not math.isfinite(vel_sp[i]):
                continue
            if i == 2 and thr_sat and ((thrust >= g.thrust_max_norm and vel_err[2] > 0) or (thrust <= g.thrust_min_norm and vel_err[2] < 0)):
                continue
            self.vel_int[i] += vel_err[i] * g.vel_i[i] * dt_s
        lim_xy = 2.0 * GRAVITY_M_S2 * math.tan(g.tilt_max_rad) if g.tilt_max_rad < math.radians(89) else 2 * GRAVITY_M_S2
        self.vel_int[0] = qm.clamp(self.vel_int[0], -lim_xy, lim_xy)
        self.vel_int[1] = qm.clamp(self.vel_int[1], -lim_xy, lim_xy)
        self.vel_int[2] = qm.clamp(self.vel_int[2], -GRAVITY_M_S2, GRAVITY_M_S2)
        self.vel_sp = (vel_sp[0], vel_sp[1], vel_sp[2])
        self.acc_sp = (acc[0], acc[1], acc[2])
        return body_z, thrust

"""Geometric tracking controller on SE(3) (Lee, Leok, McClamroch, CDC 2010), position loop.

The position part of Lee et al. gives a desired force vector in the world frame,

    F_des = -k_x e_x - k_v e_v - k_i int(e_x) + m g e_3 + m a_des       (world NWU, N)

whose direction is the desired body z axis b_3d; the desired heading b_1c = (cos psi, sin psi, 0)
fixes b_2d = b_3d x b_1c / |.| and b_1d = b_2d x b_3d, so R_des = [b_1d b_2d b_3d] (body FLU -> world
NWU). The collective thrust is F_des projected on the *current* body z axis, f = F_des . R e_3, which
is what makes the controller safe at large attitude errors (a robot pointing the wrong way does not
push hard). The attitude loop is the autopilot's (PX4's quaternion controller after Brescianini et
al.), as in the paper (footnote 2), so only (f, R_des) leave this module.

Saturation: the vertical component has priority; the horizontal part is scaled down to respect the
tilt limit and the thrust limit. Large angles are supported: R_des is built without Euler angles and
stays defined up to a horizontal b_3d (the recovery of Section V-B reaches -66 deg of pitch).
No I/O, no clock: dt_s is passed in.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from arq_contracts.quat import rotation_scale
from companion.rotation import cross3 as _cross
# quaternion helpers live in companion.rotation; re-exported for callers that import them from here
from companion.rotation import matrix_to_quat, pitch_of, quat_to_matrix, tilt_of, yaw_of  # noqa: F401
from arq_contracts.types import GRAVITY_M_S2, FlatOutput, Vec3, VehicleState

if TYPE_CHECKING:
    from collections.abc import Sequence
    from companion.config import ControlConfig, VehicleConfig

@dataclass(frozen=True)
class SE3Gains:
    """Gains in force units (Lee et al.): N/m, N s/m, N/(m s); limits in N and rad."""

    kx_N_m: float
    kv_N_s_m: float
    ki_N_m_s: float = 0.0
    integral_limit_N: float = 0.0
    integral_zone_m: float = 0.2  # integrate only this close to the reference (no windup on steps)
    max_tilt_rad: float = math.radians(75.0)
    min_thrust_N: float = 0.5
    max_thrust_N: float = 25.0
    xy_margin_N: float = 0.0  # thrust kept for horizontal control when the vertical demand saturates


@dataclass(frozen=True)
class SE3Command:
    """Controller output: collective thrust along body +z [N] and desired attitude (FLU -> NWU)."""

    thrust_N: float
    q_wxyz: tuple[float, float, float, float]
    force_nwu_N: tuple[float, float, float]  # saturated desired force F_des
    pos_error_nwu_m: tuple[float, float, float]
    vel_error_nwu_m_s: tuple[float, float, float]


class SE3Controller:
    """update(state, reference, dt_s) -> SE3Command. Holds only the integral and the last heading."""

    def __init__(self, mass_kg: float, gains: SE3Gains):
        self.mass_kg = float(mass_kg)
        self.gains = gains
        self._integral_N = [0.0, 0.0, 0.0]
        self._last_b1 = (1.0, 0.0, 0.0)
        self._tan_max_tilt = math.tan(gains.max_tilt_rad)

    def reset_integral(self) -> None:
        self._integral_N = [0.0, 0.0, 0.0]

    @property
    def integral_N(self) -> np.ndarray:
        return np.array(self._integral_N)

    # The loop runs at 250 Hz on the robot's computer (docs/deploy.md: its budget), so it is written on
    # plain floats, in the order of the array form it replaces (bit-identical results): only the
    # norms stay numpy's dot (OpenBLAS fuses multiply-adds, which Python's floats cannot reproduce).
    def desired_force(self, state: VehicleState, ref: FlatOutput, dt_s: float,
                      integrate: bool = True) -> tuple[Vec3, Vec3, Vec3]:
        """(saturated F_des [N] as a 3-array, e_x [m], e_v [m/s]), world NWU."""
        g = self.gains
        p, pr, v, vr, a = state.pos_nwu_m, ref.pos_nwu_m, state.vel_nwu_m_s, ref.vel_nwu_m_s, ref.acc_nwu_m_s2
        ex0, ex1, ex2 = p[0] - pr[0], p[1] - pr[1], p[2] - pr[2]
        ev0, ev1, ev2 = v[0] - vr[0], v[1] - vr[1], v[2] - vr[2]
        i_N = self._integral_N
        if integrate and g.ki_N_m_s > 0.0 and dt_s > 0.0 and _norm3(ex0, ex1, ex2) < g.integral_zone_m:
            ki, lim = g.ki_N_m_s, g.integral_limit_N
            i_N = self._integral_N = [min(max(i_N[0] - ki * ex0 * dt_s, -lim), lim),
                                      min(max(i_N[1] - ki * ex1 * dt_s, -lim), lim),
                                      min(max(i_N[2] - ki * ex2 * dt_s, -lim), lim)]
        nkx, kv, m, gz = -g.kx_N_m, g.kv_N_s_m, self.mass_kg, GRAVITY_M_S2
        F = self._saturate(nkx * ex0 - kv * ev0 + i_N[0] + m * (gz * 0.0 + a[0]),
                           nkx * ex1 - kv * ev1 + i_N[1] + m * (gz * 0.0 + a[1]),
                           nkx * ex2 - kv * ev2 + i_N[2] + m * (gz * 1.0 + a[2]))
        return F, (ex0, ex1, ex2), (ev0, ev1, ev2)

    def _saturate(self, fx: float, fy: float, fz: float) -> tuple[float, float, float]:
        """Vertical force first (>= min thrust, <= max), then as much horizontal force as tilt and thrust allow.

        As PX4's MPC_THR_XY_MARG, a margin of the thrust is kept for horizontal control even when the
        vertical demand saturates: with none, a robot that has lost height after an impact gets no
        horizontal force at all and coasts (measured: 1.4 m past the setpoint at 2.5 m/s).
        """
        g = self.gains
        h_norm = float(np.hypot(fx, fy))  # libm's hypot (math.hypot rounds differently in the last bit)
        fz_cap = g.max_thrust_N
        if g.xy_margin_N > 0.0 and h_norm > 0.0:
            margin = min(h_norm, g.xy_margin_N)
            fz_cap = math.sqrt(max(g.max_thrust_N ** 2 - margin ** 2, 0.0))
        fz = min(max(fz, g.min_thrust_N), max(fz_cap, g.min_thrust_N))
        h_max = min(fz * self._tan_max_tilt, math.sqrt(max(g.max_thrust_N ** 2 - fz ** 2, 0.0)))
        if h_norm > h_max:
            s = h_max / h_norm
            fx, fy = fx * s, fy * s
        return (fx, fy, fz)

    def attitude_from_force(self, F: Sequence[float], yaw_rad: float) -> tuple[tuple[float, float, float], ...]:
        """R_des = [b1d b2d b3d] (rows of the 3x3 matrix) with b3d along F and b1d as close to the
        heading as b3d allows."""
        n = _norm3(F[0], F[1], F[2])
        b3 = (F[0] / n, F[1] / n, F[2] / n)
        b2 = _cross(b3, (math.cos(yaw_rad), math.sin(yaw_rad), 0.0))
        n2 = _norm3(b2[0], b2[1], b2[2])
        if n2 < 1e-3:  # b3 along the heading (pitched ~90 deg): keep the last body x axis
            b2 = _cross(b3, self._last_b1)
            n2 = _norm3(b2[0], b2[1], b2[2])
        b2 = (b2[0] / n2, b2[1] / n2, b2[2] / n2)
        b1 = _cross(b2, b3)
        self._last_b1 = b1
        return ((b1[0], b2[0], b3[0]), (b1[1], b2[1], b3[1]), (b1[2], b2[2], b3[2]))

    def update(self, state: VehicleState, ref: FlatOutput, dt_s: float, integrate: bool = True) -> SE3Command:
        F, e_x, e_v = self.desired_force(state, ref, dt_s, integrate)
        R_des = self.attitude_from_force(F, ref.yaw_rad)
        q = state.q_wxyz
        w, x, y, z = q[0], q[1], q[2], q[3]
        s = rotation_scale(q)  # the body z axis of q / |q|: R(q)[:, 2]
        f_along_z = _dot3(F, (s * (x * z + w * y), s * (y * z - w * x), 1.0 - s * (x * x + y * y)))
        g = self.gains
        return SE3Command(
            thrust_N=min(max(f_along_z, g.min_thrust_N), g.max_thrust_N),
            q_wxyz=matrix_to_quat(R_des),
            force_nwu_N=(float(F[0]), float(F[1]), float(F[2])),
            pos_error_nwu_m=(float(e_x[0]), float(e_x[1]), float(e_x[2])),
            vel_error_nwu_m_s=(float(e_v[0]), float(e_v[1]), float(e_v[2])),
        )


def _dot3(a, b) -> float:
    """a . b exactly as numpy computes it (np.dot, i.e. BLAS ddot: a fused multiply-add chain)."""
    return float(np.dot(a, b))


def _norm3(x: float, y: float, z: float) -> float:
    """|(x, y, z)| exactly as np.linalg.norm computes it (sqrt of numpy's dot)."""
    v = np.array((x, y, z))
    return math.sqrt(float(v.dot(v)))


def gains_from_config(control: ControlConfig, vehicle: VehicleConfig) -> SE3Gains:
    """SE3Gains from companion.config ControlConfig + VehicleConfig."""
    return SE3Gains(
        kx_N_m=control.kx_N_m,
        kv_N_s_m=control.kv_N_s_m,
        ki_N_m_s=control.ki_N_m_s,
        integral_limit_N=control.integral_limit_N,
        integral_zone_m=control.integral_zone_m,
        max_tilt_rad=math.radians(control.max_tilt_deg),
        min_thrust_N=control.min_thrust_N,
        max_thrust_N=control.max_thrust_fraction * vehicle.max_total_thrust_N,
        xy_margin_N=control.xy_margin_fraction * control.max_thrust_fraction * vehicle.max_total_thrust_N,
    )

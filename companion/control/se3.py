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

import numpy as np

from companion.rotation import cross3 as _cross
# quaternion helpers live in companion.rotation; re-exported for callers that import them from here
from companion.rotation import matrix_to_quat, pitch_of, quat_to_matrix, tilt_of, yaw_of  # noqa: F401
from arq_contracts.types import GRAVITY_M_S2, FlatOutput, VehicleState

E3 = np.array([0.0, 0.0, 1.0])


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
        self._integral_N = np.zeros(3)
        self._last_b1 = np.array([1.0, 0.0, 0.0])

    def reset_integral(self) -> None:
        self._integral_N[:] = 0.0

    @property
    def integral_N(self) -> np.ndarray:
        return self._integral_N.copy()

    def desired_force(self, state: VehicleState, ref: FlatOutput, dt_s: float, integrate: bool = True):
        g = self.gains
        e_x = np.asarray(state.pos_nwu_m) - np.asarray(ref.pos_nwu_m)
        e_v = np.asarray(state.vel_nwu_m_s) - np.asarray(ref.vel_nwu_m_s)
        if integrate and g.ki_N_m_s > 0.0 and dt_s > 0.0 and float(np.linalg.norm(e_x)) < g.integral_zone_m:
            self._integral_N = np.clip(self._integral_N - g.ki_N_m_s * e_x * dt_s, -g.integral_limit_N, g.integral_limit_N)
        F = (-g.kx_N_m * e_x - g.kv_N_s_m * e_v + self._integral_N
             + self.mass_kg * (GRAVITY_M_S2 * E3 + np.asarray(ref.acc_nwu_m_s2)))
        return self._saturate(F), e_x, e_v

    def _saturate(self, F: np.ndarray) -> np.ndarray:
        """Vertical force first (>= min thrust, <= max), then as much horizontal force as tilt and thrust allow.

        As PX4's MPC_THR_XY_MARG, a margin of the thrust is kept for horizontal control even when the
        vertical demand saturates: with none, a robot that has lost height after an impact gets no
        horizontal force at all and coasts (measured: 1.4 m past the setpoint at 2.5 m/s).
        """
        g = self.gains
        h = F[:2]
        h_norm = float(np.hypot(h[0], h[1]))
        fz_cap = g.max_thrust_N
        if g.xy_margin_N > 0.0 and h_norm > 0.0:
            margin = min(h_norm, g.xy_margin_N)
            fz_cap = math.sqrt(max(g.max_thrust_N ** 2 - margin ** 2, 0.0))
        fz = float(np.clip(F[2], g.min_thrust_N, max(fz_cap, g.min_thrust_N)))
        h_max = min(fz * math.tan(g.max_tilt_rad), math.sqrt(max(g.max_thrust_N ** 2 - fz ** 2, 0.0)))
        if h_norm > h_max:
            h = h * (h_max / h_norm)
        return np.array([h[0], h[1], fz])

    def attitude_from_force(self, F: np.ndarray, yaw_rad: float) -> np.ndarray:
        """R_des = [b1d b2d b3d] with b3d along F and b1d as close to the heading as b3d allows."""
        b3 = F / np.linalg.norm(F)
        b1c = np.array([math.cos(yaw_rad), math.sin(yaw_rad), 0.0])
        b2 = _cross(b3, b1c)
        n2 = np.linalg.norm(b2)
        if n2 < 1e-3:  # b3 along the heading (pitched ~90 deg): keep the last body x axis
            b2 = _cross(b3, self._last_b1)
            n2 = np.linalg.norm(b2)
        b2 = b2 / n2
        b1 = _cross(b2, b3)
        self._last_b1 = b1
        return np.column_stack([b1, b2, b3])

    def update(self, state: VehicleState, ref: FlatOutput, dt_s: float, integrate: bool = True) -> SE3Command:
        F, e_x, e_v = self.desired_force(state, ref, dt_s, integrate)
        R_des = self.attitude_from_force(F, ref.yaw_rad)
        R = quat_to_matrix(state.q_wxyz)
        thrust = float(np.clip(F @ R[:, 2], self.gains.min_thrust_N, self.gains.max_thrust_N))
        return SE3Command(
            thrust_N=thrust,
            q_wxyz=matrix_to_quat(R_des),
            force_nwu_N=tuple(float(v) for v in F),
            pos_error_nwu_m=tuple(float(v) for v in e_x),
            vel_error_nwu_m_s=tuple(float(v) for v in e_v),
        )


def gains_from_config(control, vehicle) -> SE3Gains:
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

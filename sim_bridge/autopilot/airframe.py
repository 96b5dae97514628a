"""What the emulated autopilot knows about the airframe, and the thrust model clients must match.

Thrust model (the contract with every client that sends SET_ATTITUDE_TARGET):

    thrust_N = thrust_norm * max_total_thrust_N,   max_total_thrust_N = 4 * max_thrust_per_motor_N

i.e. normalized collective thrust 0..1 is linear in newtons (PX4's THR_MDL_FAC = 0), 1.0 meaning all
four motors at their limit. Hover is `hover_thrust_norm = mass_kg * g / max_total_thrust_N`
(~0.5 for both robots, as PX4 expects). A user flying their own robot sets `max_thrust_per_motor_N`
in the robot's params; the companion reads the same number (see docs/mavlink.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from arq_contracts.errors import UserError
from arq_contracts.types import GRAVITY_M_S2

if TYPE_CHECKING:
    from ..dynamics.params import RobotParams

#: First-order motor+propeller time constant [s] when the robot's params do not give one.
#: 8-10 inch props on ~900 kV motors spin up in 20-40 ms; 30 ms is the middle of that range.
DEFAULT_MOTOR_TIME_CONSTANT_S = 0.03


@dataclass(frozen=True)
class Airframe:
    """Mass properties and actuator limits of an X quadrotor (body FLU, SI units).

    `arm_length_m` is the nominal (free) arm length L of eq. 2; the compliant mixer (eq. 10) uses the
    measured lengths instead. `c_tau_m` is the yaw moment per newton of rotor thrust.
    """

    mass_kg: float
    inertia_diag_kg_m2: tuple[float, float, float]
    arm_length_m: float
    c_tau_m: float
    max_thrust_per_motor_N: float
    motor_time_constant_s: float = DEFAULT_MOTOR_TIME_CONSTANT_S

    def __post_init__(self) -> None:
        for name in ("mass_kg", "arm_length_m", "c_tau_m", "max_thrust_per_motor_N", "motor_time_constant_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise UserError(f"airframe {name} must be a finite number > 0, got {v!r}")
        if len(self.inertia_diag_kg_m2) != 3 or not all(math.isfinite(i) and i > 0 for i in self.inertia_diag_kg_m2):
            raise UserError(f"airframe inertia_diag_kg_m2 must be three positive numbers, got {self.inertia_diag_kg_m2!r}")
        if self.hover_thrust_norm >= 0.9:
            raise UserError(
                f"airframe max_thrust_per_motor_N={self.max_thrust_per_motor_N} cannot lift mass_kg={self.mass_kg}"
                " with margin (hover thrust >= 90 %)"
            )

    @property
    def max_total_thrust_N(self) -> float:
        return 4.0 * self.max_thrust_per_motor_N

    @property
    def hover_thrust_norm(self) -> float:
        return self.mass_kg * GRAVITY_M_S2 / self.max_total_thrust_N

    def thrust_N_from_norm(self, thrust_norm: float) -> float:
        """Normalized collective thrust (0..1, clipped) -> total thrust [N] along body +z."""
        return min(1.0, max(0.0, thrust_norm)) * self.max_total_thrust_N

    def thrust_norm_from_N(self, thrust_N: float) -> float:
        """Total thrust [N] -> normalized collective thrust (not clipped: the caller decides)."""
        return thrust_N / self.max_total_thrust_N

    @classmethod
    def from_params(cls, params: RobotParams) -> "Airframe":
        """Build from the dynamics' robot params (sim_bridge.dynamics ARQ / QUAD or a user's own)."""
        inertia = params.inertia_kg_m2
        try:
            import numpy as np

            arr = np.asarray(inertia, dtype=float)
            diag = tuple(float(x) for x in (np.diag(arr) if arr.ndim == 2 else arr))
        except Exception as exc:  # pragma: no cover - defensive: params from a user's file
            raise UserError(f"robot params inertia_kg_m2 is not a 3-vector or 3x3 matrix: {exc}")
        tau = getattr(params, "motor_time_constant_s", None) or DEFAULT_MOTOR_TIME_CONSTANT_S
        return cls(
            mass_kg=float(params.mass_kg),
            inertia_diag_kg_m2=diag,  # type: ignore[arg-type]
            arm_length_m=float(params.arm_length_m),
            c_tau_m=float(params.c_tau_m),
            max_thrust_per_motor_N=float(params.max_thrust_per_motor_N),
            motor_time_constant_s=float(tau),
        )

"""Control allocation for the X quadrotor (eq. 2; eq. 10 with measured arm lengths) and the motors.

Wrench convention: (f_T [N] along body +z, tau_x, tau_y, tau_z [N m] about body FLU axes).
Rotor j sits at l_j * e_j (e_j of arq_contracts.types.ARM_DIRS_FLU); its thrust f_j [N] acts along +z;
its drag torque is -/+ c_tau f_j about z (signs of eq. 2: rotors 1, 3 give -c_tau, 2, 4 give +c_tau).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from . import _kernels as _k

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

SQRT1_2 = math.sqrt(0.5)
_YAW_SIGNS = np.array([-1.0, 1.0, -1.0, 1.0])


def effectiveness(arm_lengths_m: ArrayLike, c_tau_m: float) -> np.ndarray:
    """The 4x4 matrix B of eq. 10 (eq. 2 when all arm lengths equal L): wrench = B @ rotor_thrusts_N.

    Row 2 (roll) is l_j* times the y component sign of e_j, row 3 (pitch) minus the x sign:
    tau = sum_j (l_j e_j) x (0, 0, f_j).
    """
    l1, l2, l3, l4 = (float(x) * SQRT1_2 for x in arm_lengths_m)
    return np.array(
        [
            [1.0, 1.0, 1.0, 1.0],
            [l1, -l2, -l3, l4],
            [-l1, -l2, l3, l4],
            (c_tau_m * _YAW_SIGNS).tolist(),
        ]
    )


class Mixer:
    """Wrench -> four rotor thrusts [N] within [0, max_thrust_per_motor_N], PX4-style priorities.

    As PX4's sequential desaturation: roll/pitch first (scaled down only if they alone exceed the
    motor range), collective shifted to fit, yaw added last and cut to what still fits.
    """

    def __init__(self, c_tau_m: float, max_thrust_per_motor_N: float, arm_length_m: float):
        self.c_tau_m = float(c_tau_m)
        self.f_max_N = float(max_thrust_per_motor_N)
        self._cached_lengths: tuple[float, ...] | None = None  # lengths the inverse was computed for
        self._inv = np.eye(4)
        self.set_arm_lengths((arm_length_m,) * 4)

    def set_arm_lengths(self, arm_lengths_m: Sequence[float] | np.ndarray) -> None:
        """Use eq. 10 with these lengths (call with the measured lengths each cycle for ARQ)."""
        key = tuple(arm_lengths_m.tolist() if hasattr(arm_lengths_m, "tolist") else arm_lengths_m)
        c = self._cached_lengths
        # recompute only for a change above 1 um (the allocation changes by < 1e-5 relative)
        if c is None or max(abs(key[0] - c[0]), abs(key[1] - c[1]), abs(key[2] - c[2]), abs(key[3] - c[3])) > 1e-6:
            self._inv = np.linalg.inv(effectiveness(key, self.c_tau_m))
            self._cols = tuple(tuple(self._inv[:, c].tolist()) for c in range(4))
            self._cached_lengths = key

    def mix(self, thrust_N: float, torque_flu_Nm: Sequence[float]) -> tuple[list[float], bool]:
        """Returns (rotor thrusts [N], arms 1..4; saturated flag). Plain floats: runs at the control rate."""
        ct_, cx, cy, cz = self._cols
        # _kernels.mix: roll/pitch first (scaled only if they alone exceed the range), collective
        # shifted to fit, yaw last and cut to what fits, all within [0, f_max]
        f, saturated = _k.mix(float(thrust_N), float(torque_flu_Nm[0]), float(torque_flu_Nm[1]),
                              float(torque_flu_Nm[2]), ct_, cx, cy, cz, self.f_max_N)
        return list(f), saturated


class MotorModel:
    """First-order lag per rotor (exact discretization) and thrust limits [0, f_max] in newtons."""

    def __init__(self, time_constant_s: float, max_thrust_per_motor_N: float):
        self.tau_s = float(time_constant_s)
        self.f_max_N = float(max_thrust_per_motor_N)
        self.reset()

    def reset(self) -> None:
        self.thrust_N = [0.0, 0.0, 0.0, 0.0]
        self._dt = -1.0
        self._alpha = 0.0

    def step(self, command_N: Sequence[float], dt_s: float) -> list[float]:
        """Advance by dt_s towards `command_N` (clipped to the limits); returns the rotor thrusts [N]."""
        if dt_s != self._dt:
            self._dt, self._alpha = dt_s, 1.0 - math.exp(-dt_s / self.tau_s)
        a, fmax = self._alpha, self.f_max_N
        f0, f1, f2, f3 = self.thrust_N
        c0, c1, c2, c3 = command_N
        # min(fmax, max(0.0, c)) written out (same result, NaN included: a NaN command gives 0)
        c0 = float(c0); c0 = c0 if c0 > 0.0 else 0.0; c0 = c0 if c0 < fmax else fmax
        c1 = float(c1); c1 = c1 if c1 > 0.0 else 0.0; c1 = c1 if c1 < fmax else fmax
        c2 = float(c2); c2 = c2 if c2 > 0.0 else 0.0; c2 = c2 if c2 < fmax else fmax
        c3 = float(c3); c3 = c3 if c3 > 0.0 else 0.0; c3 = c3 if c3 < fmax else fmax
        out = [f0 + a * (c0 - f0), f1 + a * (c1 - f1), f2 + a * (c2 - f2), f3 + a * (c3 - f3)]
        self.thrust_N = out
        return out[:]

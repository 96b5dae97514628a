"""The robot as others use it: parameters + walls -> initial_state / step / derivative / energy / contacts.

Pure: no I/O, no clock; time is carried in the state and advanced by `step`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from arq_contracts.errors import UserError, require_finite, require_positive
from arq_contracts.quat import quat_to_matrix
from arq_contracts.types import ARM_DIRS_FLU
from sim_bridge.dynamics import integrate as _int
from sim_bridge.dynamics.compliant import energy_compliant
from sim_bridge.dynamics.contact import (
    P_ATOL, P_CPOINT, P_EPS, P_HMAX, P_MODEL, P_R0, P_RTOL, P_VEPS, Contact, cage_contact_point, contact_potential,
    max_penetration,
)
from sim_bridge.dynamics.params import RobotParams, Wall, pack_params, pack_walls
from sim_bridge.dynamics.shapes import Obstacle
from sim_bridge.dynamics.state import ARM_LEN, ARM_RATE, N_STATE, OMEGA, POS, QUAT, VEL

_integrate_into = _int.integrate_into
_empty = np.empty
_F64 = np.dtype(np.float64)
_new_object = object.__new__
_set_attr = object.__setattr__


@dataclass(frozen=True, eq=False)
class State:
    """Robot state at time `t_s` [s] around the flat vector `x` (layout: sim_bridge/dynamics/state.py).

    Accessors return copies in the project's frames: world NWU, body FLU, q_wxyz body -> world.
    Treat `x` as read-only (step returns a new State; build modified states with initial_state).
    """

    t_s: float
    x: np.ndarray

    @property
    def pos_nwu_m(self) -> np.ndarray:
        return self.x[POS].copy()

    @property
    def vel_nwu_m_s(self) -> np.ndarray:
        return self.x[VEL].copy()

    @property
    def q_wxyz(self) -> np.ndarray:
        return self.x[QUAT].copy()

    @property
    def omega_flu_rad_s(self) -> np.ndarray:
        return self.x[OMEGA].copy()

    @property
    def arm_length_m(self) -> np.ndarray:
        return self.x[ARM_LEN].copy()

    @property
    def arm_rate_m_s(self) -> np.ndarray:
        return self.x[ARM_RATE].copy()

    @property
    def R(self) -> np.ndarray:
        """Rotation matrix body FLU -> world NWU."""
        return quat_to_matrix(self.x[QUAT])


class Robot:
    """One robot among walls: planes (Wall) and finite obstacles (Box, FiniteWall, Pole). Build it with `make_robot`.

    `model` is "rigid" (Newton-Euler, eq. 1-2), "compliant" (Euler-Lagrange, eq. 3-12) or "locked"
    (the compliant equations with the arms held at full length). Integration is adaptive
    (Dormand-Prince 5(4), tolerances `rtol`/`atol`, largest internal step `h_max_s`).
    """

    _MODELS = {"rigid": _int.RIGID, "compliant": _int.COMPLIANT, "locked": _int.LOCKED}

    def __init__(self, params: RobotParams, walls: Sequence[Obstacle] = (), model: str = "compliant",
                 rtol: float = 1e-8, atol: float = 1e-9, h_max_s: float = 1e-3):
        if not isinstance(params, RobotParams):
            raise UserError(f"params must be a RobotParams, got {type(params).__name__}")
        if model not in self._MODELS:
            raise UserError(f"model must be one of {sorted(self._MODELS)}, got {model!r}")
        if model == "compliant" and not params.compliant:
            raise UserError(f"{params.name} has rigid arms (compliant=False); use model='rigid'")
        require_positive("rtol", rtol)
        require_positive("atol", atol)
        require_positive("h_max_s", h_max_s)
        self.params = params
        self.walls = tuple(walls)
        self.model = model
        self.rtol, self.atol, self.h_max_s = float(rtol), float(atol), float(h_max_s)
        self._id = self._MODELS[model]
        self._P = pack_params(params)
        self._P[P_MODEL], self._P[P_RTOL], self._P[P_ATOL], self._P[P_HMAX] = self._id, rtol, atol, h_max_s
        self._W = pack_walls(self.walls)

    def __repr__(self) -> str:
        return f"Robot({self.params.name}, model={self.model}, walls={len(self.walls)})"

    def with_walls(self, walls: Sequence[Obstacle]) -> "Robot":
        return Robot(self.params, walls, self.model, self.rtol, self.atol, self.h_max_s)

    # -- state ---------------------------------------------------------------------------------
    def initial_state(self, pos_nwu_m: Sequence[float] = (0.0, 0.0, 0.0),
                      vel_nwu_m_s: Sequence[float] = (0.0, 0.0, 0.0), q_wxyz: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
                      omega_flu_rad_s: Sequence[float] = (0.0, 0.0, 0.0),
                      arm_length_m: float | Sequence[float] | None = None,
                      arm_rate_m_s: float | Sequence[float] | None = None, t_s: float = 0.0) -> State:
        """A state; arms default to full length at rest (a rigid model ignores given arm values)."""
        x = np.zeros(N_STATE)
        for name, val, sl in (("pos_nwu_m", pos_nwu_m, POS), ("vel_nwu_m_s", vel_nwu_m_s, VEL),
                              ("q_wxyz", q_wxyz, QUAT), ("omega_flu_rad_s", omega_flu_rad_s, OMEGA)):
            arr = np.asarray(val, dtype=float).ravel()
            if arr.shape != (sl.stop - sl.start,):
                raise UserError(f"{name} must have {sl.stop - sl.start} components, got {val!r}")
            require_finite(name, arr)
            x[sl] = arr
        nq = np.linalg.norm(x[QUAT])
        if not nq > 1e-9:
            raise UserError(f"q_wxyz must be a non-zero quaternion, got {q_wxyz!r}")
        x[QUAT] /= nq
        x[ARM_LEN] = self.params.arm_length_m
        if self.model == "compliant":
            for name, val, sl in (("arm_length_m", arm_length_m, ARM_LEN), ("arm_rate_m_s", arm_rate_m_s, ARM_RATE)):
                if val is not None:
                    arr = np.broadcast_to(np.asarray(val, dtype=float), (4,))
                    require_finite(name, arr)
                    x[sl] = arr
            if np.any(x[ARM_LEN] <= 0):
                raise UserError(f"arm_length_m must be > 0, got {arm_length_m!r}")
        require_finite("t_s", t_s)
        return State(float(t_s), x)

    def resting_state(self, wall_index: int = 0, pos_xy_m: Sequence[float] = (0.0, 0.0), yaw_rad: float = 0.0,
                      t_s: float = 0.0) -> State:
        """Level robot in static equilibrium on the floor walls[wall_index] (normal (0, 0, -1)).

        The four cages share the weight: each sinks d = (m g / (4 k_c))^(1/n) into the floor, and the
        regularized ring contact (contact.py) puts the load under the motors' centres.
        """
        if not 0 <= wall_index < len(self.walls):
            raise UserError(f"wall_index {wall_index} is out of range ({len(self.walls)} walls)")
        w = self.walls[wall_index]
        if not (isinstance(w, Wall) and np.allclose(w.normal_nwu, (0.0, 0.0, -1.0), atol=1e-9)):
            raise UserError(f"walls[{wall_index}] ({w.name}) is not a floor: it must be a plane (Wall) "
                            "with normal_nwu (0, 0, -1)")
        p = self.params
        d = (p.mass_kg * p.gravity_m_s2 / (4.0 * w.k_c_N_m)) ** (1.0 / w.exponent)
        z = -w.offset_m - d
        q = (float(np.cos(yaw_rad / 2.0)), 0.0, 0.0, float(np.sin(yaw_rad / 2.0)))
        return self.initial_state(pos_nwu_m=(float(pos_xy_m[0]), float(pos_xy_m[1]), z), q_wxyz=q, t_s=t_s)

    def _u(self, rotor_thrusts_N, check_finite: bool = True) -> np.ndarray:
        u = rotor_thrusts_N
        if not (type(u) is np.ndarray and u.dtype == np.float64):
            u = np.asarray(u, dtype=float)
        if u.shape != (4,):
            raise UserError(f"rotor_thrusts_N must have 4 values (arms 1..4), got shape {u.shape}")
        if check_finite and not np.isfinite(u).all():
            self._bad_u(u)
        return u

    @staticmethod
    def _bad_u(u) -> None:
        raise UserError(f"rotor_thrusts_N must be finite, got {np.asarray(u).tolist()}")

    # -- dynamics ------------------------------------------------------------------------------
    def derivative(self, s: State, rotor_thrusts_N: Sequence[float]) -> np.ndarray:
        """dx/dt (flat, layout of State.x: sim_bridge/dynamics/state.py) for constant rotor thrusts [N]."""
        return _int.deriv(self._id, s.x, self._u(rotor_thrusts_N), self._P, self._W)

    def step(self, s: State, rotor_thrusts_N: Sequence[float], dt_s: float) -> State:
        """Advance by dt_s [s] holding the rotor thrusts [N] (arm order 1..4); adaptive substeps."""
        if not 0.0 < dt_s < math.inf:
            raise UserError(f"dt_s must be a finite number > 0, got {dt_s!r}")
        dt_s = float(dt_s)
        u = rotor_thrusts_N
        if not (type(u) is np.ndarray and u.dtype == _F64 and u.shape == (4,)):
            u = self._u(u, check_finite=False)  # the kernel checks finiteness (cheaper than numpy here)
        x1 = _empty(N_STATE)
        code = _integrate_into(s.x, u, dt_s, self._P, self._W, x1)
        if code < 0:
            self._failed(code, s, u, x1, dt_s)
        # what State(t, x) does, without the frozen dataclass's generated __init__ (called at 1 kHz)
        out = _new_object(State)
        _set_attr(out, "t_s", s.t_s + dt_s)
        _set_attr(out, "x", x1)
        return out

    def step_x(self, x: np.ndarray, rotor_thrusts_N: Sequence[float], dt_s: float, t_s: float = math.nan) -> np.ndarray:
        """`step` on the flat state vector (layout of State.x): returns the new x, for callers that
        keep the flat vector. t_s [s] only names the step in error messages."""
        if not 0.0 < dt_s < math.inf:
            raise UserError(f"dt_s must be a finite number > 0, got {dt_s!r}")
        dt_s = float(dt_s)
        u = rotor_thrusts_N
        if not (type(u) is np.ndarray and u.dtype == _F64 and u.shape == (4,)):
            u = self._u(u, check_finite=False)
        x1 = _empty(N_STATE)
        code = _integrate_into(x, u, dt_s, self._P, self._W, x1)
        if code < 0:
            self._failed(code, State(t_s, x), u, x1, dt_s)
        return x1

    def _failed(self, code: int, s: State, u, x1, dt_s: float) -> None:
        if code == -1:
            self._bad_u(u)
        when = f"in the step from t_s={s.t_s:.6f} by dt_s={dt_s:g}"
        if code == -2:
            raise UserError(f"the simulation diverged (non-finite state) {when}; check the parameters and thrusts")
        raise UserError(f"an arm was compressed to zero length {when}: the impact is beyond the model "
                        "(the arms have no end stop, docs/model.md s.9)")

    def accel_nwu_m_s2(self, s: State, rotor_thrusts_N: Sequence[float]) -> np.ndarray:
        """Main body linear acceleration [m/s^2], world NWU. The IMU's specific force is R^T (a + g e_z)."""
        return self.derivative(s, rotor_thrusts_N)[VEL].copy()

    def specific_force_flu_m_s2(self, s: State, rotor_thrusts_N: Sequence[float]) -> np.ndarray:
        """What an ideal accelerometer at the body origin reads [m/s^2], body FLU."""
        a = self.accel_nwu_m_s2(s, rotor_thrusts_N)
        a[2] += self.params.gravity_m_s2
        return s.R.T @ a

    # -- ground truth --------------------------------------------------------------------------
    def contacts(self, s: State) -> list[Contact]:
        """Every (wall, cage) pair in contact, with the force the wall applies."""
        out: list[Contact] = []
        x = s.x
        P = self._P
        if max_penetration(x, P, self._W) <= 0.0:  # the same depths in one compiled call: nothing touches
            return out
        R = quat_to_matrix(x[QUAT])
        pos, vel, omega, lengths, rates = x[POS], x[VEL], x[OMEGA], x[ARM_LEN], x[ARM_RATE]
        for w in range(self._W.shape[0]):
            for j in range(4):
                d, fn, fw, point, _ = cage_contact_point(pos, vel, R, omega, lengths[j], rates[j],
                                                         np.ascontiguousarray(ARM_DIRS_FLU[j]), P[P_R0], P[P_EPS],
                                                         P[P_VEPS], self._W[w], P[P_CPOINT])
                if d > 0.0:
                    out.append(Contact(w, j + 1, float(d), point.copy(), float(fn), fw.copy()))
        return out

    def penetration_m(self, s: State) -> float:
        """Deepest cage penetration into any wall [m]; negative: no contact (-inf without walls).

        Negative values are exact down to -5 cm for planes; below that, and for finite obstacles, they are
        an upper bound of the (negative) depth.
        """
        if not self.walls:
            return float("-inf")
        return float(max_penetration(s.x, self._P, self._W))

    def energy_J(self, s: State) -> float:
        """Mechanical energy [J]: kinetic + gravity + arm springs + elastic energy stored in walls."""
        e = float(energy_compliant(s.x, self._P))
        for c in self.contacts(s):
            e += float(contact_potential(c.penetration_m, self._W[c.wall_index]))
        return e

    def linear_momentum(self, s: State) -> np.ndarray:
        """Total linear momentum [kg m/s], world."""
        x = s.x
        R = s.R
        p = self.params
        vel, omega, lengths, rates = x[VEL], x[OMEGA], x[ARM_LEN], x[ARM_RATE]
        out = p.body_mass_kg * vel
        for j in range(4):
            e = ARM_DIRS_FLU[j]
            out = out + p.arm_mass_kg * (vel + R @ (rates[j] * e + lengths[j] * np.cross(omega, e)))
        return out

    def angular_momentum(self, s: State) -> np.ndarray:
        """Total angular momentum about the world origin [kg m^2/s], world."""
        x = s.x
        R = s.R
        p = self.params
        I0 = p.body_inertia_kg_m2
        pos, vel, omega, lengths, rates = x[POS], x[VEL], x[OMEGA], x[ARM_LEN], x[ARM_RATE]
        out = p.body_mass_kg * np.cross(pos, vel) + R @ (I0 @ omega)
        for j in range(4):
            e = ARM_DIRS_FLU[j]
            pj = pos + lengths[j] * (R @ e)
            vj = vel + R @ (rates[j] * e + lengths[j] * np.cross(omega, e))
            out = out + p.arm_mass_kg * np.cross(pj, vj)
        return out

    def com_velocity_nwu_m_s(self, s: State) -> np.ndarray:
        return self.linear_momentum(s) / self.params.mass_kg


def make_robot(params: RobotParams, walls: Sequence[Obstacle] = (), rigid: bool | None = None, **kw: float) -> Robot:
    """Robot from parameters: compliant params -> Euler-Lagrange model, rigid ones -> Newton-Euler.

    rigid=True on compliant params locks the arms (Newton-Euler with the same mass and inertia).
    """
    if rigid is None:
        rigid = not params.compliant
    if not rigid and not params.compliant:
        raise UserError(f"{params.name} has rigid arms; rigid=False needs compliant params")
    return Robot(params, walls, "rigid" if rigid else "compliant", **kw)

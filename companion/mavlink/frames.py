"""NWU/FLU <-> NED/FRD conversions: the only place the companion changes frames.

Both conversions are the rotation by pi about the x axis, T = diag(1, -1, -1), which is its own
inverse: vectors map (x, y, z) -> (x, -y, -z); a body->world rotation R maps to T R T, i.e. the
quaternion (w, x, y, z) -> (w, x, -y, -z); a yaw angle changes sign.
"""
from __future__ import annotations

import numpy as np

_FLIP = np.array([1.0, -1.0, -1.0])


def nwu_to_ned(v_nwu) -> np.ndarray:
    """World vector NWU -> NED (positions, velocities, accelerations)."""
    return np.asarray(v_nwu, dtype=float) * _FLIP


def ned_to_nwu(v_ned) -> np.ndarray:
    """World vector NED -> NWU."""
    return np.asarray(v_ned, dtype=float) * _FLIP


def flu_to_frd(v_flu) -> np.ndarray:
    """Body vector FLU -> FRD (rates, specific force, torques)."""
    return np.asarray(v_flu, dtype=float) * _FLIP


def frd_to_flu(v_frd) -> np.ndarray:
    """Body vector FRD -> FLU."""
    return np.asarray(v_frd, dtype=float) * _FLIP


def q_nwu_flu_to_ned_frd(q_wxyz) -> np.ndarray:
    """Attitude quaternion (body FLU -> world NWU) -> (body FRD -> world NED), w-first."""
    w, x, y, z = np.asarray(q_wxyz, dtype=float)
    return np.array([w, x, -y, -z])


def q_ned_frd_to_nwu_flu(q_wxyz) -> np.ndarray:
    """Attitude quaternion (body FRD -> world NED) -> (body FLU -> world NWU), w-first."""
    w, x, y, z = np.asarray(q_wxyz, dtype=float)
    return np.array([w, x, -y, -z])


def yaw_nwu_to_ned(yaw_rad: float) -> float:
    """Heading about +z up (NWU) -> heading about +z down (NED)."""
    return -float(yaw_rad)


def yaw_ned_to_nwu(yaw_rad: float) -> float:
    """Heading about +z down (NED) -> heading about +z up (NWU)."""
    return -float(yaw_rad)

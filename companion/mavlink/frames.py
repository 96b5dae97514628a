"""NWU/FLU <-> NED/FRD conversions: the only place the companion changes frames.

Both conversions are the rotation by pi about the x axis, T = diag(1, -1, -1), which is its own
inverse: vectors map (x, y, z) -> (x, -y, -z); a body->world rotation R maps to T R T, i.e. the
quaternion (w, x, y, z) -> (w, x, -y, -z); a yaw angle changes sign.
"""
from __future__ import annotations
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

_FLIP = np.array([1.0, -1.0, -1.0])


def _flip(v) -> np.ndarray:
    """(x, y, z) -> float array (x, -y, -z). Tuples and lists (the per-message case, several per
    MAVLink message at 250 Hz+) are built element-wise, ~2-3x cheaper than asarray * _FLIP; arrays
    and anything else keep the broadcasting path. Negation is exact, so both give the same bits."""
    if type(v) is tuple or type(v) is list:
        x, y, z = v
        return np.array((x, -y, -z), dtype=float)
    return np.asarray(v, dtype=float) * _FLIP


def nwu_to_ned(v_nwu: ArrayLike) -> np.ndarray:
    """World vector NWU -> NED (positions, velocities, accelerations)."""
    return _flip(v_nwu)


def ned_to_nwu(v_ned: ArrayLike) -> np.ndarray:
    """World vector NED -> NWU."""
    return _flip(v_ned)


def flu_to_frd(v_flu: ArrayLike) -> np.ndarray:
    """Body vector FLU -> FRD (rates, specific force, torques)."""
    return _flip(v_flu)


def frd_to_flu(v_frd: ArrayLike) -> np.ndarray:
    """Body vector FRD -> FLU."""
    return _flip(v_frd)


def _q_flip(q_wxyz) -> np.ndarray:
    """(w, x, y, z) -> float array (w, x, -y, -z): conjugation of the attitude by T = diag(1, -1, -1)."""
    w, x, y, z = q_wxyz if type(q_wxyz) is tuple or type(q_wxyz) is list else np.asarray(q_wxyz, dtype=float).tolist()
    return np.array((w, x, -y, -z), dtype=float)


def q_nwu_flu_to_ned_frd(q_wxyz: ArrayLike) -> np.ndarray:
    """Attitude quaternion (body FLU -> world NWU) -> (body FRD -> world NED), w-first."""
    return _q_flip(q_wxyz)


def q_ned_frd_to_nwu_flu(q_wxyz: ArrayLike) -> np.ndarray:
    """Attitude quaternion (body FRD -> world NED) -> (body FLU -> world NWU), w-first."""
    return _q_flip(q_wxyz)


def _flip_tuple(v) -> tuple[float, float, float]:
    x, y, z = v
    return (float(x), -float(y), -float(z))


def ned_to_nwu_tuple(v_ned: Sequence[float]) -> tuple[float, float, float]:
    """`ned_to_nwu` as a float tuple (the same values; the telemetry path, which wants no array)."""
    return _flip_tuple(v_ned)


def frd_to_flu_tuple(v_frd: Sequence[float]) -> tuple[float, float, float]:
    """`frd_to_flu` as a float tuple."""
    return _flip_tuple(v_frd)


def q_ned_frd_to_nwu_flu_tuple(q_wxyz: Sequence[float]) -> tuple[float, float, float, float]:
    """`q_ned_frd_to_nwu_flu` as a float tuple."""
    w, x, y, z = q_wxyz
    return (float(w), float(x), -float(y), -float(z))


def yaw_nwu_to_ned(yaw_rad: float) -> float:
    """Heading about +z up (NWU) -> heading about +z down (NED)."""
    return -float(yaw_rad)


def yaw_ned_to_nwu(yaw_rad: float) -> float:
    """Heading about +z down (NED) -> heading about +z up (NWU)."""
    return -float(yaw_rad)

"""NWU/FLU -> NED/FRD for the PX4 SITL bridge: the one place this package changes frames.

Written from PX4's frame conventions (world NED, body FRD), independently of the companion's
frames module: both conversions are the rotation by pi about x, T = diag(1, -1, -1), so vectors map
(x, y, z) -> (x, -y, -z) and a body->world quaternion (w, x, y, z) -> (w, x, -y, -z).
(When sim_bridge/ned.py lands on main, these three functions become imports from it.)
"""
from __future__ import annotations

from typing import Sequence


def nwu_to_ned(v_nwu: Sequence[float]) -> tuple[float, float, float]:
    """World vector NWU -> NED."""
    return (float(v_nwu[0]), -float(v_nwu[1]), -float(v_nwu[2]))


def flu_to_frd(v_flu: Sequence[float]) -> tuple[float, float, float]:
    """Body vector FLU -> FRD."""
    return (float(v_flu[0]), -float(v_flu[1]), -float(v_flu[2]))


def q_nwu_flu_to_ned_frd(q_wxyz: Sequence[float]) -> tuple[float, float, float, float]:
    """Attitude (body FLU -> world NWU) -> (body FRD -> world NED), w-first."""
    return (float(q_wxyz[0]), float(q_wxyz[1]), -float(q_wxyz[2]), -float(q_wxyz[3]))

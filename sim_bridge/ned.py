"""The simulator's own frame change to PX4's conventions, at its MAVLink boundary only.

The simulator works in world NWU (x north, y west, z up) and body FLU (x forward, y left, z up).
PX4 reports and takes world NED (x north, y east, z down) and body FRD (x forward, y right, z down),
quaternions w first rotating body FRD into world NED, and headings measured from north towards
east (a yaw about the down axis).

Both changes keep the first axis and reverse the other two, so each is the half turn about that
first axis (north, forward). For an attitude both frames turn at once: R_ned_frd = T R_nwu_flu T with
T = diag(1, -1, -1), the rotation whose quaternion is (0, 1, 0, 0); conjugating q by it keeps w and
x and negates y and z. A heading about down is the same angle as minus the heading about up.

Written from those conventions, independently of the companion's companion/mavlink/frames.py (the
other side of the wire), and pinned by hand-made vectors in tests/unit/sim_bridge/test_ned.py: a
sign error on either side fails a test instead of cancelling out. Plain tuples: the telemetry
builders call these several times per message at hundreds of messages per simulated second.
"""
from __future__ import annotations

from typing import Sequence

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


def ned_from_nwu(v_nwu_m: Sequence[float]) -> Vec3:
    """World vector (north, west, up) -> (north, east, down): position, velocity, acceleration."""
    north, west, up = v_nwu_m
    return (north, -west, -up)


def nwu_from_ned(v_ned_m: Sequence[float]) -> Vec3:
    """World vector (north, east, down) -> (north, west, up)."""
    north, east, down = v_ned_m
    return (north, -east, -down)


def frd_from_flu(v_flu: Sequence[float]) -> Vec3:
    """Body vector (forward, left, up) -> (forward, right, down): rates, specific force, field."""
    forward, left, up = v_flu
    return (forward, -left, -up)


def flu_from_frd(v_frd: Sequence[float]) -> Vec3:
    """Body vector (forward, right, down) -> (forward, left, up)."""
    forward, right, down = v_frd
    return (forward, -right, -down)


def q_ned_frd_from_nwu_flu(q_wxyz: Sequence[float]) -> Quat:
    """Attitude (body FLU -> world NWU) -> (body FRD -> world NED), both w first: (0,1,0,0) q (0,-1,0,0)."""
    w, x, y, z = q_wxyz
    return (w, x, -y, -z)


def q_nwu_flu_from_ned_frd(q_wxyz: Sequence[float]) -> Quat:
    """Attitude (body FRD -> world NED) -> (body FLU -> world NWU); the same half-turn conjugation."""
    w, x, y, z = q_wxyz
    return (w, x, -y, -z)


def heading_ned_from_nwu(yaw_nwu_rad: float) -> float:
    """Yaw about up (0 north, +pi/2 west) -> PX4 heading about down (0 north, +pi/2 east)."""
    return -yaw_nwu_rad


def heading_nwu_from_ned(yaw_ned_rad: float) -> float:
    """PX4 heading about down -> yaw about up. Also for yaw rates."""
    return -yaw_ned_rad

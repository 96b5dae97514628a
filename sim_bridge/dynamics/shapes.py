"""Finite obstacles beside the infinite planes (params.Wall): boxes, finite walls and vertical poles.

Each carries the same surface parameters as a Wall (Hunt-Crossley k_c, c_a, exponent, Coulomb mu,
optional friction axis of eq. 14, name, and `floor`: contacts with it count as floor contacts, not
wall contacts). Geometry, world NWU [m]:
- Box(center_nwu_m, size_m, yaw_deg): a box with full edge lengths size_m along its axes, turned
  by yaw_deg about world z;
- FiniteWall(center_nwu_m, normal_nwu, width_m, height_m, thickness_m, up_nwu): a rectangle of
  width x height centred at center_nwu_m in the plane normal . x = normal . center (normal from free
  space into the wall, as for Wall), with the wall's body `thickness_m` behind it; height runs along
  up_nwu projected onto the plane, width along up x normal. The contact treats it as a box (its
  faces, edges and corners); away from its edges it is exactly the plane Wall(normal, normal . center);
- Pole(center_xy_m, radius_m, z_max_m, z_min_m): the points within radius_m of the vertical segment
  from z_min_m + radius_m to z_max_m - radius_m above (x, y): a vertical cylinder filling the height
  range [z_min_m, z_max_m], with hemispherical ends of its radius.
The contact law is the planes' (shape_contact.py, docs/model.md s.5).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, TYPE_CHECKING

import numpy as np

from arq_contracts.errors import UserError, require_finite, require_positive
from sim_bridge.dynamics.params import C_A_WALL_DEFAULT, HC_EXPONENT, K_C_WALL_N_M, MU, Wall
from sim_bridge.dynamics.shape_contact import (
    KIND_BOX, KIND_POLE, W_AXES, W_CTR, W_FACE_OFF, W_HALF, W_KIND,
)

if TYPE_CHECKING:
    from numpy.typing import ArrayLike


def check_surface(obj: Obstacle) -> None:
    """Validate the surface fields every obstacle shares (errors name `obj.name.field`); normalizes the friction axis."""
    name = obj.name
    if not isinstance(name, str) or not name:
        raise UserError(f"an obstacle's name must be a non-empty string, got {name!r}")
    require_positive(f"{name}.k_c_N_m", obj.k_c_N_m)
    require_positive(f"{name}.exponent", obj.exponent)
    for key in ("c_a", "mu"):
        v = getattr(obj, key)
        require_finite(f"{name}.{key}", v)
        if v < 0:
            raise UserError(f"{name}.{key} must be >= 0, got {v!r}")
    if not isinstance(obj.floor, bool):
        raise UserError(f"{name}.floor must be true or false, got {obj.floor!r}")
    if obj.friction_axis_nwu is not None:
        object.__setattr__(obj, "friction_axis_nwu", unit(f"{name}.friction_axis_nwu", obj.friction_axis_nwu))


def unit(what: str, v: ArrayLike) -> tuple[float, float, float]:
    """v normalized (a UserError naming `what` unless v is a finite non-zero 3-vector)."""
    a = np.asarray(v, dtype=float) if _is_vector(v) else None
    if a is None or a.shape != (3,) or not np.all(np.isfinite(a)) or not np.linalg.norm(a) > 1e-12:
        raise UserError(f"{what} must be a non-zero 3-vector, got {v!r}")
    return tuple(float(c) for c in a / np.linalg.norm(a))


def _is_vector(v) -> bool:
    return isinstance(v, (list, tuple, np.ndarray)) and all(
        isinstance(c, (int, float, np.floating, np.integer)) and not isinstance(c, bool) for c in v)


def _vec3(what: str, v) -> tuple[float, float, float]:
    if not _is_vector(v) or len(v) != 3:
        raise UserError(f"{what} must be a list of 3 numbers, got {v!r}")
    require_finite(what, v)
    return tuple(float(c) for c in v)


def _surface_row(obj, row: np.ndarray) -> None:
    row[4] = obj.k_c_N_m
    row[5] = obj.c_a
    row[6] = obj.mu
    row[7] = obj.exponent
    if obj.friction_axis_nwu is not None:
        row[8:11] = obj.friction_axis_nwu


def _box_row(row: np.ndarray, center, axes: np.ndarray, half, front_offset: float | None = None) -> None:
    """Box geometry into a packed row; front_offset: the exact offset of the +E_1 face (a finite wall's plane)."""
    c = np.asarray(center, dtype=float)
    row[W_KIND] = KIND_BOX
    row[W_CTR:W_CTR + 3] = c
    row[W_AXES:W_AXES + 9] = axes.ravel()
    row[W_HALF:W_HALF + 3] = half
    for i in range(3):
        for k, sg in enumerate((1.0, -1.0)):
            row[W_FACE_OFF + 2 * i + k] = sg * float(axes[i] @ c) - half[i]
    if front_offset is not None:
        row[W_FACE_OFF] = front_offset


@dataclass(frozen=True, kw_only=True)
class Box:
    """A box (full edge lengths `size_m` along its axes) centred at `center_nwu_m`, yawed `yaw_deg` about world z."""

    center_nwu_m: tuple[float, float, float]
    size_m: tuple[float, float, float]
    yaw_deg: float = 0.0
    k_c_N_m: float = K_C_WALL_N_M
    c_a: float = C_A_WALL_DEFAULT  # [s/m]
    mu: float = MU
    exponent: float = HC_EXPONENT
    name: str = "box"
    friction_axis_nwu: tuple[float, float, float] | None = None
    floor: bool = False

    def __post_init__(self) -> None:
        check_surface(self)
        object.__setattr__(self, "center_nwu_m", _vec3(f"{self.name}.center_nwu_m", self.center_nwu_m))
        size = _vec3(f"{self.name}.size_m", self.size_m)
        for i, v in enumerate(size):
            require_positive(f"{self.name}.size_m[{i}]", v)
        object.__setattr__(self, "size_m", size)
        require_finite(f"{self.name}.yaw_deg", self.yaw_deg)

    @property
    def axes_nwu(self) -> np.ndarray:
        """The box's axes E_1, E_2, E_3 as rows (world)."""
        cy, sy = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        return np.array([[cy, sy, 0.0], [-sy, cy, 0.0], [0.0, 0.0, 1.0]])

    def pack_into(self, row: np.ndarray) -> None:
        _surface_row(self, row)
        _box_row(row, self.center_nwu_m, self.axes_nwu, 0.5 * np.asarray(self.size_m))

    def describe(self) -> str:
        c = tuple(round(v, 3) for v in self.center_nwu_m)
        return f"{self.name} box at {c} size {tuple(round(v, 3) for v in self.size_m)} yaw {self.yaw_deg:g} deg"

    def with_(self, **changes: Any) -> "Box":
        return replace(self, **changes)


@dataclass(frozen=True, kw_only=True)
class FiniteWall:
    """A rectangular wall: the face the robot meets is width_m x height_m, centred at center_nwu_m, normal_nwu
    pointing into the wall; the wall is thickness_m deep behind it (see the module docstring)."""

    center_nwu_m: tuple[float, float, float]
    normal_nwu: tuple[float, float, float]
    width_m: float
    height_m: float
    thickness_m: float = 0.1
    up_nwu: tuple[float, float, float] = (0.0, 0.0, 1.0)
    k_c_N_m: float = K_C_WALL_N_M
    c_a: float = C_A_WALL_DEFAULT  # [s/m]
    mu: float = MU
    exponent: float = HC_EXPONENT
    name: str = "finite_wall"
    friction_axis_nwu: tuple[float, float, float] | None = None
    floor: bool = False

    def __post_init__(self) -> None:
        check_surface(self)
        object.__setattr__(self, "center_nwu_m", _vec3(f"{self.name}.center_nwu_m", self.center_nwu_m))
        n = unit(f"{self.name}.normal_nwu", self.normal_nwu)
        object.__setattr__(self, "normal_nwu", n)
        up = unit(f"{self.name}.up_nwu", self.up_nwu)
        if abs(float(np.dot(up, n))) > 1.0 - 1e-9:
            raise UserError(f"{self.name}.up_nwu must not be parallel to normal_nwu (it gives the face's height direction)")
        object.__setattr__(self, "up_nwu", up)
        for key in ("width_m", "height_m", "thickness_m"):
            require_positive(f"{self.name}.{key}", getattr(self, key))

    @property
    def axes_nwu(self) -> np.ndarray:
        """Rows: the normal (E_1, into the wall), the width direction up x normal (E_2), the height direction (E_3)."""
        n = np.asarray(self.normal_nwu)
        h = np.asarray(self.up_nwu) - np.dot(self.up_nwu, n) * n
        h /= np.linalg.norm(h)
        return np.array([n, np.cross(h, n), h])

    @property
    def offset_m(self) -> float:
        """The face's plane: normal . x = offset_m (as Wall)."""
        return float(np.dot(self.normal_nwu, self.center_nwu_m))

    def pack_into(self, row: np.ndarray) -> None:
        _surface_row(self, row)
        E = self.axes_nwu
        ctr = np.asarray(self.center_nwu_m) + 0.5 * self.thickness_m * E[0]
        _box_row(row, ctr, E, 0.5 * np.array([self.thickness_m, self.width_m, self.height_m]), front_offset=self.offset_m)

    def describe(self) -> str:
        c = tuple(round(v, 3) for v in self.center_nwu_m)
        n = tuple(round(v, 3) for v in self.normal_nwu)
        return f"{self.name} finite wall at {c} n={n} {self.width_m:g} x {self.height_m:g} m"

    def with_(self, **changes: Any) -> "FiniteWall":
        return replace(self, **changes)


@dataclass(frozen=True, kw_only=True)
class Pole:
    """A vertical pole of radius_m about (x, y) = center_xy_m filling z_min_m..z_max_m (hemispherical ends)."""

    center_xy_m: tuple[float, float]
    radius_m: float
    z_max_m: float
    z_min_m: float = 0.0
    k_c_N_m: float = K_C_WALL_N_M
    c_a: float = C_A_WALL_DEFAULT  # [s/m]
    mu: float = MU
    exponent: float = HC_EXPONENT
    name: str = "pole"
    friction_axis_nwu: tuple[float, float, float] | None = None
    floor: bool = False

    def __post_init__(self) -> None:
        check_surface(self)
        xy = self.center_xy_m
        if not _is_vector(xy) or len(xy) != 2:
            raise UserError(f"{self.name}.center_xy_m must be a list of 2 numbers, got {xy!r}")
        require_finite(f"{self.name}.center_xy_m", xy)
        object.__setattr__(self, "center_xy_m", (float(xy[0]), float(xy[1])))
        require_positive(f"{self.name}.radius_m", self.radius_m)
        require_finite(f"{self.name}.z_min_m", self.z_min_m)
        require_finite(f"{self.name}.z_max_m", self.z_max_m)
        if not self.z_max_m - self.z_min_m >= 2.0 * self.radius_m:
            raise UserError(f"{self.name}: z_max_m - z_min_m must be at least 2 radius_m (the two hemispherical "
                            f"ends), got {self.z_min_m!r}..{self.z_max_m!r} with radius_m {self.radius_m!r}")

    def pack_into(self, row: np.ndarray) -> None:
        _surface_row(self, row)
        row[W_KIND] = KIND_POLE
        row[W_CTR:W_CTR + 3] = (self.center_xy_m[0], self.center_xy_m[1], 0.5 * (self.z_min_m + self.z_max_m))
        row[W_HALF] = 0.5 * (self.z_max_m - self.z_min_m) - self.radius_m
        row[W_HALF + 1] = self.radius_m

    def describe(self) -> str:
        x, y = self.center_xy_m
        return f"{self.name} pole at ({x:g}, {y:g}) r={self.radius_m:g} m z={self.z_min_m:g}..{self.z_max_m:g} m"

    def with_(self, **changes: Any) -> "Pole":
        return replace(self, **changes)


#: The finite shapes (params.Wall is the infinite plane).
SHAPES = (Box, FiniteWall, Pole)
#: Anything a robot can touch.
Obstacle = Wall | Box | FiniteWall | Pole

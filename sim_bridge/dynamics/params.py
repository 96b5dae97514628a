"""Robot and wall parameters (SI units, body FLU, world NWU), validated at construction.

Sources (docs/model.md has the full table and the reasoning):
- Table I (flying robots, without battery): mass, inertia at full arm length, L = 0.19 m, cage
  radius 0.11 m, maximum payload.
- Table II (slider test, robots plus a ~1.048 kg sliding bar): m_b = 1.882 kg, m_a = 0.2 kg (read as
  all four arms together, 0.05 kg each), m_rigid = 1.892 kg, k_l = 5e3 N/m, b_l = 90 N s/m,
  mu = 0.8, k_c = 2e5 N/m (wall) and 1.2e5 N/m (mat).
- Assumptions: battery mass inferred from the hover flight times (battery_mass_from_flight_times),
  yaw moment coefficient c_tau, battery as a uniform box, contact regularization constants.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from enum import Enum
from collections.abc import Sequence
from typing import Any, TYPE_CHECKING

import numpy as np

from arq_contracts.errors import UserError, require_finite, require_positive
from arq_contracts.types import ARM_DIRS_FLU, GRAVITY_M_S2

if TYPE_CHECKING:
    from numpy.typing import ArrayLike
    from .shapes import Obstacle

#: Table I
TABLE1_MASS_NO_BATTERY_KG = {"arq": 1.034, "quad": 0.844}
TABLE1_INERTIA_DIAG_KG_M2 = {"arq": (0.0100, 0.0116, 0.0197), "quad": (0.0092, 0.0107, 0.0179)}
TABLE1_MAX_PAYLOAD_KG = {"arq": 1.38, "quad": 1.64}
TABLE1_HOVER_TIME_S = {"arq": 461.0, "quad": 573.0}
ARM_LENGTH_M = 0.19
CAGE_RADIUS_M = 0.11
#: Table II: m_b (ARQ's body on the slider), m_a (all four arms) and m_rigid (Quad on the slider) [kg].
TABLE2_M_B_KG = 1.882
TABLE2_M_A_KG = 0.2
TABLE2_M_RIGID_KG = 1.892
#: The slider bar is m_rigid - Quad's mass (1.892 - 0.844); ARQ + bar = m_b + m_a = 1.882 + 0.2 = 2.082.
SLIDER_BAR_KG = TABLE2_M_RIGID_KG - TABLE1_MASS_NO_BATTERY_KG["quad"]
ARM_MASS_KG = TABLE2_M_A_KG / 4.0
K_L_N_M = 5.0e3
B_L_N_S_M = 90.0
MU = 0.8
K_C_WALL_N_M = 2.0e5
K_C_MAT_N_M = 1.2e5
HC_EXPONENT = 1.5

#: Assumption: yaw moment per newton of thrust [m], a typical 9-10 inch propeller value (PX4 SITL's
#: iris uses 0.016). Only yaw dynamics depend on it; no result of Section V-A does.
C_TAU_M = 0.016
#: Assumption: battery as a uniform box centred on the body origin (a 4S ~3300 mAh LiPo), [m].
BATTERY_BOX_M = (0.135, 0.043, 0.030)


class CageContactPoint(str, Enum):
    """Where on the cage ring a wall pushes (contact.py; the value is its name in files and switches)."""

    #: the ring's extreme point towards the wall (the geometric truth for a rigid ring; the default)
    RING_EXTREME = "ring_extreme"
    #: eq. (13)'s p_c = c_j + r0 ((R e_j).n) n as a point: at the motor's height
    EQ13_MOTOR_HEIGHT = "eq13_motor_height"
    #: eq. (13)'s depth with the force at the ring point along the arm, c_j + r0 R e_j (its contact power)
    EQ13_ARM_POINT = "eq13_arm_point"


#: CageContactPoint -> its code in the packed parameters (contact.P_CPOINT, CPOINT_*)
CAGE_CONTACT_CODES = {CageContactPoint.RING_EXTREME: 0.0, CageContactPoint.EQ13_MOTOR_HEIGHT: 1.0,
                      CageContactPoint.EQ13_ARM_POINT: 2.0}


def battery_mass_from_flight_times(
    m_arq_kg: float = TABLE1_MASS_NO_BATTERY_KG["arq"],
    m_quad_kg: float = TABLE1_MASS_NO_BATTERY_KG["quad"],
    t_arq_s: float = TABLE1_HOVER_TIME_S["arq"],
    t_quad_s: float = TABLE1_HOVER_TIME_S["quad"],
) -> float:
    """Battery mass [kg] that makes both hover times consistent with one battery.

    Momentum theory: hover power ~ m^1.5, so t_arq / t_quad = ((m_quad + b) / (m_arq + b))^1.5;
    solve for b (linear once the ratio is raised to 2/3). Gives 0.374 kg for Table I.
    """
    r = (t_arq_s / t_quad_s) ** (2.0 / 3.0)
    return (r * m_arq_kg - m_quad_kg) / (1.0 - r)


BATTERY_KG = battery_mass_from_flight_times()


def _box_inertia_diag(m_kg: float, dims_m: tuple[float, float, float]) -> tuple[float, float, float]:
    a, b, c = dims_m
    return (m_kg * (b * b + c * c) / 12.0, m_kg * (a * a + c * c) / 12.0, m_kg * (a * a + b * b) / 12.0)


def arm_point_inertia_kg_m2(arm_mass_kg: float, arm_length_m: ArrayLike) -> np.ndarray:
    """Inertia [kg m^2] about the body origin of four point masses at l_j e_j (body FLU).

    sum_j m_a l_j^2 (I - e_j e_j^T): the part of the robot's inertia that changes with arm length.
    """
    lengths = np.broadcast_to(np.asarray(arm_length_m, dtype=float), (4,))
    out = np.zeros((3, 3))
    for j in range(4):
        e = ARM_DIRS_FLU[j]
        out += arm_mass_kg * lengths[j] ** 2 * (np.eye(3) - np.outer(e, e))
    return out


@dataclass(frozen=True)
class RobotParams:
    """Physical parameters of one robot configuration.

    Mass model: a main body (mass `body_mass_kg`, centre of mass at the body origin) and four arms,
    each a point mass `arm_mass_kg` at l_j e_j (motor, propeller and cage ride on the arm).
    `inertia_diag_kg_m2` is the whole robot's inertia at full arm length (Table I form, principal
    axes = body FLU axes); the main body's own part is that minus the arm point masses at L.
    `compliant` says whether the arms are spring-loaded (k_l, b_l used) or rigid.
    `gravity_m_s2` is 0 for slider configurations (the bar carries the weight).
    """

    name: str
    compliant: bool
    body_mass_kg: float
    arm_mass_kg: float
    inertia_diag_kg_m2: tuple[float, float, float]
    arm_length_m: float = ARM_LENGTH_M
    cage_radius_m: float = CAGE_RADIUS_M
    c_tau_m: float = C_TAU_M
    max_thrust_per_motor_N: float = 6.0
    k_l_N_m: float = K_L_N_M
    b_l_N_s_m: float = B_L_N_S_M
    gravity_m_s2: float = GRAVITY_M_S2
    #: Contact regularization (docs/model.md): ring-tilt scale and friction velocity scale.
    ring_eps: float = 0.01
    friction_v_eps_m_s: float = 0.01
    #: where on the cage ring a wall pushes (CageContactPoint; a switch of the issue-10 ablation)
    cage_contact_point: str = CageContactPoint.RING_EXTREME.value

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "cage_contact_point", CageContactPoint(self.cage_contact_point).value)
        except ValueError:
            raise UserError(f"{self.name}.cage_contact_point must be one of "
                            f"{', '.join(c.value for c in CageContactPoint)}, got {self.cage_contact_point!r}") from None
        require_positive(f"{self.name}.body_mass_kg", self.body_mass_kg)
        require_positive(f"{self.name}.arm_mass_kg", self.arm_mass_kg)
        require_positive(f"{self.name}.arm_length_m", self.arm_length_m)
        require_positive(f"{self.name}.cage_radius_m", self.cage_radius_m)
        require_positive(f"{self.name}.max_thrust_per_motor_N", self.max_thrust_per_motor_N)
        require_positive(f"{self.name}.ring_eps", self.ring_eps)
        require_positive(f"{self.name}.friction_v_eps_m_s", self.friction_v_eps_m_s)
        require_finite(f"{self.name}.c_tau_m", self.c_tau_m)
        require_finite(f"{self.name}.gravity_m_s2", self.gravity_m_s2)
        if self.gravity_m_s2 < 0:
            raise UserError(f"{self.name}.gravity_m_s2 must be >= 0, got {self.gravity_m_s2!r}")
        if len(self.inertia_diag_kg_m2) != 3:
            raise UserError(f"{self.name}.inertia_diag_kg_m2 must have 3 entries")
        for i, v in enumerate(self.inertia_diag_kg_m2):
            require_positive(f"{self.name}.inertia_diag_kg_m2[{i}]", v)
        if self.compliant:
            require_positive(f"{self.name}.k_l_N_m", self.k_l_N_m)
            require_finite(f"{self.name}.b_l_N_s_m", self.b_l_N_s_m)
            if self.b_l_N_s_m < 0:
                raise UserError(f"{self.name}.b_l_N_s_m must be >= 0, got {self.b_l_N_s_m!r}")
        ev = np.linalg.eigvalsh(self.body_inertia_kg_m2)
        if not ev.min() > 0:
            raise UserError(
                f"{self.name}.inertia_diag_kg_m2 is smaller than the arms' point masses alone "
                f"(body inertia eigenvalues {ev}); lower arm_mass_kg or raise the inertia"
            )

    @property
    def mass_kg(self) -> float:
        """Total mass [kg]."""
        return self.body_mass_kg + 4.0 * self.arm_mass_kg

    @property
    def inertia_kg_m2(self) -> np.ndarray:
        """Whole-robot inertia about the body origin at full arm length [kg m^2], body FLU (3x3)."""
        return np.diag(np.asarray(self.inertia_diag_kg_m2, dtype=float))

    @property
    def body_inertia_kg_m2(self) -> np.ndarray:
        """Main body inertia (plus the arms' rotation about their own centres) [kg m^2], 3x3."""
        return self.inertia_kg_m2 - arm_point_inertia_kg_m2(self.arm_mass_kg, self.arm_length_m)

    def inertia_at_kg_m2(self, arm_length_m: ArrayLike) -> np.ndarray:
        """Whole-robot inertia about the body origin for arm lengths l_j [m] (scalar or (4,))."""
        return self.body_inertia_kg_m2 + arm_point_inertia_kg_m2(self.arm_mass_kg, arm_length_m)

    @property
    def hover_thrust_per_motor_N(self) -> float:
        return self.mass_kg * GRAVITY_M_S2 / 4.0

    def with_(self, **changes: Any) -> "RobotParams":
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)


#: c_a [s/m] of the paper's rigid wall, identified from Quad's physical COR 0.526 at 1.85 m/s
#: (scenarios.validation.calibrate_c_a; one cage): the default for walls and floors.
C_A_WALL_DEFAULT = 0.468


@dataclass(frozen=True)
class Wall:
    """A planar obstacle: points with normal.p > offset are inside it (defaults: the paper's rigid wall).
    Finite obstacles with the same surface fields: shapes.py (Box, FiniteWall, Pole).

    `normal_nwu` points from free space INTO the obstacle (normalized here; `offset_m` is the
    distance of the plane along the unit normal). A floor at z = 0 is Wall((0, 0, -1), 0.0).
    Contact: Hunt-Crossley f_n = k_c d^n (1 + 1.5 c_a d_dot) (b_c = 1.5 c_a k_c), Coulomb friction mu.
    """

    normal_nwu: tuple[float, float, float]
    offset_m: float
    k_c_N_m: float = K_C_WALL_N_M
    c_a: float = C_A_WALL_DEFAULT  # [s/m]
    mu: float = MU
    exponent: float = HC_EXPONENT
    name: str = "wall"
    #: None: Coulomb friction against the full tangential velocity. A unit vector in the plane:
    #: friction only along it, as the paper's eq. (14) does with e_Z (`paper_friction`).
    friction_axis_nwu: tuple[float, float, float] | None = None
    #: True: contacts with this surface are floor contacts (the ground), not wall contacts.
    floor: bool = False

    def __post_init__(self) -> None:
        n = np.asarray(self.normal_nwu, dtype=float)
        if n.shape != (3,):
            raise UserError(f"{self.name}.normal_nwu must have 3 components, got {self.normal_nwu!r}")
        require_finite(f"{self.name}.normal_nwu", n)
        norm = float(np.linalg.norm(n))
        if not norm > 1e-12:
            raise UserError(f"{self.name}.normal_nwu must be non-zero, got {self.normal_nwu!r}")
        object.__setattr__(self, "normal_nwu", tuple(float(c) for c in n / norm))
        require_finite(f"{self.name}.offset_m", self.offset_m)
        if not isinstance(self.floor, bool):
            raise UserError(f"{self.name}.floor must be true or false, got {self.floor!r}")
        require_positive(f"{self.name}.k_c_N_m", self.k_c_N_m)
        require_positive(f"{self.name}.exponent", self.exponent)
        for key in ("c_a", "mu"):
            v = getattr(self, key)
            require_finite(f"{self.name}.{key}", v)
            if v < 0:
                raise UserError(f"{self.name}.{key} must be >= 0, got {v!r}")
        if self.friction_axis_nwu is not None:
            a = np.asarray(self.friction_axis_nwu, dtype=float)
            if a.shape != (3,) or not np.all(np.isfinite(a)) or not np.linalg.norm(a) > 1e-12:
                raise UserError(f"{self.name}.friction_axis_nwu must be a non-zero 3-vector, got {self.friction_axis_nwu!r}")
            a = a / np.linalg.norm(a)
            if abs(float(a @ (n / norm))) > 1e-6:
                raise UserError(f"{self.name}.friction_axis_nwu must lie in the wall's plane (orthogonal to normal_nwu)")
            object.__setattr__(self, "friction_axis_nwu", tuple(float(c) for c in a))

    def with_(self, **changes: Any) -> "Wall":
        return replace(self, **changes)

    def describe(self) -> str:
        return f"{self.name} n={tuple(round(c, 3) for c in self.normal_nwu)} d={self.offset_m:g} m"


def paper_friction(wall: Wall) -> Wall:
    """The wall with the paper's friction (eq. 14): along world z only (for vertical walls)."""
    return wall.with_(friction_axis_nwu=(0.0, 0.0, 1.0))


def floor(k_c_N_m: float = K_C_WALL_N_M, c_a: float = C_A_WALL_DEFAULT, mu: float = MU, z_m: float = 0.0) -> Wall:
    """The ground plane z = z_m (free space above), by default as hard as the paper's wall.

    Hunt-Crossley damping vanishes with the penetration, so a robot bouncing on a floor settles in
    a few seconds (ring-down of the ~23 Hz contact mode, damping ratio ~2 %); start a robot that is
    meant to sit on the ground with Robot.resting_state.
    """
    return Wall((0.0, 0.0, -1.0), -float(z_m), k_c_N_m=k_c_N_m, c_a=c_a, mu=mu, name="floor", floor=True)


def _flying(name: str, compliant: bool) -> RobotParams:
    m_nb = TABLE1_MASS_NO_BATTERY_KG[name]
    bat = _box_inertia_diag(BATTERY_KG, BATTERY_BOX_M)
    inertia = tuple(a + b for a, b in zip(TABLE1_INERTIA_DIAG_KG_M2[name], bat))
    # Max thrust from the maximum payload: (mass w/o battery + payload) g, shared by four motors.
    f_max = (m_nb + TABLE1_MAX_PAYLOAD_KG[name]) * GRAVITY_M_S2 / 4.0
    return RobotParams(
        name=name,
        compliant=compliant,
        body_mass_kg=m_nb + BATTERY_KG - 4 * ARM_MASS_KG,
        arm_mass_kg=ARM_MASS_KG,
        inertia_diag_kg_m2=inertia,
        max_thrust_per_motor_N=f_max,
    )


#: Flying ARQ: Table I + battery; compliant arms.
ARQ = _flying("arq", compliant=True)
#: Flying Quad: Table I + the same battery; rigid arms.
QUAD = _flying("quad", compliant=False)

#: Slider configurations (Table II): robot without battery plus the sliding bar, no gravity
#: (the bar carries the weight), inertia of Table I (rotation is not excited head-on).
ARQ_SLIDER = RobotParams(
    name="arq_slider",
    compliant=True,
    body_mass_kg=TABLE2_M_B_KG,
    arm_mass_kg=ARM_MASS_KG,
    inertia_diag_kg_m2=TABLE1_INERTIA_DIAG_KG_M2["arq"],
    max_thrust_per_motor_N=ARQ.max_thrust_per_motor_N,
    gravity_m_s2=0.0,
)
QUAD_SLIDER = RobotParams(
    name="quad_slider",
    compliant=False,
    body_mass_kg=TABLE2_M_RIGID_KG - 4 * ARM_MASS_KG,
    arm_mass_kg=ARM_MASS_KG,
    inertia_diag_kg_m2=TABLE1_INERTIA_DIAG_KG_M2["quad"],
    max_thrust_per_motor_N=QUAD.max_thrust_per_motor_N,
    gravity_m_s2=0.0,
)
#: Fig. 8 configurations: the slider test without the bar (Table I masses, no battery).
ARQ_SWEEP = ARQ_SLIDER.with_(name="arq_sweep", body_mass_kg=TABLE1_MASS_NO_BATTERY_KG["arq"] - 4 * ARM_MASS_KG)
QUAD_SWEEP = QUAD_SLIDER.with_(name="quad_sweep", body_mass_kg=TABLE1_MASS_NO_BATTERY_KG["quad"] - 4 * ARM_MASS_KG)

#: Table II surfaces; c_a is identified per surface by scenarios.validation.calibrate_c_a.
WALL_K_C_N_M = K_C_WALL_N_M
MAT_K_C_N_M = K_C_MAT_N_M


def pack_params(p: RobotParams) -> np.ndarray:
    """Flat float64 vector for the jitted models (index names P_* in contact.py)."""
    out = np.zeros(44)  # 40..43: integrator settings, set by Robot
    out[0] = p.body_mass_kg
    out[1] = p.arm_mass_kg
    out[2:11] = p.body_inertia_kg_m2.ravel()
    out[11] = p.arm_length_m
    out[12] = p.cage_radius_m
    out[13] = p.c_tau_m
    out[14] = p.k_l_N_m if p.compliant else 0.0
    out[15] = p.b_l_N_s_m if p.compliant else 0.0
    out[16] = p.gravity_m_s2
    out[17] = p.ring_eps
    out[18] = p.friction_v_eps_m_s
    out[19] = CAGE_CONTACT_CODES[CageContactPoint(p.cage_contact_point)]  # contact.P_CPOINT
    out[20:29] = p.inertia_kg_m2.ravel()
    out[29:38] = np.linalg.inv(p.inertia_kg_m2).ravel()
    return out


def pack_walls(walls: Sequence[Obstacle]) -> np.ndarray:
    """(n_walls, N_WALL_COLS) float64: normal xyz, offset, k_c, c_a, mu, exponent, friction axis (0: full),
    then the kind (0 for planes) and a finite shape's geometry (sim_bridge/dynamics/shape_contact.py)."""
    from sim_bridge.dynamics.shape_contact import N_WALL_COLS
    from sim_bridge.dynamics.shapes import SHAPES

    arr = np.zeros((len(walls), N_WALL_COLS))
    for i, w in enumerate(walls):
        if isinstance(w, SHAPES):
            w.pack_into(arr[i])
            continue
        if not isinstance(w, Wall):
            raise UserError(f"walls[{i}] must be a Wall, Box, FiniteWall or Pole, got {type(w).__name__}")
        arr[i, 0:3] = w.normal_nwu
        arr[i, 3] = w.offset_m
        arr[i, 4] = w.k_c_N_m
        arr[i, 5] = w.c_a
        arr[i, 6] = w.mu
        arr[i, 7] = w.exponent
        if w.friction_axis_nwu is not None:
            arr[i, 8:11] = w.friction_axis_nwu
    return arr


#: Named configurations, for files and command lines.
CONFIGS = {p.name: p for p in (ARQ, QUAD, ARQ_SLIDER, QUAD_SLIDER, ARQ_SWEEP, QUAD_SWEEP)}


def params_from_dict(table: dict, where: str = "robot") -> RobotParams:
    """RobotParams from a mapping: `base` (a name in CONFIGS, default "arq") plus fields to override.

    Every key is checked: an unknown key, a wrong type or an out-of-range value raises UserError
    naming `where.key`.
    """
    import dataclasses

    if not isinstance(table, dict):
        raise UserError(f"{where} must be a table of parameters")
    table = dict(table)
    base_name = table.pop("base", "arq")
    if base_name not in CONFIGS:
        raise UserError(f"{where}.base must be one of {sorted(CONFIGS)}, got {base_name!r}")
    base = CONFIGS[base_name]
    fields = {f.name: f for f in dataclasses.fields(RobotParams)}
    changes = {}
    for key, value in table.items():
        if key not in fields:
            raise UserError(f"{where}.{key}: unknown key (known: base, {', '.join(sorted(fields))})")
        current = getattr(base, key)
        if isinstance(current, bool):
            if not isinstance(value, bool):
                raise UserError(f"{where}.{key} must be true or false, got {value!r}")
        elif isinstance(current, str):
            if not isinstance(value, str):
                raise UserError(f"{where}.{key} must be a string, got {value!r}")
        elif isinstance(current, tuple):
            if not (isinstance(value, (list, tuple)) and len(value) == len(current)
                    and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
                raise UserError(f"{where}.{key} must be a list of {len(current)} numbers, got {value!r}")
            value = tuple(float(v) for v in value)
        else:
            if not (isinstance(value, (int, float)) and not isinstance(value, bool)):
                raise UserError(f"{where}.{key} must be a number, got {value!r}")
            value = float(value)
        changes[key] = value
    try:
        return replace(base, **changes)
    except UserError as exc:
        raise UserError(f"{where}: {exc}") from None


def load_params(path: str, table: str = "robot") -> RobotParams:
    """RobotParams from the [table] of a TOML file (see params_from_dict); errors name file and key."""
    import tomllib

    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{path}: not valid TOML ({exc})") from None
    if table not in doc:
        raise UserError(f"{path}: no [{table}] table")
    return params_from_dict(doc[table], where=f"{path}: {table}")

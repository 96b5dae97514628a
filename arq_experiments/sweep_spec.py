"""The sweep spec (`arq-sim sweep SPEC.toml`): a TOML file -> the list of trials, checked before any work.

Format (docs/sweeps.md has the reference):

    [grid]
    robot = ["arq", "quad"]        # required
    speed_m_s = [2.0, 3.5]         # required (approach speed)
    pitch_deg = [0.0, -45.0]       # required (contact pitch, + nose down)
    seeds = 2                      # seeds per cell (default 1): seed0, seed0 + 1, ...
    seed0 = 0
    yaw_deg = [0.0]                # heading against the wall's normal
    wall_angle_deg = [0.0]         # the paper's wall turned about the vertical
    friction = ["coulomb"]         # wall friction law: coulomb | paper (eq. 14)
    wall_mu = [0.8]                # omitted: Table II's
    world = "wall"                 # the paper's wall, or walls TOML files (paths relative to the spec)
    autopilot = "emulated"         # emulated | px4 (real PX4 SITL, one instance per trial), or both
    px4_dir = "/opt/px4-sitl"      # with px4: the build folder on every worker (default: $ARQ_PX4_DIR there)
    px4_instances = [11, 39]       # with px4: the PX4 instance indices the trials may take on each machine

    [params]                       # robot-parameter overrides for every robot: RobotParams field = value(s)
    mass_kg = ...
    [params.arq]                   # ... or for one robot only
    k_l_N_m = [2500.0, 5000.0, 10000.0]
    b_l_N_s_m = [45.0, 90.0]

Every axis takes one value or a list; the trials are the product of the axes (and of the params'
value lists, per robot) times the seeds. Unknown tables or keys, wrong types, duplicates and
out-of-range values fail with one line naming the key (arq_experiments.grid.Grid.validate holds
the ranges, from arq_experiments.limits).
"""
from __future__ import annotations

import hashlib
import itertools
import math
from dataclasses import dataclass
from pathlib import Path

from arq_contracts.cli_checks import SEED_MAX, parse_toml_bytes, read_regular_file
from arq_contracts.errors import UserError
from arq_experiments.grid import AUTOPILOTS, PX4_INSTANCES, ROBOTS, SEEDS_MAX, WORLD_WALL, Grid, TrialSpec
from arq_experiments.limits import FRICTION_LAWS, WALL_MU_MAX

#: a sweep larger than this is a typo (a seeds or an axis too many)
MAX_TRIALS = 1_000_000
#: [grid] key -> (kind, required); kind: "num" (number axis), "str" (string axis), "int" (integer scalar)
GRID_KEYS = {
    "robot": ("str", True), "speed_m_s": ("num", True), "pitch_deg": ("num", True),
    "seeds": ("int", False), "seed0": ("int", False), "yaw_deg": ("num", False), "wall_angle_deg": ("num", False),
    "friction": ("str", False), "wall_mu": ("num", False), "world": ("str", False), "autopilot": ("str", False),
    "px4_dir": ("str", False), "px4_instances": ("pair", False),
}


@dataclass(frozen=True)
class SweepSpec:
    """A checked spec: its trials (in the order of the product), the autopilot and where it came from."""

    trials: tuple[TrialSpec, ...]
    path: str
    text_sha256: str
    #: the axes that take more than one value ({name: values}), for the summary and the report
    axes: dict
    raw: bytes = b""  # the file's bytes (kept beside the results)


def _axis(table: dict, key: str, kind: str, where: str) -> list:
    v = table[key]
    values = v if isinstance(v, list) else [v]
    if not values:
        raise UserError(f"{where}: {key} is an empty list")
    for x in values:
        if kind == "num":
            # bool is an int in Python, not a number in a spec
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                raise UserError(f"{where}: {key} must be a number or a list of numbers, got {x!r}")
        elif not isinstance(x, str):
            raise UserError(f"{where}: {key} must be a string or a list of strings, got {x!r}")
    values = [float(x) for x in values] if kind == "num" else values
    dup = sorted({x for x in values if values.count(x) > 1}, key=str)
    if dup:
        raise UserError(f"{where}: {key} lists {dup[0]!r} more than once")
    return values


def _int(table: dict, key: str, lo: int, hi: int, where: str) -> int:
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise UserError(f"{where}: {key} must be an integer in [{lo}, {hi}], got {v!r}")
    return v


def _param_variants(table: dict, where: str) -> dict[str, list]:
    """{field: [values]} of a [params] table (sub-tables excluded); a list of lists for tuple fields."""
    out = {}
    for k, v in table.items():
        if isinstance(v, dict):
            continue
        values = v if isinstance(v, list) else [v]  # a list of lists: values of a tuple field (inertia)
        if not values:
            raise UserError(f"{where}: {k} is an empty list")
        for x in values:
            ok = (isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)) or isinstance(x, str) \
                or (isinstance(x, list) and all(isinstance(y, (int, float)) and not isinstance(y, bool) for y in x))
            if not ok:  # a string is a named choice (cage_contact_point); RobotParams checks its value
                raise UserError(f"{where}: {k} must be a number, a name or a list of them, got {x!r}")
        if any(isinstance(x, str) for x in values) and k not in _named_fields():
            raise UserError(f"{where}: {k} must be a number or a list of numbers, got {values!r}")
        if len(set(map(str, values))) != len(values):
            raise UserError(f"{where}: {k} lists a value more than once")
        out[k] = [tuple(float(y) for y in x) if isinstance(x, list) else x if isinstance(x, str) else float(x)
                  for x in values]
    return out


def _named_fields() -> set[str]:
    """RobotParams fields that take a name (a str default, e.g. cage_contact_point)."""
    import dataclasses

    from sim_bridge.dynamics import ARQ

    return {f.name for f in dataclasses.fields(ARQ) if isinstance(getattr(ARQ, f.name), str) and f.name != "name"}


def _variants(common: dict[str, list], own: dict[str, list], robot: str, where: str) -> tuple[dict, ...]:
    both = sorted(set(common) & set(own))
    if both:
        raise UserError(f"{where}: {both[0]} is given in both [params] and [params.{robot}]")
    merged = {**common, **own}
    keys = sorted(merged)
    return tuple(dict(zip(keys, combo)) for combo in itertools.product(*(merged[k] for k in keys))) or ({},)


def _worlds(names: list[str], spec_dir: Path, where: str) -> tuple:
    from arq_experiments.collision import collision_world

    out = []
    for name in names:
        if name == WORLD_WALL:
            out.append((WORLD_WALL, None))
            continue
        if name == "empty":
            raise UserError(f"{where}: world 'empty': the collision trials need a wall ('wall' or a walls TOML file)")
        path = Path(name) if Path(name).is_absolute() else spec_dir / name
        try:
            walls = collision_world(str(path))
        except UserError as exc:
            raise UserError(f"{where}: world {name!r}: {exc}") from None
        sha = hashlib.sha256(path.read_bytes()).hexdigest()[:12]
        out.append((f"{path.name}@{sha}", tuple(walls)))
    return tuple(out)


def _instances(v, what: str) -> tuple[int, int]:
    from sim_bridge.px4sitl.process import INSTANCE_MAX

    if not (isinstance(v, (list, tuple)) and len(v) == 2 and all(isinstance(x, int) and not isinstance(x, bool)
                                                                 for x in v) and 0 <= v[0] <= v[1] <= INSTANCE_MAX):
        raise UserError(f"{what} must be two integers first <= last in [0, {INSTANCE_MAX}], got "
                        f"{list(v) if isinstance(v, tuple) else v!r}")
    return int(v[0]), int(v[1])


def parse_spec(doc: dict, path: str = "SPEC.toml", spec_dir: Path | None = None, px4_dir: str | None = None,
               px4_instances: tuple[int, int] | None = None) -> SweepSpec:
    """A parsed TOML document -> SweepSpec; UserError naming the spec file and the key on bad input.

    px4_dir, px4_instances: the command line's --px4 DIR and --px4-instances FIRST LAST, which take
    the place of the spec's px4_dir and px4_instances (they need a PX4 trial in the spec too)."""
    where = f"SPEC.toml {path}"
    unknown = sorted(set(doc) - {"grid", "params"})
    if unknown:
        raise UserError(f"{where}: unknown table or key {unknown[0]!r} (known: [grid], [params])")
    grid = doc.get("grid")
    if not isinstance(grid, dict):
        raise UserError(f"{where}: needs a [grid] table (robot, speed_m_s, pitch_deg, seeds)")
    where_g = f"{where} [grid]"
    unknown = sorted(set(grid) - set(GRID_KEYS))
    if unknown:
        raise UserError(f"{where_g}: unknown key {unknown[0]!r} (known: {', '.join(GRID_KEYS)})")
    for k, (_, required) in GRID_KEYS.items():
        if required and k not in grid:
            raise UserError(f"{where_g}: needs {k}")
    ax = {k: _axis(grid, k, kind, where_g) for k, (kind, _) in GRID_KEYS.items()
          if kind not in ("int", "pair") and k in grid}
    seeds = _int(grid, "seeds", 1, SEEDS_MAX, where_g) if "seeds" in grid else 1
    seed0 = _int(grid, "seed0", 0, SEED_MAX, where_g) if "seed0" in grid else 0
    if seed0 + seeds - 1 > SEED_MAX:
        raise UserError(f"{where_g}: seed0 + seeds - 1 must be <= {SEED_MAX}")
    autopilots = ax.get("autopilot", ["emulated"])
    for ap in autopilots:
        if ap not in AUTOPILOTS:
            raise UserError(f"{where_g}: autopilot must be one of {', '.join(AUTOPILOTS)}, got {ap!r}")
    spec_px4 = ax.pop("px4_dir", [None])
    if len(spec_px4) != 1:
        raise UserError(f"{where_g}: px4_dir is one folder, got {grid['px4_dir']!r}")
    spec_px4 = spec_px4[0]
    if spec_px4 is not None and not Path(spec_px4).is_absolute():
        spec_px4 = str((spec_dir or Path(".")) / spec_px4)
    if spec_px4 is not None and "px4" not in autopilots:
        raise UserError(f"{where_g}: px4_dir goes with autopilot = \"px4\"")
    spec_inst = _instances(grid["px4_instances"], f"{where_g}: px4_instances") if "px4_instances" in grid else None
    if spec_inst is not None and "px4" not in autopilots:
        raise UserError(f"{where_g}: px4_instances goes with autopilot = \"px4\"")
    if (px4_dir is not None or px4_instances is not None) and "px4" not in autopilots:
        raise UserError(f"{where_g}: --px4 and --px4-instances go with autopilot = \"px4\" in the spec")
    px4_dir = px4_dir if px4_dir is not None else spec_px4
    px4_instances = (_instances(px4_instances, "--px4-instances") if px4_instances is not None
                     else spec_inst or PX4_INSTANCES)
    for r in ax["robot"]:
        if r not in ROBOTS:
            raise UserError(f"{where_g}: robot must be one of {', '.join(ROBOTS)}, got {r!r}")
    for f in ax.get("friction", []):
        if f not in FRICTION_LAWS:
            raise UserError(f"{where_g}: friction must be one of {', '.join(FRICTION_LAWS)}, got {f!r}")
    for mu in ax.get("wall_mu", []):
        if not 0.0 <= mu <= WALL_MU_MAX:
            raise UserError(f"{where_g}: wall_mu must be in [0, {WALL_MU_MAX:g}], got {mu!r}")

    params = doc.get("params", {})
    if not isinstance(params, dict):
        raise UserError(f"{where}: params must be a table ([params])")
    bad = sorted(k for k, v in params.items() if isinstance(v, dict) and k not in ROBOTS)
    if bad:
        raise UserError(f"{where}: unknown table [params.{bad[0]}] (robots: {', '.join(ROBOTS)})")
    for r in ROBOTS:
        if isinstance(params.get(r), dict) and r not in ax["robot"]:
            raise UserError(f"{where}: [params.{r}] is given but robot {r!r} is not in [grid] robot")
    common = _param_variants(params, f"{where} [params]")
    worlds = _worlds(ax.get("world", [WORLD_WALL]), spec_dir or Path("."), where_g)

    trials: list[TrialSpec] = []
    for robot in ax["robot"]:
        own = _param_variants(params.get(robot, {}), f"{where} [params.{robot}]")
        g = Grid(robots=(robot,), speeds_m_s=tuple(ax["speed_m_s"]), pitches_deg=tuple(ax["pitch_deg"]),
                 yaws_deg=tuple(ax.get("yaw_deg", [0.0])), frictions=tuple(ax.get("friction", ["coulomb"])),
                 wall_mus=tuple(ax.get("wall_mu", [None])), params=_variants(common, own, robot, where), seeds=seeds,
                 seed0=seed0, wall_angles_deg=tuple(ax.get("wall_angle_deg", [0.0])), worlds=worlds,
                 autopilots=tuple(autopilots), px4_dir=px4_dir,
                 px4_instances=px4_instances if "px4" in autopilots else None)
        n = math.prod(len(getattr(g, f)) for f in ("speeds_m_s", "pitches_deg", "yaws_deg", "frictions", "wall_mus",
                                                   "params", "wall_angles_deg", "worlds", "autopilots")) * seeds
        if len(trials) + n > MAX_TRIALS:
            raise UserError(f"{where}: more than {MAX_TRIALS} trials; split the sweep")
        try:
            trials.extend(g.trials())
        except UserError as exc:
            msg = str(exc).removeprefix("grid: ").replace("pass --px4 DIR or set",
                                                           "give [grid] px4_dir, pass --px4 DIR or set")
            raise UserError(f"{where}: {msg}") from None
    varying = {k: v for k, v in ax.items() if len(v) > 1}
    if seeds > 1:
        varying["seed"] = list(range(seed0, seed0 + seeds))
    return SweepSpec(tuple(trials), path, "", varying)


def load_spec(path: str, px4_dir: str | None = None, px4_instances: tuple[int, int] | None = None) -> SweepSpec:
    """Read, parse and check SPEC.toml (one-line UserError on any problem, before any trial is flown);
    px4_dir and px4_instances: the command line's (parse_spec)."""
    what = f"SPEC.toml {path!r}"
    try:
        raw = read_regular_file(path, what)
    except FileNotFoundError:
        raise UserError(f"{what} not found") from None
    except OSError as exc:
        raise UserError(f"{what}: {exc.strerror or exc}") from None
    spec = parse_spec(parse_toml_bytes(raw, what), path, Path(path).parent, px4_dir, px4_instances)
    return SweepSpec(spec.trials, spec.path, hashlib.sha256(raw).hexdigest(), spec.axes, raw)

"""`--world empty|wall|FILE`: the one way to choose the walls of a simulated world (docs/architecture.md s.6).

- `empty`: the floor only (what ordinary SITL scripts expect: nothing to fly into);
- `wall`: the paper's case, the floor and a wall normal to +x at `--wall-x` (default 2.75 m);
- FILE: a walls TOML (docs/mavlink.md s.8): planes, finite walls, poles and boxes (`load_walls`).

`--walls FILE` is an alias of `--world FILE` and `--wall-x X` places the `wall` world's plane, so it
goes only with that world. The names win over files: a walls file called `wall` is `./wall`.
"""
from __future__ import annotations

import math

from arq_contracts.cli_checks import parse_toml_bytes, read_regular_file
from arq_contracts.errors import UserError

WORLD_EMPTY = "empty"
WORLD_WALL = "wall"
WORLD_NAMES = (WORLD_EMPTY, WORLD_WALL)
WORLD_METAVAR = "empty|wall|FILE"


def resolve_world(world: str | None, walls_file: str | None = None, wall_x_m: float | None = None,
                  default: str = WORLD_WALL) -> list:
    """The walls for `--world` (None: `default`), its alias `--walls` and `--wall-x` (None: 2.75 m).

    Raises UserError (one line naming the options) on a conflicting or bad combination.
    """
    from .world import DEFAULT_WALL_X_M, default_walls

    if world is not None and walls_file is not None:
        raise UserError(f"--walls FILE is an alias of --world FILE: give one of them (got --world {world!r} "
                        f"and --walls {walls_file!r})")
    option = "--walls" if walls_file is not None else "--world"
    spec = walls_file if walls_file is not None else (world if world is not None else default)
    if not spec:
        raise UserError(f"{option} must be one of {', '.join(WORLD_NAMES)} or a walls TOML file")
    if wall_x_m is not None:
        if spec != WORLD_WALL:
            raise UserError(f"--wall-x places the '{WORLD_WALL}' world's wall: it does not go with {option} {spec!r}")
        if not math.isfinite(wall_x_m):
            raise UserError(f"--wall-x must be finite, got {wall_x_m!r}")
    if spec == WORLD_EMPTY:
        return default_walls(None)
    if spec == WORLD_WALL:
        return default_walls(DEFAULT_WALL_X_M if wall_x_m is None else wall_x_m)
    try:
        return load_walls(spec)
    except UserError as exc:  # load_walls names its option --walls; say the one the user gave
        raise UserError(str(exc).replace("--walls file", f"{option} file", 1)) from None


# --- walls files --------------------------------------------------------------------------------
#: Surface keys every table of a walls file accepts (sim_bridge.dynamics.Wall and the shapes).
_SURFACE_KEYS = {"name": "str", "k_c_N_m": "num", "c_a": "num", "mu": "num", "exponent": "num",
                 "friction_axis_nwu": "vec3", "floor": "bool"}
#: Per table: its geometry keys (type) and which of them are required.
_TABLES = {
    "wall": ({"normal_nwu": "vec3", "offset_m": "num"}, ("normal_nwu", "offset_m")),
    "finite_wall": ({"center_nwu_m": "vec3", "normal_nwu": "vec3", "width_m": "num", "height_m": "num",
                     "thickness_m": "num", "up_nwu": "vec3"}, ("center_nwu_m", "normal_nwu", "width_m", "height_m")),
    "pole": ({"center_xy_m": "vec2", "radius_m": "num", "z_min_m": "num", "z_max_m": "num"},
             ("center_xy_m", "radius_m", "z_max_m")),
    "box": ({"center_nwu_m": "vec3", "size_m": "vec3", "yaw_deg": "num"}, ("center_nwu_m", "size_m")),
}
_TYPE_WORDS = {"num": "a number", "bool": "true or false", "str": "a string", "vec2": "a list of 2 numbers",
               "vec3": "a list of 3 numbers"}


def _typed(value, kind: str):
    """value as `kind` (num, bool, str, vec2, vec3), or None if it is not one."""
    def num(v):
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    if kind == "num":
        return float(value) if num(value) else None
    if kind == "bool":
        return value if isinstance(value, bool) else None
    if kind == "str":
        return value if isinstance(value, str) and value else None
    n = 2 if kind == "vec2" else 3
    if isinstance(value, list) and len(value) == n and all(num(v) for v in value):
        return tuple(float(v) for v in value)
    return None


def load_walls(path: str) -> list:
    """Walls from a TOML file (docs/mavlink.md s.8): `floor = true|false` (the ground plane z = 0,
    default true) and arrays of tables [[wall]] (planes), [[finite_wall]], [[pole]], [[box]].

    Bad input raises UserError, one line naming the file, the table and the key.
    """
    from .dynamics import Box, FiniteWall, Pole, Wall, floor

    what = f"--walls file {path!r}"
    try:
        doc = parse_toml_bytes(read_regular_file(path, what), what)
    except FileNotFoundError:
        raise UserError(f"{what} not found")
    except OSError as exc:
        raise UserError(f"{what}: {exc.strerror or exc}")
    unknown = set(doc) - {"floor", *_TABLES}
    if unknown:
        raise UserError(f"{what}: unknown key(s) {sorted(unknown)} (expected 'floor', "
                        + ", ".join(f"[[{t}]]" for t in _TABLES) + ")")
    walls = []
    if doc.get("floor", True) is True:
        walls.append(floor())
    elif doc.get("floor") is not False:
        raise UserError(f"{what}: 'floor' must be true or false")
    build = {"wall": Wall, "finite_wall": FiniteWall, "pole": Pole, "box": Box}
    for table, (geometry, required) in _TABLES.items():
        entries = doc.get(table, [])
        if not isinstance(entries, list):
            raise UserError(f"{what}: '{table}' must be an array of tables ([[{table}]])")
        keys = {**geometry, **_SURFACE_KEYS}
        for i, entry in enumerate(entries):
            where = f"{what}: {table}[{i}]"
            if not isinstance(entry, dict):
                raise UserError(f"{where} must be a table ([[{table}]]), got {entry!r}")
            bad = set(entry) - set(keys)
            if bad:
                raise UserError(f"{where} has unknown key(s) {sorted(bad)}")
            for key in required:
                if key not in entry:
                    raise UserError(f"{where} needs '{key}'")
            kw = {}
            for key, value in entry.items():
                v = _typed(value, keys[key])
                if v is None:
                    raise UserError(f"{where}.{key} must be {_TYPE_WORDS[keys[key]]}, got {value!r}")
                kw[key] = v
            kw.setdefault("name", f"{table}{i}")
            try:
                if table == "wall":
                    walls.append(Wall(kw.pop("normal_nwu"), kw.pop("offset_m"), **kw))
                else:
                    walls.append(build[table](**kw))
            except UserError as exc:
                raise UserError(f"{where}: {exc}") from None
    seen: set[str] = set()
    for w in walls:
        if w.name in seen:
            raise UserError(f"{what}: two surfaces are named {w.name!r} (names must be unique)")
        seen.add(w.name)
    return walls

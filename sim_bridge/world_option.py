"""`--world empty|wall|FILE`: the one way to choose the walls of a simulated world (DESIGN.md s.6).

- `empty`: the floor only (what ordinary SITL scripts expect: nothing to fly into);
- `wall`: the paper's case, the floor and a wall normal to +x at `--wall-x` (default 2.75 m);
- FILE: a walls TOML (docs/mavlink.md s.8).

`--walls FILE` is an alias of `--world FILE` and `--wall-x X` places the `wall` world's plane, so it
goes only with that world. The names win over files: a walls file called `wall` is `./wall`.
"""
from __future__ import annotations

import math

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
    from .serve import load_walls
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

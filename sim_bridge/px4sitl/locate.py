"""Where a PX4 SITL build is: a folder with `bin/px4` and `etc/` (upstream's
`PX4-Autopilot/build/px4_sitl_default`, or the prebuilt `px4-sitl` folder of our CI)."""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from arq_contracts.errors import UserError

ENV_VAR = "ARQ_PX4_DIR"


@dataclass(frozen=True)
class Px4Build:
    root: Path

    @property
    def px4_bin(self) -> Path:
        return self.root / "bin" / "px4"

    @property
    def etc_dir(self) -> Path:
        return self.root / "etc"

    @property
    def alias_script(self) -> Path:
        return self.root / "bin" / "px4-alias.sh"


def px4_dir_from(arg: str | None, environ: dict | None = None) -> str | None:
    """The PX4 folder asked for: `--px4 DIR` first, else $ARQ_PX4_DIR, else None."""
    env = os.environ if environ is None else environ
    return arg if arg else (env.get(ENV_VAR) or None)


def locate_px4(arg: str | None, environ: dict | None = None) -> Px4Build:
    """Check a PX4 SITL build folder; UserError (one line) naming what is wrong."""
    d = px4_dir_from(arg, environ)
    if d is None:
        raise UserError(f"no PX4 SITL build given: pass --px4 DIR or set {ENV_VAR} "
                        "(a folder with bin/px4 and etc/, e.g. PX4-Autopilot/build/px4_sitl_default)")
    root = Path(d).expanduser()
    if not root.is_dir():
        raise UserError(f"PX4 folder {str(root)!r} does not exist")
    b = Px4Build(root.resolve())
    if not b.px4_bin.is_file() or not os.access(b.px4_bin, os.X_OK):
        raise UserError(f"PX4 folder {str(root)!r} has no executable bin/px4 (expected a px4_sitl build folder)")
    if not (b.etc_dir / "init.d-posix" / "rcS").is_file():
        raise UserError(f"PX4 folder {str(root)!r} has no etc/init.d-posix/rcS (expected a px4_sitl build folder)")
    if not b.alias_script.is_file():
        raise UserError(f"PX4 folder {str(root)!r} has no bin/px4-alias.sh (expected a px4_sitl build folder)")
    return b

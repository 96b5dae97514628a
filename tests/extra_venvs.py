"""The two extra virtual environments some tests need, made once and reused.

- `.venv-companion`: what the robot's Odroid gets (docs/deploy.md), `pip install .` of a copy of the
  source tree (as from a `git clone`), base dependencies only: no numba, no matplotlib.
- `.venv-mavsdk3`: mavsdk 3.x, the gRPC API MAVSDK-Python's own examples are written for (the
  project's tests use the native 4.x API, which cannot run them), with its bundled mavsdk_server.

Each is rebuilt when its recipe changes (a hash of pyproject.toml and the pip arguments, kept in
`.recipe`); the companion venv also reinstalls the project itself when its source changed, so it
never tests stale code. pip prints its own progress (nothing is silenced); the first build downloads
from the package index, later ones reuse pip's cache.

Usage (the Makefile's targets): `python tests/extra_venvs.py companion|mavsdk3`.
"""
from __future__ import annotations

import hashlib
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
MAVSDK3_SPEC = "mavsdk>=3.15,<4"
#: what the examples we run import besides mavsdk (offboard_from_csv: anyio; upload_params: tqdm)
MAVSDK3_EXTRAS = ("anyio>=4,<5", "tqdm>=4,<5")
#: what a `git clone` of the repository holds that `pip install .` reads
_SOURCE_ITEMS = ("pyproject.toml", "README.md", "arq_contracts", "companion", "sim_bridge", "arq_experiments")


def venv_python(venv: Path) -> Path:
    return venv / "bin" / "python"


def _say(msg: str) -> None:
    print(f"== {msg}", file=sys.stderr, flush=True)


def _run(cmd: list[str], **kw) -> None:
    subprocess.run(cmd, check=True, **kw)


def _source_hash() -> str:
    h = hashlib.sha256()
    for item in _SOURCE_ITEMS:
        p = REPO / item
        files = [p] if p.is_file() else sorted(f for f in p.rglob("*") if f.is_file() and "__pycache__" not in f.parts)
        for f in files:
            h.update(str(f.relative_to(REPO)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def _fresh_venv(venv: Path, recipe: str, what: str) -> bool:
    """Create `venv` anew unless it was made from `recipe`; True if it must be (re)populated."""
    stamp = venv / ".recipe"
    if venv_python(venv).exists() and stamp.exists() and stamp.read_text() == recipe:
        return False
    _say(f"creating {venv.name} ({what}); pip shows its progress below")
    shutil.rmtree(venv, ignore_errors=True)
    _run([sys.executable, "-m", "venv", str(venv)])
    _run([str(venv_python(venv)), "-m", "pip", "install", "--upgrade", "pip"])
    return True


def ensure_companion_venv(venv: Path = REPO / ".venv-companion") -> Path:
    """The companion-only install, up to date with the source tree; returns the venv."""
    t0 = time.monotonic()
    recipe = hashlib.sha256((REPO / "pyproject.toml").read_bytes()).hexdigest()
    new = _fresh_venv(venv, recipe, "the companion-only install the Odroid gets")
    src_stamp = venv / ".source"
    src = _source_hash()
    if new or not src_stamp.exists() or src_stamp.read_text() != src:
        with tempfile.TemporaryDirectory(prefix="arq-src-") as tmp:
            # a copy, as a clone would be: the build writes build/ and *.egg-info into its source tree
            for item in _SOURCE_ITEMS:
                p = REPO / item
                if p.is_dir():
                    shutil.copytree(p, Path(tmp) / item, ignore=shutil.ignore_patterns("__pycache__"))
                else:
                    shutil.copy2(p, Path(tmp) / item)
            # dependencies only on a new venv; the project itself on every source change
            extra = [] if new else ["--no-deps", "--force-reinstall"]
            _run([str(venv_python(venv)), "-m", "pip", "install", *extra, tmp])
        src_stamp.write_text(src)
        (venv / ".recipe").write_text(recipe)
        _say(f"{venv.name} ready in {time.monotonic() - t0:.0f} s")
    return venv


def ensure_mavsdk3_venv(venv: Path = REPO / ".venv-mavsdk3") -> Path:
    """mavsdk 3.x (gRPC API + bundled mavsdk_server) for MAVSDK-Python's own examples; returns the venv."""
    t0 = time.monotonic()
    recipe = " ".join((MAVSDK3_SPEC, *MAVSDK3_EXTRAS))
    if _fresh_venv(venv, recipe, f"{MAVSDK3_SPEC} for MAVSDK-Python's own examples"):
        _run([str(venv_python(venv)), "-m", "pip", "install", MAVSDK3_SPEC, *MAVSDK3_EXTRAS])
        (venv / ".recipe").write_text(recipe)
        _say(f"{venv.name} ready in {time.monotonic() - t0:.0f} s")
    return venv


def main(argv: list[str]) -> int:
    builders = {"companion": ensure_companion_venv, "mavsdk3": ensure_mavsdk3_venv}
    if len(argv) != 1 or argv[0] not in builders:
        print(f"usage: {Path(__file__).name} {'|'.join(builders)}", file=sys.stderr)
        return 2
    try:
        print(builders[argv[0]]())
    except subprocess.CalledProcessError as exc:
        print(f"{Path(__file__).name}: error: {' '.join(map(str, exc.cmd))} failed (exit {exc.returncode})", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))

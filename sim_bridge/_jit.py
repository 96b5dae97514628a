"""`kernel`: numba's njit(cache=True) with a cache that cannot go stale across modules.

numba keys a cached function by its own bytecode and its own file's timestamp only, so editing a
callee in another module (contact.py, or the shared arq_contracts/quat.py) leaves callers
(integrate.py, the autopilot kernels) running the old compiled callee. We keep the cache in a
directory named after a hash of every kernel source file of the simulator: any edit to any of them
starts a fresh cache. numba reads config.CACHE_DIR when a function is decorated, so it is set only
around our own decorations and restored (other packages' numba code is unaffected).
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any, Callable

import numba
from numba import njit

_HERE = Path(__file__).resolve().parent
#: Every source file whose functions are compiled into the simulator's cached kernels.
_KERNEL_FILES = (
    _HERE / "_jit.py", _HERE / "_jit_quat.py", _HERE.parent / "arq_contracts" / "quat.py",
    *(_HERE / "dynamics" / f for f in ("contact.py", "shape_contact.py", "loads.py", "rigid.py", "compliant.py", "integrate.py")),
    _HERE / "autopilot" / "_kernels.py",
)


def _cache_dir() -> str | None:
    h = hashlib.sha256(numba.__version__.encode())
    for path in _KERNEL_FILES:
        h.update(path.read_bytes())
    d = _HERE / "__pycache__" / f"numba-{h.hexdigest()[:16]}"
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    return str(d) if os.access(d, os.W_OK) else None


_CACHE_DIR = _cache_dir()


def kernel(fn: Callable[..., Any] | None = None, **options: Any) -> Any:
    """Compile `fn` in nopython mode, cached under the source-hash directory when writable.

    Use as @kernel or @kernel(inline="always") (options go to numba.njit; error_model defaults to
    "numpy": a float division by zero gives inf/nan instead of raising).
    """
    if fn is None:
        return lambda f: kernel(f, **options)
    options = {"error_model": "numpy", **options}
    if _CACHE_DIR is None:
        return njit(cache=False, **options)(fn)
    old = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = _CACHE_DIR
    try:
        return njit(cache=True, **options)(fn)
    finally:
        numba.config.CACHE_DIR = old

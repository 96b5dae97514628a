"""Checks of command-line input shared by both CLIs: argparse `type=` validators and file/folder checks.

Every numeric option goes through one of these, so every subcommand refuses nan, inf, out-of-range
numbers and negative seeds the same way. A validator raises argparse.ArgumentTypeError with the
cause ("must be a number in [0.1, 6] m/s, got 'nan'"); arq_contracts.cli turns that into one line
that names the option. The file and folder checks raise UserError naming the option, for handlers
and library loaders (a missing, binary, huge or non-regular file; a folder that cannot be written).
"""
from __future__ import annotations

import argparse
import math
import os
import stat
import tempfile
import tomllib
from pathlib import Path
from typing import Callable

from arq_contracts.errors import UserError

#: Seeds are non-negative (numpy's SeedSequence) and at most 32 bits, like numpy's legacy seeds.
SEED_MAX = 2**32 - 1
#: A configuration, walls, calibration or key file larger than this is not one (a typo'd path, a device).
MAX_TEXT_FILE_BYTES = 1 << 20

_TYPE_NAMES = {stat.S_IFCHR: "a character device", stat.S_IFBLK: "a block device", stat.S_IFIFO: "a FIFO",
               stat.S_IFSOCK: "a socket", stat.S_IFDIR: "a directory"}


def _fmt(x: float) -> str:
    return str(x) if isinstance(x, int) else f"{x:g}"


def _interval(lo: float | None, hi: float | None, lo_open: bool, hi_open: bool) -> str:
    if lo is not None and hi is not None:
        return f"in {'(' if lo_open else '['}{_fmt(lo)}, {_fmt(hi)}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {_fmt(lo)}"
    if hi is not None:
        return f"{'<' if hi_open else '<='} {_fmt(hi)}"
    return "finite"


def _in_range(v: float, lo: float | None, hi: float | None, lo_open: bool, hi_open: bool) -> bool:
    if lo is not None and (v < lo or (lo_open and v == lo)):
        return False
    return not (hi is not None and (v > hi or (hi_open and v == hi)))


def number(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False, hi_open: bool = False,
           unit: str = "") -> Callable[[str], float]:
    """argparse type: a finite float within the bounds (None: unbounded on that side)."""
    what = f"a number {_interval(lo, hi, lo_open, hi_open)}{' ' + unit if unit else ''}"

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}") from None
        if not math.isfinite(v) or not _in_range(v, lo, hi, lo_open, hi_open):
            raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
        return v

    parse.__name__ = "number"
    return parse


def integer(lo: int | None = None, hi: int | None = None, unit: str = "") -> Callable[[str], int]:
    """argparse type: an integer (decimal digits only) within [lo, hi]."""
    what = f"an integer {_interval(lo, hi, False, False)}{' ' + unit if unit else ''}"

    def parse(text: str) -> int:
        s = text.strip()
        if not (s.lstrip("+-").isdigit() and s.isascii()) or len(s) > 40:
            raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
        v = int(s)
        if not _in_range(v, lo, hi, False, False):
            raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
        return v

    parse.__name__ = "integer"
    return parse


#: argparse type of every --seed: 0 .. 2**32-1.
seed = integer(0, SEED_MAX)
#: argparse type: a finite number > 0 (durations, timeouts without a natural upper bound).
positive = number(0.0, None, lo_open=True)


def number_list(lo: float, hi: float, unit: str = "", max_len: int = 100) -> Callable[[str], list[float]]:
    """argparse type: 'a,b,c' -> [a, b, c], each finite and within [lo, hi], 1..max_len of them."""
    one = number(lo, hi, unit=unit)

    def parse(text: str) -> list[float]:
        parts = [p.strip() for p in text.split(",") if p.strip()]
        if not parts:
            raise argparse.ArgumentTypeError(f"must list at least one number, got {text!r}")
        if len(parts) > max_len:
            raise argparse.ArgumentTypeError(f"must list at most {max_len} numbers, got {len(parts)}")
        try:
            return [one(p) for p in parts]
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError(f"must be comma-separated numbers {_interval(lo, hi, False, False)}"
                                             f"{' ' + unit if unit else ''}, got {text!r}") from None

    parse.__name__ = "number_list"
    return parse


def nonempty(text: str) -> str:
    """argparse type: any string but the empty one (URLs, device paths)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must not be empty")
    return text


# --- folders and files -------------------------------------------------------------------------------
def _probe_writable(folder: Path) -> str | None:
    """None if a file can be created in `folder` (an existing directory), else the OS's reason.

    A real probe, not os.access: root passes os.access everywhere, yet cannot write in /proc or on a
    read-only mount.
    """
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        return exc.strerror or str(exc)
    return None


def out_dir_problem(path: str | os.PathLike) -> str | None:
    """Why `path` cannot be (made into) a folder to write into, or None. Creates nothing."""
    if not str(path).strip():
        return "must not be empty"
    p = Path(path)
    if p.exists():
        if not p.is_dir():
            return "exists and is not a directory"
        why = _probe_writable(p)
        return f"is not writable ({why})" if why else None
    parent = p.absolute().parent
    while not parent.exists():  # the folders that makedirs would create
        parent = parent.parent
    if not parent.is_dir():
        return f"cannot be created: {str(parent)!r} is not a directory"
    why = _probe_writable(parent)
    return f"cannot be created in {str(parent)!r} ({why})" if why else None


def out_file_problem(path: str | os.PathLike) -> str | None:
    """Why a file cannot be written at `path` (its folder must exist), or None. Creates nothing."""
    if not str(path).strip():
        return "must not be empty"
    p = Path(path)
    if p.is_dir():
        return "is a directory, expected a file name"
    if p.exists() and not p.is_file():
        return "exists and is not a regular file"
    parent = p.absolute().parent
    if not parent.is_dir():
        return f"cannot be written: folder {str(parent)!r} does not exist"
    why = _probe_writable(parent)
    return f"cannot be written in {str(parent)!r} ({why})" if why else None


def out_dir(text: str) -> str:
    """argparse type: a folder that exists and is writable, or can be created (created later, by the command)."""
    problem = out_dir_problem(text)
    if problem:
        raise argparse.ArgumentTypeError(f"{text!r} {problem}" if text else problem)
    return text


def out_file(text: str) -> str:
    """argparse type: a file name in an existing, writable folder."""
    problem = out_file_problem(text)
    if problem:
        raise argparse.ArgumentTypeError(f"{text!r} {problem}" if text else problem)
    return text


def ensure_out_dir(path: str, option: str) -> str:
    """Create folder `path` (and parents) now, before the work whose results go there; UserError naming `option`."""
    problem = out_dir_problem(path)
    if problem is None:
        try:
            os.makedirs(path, exist_ok=True)
        except OSError as exc:
            problem = f"cannot create directory ({exc.strerror or exc})"
    if problem:
        raise UserError(f"{option} {path!r} {problem}")
    return path


def read_regular_file(path: str | os.PathLike, what: str, max_bytes: int = MAX_TEXT_FILE_BYTES) -> bytes:
    """The bytes of a regular file of at most max_bytes. UserError `what ...` for a device, FIFO, folder or a
    file too large; OSError (FileNotFoundError, PermissionError...) is left to the caller to phrase."""
    # O_NONBLOCK: opening a FIFO must not wait for a writer
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = _TYPE_NAMES.get(stat.S_IFMT(st.st_mode), "not a regular file")
            raise UserError(f"{what} is {kind}, expected a regular file")
        if st.st_size > max_bytes:
            raise UserError(f"{what} is too large ({st.st_size} bytes; at most {max_bytes})")
        with os.fdopen(fd, "rb", closefd=False) as fh:
            data = fh.read(max_bytes + 1)
        if len(data) > max_bytes:  # grew while we read
            raise UserError(f"{what} is too large (more than {max_bytes} bytes)")
        return data
    finally:
        os.close(fd)


def parse_toml_bytes(raw: bytes, what: str) -> dict:
    """TOML from bytes; UserError `what ...` for text that is not UTF-8 (a binary file) or not TOML."""
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise UserError(f"{what} is not a text file (not UTF-8 at byte {exc.start}); expected TOML") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{what} is not valid TOML: {exc}") from None

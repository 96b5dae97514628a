"""The sweep's results: a Parquet dataset under DIR, one row per trial, written as the trials finish.

- One part file per batch of finished trials, `DIR/part-<UTC>-<pid>-<n>.parquet`, written atomically:
  to `DIR/.part-....tmp` in the same folder, fsync, rename, fsync of the folder. A reader never sees a
  torn file (readers glob `part-*.parquet`; the dot-prefixed temp names are ignored by pyarrow and
  DuckDB alike), and a driver killed with -9 loses only the trials it had not written yet.
- A row's identity `trial_id` = 16 hex digits of SHA-256 over (coordinates, seed, code version)
  (`sweep_key`): a finished trial is never run again by the same code, and a change of code makes
  every trial new. Reads keep one row per trial_id (the first written), so a duplicate left by an
  interrupted compaction or two drivers is harmless.
- The code version is the package version plus a hash of the source that decides a trial's outcome
  (arq_contracts, companion, sim_bridge, arq_experiments, without the sweep's own modules), plus
  `git describe` in its own column when the code is a git checkout.
- Columns: every field of the trial's `trials_detail` JSON (arq_experiments.collision.trial_detail:
  criteria as a struct, pitch_range_deg as a list), the grid coordinates (params also as one
  `param_<field>` column per overridden scalar field and as canonical JSON in `params`), seed,
  trial_id, grid_trial_id (arq_experiments.grid.TrialSpec.trial_id), code_version, git_describe,
  autopilot, error, wall_s, worker, finished_utc.
"""
from __future__ import annotations

import datetime as dt
import fcntl
import functools
import hashlib
import importlib.metadata
import itertools
import json
import os
import subprocess
from pathlib import Path
from typing import Iterable, Sequence, TYPE_CHECKING
from collections.abc import Callable

from arq_contracts.errors import UserError
from arq_experiments.collision import PAPER_LIKE, STRICT
from arq_experiments.grid import TrialSpec

if TYPE_CHECKING:
    import duckdb
    import pyarrow as pa

PACKAGES = ("arq_contracts", "companion", "sim_bridge", "arq_experiments")
PART_GLOB = "part-*.parquet"
LOCK_NAME = "_sweep.lock"
SPEC_DIR = "_specs"
#: more part files than this after a run are merged into one (reports read one file instead of many)
COMPACT_OVER = 64
_part_counter = itertools.count()


@functools.cache
def source_sha256() -> str:
    """SHA-256 over the path and bytes of every .py file of PACKAGES (the sweep's own sweep*.py left out:
    they write the rows, they do not fly the trials)."""
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for pkg in PACKAGES:
        for f in sorted((root / pkg).rglob("*.py")):
            rel = f.relative_to(root).as_posix()
            if rel.startswith("arq_experiments/sweep"):
                continue
            h.update(rel.encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


@functools.cache
def code_version() -> str:
    """"<package version>+src.<12 hex digits of source_sha256()>", e.g. "0.1.0+src.3f9c0a12b4de"."""
    try:
        version = importlib.metadata.version("arq-stack")
    except importlib.metadata.PackageNotFoundError:
        version = "0"
    return f"{version}+src.{source_sha256()[:12]}"


@functools.cache
def git_describe() -> str | None:
    """`git describe --always --dirty` of the source checkout, or None (an installed wheel, no git)."""
    root = Path(__file__).resolve().parent.parent
    try:
        out = subprocess.run(["git", "-C", str(root), "describe", "--always", "--dirty", "--tags"],
                             capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def sweep_key(spec: TrialSpec, version: str) -> str:
    """A trial's identity in a sweep: 16 hex digits of SHA-256 over (coordinates, seed, code version)."""
    text = json.dumps({**spec.coords(), "seed": spec.seed, "code_version": version}, sort_keys=True,
                      separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# ---- schema ----------------------------------------------------------------------------------------

def _schema():
    import pyarrow as pa

    f64, s, b, i64 = pa.float64(), pa.string(), pa.bool_(), pa.int64()
    criteria = pa.struct([(c.value, b) for c in PAPER_LIKE + STRICT])
    return pa.schema([
        ("trial_id", s), ("grid_trial_id", s), ("code_version", s), ("git_describe", s), ("autopilot", s),
        ("robot", s), ("speed_m_s", f64), ("pitch_deg", f64), ("yaw_deg", f64), ("wall_angle_deg", f64),
        ("friction", s), ("wall_mu", f64), ("world", s), ("params", s), ("seed", i64),
        ("success", b), ("success_strict", b), ("failure_reason", s), ("failure_reason_strict", s),
        ("criteria", criteria), ("a_max_m_s2", f64), ("max_arm_compression_mm", f64), ("contact_t_s", f64),
        ("contact_speed_m_s", f64), ("contact_pitch_deg", f64), ("pitch_range_deg", pa.list_(f64)),
        ("wall_contacts", i64), ("min_height_m", f64), ("max_tilt_deg", f64), ("max_body_rate_deg_s", f64),
        ("settle_time_s", f64), ("hover_time_s", f64), ("imu_saturated_samples", i64),
        ("detection_latency_ms", f64), ("detector", s),
        ("error", s), ("wall_s", f64), ("worker", s), ("finished_utc", pa.timestamp("us", tz="UTC")),
    ])


def rows_to_table(rows: Sequence[dict]) -> pa.Table:
    """Rows (driver-side dicts) -> a pyarrow Table: the fixed schema, one float64 `param_<field>` column per
    overridden scalar parameter, and any trial field the schema does not know yet (type inferred), so
    every field of the trial's JSON is kept."""
    import pyarrow as pa

    base = _schema()
    recs = []
    for r in rows:
        rec = dict(r)
        prm = rec.get("params") or {}
        rec["params"] = json.dumps(prm, sort_keys=True)
        for k, v in prm.items():
            if isinstance(v, (int, float)):
                rec[f"param_{k}"] = float(v)
        recs.append(rec)
    keys = {k for rec in recs for k in rec}
    param_cols = sorted(k for k in keys if k.startswith("param_"))
    schema = pa.schema(list(base) + [pa.field(k, pa.float64()) for k in param_cols])
    table = pa.Table.from_pylist([{k: rec.get(k) for k in schema.names} for rec in recs], schema=schema)
    for k in sorted(keys - set(schema.names)):  # a field added to trial_detail after this schema was written
        vals = [rec.get(k) for rec in recs]
        table = table.append_column(k, pa.array([json.dumps(v) if isinstance(v, (dict, list)) else v for v in vals]))
    return table


# ---- writing ---------------------------------------------------------------------------------------

def _fsync_dir(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_atomic(folder: Path, name: str, write: Callable[[Path], object]) -> Path:
    """write(tmp_path) into a temp name in `folder`, fsync it, rename to `name`, fsync the folder."""
    tmp = folder / f".{name}.{os.getpid()}.tmp"
    write(tmp)
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    final = folder / name
    os.replace(tmp, final)
    _fsync_dir(folder)
    return final


def write_part(folder: str | os.PathLike, rows: Sequence[dict]) -> Path:
    """Write `rows` as one new part file (atomically); the path. finished_utc: now, unless a row has one."""
    import pyarrow.parquet as pq

    now = dt.datetime.now(dt.timezone.utc)
    table = rows_to_table([{**r, "finished_utc": r.get("finished_utc") or now} for r in rows])
    stamp = now.strftime("%Y%m%dT%H%M%S%f")
    name = f"part-{stamp}-{os.getpid()}-{next(_part_counter):06d}.parquet"
    return write_atomic(Path(folder), name, lambda tmp: pq.write_table(table, tmp))


def part_files(folder: str | os.PathLike) -> list[Path]:
    return sorted(Path(folder).glob(PART_GLOB))


def remove_stale_temps(folder: str | os.PathLike) -> int:
    """Delete temp files a killed driver left (only while holding the folder's lock); how many."""
    n = 0
    for f in Path(folder).glob(".part-*.tmp"):
        f.unlink(missing_ok=True)
        n += 1
    return n


class FolderLock:
    """An exclusive flock on DIR/_sweep.lock: one driver per results folder (released by the kernel
    when the driver dies, even by kill -9)."""

    def __init__(self, folder: str | os.PathLike):
        self.path = Path(folder) / LOCK_NAME
        self.fd: int | None = None

    def __enter__(self) -> "FolderLock":
        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(self.fd)
            self.fd = None
            raise UserError(f"--out {str(self.path.parent)!r} is in use by another arq-sim sweep "
                            "(one sweep per results folder)") from None
        os.ftruncate(self.fd, 0)
        os.write(self.fd, f"{os.getpid()}\n".encode())
        return self

    def __exit__(self, *exc) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


# ---- reading ---------------------------------------------------------------------------------------

def trials_relation(folder: str | os.PathLike,
                    con: duckdb.DuckDBPyConnection | None = None) -> tuple[duckdb.DuckDBPyConnection, str]:
    """(duckdb connection, SQL text of a subquery) over the dataset: one row per trial_id (the first written)."""
    import duckdb

    files = part_files(folder)
    if not files:
        raise UserError(f"DIR {str(folder)!r} has no sweep results (no {PART_GLOB} files)")
    con = con or duckdb.connect()
    listing = ", ".join("'" + str(f).replace("'", "''") + "'" for f in files)
    sql = (f"(SELECT * FROM read_parquet([{listing}], union_by_name = true) "
           "QUALIFY row_number() OVER (PARTITION BY trial_id ORDER BY finished_utc) = 1)")
    return con, sql


def finished_ids(folder: str | os.PathLike) -> set[str]:
    """trial_id of every trial recorded under `folder` (with or without error)."""
    if not part_files(folder):
        return set()
    con, rel = trials_relation(folder)
    return {r[0] for r in con.execute(f"SELECT trial_id FROM {rel}").fetchall()}


def compact(folder: str | os.PathLike, over: int = COMPACT_OVER) -> Path | None:
    """Merge the part files into one when there are more than `over` (atomically; the merged rows are
    one per trial_id). The inputs are deleted after the merged file is in place: a crash between the two
    leaves duplicates, which every read drops. None when there was nothing to do."""
    files = part_files(folder)
    if len(files) <= over:
        return None
    con, rel = trials_relation(folder)
    stamp = dt.datetime.now(dt.timezone.utc).strftime("%Y%m%dT%H%M%S%f")
    name = f"part-{stamp}-{os.getpid()}-compact.parquet"

    def write(tmp: Path) -> None:
        con.execute(f"COPY (SELECT * FROM {rel} ORDER BY finished_utc) TO '{tmp}' (FORMAT parquet)")

    out = write_atomic(Path(folder), name, write)
    for f in files:
        f.unlink(missing_ok=True)
    _fsync_dir(Path(folder))
    return out


def save_spec_copy(folder: str | os.PathLike, text: bytes, sha256: str) -> Path:
    """Keep the spec that filled the folder beside the results (DIR/_specs/<sha12>.toml)."""
    d = Path(folder) / SPEC_DIR
    d.mkdir(exist_ok=True)
    name = f"{sha256[:12]}.toml"
    if not (d / name).exists():
        write_atomic(d, name, lambda tmp: tmp.write_bytes(text))
    return d / name


def iter_rows(folder: str | os.PathLike, columns: Iterable[str] | None = None) -> list[dict]:
    """Every trial's row as a dict (small datasets, tests)."""
    con, rel = trials_relation(folder)
    cols = ", ".join(f'"{c}"' for c in columns) if columns else "*"
    return fetch_dicts(con.execute(f"SELECT {cols} FROM {rel}"))


def fetch_dicts(cursor: duckdb.DuckDBPyConnection) -> list[dict]:
    """A DuckDB result as a list of {column: value} (the same on every DuckDB version)."""
    names = [d[0] for d in cursor.description]
    return [dict(zip(names, r)) for r in cursor.fetchall()]

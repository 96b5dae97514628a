"""`arq-sim sweep-report DIR [--plots DIR] [--x COLUMN] [--y COLUMN] [--where COLUMN=VALUE] [--json]`.

Reads the Parquet dataset of `arq-sim sweep` (arq_experiments.sweep_store) with DuckDB and aggregates
it per (robot, x, y) cell in SQL: trials, errors, successes and rate under both scorings (paper-like
P1-P4 and strict S1-S5), median and largest peak acceleration, median settle time (of the trials that
settled) and median detection latency. Axes the report does not show are pooled (and named). Then:

- a wide table, one line per (x, y) with each robot's figures and ARQ - Quad: printed as markdown,
  and with --plots written as summary.md and summary.csv;
- with --plots, heatmaps over x and y of the paper-like success, the strict success, the median peak
  acceleration and the median settle time, each as ARQ | Quad | ARQ - Quad, with Section V-B's cells
  outlined when the axes are speed_m_s and pitch_deg (either way round).
"""
from __future__ import annotations

import argparse
import csv
import math
import time
from pathlib import Path
from typing import Sequence, TYPE_CHECKING

from arq_contracts.errors import UserError
from arq_experiments import sweep_store
from arq_experiments.grid import PAPER_CELLS, ROBOTS

if TYPE_CHECKING:
    import duckdb

LABELS = {"arq": "ARQ", "quad": "Quad"}
#: columns that are grid coordinates (besides the param_* columns); the axes and filters come from these
COORDINATES = ("robot", "speed_m_s", "pitch_deg", "yaw_deg", "wall_angle_deg", "friction", "wall_mu", "world",
               "params", "seed", "autopilot", "code_version")
#: per-cell figures: (column, SQL over the cell's trials without error)
CELL_METRICS = (
    ("trials", "count(*) FILTER (WHERE error IS NULL)"),
    ("errors", "count(*) FILTER (WHERE error IS NOT NULL)"),
    ("successes", "count(*) FILTER (WHERE error IS NULL AND success)"),
    ("success_rate", "avg(CASE WHEN success THEN 1.0 ELSE 0.0 END) FILTER (WHERE error IS NULL)"),
    ("successes_strict", "count(*) FILTER (WHERE error IS NULL AND success_strict)"),
    ("success_rate_strict", "avg(CASE WHEN success_strict THEN 1.0 ELSE 0.0 END) FILTER (WHERE error IS NULL)"),
    ("a_max_median_m_s2", "median(a_max_m_s2)"),
    ("a_max_max_m_s2", "max(a_max_m_s2)"),
    ("settled", "count(settle_time_s)"),
    ("settle_time_median_s", "median(settle_time_s)"),
    ("detection_latency_median_ms", "median(detection_latency_ms)"),
)
#: ARQ - Quad columns of the wide table
DIFFERENCES = ("success_rate", "success_rate_strict", "a_max_median_m_s2", "settle_time_median_s")
#: heatmaps: (metric, title, file stem, colour range or None for the data's)
HEATMAPS = (
    ("success_rate", "paper-like success rate (P1-P4)", "success_paper", (0.0, 1.0)),
    ("success_rate_strict", "strict success rate (S1-S5)", "success_strict", (0.0, 1.0)),
    ("a_max_median_m_s2", "median peak acceleration [m/s^2]", "a_max", None),
    ("settle_time_median_s", "median settle time [s] (trials that settled)", "settle_time", None),
)


def _q(name: str) -> str:
    return '"' + name.replace('"', '""') + '"'


def dataset_columns(con: duckdb.DuckDBPyConnection, rel: str) -> dict[str, str]:
    """{column: DuckDB type} of the dataset."""
    return {r[0]: r[1] for r in con.execute(f"DESCRIBE SELECT * FROM {rel}").fetchall()}


def parse_where(items: Sequence[str], columns: dict[str, str]) -> tuple[str, list]:
    """--where COLUMN=VALUE ... -> (SQL condition, parameters); UserError naming a bad item."""
    conds, params = [], []
    for item in items:
        col, sep, value = item.partition("=")
        col = col.strip()
        if not sep or not col:
            raise UserError(f"--where must be COLUMN=VALUE, got {item!r}")
        if col not in columns:
            raise UserError(f"--where {item!r}: no column {col!r} (grid columns: {', '.join(grid_axes(columns))})")
        if columns[col] in ("DOUBLE", "BIGINT", "INTEGER", "FLOAT"):
            try:
                params.append(float(value))
            except ValueError:
                raise UserError(f"--where {item!r}: {col} is a number column, got {value!r}") from None
        elif columns[col] == "BOOLEAN":
            if value.lower() not in ("true", "false"):
                raise UserError(f"--where {item!r}: {col} is true or false, got {value!r}")
            params.append(value.lower() == "true")
        else:
            params.append(value)
        conds.append(f"{_q(col)} = ?")
    return (" AND ".join(conds) or "TRUE"), params


def grid_axes(columns: dict[str, str]) -> list[str]:
    return [c for c in columns if c in COORDINATES or c.startswith("param_")]


def wide_table_sql(rel: str, x: str, y: str, where: str, robots: Sequence[str]) -> str:
    """One query: per (robot, x, y) cell the CELL_METRICS, then one row per (x, y) with `<robot>_<metric>`
    and `<metric>_arq_minus_quad` columns."""
    cell = ", ".join(f"{sql} AS {name}" for name, sql in CELL_METRICS)
    wide = [f"max(CASE WHEN robot = '{r}' THEN {name} END) AS {r}_{name}" for r in robots for name, _ in CELL_METRICS]
    if {"arq", "quad"} <= set(robots):
        wide += [f"max(CASE WHEN robot = 'arq' THEN {m} END) - max(CASE WHEN robot = 'quad' THEN {m} END) "
                 f"AS {m}_arq_minus_quad" for m in DIFFERENCES]
    return (f"WITH t AS (SELECT * FROM {rel} WHERE {where}), "
            f"cells AS (SELECT robot, {_q(x)} AS x, {_q(y)} AS y, {cell} FROM t GROUP BY ALL) "
            f"SELECT x, y, {', '.join(wide)} FROM cells GROUP BY x, y ORDER BY x NULLS FIRST, y NULLS FIRST")


def report(folder: str, x: str = "speed_m_s", y: str = "pitch_deg", where: Sequence[str] = (),
           plots: str | None = None) -> dict:
    """Aggregate the dataset under `folder` (DuckDB) and, with plots, write the heatmaps and tables."""
    t0 = time.perf_counter()
    con, rel = sweep_store.trials_relation(folder)
    cols = dataset_columns(con, rel)
    for opt, c in (("--x", x), ("--y", y)):
        if c not in cols or c not in grid_axes(cols):
            raise UserError(f"{opt} {c!r} is not a grid column of this sweep (grid columns: {', '.join(grid_axes(cols))})")
    if x == y:
        raise UserError(f"--x and --y must differ, both are {x!r}")
    cond, params = parse_where(where, cols)
    totals = con.execute(f"SELECT count(*), count(*) FILTER (WHERE error IS NOT NULL), list(DISTINCT robot) "
                         f"FROM {rel} WHERE {cond}", params).fetchone()
    n_rows, n_err, robots = totals[0], totals[1], sorted(totals[2] or [])
    if n_rows == 0:
        raise UserError(f"no trials under {folder!r} match --where {' '.join(where)}")
    robots = [r for r in ROBOTS if r in robots]
    other = [c for c in grid_axes(cols) if c not in (x, y, "robot", "seed")]
    counts = con.execute(f"SELECT {', '.join(f'count(DISTINCT {_q(c)})' for c in other)} FROM {rel} WHERE {cond}",
                         params).fetchone()
    pooled = {c: n for c, n in zip(other, counts) if n > 1}
    rows = sweep_store.fetch_dicts(con.execute(wide_table_sql(rel, x, y, cond, robots), params))
    query_s = time.perf_counter() - t0
    out = {"dir": str(folder), "x": x, "y": y, "where": list(where), "rows": n_rows, "errors": n_err,
           "robots": robots, "pooled": pooled, "cells": [_clean(r) for r in rows], "query_s": round(query_s, 3),
           "figures": [], "tables": []}
    if plots:
        from arq_contracts.cli_checks import ensure_out_dir

        ensure_out_dir(plots, "--plots")
        out["tables"] = [write_csv(rows, Path(plots) / "summary.csv"),
                         _write_text(Path(plots) / "summary.md", markdown(out))]
        out["figures"] = [plot_heatmap(rows, robots, x, y, metric, title, stem, rng, plots, pooled, where)
                          for metric, title, stem, rng in HEATMAPS]
    out["wall_s"] = round(time.perf_counter() - t0, 3)
    return out


def _clean(row: dict) -> dict:
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in row.items()}


def _fmt_axis(v) -> str:
    if v is None:
        return "default"
    return f"{v:g}" if isinstance(v, float) else str(v)


def _frac(k, n) -> str:
    return "-" if not n else f"{k}/{n}"


def _num(v, fmt: str = ".0f", sign: bool = False) -> str:
    if v is None:
        return "-"
    return format(v, ("+" if sign else "") + fmt)


def markdown(rep: dict) -> str:
    """The wide table as markdown: both scorings as k/n per robot, ARQ - Quad, accelerations and settle times."""
    robots = rep["robots"]
    head = [rep["x"], rep["y"]]
    for r in robots:
        head += [f"{LABELS[r]} paper-like", f"{LABELS[r]} strict"]
    if len(robots) == 2:
        head += ["ARQ - Quad paper-like", "ARQ - Quad strict"]
    head += [f"{LABELS[r]} a_max median [m/s^2]" for r in robots] + [f"{LABELS[r]} settle median [s]" for r in robots]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for c in rep["cells"]:
        cells = [_fmt_axis(c["x"]), _fmt_axis(c["y"])]
        for r in robots:
            cells += [_frac(c[f"{r}_successes"], c[f"{r}_trials"]), _frac(c[f"{r}_successes_strict"], c[f"{r}_trials"])]
        if len(robots) == 2:
            cells += [_num(c["success_rate_arq_minus_quad"], ".2f", True),
                      _num(c["success_rate_strict_arq_minus_quad"], ".2f", True)]
        cells += [_num(c[f"{r}_a_max_median_m_s2"]) for r in robots]
        cells += [_num(c[f"{r}_settle_time_median_s"], ".2f") for r in robots]
        lines.append("| " + " | ".join(cells) + " |")
    notes = [f"{rep['rows']} trial(s), {rep['errors']} with an error (not scored)"]
    if rep["pooled"]:
        notes.append("pooled over " + ", ".join(f"{k} ({n} values)" for k, n in rep["pooled"].items()))
    if rep["where"]:
        notes.append("where " + " and ".join(rep["where"]))
    return "\n".join(lines) + "\n\n" + "; ".join(notes) + ".\n"


def write_csv(rows: list[dict], path: Path) -> str:
    """The wide table as CSV (every column of the query); the path."""
    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else ["x", "y"])
            w.writeheader()
            w.writerows(rows)

    return str(sweep_store.write_atomic(path.parent, path.name, write))


def _write_text(path: Path, text: str) -> str:
    return str(sweep_store.write_atomic(path.parent, path.name, lambda tmp: tmp.write_text(text)))


def plot_heatmap(rows: list[dict], robots: Sequence[str], x: str, y: str, metric: str, title: str, stem: str,
                 rng: tuple[float, float] | None, out_dir: str, pooled: dict, where: Sequence[str]) -> str:
    """One figure: `metric` over x (columns) and y (rows) per robot, and ARQ - Quad; the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    xs = sorted({r["x"] for r in rows}, key=_sort_key)
    ys = sorted({r["y"] for r in rows}, key=_sort_key)
    mats = {}
    for rb in robots:
        m = np.full((len(ys), len(xs)), np.nan)
        for r in rows:
            v = r.get(f"{rb}_{metric}")
            if v is not None:
                m[ys.index(r["y"]), xs.index(r["x"])] = v
        mats[rb] = m
    panels = [(LABELS[rb], mats[rb], "viridis", rng) for rb in robots]
    if len(robots) == 2:
        d = mats["arq"] - mats["quad"]
        lim = 1.0 if rng == (0.0, 1.0) else (float(np.nanmax(np.abs(d))) if np.isfinite(d).any() else 1.0) or 1.0
        panels.append(("ARQ - Quad", d, "RdBu", (-lim, lim)))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels) + 0.8, 0.45 * len(ys) + 3.2), squeeze=False)
    paper = _paper_cells(x, y)
    for ax, (name, m, cmap, lim) in zip(axes[0], panels):
        lo, hi = lim if lim is not None else (np.nanmin(m) if np.isfinite(m).any() else 0.0,
                                              np.nanmax(m) if np.isfinite(m).any() else 1.0)
        im = ax.imshow(m, origin="lower", cmap=cmap, vmin=lo, vmax=hi, aspect="auto")
        ax.set_xticks(range(len(xs)), [_fmt_axis(v) for v in xs], rotation=45 if len(xs) > 8 else 0)
        ax.set_yticks(range(len(ys)), [_fmt_axis(v) for v in ys])
        ax.set_xlabel(x)
        ax.set_title(name)
        mid = 0.5 * (lo + hi)
        for i in range(len(ys)):
            for j in range(len(xs)):
                v = m[i, j]
                if np.isfinite(v):
                    dark = abs(v) > 0.5 * hi if cmap == "RdBu" else v < mid
                    txt = (f"{v:+.2f}" if abs(v) < 10 else f"{v:+.0f}") if cmap == "RdBu" else (
                        f"{v:.2f}" if abs(v) < 10 else f"{v:.0f}")
                    ax.text(j, i + 0.12, txt, ha="center", va="center", fontsize=8, color="w" if dark else "k")
                key = paper(xs[j], ys[i])
                if key is not None:
                    ax.add_patch(plt.Rectangle((j - 0.46, i - 0.46), 0.92, 0.92, fill=False, ec="red", lw=2.0))
                    label = {"ARQ": PAPER_CELLS[key][0], "Quad": PAPER_CELLS[key][1]}.get(name)
                    if label and metric.startswith("success"):
                        ax.text(j, i - 0.25, f"paper: {label}", ha="center", va="center", fontsize=5.5, color="k",
                                bbox={"boxstyle": "round,pad=0.15", "fc": "w", "ec": "none", "alpha": 0.8})
        fig.colorbar(im, ax=ax, shrink=0.85)
    axes[0][0].set_ylabel(y)
    sub = []
    if pooled:
        sub.append("pooled over " + ", ".join(pooled))
    if where:
        sub.append("where " + " and ".join(where))
    fig.suptitle(f"{title}; red: Section V-B's cells" + (f"\n{'; '.join(sub)}" if sub else ""))
    # a fixed layout: tight_layout draws the figure once more (a third of the report's time at 100 cells)
    h = fig.get_figheight()
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.9 / h, top=1.0 - (1.0 if sub else 0.75) / h, wspace=0.3)
    path = str(Path(out_dir) / f"sweep_{stem}_{x}_vs_{y}.png")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _sort_key(v) -> tuple:
    """None ("default": not overridden) first, then numbers, then strings."""
    if v is None:
        return (0, 0.0, "")
    return (1, float(v), "") if isinstance(v, (int, float)) else (2, 0.0, str(v))


def _paper_cells(x: str, y: str):
    """(x value, y value) -> the paper's cell key or None (only for the speed x pitch axes)."""
    if {x, y} != {"speed_m_s", "pitch_deg"}:
        return lambda a, b: None
    swap = x == "pitch_deg"

    def find(a, b):
        if a is None or b is None:
            return None
        key = (float(b), float(a)) if swap else (float(a), float(b))
        return key if key in PAPER_CELLS else None

    return find


def cli_sweep_report(args: argparse.Namespace) -> int:
    from arq_contracts.cli import print_json

    if not Path(args.dir).is_dir():
        raise UserError(f"DIR {args.dir!r} is not a folder (the --out of arq-sim sweep)")
    rep = report(args.dir, args.x, args.y, args.where or (), args.plots)
    if args.json:
        print_json(rep)
        return 0
    print(markdown(rep), end="")
    if rep["figures"] or rep["tables"]:
        print("written: " + ", ".join(rep["tables"] + rep["figures"]))
    return 0

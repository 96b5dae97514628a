"""Design study of the arm's spring and damper (docs/design-study.md; `make design-study`).

Envelope area = the fraction of the speed x contact-pitch grid that a design survives under the
paper-like scoring (mean over the grid's cells of the cell's success rate; with one seed per cell,
the fraction of cells survived), for ARQ over k_l x b_l around Table II's (5000 N/m, 90 N s/m), with
the rigid Quad as the baseline, on both wall friction laws (isotropic Coulomb, the default, and
eq. (14)'s). The trials are one `arq-sim sweep` (arq_experiments.sweep: resumable, so the command
run again after an interruption flies only what is missing); the areas come from one DuckDB query.

    python -m arq_experiments.sweep_design --out out/design-study --figures docs/figures/design-study [--workers N]
    python -m arq_experiments.sweep_design --out out/design-study --figures DIR --analyse-only
"""
from __future__ import annotations

import argparse
import csv
import logging
import time
from pathlib import Path
from typing import Sequence, TYPE_CHECKING

from arq_contracts.errors import UserError
from arq_experiments import sweep_store

if TYPE_CHECKING:
    from arq_experiments.grid import TrialSpec

log = logging.getLogger(__name__)

#: Table II's arm spring and damper, and the study's values around them (x 1/2, x 2)
K_L_TABLE2_N_M = 5000.0
B_L_TABLE2_N_S_M = 90.0
K_L_N_M = (2500.0, 5000.0, 10000.0)
B_L_N_S_M = (45.0, 90.0, 180.0)
SPEEDS_M_S = (1.0, 2.0, 3.5, 5.0)
PITCHES_DEG = (-45.0, -30.0, -15.0, 0.0, 15.0, 30.0, 45.0)
FRICTIONS = ("coulomb", "paper")
SEEDS = 1


def spec_text(k_l: Sequence[float] = K_L_N_M, b_l: Sequence[float] = B_L_N_S_M, speeds: Sequence[float] = SPEEDS_M_S,
              pitches: Sequence[float] = PITCHES_DEG, frictions: Sequence[str] = FRICTIONS, seeds: int = SEEDS) -> str:
    """The study's sweep spec (docs/sweeps.md format): ARQ over k_l x b_l, Quad as it is."""
    fl = lambda xs: "[" + ", ".join(f"{x:g}" if not isinstance(x, str) else f'"{x}"' for x in xs) + "]"  # noqa: E731
    return (f"# design study (arq_experiments.sweep_design): {len(k_l) * len(b_l) + 1} designs x {len(frictions)} "
            f"friction laws x {len(speeds) * len(pitches)} cells x {seeds} seed(s)\n"
            f'[grid]\nrobot = ["arq", "quad"]\nspeed_m_s = {fl(speeds)}\npitch_deg = {fl(pitches)}\n'
            f"friction = {fl(frictions)}\nseeds = {seeds}\n\n"
            f"[params.arq]\nk_l_N_m = {fl(k_l)}\nb_l_N_s_m = {fl(b_l)}\n")


def priority(t: TrialSpec) -> tuple:
    """Flying order: friction law by friction law, and within one the baseline Quad, Table II's design,
    then the others nearest Table II first, each design's whole grid together. An interrupted study
    then holds complete envelopes for the designs it reached (the analysis counts the cells of each)."""
    import math

    prm = dict(t.params)
    k, b = prm.get("k_l_N_m", K_L_TABLE2_N_M), prm.get("b_l_N_s_m", B_L_TABLE2_N_S_M)
    dist = abs(math.log2(k / K_L_TABLE2_N_M)) + abs(math.log2(b / B_L_TABLE2_N_S_M))
    return (FRICTIONS.index(t.friction) if t.friction in FRICTIONS else len(FRICTIONS), t.robot != "quad", dist,
            k, b, t.speed_m_s, t.pitch_deg, t.seed)


def areas_sql(rel: str, speeds: Sequence[float], pitches: Sequence[float]) -> str:
    """Per (robot, friction, k_l, b_l): envelope area (paper-like and strict), cells and trials flown, over
    the trials of one code version (the parameter)."""
    sp = ", ".join(f"{v!r}" for v in speeds)
    pi = ", ".join(f"{v!r}" for v in pitches)
    return (f"WITH t AS (SELECT * FROM {rel} WHERE error IS NULL AND code_version = ? AND speed_m_s IN ({sp}) "
            f"AND pitch_deg IN ({pi})), "
            "cells AS (SELECT robot, friction, param_k_l_N_m AS k_l, param_b_l_N_s_m AS b_l, speed_m_s, pitch_deg, "
            "avg(CASE WHEN success THEN 1.0 ELSE 0.0 END) AS rate, "
            "avg(CASE WHEN success_strict THEN 1.0 ELSE 0.0 END) AS rate_strict, count(*) AS n FROM t GROUP BY ALL) "
            "SELECT robot, friction, k_l, b_l, avg(rate) AS area, avg(rate_strict) AS area_strict, "
            "count(*) AS cells, sum(n) AS trials FROM cells GROUP BY ALL "
            "ORDER BY robot, friction, k_l NULLS FIRST, b_l NULLS FIRST")


def analyse(data: str, speeds: Sequence[float] = SPEEDS_M_S, pitches: Sequence[float] = PITCHES_DEG,
            version: str | None = None) -> list[dict]:
    """The areas of the trials flown by code `version` (None: this code's; a results folder keeps the rows of
    every version that added to it, and one study is one version)."""
    version = version or sweep_store.code_version()
    con, rel = sweep_store.trials_relation(data)
    cols = {r[0] for r in con.execute(f"DESCRIBE SELECT * FROM {rel}").fetchall()}
    if not {"param_k_l_N_m", "param_b_l_N_s_m"} <= cols:
        raise UserError(f"{data!r} has no k_l / b_l overrides: not a design-study dataset")
    rows = sweep_store.fetch_dicts(con.execute(areas_sql(rel, speeds, pitches), [version]))
    if not rows:
        have = [r[0] for r in con.execute(f"SELECT DISTINCT code_version FROM {rel}").fetchall()]
        raise UserError(f"{data!r} has no trials of code version {version} (it has: {', '.join(map(str, have))})")
    return rows


def plot(rows: list[dict], out_dir: str, k_l: Sequence[float] = K_L_N_M, b_l: Sequence[float] = B_L_N_S_M,
         frictions: Sequence[str] = FRICTIONS, n_cells: int = 0) -> str:
    """2 x 2 heatmaps of ARQ's envelope area over k_l x b_l (rows: paper-like, strict; columns: friction law),
    Table II's design outlined, Quad's area in each title."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(2, len(frictions), figsize=(5.6 * len(frictions), 8.4), squeeze=False)
    for col, fr in enumerate(frictions):
        quad = next((r for r in rows if r["robot"] == "quad" and r["friction"] == fr), None)
        for row, (key, name) in enumerate((("area", "paper-like"), ("area_strict", "strict"))):
            ax = axes[row][col]
            m = np.full((len(b_l), len(k_l)), np.nan)
            cells = np.zeros_like(m)
            for r in rows:
                if r["robot"] == "arq" and r["friction"] == fr and r["k_l"] in k_l and r["b_l"] in b_l:
                    m[b_l.index(r["b_l"]), k_l.index(r["k_l"])] = r[key]
                    cells[b_l.index(r["b_l"]), k_l.index(r["k_l"])] = r["cells"]
            im = ax.imshow(m, origin="lower", cmap="viridis", vmin=0, vmax=1, aspect="auto")
            q = quad[key] if quad else None
            for i in range(len(b_l)):
                for j in range(len(k_l)):
                    if np.isfinite(m[i, j]):
                        d = "" if q is None else f"\n({m[i, j] - q:+.2f} vs Quad)"
                        part = "" if not n_cells or cells[i, j] >= n_cells else f"\n{cells[i, j]:.0f}/{n_cells} cells"
                        ax.text(j, i, f"{m[i, j]:.2f}{d}{part}", ha="center", va="center", fontsize=8,
                                color="w" if m[i, j] < 0.5 else "k")
            if K_L_TABLE2_N_M in k_l and B_L_TABLE2_N_S_M in b_l:
                j, i = k_l.index(K_L_TABLE2_N_M), b_l.index(B_L_TABLE2_N_S_M)
                ax.add_patch(plt.Rectangle((j - 0.47, i - 0.47), 0.94, 0.94, fill=False, ec="red", lw=2.0))
            ax.set_xticks(range(len(k_l)), [f"{v:g}" for v in k_l])
            ax.set_yticks(range(len(b_l)), [f"{v:g}" for v in b_l])
            ax.set_xlabel("arm spring k_l [N/m]")
            ax.set_ylabel("arm damper b_l [N s/m]")
            ax.set_title(f"ARQ, {name}, {fr} wall friction; Quad: {'-' if q is None else f'{q:.2f}'}")
            fig.colorbar(im, ax=ax, shrink=0.85)
    fig.suptitle("Envelope area: fraction of the speed x contact-pitch grid survived (red: Table II's k_l, b_l)")
    fig.tight_layout()
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    path = str(Path(out_dir) / "design_study.png")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def markdown(rows: list[dict], n_cells: int) -> str:
    lines = ["| robot | friction | k_l [N/m] | b_l [N s/m] | area paper-like | area strict | cells | trials |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        k_l = "-" if r["k_l"] is None else f"{r['k_l']:g}"
        b_l = "-" if r["b_l"] is None else f"{r['b_l']:g}"
        lines.append(f"| {r['robot']} | {r['friction']} | {k_l} | {b_l} | {r['area']:.3f} | {r['area_strict']:.3f} | "
                     f"{r['cells']}/{n_cells} | {r['trials']} |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    from arq_contracts.cli import add_handler, run_cli

    p = argparse.ArgumentParser(prog="python -m arq_experiments.sweep_design", description=__doc__.splitlines()[0])
    p.add_argument("--out", default="out/design-study", metavar="DIR", help="the sweep's results (resumable)")
    p.add_argument("--figures", default="docs/figures/design-study", metavar="DIR", help="figure and tables")
    p.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    p.add_argument("--analyse-only", action="store_true", help="no trials: analyse what DIR holds")
    p.add_argument("--code-version", metavar="V", help="analyse the trials of this code version (default: this code's)")
    add_handler(p, "arq_experiments.sweep_design:cli")
    return run_cli(p, argv)


def cli(args: argparse.Namespace) -> int:
    from arq_contracts.cli_checks import ensure_out_dir
    from arq_experiments.sweep import run_sweep
    from arq_experiments.sweep_spec import load_spec

    ensure_out_dir(args.out, "--out")
    ensure_out_dir(args.figures, "--figures")
    data = str(Path(args.out) / "data")
    n_cells = len(SPEEDS_M_S) * len(PITCHES_DEG)
    t0 = time.perf_counter()
    if not args.analyse_only:
        spec_path = Path(args.out) / "design_study.toml"
        spec_path.write_text(spec_text())
        spec = load_spec(str(spec_path))
        log.info("design study: %d trials (%d designs x %d friction laws x %d cells)", len(spec.trials),
                 len(K_L_N_M) * len(B_L_N_S_M) + 1, len(FRICTIONS), n_cells)
        s = run_sweep(sorted(spec.trials, key=priority), data, workers=args.workers,
                      spec_copy=(spec.raw, spec.text_sha256))
        print(f"design study: {s.trials_total} trials, {s.trials_done} run, {s.trials_skipped} already recorded, "
              f"{s.trials_failed} failed, {s.wall_s:.0f} s with {s.workers} workers ({s.trials_per_s:.2f} trials/s)")
    rows = analyse(data, version=args.code_version)
    fig = plot(rows, args.figures, n_cells=n_cells)
    md = markdown(rows, n_cells)
    (Path(args.figures) / "design_study.md").write_text(md)
    with open(Path(args.figures) / "design_study.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(md, end="")
    print(f"written: {fig}, {Path(args.figures) / 'design_study.md'}, {Path(args.figures) / 'design_study.csv'} "
          f"({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

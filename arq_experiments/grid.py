"""Grid runner for collision trials: cells x seeds -> one scored row per trial, and the envelope maps.

A cell is (robot, speed, contact pitch) plus optional yaw, wall angle, world (walls file), wall friction
law, wall mu and robot-parameter overrides; each cell is flown with `seeds` seeds. `run_trial(TrialSpec) -> dict` is the unit of work: a
pure function of its argument (no global state; it imports what it needs inside, so a pickled spec
is all a worker process, or later a Dask worker, needs). `run_grid` is the local executor (serial,
or `concurrent.futures` worker processes with workers > 1); issue 11's `arq-sim sweep` puts the same
`run_trial` on Dask instead.

The row is the trial's "trials_detail" entry of `arq-sim experiment collision --json`
(arq_experiments.collision.trial_detail; fields in docs/results.md) plus the cell's coordinates,
the trial's identity `trial_id` and its wall time `wall_s`. A trial that raises becomes a row with
`"error"` (the exception in one line) instead of being lost.

`python -m arq_experiments.grid envelope --out docs/figures/envelope [--workers 2] [--seeds 1]`
(`make envelope`): success of ARQ, of Quad and their difference over speed x contact pitch, both
scorings, the paper's Section V-B cells marked.
"""
from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import math
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Sequence

from arq_contracts.errors import UserError
from arq_experiments.limits import COLLISION_ANGLE_DEG, COLLISION_SPEED_M_S

ROBOTS = ("arq", "quad")
AUTOPILOTS = ("emulated", "px4")
YAW_DEG = (-180.0, 180.0)
#: wall angle: the paper's wall turned about the vertical through (WALL_X_M, 0, 0); beyond +-45 deg the
#: planned approach (flown along +x) grazes the wall instead of hitting it.
WALL_ANGLE_DEG = (-45.0, 45.0)
#: the default world's label (the paper's wall at x = WALL_X_M); a walls file's is "NAME@SHA12"
WORLD_WALL = "wall"
WORKERS_MAX = 64
SEEDS_MAX = 1000
#: PX4 instance indices a grid's or a sweep's PX4 trials take (sim_bridge.px4sitl's lock hands each its own):
#: clear of the tests' 1..9; not 10, whose companion port 14540+10 = 14550 is where every PX4's GCS link
#: (and QGroundControl) talks
PX4_INSTANCES = (11, 39)


@dataclass(frozen=True)
class TrialSpec:
    """One trial: a grid cell's coordinates and a seed (picklable, hashable)."""

    robot: str
    speed_m_s: float
    pitch_deg: float
    seed: int
    yaw_deg: float = 0.0
    friction: str = "coulomb"  # arq_experiments.collision.FRICTION_LAWS
    wall_mu: float | None = None  # None: Table II's
    #: robot-parameter overrides as sorted (RobotParams field, value) pairs, e.g. (("k_l_N_m", 3e3),)
    params: tuple[tuple[str, float], ...] = ()
    #: the paper's wall turned by this angle about the vertical (+: counter-clockwise seen from above, NWU)
    wall_angle_deg: float = 0.0
    #: WORLD_WALL or a walls file's label "NAME@SHA12" (its content hash: an edited file is another world)
    world: str = WORLD_WALL
    #: the walls file's walls (sim_bridge.dynamics objects) when world is not WORLD_WALL; `world` names them
    walls: tuple | None = field(default=None, compare=False, repr=False)
    #: "emulated" (sim_bridge's PX4) or "px4" (real PX4 SITL in lockstep, one instance per trial)
    autopilot: str = "emulated"
    #: the PX4 SITL build folder on the machine that flies the trial (None: $ARQ_PX4_DIR there); a
    #: location, not a coordinate
    px4_dir: str | None = field(default=None, compare=False, repr=False)
    #: the PX4 instance indices (first, last) this trial may take on its machine (None: PX4_INSTANCES); a
    #: location too
    px4_instances: tuple[int, int] | None = field(default=None, compare=False, repr=False)

    def coords(self) -> dict:
        """The cell's coordinates (JSON-ready; params as a dict; the walls are named by `world`)."""
        d = {f: getattr(self, f) for f in ("robot", "speed_m_s", "pitch_deg", "yaw_deg", "friction", "wall_mu",
                                            "wall_angle_deg", "world", "autopilot")}
        d["params"] = dict(self.params)
        return d

    def trial_id(self) -> str:
        """Stable identity of (coordinates, seed): 16 hex digits of a SHA-256 of the canonical JSON.

        wall_angle_deg, world and autopilot enter only when not at their defaults, so a trial flown
        before those axes existed keeps its identity."""
        d = self.coords()
        for key, default in (("wall_angle_deg", 0.0), ("world", WORLD_WALL), ("autopilot", "emulated")):
            if d[key] == default:
                del d[key]
        text = json.dumps({**d, "seed": self.seed}, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def trial_world(self) -> list | None:
        """The walls to fly against: None for the paper's wall (collision.run_trial's default), the walls
        file's, or the paper's wall turned by wall_angle_deg."""
        if self.walls is not None:
            return list(self.walls)
        if self.wall_angle_deg == 0.0:
            return None
        return rotated_wall_world(self.wall_angle_deg)


def rotated_wall_world(angle_deg: float) -> list:
    """The floor and the paper's wall turned by angle_deg about the vertical through (WALL_X_M, 0, 0).

    The wall's normal (into the wall) is (cos a, sin a, 0); the approach still flies along +x, so the
    robot meets the wall at the angle a from its normal (the plan, made for a wall normal to +x, is
    the experimenter's and is not changed: the measured contact speed and pitch are in each row)."""
    from arq_experiments.collision import WALL_X_M
    from sim_bridge.dynamics import Wall, floor

    a = math.radians(angle_deg)
    return [floor(), Wall((math.cos(a), math.sin(a), 0.0), WALL_X_M * math.cos(a), name="wall")]


@dataclass(frozen=True)
class Grid:
    """The Cartesian product of its axes, each cell with `seeds` seeds (seed0, seed0 + 1, ...)."""

    robots: tuple[str, ...] = ROBOTS
    speeds_m_s: tuple[float, ...] = (2.0,)
    pitches_deg: tuple[float, ...] = (0.0,)
    yaws_deg: tuple[float, ...] = (0.0,)
    frictions: tuple[str, ...] = ("coulomb",)
    wall_mus: tuple[float | None, ...] = (None,)
    #: each entry one robot-parameter variant ({} = Table I's robot)
    params: tuple[dict, ...] = field(default_factory=lambda: ({},))
    seeds: int = 1
    seed0: int = 0
    wall_angles_deg: tuple[float, ...] = (0.0,)
    #: (label, walls or None) pairs: (WORLD_WALL, None) is the paper's wall; see TrialSpec.world
    worlds: tuple[tuple[str, tuple | None], ...] = ((WORLD_WALL, None),)
    autopilots: tuple[str, ...] = ("emulated",)
    px4_dir: str | None = None
    px4_instances: tuple[int, int] | None = None

    def trials(self) -> list[TrialSpec]:
        """Every trial of the grid, validated first (a bad grid fails here, before any trial is flown)."""
        self.validate()
        out = []
        for robot, v, pitch, yaw, fr, mu, prm, wa, (wname, walls), ap in itertools.product(
                self.robots, self.speeds_m_s, self.pitches_deg, self.yaws_deg, self.frictions, self.wall_mus,
                self.params, self.wall_angles_deg, self.worlds, self.autopilots):
            for k in range(self.seeds):
                out.append(TrialSpec(robot, float(v), float(pitch), self.seed0 + k, float(yaw), fr,
                                     None if mu is None else float(mu), tuple(sorted(prm.items())),
                                     float(wa), wname, walls, ap, self.px4_dir if ap == "px4" else None,
                                     self.px4_instances if ap == "px4" else None))
        return out

    def validate(self) -> None:
        """UserError naming the first bad axis value."""
        from arq_experiments.collision import robot_overrides, trial_walls

        for name in ("robots", "speeds_m_s", "pitches_deg", "yaws_deg", "frictions", "wall_mus", "params",
                     "wall_angles_deg", "worlds", "autopilots"):
            if not getattr(self, name):
                raise UserError(f"grid: {name} is empty")
        for r in self.robots:
            if r not in ROBOTS:
                raise UserError(f"grid: robot must be one of {', '.join(ROBOTS)}, got {r!r}")
        for ap in self.autopilots:
            if ap not in AUTOPILOTS:
                raise UserError(f"grid: autopilot must be one of {', '.join(AUTOPILOTS)}, got {ap!r}")
        if "px4" in self.autopilots:
            from sim_bridge.px4sitl.locate import locate_px4
            from sim_bridge.px4sitl.process import INSTANCE_MAX, check_instance_range

            locate_px4(self.px4_dir)  # no PX4 build here: one line before any trial
            try:
                check_instance_range(*(self.px4_instances or PX4_INSTANCES))
            except (TypeError, UserError):
                raise UserError(f"grid: px4_instances must be two integers 0 <= first <= last <= {INSTANCE_MAX}, "
                                f"got {self.px4_instances!r}") from None
        _check_range("speed_m_s", self.speeds_m_s, *COLLISION_SPEED_M_S)
        _check_range("pitch_deg", self.pitches_deg, *COLLISION_ANGLE_DEG)
        _check_range("yaw_deg", self.yaws_deg, *YAW_DEG)
        _check_range("wall_angle_deg", self.wall_angles_deg, *WALL_ANGLE_DEG)
        if any(w != WORLD_WALL for w, _ in self.worlds) and any(a != 0.0 for a in self.wall_angles_deg):
            raise UserError("grid: wall_angle_deg turns the paper's wall: it does not go with a walls file world")
        for fr, mu in itertools.product(self.frictions, self.wall_mus):
            trial_walls(fr, mu)
        for r, prm in itertools.product(self.robots, self.params):
            robot_overrides(r, prm)
        if not (isinstance(self.seeds, int) and 1 <= self.seeds <= SEEDS_MAX):
            raise UserError(f"grid: seeds must be an integer in [1, {SEEDS_MAX}], got {self.seeds!r}")


def _check_range(name: str, values: Iterable[float], lo: float, hi: float) -> None:
    for v in values:
        if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
            raise UserError(f"grid: {name} must be in [{lo:g}, {hi:g}], got {v!r}")


def run_trial(spec: TrialSpec) -> dict:
    """Fly and score one trial: the trial's detail row (collision.trial_detail) + coordinates + id + wall time."""
    from arq_experiments.collision import run_trial as fly, trial_detail

    t0 = time.perf_counter()
    trial = fly(spec.robot, spec.speed_m_s, spec.pitch_deg, spec.seed, friction=spec.friction,
                wall_mu=spec.wall_mu, world=spec.trial_world(), yaw_deg=spec.yaw_deg,
                params=dict(spec.params) or None,
                **({"autopilot": "px4", "px4_dir": spec.px4_dir,
                    "px4_options": {"instances": tuple(spec.px4_instances or PX4_INSTANCES)}}
                   if spec.autopilot == "px4" else {}))
    row = {**spec.coords(), **trial_detail(trial)}
    row["trial_id"] = spec.trial_id()
    row["wall_s"] = time.perf_counter() - t0
    row["error"] = None
    return row


def _error_row(spec: TrialSpec, exc: BaseException) -> dict:
    return {**spec.coords(), "seed": spec.seed, "trial_id": spec.trial_id(),
            "error": f"{type(exc).__name__}: {exc}".splitlines()[0]}


def run_grid(specs: Sequence[TrialSpec], workers: int = 1,
             on_row: Callable[[dict], None] | None = None, unit: Callable[..., dict] | None = None) -> list[dict]:
    """Run every spec (serially, or in `workers` spawned processes); rows in the order of `specs`.

    on_row(row) is called in the parent as each trial finishes (progress, incremental writing).
    unit: the unit of work, a picklable module-level function of one spec (default run_trial); its specs
    need run_trial's `coords()`, `seed` and `trial_id()` for the error rows (arq_experiments.ablation's do).
    """
    if unit is None:
        unit = run_trial
    if not (isinstance(workers, int) and 1 <= workers <= WORKERS_MAX):
        raise UserError(f"--workers must be an integer in [1, {WORKERS_MAX}], got {workers!r}")
    rows: list[dict | None] = [None] * len(specs)

    def done(i: int, row: dict) -> None:
        rows[i] = row
        if on_row is not None:
            on_row(row)

    if workers == 1:
        for i, spec in enumerate(specs):
            try:
                row = unit(spec)
            except Exception as exc:  # recorded, not lost: the grid goes on (as in the process pool)
                row = _error_row(spec, exc)
            done(i, row)
        return rows  # type: ignore[return-value]
    import multiprocessing

    # spawn: a fresh interpreter per worker (no forked locks or numba threads); numba's cache is on disk
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {pool.submit(unit, spec): i for i, spec in enumerate(specs)}
        for fut in as_completed(futures):
            i = futures[fut]
            try:
                row = fut.result()
            except Exception as exc:
                row = _error_row(specs[i], exc)
            done(i, row)
    return rows  # type: ignore[return-value]


# ---- envelope maps ------------------------------------------------------------------------------

#: Section V-B's cells (speed m/s, contact pitch deg) and the paper's outcome there, per robot.
PAPER_CELLS = {(2.0, 0.0): ("10/10", "fair"), (3.5, 0.0): ("10/10", "0/10"),
               (2.0, -45.0): ("10/10", "drops"), (2.0, -30.0): ("10/10", "fair"),
               (2.0, -15.0): ("10/10", "fair"), (2.0, 15.0): ("10/10", "fair"),
               (2.0, 30.0): ("10/10", "fair")}  # Quad: "fairly good" within -30..+30 deg, "drops" at -45
#: The coarse default grid of `make envelope` (the paper's speeds and pitches plus the edges around them).
ENVELOPE_SPEEDS_M_S = (1.0, 2.0, 3.5, 5.0)
ENVELOPE_PITCHES_DEG = (-45.0, -30.0, -15.0, 0.0, 15.0, 30.0, 45.0)


def success_table(rows: Sequence[dict], key: str = "success") -> dict:
    """{(robot, speed, pitch): (successes, trials)} over the rows without error (errors count as not flown)."""
    out: dict = {}
    for r in rows:
        if r.get("error"):
            continue
        k = (r["robot"], r["speed_m_s"], r["pitch_deg"])
        s, n = out.get(k, (0, 0))
        out[k] = (s + bool(r[key]), n + 1)
    return out


def plot_envelope(rows: Sequence[dict], out_dir: str, key: str = "success") -> str:
    """ARQ, Quad and ARQ - Quad success rates over speed x contact pitch; paper cells outlined."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    tab = success_table(rows, key)
    speeds = sorted({k[1] for k in tab})
    pitches = sorted({k[2] for k in tab})
    rate = {}
    for robot in ROBOTS:
        m = np.full((len(speeds), len(pitches)), np.nan)
        for (rb, v, p), (s, n) in tab.items():
            if rb == robot and n:
                m[speeds.index(v), pitches.index(p)] = s / n
        rate[robot] = m
    panels = (("ARQ", rate["arq"], "viridis", (0, 1)), ("Quad", rate["quad"], "viridis", (0, 1)),
              ("ARQ - Quad", rate["arq"] - rate["quad"], "RdBu", (-1, 1)))
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6), sharey=True)
    for ax, (title, m, cmap, (lo, hi)) in zip(axes, panels):
        im = ax.imshow(m, origin="lower", cmap=cmap, vmin=lo, vmax=hi, aspect="auto")
        ax.set_xticks(range(len(pitches)), [f"{p:+g}" for p in pitches])
        ax.set_yticks(range(len(speeds)), [f"{v:g}" for v in speeds])
        ax.set_xlabel("contact pitch [deg] (+ nose down)")
        ax.set_title(title)
        for i, v in enumerate(speeds):
            for j, p in enumerate(pitches):
                if not np.isnan(m[i, j]):
                    diff = title == "ARQ - Quad"
                    dark = abs(m[i, j]) > 0.5 if diff else m[i, j] < 0.5  # viridis is dark at 0, RdBu at +-1
                    ax.text(j, i + 0.12, f"{m[i, j]:+.1f}" if diff else f"{m[i, j]:.1f}",
                            ha="center", va="center", fontsize=9, color="w" if dark else "k")
                paper = PAPER_CELLS.get((v, p))
                if paper is not None:
                    ax.add_patch(plt.Rectangle((j - 0.46, i - 0.46), 0.92, 0.92, fill=False, ec="red", lw=2.0))
                    label = {"ARQ": paper[0], "Quad": paper[1]}.get(title)
                    if label:
                        ax.text(j, i - 0.25, f"paper: {label}", ha="center", va="center", fontsize=5.5, color="k",
                                bbox={"boxstyle": "round,pad=0.15", "fc": "w", "ec": "none", "alpha": 0.8})
        fig.colorbar(im, ax=ax, shrink=0.85)
    axes[0].set_ylabel("approach speed [m/s]")
    n_seeds = max((n for (_, n) in tab.values()), default=0)
    scoring = "paper-like (P1-P4)" if key == "success" else "strict (S1-S5)"
    fig.suptitle(f"Collision envelope, {scoring} success rate, {n_seeds} seed(s) per cell; "
                 "red: Section V-B's cells and the paper's result")
    fig.tight_layout()
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    path = str(Path(out_dir) / f"envelope_{'paper' if key == 'success' else 'strict'}.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def envelope(out_dir: str, speeds: Sequence[float] = ENVELOPE_SPEEDS_M_S,
             pitches: Sequence[float] = ENVELOPE_PITCHES_DEG, seeds: int = 1, workers: int = 1) -> dict:
    """Fly the envelope grid (both robots), write envelope.json and both figures into out_dir."""
    grid = Grid(robots=ROBOTS, speeds_m_s=tuple(speeds), pitches_deg=tuple(pitches), seeds=seeds)
    specs = grid.trials()
    t0 = time.perf_counter()
    count = [0]

    def progress(row: dict) -> None:
        count[0] += 1
        ok = "error" if row.get("error") else f"{'ok' if row['success'] else 'FAIL'}/{'ok' if row['success_strict'] else 'FAIL'}"
        print(f"[{count[0]}/{len(specs)}] {row['robot']} {row['speed_m_s']:g} m/s {row['pitch_deg']:+g} deg "
              f"seed {row['seed']}: {ok} ({time.perf_counter() - t0:.0f} s)", flush=True)

    rows = run_grid(specs, workers=workers, on_row=progress)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = {"grid": {"speeds_m_s": list(speeds), "pitches_deg": list(pitches), "seeds": seeds},
               "wall_s": time.perf_counter() - t0, "workers": workers, "rows": rows}
    (out / "envelope.json").write_text(json.dumps(summary, indent=1, allow_nan=True))
    summary["figures"] = [plot_envelope(rows, out_dir, "success"), plot_envelope(rows, out_dir, "success_strict")]
    return summary


def _floats(text: str) -> list[float]:
    try:
        return [float(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}")


def cli_envelope(args: argparse.Namespace) -> int:
    s = envelope(args.out, args.speeds, args.pitches, args.seeds, args.workers)
    errors = sum(1 for r in s["rows"] if r.get("error"))
    print(f"{len(s['rows'])} trials in {s['wall_s']:.0f} s with {args.workers} worker(s), {errors} errors; "
          f"figures: {', '.join(s['figures'])}")
    return 1 if errors else 0


def main(argv: Sequence[str] | None = None) -> int:
    from arq_contracts.cli import add_handler, run_cli

    p = argparse.ArgumentParser(prog="python -m arq_experiments.grid", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    e = sub.add_parser("envelope", help="success over speed x contact pitch, both robots (make envelope)")
    e.add_argument("--out", default="docs/figures/envelope", metavar="DIR")
    e.add_argument("--speeds", type=_floats, default=list(ENVELOPE_SPEEDS_M_S), help="comma-separated m/s")
    e.add_argument("--pitches", type=_floats, default=list(ENVELOPE_PITCHES_DEG), help="comma-separated deg")
    e.add_argument("--seeds", type=int, default=1)
    e.add_argument("--workers", type=int, default=1)
    add_handler(e, "arq_experiments.grid:cli_envelope")
    return run_cli(p, argv)


if __name__ == "__main__":
    raise SystemExit(main())

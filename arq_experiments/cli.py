"""`arq-sim`: the simulator's commands (contracts in docs/architecture.md s.6)."""
from __future__ import annotations

import argparse
from typing import Sequence

from arq_contracts.cli import CliParser, add_handler, add_verbosity, run_cli
from arq_contracts.cli_checks import integer, nonempty, number, number_list, out_dir, out_file, positive, seed
from arq_experiments import limits
from arq_experiments.grid import PX4_INSTANCES, WORKERS_MAX

ROBOT_HELP = "which robot: arq (compliant arms, Hall sensors) or quad (its rigid twin)"
SEED_HELP = "random seed (noise of the IMU, motion capture and Hall sensors), 0 .. 2**32-1"
JSON_HELP = "print one JSON object on stdout and nothing else"
PLOTS_HELP = "write the figures (PNG) into folder DIR (created if needed; checked before the run)"


def _autopilot_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--autopilot", choices=["emulated", "px4"], default="emulated",
                   help="emulated PX4 (default) or real PX4 SITL in lockstep with the same world (docs/px4.md)")
    p.add_argument("--px4", metavar="DIR", type=nonempty, help="PX4 SITL build folder (bin/px4 + etc/; default $ARQ_PX4_DIR)")
    p.add_argument("--px4-log", metavar="DIR", type=out_dir,
                   help="with --autopilot px4: keep each trial's PX4 run folder (console px4.log, ULog *.ulg) under DIR, "
                        "one per trial: DATE-TIME-px4-ROBOT-SPEEDms_ANGLEdeg-seedSEED for collision, "
                        "DATE-TIME-px4-ROBOT-step|circle-SEED (default: temporary folders, removed; docs/px4.md s.5)")
    p.add_argument("--estimator", choices=limits.ESTIMATORS, default=None,
                   help="the emulated autopilot's estimator: ekf (default; IMU-propagated, as PX4's EKF2) or "
                        "mocap (motion capture held: the emulator before issue 10)")


def _origin(text: str):
    from sim_bridge.geo import parse_origin

    try:
        return parse_origin(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def build_parser() -> argparse.ArgumentParser:
    p = CliParser(prog="arq-sim", description="ARQ/Quad simulator: validation, experiments, emulated PX4.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    v = sub.add_parser("validate", help="slider experiments of Section V-A (Table III, Fig. 6-7)")
    v.add_argument("--json", action="store_true", help=JSON_HELP)
    v.add_argument("--plots", metavar="DIR", type=out_dir, help="write Fig. 6/7-like PNGs into DIR")
    v.add_argument("--arms", type=int, choices=[1, 2], default=1, help="cages touching the wall head-on (docs/model.md)")
    add_handler(v, "arq_experiments.validation:cli_validate")

    s = sub.add_parser("impact-sweep", help="peak body acceleration vs wall speed (Fig. 8)")
    lo, hi = limits.SWEEP_SPEED_M_S
    s.add_argument("--speeds", type=number_list(lo, hi, "m/s", limits.SWEEP_MAX_SPEEDS), default="1,2,3,4,5,6",
                   help=f"comma-separated impact speeds, m/s, each in [{lo:g}, {hi:g}]")
    s.add_argument("--json", action="store_true", help=JSON_HELP)
    s.add_argument("--plots", metavar="DIR", type=out_dir, help="write the Fig. 8-like PNG into DIR")
    s.add_argument("--arms", type=int, choices=[1, 2], default=1, help="cages touching the wall head-on")
    add_handler(s, "arq_experiments.validation:cli_impact_sweep")

    sv = sub.add_parser("serve", help="emulated PX4 + Nano + physics in real time")
    sv.add_argument("--robot", choices=["arq", "quad"], default="arq", help=ROBOT_HELP)
    sv.add_argument("--mavlink", default="udp://127.0.0.1:14540", help="address the companion listens on")
    sv.add_argument("--gcs", default="udp://127.0.0.1:14550", help="second link for a ground station ('none' to disable)")
    lo, hi = limits.WALL_X_M
    sv.add_argument("--world", metavar="empty|wall|FILE", type=nonempty,
                    help="empty: the floor only; wall (default): the paper's wall at --wall-x; FILE: a walls TOML (docs/mavlink.md)")
    sv.add_argument("--wall-x", type=number(lo, hi, unit="m"), metavar="X",
                    help="the wall world's plane x = X (NWU, m; default 2.75)")
    sv.add_argument("--hall-link", metavar="PATH", type=nonempty, help="symlink to the emulated Nano's pty")
    sv.add_argument("--walls", metavar="FILE", type=nonempty, help="alias of --world FILE")
    sv.add_argument("--mavlink-bind", default="udp://127.0.0.1:14580", help="local address of the companion link (port 0: any)")
    sv.add_argument("--gcs-bind", default="udp://127.0.0.1:18570", help="local address of the GCS link (port 0: any)")
    sv.add_argument("--signing-key", metavar="FILE", type=nonempty, help="MAVLink 2 signing: 32-byte key file (raw or 64 hex chars)")
    sv.add_argument("--truth-log", metavar="FILE", type=out_file, help="write ground truth (CSV, 100 Hz) to FILE")
    sv.add_argument("--duration", type=positive, help="stop after this many seconds (default: until Ctrl-C)")
    sv.add_argument("--seed", type=seed, default=0, help=SEED_HELP)
    sv.add_argument("--autopilot", choices=["emulated", "px4"], default="emulated",
                    help="emulated PX4 (default) or real PX4 SITL driven by our physics (docs/px4.md)")
    sv.add_argument("--px4", metavar="DIR", type=nonempty, help="PX4 SITL build folder (bin/px4 + etc/; default $ARQ_PX4_DIR)")
    sv.add_argument("--px4-log", metavar="DIR", type=nonempty,
                    help="with --autopilot px4: put PX4's run folder (console, ULog) under DIR")
    sv.add_argument("--origin", metavar="LAT,LON,ALT", type=_origin, default="47.397742,8.545594,488",
                    help="global position of the world's origin (EKF2's origin: GLOBAL_POSITION_INT, missions), "
                         "degrees and m AMSL; default PX4 SITL's home")
    sv.add_argument("--gnss", choices=["on", "off"], default="on",
                    help="an emulated GNSS receiver, as PX4 SITL's (on, the default: GPS_RAW_INT and the GPS health bit "
                         "MAVSDK waits for); off: PX4 with motion capture only")
    sv.add_argument("--mocap-out", metavar="URL", type=nonempty,
                    help="with --autopilot px4: publish the motion capture as the UDP stream to udp://HOST:PORT "
                         "for the companion to forward (arq-companion run --mocap udpin://...); default: straight to PX4")
    add_handler(sv, "sim_bridge.serve:cli_serve")

    e = sub.add_parser("experiment", help="flight experiments of Section V-B/V-C in lockstep")
    esub = e.add_subparsers(dest="experiment", metavar="EXPERIMENT")
    c = esub.add_parser("collision", help="wall collision trials (Section V-B)")
    c.add_argument("--robot", choices=["arq", "quad"], required=True, help=ROBOT_HELP)
    lo, hi = limits.COLLISION_SPEED_M_S
    c.add_argument("--speed", type=number(lo, hi, unit="m/s"), required=True, help="approach speed, m/s")
    lo, hi = limits.COLLISION_ANGLE_DEG
    c.add_argument("--angle", type=number(lo, hi, unit="deg"), default=0.0, help="contact (pitch) angle, deg")
    c.add_argument("--trials", type=integer(*limits.TRIALS), default=10,
                   help="number of trials, seeds SEED, SEED+1, ...")
    c.add_argument("--seed", type=seed, default=0, help=SEED_HELP + "; of the first trial")
    c.add_argument("--json", action="store_true", help=JSON_HELP)
    c.add_argument("--plots", metavar="DIR", type=out_dir, help=PLOTS_HELP)
    c.add_argument("--friction", choices=limits.FRICTION_LAWS, default="coulomb",
                   help="wall friction law: isotropic Coulomb or eq. (14)'s, along world z only")
    c.add_argument("--wall-mu", type=number(0.0, limits.WALL_MU_MAX), metavar="MU",
                   help="wall friction coefficient (default: Table II's 0.8)")
    c.add_argument("--world", metavar="wall|FILE", type=nonempty,
                   help="wall (default): the paper's wall at x = 2.75 m; FILE: a walls TOML (the approach still flies +x to x = 2.75 m)")
    c.add_argument("--consecutive", metavar="N", type=integer(*limits.CONSECUTIVE), default=1,
                   help="collisions per flight (Fig. 10): each trial flies N approaches without landing, back to "
                        "the start point between hits, scored per hit; a failed hit ends the flight (1: single collisions)")
    c.add_argument("--keep-going", action="store_true",
                   help="with --consecutive: fly on after a failed hit while the robot is in control")
    c.add_argument("--companion-state", choices=limits.COMPANION_STATES, default="autopilot",
                   help="where the companion's controller and recovery take position, velocity and yaw from: the "
                        "autopilot's estimate (default) or the motion-capture stream ([estimation].state_source)")
    _autopilot_args(c)
    add_handler(c, "arq_experiments.collision:cli_collision")
    for name, helptext in (("step", "step-setpoint test (Table IV)"), ("circle", "circle tracking (Table IV)")):
        f = esub.add_parser(name, help=helptext)
        f.add_argument("--robot", choices=["arq", "quad"], required=True, help=ROBOT_HELP)
        f.add_argument("--seed", type=seed, default=0, help=SEED_HELP)
        f.add_argument("--json", action="store_true", help=JSON_HELP)
        f.add_argument("--plots", metavar="DIR", type=out_dir, help=PLOTS_HELP)
        _autopilot_args(f)
        add_handler(f, f"arq_experiments.freeflight:cli_{name}")

    sw = sub.add_parser("sweep", help="collision trials over a grid on Dask, resumable, into a Parquet dataset "
                                      "(docs/sweeps.md)")
    sw.add_argument("spec", metavar="SPEC.toml", type=nonempty, help="the grid: a sweep spec (docs/sweeps.md)")
    sw.add_argument("--out", metavar="DIR", type=out_dir, required=True,
                    help="results folder (Parquet part files; trials already there are not run again)")
    where = sw.add_mutually_exclusive_group()
    where.add_argument("--workers", type=integer(1, WORKERS_MAX),
                       help="local worker processes (default: one per core)")
    where.add_argument("--scheduler", metavar="ADDRESS", type=nonempty,
                       help="a running Dask scheduler instead, e.g. tcp://10.0.0.5:8786 (its workers fly the trials)")
    sw.add_argument("--px4", metavar="DIR", type=nonempty,
                    help="with autopilot = \"px4\" in the spec: the PX4 SITL build folder (bin/px4 + etc/) on every "
                         "worker, in place of the spec's px4_dir (default $ARQ_PX4_DIR)")
    sw.add_argument("--px4-instances", metavar=("FIRST", "LAST"), nargs=2, type=integer(0),
                    help="with autopilot = \"px4\": the PX4 instance indices the trials may take on each machine, "
                         f"in place of the spec's px4_instances (default {PX4_INSTANCES[0]} {PX4_INSTANCES[1]})")
    sw.add_argument("--json", action="store_true", help=JSON_HELP)
    add_handler(sw, "arq_experiments.sweep:cli_sweep")

    sr = sub.add_parser("sweep-report", help="heatmaps and tables of a sweep's results (docs/sweeps.md)")
    sr.add_argument("dir", metavar="DIR", type=nonempty, help="the results folder of arq-sim sweep --out")
    sr.add_argument("--plots", metavar="DIR", type=out_dir, help="write the heatmaps (PNG) and the tables "
                                                                 "(summary.md, summary.csv) into DIR")
    sr.add_argument("--x", default="speed_m_s", metavar="COLUMN", help="grid axis along the heatmaps' x")
    sr.add_argument("--y", default="pitch_deg", metavar="COLUMN", help="grid axis along the heatmaps' y")
    sr.add_argument("--where", action="append", default=None, metavar="COLUMN=VALUE",
                    help="keep only these trials (repeatable), e.g. --where friction=paper --where param_k_l_N_m=5000 (default: all trials)")
    sr.add_argument("--json", action="store_true", help=JSON_HELP)
    add_handler(sr, "arq_experiments.sweep_report:cli_sweep_report")
    add_verbosity(p)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    return run_cli(build_parser(), argv)


if __name__ == "__main__":
    raise SystemExit(main())

"""`arq-sim`: the simulator's commands (contracts in DESIGN.md s.6)."""
from __future__ import annotations

import argparse
from typing import Sequence

from arq_contracts.cli import add_handler, run_cli


def _speeds(text: str) -> list[float]:
    try:
        return [float(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--speeds must be comma-separated numbers, got {text!r}")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="arq-sim", description="ARQ/Quad simulator: validation, experiments, emulated PX4.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    v = sub.add_parser("validate", help="slider experiments of Section V-A (Table III, Fig. 6-7)")
    v.add_argument("--json", action="store_true", help="print one JSON object")
    v.add_argument("--plots", metavar="DIR", help="write Fig. 6/7-like PNGs into DIR")
    v.add_argument("--arms", type=int, choices=[1, 2], default=1, help="cages touching the wall head-on (docs/model.md)")
    add_handler(v, "arq_experiments.validation:cli_validate")

    s = sub.add_parser("impact-sweep", help="peak body acceleration vs wall speed (Fig. 8)")
    s.add_argument("--speeds", type=_speeds, default=[1, 2, 3, 4, 5, 6], help="comma-separated m/s")
    s.add_argument("--json", action="store_true")
    s.add_argument("--plots", metavar="DIR")
    s.add_argument("--arms", type=int, choices=[1, 2], default=1, help="cages touching the wall head-on")
    add_handler(s, "arq_experiments.validation:cli_impact_sweep")

    sv = sub.add_parser("serve", help="emulated PX4 + Nano + physics in real time")
    sv.add_argument("--robot", choices=["arq", "quad"], default="arq")
    sv.add_argument("--mavlink", default="udp://127.0.0.1:14540", help="address the companion listens on")
    sv.add_argument("--gcs", default="udp://127.0.0.1:14550", help="second link for a ground station ('none' to disable)")
    sv.add_argument("--wall-x", type=float, default=2.75, help="wall plane x = WALL_X (NWU, m)")
    sv.add_argument("--hall-link", metavar="PATH", help="symlink to the emulated Nano's pty")
    sv.add_argument("--walls", metavar="FILE", help="TOML file of wall planes (replaces --wall-x; docs/mavlink.md)")
    sv.add_argument("--mavlink-bind", default="udp://127.0.0.1:14580", help="local address of the companion link (port 0: any)")
    sv.add_argument("--gcs-bind", default="udp://127.0.0.1:18570", help="local address of the GCS link (port 0: any)")
    sv.add_argument("--signing-key", metavar="FILE", help="MAVLink 2 signing: 32-byte key file (raw or 64 hex chars)")
    sv.add_argument("--truth-log", metavar="FILE", help="write ground truth (CSV, 100 Hz) to FILE")
    sv.add_argument("--duration", type=float, help="stop after this many seconds (default: until Ctrl-C)")
    sv.add_argument("--seed", type=int, default=0)
    add_handler(sv, "sim_bridge.serve:cli_serve")

    e = sub.add_parser("experiment", help="flight experiments of Section V-B/V-C in lockstep")
    esub = e.add_subparsers(dest="experiment", metavar="EXPERIMENT")
    c = esub.add_parser("collision", help="wall collision trials (Section V-B)")
    c.add_argument("--robot", choices=["arq", "quad"], required=True)
    c.add_argument("--speed", type=float, required=True, help="approach speed, m/s")
    c.add_argument("--angle", type=float, default=0.0, help="contact (pitch) angle, deg")
    c.add_argument("--trials", type=int, default=10)
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--json", action="store_true")
    c.add_argument("--plots", metavar="DIR")
    c.add_argument("--friction", default="coulomb", metavar="coulomb|paper",
                   help="wall friction law: isotropic Coulomb (default) or eq. (14)'s, along world z only")
    c.add_argument("--wall-mu", type=float, metavar="MU", help="wall friction coefficient (default: Table II's 0.8)")
    add_handler(c, "arq_experiments.collision:cli_collision")
    for name, helptext in (("step", "step-setpoint test (Table IV)"), ("circle", "circle tracking (Table IV)")):
        f = esub.add_parser(name, help=helptext)
        f.add_argument("--robot", choices=["arq", "quad"], required=True)
        f.add_argument("--seed", type=int, default=0)
        f.add_argument("--json", action="store_true")
        f.add_argument("--plots", metavar="DIR")
        add_handler(f, f"arq_experiments.freeflight:cli_{name}")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    return run_cli(build_parser(), argv)


if __name__ == "__main__":
    raise SystemExit(main())

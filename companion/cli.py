"""`arq-companion`: the program on the Odroid (contracts in docs/architecture.md s.6)."""
from __future__ import annotations

import argparse
from typing import Sequence

from arq_contracts.cli import CliParser, add_handler, add_verbosity, run_cli
from arq_contracts.cli_checks import integer, nonempty, number, out_dir, out_file, positive

MAVLINK_HELP = ("MAVLink URL: udpin://127.0.0.1:14540 (listen, as PX4 SITL's local client), udpout://HOST:PORT, "
                "serial:/dev/ttyS1:921600, tcp://HOST:PORT")
HALL_HELP = "Hall serial URL: /dev/arq-nano, a pty path, loop://, socket://HOST:PORT"
JSON_HELP = "print one JSON object on stdout and nothing else"


def build_parser() -> argparse.ArgumentParser:
    p = CliParser(prog="arq-companion", description="ARQ companion: Hall sensing, impact recovery, offboard control.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    r = sub.add_parser("run", help="fly a mission over MAVLink with Hall-based impact recovery")
    r.add_argument("--mavlink", required=True, help=MAVLINK_HELP)
    r.add_argument("--hall", required=True, type=nonempty, help=HALL_HELP)
    r.add_argument("--config", metavar="FILE", type=nonempty, help="TOML configuration (default: the ARQ robot's; docs/companion.md)")
    r.add_argument("--mission", choices=["hover", "wall", "step", "circle"], default="hover", help="what to fly")
    r.add_argument("--log", metavar="DIR", type=out_dir, default="logs", help="directory for the .tlog and the CSV")
    r.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    r.add_argument("--mocap", metavar="URL", type=nonempty, default=None,
                   help="motion capture to forward to PX4 as ODOMETRY: udpin://HOST:PORT (the simulator's stream) or "
                        "motioncapture://TYPE/BODY?hostname=... (Vicon, OptiTrack, Qualisys, VRPN; docs/px4.md)")
    add_handler(r, "companion.runtime:cli_run")

    d = sub.add_parser("hall-decode", help="decode a raw capture of the Nano's bytes")
    d.add_argument("file", metavar="FILE", help="raw capture (a regular file of the Nano's serial bytes)")
    d.add_argument("--json", action="store_true", help=JSON_HELP)
    add_handler(d, "companion.hall.decode_cmd:cli_decode")

    m = sub.add_parser("hall-monitor", help="live volts, arm lengths and deflections")
    m.add_argument("--hall", required=True, type=nonempty, help=HALL_HELP)
    m.add_argument("--calibration", metavar="FILE", type=nonempty, help="calibration file (default: physical model)")
    m.add_argument("--duration", type=positive, default=None, help="stop after this many seconds (default: until Ctrl-C)")
    add_handler(m, "companion.hall.tools:cli_monitor")

    c = sub.add_parser("hall-calibrate", help="record samples at known arm lengths and fit volts <-> length")
    c.add_argument("--hall", required=True, type=nonempty, help=HALL_HELP)
    c.add_argument("--lengths", required=True, help="comma-separated known arm lengths in m, e.g. 0.19,0.17,0.15")
    c.add_argument("--samples", type=integer(10, 1_000_000), default=500, help="frames averaged per length")
    c.add_argument("--out", required=True, metavar="FILE", type=out_file, help="calibration file to write")
    c.add_argument("--yes", action="store_true", help="do not wait for Enter between lengths")
    add_handler(c, "companion.hall.tools:cli_calibrate")

    k = sub.add_parser("link-check", help="check the MAVLink link: heartbeat, mode, streams")
    k.add_argument("--mavlink", required=True, help=MAVLINK_HELP)
    k.add_argument("--timeout", type=number(0.0, 3600.0, lo_open=True, unit="s"), default=5.0,
                   help="seconds to wait for the autopilot's heartbeat")
    k.add_argument("--json", action="store_true", help=JSON_HELP)
    add_handler(k, "companion.mavlink.link:cli_link_check")
    add_verbosity(p)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    return run_cli(build_parser(), argv)


if __name__ == "__main__":
    raise SystemExit(main())

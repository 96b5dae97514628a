"""`arq-companion`: the program on the Odroid (contracts in DESIGN.md s.6)."""
from __future__ import annotations

import argparse
from typing import Sequence

from arq_contracts.cli import add_handler, run_cli


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="arq-companion", description="ARQ companion: Hall sensing, impact recovery, offboard control.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    r = sub.add_parser("run", help="fly a mission over MAVLink with Hall-based impact recovery")
    r.add_argument("--mavlink", required=True, help="MAVLink URL: udpin://0.0.0.0:14540, udpout://host:port, serial:/dev/ttyS1:921600, tcp://host:port")
    r.add_argument("--hall", required=True, help="Hall serial URL: /dev/arq-nano, a pty path, loop://, socket://host:port")
    r.add_argument("--config", metavar="FILE", help="TOML configuration")
    r.add_argument("--mission", choices=["hover", "wall", "step", "circle"], default="hover")
    r.add_argument("--log", metavar="DIR", default="logs", help="directory for the .tlog and the CSV")
    r.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    add_handler(r, "companion.runtime:cli_run")

    d = sub.add_parser("hall-decode", help="decode a raw capture of the Nano's bytes")
    d.add_argument("file")
    d.add_argument("--json", action="store_true")
    add_handler(d, "companion.hall.decode_cmd:cli_decode")

    m = sub.add_parser("hall-monitor", help="live volts, arm lengths and deflections")
    m.add_argument("--hall", required=True, help="Hall serial URL")
    m.add_argument("--calibration", metavar="FILE", help="calibration file (default: physical model)")
    m.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    add_handler(m, "companion.hall.tools:cli_monitor")

    c = sub.add_parser("hall-calibrate", help="record samples at known arm lengths and fit volts <-> length")
    c.add_argument("--hall", required=True, help="Hall serial URL")
    c.add_argument("--lengths", required=True, help="comma-separated known arm lengths in m, e.g. 0.19,0.17,0.15")
    c.add_argument("--samples", type=int, default=500, help="frames averaged per length")
    c.add_argument("--out", required=True, metavar="FILE", help="calibration file to write")
    c.add_argument("--yes", action="store_true", help="do not wait for Enter between lengths")
    add_handler(c, "companion.hall.tools:cli_calibrate")

    k = sub.add_parser("link-check", help="check the MAVLink link: heartbeat, mode, streams")
    k.add_argument("--mavlink", required=True)
    k.add_argument("--timeout", type=float, default=5.0)
    k.add_argument("--json", action="store_true")
    add_handler(k, "companion.mavlink.link:cli_link_check")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    return run_cli(build_parser(), argv)


if __name__ == "__main__":
    raise SystemExit(main())

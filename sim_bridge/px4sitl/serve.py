"""`arq-sim serve --autopilot px4`: our physics and Nano in real time, real PX4 SITL as the autopilot.

PX4 owns the MAVLink side exactly as PX4 SITL does (the companion listens on 14540+i, a ground
station on 14550); we own the clock: the World is paced to wall time by sim_bridge.serve.Server,
and each 4 ms control tick is one lockstep exchange with PX4. Options of the emulated serve that
cannot hold with real PX4 are refused in one line.
"""
from __future__ import annotations

import argparse
import math
import signal

from arq_contracts.errors import UserError

from .locate import locate_px4
from .session import Px4Sitl, Px4SitlConfig, run_dir_for

#: serve options PX4 decides itself: (attribute, emulated default, why)
_PX4_OWNED = (
    ("mavlink", "udp://127.0.0.1:14540", "PX4 sends to udp 14540+i itself"),
    ("mavlink_bind", "udp://127.0.0.1:14580", "PX4 binds udp 14580+i itself"),
    ("gcs", "udp://127.0.0.1:14550", "PX4's GCS link always sends to 14550"),
    ("gcs_bind", "udp://127.0.0.1:18570", "PX4 binds udp 18570+i itself"),
)


def refuse_unsupported(args: argparse.Namespace) -> None:
    """UserError for an option that cannot work with real PX4."""
    for attr, default, why in _PX4_OWNED:
        v = getattr(args, attr, default)
        if v is not None and v != default:
            raise UserError(f"--{attr.replace('_', '-')} cannot be used with --autopilot px4 ({why})")
    if getattr(args, "signing_key", None):
        raise UserError("--signing-key cannot be used with --autopilot px4 (set PX4's MAV_SIGN_CFG instead)")
    from ..geo import DEFAULT_ORIGIN

    if getattr(args, "origin", None) not in (None, DEFAULT_ORIGIN):
        raise UserError("--origin cannot be used with --autopilot px4 (the bridge's site, hil_codec.Site, is PX4's origin)")
    if getattr(args, "gnss", "on") != "on":
        raise UserError("--gnss cannot be used with --autopilot px4 (PX4's GNSS is the bridge's HIL_GPS switch)")


def build_px4_session(args: argparse.Namespace) -> Px4Sitl:
    from ..world_option import resolve_world

    refuse_unsupported(args)
    build = locate_px4(getattr(args, "px4", None))
    walls = resolve_world(getattr(args, "world", None), args.walls, args.wall_x)
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise UserError(f"--duration must be a number > 0, got {args.duration!r}")
    # real time has CPU to spare: hand Hall frames to the pty every 2 ms even while the arms are still
    cfg = Px4SitlConfig(robot=args.robot, walls=tuple(walls), seed=args.seed, hall_idle_s=0.002)
    return Px4Sitl(build, cfg, run_dir_for(getattr(args, "px4_log", None), "px4"))


def mocap_out_address(url: str | None) -> tuple[str, int] | None:
    """`--mocap-out udp://HOST:PORT` -> (host, port); None when not given."""
    import re

    if url is None:
        return None
    m = re.fullmatch(r"udp://([^:/]+):(\d+)", url)
    if not m or not 1 <= int(m.group(2)) <= 65535:
        raise UserError(f"--mocap-out: expected udp://HOST:PORT (port 1-65535), got {url!r}")
    return m.group(1), int(m.group(2))


def cli_serve_px4(args: argparse.Namespace) -> int:
    from ..serve import Server
    from .mocap import MocapUdpPublisher

    mocap_addr = mocap_out_address(getattr(args, "mocap_out", None))
    sitl = build_px4_session(args)
    if args.hall_link and args.robot == "arq":
        import os

        parent = os.path.dirname(os.path.abspath(args.hall_link))
        if not os.path.isdir(parent):
            raise UserError(f"--hall-link {args.hall_link!r}: directory {parent!r} does not exist")
        if os.path.exists(args.hall_link) and not os.path.islink(args.hall_link):
            raise UserError(f"--hall-link {args.hall_link!r} exists and is not a symlink")
    hall_port = server = publisher = None
    sitl.start()
    try:
        w = sitl.world
        if mocap_addr is not None:  # PX4 booted on the direct feed; from now on the companion forwards it
            publisher = MocapUdpPublisher(mocap_addr)
            sitl.bridge.mocap_sink = publisher.send
        if w.hall is not None:
            from ..hall_emulator import PtyHallPort

            try:
                hall_port = PtyHallPort(link_path=args.hall_link)
            except (OSError, FileExistsError) as exc:
                raise UserError(f"--hall-link {args.hall_link!r}: {exc}")
        server = Server(w, {}, hall_port, args.truth_log)
        i = sitl.instance
        lines = [f"arq-sim serve: robot {args.robot}, autopilot px4 (instance {i}, ready after {sitl.boot_s:.1f} s), "
                 f"physics {w.cfg.physics_hz} Hz, lockstep {1.0 / sitl.cfg.bridge.step_s:g} Hz, walls: "
                 + ", ".join(x.describe() for x in w.walls),
                 f"  MAVLink companion: PX4 sends to udp://127.0.0.1:{sitl.offboard_port} "
                 f"(the companion listens: udpin://127.0.0.1:{sitl.offboard_port}), GCS: udp://127.0.0.1:14550",
                 f"  PX4 run folder (console px4.log, ULog files): {sitl.run_dir}"]
        if hall_port is not None:
            lines.append(f"  Hall (emulated Nano) pty: {hall_port.path}" + (f" (link {args.hall_link})" if args.hall_link else ""))
        else:
            lines.append("  Hall: none (the rigid robot has no Hall sensors)" + (" - --hall-link ignored" if args.hall_link else ""))
        if args.truth_log:
            lines.append(f"  ground truth log: {args.truth_log}")
        lines.append(f"  motion capture: UDP stream to udp://{mocap_addr[0]}:{mocap_addr[1]} (the companion: --mocap "
                     f"udpin://{mocap_addr[0]}:{mocap_addr[1]}) " if mocap_addr else "  motion capture: straight to PX4 (ODOMETRY on the simulator link)")
        print("\n".join(lines), flush=True)

        def _term(signum, frame):
            server.stop()

        signal.signal(signal.SIGTERM, _term)
        try:
            server.run(args.duration)
        except KeyboardInterrupt:
            pass
    finally:
        if server is not None:
            server.close()
        elif hall_port is not None:
            hall_port.close()
        if publisher is not None:
            publisher.close()
        sitl.stop()
    st = sitl.bridge.stats
    print(f"arq-sim serve: stopped at t={sitl.world.t_s:.3f} s, {server.stats.summary()}; PX4 answered "
          f"{st.answers}/{st.steps} steps; ULog: {', '.join(str(p) for p in sitl.process.ulogs) or 'none'}", flush=True)
    return 0

"""`make demo`: the emulated robot and the companion as two processes, flying into a wall and back.

    python -m arq_experiments.demo --out DIR [--robot arq|quad] [--mission wall|hover|step|circle] [--speed 2.0]

1. starts `arq-sim serve --robot arq` (emulated PX4 on UDP like PX4 SITL, the emulated Nano on a
   pseudo-terminal symlinked to DIR/nano, ground truth logged to DIR/truth.csv);
2. starts `arq-companion run --mission wall` with a MAVLink URL and a serial path -- nothing else
   connects the two processes;
3. the companion takes off, flies at the wall (x = 2.75 m, unknown to it) at 2 m/s, detects the
   impact from the Hall sensors, recovers to the eq. (17) setpoint, hovers, lands and exits;
4. prints the companion's JSON summary and writes DIR/demo.png: ground truth from DIR/truth.csv and
   the companion's signals.csv (its estimate, reference, arm compressions, detections) on one time
   base, the simulation's, through signals.csv's t_autopilot_s (docs/companion.md, "Logs").
Exit status: 0 when the mission completed.
"""
from __future__ import annotations

import argparse
import csv
import errno
import json
import math
import random
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from collections.abc import Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from matplotlib.figure import Figure

SERVE_START_TIMEOUT_S = 120.0  # first run compiles the dynamics kernels (numba)


#: Ports handed out by free_udp_port: below Linux's default ephemeral range (32768-60999), so another
#: process's bind(0) or outgoing socket is never given one of them between our check and our bind.
_PORT_LO, _PORT_HI = 20000, 32000


def free_udp_port(rng: random.Random | None = None) -> int:
    """A loopback UDP port that is free now, for a process we start to bind.

    bind(0)-and-release (the old way) races: the kernel may hand the same ephemeral port to anyone
    before our child binds it. Ports here come from outside the ephemeral range, spread by a random
    draw so concurrent test runs rarely try the same one, and are checked by binding; a port found
    in use is skipped (EADDRINUSE: try the next draw).
    """
    rng = rng or random.Random()
    for _ in range(200):
        port = rng.randrange(_PORT_LO, _PORT_HI)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError as exc:
                if exc.errno == errno.EADDRINUSE:
                    continue
                raise
            return port
    raise RuntimeError(f"no free UDP port in {_PORT_LO}..{_PORT_HI} after 200 tries")


def demo_config(path: Path, robot: str, speed: float) -> Path:
    """The companion's TOML for the demo: robot, and where the offline plan expects the wall (centre x)."""
    from sim_bridge.dynamics import ARQ, QUAD

    p = ARQ if robot == "arq" else QUAD
    plan_x = 2.75 - (p.arm_length_m / math.sqrt(2) + p.cage_radius_m)
    path.write_text(
        "# arq-companion configuration for the demo (docs/companion.md lists every key)\n"
        f"[vehicle]\nrobot = \"{robot}\"\n\n"
        f"[mission]\nwall_speed_m_s = {speed}\nwall_plan_x_m = {plan_x:.3f}\nhover_s = 3.0\n")
    return path


def start_serve(out: Path, robot: str, port: int, duration_s: float,
                extra_args: tuple[str, ...] = ()) -> tuple[subprocess.Popen, Path]:
    """Start `arq-sim serve` sending to 127.0.0.1:port (plus `extra_args`); wait for its banner.

    Returns the process and the Nano's pty symlink OUT/nano; output goes to OUT/serve.log.
    """
    link = out / "nano"
    if link.is_symlink() or link.exists():
        link.unlink()
    cmd = [sys.executable, "-m", "arq_experiments.cli", "serve", "--robot", robot,
           "--mavlink", f"udp://127.0.0.1:{port}", "--mavlink-bind", "udp://127.0.0.1:0", "--gcs", "none",
           "--hall-link", str(link), "--truth-log", str(out / "truth.csv"), "--duration", f"{duration_s:g}",
           *extra_args]
    log = open(out / "serve.log", "w")
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    deadline = time.monotonic() + SERVE_START_TIMEOUT_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"arq-sim serve exited early (status {proc.returncode}); see {out / 'serve.log'}")
        # ready once it has printed its banner: that comes after the pty and the kernel warm-up
        banner = (out / "serve.log").read_text(errors="replace")
        if "arq-sim serve: robot" in banner and (robot == "quad" or link.exists()):
            return proc, link
        time.sleep(0.1)
    stop(proc)
    raise RuntimeError(f"arq-sim serve did not start within {SERVE_START_TIMEOUT_S:g} s; see {out / 'serve.log'}")


def stop(proc: subprocess.Popen, timeout_s: float = 10.0) -> int | None:
    """SIGINT the process (its own session), then SIGKILL if it does not exit."""
    if proc.poll() is None:
        try:
            proc.send_signal(signal.SIGINT)
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
    return proc.returncode


def companion_cmd(port: int, hall: Path, config: Path, mission: str, log_dir: Path) -> list[str]:
    return [sys.executable, "-m", "companion.cli", "run", "--mavlink", f"udpin://127.0.0.1:{port}",
            "--hall", str(hall), "--config", str(config), "--mission", mission, "--log", str(log_dir), "--json"]


def run_demo(out_dir: str | Path, robot: str = "arq", mission: str = "wall", speed: float = 2.0,
             timeout_s: float = 120.0) -> tuple[int, dict | None, Path]:
    """Run both processes; returns (companion exit status, its JSON summary or None, out dir)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    port = free_udp_port()
    cfg = demo_config(out / "companion.toml", robot, speed)
    serve, hall = start_serve(out, robot, port, timeout_s + 30)
    try:
        hall_url = str(hall) if robot == "arq" else "loop://"
        with open(out / "companion.log", "w") as err:
            comp = subprocess.run(companion_cmd(port, Path(hall_url), cfg, mission, out / "logs"),
                                  stdout=subprocess.PIPE, stderr=err, text=True, timeout=timeout_s)
        summary = json.loads(comp.stdout) if comp.stdout.strip() else None
        return comp.returncode, summary, out
    finally:
        stop(serve)


def _read_csv(path: Path) -> dict[str, list[float]]:
    cols: dict[str, list[float]] = {}
    with open(path, newline="") as fh:
        r = csv.DictReader(fh)
        for row in r:
            for k, v in row.items():
                try:
                    cols.setdefault(k, []).append(float(v))
                except (TypeError, ValueError):
                    cols.setdefault(k, []).append(float("nan"))
    return cols


def _signals_csv(summary: dict) -> Path | None:
    d = summary.get("log_dir")
    p = Path(d) / "signals.csv" if d else None
    return p if p is not None and p.is_file() else None


def plot_demo(out: Path, summary: dict, robot: str = "arq", speed: float = 2.0, angle_deg: float = 0.0) -> Path:
    """demo_figure written to OUT/demo.png; returns the path."""
    fig = demo_figure(out, summary, robot, speed, angle_deg)  # selects the Agg backend first
    import matplotlib.pyplot as plt

    path = out / "demo.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def demo_figure(out: Path, summary: dict, robot: str = "arq", speed: float = 2.0, angle_deg: float = 0.0) -> Figure:
    """The demo on simulation time, as a matplotlib Figure: truth (OUT/truth.csv), the companion's
    estimate, reference, arm compressions and detections (its signals.csv in summary["log_dir"], put
    on the autopilot's clock through t_autopilot_s), the estimated impact direction against the wall's
    normal."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from arq_experiments import figures as F
    from companion.logs import companion_to_autopilot_s
    from sim_bridge.dynamics import ARQ, QUAD
    from sim_bridge.world import default_walls

    truth = {k: np.asarray(v) for k, v in _read_csv(out / "truth.csv").items()}
    t = truth["t_s"]
    pitch = F.pitch_from_q(truth["q_nwu_flu_w"], truth["q_nwu_flu_x"], truth["q_nwu_flu_y"], truth["q_nwu_flu_z"])
    sig_path = _signals_csv(summary)
    sig = {k: np.asarray(v) for k, v in _read_csv(sig_path).items()} if sig_path is not None else None
    params = ARQ if robot == "arq" else QUAD
    wall = next(w for w in default_walls() if not w.floor)
    t_hit = _truth_time_of_impact(t, truth) if summary.get("impacts") else None

    fig = plt.figure(figsize=(15, 10), layout="constrained")
    gs = fig.add_gridspec(4, 2, width_ratios=(1.5, 1.0))
    ax = [fig.add_subplot(gs[0, 0])]
    ax += [fig.add_subplot(gs[k, 0], sharex=ax[0]) for k in (1, 2, 3)]
    truth_y = (truth["x_nwu_m"], truth["vx_nwu_m_s"], pitch, truth["z_nwu_m"])
    labels = ("p_x [m] (NWU)", "v_x [m/s] (NWU)", "pitch [deg] (+ nose down)", "height z [m] (NWU)")
    dets: list = []
    if sig is not None:
        t_ap = sig["t_autopilot_s"]  # the estimate: on the autopilot's clock as it is
        t_c = companion_to_autopilot_s(sig["t_s"], sig["t_s"], t_ap)  # the companion's own samples
        q = [sig[f"q_des_nwu_flu_{c}"] for c in "wxyz"]
        est = (sig["x_nwu_m"], sig["vx_nwu_m_s"], sig["pitch_deg"], sig["z_nwu_m"])
        ref = (sig["ref_x_nwu_m"], sig["ref_vx_nwu_m_s"], F.pitch_from_q(*q), sig["ref_z_nwu_m"])
        used = "imu" if robot == "quad" else "hall"
        for src, col in ((F.HALL, "hall"), (F.IMU, "imu")):
            tt = sig[f"{col}_impact_t_s"]
            dirs = np.column_stack([sig[f"{col}_impact_dir_{c}_nwu"] for c in "xyz"])
            dets += F.detections_from(src, companion_to_autopilot_s(tt, sig["t_s"], t_ap), dirs, used)
    for k, a in enumerate(ax):
        if sig is not None:
            a.plot(t_c, ref[k], label=F.ATTITUDE_SP if k == 2 else F.REFERENCE, **F.REFERENCE_STYLE)
        a.plot(t, truth_y[k], label=F.TRUTH, **F.TRUTH_STYLE)
        if sig is not None:
            a.plot(t_ap, est[k], label=F.ESTIMATE, **F.ESTIMATE_STYLE)
        F.mark_events(a, dets, t_hit, legend_labels=k == 0, contact_label=CONTACT_DEMO, latency=False)
        a.set_ylabel(labels[k])
        a.grid(alpha=0.3)
    ax[0].axhline(wall.offset_m, color="r", lw=0.8, label=f"{F.WALL} x = {wall.offset_m:g} m")
    ax[0].legend(loc="upper left", fontsize=7)
    ax[-1].set_xlabel("simulation time [s] (= the emulated PX4's time_boot_ms)")
    ax[0].set_title("state: truth, companion's estimate and reference")

    arm = fig.add_subplot(gs[0:2, 1])
    centre = t_hit if t_hit is not None else float(t[np.argmax(truth["x_nwu_m"])])
    zoom = (centre - 0.05, centre + 0.25)
    rigid = not params.compliant or sig is None
    lengths = np.column_stack([truth[f"l{j}_m"] for j in (1, 2, 3, 4)])
    defl = np.column_stack([sig[f"defl{j}_m"] for j in (1, 2, 3, 4)]) if sig is not None else None
    F.arm_panel(arm, t, params.arm_length_m - lengths, t_c if sig is not None else t, defl, zoom, rigid)
    F.mark_events(arm, dets, t_hit, t_range_s=zoom, legend_labels=False, latency=False)
    # the companion's own samples are placed through its clock: in real time they include the
    # simulator's lag behind the wall clock (serve.log reports it) and the transport
    arm.set_xlabel("simulation time [s] (truth: 100 Hz log; measured: as received)")
    arm.grid(alpha=0.3)
    if not rigid:
        arm.legend(loc="upper right", fontsize=7, ncol=2)
    sub = gs[2:4, 1].subgridspec(1, 2)
    top, side = fig.add_subplot(sub[0, 0]), fig.add_subplot(sub[0, 1])
    window = (centre - 0.1, centre + 0.5)
    F.direction_panels(top, side, wall.normal_nwu, F.first_per_source(dets, *window))

    done = "completed" if summary.get("completed") else "NOT completed"
    n = len(summary.get("impacts", []))
    fig.suptitle(f"demo: {robot.upper()}, {summary.get('mission')} mission at {speed:g} m/s, contact angle "
                 f"{angle_deg:g} deg; arq-sim serve and arq-companion as two processes (MAVLink over UDP, "
                 f"Hall over a pty)\nmission {done}; {n} impact{'s' if n != 1 else ''} acted on", fontsize=11)
    return fig


CONTACT_DEMO = "wall contact (truth: largest deceleration, 10 ms log)"


def _truth_time_of_impact(t, truth) -> float:
    """Ground-truth time of the largest x deceleration (the wall contact), the row before it."""
    import numpy as np

    vx = truth["vx_nwu_m_s"]
    if len(vx) < 3:
        return float("nan")
    return float(t[int(np.argmin(np.diff(vx)))])


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m arq_experiments.demo", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/demo", help="directory for logs, truth and the plot")
    ap.add_argument("--robot", choices=["arq", "quad"], default="arq")
    ap.add_argument("--mission", choices=["wall", "hover", "step", "circle"], default="wall")
    ap.add_argument("--speed", type=float, default=2.0, help="wall approach speed, m/s")
    ap.add_argument("--timeout", type=float, default=120.0, help="give up after this many seconds")
    args = ap.parse_args(argv)
    if not 0.3 <= args.speed <= 3.5:
        print("demo: error: --speed must be in [0.3, 3.5] m/s", file=sys.stderr)
        return 2
    print(f"demo: starting arq-sim serve --robot {args.robot} and arq-companion run --mission {args.mission} "
          f"(two processes, MAVLink over UDP + the emulated Nano's pty); output in {args.out}", flush=True)
    try:
        code, summary, out = run_demo(args.out, args.robot, args.mission, args.speed, args.timeout)
    except (RuntimeError, subprocess.TimeoutExpired) as exc:
        print(f"demo: error: {exc}", file=sys.stderr)
        return 1
    if summary is None:
        print(f"demo: the companion printed no summary (exit {code}); see {Path(args.out) / 'companion.log'}",
              file=sys.stderr)
        return 1
    print(json.dumps(summary, indent=2))
    try:
        print(f"demo: plot written to {plot_demo(out, summary, args.robot, args.speed)}")
    except (OSError, KeyError, ValueError) as exc:
        print(f"demo: could not plot ({exc})", file=sys.stderr)
    print(f"demo: companion exit status {code}; logs: {summary.get('log_dir')}, companion stderr: "
          f"{out / 'companion.log'}, simulator: {out / 'serve.log'}")
    return 0 if code == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())

"""Run MAVSDK-Python's own examples, unmodified, against `arq-sim serve` or the real PX4 SITL (SIH).

The examples live outside the repository, unmodified with their licence (../shared/mavsdk-examples,
or $ARQ_MAVSDK_EXAMPLES). They are written for mavsdk 3.x (gRPC, `System()`, its own mavsdk_server),
so they run with the python of .venv-mavsdk3 (tests/extra_venvs.py), never the project's venv (4.x).

They connect to fixed addresses (`udpin://0.0.0.0:14540`, where PX4 SITL's API link sends), so each run
gets a private network namespace (`unshare -n`, as root: its own loopback, and mavsdk_server's gRPC
port 50051 is private too) and runs in parallel with the others; for PX4 also a private /tmp (PX4 keeps
per-instance lock files there). Without root the runs are serialized on the machine's own ports.

One run: start the autopilot (`arq-sim serve --world empty --mavlink udp://127.0.0.1:14540`, or
`run_px4.sh sih 0`), run the example from its own folder (mission_import reads its .plan from there)
with a timeout, then stop the autopilot. Verdict:
- pass: exit 0, its last step printed (`Example.done`), no failure printed ("... failed", a traceback);
- fail: a failure printed (even if it hangs afterwards), or any other end;
- hang: still running at the timeout, no failure printed (for the examples that never exit by
  design, `runs` if it reached its last step).

Usage: python tests/examples/mavsdk_examples.py [--autopilot serve|px4] [--jobs N] [--all] [--json] [NAME ...]
(`make examples` runs the flight examples and prints the table.)
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from enum import Enum
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
EXAMPLES_DIR = Path(os.environ.get("ARQ_MAVSDK_EXAMPLES", REPO.parent / "shared" / "mavsdk-examples"))
PX4_DIR = Path(os.environ.get("ARQ_PX4_DIR", REPO.parent / "shared" / "px4-sitl"))
#: where the examples listen (PX4 SITL instance 0's API link sends here) and serve's own port
EXAMPLE_PORT = 14540
SERVE_BIND_PORT = 14580
SERVE_START_TIMEOUT_S = 180.0  # serve prints its banner after the JIT warm-up (slow on a cold numba cache)
_FAILURE_MARKERS = ("mode failed", "Traceback (most recent call last)")
_SERIAL = threading.Lock()  # without a network namespace, one run at a time on the machine's ports


class Autopilot(str, Enum):
    SERVE = "serve"
    PX4 = "px4"


class Status(str, Enum):
    PASS = "pass"
    FAIL = "fail"
    HANG = "hang"
    RUNS = "runs"  # never exits by design; reached its last step without a failure


@dataclass(frozen=True)
class Example:
    name: str
    path: str  # relative to EXAMPLES_DIR
    done: str  # what it prints once it has done its job
    timeout_s: float
    exits: bool = True  # False: loops forever by design (goto, manual_control), judged at the timeout
    flight: bool = True  # flies the vehicle (the `make examples` set); False: --all only
    px4: Status | None = None  # its verdict against the real PX4 SITL SIH, measured (None: pass)


#: The flight examples that need no camera, gimbal, RC hardware or follow-me target, then (--all) the
#: ones that fly nothing and end on their own. Left out: camera*, gimbal, follow_me_example, rtk_base_ublox
#: and rtcm (a GNSS base station), ftp_* (a serial port), gripper, winch, transponder (payload hardware),
#: px4_ev_automation* (an external-vision setup driven from the keyboard), the telemetry streamers and
#: mavlink_direct_* (they never end and check nothing), shell and logfile_download (interactive / PX4's SD
#: card), upload_params (needs a connection and a parameter file on its command line).
#: `px4`: the verdict against PX4 SITL SIH (../shared/px4-sitl, `--autopilot px4`): do_orbit gets an
#: unknown ack for MAV_CMD_DO_ORBIT, failure_injection a timeout (no failure injection in that build),
#: calibration COMMAND_DENIED.
EXAMPLES: dict[str, Example] = {e.name: e for e in (
    Example("takeoff_and_land", "takeoff_and_land.py", "-- Landing", 90),
    Example("telemetry_takeoff_and_land", "telemetry_takeoff_and_land.py", "-- Landing", 120),
    Example("offboard_attitude", "offboard_attitude.py", "-- Stopping offboard", 120),
    Example("offboard_position_ned", "offboard_position_ned.py", "-- Stopping offboard", 150),
    Example("offboard_position_velocity_ned", "offboard_position_velocity_ned.py", "-- Stopping offboard", 150),
    Example("offboard_velocity_body", "offboard_velocity_body.py", "-- Stopping offboard", 180),
    Example("offboard_velocity_ned", "offboard_velocity_ned.py", "-- Stopping offboard", 150),
    Example("offboard_from_csv", "offboard_from_csv/offboard_from_csv.py", "-- Disarming", 240),
    Example("mission", "mission.py", "-- Starting mission", 300),
    Example("mission_raw", "mission_raw.py", "-- Done", 90),
    Example("mission_import", "mission_import.py", "Mission uploaded", 90),
    Example("goto", "goto.py", "Staying connected, press Ctrl-C to exit", 120, exits=False, px4=Status.RUNS),
    Example("do_orbit", "do_orbit.py", "--- Landing", 180, px4=Status.FAIL),
    Example("manual_control", "manual_control.py", "-- Starting manual control", 90, exits=False, px4=Status.RUNS),
    Example("failure_injection", "failure_injection.py", "-- Disabling failure injection", 150, px4=Status.FAIL),
    Example("geofence", "geofence.py", "Geofence uploaded!", 90),
    Example("all_params", "all_params.py", "", 60, flight=False),
    Example("firmware_version", "firmware_version.py", "", 60, flight=False),
    Example("calibration", "calibration.py", "-- Board level calibration finished", 120, flight=False, px4=Status.FAIL),
    Example("tune", "tune.py", "Tune played", 60, flight=False),
    Example("send_status_message", "send_status_message.py", "", 60, flight=False),
)}


@dataclass
class Result:
    name: str
    autopilot: str
    status: Status
    seconds: float
    returncode: int | None
    last_line: str  # the example's last printed line: what it was doing when it ended or hung
    max_height_m: float | None  # serve only: the highest point of the ground truth
    log: str  # the example's full output (stdout + stderr), and the autopilot's, in one file

    def to_json(self) -> dict:
        d = asdict(self)
        d["status"] = self.status.value
        return d


def examples_available() -> str | None:
    """None if the examples can run here, else why not (the tests skip with it)."""
    if not (EXAMPLES_DIR / "takeoff_and_land.py").is_file():
        return f"MAVSDK-Python's examples not found in {EXAMPLES_DIR} (set ARQ_MAVSDK_EXAMPLES)"
    return None


def px4_available() -> str | None:
    if not (PX4_DIR / "run_px4.sh").is_file():
        return f"no PX4 SITL build in {PX4_DIR} (set ARQ_PX4_DIR)"
    if not _can_unshare():
        return "PX4 runs need a private network namespace and /tmp (root and unshare)"
    return None


def _can_unshare() -> bool:
    return os.geteuid() == 0 and shutil.which("unshare") is not None and shutil.which("ip") is not None


def judge(example: Example, returncode: int | None, output: str) -> Status:
    """The verdict from the exit status (None: killed at the timeout) and what the example printed."""
    if any(m in output for m in _FAILURE_MARKERS):
        return Status.FAIL  # also when it hangs afterwards (mavsdk_server outlives an uncaught error)
    reached = example.done in output
    if returncode is None:
        return Status.RUNS if (not example.exits and reached) else Status.HANG
    return Status.PASS if (returncode == 0 and reached and example.exits) else Status.FAIL


#: lines that say nothing about the example: mavsdk_server's own log, logging, interpreter shutdown noise
_NOISE = re.compile(r"\(\w+\.cpp:\d+\)$|^INFO:|^Exception ignored|sys\.meta_path is None")
_ERROR = re.compile(r"^[\w.]+(Error|Exception)\b")


def _last_line(text: str) -> str:
    """The error it died of, else the last thing it printed (what it was doing when it ended or hung)."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not _NOISE.search(ln.strip())]
    errors = [ln for ln in lines if _ERROR.match(ln)]
    return (errors or lines or [""])[-1][:160]


def _max_height_m(truth_csv: Path) -> float | None:
    try:
        with open(truth_csv, newline="") as fh:
            return max((float(r["z_nwu_m"]) for r in csv.DictReader(fh)), default=None)
    except (OSError, KeyError, ValueError):
        return None


def _stop(proc: subprocess.Popen, timeout_s: float = 10.0) -> None:
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=timeout_s)
    except (ProcessLookupError, subprocess.TimeoutExpired):
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()


def _wait(proc: subprocess.Popen, log: Path, timeout_s: float, grace_s: float = 5.0) -> int | None:
    """Its exit status, or None at the timeout; a printed failure ends the wait `grace_s` later (an
    uncaught error in a mavsdk 3.x script can leave it hanging on its mavsdk_server)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            return proc.wait(timeout=0.5)
        except subprocess.TimeoutExpired:
            pass
        if any(m in log.read_text(errors="replace") for m in _FAILURE_MARKERS):
            deadline = min(deadline, time.monotonic() + grace_s)
    return proc.poll()


def _start_serve(work: Path, robot: str, duration_s: float) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "arq_experiments.cli", "serve", "--robot", robot, "--world", "empty",
           "--mavlink", f"udp://127.0.0.1:{EXAMPLE_PORT}", "--mavlink-bind", f"udp://127.0.0.1:{SERVE_BIND_PORT}",
           "--gcs", "none", "--truth-log", str(work / "truth.csv"), "--duration", f"{duration_s:g}"]
    log = open(work / "autopilot.log", "w")
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    deadline = time.monotonic() + SERVE_START_TIMEOUT_S
    while "arq-sim serve: robot" not in (work / "autopilot.log").read_text(errors="replace"):
        if proc.poll() is not None or time.monotonic() > deadline:
            _stop(proc)
            raise RuntimeError(f"arq-sim serve did not start: {(work / 'autopilot.log').read_text()[-1000:]}")
        time.sleep(0.1)
    return proc


def _start_px4(work: Path) -> subprocess.Popen:
    # the examples wait for the connection and for PX4's health themselves: no need to wait for its boot
    env = dict(os.environ, PX4_WORKDIR=str(work / "px4-rootfs"))
    log = open(work / "autopilot.log", "w")
    return subprocess.Popen([str(PX4_DIR / "run_px4.sh"), "sih", "0"], cwd=work, env=env, stdout=log,
                            stderr=subprocess.STDOUT, start_new_session=True)


def run_here(example: Example, autopilot: Autopilot, python: Path, work: Path, robot: str = "arq",
             timeout_s: float | None = None) -> Result:
    """One run in the current network namespace: autopilot up, example with a timeout, autopilot down."""
    timeout_s = example.timeout_s if timeout_s is None else timeout_s
    t0 = time.monotonic()
    ap = _start_serve(work, robot, timeout_s + 60) if autopilot is Autopilot.SERVE else _start_px4(work)
    script = EXAMPLES_DIR / example.path
    try:
        with open(work / "example.log", "w") as out:
            proc = subprocess.Popen([str(python), "-u", str(script)], cwd=script.parent, stdout=out,
                                    stderr=subprocess.STDOUT, start_new_session=True)
            rc = _wait(proc, work / "example.log", timeout_s)
            _stop(proc)
    finally:
        _stop(ap)
    output = (work / "example.log").read_text(errors="replace")
    return Result(example.name, autopilot.value, judge(example, rc, output), round(time.monotonic() - t0, 1), rc,
                  _last_line(output), _max_height_m(work / "truth.csv") if autopilot is Autopilot.SERVE else None,
                  str(work / "run.log"))


def _inner(argv: list[str]) -> int:
    """Entry point inside the private namespace(s): bring up loopback (and /tmp), run, write the result."""
    p = argparse.ArgumentParser()
    p.add_argument("--inner", required=True)
    p.add_argument("--autopilot", required=True)
    p.add_argument("--python", required=True)
    p.add_argument("--work", required=True)
    p.add_argument("--robot", default="arq")
    p.add_argument("--timeout", type=float)
    a = p.parse_args(argv)
    subprocess.run(["ip", "link", "set", "lo", "up"], check=True)
    if a.autopilot == Autopilot.PX4.value:
        subprocess.run(["mount", "-t", "tmpfs", "tmpfs", "/tmp"], check=True)
    res = run_here(EXAMPLES[a.inner], Autopilot(a.autopilot), Path(a.python), Path(a.work), a.robot, a.timeout)
    (Path(a.work) / "result.json").write_text(json.dumps(res.to_json()))
    return 0


def run_example(name: str, autopilot: Autopilot = Autopilot.SERVE, python: Path | None = None,
                out_dir: Path | None = None, robot: str = "arq", timeout_s: float | None = None) -> Result:
    """Run example `name` against `autopilot` in its own network namespace (serialized without root)."""
    from extra_venvs import venv_python, ensure_mavsdk3_venv

    example = EXAMPLES[name]
    python = python or venv_python(ensure_mavsdk3_venv())
    out_dir = Path(out_dir or tempfile.mkdtemp(prefix="mavsdk-examples-")).resolve()
    work = out_dir / f"{name}-{autopilot.value}"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    if _can_unshare():
        flags = ["-n", "-m"] if autopilot is Autopilot.PX4 else ["-n"]
        cmd = ["unshare", *flags, sys.executable, str(Path(__file__).resolve()), "--inner", name,
               "--autopilot", autopilot.value, "--python", str(python), "--work", str(work), "--robot", robot]
        if timeout_s is not None:
            cmd += ["--timeout", str(timeout_s)]
        with open(work / "inner.log", "w") as err:
            subprocess.run(cmd, cwd=REPO, stdout=err, stderr=subprocess.STDOUT,
                           timeout=(timeout_s or example.timeout_s) + SERVE_START_TIMEOUT_S + 60)
        try:
            res = Result(**json.loads((work / "result.json").read_text()))
            res.status = Status(res.status)
        except (OSError, ValueError) as exc:
            raise RuntimeError(f"{name}: the run left no result ({exc}): {(work / 'inner.log').read_text()[-2000:]}")
    else:
        with _SERIAL:
            res = run_here(example, autopilot, python, work, robot, timeout_s)
    # one log to read: the example's output, then the autopilot's
    parts = [f"== {name} against {autopilot.value}: {res.status.value} after {res.seconds} s (exit {res.returncode})"]
    for f in ("example.log", "autopilot.log", "inner.log"):
        if (work / f).exists():
            parts += [f"== {f}", (work / f).read_text(errors="replace")[-20000:]]
    (work / "run.log").write_text("\n".join(parts))
    res.log = str(work / "run.log")
    return res


def run_all(names: list[str], autopilot: Autopilot, jobs: int, out_dir: Path, robot: str = "arq",
            progress=None) -> list[Result]:
    from extra_venvs import venv_python, ensure_mavsdk3_venv

    python = venv_python(ensure_mavsdk3_venv())
    jobs = jobs if _can_unshare() else 1

    def one(name: str) -> Result:
        res = run_example(name, autopilot, python, out_dir, robot)
        if progress:
            progress(res)
        return res

    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        return list(pool.map(one, names))


def table(results: list[Result]) -> str:
    """One row per run: verdict, the verdict on PX4 SITL (measured, EXAMPLES), time, highest point, last line."""
    w = max([len(r.name) for r in results] + [7])
    rows = [f"{'example':<{w}}  {'status':<6}  {'PX4':<4}  {'time':>6}  {'max z':>6}  last line printed"]
    for r in results:
        z = f"{r.max_height_m:5.1f}m" if r.max_height_m is not None else "     -"
        px4 = (EXAMPLES[r.name].px4 or Status.PASS).value
        rows.append(f"{r.name:<{w}}  {r.status.value:<6}  {px4:<4}  {r.seconds:5.0f}s  {z}  {r.last_line}")
    counts = {s: sum(r.status is s for r in results) for s in Status}
    rows.append(", ".join(f"{n} {s.value}" for s, n in counts.items() if n))
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if "--inner" in argv:
        return _inner(argv)
    sys.path.insert(0, str(REPO / "tests"))  # extra_venvs
    p = argparse.ArgumentParser(prog="mavsdk_examples.py", description=__doc__.split("\n\n")[0])
    p.add_argument("names", nargs="*", metavar="NAME", help=f"examples to run (default: the flight ones): {', '.join(EXAMPLES)}")
    p.add_argument("--autopilot", choices=[a.value for a in Autopilot], default=Autopilot.SERVE.value,
                   help="arq-sim serve --world empty (default) or the real PX4 SITL SIH")
    p.add_argument("--all", action="store_true", help="also the examples that fly nothing")
    p.add_argument("--jobs", type=int, default=2, help="runs at once (each in its own network namespace)")
    p.add_argument("--robot", choices=["arq", "quad"], default="arq", help="serve's robot")
    p.add_argument("--out", default=str(REPO / "out" / "examples"), help="logs go to OUT/NAME-AUTOPILOT/run.log")
    p.add_argument("--json", action="store_true", help="print one JSON object: {name: result}")
    a = p.parse_args(argv)
    why = examples_available() or (px4_available() if a.autopilot == Autopilot.PX4.value else None)
    if why:
        print(f"{p.prog}: error: {why}", file=sys.stderr)
        return 2
    unknown = [n for n in a.names if n not in EXAMPLES]
    if unknown:
        print(f"{p.prog}: error: unknown example(s) {', '.join(unknown)} (known: {', '.join(EXAMPLES)})", file=sys.stderr)
        return 2
    names = a.names or [n for n, e in EXAMPLES.items() if e.flight or a.all]
    out = Path(a.out)
    if not a.json:
        print(f"== running {len(names)} MAVSDK-Python examples against {a.autopilot}, {a.jobs} at a time "
              f"(longest timeout {max(EXAMPLES[n].timeout_s for n in names):.0f} s); logs in {out}", flush=True)

    def progress(r: Result) -> None:
        if not a.json:
            print(f"   {r.name}: {r.status.value} ({r.seconds:.0f} s)", flush=True)

    results = run_all(names, Autopilot(a.autopilot), a.jobs, out, a.robot, progress)
    if a.json:
        print(json.dumps({r.name: r.to_json() for r in results}))
    else:
        print(table(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

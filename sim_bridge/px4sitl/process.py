"""PX4 SITL as a child process: its own working directory, a free instance index, parameters from
the environment, boot detection, a clean stop, and a one-line error with the tail of its log.

PX4 keeps a lock and a socket file per instance index in /tmp and binds UDP 18570+i (GCS link),
14580+i (offboard/API link, sending to 14540+i); with an external simulator it connects to TCP
4560+i. `InstanceLock` hands each concurrent run its own index: an flock of our own in /tmp
(released by the kernel when the holder dies, so a crashed run never leaks an index), plus a check
that PX4's own ports of that index are free (another PX4 not started by us).

Stock PX4 sends every instance above 9 to one offboard port (14549, px4-rc.mavlink), where instance
9's companion listens. Each run therefore gets its own px4-rc.mavlink, first on PX4's PATH (rcS
sources it from there), without that rule: instance i always sends to 14540+i. That holds up to
INSTANCE_MAX = 39 (14540+40 is instance 0's own offboard port 14580).
"""
from __future__ import annotations

import atexit
import ctypes
import fcntl
import os
import re
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from enum import Enum
from pathlib import Path
from typing import Callable, Mapping

from arq_contracts.errors import UserError

from .locate import Px4Build

LOCK_DIR = Path(tempfile.gettempdir())
#: the highest usable instance index: 14540+i (the companion's port) stays below 14580 (PX4's own, i = 0)
INSTANCE_MAX = 39
#: the index range of the stock PX4 layout (and the default of every caller that is not a sweep)
STOCK_INSTANCES = (0, 9)
#: px4-rc.mavlink's rule that sends instances > 9 to one shared offboard port
_SHARED_OFFBOARD_RULE = re.compile(r"^.*-gt 9.*udp_offboard_port_remote=.*$\n?", flags=re.M)
READY_MARKER = "Ready for takeoff"  # commander, once the preflight checks pass
STARTUP_FAILED_MARKER = "Startup script returned with"  # PX4: rcS exited non-zero


class Px4Error(UserError):
    """PX4 failed to boot, stopped answering or died: one line, with the tail of PX4's log."""


class Px4Mode(Enum):
    SIH = "sih"  # PX4's own physics (SYS_AUTOSTART 10040 sihsim_quadx)
    EXTERNAL = "external"  # our physics over simulator_mavlink (10016 none_iris)


def offboard_port(instance: int) -> int:
    """UDP port PX4's offboard/API link sends to (where the companion listens): 14540+i for every
    instance up to INSTANCE_MAX, since each run's own px4-rc.mavlink drops stock PX4's rule that sends
    every instance past 9 to 14549 (_lay_out_bin)."""
    return 14540 + instance


def simulator_port(instance: int) -> int:
    return 4560 + instance


def _udp_free(port: int) -> bool:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind(("0.0.0.0", port))
        return True
    except OSError:
        return False
    finally:
        s.close()


def _tcp_free(port: int) -> bool:
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        s.bind(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        s.close()


class InstanceLock:
    """Holds one PX4 instance index for this process (flock on /tmp/arq-px4-instance-<i>.lock)."""

    def __init__(self, first: int = STOCK_INSTANCES[0], last: int = STOCK_INSTANCES[1], lock_dir: Path = LOCK_DIR):
        self.index: int | None = None
        self._fd: int | None = None
        check_instance_range(first, last)
        for i in range(first, last + 1):
            fd = os.open(lock_dir / f"arq-px4-instance-{i}.lock", os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                continue
            # ours now; is a PX4 we did not start (or anything on the companion's port) using this index?
            if all(_udp_free(p + i) for p in (18570, 14580, 19450, 14540)) and _tcp_free(simulator_port(i)):
                self.index, self._fd = i, fd
                return
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)
        raise UserError(f"no free PX4 instance index in {first}..{last} (each holds UDP 18570+i, 14580+i, 19450+i, TCP 4560+i)")

    def release(self) -> None:
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> "InstanceLock":
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def check_instance_range(first: int, last: int) -> None:
    """UserError unless 0 <= first <= last <= INSTANCE_MAX (integers)."""
    ok = all(isinstance(x, int) and not isinstance(x, bool) for x in (first, last)) and 0 <= first <= last <= INSTANCE_MAX
    if not ok:
        raise UserError(f"PX4 instance range must be integers 0 <= first <= last <= {INSTANCE_MAX}, got {first!r}..{last!r}")


def own_offboard_rc(stock: str) -> str:
    """px4-rc.mavlink without the rule that sends instances > 9 to one shared offboard port."""
    return _SHARED_OFFBOARD_RULE.sub("", stock)


def _die_with_parent() -> None:  # pragma: no cover - runs in the child before exec
    """PR_SET_PDEATHSIG: the kernel kills PX4 if our process dies, even by SIGKILL."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)
    except OSError:
        pass
    os.setsid()


def _lay_out_bin(build: Px4Build, bin_dir: Path) -> None:
    """PX4's start-up scripts call its modules as px4-<module> next to the binary: lay those links
    out in the working directory (the build folder may be read-only or have lost its links)."""
    bin_dir.mkdir(parents=True, exist_ok=True)
    alias = build.alias_script.read_text()
    names = re.findall(r"^alias ([A-Za-z0-9_]+)=", alias, flags=re.M)
    (bin_dir / "px4-alias.sh").write_text(alias)
    rc = build.etc_dir / "init.d-posix" / "px4-rc.mavlink"
    if rc.is_file():  # first on PATH: rcS's `. px4-rc.mavlink` finds this copy
        (bin_dir / "px4-rc.mavlink").write_text(own_offboard_rc(rc.read_text()))
    for name in ["px4"] + [f"px4-{n}" for n in names]:
        link = bin_dir / name
        if link.is_symlink() or link.exists():
            link.unlink()
        link.symlink_to(build.px4_bin)


def px4_environment(mode: Px4Mode, params: Mapping[str, float | int], bin_dir: Path,
                    base: Mapping[str, str] | None = None, speed_factor: float | None = None) -> dict[str, str]:
    """The environment PX4's rcS reads: model, simulator, PX4_PARAM_<NAME> (set after the airframe's defaults)."""
    env = {k: v for k, v in (os.environ if base is None else base).items()
           if not k.startswith(("PX4_PARAM_", "PX4_SIM", "PX4_SYS_AUTOSTART"))}
    env["PATH"] = f"{bin_dir}{os.pathsep}{env.get('PATH', '/usr/bin:/bin')}"
    if mode is Px4Mode.SIH:
        env["PX4_SIMULATOR"] = "sihsim"
        env["PX4_SIM_MODEL"] = "sihsim_quadx"
    else:
        env["PX4_SIM_MODEL"] = "none_iris"
    if speed_factor is not None:
        env["PX4_SIM_SPEED_FACTOR"] = f"{speed_factor:g}"
    for name, value in params.items():
        if not re.fullmatch(r"[A-Z0-9_]{1,16}", name):
            raise UserError(f"PX4 parameter name {name!r} is not a PX4 name (A-Z, 0-9, _; at most 16)")
        env[f"PX4_PARAM_{name}"] = f"{value:g}" if isinstance(value, float) else str(int(value))
    return env


class ThreadProbe:
    """Whether any of a process's threads with a given name prefix is runnable now (state R in
    /proc/PID/task/TID/stat: running, or woken and waiting for a core). Linux only; 2 us a call."""

    def __init__(self, pid: int, prefix: str):
        self.fds: list[int] = []
        self.names: list[str] = []
        try:
            tids = os.listdir(f"/proc/{pid}/task")
        except OSError:
            return
        for tid in tids:
            try:
                with open(f"/proc/{pid}/task/{tid}/comm") as f:
                    name = f.read().strip()
                if name.startswith(prefix):
                    self.fds.append(os.open(f"/proc/{pid}/task/{tid}/stat", os.O_RDONLY))
                    self.names.append(name)
            except OSError:
                continue

    def __bool__(self) -> bool:
        return bool(self.fds)

    def runnable(self) -> bool:
        for fd in self.fds:
            try:
                st = os.pread(fd, 256, 0)
            except OSError:  # the thread has exited
                continue
            if st[st.rindex(b")") + 2] == 0x52:  # b"R"
                return True
        return False

    def close(self) -> None:
        for fd in self.fds:
            os.close(fd)
        self.fds = []


class Px4Process:
    """One running PX4. `start()`, then `wait_for(...)` / `check_alive()`, then `stop()`.

    Everything PX4 writes goes to `run_dir` (rootfs: parameters, dataman, ULog logs under log/;
    px4.log: its console). `stop()` asks PX4 to shut down (SIGINT, its own clean exit), kills it after
    a timeout and moves the ULog files to run_dir/*.ulg.
    """

    def __init__(self, build: Px4Build, mode: Px4Mode, run_dir: str | Path, instance: int,
                 params: Mapping[str, float | int] | None = None, speed_factor: float | None = None):
        self.build = build
        self.mode = mode
        self.run_dir = Path(run_dir)
        self.instance = int(instance)
        self.params = dict(params or {})
        self.speed_factor = speed_factor
        self.rootfs = self.run_dir / "rootfs"
        self.log_path = self.run_dir / "px4.log"
        self.proc: subprocess.Popen | None = None
        self.t_start: float | None = None
        self.ulogs: list[Path] = []
        self._log_file = None

    def start(self) -> "Px4Process":
        self.rootfs.mkdir(parents=True, exist_ok=True)
        bin_dir = self.rootfs / "bin"
        _lay_out_bin(self.build, bin_dir)
        env = px4_environment(self.mode, self.params, bin_dir, speed_factor=self.speed_factor)
        self._log_file = open(self.log_path, "wb")
        cmd = [str(bin_dir / "px4"), "-d", "-i", str(self.instance), "-w", str(self.rootfs), str(self.build.etc_dir)]
        try:
            self.proc = subprocess.Popen(cmd, cwd=self.rootfs, env=env, stdin=subprocess.DEVNULL,
                                         stdout=self._log_file, stderr=subprocess.STDOUT,
                                         preexec_fn=_die_with_parent)
        except OSError as exc:
            self._log_file.close()
            raise Px4Error(f"cannot start PX4 {self.build.px4_bin}: {exc.strerror or exc}")
        self.t_start = time.monotonic()
        atexit.register(self.kill)
        return self

    # --- state ---------------------------------------------------------------------------------
    def log_text(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def log_tail(self, n: int = 6) -> str:
        lines = [ln.strip() for ln in self.log_text().splitlines() if ln.strip()]
        return " | ".join(lines[-n:]) if lines else "(PX4 printed nothing)"

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def error(self, what: str) -> Px4Error:
        return Px4Error(f"PX4 (instance {self.instance}, log {self.log_path}) {what}; last lines: {self.log_tail()}")

    def check_alive(self) -> None:
        """Px4Error if PX4 has exited."""
        if self.proc is None:
            raise Px4Error("PX4 was not started")
        rc = self.proc.poll()
        if rc is not None:
            raise self.error(f"exited with code {rc}")

    def wait_for(self, marker: str, timeout_s: float, pump: Callable[[], None] | None = None,
                 what: str = "did not boot") -> float:
        """Wait until `marker` appears in PX4's console, calling `pump()` meanwhile (e.g. to step an
        external simulator). Returns the seconds since start; Px4Error on timeout, exit or a boot error."""
        deadline = time.monotonic() + timeout_s
        while True:
            text = self.log_text()
            if marker in text:
                return time.monotonic() - (self.t_start or 0.0)
            if STARTUP_FAILED_MARKER in text:
                raise self.error("start-up script failed")
            self.check_alive()
            if time.monotonic() > deadline:
                raise self.error(f"{what} within {timeout_s:g} s (no {marker!r})")
            if pump is not None:
                pump()
            else:
                time.sleep(0.05)

    # --- stopping --------------------------------------------------------------------------------
    def stop(self, timeout_s: float = 5.0) -> int | None:
        """Clean shutdown (SIGINT; SIGKILL after timeout_s), then collect the ULog files. Returns the exit code."""
        rc = None
        if self.proc is not None:
            if self.proc.poll() is None:
                try:
                    os.killpg(self.proc.pid, signal.SIGINT)
                except ProcessLookupError:
                    pass
                try:
                    self.proc.wait(timeout=timeout_s)
                except subprocess.TimeoutExpired:
                    self.kill()
            rc = self.proc.returncode
        if self._log_file is not None:
            self._log_file.close()
            self._log_file = None
        atexit.unregister(self.kill)
        self.ulogs = self.collect_ulogs()
        return rc

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            try:
                self.proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:  # pragma: no cover - the kernel does not refuse SIGKILL
                pass

    def collect_ulogs(self) -> list[Path]:
        """Move PX4's ULog files (rootfs/log/<date>/<time>.ulg) to run_dir/<date>_<time>.ulg."""
        out = []
        for f in sorted((self.rootfs / "log").glob("*/*.ulg")):
            dst = self.run_dir / f"{f.parent.name}_{f.name}"
            shutil.move(str(f), dst)
            out.append(dst)
        return out + [p for p in self.ulogs if p.exists() and p not in out]

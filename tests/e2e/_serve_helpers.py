"""Shared helpers for the serve e2e tests: free ports, starting and stopping `arq-sim serve`."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

from arq_experiments.demo import free_udp_port

REPO = Path(__file__).resolve().parents[2]
ARQ_SIM = [sys.executable, "-m", "arq_experiments.cli"]
#: serve prints its banner once sockets are open and the jitted dynamics is loaded; a numba cache
#: rebuild (after a change to the dynamics kernels) can take a minute on a busy machine.
STARTUP_TIMEOUT_S = 180.0


@contextmanager
def serve(*extra: str, robot: str = "quad", duration_s: float = 90.0, tmp_path: Path | None = None):
    """Run `arq-sim serve` sending to a fresh client port; yields (process, client_port, gcs_port)."""
    client_port = free_udp_port()
    gcs_port = free_udp_port()
    cmd = ARQ_SIM + ["serve", "--robot", robot, "--mavlink", f"udp://127.0.0.1:{client_port}",
                     "--mavlink-bind", "udp://127.0.0.1:0", "--gcs", f"udp://127.0.0.1:{gcs_port}",
                     "--gcs-bind", "udp://127.0.0.1:0", "--duration", str(duration_s), *extra]
    stderr_path = (tmp_path or Path("/tmp")) / f"serve_{client_port}.stderr"
    with open(stderr_path, "w") as err:
        proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=err, text=True)
        try:
            _wait_ready(proc, stderr_path)
            yield proc, client_port, gcs_port
        finally:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
    proc.stderr_text = stderr_path.read_text()  # type: ignore[attr-defined]


def _wait_ready(proc: subprocess.Popen, stderr_path: Path, timeout_s: float = STARTUP_TIMEOUT_S) -> None:
    """Block until serve printed its banner (after imports and the JIT warm-up, which can take long
    when numba recompiles), then keep draining its stdout in the background."""
    ready = threading.Event()
    lines: list[str] = []

    def drain():
        for line in proc.stdout:
            lines.append(line)
            if line.startswith("arq-sim serve:"):
                ready.set()

    threading.Thread(target=drain, daemon=True).start()
    t_end = time.monotonic() + timeout_s
    while not ready.wait(0.1):
        if proc.poll() is not None or time.monotonic() > t_end:
            raise AssertionError(f"arq-sim serve did not start (rc={proc.poll()}): {''.join(lines)}"
                                 f"{stderr_path.read_text()[-2000:]}")


def wait_until(pred, timeout_s: float, what: str, poll_s: float = 0.05):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        v = pred()
        if v:
            return v
        time.sleep(poll_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")

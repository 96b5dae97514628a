"""Shared helpers for the serve e2e tests: free ports, starting and stopping `arq-sim serve`."""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
ARQ_SIM = [sys.executable, "-m", "sim_bridge.cli"]


def free_udp_port() -> int:
    """A UDP port nobody uses right now (bind to 0, read it back)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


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
            yield proc, client_port, gcs_port
        finally:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
            if proc.stdout:
                proc.stdout.close()
    proc.stderr_text = stderr_path.read_text()  # type: ignore[attr-defined]


def wait_until(pred, timeout_s: float, what: str, poll_s: float = 0.05):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        v = pred()
        if v:
            return v
        time.sleep(poll_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")

"""Bad command lines in real processes (the ones issue 12 found giving a traceback or a hang).

tests/unit/test_cli_corpus.py runs the whole generated corpus in-process with the work stubbed;
this is the sample that runs the real console entry points, nothing stubbed, each bounded.
"""
from __future__ import annotations

import subprocess
import sys
import time

import pytest

SIM = [sys.executable, "-m", "arq_experiments.cli"]
COMPANION = [sys.executable, "-m", "companion.cli"]
TIMEOUT_S = 60.0  # generous for a loaded machine; each takes about a second


@pytest.fixture(scope="module")
def binary(tmp_path_factory):
    path = tmp_path_factory.mktemp("bad") / "binary.dat"
    path.write_bytes(bytes(range(256)) * 4)
    return str(path)


CASES = [
    (SIM + ["experiment", "collision", "--robot", "arq", "--speed", "2", "--trials", "1", "--seed", "-1"], "--seed"),
    (SIM + ["serve", "--seed", "-1"], "--seed"),
    (SIM + ["serve", "--mavlink", "udp://127.0.0.1:99999", "--mavlink-bind", "udp://127.0.0.1:0", "--gcs", "none"],
     "--mavlink"),
    (SIM + ["serve", "--walls", "{binary}", "--mavlink-bind", "udp://127.0.0.1:0", "--gcs", "none"], "--walls"),
    (SIM + ["serve", "--signing-key", "/dev/zero", "--mavlink-bind", "udp://127.0.0.1:0", "--gcs", "none"],
     "--signing-key"),
    (SIM + ["impact-sweep", "--speeds", "1e9"], "--speeds"),
    (SIM + ["experiment", "step", "--robot", "quad", "--plots", "/proc/arq-no-such-dir/figs"], "--plots"),
    (SIM + ["validate", "--plots", "/proc/arq-no-such-dir/figs"], "--plots"),
    (COMPANION + ["run", "--mavlink", "udpin://127.0.0.1:0", "--hall", "loop://", "--config", "{binary}"], "--config"),
    (COMPANION + ["link-check", "--mavlink", "udpin://127.0.0.1:0", "--timeout", "inf"], "--timeout"),
    (COMPANION + ["hall-decode", "/dev/zero"], "FILE"),
    (COMPANION + ["hall-monitor", "--hall", "loop://", "--calibration", "{binary}"], "--calibration"),
]


@pytest.mark.parametrize("argv, option", CASES, ids=[" ".join(c[0][3:]) for c in CASES])
def test_bad_command_line_is_one_line_exit_2(argv, option, binary, tmp_path):
    argv = [a.format(binary=binary) for a in argv]
    t0 = time.monotonic()
    p = subprocess.run(argv, capture_output=True, text=True, timeout=TIMEOUT_S, cwd=tmp_path)
    dt = time.monotonic() - t0
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and "Traceback" not in p.stderr and len(lines) == 1, p.stderr[-2000:]
    assert option in lines[0] and p.stdout == ""
    assert dt < 20.0, f"{dt:.1f} s: the check came late"

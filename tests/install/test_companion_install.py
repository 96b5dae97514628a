"""The companion-only install (`pip install .`, what the Odroid gets: docs/deploy.md) runs the companion.

The venv is built once (tests/extra_venvs.py, cached in .venv-companion; `make test` builds it first
with visible progress) from a copy of the source tree, non-editable, base dependencies only.
"""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from arq_contracts.hall_wire import encode_frame
from arq_contracts.types import HallFrame
from extra_venvs import ensure_companion_venv

pytestmark = [pytest.mark.slow]

#: what the simulator and the tests need and the Odroid must not install
NOT_ON_THE_ODROID = ("numba", "llvmlite", "matplotlib", "mujoco", "filterpy", "mavsdk", "hypothesis", "pytest",
                     "sympy", "MAVProxy", "vtk", "cv2")


@pytest.fixture(scope="module")
def venv():
    return ensure_companion_venv()


def _run(venv, *args: str, timeout_s: float = 60.0) -> subprocess.CompletedProcess:
    # cwd away from the source tree, which `python -c` would put on sys.path
    return subprocess.run([str(venv / "bin" / args[0]), *args[1:]], capture_output=True, text=True, timeout=timeout_s,
                          cwd=venv)


def test_the_simulator_and_test_tools_are_absent(venv):
    code = ("import importlib.util, json, sys; "
            f"print(json.dumps([m for m in {list(NOT_ON_THE_ODROID)!r} if importlib.util.find_spec(m)]))")
    r = _run(venv, "python", "-c", code)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == []
    # the installed package, not this source tree, is what runs there
    r = _run(venv, "python", "-c", "import companion; print(companion.__file__)")
    assert str(venv) in r.stdout, r.stdout


def test_companion_run_help(venv):
    r = _run(venv, "arq-companion", "run", "--help")
    assert r.returncode == 0, r.stderr
    assert "--mavlink" in r.stdout and "--mission" in r.stdout


def test_hall_decode_json_on_a_capture(venv, tmp_path):
    frames = [HallFrame(seq=65530 + k, t_us=10_000 + 1000 * k, adc=(512 + k, 400, 1023, k)) for k in range(12)]
    raw = b"\x00\x5a\xa5" + b"".join(encode_frame(f) for f in frames)  # leading junk is skipped
    damaged = bytearray(encode_frame(HallFrame(seq=1, t_us=1, adc=(1, 2, 3, 4))))
    damaged[9] ^= 0x01  # a bad CRC
    cap = tmp_path / "capture.bin"
    cap.write_bytes(raw + bytes(damaged) + encode_frame(frames[0]))
    r = _run(venv, "arq-companion", "hall-decode", str(cap), "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    want = [{"seq": f.seq % 65536, "t_us": f.t_us, "adc": list(f.adc)} for f in frames + frames[:1]]
    assert out["frames"] == want
    assert out["bad_frames"] == 1
    assert out["bytes_skipped"] >= 3


def test_arq_sim_says_what_is_missing(venv):
    # the simulator's console script is installed too; without [sim] it must say why it cannot run
    r = _run(venv, "arq-sim", "validate", "--json")
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "numba" in r.stderr and "arq-stack[sim]" in r.stderr, r.stderr


@pytest.mark.e2e
def test_companion_only_install_flies_a_hover_against_serve(venv, tmp_path):
    """The full runtime path (core, estimation, control, MAVLink, Hall link) without numba or matplotlib:
    the companion-only `arq-companion run` flies the hover mission against `arq-sim serve` (this venv)."""
    from arq_experiments import demo

    port = demo.free_udp_port()
    serve, hall = demo.start_serve(tmp_path, "arq", port, 120.0)
    try:
        cfg = tmp_path / "c.toml"
        cfg.write_text("[mission]\nhover_s = 2.0\nsettle_s = 0.5\n")
        cmd = demo.companion_cmd(port, hall, cfg, "hover", tmp_path / "logs")
        assert cmd[:3] == [sys.executable, "-m", "companion.cli"]
        r = subprocess.run([str(venv / "bin" / "arq-companion"), *cmd[3:]], capture_output=True, text=True,
                           timeout=100, cwd=venv)
    finally:
        demo.stop(serve)
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads(r.stdout)
    assert summary["mission"] == "hover" and summary["completed"] is True
    assert summary["impacts"] == []

"""`arq-sim serve` refuses bad arguments with one line naming the cause and exit code 2."""
from __future__ import annotations

import socket
import subprocess
import sys

import pytest

from arq_experiments.cli import main
from sim_bridge.serve import load_signing_key, load_walls


def run_cli(capsys, *argv) -> tuple[int, str]:
    rc = main(["serve", *argv])
    err = capsys.readouterr().err
    return rc, err


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--mavlink", "tcp://127.0.0.1:14540"], "--mavlink must look like udp://HOST:PORT"),
        (["--mavlink", "udp://127.0.0.1"], "--mavlink must look like udp://HOST:PORT"),
        (["--gcs", "udp://no-such-host.invalid:14550"], "--gcs: cannot resolve host"),
        (["--duration", "-1"], "--duration must be a number > 0"),
        (["--walls", "/nonexistent/walls.toml"], "--walls file '/nonexistent/walls.toml' not found"),
        (["--signing-key", "/nonexistent/key"], "--signing-key '/nonexistent/key'"),
        (["--hall-link", "/nonexistent/dir/pty"], "--hall-link '/nonexistent/dir/pty': directory"),
    ],
)
def test_bad_arguments_give_one_line_and_exit_2(capsys, argv, needle):
    rc, err = run_cli(capsys, "--mavlink-bind", "udp://127.0.0.1:0", "--gcs-bind", "udp://127.0.0.1:0", *argv)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    assert needle in lines[0], lines[0]


def test_port_in_use_is_a_clear_error(capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        rc, err = run_cli(capsys, "--robot", "quad", "--mavlink-bind", f"udp://127.0.0.1:{port}", "--gcs", "none")
    assert rc == 2 and f"127.0.0.1:{port}: cannot bind" in err and len(err.strip().splitlines()) == 1


def test_wall_file_errors_name_the_key(tmp_path):
    bad = tmp_path / "walls.toml"
    bad.write_text('floor = true\n[[wall]]\nnormal_nwu = [1, 0, 0]\noffset_m = 2.0\nstiffness = 3\n')
    with pytest.raises(Exception, match=r"wall\[0\] has unknown key\(s\) \['stiffness'\]"):
        load_walls(str(bad))
    bad.write_text('[[wall]]\nnormal_nwu = [0, 0, 0]\noffset_m = 2.0\n')
    with pytest.raises(Exception, match="normal_nwu must be non-zero"):
        load_walls(str(bad))
    bad.write_text('[[wall]]\noffset_m = 2.0\n')
    with pytest.raises(Exception, match="needs 'normal_nwu'"):
        load_walls(str(bad))
    bad.write_text("this is = not toml [")
    with pytest.raises(Exception, match="walls.toml"):
        load_walls(str(bad))
    good = tmp_path / "ok.toml"
    good.write_text('floor = false\n[[wall]]\nname = "slope"\nnormal_nwu = [1, 0, -1]\noffset_m = 3.0\nk_c_N_m = 1.2e5\n')
    (w,) = load_walls(str(good))
    assert w.name == "slope" and w.normal_nwu == pytest.approx((2 ** -0.5, 0.0, -(2 ** -0.5))) and w.k_c_N_m == 1.2e5


def test_signing_key_file_formats(tmp_path):
    raw = tmp_path / "raw.key"
    raw.write_bytes(bytes(range(32)))
    hexf = tmp_path / "hex.key"
    hexf.write_text(bytes(range(32)).hex() + "\n")
    assert load_signing_key(str(raw)) == load_signing_key(str(hexf)) == bytes(range(32))
    short = tmp_path / "short.key"
    short.write_text("abcd")
    with pytest.raises(Exception, match="32 raw bytes or 64 hex"):
        load_signing_key(str(short))


def test_console_script_exit_code_and_single_line():
    p = subprocess.run([sys.executable, "-m", "arq_experiments.cli", "serve", "--mavlink", "bogus"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and p.stderr.strip().count("\n") == 0 and "--mavlink" in p.stderr

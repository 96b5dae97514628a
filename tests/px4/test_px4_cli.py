"""`arq-sim serve --autopilot px4`: what cannot work with PX4 is refused in one line (no PX4 needed)."""
import pytest

from arq_experiments.cli import main


@pytest.mark.parametrize("extra, says", [
    (["--signing-key", "k.bin"], "--signing-key cannot be used with --autopilot px4"),
    (["--mavlink", "udp://127.0.0.1:15000"], "--mavlink cannot be used with --autopilot px4"),
    (["--gcs", "none"], "--gcs cannot be used with --autopilot px4"),
    (["--px4", "/nonexistent/px4"], "PX4 folder '/nonexistent/px4' does not exist"),
])
def test_serve_px4_refuses_in_one_line(extra, says, capsys):
    assert main(["serve", "--autopilot", "px4", *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert says in err and "\n" not in err


def test_serve_px4_without_a_folder_says_how_to_give_one(capsys, monkeypatch):
    monkeypatch.delenv("ARQ_PX4_DIR", raising=False)
    assert main(["serve", "--autopilot", "px4"]) == 2
    assert "--px4 DIR or set ARQ_PX4_DIR" in capsys.readouterr().err

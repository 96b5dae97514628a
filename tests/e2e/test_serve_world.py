"""`arq-sim serve --world empty|wall|FILE` (docs/architecture.md s.6) and its aliases `--walls FILE`, `--wall-x X`."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from arq_contracts.errors import UserError
from arq_experiments.cli import main
from sim_bridge.world_option import resolve_world


def _planes(walls) -> list[tuple[str, tuple[float, ...], float]]:
    return [(w.name, tuple(w.normal_nwu), w.offset_m) for w in walls]


FLOOR = ("floor", (0.0, 0.0, -1.0), 0.0)


def test_default_is_the_papers_wall():
    assert _planes(resolve_world(None)) == [FLOOR, ("wall", (1.0, 0.0, 0.0), 2.75)]
    assert _planes(resolve_world("wall")) == _planes(resolve_world(None))


def test_empty_is_the_floor_only():
    assert _planes(resolve_world("empty")) == [FLOOR]


def test_wall_x_places_the_wall_worlds_plane():
    assert _planes(resolve_world(None, wall_x_m=4.0))[1] == ("wall", (1.0, 0.0, 0.0), 4.0)
    assert _planes(resolve_world("wall", wall_x_m=-1.5))[1][2] == -1.5


def test_a_file_and_its_alias_give_the_same_walls(tmp_path):
    f = tmp_path / "corner.toml"
    f.write_text('floor = false\n[[wall]]\nname = "north"\nnormal_nwu = [1, 0, 0]\noffset_m = 3.0\n'
                 '[[wall]]\nname = "west"\nnormal_nwu = [0, 1, 0]\noffset_m = 1.0\n')
    want = [("north", (1.0, 0.0, 0.0), 3.0), ("west", (0.0, 1.0, 0.0), 1.0)]
    assert _planes(resolve_world(str(f))) == want
    assert _planes(resolve_world(None, walls_file=str(f))) == want


@pytest.mark.parametrize(
    "world, walls_file, wall_x, needle",
    [
        ("empty", None, 3.0, "--wall-x places the 'wall' world's wall: it does not go with --world 'empty'"),
        (None, "w.toml", 3.0, "it does not go with --walls 'w.toml'"),
        ("wall", "w.toml", None, "--walls FILE is an alias of --world FILE: give one of them"),
        ("wall", None, float("nan"), "--wall-x must be finite"),
        ("/nonexistent/w.toml", None, None, "--world file '/nonexistent/w.toml' not found"),
        (None, "/nonexistent/w.toml", None, "--walls file '/nonexistent/w.toml' not found"),
        ("", None, None, "--world must be one of empty, wall or a walls TOML file"),
    ],
)
def test_conflicts_and_bad_values_are_user_errors(world, walls_file, wall_x, needle):
    with pytest.raises(UserError) as exc:
        resolve_world(world, walls_file, wall_x)
    assert needle in str(exc.value)


def test_serve_refuses_a_bad_world_in_one_line(capsys):
    rc = main(["serve", "--mavlink-bind", "udp://127.0.0.1:0", "--gcs", "none", "--world", "empty", "--wall-x", "2"])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "--wall-x places the 'wall' world's wall" in err


@pytest.mark.e2e
@pytest.mark.parametrize("world, names", [("empty", ["floor"]), ("wall", ["floor", "wall"])])
def test_serve_runs_in_the_world_it_names(world, names):
    """serve's banner lists the world's walls; the run itself is the same process as without --world."""
    import subprocess
    import sys

    from arq_experiments.demo import free_udp_port

    port = free_udp_port()
    r = subprocess.run([sys.executable, "-m", "arq_experiments.cli", "serve", "--robot", "quad", "--world", world,
                        "--mavlink", f"udp://127.0.0.1:{port}", "--mavlink-bind", "udp://127.0.0.1:0", "--gcs", "none",
                        "--duration", "0.5"], capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    banner = r.stdout.splitlines()[0]  # "arq-sim serve: robot quad, physics 1000 Hz, walls: floor n=(...) d=0 m, ..."
    assert re.findall(r"(\w+) n=\(", banner) == names, banner


DOCS_WORLD = Path(__file__).resolve().parents[2] / "docs" / "worlds" / "poles.toml"


@pytest.mark.e2e
@pytest.mark.slow
def test_the_companion_flies_into_a_pole_in_serve(tmp_path):
    """`arq-sim serve --world docs/worlds/poles.toml` (a pole 2.75 m ahead, in line with arm 1's motor, and a
    finite wall behind it): the unmodified companion's wall mission hits the pole, detects it, recovers, lands."""
    import json
    import subprocess

    from arq_experiments import demo

    port = demo.free_udp_port()
    cfg = demo.demo_config(tmp_path / "companion.toml", "arq", 2.0)
    serve, hall = demo.start_serve(tmp_path, "arq", port, 150.0, extra_args=("--world", str(DOCS_WORLD)))
    try:
        comp = subprocess.run(demo.companion_cmd(port, hall, cfg, "wall", tmp_path / "logs"), capture_output=True,
                              text=True, timeout=120)
    finally:
        demo.stop(serve)
    banner = (tmp_path / "serve.log").read_text().splitlines()[0]
    assert "panel finite wall at (4.25, 0.0, 1.25)" in banner and "pole pole at (2.8, 0.134) r=0.05 m" in banner, banner
    assert comp.returncode == 0, comp.stderr
    summary = json.loads(comp.stdout)
    assert summary["completed"] is True and len(summary["impacts"]) == 1
    imp = summary["impacts"][0]
    assert imp["direction_nwu"][0] > 0.9 and 1.5 < imp["speed_m_s"] < 2.5
    # it recovered short of the pole (lockstep, same mission: final x 2.40 m)
    assert 2.0 < summary["final_pos_nwu_m"][0] < 2.6

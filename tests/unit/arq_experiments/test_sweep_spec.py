"""The sweep spec: the trials it names and the one-line refusals of a bad one (before any work)."""
from __future__ import annotations

import pytest

from arq_contracts.errors import UserError
from arq_experiments.grid import TrialSpec
from arq_experiments.sweep_spec import load_spec, parse_spec

MINIMAL = """
[grid]
robot = ["arq", "quad"]
speed_m_s = [2.0, 3.5]
pitch_deg = [0.0, -45.0]
seeds = 2
"""


def _write(tmp_path, text: str, name: str = "spec.toml") -> str:
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_the_minimal_spec_of_design_md_is_the_product_times_the_seeds(tmp_path):
    s = load_spec(_write(tmp_path, MINIMAL))
    assert len(s.trials) == 2 * 2 * 2 * 2 and {t.autopilot for t in s.trials} == {"emulated"}
    assert s.trials[0] == TrialSpec("arq", 2.0, 0.0, 0) and s.trials[1] == TrialSpec("arq", 2.0, 0.0, 1)
    assert {(t.robot, t.speed_m_s, t.pitch_deg) for t in s.trials} == {
        (r, v, p) for r in ("arq", "quad") for v in (2.0, 3.5) for p in (0.0, -45.0)}
    assert s.axes == {"robot": ["arq", "quad"], "speed_m_s": [2.0, 3.5], "pitch_deg": [0.0, -45.0], "seed": [0, 1]}
    assert len(s.text_sha256) == 64


def test_scalars_and_params_per_robot():
    doc = {"grid": {"robot": ["arq", "quad"], "speed_m_s": 2.0, "pitch_deg": 0.0, "friction": ["coulomb", "paper"],
                    "wall_mu": 0.5, "yaw_deg": [0.0, 20.0], "wall_angle_deg": 10.0, "seed0": 7},
           "params": {"arq": {"k_l_N_m": [2500.0, 5000.0], "b_l_N_s_m": 90}}}
    s = parse_spec(doc)
    arq = [t for t in s.trials if t.robot == "arq"]
    quad = [t for t in s.trials if t.robot == "quad"]
    assert len(arq) == 2 * 2 * 2 and len(quad) == 2 * 2  # ARQ x its 2 k_l variants, Quad without params
    assert {t.params for t in arq} == {(("b_l_N_s_m", 90.0), ("k_l_N_m", 2500.0)), (("b_l_N_s_m", 90.0), ("k_l_N_m", 5000.0))}
    assert all(t.params == () for t in quad)
    assert {t.wall_mu for t in s.trials} == {0.5} and {t.wall_angle_deg for t in s.trials} == {10.0}
    assert {t.seed for t in s.trials} == {7}
    assert len({t.trial_id() for t in s.trials}) == len(s.trials)


def test_a_named_parameter_is_an_axis_too():
    doc = {"grid": {"robot": "arq", "speed_m_s": 2.0, "pitch_deg": 0.0},
           "params": {"cage_contact_point": ["ring_extreme", "eq13_motor_height"]}}
    assert [t.params for t in parse_spec(doc).trials] == [(("cage_contact_point", "ring_extreme"),),
                                                           (("cage_contact_point", "eq13_motor_height"),)]


def test_a_walls_file_world_is_named_by_its_content(tmp_path):
    wall = "[[wall]]\nnormal_nwu = [1.0, 0.0, 0.0]\noffset_m = 2.75\n"
    _write(tmp_path, wall, "walls.toml")
    spec = _write(tmp_path, MINIMAL + 'world = ["wall", "walls.toml"]\n')  # relative to the spec's folder
    s = load_spec(spec)
    worlds = sorted({t.world for t in s.trials})
    assert worlds[0] == "wall" and worlds[1].startswith("walls.toml@") and len(s.trials) == 32
    filed = next(t for t in s.trials if t.world != "wall")
    assert [w.name for w in filed.trial_world()] == ["floor", "wall0"]  # load_walls names them
    _write(tmp_path, wall.replace("2.75", "3.0"), "walls.toml")  # an edited file is another world
    assert sorted({t.world for t in load_spec(spec).trials})[1] != worlds[1]


@pytest.mark.parametrize("text, words", [
    ("[grid]\nrobot = 'arq'\nspeed_m_s = 2.0\n", "needs pitch_deg"),
    (MINIMAL + "speeds = [1.0]\n", "unknown key 'speeds'"),
    (MINIMAL + "[extra]\n", "unknown table or key 'extra'"),
    ("[grid]\nrobot = ['arq']\nspeed_m_s = ['fast']\npitch_deg = 0.0\n", "speed_m_s must be a number"),
    ("[grid]\nrobot = ['arq']\nspeed_m_s = [true]\npitch_deg = 0.0\n", "speed_m_s must be a number"),
    ("[grid]\nrobot = ['arq']\nspeed_m_s = [2.0, 9.0]\npitch_deg = 0.0\n", r"speed_m_s must be in \[0.1, 6\]"),
    ("[grid]\nrobot = ['arq']\nspeed_m_s = [2.0]\npitch_deg = [0.0, 0.0]\n", "pitch_deg lists 0.0 more than once"),
    ("[grid]\nrobot = ['arq']\nspeed_m_s = []\npitch_deg = 0.0\n", "speed_m_s is an empty list"),
    ("[grid]\nrobot = ['hexa']\nspeed_m_s = 2.0\npitch_deg = 0.0\n", "robot must be one of arq, quad"),
    (MINIMAL.replace("seeds = 2", "seeds = 0"), r"seeds must be an integer in \[1, 1000\]"),
    (MINIMAL.replace("seeds = 2", "seeds = 2.5"), "seeds must be an integer"),
    (MINIMAL + "friction = 'sticky'\n", "friction must be one of coulomb, paper"),
    (MINIMAL + "wall_mu = 3.0\n", r"wall_mu must be in \[0, 2\]"),
    (MINIMAL + "wall_angle_deg = 80.0\n", r"wall_angle_deg must be in \[-45, 45\]"),
    (MINIMAL + "yaw_deg = 200.0\n", r"yaw_deg must be in \[-180, 180\]"),
    (MINIMAL + "autopilot = ['emulated', 'px4']\npx4_dir = 'no-such-px4'\n", "PX4 folder .*no-such-px4' does not exist"),
    (MINIMAL + "px4_dir = '/opt/px4'\n", "px4_dir goes with autopilot"),
    (MINIMAL + "autopilot = 'ardupilot'\n", "autopilot must be one of emulated, px4"),
    (MINIMAL + "px4_instances = [30, 39]\n", "px4_instances goes with autopilot"),
    (MINIMAL + "world = 'empty'\n", "need a wall"),
    (MINIMAL + "world = 'nope.toml'\n", "not found"),
    (MINIMAL + "[params]\nk_l = [1.0]\n", "unknown robot parameter k_l"),
    (MINIMAL + "[params.arq]\nk_l_N_m = [-1.0]\n", "k_l_N_m must be > 0"),
    (MINIMAL + "[params.arq]\nk_l_N_m = ['stiff']\n", "k_l_N_m must be a number or a list of numbers"),
    (MINIMAL + "[params.arq]\nk_l_N_m = [true]\n", "k_l_N_m must be a number, a name"),
    (MINIMAL + "[params]\ncage_contact_point = 'nowhere'\n", "cage_contact_point must be one of"),
    (MINIMAL + "[params]\nk_l_N_m = 1e3\n[params.arq]\nk_l_N_m = 2e3\n", "given in both"),
    (MINIMAL + "[params.hexa]\nk_l_N_m = 1e3\n", r"unknown table \[params.hexa\]"),
    ("[grid]\nrobot = 'quad'\nspeed_m_s = 2.0\npitch_deg = 0.0\n[params.arq]\nk_l_N_m = 1e3\n", "robot 'arq' is not in"),
    ("[grid\n", "not valid TOML"),
])
def test_a_bad_spec_fails_with_one_line_naming_the_cause(tmp_path, text, words):
    with pytest.raises(UserError, match=words) as err:
        load_spec(_write(tmp_path, text))
    assert "\n" not in str(err.value) and "spec.toml" in str(err.value)


def test_px4_without_a_build_says_where_to_give_one(tmp_path, monkeypatch):
    monkeypatch.delenv("ARQ_PX4_DIR", raising=False)
    with pytest.raises(UserError, match=r"no PX4 SITL build given: give \[grid\] px4_dir, pass --px4 DIR or set ARQ_PX4_DIR"):
        load_spec(_write(tmp_path, MINIMAL + "autopilot = 'px4'\n"))


def test_the_autopilot_is_an_axis_and_enters_the_identity_only_when_px4(tmp_path):
    build = tmp_path / "px4"
    (build / "bin").mkdir(parents=True)
    (build / "etc" / "init.d-posix").mkdir(parents=True)
    (build / "etc" / "init.d-posix" / "rcS").write_text("")
    (build / "bin" / "px4-alias.sh").write_text("")
    (build / "bin" / "px4").write_text("#!/bin/sh\n")
    (build / "bin" / "px4").chmod(0o755)
    s = load_spec(_write(tmp_path, MINIMAL + "autopilot = ['emulated', 'px4']\npx4_dir = 'px4'\n"))
    emu = [t for t in s.trials if t.autopilot == "emulated"]
    px4 = [t for t in s.trials if t.autopilot == "px4"]
    assert len(emu) == len(px4) == 16 and {t.px4_dir for t in px4} == {str(build)} and {t.px4_dir for t in emu} == {None}
    assert emu[0].trial_id() == TrialSpec("arq", 2.0, 0.0, 0).trial_id()  # as before the axis existed
    assert {t.trial_id() for t in emu}.isdisjoint(t.trial_id() for t in px4)


def _fake_px4(root):
    (root / "bin").mkdir(parents=True)
    (root / "etc" / "init.d-posix").mkdir(parents=True)
    (root / "etc" / "init.d-posix" / "rcS").write_text("")
    (root / "bin" / "px4-alias.sh").write_text("")
    (root / "bin" / "px4").write_text("#!/bin/sh\n")
    (root / "bin" / "px4").chmod(0o755)
    return root


PX4_SPEC = "[grid]\nrobot = 'arq'\nspeed_m_s = 2.0\npitch_deg = 0.0\nseeds = 2\nautopilot = 'px4'\n"


def test_px4_trials_take_instances_clear_of_the_tests_and_the_gcs_port(tmp_path, monkeypatch):
    monkeypatch.setenv("ARQ_PX4_DIR", str(_fake_px4(tmp_path / "env-px4")))
    s = load_spec(_write(tmp_path, PX4_SPEC))
    assert [(t.autopilot, t.px4_dir, t.px4_instances) for t in s.trials] == [("px4", None, (11, 39))] * 2
    lo, hi = s.trials[0].px4_instances
    assert lo > 9 and not lo <= 10 <= hi  # the tests' 1..9; 10's companion port is 14550 (every PX4's GCS link)
    s = load_spec(_write(tmp_path, PX4_SPEC + "px4_instances = [30, 31]\n"))
    assert {t.px4_instances for t in s.trials} == {(30, 31)}
    # the instances are a location, not a coordinate: the identity stays
    assert s.trials[0].trial_id() == load_spec(_write(tmp_path, PX4_SPEC)).trials[0].trial_id()


def test_the_command_line_px4_options_take_the_spec_keys_place(tmp_path, monkeypatch):
    monkeypatch.delenv("ARQ_PX4_DIR", raising=False)
    cli_build = _fake_px4(tmp_path / "cli-px4")
    spec = _write(tmp_path, PX4_SPEC + "px4_dir = 'no-such-px4'\npx4_instances = [30, 31]\n")
    s = load_spec(spec, px4_dir=str(cli_build), px4_instances=(32, 39))  # the spec's folder is never looked at
    assert {(t.px4_dir, t.px4_instances) for t in s.trials} == {(str(cli_build), (32, 39))}
    with pytest.raises(UserError, match="PX4 folder .*no-such-px4' does not exist"):
        load_spec(spec)
    with pytest.raises(UserError, match=r"--px4 and --px4-instances go with autopilot = \"px4\""):
        load_spec(_write(tmp_path, MINIMAL, "emu.toml"), px4_dir=str(cli_build))


@pytest.mark.parametrize("bad", ["[30]", "[31, 30]", "[30, 40]", "[-1, 3]", "['a', 'b']", "[1.0, 2.0]", "30"])
def test_a_bad_px4_instance_range_is_one_line(tmp_path, monkeypatch, bad):
    monkeypatch.setenv("ARQ_PX4_DIR", str(_fake_px4(tmp_path / "px4")))
    with pytest.raises(UserError, match=r"px4_instances must be two integers first <= last in \[0, 39\]") as err:
        load_spec(_write(tmp_path, PX4_SPEC + f"px4_instances = {bad}\n"))
    assert "\n" not in str(err.value)
    with pytest.raises(UserError, match=r"--px4-instances must be two integers first <= last in \[0, 39\], got \[5, 4\]"):
        load_spec(_write(tmp_path, PX4_SPEC), px4_instances=(5, 4))


def test_a_missing_or_binary_spec_file(tmp_path):
    with pytest.raises(UserError, match="not found"):
        load_spec(str(tmp_path / "none.toml"))
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(UserError, match="not a text file"):
        load_spec(str(tmp_path / "bin.toml"))

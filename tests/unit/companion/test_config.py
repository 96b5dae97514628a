"""Config: defaults, TOML loading, and one clear error naming the key for every kind of bad input."""
import pytest

from companion.cli import main
from companion.config import config_from_dict, default_config, load_config
from arq_contracts.errors import UserError


def write(tmp_path, text):
    p = tmp_path / "c.toml"
    p.write_text(text)
    return p


def test_defaults_per_robot():
    a, q = default_config("arq"), default_config("quad")
    assert a.detector == "hall" and q.detector == "imu"
    assert a.vehicle.mass_kg > q.vehicle.mass_kg
    assert a.recovery.recovery_distance_m == 0.1  # L_c of the paper


def test_load_overrides_and_types(tmp_path):
    cfg = load_config(write(tmp_path, '[vehicle]\nrobot = "quad"\n[mission]\nwall_speed_m_s = 3.5\n'
                                      'circle_periods_s = [6.283, 3.1416]\n[link]\nsystem_id = 2\n'))
    assert cfg.vehicle.robot == "quad" and cfg.mission.wall_speed_m_s == 3.5
    assert cfg.mission.circle_periods_s == (6.283, 3.1416)
    assert cfg.link.system_id == 2 and isinstance(cfg.link.system_id, int)


@pytest.mark.parametrize("text,needle", [
    ("[control]\nkx = 3\n", "[control].kx"),
    ("[nope]\na = 1\n", "[nope]"),
    ("[control]\nkx_N_m = -1\n", "[control].kx_N_m"),
    ("[control]\nkx_N_m = 'big'\n", "[control].kx_N_m"),
    ("[control]\nkx_N_m = nan\n", "[control].kx_N_m"),
    ("[vehicle]\nrobot = 'hex'\n", "[vehicle].robot"),
    ("[link]\nsystem_id = 1.5\n", "[link].system_id"),
    ("[link]\nsigning_key_hex = 'abc'\n", "[link].signing_key_hex"),
    ("[vehicle]\nmax_total_thrust_N = 10\n", "[vehicle].max_total_thrust_N"),
    ("[mission]\ncircle_periods_s = []\n", "[mission].circle_periods_s"),
    ("vehicle = 3\n", "[vehicle]"),
])
def test_bad_values_name_the_key(tmp_path, text, needle):
    with pytest.raises(UserError) as e:
        load_config(write(tmp_path, text))
    assert needle in str(e.value)
    assert "\n" not in str(e.value)


def test_missing_and_invalid_files(tmp_path):
    with pytest.raises(UserError, match="not found"):
        load_config(tmp_path / "none.toml")
    with pytest.raises(UserError, match="not valid TOML"):
        load_config(write(tmp_path, "[control\n"))


def test_cli_exits_2_with_one_line(tmp_path, capsys):
    p = write(tmp_path, "[control]\nbogus = 1\n")
    rc = main(["run", "--mavlink", "udpin://127.0.0.1:0", "--hall", "loop://", "--config", str(p)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "[control].bogus" in err


def test_shipped_example_config_loads():
    from pathlib import Path

    cfg = load_config(Path(__file__).parents[3] / "docs" / "deploy" / "arq.toml")
    assert cfg.vehicle.robot == "arq" and cfg.recovery.recovery_distance_m == 0.1


def test_every_key_is_documented():
    from pathlib import Path

    from companion.config import describe

    doc = (Path(__file__).parents[3] / "docs" / "companion.md").read_text()
    missing = [row[0] for row in describe() if f"`{row[0]}`" not in doc]
    assert missing == []


@pytest.mark.parametrize("value, words", [(0, "out of range [1, 100]"), (2.5, "must be an integer"),
                                          ("3", "must be a number")])
def test_wall_repeats_is_a_bounded_integer(value, words):
    with pytest.raises(UserError) as e:
        config_from_dict({"mission": {"wall_repeats": value}})
    assert "[mission].wall_repeats" in str(e.value) and words in str(e.value) and "\n" not in str(e.value)
    assert config_from_dict({"mission": {"wall_repeats": 10}}).mission.wall_repeats == 10

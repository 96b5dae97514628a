"""Section V-A as commands: the contract, the calibration, and what the model predicts."""
import json

import numpy as np
import pytest

from arq_experiments.cli import main
from arq_experiments.validation import PAPER, validate


@pytest.fixture(scope="module")
def result():
    return validate()["contract"]


def test_contract_keys(result):
    assert set(result) == {"quad", "arq", "c_a"}
    for robot in ("quad", "arq"):
        assert set(result[robot]) == {"wall", "mat"}
        for m in result[robot].values():
            assert set(m) == {"cor", "a_max_m_s2", "deformation_mm", "contact_time_s"}
            assert all(isinstance(v, float) and np.isfinite(v) for v in m.values())
    assert set(result["c_a"]) == {"wall", "mat"}


def test_rigid_robot_is_calibrated_and_reproduces_the_paper(result):
    for surf in ("wall", "mat"):
        q = result["quad"][surf]
        # c_a was identified from this number alone...
        assert q["cor"] == pytest.approx(PAPER["quad"]["phys"][surf]["cor"], abs=1e-4)
        # ...and the rest is predicted. A one-body Hunt-Crossley problem: within 10 % of the paper.
        assert q["a_max_m_s2"] == pytest.approx(PAPER["quad"]["sim"][surf]["a_max_m_s2"], rel=0.10)
        assert q["deformation_mm"] == pytest.approx(PAPER["quad"]["fig"][surf]["deformation_mm"], rel=0.10)
        assert q["contact_time_s"] == pytest.approx(PAPER["quad"]["fig"][surf]["contact_time_s"], rel=0.10)
    # The softer mat needs less damping for its higher COR.
    assert result["c_a"]["mat"] < result["c_a"]["wall"]


def test_compliant_robot_softens_the_impact(result):
    for surf in ("wall", "mat"):
        q, a = result["quad"][surf], result["arq"][surf]
        assert a["cor"] < q["cor"] - 0.05
        assert a["a_max_m_s2"] < 0.5 * q["a_max_m_s2"]
        assert a["contact_time_s"] > 1.5 * q["contact_time_s"]
        assert a["deformation_mm"] > 1.5 * q["deformation_mm"]
    # Smaller difference between surfaces than for the rigid robot (Section V-A).
    assert abs(result["arq"]["wall"]["cor"] - result["arq"]["mat"]["cor"]) < \
        abs(result["quad"]["wall"]["cor"] - result["quad"]["mat"]["cor"])


def test_validate_cli_json_and_plots(tmp_path, capsys):
    assert main(["validate", "--json", "--plots", str(tmp_path / "figs")]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"quad", "arq", "c_a"}
    for name in ("slider_quad.png", "slider_arq.png"):
        assert (tmp_path / "figs" / name).stat().st_size > 10_000


def test_validate_cli_table(capsys):
    assert main(["validate"]) == 0
    text = capsys.readouterr().out
    assert "paper sim" in text and "paper phys" in text and "c_a wall" in text


def test_impact_sweep_cli(tmp_path, capsys):
    assert main(["impact-sweep", "--speeds", "1,6", "--json", "--plots", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["speeds_m_s"] == [1.0, 6.0]
    q, a = np.array(out["quad_a_max_m_s2"]), np.array(out["arq_a_max_m_s2"])
    assert np.all(a < q)
    assert (q - a)[1] > (q - a)[0]  # the benefit grows with speed
    assert (tmp_path / "impact_sweep.png").exists()


@pytest.mark.parametrize("argv,word", [
    (["impact-sweep", "--speeds", "0,2"], "--speeds"),
    (["impact-sweep", "--speeds", ""], "--speeds"),
])
def test_bad_input_is_one_line(argv, word, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert word in err and "\n" not in err and "Traceback" not in err


def test_plots_into_a_file_is_refused(tmp_path, capsys):
    f = tmp_path / "file.png"
    f.write_text("x")
    assert main(["validate", "--plots", str(f)]) == 2
    assert "--plots" in capsys.readouterr().err


def test_default_wall_damping_is_the_identified_one(result):
    from sim_bridge.dynamics import C_A_WALL_DEFAULT, Wall, floor

    assert result["c_a"]["wall"] == pytest.approx(C_A_WALL_DEFAULT, abs=5e-4)
    assert Wall((1, 0, 0), 1.0).c_a == floor().c_a == C_A_WALL_DEFAULT

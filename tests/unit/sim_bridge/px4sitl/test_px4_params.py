"""PX4 parameters from our robot parameters: geometry and signs against our own mixer, the deploy
files against the code, the names against the PX4 build's own parameter metadata."""
import json
import lzma
import os
from pathlib import Path

import numpy as np
import pytest

from sim_bridge.autopilot.airframe import Airframe
from sim_bridge.autopilot.mixer import effectiveness
from sim_bridge.dynamics import ARQ, QUAD
from sim_bridge.px4sitl import params as pp

T = np.diag([1.0, -1.0, -1.0])  # FLU <-> FRD


def px4_effectiveness(table: dict) -> np.ndarray:
    """PX4's ActuatorEffectivenessRotors for upward rotors: thrust ct*axis, moment ct*(p x axis) - ct*km*axis,
    axis = (0, 0, -1) FRD. Rows: Fz (FRD), Mx, My, Mz (FRD); columns: rotors 0..3 at full command."""
    cols = []
    axis = np.array([0.0, 0.0, -1.0])
    for i in range(4):
        p = np.array([table[f"CA_ROTOR{i}_PX"], table[f"CA_ROTOR{i}_PY"], table[f"CA_ROTOR{i}_PZ"]])
        ct, km = table[f"CA_ROTOR{i}_CT"], table[f"CA_ROTOR{i}_KM"]
        m = ct * np.cross(p, axis) - ct * km * axis
        cols.append([ct * axis[2], *m])
    return np.array(cols).T


@pytest.mark.parametrize("robot", [ARQ, QUAD], ids=["arq", "quad"])
def test_px4_rotor_geometry_produces_our_mixers_wrench(robot):
    table = pp.sitl_params(robot)
    ours_flu = effectiveness([robot.arm_length_m] * 4, robot.c_tau_m) * robot.max_thrust_per_motor_N
    # ours: rows (f_T along +z FLU, tau FLU); in FRD the force is -f_T along z and torques flip y, z
    ours_frd = np.vstack([-ours_flu[0], T @ ours_flu[1:]])
    assert px4_effectiveness(table) == pytest.approx(ours_frd, rel=1e-3, abs=1e-6)  # values rounded for the file


@pytest.mark.parametrize("robot", [ARQ, QUAD], ids=["arq", "quad"])
def test_hover_thrust_and_thrust_model_match_the_airframe(robot):
    table = pp.sitl_params(robot)
    assert table["THR_MDL_FAC"] == 0.0  # linear, as sim_bridge.autopilot.airframe and the companion assume
    assert table["MPC_THR_HOVER"] == pytest.approx(Airframe.from_params(robot).hover_thrust_norm, abs=1e-3)


def test_failsafes_use_px4_mains_names():
    table = {p.name: p.value for p in pp.px4_param_table(ARQ)}
    assert table["COM_OBL_RC_ACT"] in (4, 5)  # Land or Hold
    assert "COM_OBL_ACT" not in table
    assert table["COM_OF_LOSS_T"] == 1.0


def test_ev_delay_is_the_mocap_delivery_delay():
    table = pp.sitl_params(ARQ)
    assert table["EKF2_EV_DELAY"] == pytest.approx(6.5)  # 5 ms latency on a 4 ms lockstep grid
    assert table["EKF2_EV_CTRL"] == 15 and table["EKF2_HGT_REF"] == 3 and table["EKF2_GPS_CTRL"] == 0


def test_deploy_files_are_what_the_simulation_sets():
    for name, text in pp.deploy_texts().items():
        path = pp.DEPLOY_FILES[name]
        assert path.read_text() == text, f"{path} is stale: run python -m sim_bridge.px4sitl.params --write"
    robot = {"arq": ARQ, "quad": QUAD}
    for name, path in pp.DEPLOY_FILES.items():
        loaded = pp.parse_params_file(path.read_text())
        sim = pp.sitl_params(robot[name])
        assert {k: loaded[k] for k in sim} == pytest.approx(sim)


def test_param_names_exist_in_the_px4_build():
    d = os.environ.get("ARQ_PX4_DIR")
    meta = Path(d or "") / "etc" / "extras" / "parameters.json.xz"
    if not d or not meta.is_file():
        pytest.skip("no PX4 SITL build (set ARQ_PX4_DIR) with etc/extras/parameters.json.xz")
    known = {p["name"]: p for p in json.loads(lzma.decompress(meta.read_bytes()))["parameters"]}
    for p in pp.px4_param_table(ARQ):
        if p.scope is pp.Scope.PIXHAWK:
            continue  # serial-port parameters exist on boards, not in SITL
        assert p.name in known, f"{p.name} is not a parameter of this PX4"
        assert (known[p.name]["type"] == "Int32") == p.is_int, f"{p.name} type"
        lo, hi = known[p.name].get("min"), known[p.name].get("max")
        assert lo is None or p.value >= lo, p.name
        assert hi is None or p.value <= hi, p.name

"""Cross-check of the obstacle geometry against an independent engine: MuJoCo's own collision code.

MuJoCo's contact force is not Hunt-Crossley (a soft constraint with its own impedance), so a
dynamic comparison does not apply; its geometry does. With the ring's smoothing off (eps -> 0) our
penetration of the cage disk is the minimum translation that separates it from the obstacle, which
is what MuJoCo computes (mj_geomDistance, convex collision by its native CCD) for a cylinder of the
cage's radius and no height against a box or a capsule (our pole).
"""
import numpy as np
import pytest

from arq_contracts.quat import quat_to_matrix
from sim_bridge.dynamics import ARQ, Box, Pole, make_robot
from sim_bridge.dynamics.shape_contact import box_penetration, pole_penetration

mujoco = pytest.importorskip("mujoco")

R0 = ARQ.cage_radius_m
BOX = Box(center_nwu_m=(1.0, 0.5, 1.0), size_m=(0.6, 1.0, 0.8), yaw_deg=30.0)
POLE = Pole(center_xy_m=(-1.0, 0.3), radius_m=0.05, z_min_m=0.0, z_max_m=2.0)


def _model():
    half = np.asarray(BOX.size_m) / 2
    yaw = np.radians(BOX.yaw_deg) / 2
    x, y = POLE.center_xy_m
    xml = f"""
<mujoco><option ccd_tolerance="1e-12" ccd_iterations="500"><flag gravity="disable"/></option>
<worldbody>
  <geom name="box" type="box" size="{half[0]} {half[1]} {half[2]}" pos="{' '.join(map(str, BOX.center_nwu_m))}"
        quat="{np.cos(yaw)} 0 0 {np.sin(yaw)}"/>
  <geom name="pole" type="capsule" size="{POLE.radius_m}"
        fromto="{x} {y} {POLE.z_min_m + POLE.radius_m} {x} {y} {POLE.z_max_m - POLE.radius_m}"/>
  <body name="cage" mocap="true"><geom name="disk" type="cylinder" size="{R0} 1e-9"/></body>
</worldbody></mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)


def test_penetration_depth_and_normal_match_mujoco():
    model = _model()
    data = mujoco.MjData(model)
    W = make_robot(ARQ, walls=[BOX, POLE])._W
    E, half, ctr = BOX.axes_nwu, np.asarray(BOX.size_m) / 2, np.asarray(BOX.center_nwu_m)
    rng = np.random.default_rng(3)
    worst = {"box": 0.0, "pole": 0.0}
    seen = {"box": 0, "pole": 0}
    normal_checked = 0
    for k in range(3000):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        z = quat_to_matrix(q)[:, 2]
        if k % 2 == 0:
            # around the box's faces, edges (60 %) and corners
            p = rng.uniform(-1, 1, 3) * half
            i = rng.integers(3)
            p[i] = np.sign(p[i]) * half[i]
            if rng.random() < 0.6:
                j = (i + 1 + rng.integers(2)) % 3
                p[j] = np.sign(p[j]) * half[j]
            c = ctr + E.T @ p + rng.normal(size=3) * 0.08
            got, geom = box_penetration(*c, *z, R0, 1e-9, W[0]), "box"
        else:
            a = rng.uniform(0, 2 * np.pi)
            height = rng.uniform(0.05, 1.95) if rng.random() < 0.5 else rng.uniform(1.85, 2.1)
            c = np.array([-1.0 + 0.1 * np.cos(a), 0.3 + 0.1 * np.sin(a), height]) + rng.normal(size=3) * 0.05
            got, geom = pole_penetration(*c, *z, R0, 1e-9, W[1]), "pole"
        data.mocap_pos[0], data.mocap_quat[0] = c, q
        mujoco.mj_forward(model, data)
        fromto = np.zeros(6)
        mj = -mujoco.mj_geomDistance(model, data, model.geom("disk").id, model.geom(geom).id, 1.0, fromto)
        # the pole's minimum is unique while the penetration is below its radius (docs/model.md s.5)
        if max(got[0], mj) > 1e-5 and (geom == "box" or mj < 0.9 * POLE.radius_m):
            seen[geom] += 1
            worst[geom] = max(worst[geom], abs(got[0] - mj))
            if mj > 1e-3:
                # MuJoCo's witness points differ by the penetration along the contact normal (measured: within 4e-6 rad)
                sep = fromto[3:6] - fromto[0:3]
                assert abs(sep @ np.asarray(got[1:4])) / np.linalg.norm(sep) > np.cos(1e-4)
                normal_checked += 1
    assert seen["box"] > 600 and seen["pole"] > 300 and normal_checked > 500
    # measured 1.2e-8 m (box) and 1.2e-8 m (pole)
    assert worst["box"] < 1e-7 and worst["pole"] < 1e-7, worst

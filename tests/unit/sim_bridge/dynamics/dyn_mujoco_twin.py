"""The compliant robot built independently in MuJoCo: a free body plus four slide joints.

MuJoCo forms its own equations of motion (composite rigid body algorithm) from this description,
so agreement with sim_bridge.dynamics checks the Euler-Lagrange derivation, not a copy of it.
"""
from __future__ import annotations

import numpy as np

from arq_contracts.types import ARM_DIRS_FLU
from sim_bridge.dynamics import RobotParams
from sim_bridge.dynamics.state import ARM_LEN, ARM_RATE, N_STATE, OMEGA, POS, QUAT, VEL

#: Each arm's own (small) inertia about its centre, body-aligned; our I_0 includes it.
ARM_OWN_INERTIA = np.array([2e-6, 3e-6, 4e-6])


def mjcf(p: RobotParams, dt_s: float, with_wall_x_m: float | None = None, integrator: str = "RK4") -> str:
    i_body = np.diag(p.body_inertia_kg_m2) - 4 * ARM_OWN_INERTIA
    arms = []
    for j, e in enumerate(ARM_DIRS_FLU):
        cage = ""
        if with_wall_x_m is not None:
            # Cage as a sphere at the motor for the benchmark's contact (MuJoCo has no ring primitive).
            cage = f'<geom type="sphere" size="{p.cage_radius_m}" pos="0 0 0" mass="0" contype="1" conaffinity="1"/>'
        arms.append(f"""
      <body name="arm{j + 1}" pos="0 0 0">
        <joint name="l{j + 1}" type="slide" axis="{e[0]} {e[1]} {e[2]}" stiffness="{p.k_l_N_m}"
               springref="{p.arm_length_m}" damping="{p.b_l_N_s_m}" armature="0" frictionloss="0"/>
        <inertial pos="0 0 0" mass="{p.arm_mass_kg}" diaginertia="{ARM_OWN_INERTIA[0]} {ARM_OWN_INERTIA[1]} {ARM_OWN_INERTIA[2]}"/>
        {cage}
      </body>""")
    wall = ""
    flags = '<flag contact="disable"/>'
    if with_wall_x_m is not None:
        wall = f'<geom type="plane" size="5 5 0.1" pos="{with_wall_x_m} 0 0" zaxis="-1 0 0" contype="1" conaffinity="1"/>'
        flags = ""
    return f"""
<mujoco>
  <option timestep="{dt_s}" integrator="{integrator}" gravity="0 0 {-p.gravity_m_s2}">{flags}</option>
  <worldbody>
    {wall}
    <body name="main" pos="0 0 0">
      <freejoint/>
      <inertial pos="0 0 0" mass="{p.body_mass_kg}" diaginertia="{i_body[0]} {i_body[1]} {i_body[2]}"/>
      {''.join(arms)}
    </body>
  </worldbody>
</mujoco>"""


def set_state(model, data, s) -> None:
    """Copy a sim_bridge State into MuJoCo (free joint: world linear velocity, body angular velocity)."""
    data.qpos[0:3] = s.pos_nwu_m
    data.qpos[3:7] = s.q_wxyz
    data.qpos[7:11] = s.arm_length_m
    data.qvel[0:3] = s.vel_nwu_m_s
    data.qvel[3:6] = s.omega_flu_rad_s
    data.qvel[6:10] = s.arm_rate_m_s


def get_x(data) -> np.ndarray:
    """MuJoCo state in the layout of State.x."""
    x = np.zeros(N_STATE)
    x[POS] = data.qpos[0:3]
    x[VEL] = data.qvel[0:3]
    x[QUAT] = data.qpos[3:7]
    x[OMEGA] = data.qvel[3:6]
    x[ARM_LEN] = data.qpos[7:11]
    x[ARM_RATE] = data.qvel[6:10]
    return x

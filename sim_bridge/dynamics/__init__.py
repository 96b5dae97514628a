"""Multibody dynamics of ARQ (compliant arms) and Quad (rigid), with planar walls, boxes and poles.

    from sim_bridge.dynamics import ARQ, QUAD, Wall, make_robot
    robot = make_robot(ARQ, walls=[Wall((1, 0, 0), 2.75, k_c_N_m=2e5, c_a=0.2, mu=0.8)])
    s = robot.initial_state(pos_nwu_m=(0, 0, 1))
    s = robot.step(s, [3.4] * 4, 1e-3)

Frames: world NWU, body FLU, q_wxyz body -> world; SI units. docs/model.md has the equations.
"""
from sim_bridge.dynamics.contact import Contact
from sim_bridge.dynamics.params import (
    ARQ, ARQ_SLIDER, ARQ_SWEEP, BATTERY_KG, C_A_WALL_DEFAULT, MAT_K_C_N_M, QUAD, QUAD_SLIDER, QUAD_SWEEP, WALL_K_C_N_M,
    CONFIGS, RobotParams, Wall, battery_mass_from_flight_times, floor, load_params, paper_friction, params_from_dict,
)
from sim_bridge.dynamics.robot import Robot, State, make_robot
from sim_bridge.dynamics.shapes import Box, FiniteWall, Pole

__all__ = [
    "ARQ", "ARQ_SLIDER", "Box", "FiniteWall", "Pole", "ARQ_SWEEP", "BATTERY_KG", "C_A_WALL_DEFAULT", "MAT_K_C_N_M", "QUAD", "QUAD_SLIDER", "QUAD_SWEEP",
    "WALL_K_C_N_M", "Contact", "Robot", "RobotParams", "State", "Wall", "battery_mass_from_flight_times",
    "floor", "make_robot", "CONFIGS", "load_params", "paper_friction", "params_from_dict",
]

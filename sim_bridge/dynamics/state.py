"""The layout of the flat state vector x (both models, N_STATE float64), by name.

    x[POS]      p, world NWU [m]           x[VEL]       v, world NWU [m/s]
    x[QUAT]     q_wxyz, body FLU -> world  x[OMEGA]     omega, body FLU [rad/s]
    x[ARM_LEN]  arm lengths l_1..l_4 [m]   x[ARM_RATE]  dl_j/dt [m/s]

Code outside the compiled kernels indexes x only through these names (or State's accessors);
the kernels (contact, loads, rigid, compliant, integrate) keep literal indices, which numba folds,
and the layout they assume is this one (tests/unit/sim_bridge/dynamics/test_state_layout.py).
"""
from __future__ import annotations

POS = slice(0, 3)
VEL = slice(3, 6)
QUAT = slice(6, 10)
OMEGA = slice(10, 13)
ARM_LEN = slice(13, 17)
ARM_RATE = slice(17, 21)
N_STATE = 21

#: (name, slice) in vector order, for code that walks the whole layout.
FIELDS = (("pos_nwu_m", POS), ("vel_nwu_m_s", VEL), ("q_wxyz", QUAT), ("omega_flu_rad_s", OMEGA),
          ("arm_length_m", ARM_LEN), ("arm_rate_m_s", ARM_RATE))

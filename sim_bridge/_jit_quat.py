"""arq_contracts.quat made callable from the simulator's numba kernels.

The shared module is plain Python (the companion's install has no numba). Here each of its
functions is registered with numba (register_jitable: compiled in nopython mode wherever a jitted
function calls it, including the module's calls between its own functions); from Python they stay
the plain functions. Import the names from here in kernel modules, so the registration is done
before numba types the caller. Same operations in the same order: bit-identical to the interpreted
functions (tests/unit/arq_contracts/test_quat.py checks it).
"""
from __future__ import annotations

from numba.extending import register_jitable

from arq_contracts import quat as _quat

for _name in _quat.__all__:
    register_jitable(getattr(_quat, _name))

from arq_contracts.quat import (  # noqa: E402  (after the registration above)
    dcm_z, euler_of, pitch_of, q_from_euler, q_from_two_vectors, qcanonical, qconj, qmul, qnormalize, qrotate,
    qrotate_inv, quat_derivative, quat_from_matrix, quat_to_matrix, rotation_scale, tilt_of, yaw_of,
)

__all__ = list(_quat.__all__)

"""Cage-wall contact (Section III-C, generalized to any planes and several cages at once).

Geometry: each cage is a ring of radius r0 in the body x-y plane, centred on the motor at
c_j = p + l_j R e_j. Against a plane with unit normal n (pointing into the obstacle) the ring reaches
n.c_j + r0 s, s = |P n|, P = I - z_b z_b^T the projection onto the ring plane (z_b = R e_z), at the
extreme point c_j + r0 P n / s. A ring parallel to the plane (a level robot on a floor, s = 0) is
degenerate: every point is equally deep and the extreme point is undefined. We smooth the support
function instead of the point:
    d = n.c_j + r0 phi(s) - offset,   phi(s) = (sqrt(s^2 + eps^2) - eps) / (sqrt(1 + eps^2) - eps),
exact at s = 0 and s = 1 (a level robot against a vertical wall), never deeper than the ring, and
shallower by at most r0 eps (1.1 mm; the largest gap is near 4 deg of tilt from parallel).
The force acts at the point whose virtual displacement is the gradient of d,
    p_c = c_j + r0 P n / ((sqrt(1 + eps^2) - eps) sqrt(s^2 + eps^2)),
which tends to the exact extreme point for tilts >> eps rad and moves continuously to the ring
centre (where a flat ring's distributed load acts) as the ring lies flat. Because d_dot equals
n . (material velocity of p_c), the elastic force is exactly conservative: no energy is gained as
a tilted robot rocks on its cages (a force at a point that is not the gradient point would do so).

Where on the ring the wall pushes is the robot's `cage_contact_point` (RobotParams): the extreme point
above (the default), or one of two readings of the paper's eq. (13), which takes the ring point along
the arm instead (`cage_contact_eq13_scalar`; `cage_contact_at` chooses by the packed P_CPOINT).

Friction acts against the whole tangential velocity unless the wall has a `friction_axis_nwu`, which
restricts it to that one direction (eq. 14 of the paper uses e_Z only, for its vertical wall).

Force (Hunt-Crossley): d = n.p_c - offset, d_dot = n.v_c (> 0 while compressing), with v_c the
velocity of the cage's material point at p_c; f_n = max(0, k_c d^n (1 + 1.5 c_a d_dot)), i.e.
b_c = 1.5 c_a k_c, never pulling. Friction: Coulomb mu f_n against the tangential velocity,
regularized as -mu f_n v_t / sqrt(|v_t|^2 + v_eps^2) (smooth, no stick state).

Walls that are not planes (boxes, finite walls, poles: shape_contact.py) go through
`cage_contact_any`, which leaves planes to `cage_contact_scalar`.

All functions here are pure and jitted; the force on the robot is -f_n n + friction.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arq_contracts.types import ARM_DIRS_FLU
from sim_bridge._jit import kernel
from sim_bridge._jit_quat import quat_to_matrix
from sim_bridge.dynamics.shape_contact import KIND_PLANE, W_KIND, hunt_crossley_normal_N, shape_contact_scalar

# Indices into the packed parameter vector (params.pack_params).
P_MB, P_MA, P_I0, P_L, P_R0, P_CTAU, P_KL, P_BL, P_G, P_EPS, P_VEPS = 0, 1, 2, 11, 12, 13, 14, 15, 16, 17, 18
# Whole-robot inertia at full arm length and its inverse (rigid model), 3x3 row-major each.
P_ITOT, P_IINV = 20, 29
# Integrator settings, filled by Robot: model id, rtol, atol, largest step [s].
P_MODEL, P_RTOL, P_ATOL, P_HMAX = 40, 41, 42, 43
N_PARAMS = 44

#: Arm directions e_j (body FLU), rows j = 1..4 (a constant of the compiled kernels).
ARM_DIRS = ARM_DIRS_FLU
#: Sign of each rotor's yaw reaction in eq. (2)/(10): -c, +c, -c, +c.
YAW_SIGNS = np.array([-1.0, 1.0, -1.0, 1.0])


@dataclass(frozen=True)
class Contact:
    """Ground truth of one cage touching one wall.

    `force_nwu_N` is the total force the wall exerts on the robot at `point_nwu_m` (normal + friction);
    `normal_force_N` its normal magnitude (>= 0); `penetration_m` > 0.
    """

    wall_index: int
    arm: int  # 1..4
    penetration_m: float
    point_nwu_m: np.ndarray
    normal_force_N: float
    force_nwu_N: np.ndarray


@kernel
def cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@kernel(inline="always")
def cage_contact_scalar(pos, vel, R, omega_b, l_j, ldot_j, e_j, r0, eps, veps, wall):
    """Contact of one cage with one wall, allocation-free (the simulator's inner loop).

    Returns (d [m], f_n [N], force on the robot (world, 3 floats) [N], contact point (world, 3) [m],
    lever from the body origin in the body frame (3) [m]) as 11 floats; d <= 0: no contact, zeros
    (and when the cage is more than 5 cm away, d is only an upper bound of the true negative value).
    """
    n0, n1, n2 = wall[0], wall[1], wall[2]
    # Ring plane normal z_b = R e_z and the motor centre p + l_j R e_j (e_j has no z component).
    z0, z1, z2 = R[0, 2], R[1, 2], R[2, 2]
    c0 = pos[0] + l_j * (R[0, 0] * e_j[0] + R[0, 1] * e_j[1])
    c1 = pos[1] + l_j * (R[1, 0] * e_j[0] + R[1, 1] * e_j[1])
    c2 = pos[2] + l_j * (R[2, 0] * e_j[0] + R[2, 1] * e_j[1])
    dc = n0 * c0 + n1 * c1 + n2 * c2 - wall[3]
    if dc + r0 < -0.05:
        # Far from the wall (phi <= 1): skip the ring geometry; the value is only a clearance bound.
        return dc + r0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    zn = z0 * n0 + z1 * n1 + z2 * n2
    pn0, pn1, pn2 = n0 - z0 * zn, n1 - z1 * zn, n2 - z2 * zn
    root = np.sqrt(pn0 * pn0 + pn1 * pn1 + pn2 * pn2 + eps * eps)
    cn = np.sqrt(1.0 + eps * eps) - eps
    d = dc + r0 * (root - eps) / cn
    if d <= 0.0:
        return d, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    k = r0 / (cn * root)
    q0, q1, q2 = c0 + k * pn0, c1 + k * pn1, c2 + k * pn2
    w0, w1, w2 = q0 - pos[0], q1 - pos[1], q2 - pos[2]
    r0b = R[0, 0] * w0 + R[1, 0] * w1 + R[2, 0] * w2
    r1b = R[0, 1] * w0 + R[1, 1] * w1 + R[2, 1] * w2
    r2b = R[0, 2] * w0 + R[1, 2] * w1 + R[2, 2] * w2
    # Material velocity of the cage point: body motion plus the arm's slide along e_j.
    b0 = ldot_j * e_j[0] + omega_b[1] * r2b - omega_b[2] * r1b
    b1 = ldot_j * e_j[1] + omega_b[2] * r0b - omega_b[0] * r2b
    b2 = ldot_j * e_j[2] + omega_b[0] * r1b - omega_b[1] * r0b
    v0 = vel[0] + R[0, 0] * b0 + R[0, 1] * b1 + R[0, 2] * b2
    v1 = vel[1] + R[1, 0] * b0 + R[1, 1] * b1 + R[1, 2] * b2
    v2 = vel[2] + R[2, 0] * b0 + R[2, 1] * b1 + R[2, 2] * b2
    ddot = n0 * v0 + n1 * v1 + n2 * v2
    fn = hunt_crossley_normal_N(d, ddot, wall)
    a0, a1, a2 = wall[8], wall[9], wall[10]
    if a0 == 0.0 and a1 == 0.0 and a2 == 0.0:
        t0, t1, t2 = v0 - ddot * n0, v1 - ddot * n1, v2 - ddot * n2
    else:
        # Friction restricted to one tangential axis (the paper's eq. 14: e_Z on a vertical wall).
        va = v0 * a0 + v1 * a1 + v2 * a2
        t0, t1, t2 = va * a0, va * a1, va * a2
    kf = wall[6] * fn / np.sqrt(t0 * t0 + t1 * t1 + t2 * t2 + veps * veps)
    return d, fn, -fn * n0 - kf * t0, -fn * n1 - kf * t1, -fn * n2 - kf * t2, q0, q1, q2, r0b, r1b, r2b


@kernel(inline="always")
def cage_contact_any(pos, vel, R, omega_b, l_j, ldot_j, e_j, r0, eps, veps, wall):
    """cage_contact_scalar for any wall row: planes there, other shapes in shape_contact (same 11 floats)."""
    if wall[W_KIND] == KIND_PLANE:
        return cage_contact_scalar(pos, vel, R, omega_b, l_j, ldot_j, e_j, r0, eps, veps, wall)
    return shape_contact_scalar(pos, vel, R, omega_b, l_j, ldot_j, e_j, r0, eps, veps, wall)


@kernel
def cage_contact(pos, vel, R, omega_b, l_j, ldot_j, e_j, r0, eps, veps, wall):
    """cage_contact_any with arrays: (d, f_n, force (3,), point (3,), lever_b (3,)); for ground truth."""
    d, fn, f0, f1, f2, q0, q1, q2, r0b, r1b, r2b = cage_contact_any(pos, vel, R, omega_b, l_j, ldot_j, e_j,
                                                                    r0, eps, veps, wall)
    return d, fn, np.array([f0, f1, f2]), np.array([q0, q1, q2]), np.array([r0b, r1b, r2b])


# --- where on the cage the wall pushes (RobotParams.cage_contact_point; the ablation of issue 10) ------

#: Packed-parameter index of the contact-point mode and its codes (params.CageContactPoint).
P_CPOINT = 19
CPOINT_RING_EXTREME, CPOINT_EQ13_MOTOR, CPOINT_EQ13_ARM = 0.0, 1.0, 2.0


@kernel(inline="always")
def cage_contact_eq13_scalar(pos, vel, R, omega_b, l_j, ldot_j, e_j, r0, veps, wall, at_motor_height):
    """Eq. (13)'s contact of one cage with one plane, 11 floats as cage_contact_scalar.

    Eq. (13) takes the ring point along arm j, q = c_j + r0 R e_j, and its depth d = n.q - offset (the
    paper's delta = p_c.e_X - D); the rate d_dot = n.(material velocity of q) is eq. (13)'s v_c^n. Where the
    force then acts is read two ways:
    - at_motor_height False: at q itself, the point whose virtual displacement is grad d, which is what the
      paper's contact power (eq. 12, 16: P = -f_n d_dot + ...) implies; conservative, like the ring kernel;
    - at_motor_height True: at eq. (13)'s p_c = c_j + r0 ((R e_j).n) n written as a point: the motor's
      height, offset along the normal (the reading measured in docs/results.md); not the gradient point,
      so a rocking robot can gain or lose elastic energy.
    Friction opposes the tangential material velocity of the body at the point where the force acts.
    """
    n0, n1, n2 = wall[0], wall[1], wall[2]
    re0 = R[0, 0] * e_j[0] + R[0, 1] * e_j[1]
    re1 = R[1, 0] * e_j[0] + R[1, 1] * e_j[1]
    re2 = R[2, 0] * e_j[0] + R[2, 1] * e_j[1]
    c0, c1, c2 = pos[0] + l_j * re0, pos[1] + l_j * re1, pos[2] + l_j * re2
    ren = re0 * n0 + re1 * n1 + re2 * n2
    d = n0 * c0 + n1 * c1 + n2 * c2 + r0 * ren - wall[3]
    if d <= 0.0:
        return d, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    # the ring point along the arm (material): its velocity gives d_dot
    w0, w1, w2 = c0 + r0 * re0 - pos[0], c1 + r0 * re1 - pos[1], c2 + r0 * re2 - pos[2]
    qb0 = R[0, 0] * w0 + R[1, 0] * w1 + R[2, 0] * w2
    qb1 = R[0, 1] * w0 + R[1, 1] * w1 + R[2, 1] * w2
    qb2 = R[0, 2] * w0 + R[1, 2] * w1 + R[2, 2] * w2
    b0 = ldot_j * e_j[0] + omega_b[1] * qb2 - omega_b[2] * qb1
    b1 = ldot_j * e_j[1] + omega_b[2] * qb0 - omega_b[0] * qb2
    b2 = ldot_j * e_j[2] + omega_b[0] * qb1 - omega_b[1] * qb0
    v0 = vel[0] + R[0, 0] * b0 + R[0, 1] * b1 + R[0, 2] * b2
    v1 = vel[1] + R[1, 0] * b0 + R[1, 1] * b1 + R[1, 2] * b2
    v2 = vel[2] + R[2, 0] * b0 + R[2, 1] * b1 + R[2, 2] * b2
    ddot = n0 * v0 + n1 * v1 + n2 * v2
    if at_motor_height:
        q0, q1, q2 = c0 + r0 * ren * n0, c1 + r0 * ren * n1, c2 + r0 * ren * n2
        w0, w1, w2 = q0 - pos[0], q1 - pos[1], q2 - pos[2]
        r0b = R[0, 0] * w0 + R[1, 0] * w1 + R[2, 0] * w2
        r1b = R[0, 1] * w0 + R[1, 1] * w1 + R[2, 1] * w2
        r2b = R[0, 2] * w0 + R[1, 2] * w1 + R[2, 2] * w2
        b0 = ldot_j * e_j[0] + omega_b[1] * r2b - omega_b[2] * r1b
        b1 = ldot_j * e_j[1] + omega_b[2] * r0b - omega_b[0] * r2b
        b2 = ldot_j * e_j[2] + omega_b[0] * r1b - omega_b[1] * r0b
        v0 = vel[0] + R[0, 0] * b0 + R[0, 1] * b1 + R[0, 2] * b2
        v1 = vel[1] + R[1, 0] * b0 + R[1, 1] * b1 + R[1, 2] * b2
        v2 = vel[2] + R[2, 0] * b0 + R[2, 1] * b1 + R[2, 2] * b2
    else:
        q0, q1, q2 = w0 + pos[0], w1 + pos[1], w2 + pos[2]
        r0b, r1b, r2b = qb0, qb1, qb2
    fn = hunt_crossley_normal_N(d, ddot, wall)
    vn = n0 * v0 + n1 * v1 + n2 * v2
    a0, a1, a2 = wall[8], wall[9], wall[10]
    if a0 == 0.0 and a1 == 0.0 and a2 == 0.0:
        t0, t1, t2 = v0 - vn * n0, v1 - vn * n1, v2 - vn * n2
    else:
        va = v0 * a0 + v1 * a1 + v2 * a2
        t0, t1, t2 = va * a0, va * a1, va * a2
    kf = wall[6] * fn / np.sqrt(t0 * t0 + t1 * t1 + t2 * t2 + veps * veps)
    return d, fn, -fn * n0 - kf * t0, -fn * n1 - kf * t1, -fn * n2 - kf * t2, q0, q1, q2, r0b, r1b, r2b


@kernel(inline="always")
def cage_contact_at(pos, vel, R, omega_b, l_j, ldot_j, e_j, r0, eps, veps, wall, cpoint):
    """The contact for the robot's contact-point mode `cpoint` (P[P_CPOINT]) against any wall row: on a
    plane the ring's extreme point (cage_contact_scalar, the default) or one of eq. (13)'s readings
    (cage_contact_eq13_scalar); eq. (13) is written for a plane, so other shapes always take the ring
    model (shape_contact_scalar, through cage_contact_any)."""
    if cpoint == CPOINT_RING_EXTREME or wall[W_KIND] != KIND_PLANE:
        return cage_contact_any(pos, vel, R, omega_b, l_j, ldot_j, e_j, r0, eps, veps, wall)
    return cage_contact_eq13_scalar(pos, vel, R, omega_b, l_j, ldot_j, e_j, r0, veps, wall, cpoint == CPOINT_EQ13_MOTOR)


@kernel
def cage_contact_point(pos, vel, R, omega_b, l_j, ldot_j, e_j, r0, eps, veps, wall, cpoint):
    """cage_contact_at with arrays (d, f_n, force (3,), point (3,), lever_b (3,)): ground truth for any mode."""
    d, fn, f0, f1, f2, q0, q1, q2, r0b, r1b, r2b = cage_contact_at(pos, vel, R, omega_b, l_j, ldot_j, e_j, r0, eps,
                                                                   veps, wall, cpoint)
    return d, fn, np.array([f0, f1, f2]), np.array([q0, q1, q2]), np.array([r0b, r1b, r2b])


@kernel
def contact_potential(d, wall):
    """Elastic energy stored in the wall at penetration d [J]: k_c d^(n+1) / (n+1)."""
    if d <= 0.0:
        return 0.0
    return wall[4] * d ** (wall[7] + 1.0) / (wall[7] + 1.0)


@kernel
def max_penetration(x, P, W):
    """Deepest penetration [m] of any cage into any wall (negative: clearance of the closest one)."""
    R = quat_to_matrix(x[6:10])
    best = -1e300
    for j in range(4):
        for w in range(W.shape[0]):
            d = cage_contact_at(x[0:3], x[3:6], R, x[10:13], x[13 + j], x[17 + j], ARM_DIRS[j],
                                P[P_R0], P[P_EPS], P[P_VEPS], W[w], P[P_CPOINT])[0]
            if d > best:
                best = d
    return best

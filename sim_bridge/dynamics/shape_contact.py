"""Cage contact with finite obstacles: boxes (finite walls are boxes) and vertical poles.

The cage is the disk bounded by its ring (radius r0, in the body x-y plane, centred on the motor c);
its smoothed support function along a unit direction n is that of the plane kernel (contact.py),
    h(n) = n.c + r0 phi(|P n|),    gradient point p(n) = c + r0 P n / (cn sqrt(|P n|^2 + eps^2)).
A plane with normal n and offset o is penetrated by d = h(n) - o. A convex obstacle K is
penetrated along n by its separating-axis overlap O(n) = h(n) - g(n), g(n) = min_{y in K} n.y
(the plane through K's extreme point y*(n) against n is K's tangent plane there). The penetration is
    d = min over n in S of O(n),
the minimum translation that separates the disk from K when S holds every direction (for S a fixed
set, d is a continuous function of the state). Where the minimizing n* is unique, Danskin's theorem
gives the gradient of d: that of O(n*) at n* held fixed, which is the plane kernel's gradient for
the tangent plane (n*, g(n*)). So the contact is the plane contact with the tangent plane at n*:
the force acts along n* at the gradient point p(n*), d_dot = n* . (material velocity there), and
the elastic force is exactly conservative, as for planes.

S per shape:
- box (6 faces, 12 edges): the 6 face normals (O is then the plane formula for the face's plane:
  far from the edges a finite wall is the infinite plane); each edge's quarter circle of
  directions between its two faces' normals (a one-dimensional minimization, scanned for brackets
  and refined by safeguarded Newton); and the ring's own normal +-z_b (the disk's face against an
  edge or a corner: there the gradient point is K's extreme vertex projected onto the disk's plane).
  Left out: directions strictly inside a corner's cone. For a flat disk O has no local minimum
  there (its Hessian has a negative eigenvalue -O along z_b) except within the smoothing band of
  z_b, where the error is below r0 eps (docs/model.md).
- pole: the set of points within `radius` of a vertical segment (a cylinder with hemispherical
  ends): every direction; the horizontal circle (the cylinder) and the two hemispheres (the ends)
  are each strictly convex problems for penetrations below the radius (Hessian >= radius - d),
  solved by Newton from the direction from the ring centre to the axis.

Packed rows (params.pack_walls): columns 0..10 as for planes (0..3 unused), W_KIND the kind, then
the geometry at the W_* columns below. All functions are pure and jitted.
"""
from __future__ import annotations

import numpy as np

from sim_bridge._jit import kernel

#: Column of the shape kind in a packed wall row (0 plane, 1 box, 2 pole).
W_KIND = 11
KIND_PLANE, KIND_BOX, KIND_POLE = 0, 1, 2
#: 12..14 box centre / pole segment midpoint (world NWU) [m].
W_CTR = 12
#: 15..23 box axes E_1, E_2, E_3 (rows, world, orthonormal right-handed).
W_AXES = 15
#: 24..26 box half sizes along E_i [m]; pole: segment half length, radius, 0.
W_HALF = 24
#: 27..32 box face offsets, faces with inward normals +E_1, -E_1, +E_2, -E_2, +E_3, -E_3:
#: sigma E_i . x = offset on the face, free space below.
W_FACE_OFF = 27
N_WALL_COLS = 33

#: Edge scan: uniform intervals over the quarter circle (plus samples around the ring's flat direction).
_N_SCAN = 12


@kernel(inline="always")
def hunt_crossley_normal_N(d, ddot, wall):
    """Hunt-Crossley normal force [N] at penetration d > 0 [m] and penetration rate ddot [m/s] of a packed
    wall row: f_n = max(0, k_c d^n (1 + 1.5 c_a d_dot)), never pulling. The one expression every contact
    kernel uses (the plane ring, eq. 13's readings, the shapes), in one operation order."""
    fn = wall[4] * d ** wall[7] * (1.0 + 1.5 * wall[5] * ddot)
    if fn < 0.0:
        fn = 0.0
    return fn


@kernel(inline="always")
def shape_distance(x, y, z, wall):
    """Distance [m] from the point (x, y, z) to a box or pole row (0 inside): a cage centred farther than
    its radius from the shape cannot touch it."""
    t0, t1, t2 = x - wall[W_CTR], y - wall[W_CTR + 1], z - wall[W_CTR + 2]
    if wall[W_KIND] == KIND_BOX:
        E = wall[W_AXES:W_AXES + 9]
        q0 = E[0] * t0 + E[1] * t1 + E[2] * t2
        q1 = E[3] * t0 + E[4] * t1 + E[5] * t2
        q2 = E[6] * t0 + E[7] * t1 + E[8] * t2
        q0 -= min(max(q0, -wall[W_HALF]), wall[W_HALF])
        q1 -= min(max(q1, -wall[W_HALF + 1]), wall[W_HALF + 1])
        q2 -= min(max(q2, -wall[W_HALF + 2]), wall[W_HALF + 2])
        return np.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
    over = max(abs(t2) - wall[W_HALF], 0.0)
    return max(np.sqrt(t0 * t0 + t1 * t1 + over * over) - wall[W_HALF + 1], 0.0)


@kernel(inline="always")
def _face_overlap(c0, c1, c2, z0, z1, z2, n0, n1, n2, off, r0, eps):
    """The plane kernel's penetration of the smoothed ring into the plane n.x = off and its gradient
    point, with the same operations in the same order (so a box face is the plane to the last bit)."""
    dc = n0 * c0 + n1 * c1 + n2 * c2 - off
    zn = z0 * n0 + z1 * n1 + z2 * n2
    pn0, pn1, pn2 = n0 - z0 * zn, n1 - z1 * zn, n2 - z2 * zn
    root = np.sqrt(pn0 * pn0 + pn1 * pn1 + pn2 * pn2 + eps * eps)
    cn = np.sqrt(1.0 + eps * eps) - eps
    d = dc + r0 * (root - eps) / cn
    k = r0 / (cn * root)
    return d, c0 + k * pn0, c1 + k * pn1, c2 + k * pn2


@kernel(inline="always")
def _arc_slope(W1, W2, Z1, Z2, r0c, eps, a):
    """First and second derivative in a of O(a) = W1 cos a + W2 sin a + r0c (sqrt(1 - zeta^2 + eps^2) - eps),
    zeta = Z1 cos a + Z2 sin a: the overlap along n(a) = cos a u1 + sin a u2 (W, Z: components of
    c - y and of z_b on u1, u2; r0c = r0 / cn)."""
    ca, sa = np.cos(a), np.sin(a)
    ze = Z1 * ca + Z2 * sa
    zp = -Z1 * sa + Z2 * ca
    S = np.sqrt(1.0 - ze * ze + eps * eps)
    g = -W1 * sa + W2 * ca - r0c * ze * zp / S
    h = -W1 * ca - W2 * sa - r0c * ((zp * zp - ze * ze) / S + (ze * zp) ** 2 / (S * S * S))
    return g, h


@kernel(inline="always")
def _arc_value(W1, W2, Z1, Z2, r0c, eps, a):
    ca, sa = np.cos(a), np.sin(a)
    ze = Z1 * ca + Z2 * sa
    return W1 * ca + W2 * sa + r0c * (np.sqrt(1.0 - ze * ze + eps * eps) - eps)


@kernel
def arc_min(W1, W2, Z1, Z2, r0c, eps, lo, hi):
    """(min of O over [lo, hi], its argument): O as in _arc_slope.

    O' is sampled on a uniform grid and around the ring's flat directions (where zeta = +-|Z|, O
    can bend within a few eps); each sign change from - to + is refined by safeguarded Newton.
    The endpoints and every sample are candidates too.
    """
    zz = np.sqrt(Z1 * Z1 + Z2 * Z2)
    # the ring's flat directions: where |zeta| is largest; the bend is max(|P n|, eps) / |Z| wide
    n_extra = 0
    extra = np.empty(14)
    if zz > 1e-12:
        az = np.arctan2(Z2, Z1)
        w = max(np.sqrt(max(1.0 - zz * zz, 0.0)), eps) / zz
        for base in (az, az + np.pi, az - np.pi):
            if lo - 4.0 * w < base < hi + 4.0 * w:
                for f in (-4.0, -2.0, -1.0, 0.0, 1.0, 2.0, 4.0):
                    t = base + f * w
                    if lo < t < hi and n_extra < 14:
                        extra[n_extra] = t
                        n_extra += 1
    m = _N_SCAN + 1 + n_extra
    xs = np.empty(m)
    for i in range(_N_SCAN + 1):
        xs[i] = lo + (hi - lo) * i / _N_SCAN
    for i in range(n_extra):
        xs[_N_SCAN + 1 + i] = extra[i]
    xs.sort()
    best = np.inf
    best_a = lo
    g_prev = 0.0
    for i in range(m):
        a = xs[i]
        v = _arc_value(W1, W2, Z1, Z2, r0c, eps, a)
        if v < best:
            best, best_a = v, a
        g, _ = _arc_slope(W1, W2, Z1, Z2, r0c, eps, a)
        if i > 0 and g_prev < 0.0 < g:
            l, r = xs[i - 1], a
            x = 0.5 * (l + r)
            for _ in range(60):
                gx, hx = _arc_slope(W1, W2, Z1, Z2, r0c, eps, x)
                if gx < 0.0:
                    l = x
                else:
                    r = x
                xn = x - gx / hx if hx > 0.0 else 0.5 * (l + r)
                if not l < xn < r:
                    xn = 0.5 * (l + r)
                done = abs(xn - x) <= 1e-15 * (1.0 + abs(x)) or r - l <= 1e-15 * (1.0 + abs(x))
                x = xn
                if done:
                    break
            v = _arc_value(W1, W2, Z1, Z2, r0c, eps, x)
            if v < best:
                best, best_a = v, x
        g_prev = g
    return best, best_a


@kernel
def box_penetration(c0, c1, c2, z0, z1, z2, r0, eps, wall):
    """(d, n (3), gradient point (3)) of the cage disk centred at c with normal z against a box row.

    d <= 0: no contact (then only an upper bound of the negative value; n and the point are zeros).
    """
    t0, t1, t2 = c0 - wall[W_CTR], c1 - wall[W_CTR + 1], c2 - wall[W_CTR + 2]
    E = wall[W_AXES:W_AXES + 9]
    # box-frame coordinates of c and z_b
    cb0 = E[0] * t0 + E[1] * t1 + E[2] * t2
    cb1 = E[3] * t0 + E[4] * t1 + E[5] * t2
    cb2 = E[6] * t0 + E[7] * t1 + E[8] * t2
    h0, h1, h2 = wall[W_HALF], wall[W_HALF + 1], wall[W_HALF + 2]
    q0 = cb0 - min(max(cb0, -h0), h0)
    q1 = cb1 - min(max(cb1, -h1), h1)
    q2 = cb2 - min(max(cb2, -h2), h2)
    dist = np.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
    if dist > r0:
        # every point of the disk is within r0 of c: clear of the box
        return r0 - dist, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    best = np.inf
    bn0 = bn1 = bn2 = bp0 = bp1 = bp2 = 0.0
    for f in range(6):
        i = f // 2
        sg = 1.0 if f % 2 == 0 else -1.0
        n0, n1, n2 = sg * E[3 * i], sg * E[3 * i + 1], sg * E[3 * i + 2]
        d, p0, p1, p2 = _face_overlap(c0, c1, c2, z0, z1, z2, n0, n1, n2, wall[W_FACE_OFF + f], r0, eps)
        if d < best:
            best, bn0, bn1, bn2, bp0, bp1, bp2 = d, n0, n1, n2, p0, p1, p2
    if best <= 0.0:
        return best, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    cn = np.sqrt(1.0 + eps * eps) - eps
    r0c = r0 / cn
    cb = (cb0, cb1, cb2)
    hh = (h0, h1, h2)
    for i in range(3):
        for j in range(i + 1, 3):
            for si in (1.0, -1.0):
                for sj in (1.0, -1.0):
                    # the edge where the faces with inward normals si E_i and sj E_j meet
                    ei0 = cb[i] + si * hh[i]
                    ej0 = cb[j] + sj * hh[j]
                    # a better minimum inside this edge's arc has its gradient point within
                    # best + r0 eps / cn of the edge line, and that point is within r0 / cn of c
                    if ei0 * ei0 + ej0 * ej0 > (r0c * (1.0 + eps) + best) ** 2:
                        continue
                    u10, u11, u12 = si * E[3 * i], si * E[3 * i + 1], si * E[3 * i + 2]
                    u20, u21, u22 = sj * E[3 * j], sj * E[3 * j + 1], sj * E[3 * j + 2]
                    # (c - y_e) on u1, u2 with y_e on the edge line
                    W1 = ei0 * si
                    W2 = ej0 * sj
                    Z1 = u10 * z0 + u11 * z1 + u12 * z2
                    Z2 = u20 * z0 + u21 * z1 + u22 * z2
                    v, a = arc_min(W1, W2, Z1, Z2, r0c, eps, 0.0, 0.5 * np.pi)
                    if v < best:
                        ca, sa = np.cos(a), np.sin(a)
                        n0, n1, n2 = ca * u10 + sa * u20, ca * u11 + sa * u21, ca * u12 + sa * u22
                        # the plane through the edge with normal n: offset n . y_e
                        off = (n0 * c0 + n1 * c1 + n2 * c2) - (ca * W1 + sa * W2)
                        d, p0, p1, p2 = _face_overlap(c0, c1, c2, z0, z1, z2, n0, n1, n2, off, r0, eps)
                        best, bn0, bn1, bn2, bp0, bp1, bp2 = d, n0, n1, n2, p0, p1, p2
    # the disk's own normal: O(s z_b) = s z_b.(c - ctr) + sum_i h_i |z_i| (the flat ring adds nothing)
    zb0 = E[0] * z0 + E[1] * z1 + E[2] * z2
    zb1 = E[3] * z0 + E[4] * z1 + E[5] * z2
    zb2 = E[6] * z0 + E[7] * z1 + E[8] * z2
    zc = zb0 * cb0 + zb1 * cb1 + zb2 * cb2
    oz = h0 * abs(zb0) + h1 * abs(zb1) + h2 * abs(zb2) - abs(zc)
    # (a face wins a tie: a level disk on a face is the face's contact, at the face's gradient point)
    if oz < best - 1e-12:
        s = -1.0 if zc > 0.0 else 1.0
        # the box's extreme point against n = s z_b (where a component vanishes: nearest to c)
        y0 = -h0 * np.sign(s * zb0) if zb0 != 0.0 else min(max(cb0, -h0), h0)
        y1 = -h1 * np.sign(s * zb1) if zb1 != 0.0 else min(max(cb1, -h1), h1)
        y2 = -h2 * np.sign(s * zb2) if zb2 != 0.0 else min(max(cb2, -h2), h2)
        yw0 = wall[W_CTR] + E[0] * y0 + E[3] * y1 + E[6] * y2
        yw1 = wall[W_CTR + 1] + E[1] * y0 + E[4] * y1 + E[7] * y2
        yw2 = wall[W_CTR + 2] + E[2] * y0 + E[5] * y1 + E[8] * y2
        # the force acts along z_b through that point: on the disk's plane
        lam = (c0 - yw0) * z0 + (c1 - yw1) * z1 + (c2 - yw2) * z2
        best, bn0, bn1, bn2 = oz, s * z0, s * z1, s * z2
        bp0, bp1, bp2 = yw0 + lam * z0, yw1 + lam * z1, yw2 + lam * z2
    if best <= 0.0:
        return best, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    return best, bn0, bn1, bn2, bp0, bp1, bp2


@kernel
def _sphere_min(c0, c1, c2, z0, z1, z2, s0, s1, s2, rho, r0, eps, n0, n1, n2):
    """Riemannian Newton for min over unit n of n.(c - s) + rho + r0 phi(|P n|) from n: (O, n (3), point (3)).

    The Hessian on the sphere is k (P - P n n^T P / (|P n|^2 + eps^2)) + (rho - mu) >= rho - mu > 0
    (mu ~ the penetration), so the minimum is unique while the penetration is below rho.
    """
    cn = np.sqrt(1.0 + eps * eps) - eps
    for _ in range(50):
        zn = z0 * n0 + z1 * n1 + z2 * n2
        pn0, pn1, pn2 = n0 - z0 * zn, n1 - z1 * zn, n2 - z2 * zn
        rr = pn0 * pn0 + pn1 * pn1 + pn2 * pn2 + eps * eps
        k = r0 / (cn * np.sqrt(rr))
        g0, g1, g2 = c0 + k * pn0 - s0, c1 + k * pn1 - s1, c2 + k * pn2 - s2
        mu = n0 * g0 + n1 * g1 + n2 * g2
        # tangent basis
        if abs(n0) < 0.7:
            a0, a1, a2 = 0.0, -n2, n1
        else:
            a0, a1, a2 = n2, 0.0, -n0
        na = np.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        a0, a1, a2 = a0 / na, a1 / na, a2 / na
        b0, b1, b2 = n1 * a2 - n2 * a1, n2 * a0 - n0 * a2, n0 * a1 - n1 * a0
        G1 = a0 * g0 + a1 * g1 + a2 * g2
        G2 = b0 * g0 + b1 * g1 + b2 * g2
        za = z0 * a0 + z1 * a1 + z2 * a2
        zb = z0 * b0 + z1 * b1 + z2 * b2
        pa = pn0 * a0 + pn1 * a1 + pn2 * a2
        pb = pn0 * b0 + pn1 * b1 + pn2 * b2
        H11 = k * (1.0 - za * za - pa * pa / rr) - mu
        H22 = k * (1.0 - zb * zb - pb * pb / rr) - mu
        H12 = k * (-za * zb - pa * pb / rr)
        det = H11 * H22 - H12 * H12
        if H11 > 0.0 and det > 0.0:
            d1 = -(H22 * G1 - H12 * G2) / det
            d2 = -(H11 * G2 - H12 * G1) / det
        else:
            sc = max(abs(H11) + abs(H12), abs(H22) + abs(H12), 1e-9)
            d1, d2 = -G1 / sc, -G2 / sc
        step = np.sqrt(d1 * d1 + d2 * d2)
        if step > 0.3:
            d1, d2 = d1 * 0.3 / step, d2 * 0.3 / step
        m0, m1, m2 = n0 + d1 * a0 + d2 * b0, n1 + d1 * a1 + d2 * b1, n2 + d1 * a2 + d2 * b2
        nm = np.sqrt(m0 * m0 + m1 * m1 + m2 * m2)
        n0, n1, n2 = m0 / nm, m1 / nm, m2 / nm
        if step < 1e-15:
            break
    off = n0 * s0 + n1 * s1 + n2 * s2 - rho
    d, p0, p1, p2 = _face_overlap(c0, c1, c2, z0, z1, z2, n0, n1, n2, off, r0, eps)
    return d, n0, n1, n2, p0, p1, p2


@kernel
def pole_penetration(c0, c1, c2, z0, z1, z2, r0, eps, wall):
    """(d, n (3), gradient point (3)) of the cage disk centred at c with normal z against a pole row.

    d <= 0: no contact (then only an upper bound of the negative value; n and the point are zeros).
    """
    ax, ay, az = wall[W_CTR], wall[W_CTR + 1], wall[W_CTR + 2]
    half, rho = wall[W_HALF], wall[W_HALF + 1]
    wx, wy, wz = c0 - ax, c1 - ay, c2 - az
    rh = np.sqrt(wx * wx + wy * wy)
    over = max(abs(wz) - half, 0.0)
    dist = np.sqrt(rh * rh + over * over) - rho
    if dist > r0:
        return r0 - dist, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    # the cylinder: directions in the horizontal plane, around the one from c towards the axis
    if rh > 1e-12:
        u10, u11 = -wx / rh, -wy / rh
    else:
        u10, u11 = 1.0, 0.0
    u20, u21 = -u11, u10
    cn = np.sqrt(1.0 + eps * eps) - eps
    W1 = u10 * wx + u11 * wy
    W2 = u20 * wx + u21 * wy
    v, a = arc_min(W1, W2, u10 * z0 + u11 * z1, u20 * z0 + u21 * z1, r0 / cn, eps, -0.5 * np.pi, 0.5 * np.pi)
    ca, sa = np.cos(a), np.sin(a)
    n0, n1 = ca * u10 + sa * u20, ca * u11 + sa * u21
    off = n0 * ax + n1 * ay - rho
    d, p0, p1, p2 = _face_overlap(c0, c1, c2, z0, z1, z2, n0, n1, 0.0, off, r0, eps)
    n2 = 0.0
    # (that is the overlap along a horizontal direction, so an upper bound of d anywhere; it is d when
    # the gradient point lies beside the segment, otherwise an end's hemisphere has the minimum)
    # the ends' hemispheres, when the disk can reach past the segment's end
    reach = r0 * (1.0 + eps) / cn + rho
    for top in (True, False):
        sz = az + half if top else az - half
        if (c2 - sz) * (1.0 if top else -1.0) < -reach:
            continue
        m0, m1, m2 = ax - c0, ay - c1, sz - c2
        nm = np.sqrt(m0 * m0 + m1 * m1 + m2 * m2)
        zs = 1.0 if z0 * m0 + z1 * m1 + z2 * m2 >= 0.0 else -1.0
        # Newton from the direction to the end's centre and from the disk's normal towards it (a disk
        # facing the end touches it near its face)
        for start in range(2):
            if start == 0:
                if nm < 1e-12:
                    continue
                s0, s1, s2 = m0 / nm, m1 / nm, m2 / nm
            else:
                s0, s1, s2 = zs * z0, zs * z1, zs * z2
            ds, t0, t1, t2, q0, q1, q2 = _sphere_min(c0, c1, c2, z0, z1, z2, ax, ay, sz, rho, r0, eps, s0, s1, s2)
            # a hemisphere's own directions point into its end: down for the top, up for the bottom
            if ds < d and ((t2 < 0.0) if top else (t2 > 0.0)):
                d, n0, n1, n2, p0, p1, p2 = ds, t0, t1, t2, q0, q1, q2
    if d <= 0.0:
        return d, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    return d, n0, n1, n2, p0, p1, p2


@kernel
def shape_contact_scalar(pos, vel, R, omega_b, l_j, ldot_j, e_j, r0, eps, veps, wall):
    """contact.cage_contact_scalar for a box or pole row: the same 11 floats, the same force law.

    Friction with a friction axis a acts along its part tangent at the contact, a - (a.n) n
    (all of a on a surface it lies in, as for planes; none where a is the normal).
    """
    z0, z1, z2 = R[0, 2], R[1, 2], R[2, 2]
    c0 = pos[0] + l_j * (R[0, 0] * e_j[0] + R[0, 1] * e_j[1])
    c1 = pos[1] + l_j * (R[1, 0] * e_j[0] + R[1, 1] * e_j[1])
    c2 = pos[2] + l_j * (R[2, 0] * e_j[0] + R[2, 1] * e_j[1])
    if wall[W_KIND] == KIND_BOX:
        d, n0, n1, n2, q0, q1, q2 = box_penetration(c0, c1, c2, z0, z1, z2, r0, eps, wall)
    else:
        d, n0, n1, n2, q0, q1, q2 = pole_penetration(c0, c1, c2, z0, z1, z2, r0, eps, wall)
    if d <= 0.0:
        return d, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    # from here on the plane kernel's operations, with the tangent plane's normal and point (written
    # out again rather than shared, so the plane kernel stays as it was: seeded runs do not move)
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
    ddot = n0 * v0 + n1 * v1 + n2 * v2
    fn = hunt_crossley_normal_N(d, ddot, wall)
    a0, a1, a2 = wall[8], wall[9], wall[10]
    if a0 == 0.0 and a1 == 0.0 and a2 == 0.0:
        t0, t1, t2 = v0 - ddot * n0, v1 - ddot * n1, v2 - ddot * n2
    else:
        an = a0 * n0 + a1 * n1 + a2 * n2
        a0, a1, a2 = a0 - an * n0, a1 - an * n1, a2 - an * n2
        va = v0 * a0 + v1 * a1 + v2 * a2
        t0, t1, t2 = va * a0, va * a1, va * a2
    kf = wall[6] * fn / np.sqrt(t0 * t0 + t1 * t1 + t2 * t2 + veps * veps)
    return d, fn, -fn * n0 - kf * t0, -fn * n1 - kf * t1, -fn * n2 - kf * t2, q0, q1, q2, r0b, r1b, r2b

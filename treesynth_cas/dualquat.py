"""Dual-quaternion algebra, written once for every scalar type.

Every function here takes and returns plain tuples of scalars and uses only
``+``, ``-``, ``*`` and ``/`` on them (``cos``/``sin`` are passed in where a
motion needs them), so the same code runs on floats, ``fractions``/sympy
rationals, CasADi ``SX``/``MX`` symbols and the modular forward-mode numbers of
:mod:`treesynth_cas.counts`.

Conventions (DESIGN.md section 1): a dual quaternion is
``(w, x, y, z, dw, dx, dy, dz)``, real part first, each part scalar first,
Hamilton product; a line ``(s, s0)`` is the dual quaternion
``S = (0, s) + eps (0, s0)``.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

Scalar = Any
Vec3 = tuple
Quat = tuple
DualQuat = tuple


def dot(a: Sequence, b: Sequence) -> Scalar:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a: Sequence, b: Sequence) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0])


def scale(k: Scalar, a: Sequence) -> tuple:
    return tuple(k * v for v in a)


def add(a: Sequence, b: Sequence) -> tuple:
    return tuple(u + v for u, v in zip(a, b))


def sub(a: Sequence, b: Sequence) -> tuple:
    return tuple(u - v for u, v in zip(a, b))


def stereographic(a: Scalar, b: Scalar) -> Vec3:
    """Unit vector from two coordinates (inverse stereographic projection).

    Rational in ``(a, b)``, so exact arithmetic keeps exactly unit directions.
    """
    n = 1 + a * a + b * b
    return (2 * a / n, 2 * b / n, (1 - a * a - b * b) / n)


def qmul(p: Sequence, q: Sequence) -> Quat:
    """Hamilton product of quaternions ``(w, x, y, z)``."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return (pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw)


def qconj(q: Sequence) -> Quat:
    return (q[0], -q[1], -q[2], -q[3])


def dqmul(A: Sequence, B: Sequence) -> DualQuat:
    """Product of dual quaternions: ``(a + eps a')(b + eps b') = ab + eps (ab' + a'b)``."""
    a, ad = A[:4], A[4:]
    b, bd = B[:4], B[4:]
    return qmul(a, b) + add(qmul(a, bd), qmul(ad, b))


def dqconj(A: Sequence) -> DualQuat:
    """Quaternion conjugate of both parts; the inverse of a unit dual quaternion."""
    return qconj(A[:4]) + qconj(A[4:])


def dqprod(factors: Sequence[Sequence], one: Scalar = 1) -> DualQuat:
    out: DualQuat = (one, 0 * one, 0 * one, 0 * one, 0 * one, 0 * one, 0 * one, 0 * one)
    for f in factors:
        out = dqmul(out, f)
    return out


def line(s: Sequence, s0: Sequence) -> DualQuat:
    """The line ``(s, s0)`` as the pure dual quaternion ``(0, s) + eps (0, s0)``."""
    z = 0 * s[0]
    return (z, s[0], s[1], s[2], z, s0[0], s0[1], s0[2])


def screw_motion(s: Sequence, s0: Sequence, c: Scalar, sn: Scalar, d: Scalar = None) -> DualQuat:
    """Rotation about the line ``(s, s0)`` followed by a slide ``d`` along ``s``.

    ``c + sn S`` is the rotation: ``(cos(theta/2), sin(theta/2))`` gives
    ``exp(theta/2 S)`` for a unit line, ``(1, tan(theta/2))`` the same motion
    up to scale (a rational form used by the exact counts).  The slide is
    ``1 + eps (d/2)(0, s)``; the two commute because they share the axis.
    This is the revolute (``d`` None), prismatic (``c = 1, sn = 0``), helical
    (``d = h theta``) and cylindrical motion of DESIGN.md section 1.
    """
    z = 0 * c
    rot = (c, sn * s[0], sn * s[1], sn * s[2], z, sn * s0[0], sn * s0[1], sn * s0[2])
    if d is None:
        return rot
    half = d / 2
    slide = (1 + z, z, z, z, z, half * s[0], half * s[1], half * s[2])
    return dqmul(rot, slide)


def from_rotation_translation(q: Sequence, t: Sequence) -> DualQuat:
    """``r + eps 1/2 t r`` for rotation quaternion ``r`` and translation ``t``."""
    z = 0 * q[0]
    tq = qmul((z, t[0], t[1], t[2]), q)
    return tuple(q) + tuple(v / 2 for v in tq)


def translation(A: Sequence) -> Vec3:
    """Translation of a unit dual quaternion: ``t = 2 d r*``."""
    tq = qmul(A[4:], qconj(A[:4]))
    return (2 * tq[1], 2 * tq[2], 2 * tq[3])


def vector_residual(Q: Sequence, P: Sequence) -> tuple:
    """The six vector components of ``Q (x) conj(P)``.

    Zero exactly when ``Q = +-P`` for unit dual quaternions, so the design
    equations do not have to pick a sign for each target (DESIGN.md section 5).
    """
    E = dqmul(Q, dqconj(P))
    return (E[1], E[2], E[3], E[5], E[6], E[7])


def quat_from_matrix(R):
    """A rotation matrix (numbers) -> its unit quaternion, scalar first, by Shepperd's
    method (stable for every rotation: the largest of the four terms divides)."""
    import numpy as np
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = [0.0] * 4
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    return np.array(q)

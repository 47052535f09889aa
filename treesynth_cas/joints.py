"""The joint catalogue: one registry read by the grammar, the counts and the equations.

Each joint type of Table 2 is described once: the primitive screws it is made
of (R revolute, P prismatic, H helical), the constraints that tie those screws
together, and a *generic placement*: a map from free coordinates to the
primitive screws of one placement of the joint.  The map may use more
coordinates than the joint has structural parameters (a line through a point
``p`` uses 3 coordinates for the point where 2 matter); the counts take ranks,
so redundant coordinates cost nothing and the structural-parameter count is
derived, never typed in.

The T joint is taken to be the universal (Hooke) joint: two revolute axes that
meet at right angles.  Its derived row differs from the printed Table 2 row,
see docs in README.md and ``tests/test_counts.py``.
"""

from __future__ import annotations

from typing import Callable, Sequence

from . import dualquat as dq
from .records import field, record


@record(frozen=True)
class Screw:
    """One primitive screw of a placed joint: kind, line ``(s, s0)``, pitch (H only)."""

    kind: str
    s: tuple
    s0: tuple
    pitch: object = None

    def twist(self) -> tuple:
        """The screw as an element ``(w; v)`` of se(3) (Eqs. 6-7)."""
        if self.kind == "P":
            z = 0 * self.s[0]
            return (z, z, z) + tuple(self.s)
        if self.kind == "H":
            return tuple(self.s) + dq.add(self.s0, dq.scale(self.pitch, self.s))
        return tuple(self.s) + tuple(self.s0)


def _line_through(s, p) -> tuple:
    return s, dq.cross(p, s)


def _place_R(c):
    s, s0 = _line_through(dq.stereographic(c[0], c[1]), c[2:5])
    return [Screw("R", s, s0)]


def _place_P(c):
    s = dq.stereographic(c[0], c[1])
    z = 0 * c[0]
    return [Screw("P", s, (z, z, z))]


def _place_H(c):
    s, s0 = _line_through(dq.stereographic(c[0], c[1]), c[2:5])
    return [Screw("H", s, s0, pitch=c[5])]


def _place_C(c):
    s, s0 = _line_through(dq.stereographic(c[0], c[1]), c[2:5])
    return [Screw("R", s, s0), Screw("P", s, s0)]


def _place_T(c):
    # Hooke joint: the second axis is perpendicular to the first by construction.
    p = c[0:3]
    s1 = dq.stereographic(c[3], c[4])
    s2 = dq.cross(s1, c[5:8])
    return [Screw("R", *_line_through(s1, p)), Screw("R", *_line_through(s2, p))]


def _planar(u, v, n, point):
    # Planar joint: slides along u and v, then a rotation about n through point
    z = 0 * point[0]
    return [Screw("P", u, (z, z, z)), Screw("P", v, (z, z, z)),
            Screw("R", *_line_through(n, point))]


def _place_E(c):
    u = dq.stereographic(c[0], c[1])
    v = dq.cross(u, c[2:5])
    return _planar(u, v, dq.cross(u, v), c[5:8])


def _place_E_on(n, p, c):
    # its normal set by a design constraint: the slides span the plane normal to n
    u = dq.cross(n, c[2:5])
    return _planar(u, dq.cross(n, u), n, c[5:8])


def _place_S(c):
    p = c[0:3]
    return [Screw("R", *_line_through(c[3 + 3 * i:6 + 3 * i], p)) for i in range(3)]


# -- how each joint enters the design equations (Eq. 35) ---------------------------
#
# A model names the joint's structural unknowns (vectors of 3 or scalars), the
# values it takes at each position, its motion from the reference position as a
# dual quaternion (exp form, DESIGN.md section 1), the constraints that hold for
# every valid placement (|s| = 1, s.s0 = 0 for a line, plus the joint's own),
# and the conversion to and from the primitive screws of the solutions format.
# The gauge of a joint (what does not change its motion) is fixed here, so that
# its unknowns minus its constraints are exactly its rank-derived ns.

_AXES = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def _rot(s, s0, theta, cos, sin, d=None):
    return dq.screw_motion(s, s0, cos(theta / 2), sin(theta / 2), d)


def _line_dq(s, s0):
    """(s, s0) as the pure dual quaternion (0, s) + eps (0, s0): a joint's twist per unit rate."""
    z = 0 * s0[0]
    return (z, s[0] + z, s[1] + z, s[2] + z, z, s0[0], s0[1], s0[2])


def _line_constraints(s, s0):
    return [dq.dot(s, s) - 1, dq.dot(s, s0)]


def _unit(rng, n=3):
    v = rng.normal(size=n)
    return v / (v @ v) ** 0.5


def _plane_basis(n):
    """An orthonormal basis (u, v) of the plane normal to unit n (numbers only)."""
    import numpy as np
    n = np.asarray(n, dtype=float)
    a = np.eye(3)[int(np.argmin(abs(n)))]
    u = np.cross(n, a)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


class Model:
    """The design-equation side of a joint type."""

    unknowns: tuple = ()          # (name, size) of the structural unknowns
    per_position: int = 1         # values at each position k = 2..m
    # (direction, moment or None, the values that change sign with the line): the
    # same line is (s, s0, v) and (-s, -s0, -v); a direction alone flips with its values
    lines: tuple = ()
    angles: tuple = ()            # values that are angles, equal modulo 2 pi

    def motion(self, u: dict, q: Sequence, cos, sin):
        raise NotImplementedError

    def rate_screws(self, u: dict):
        """The joint's own twist per unit rate of each value, as pure dual quaternions
        (8 numbers), where they do not move with the values (one axis: R, P, H, C): then
        2 dM/dt conj(M) = sum_j qdot_j S_j and its derivative sum_j qddot_j S_j.  None: the
        twist is taken from :meth:`motion` by forward derivatives (equations/rates.py)."""
        return None

    def constraints(self, u: dict) -> list:
        return []

    def position_constraints(self, u: dict, q: Sequence) -> list:
        return []

    def random(self, rng, scale: float) -> dict:
        raise NotImplementedError

    def random_values(self, rng, scale: float, u: dict) -> list:
        return [float(rng.uniform(-3.0, 3.0)) for _ in range(self.per_position)]

    def screws(self, u: dict, values: list) -> list:
        """Primitive screws with their values at positions 2..m (``values[k][i]``)."""
        raise NotImplementedError

    def from_screws(self, screws: list) -> tuple:
        """Inverse of :meth:`screws`: (unknowns, values per position)."""
        raise NotImplementedError


def _screw(kind, s, s0, vals, **extra):
    d = {"kind": kind, "s": [float(x) for x in s], "s0": [float(x) for x in s0],
         "values": [float(v) for v in vals]}
    d.update(extra)
    return d


class RevoluteModel(Model):
    unknowns = (("s", 3), ("s0", 3))
    lines = (("s", "s0", (0,)),)
    angles = (0,)

    def motion(self, u, q, cos, sin):
        return _rot(u["s"], u["s0"], q[0], cos, sin)

    def rate_screws(self, u):
        return [_line_dq(u["s"], u["s0"])]

    def constraints(self, u):
        return _line_constraints(u["s"], u["s0"])

    def random(self, rng, scale):
        s = _unit(rng)
        return {"s": s, "s0": dq.cross(rng.uniform(-scale, scale, 3), s)}

    def screws(self, u, values):
        return [_screw("R", u["s"], u["s0"], [v[0] for v in values])]

    def from_screws(self, screws):
        (r,) = screws
        return {"s": r["s"], "s0": r["s0"]}, [[v] for v in r["values"]]


class PrismaticModel(Model):
    unknowns = (("s", 3),)
    lines = (("s", None, (0,)),)

    def motion(self, u, q, cos, sin):
        return dq.screw_motion(u["s"], (0, 0, 0), 1, 0, q[0])

    def rate_screws(self, u):
        return [_line_dq((0, 0, 0), u["s"])]

    def constraints(self, u):
        return [dq.dot(u["s"], u["s"]) - 1]

    def random(self, rng, scale):
        return {"s": _unit(rng)}

    def random_values(self, rng, scale, u):
        return [float(rng.uniform(-scale, scale))]

    def screws(self, u, values):
        return [_screw("P", u["s"], (0, 0, 0), [v[0] for v in values])]

    def from_screws(self, screws):
        (p,) = screws
        return {"s": p["s"]}, [[v] for v in p["values"]]


class HelicalModel(Model):
    unknowns = (("s", 3), ("s0", 3), ("pitch", 1))
    lines = (("s", "s0", (0,)),)   # the angle also drives the slide: not modulo 2 pi

    def motion(self, u, q, cos, sin):
        return _rot(u["s"], u["s0"], q[0], cos, sin, u["pitch"][0] * q[0])

    def rate_screws(self, u):
        h = u["pitch"][0]
        return [_line_dq(u["s"], dq.add(u["s0"], dq.scale(h, u["s"])))]

    def constraints(self, u):
        return _line_constraints(u["s"], u["s0"])

    def random(self, rng, scale):
        u = RevoluteModel().random(rng, scale)
        u["pitch"] = [float(rng.uniform(-0.5, 0.5) * scale)]
        return u

    def screws(self, u, values):
        return [_screw("H", u["s"], u["s0"], [v[0] for v in values], pitch=float(u["pitch"][0]))]

    def from_screws(self, screws):
        (h,) = screws
        return ({"s": h["s"], "s0": h["s0"], "pitch": [h["pitch"]]}, [[v] for v in h["values"]])


class CylindricalModel(Model):
    unknowns = (("s", 3), ("s0", 3))
    per_position = 2              # angle, slide
    lines = (("s", "s0", (0, 1)),)
    angles = (0,)

    def motion(self, u, q, cos, sin):
        return _rot(u["s"], u["s0"], q[0], cos, sin, q[1])

    def rate_screws(self, u):
        return [_line_dq(u["s"], u["s0"]), _line_dq((0, 0, 0), u["s"])]

    def constraints(self, u):
        return _line_constraints(u["s"], u["s0"])

    def random(self, rng, scale):
        return RevoluteModel().random(rng, scale)

    def random_values(self, rng, scale, u):
        return [float(rng.uniform(-3.0, 3.0)), float(rng.uniform(-scale, scale))]

    def screws(self, u, values):
        return [_screw("R", u["s"], u["s0"], [v[0] for v in values]),
                _screw("P", u["s"], u["s0"], [v[1] for v in values])]

    def from_screws(self, screws):
        r, p = screws
        return {"s": r["s"], "s0": r["s0"]}, [list(v) for v in zip(r["values"], p["values"])]


class UniversalModel(Model):
    """Hooke joint: two revolute lines that meet (reciprocal product 0) at right angles."""

    unknowns = (("s", 3), ("s0", 3), ("s_2", 3), ("s0_2", 3))
    per_position = 2
    lines = (("s", "s0", (0,)), ("s_2", "s0_2", (1,)))
    angles = (0, 1)

    def motion(self, u, q, cos, sin):
        return dq.dqmul(_rot(u["s"], u["s0"], q[0], cos, sin),
                        _rot(u["s_2"], u["s0_2"], q[1], cos, sin))

    def constraints(self, u):
        a, a0, b, b0 = u["s"], u["s0"], u["s_2"], u["s0_2"]
        return (_line_constraints(a, a0) + _line_constraints(b, b0)
                + [dq.dot(a, b), dq.dot(a, b0) + dq.dot(b, a0)])

    def random(self, rng, scale):
        import numpy as np
        p = rng.uniform(-scale, scale, 3)
        a = _unit(rng)
        b = np.cross(a, _unit(rng))
        b /= np.linalg.norm(b)
        return {"s": a, "s0": dq.cross(p, a), "s_2": b, "s0_2": dq.cross(p, b)}

    def screws(self, u, values):
        return [_screw("R", u["s"], u["s0"], [v[0] for v in values]),
                _screw("R", u["s_2"], u["s0_2"], [v[1] for v in values])]

    def from_screws(self, screws):
        a, b = screws
        return ({"s": a["s"], "s0": a["s0"], "s_2": b["s"], "s0_2": b["s0"]},
                [list(v) for v in zip(a["values"], b["values"])])


class SphericalModel(Model):
    """Three revolute lines through the centre p; their directions are the frame
    axes x, y, z (any three independent directions give the same motions)."""

    unknowns = (("p", 3),)
    per_position = 3
    angles = (0, 1, 2)

    def motion(self, u, q, cos, sin):
        out = None
        for axis, angle in zip(_AXES, q):
            f = _rot(axis, dq.cross(u["p"], axis), angle, cos, sin)
            out = f if out is None else dq.dqmul(out, f)
        return out

    def random(self, rng, scale):
        return {"p": rng.uniform(-scale, scale, 3)}

    def screws(self, u, values):
        return [_screw("R", axis, dq.cross(u["p"], axis), [v[i] for v in values])
                for i, axis in enumerate(_AXES)]

    def from_screws(self, screws):
        import numpy as np
        # the centre is the point common to the three lines: s x p = -s0 for each
        A = np.vstack([_skew(sc["s"]) for sc in screws])
        b = np.concatenate([-np.asarray(sc["s0"], dtype=float) for sc in screws])
        p = np.linalg.lstsq(A, b, rcond=None)[0]
        return {"p": p}, [list(v) for v in zip(*(sc["values"] for sc in screws))]


def _skew(s):
    import numpy as np
    x, y, z = (float(c) for c in s)
    return np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])


class PlanarModel(Model):
    """A slide t in the plane normal to n (n.t = 0 at every position), then a
    rotation about n through the origin: where the R axis crosses the plane is
    absorbed by the slides (rank-derived ns of E is 2: only n matters)."""

    unknowns = (("n", 3),)
    per_position = 4              # angle, then the slide t (3) with n.t = 0
    lines = (("n", None, (0,)),)
    angles = (0,)

    def motion(self, u, q, cos, sin):
        z = 0 * q[0]
        slide = (1 + z, z, z, z, z, q[1] / 2, q[2] / 2, q[3] / 2)
        return dq.dqmul(slide, _rot(u["n"], (z, z, z), q[0], cos, sin))

    def constraints(self, u):
        return [dq.dot(u["n"], u["n"]) - 1]

    def position_constraints(self, u, q):
        return [dq.dot(u["n"], q[1:4])]

    def random(self, rng, scale):
        return {"n": _unit(rng)}

    def random_values(self, rng, scale, u):
        import numpy as np
        n = np.asarray(u["n"], dtype=float)
        t = rng.uniform(-scale, scale, 3)
        t -= n * (n @ t)
        return [float(rng.uniform(-3.0, 3.0))] + [float(c) for c in t]

    def screws(self, u, values):
        import numpy as np
        n = np.asarray(u["n"], dtype=float)
        a, b = _plane_basis(n)
        t = [np.asarray(v[1:4], dtype=float) for v in values]
        return [_screw("P", a, (0, 0, 0), [float(x @ a) for x in t]),
                _screw("P", b, (0, 0, 0), [float(x @ b) for x in t]),
                _screw("R", n, (0, 0, 0), [v[0] for v in values])]

    def from_screws(self, screws):
        import numpy as np
        pa, pb, r = screws
        a, b = np.asarray(pa["s"], float), np.asarray(pb["s"], float)
        n = np.asarray(r["s"], float)
        # the R line may cross the plane anywhere: move it to the origin, the slides absorb it
        values = []
        for da, db, th in zip(pa["values"], pb["values"], r["values"]):
            p = np.cross(n, np.asarray(r["s0"], float))  # foot of the R line
            c, s_ = np.cos(th), np.sin(th)
            rot_p = p * c + np.cross(n, p) * s_ + n * (n @ p) * (1 - c)
            t = da * a + db * b + p - rot_p
            values.append([th] + list(t - n * (n @ t)))
        return {"n": n}, values


@record(frozen=True)
class JointType:
    """One joint type of the catalogue (Table 2)."""

    letter: str
    name: str
    primitives: tuple
    constraints: str
    n_coordinates: int
    place: Callable[[Sequence], list] = field(repr=False, compare=False)
    model: Model = field(repr=False, compare=False, default=None)
    # what a design constraint can say of it (treesynth_cas.constraints): "line" (an axis
    # with a position: R, H, C), "direction" (a direction only: P's, E's normal), None
    # (several axes)
    axis: str = None
    # its placement with that axis given, where its screws do not all lie along it (E)
    place_on_axis: Callable = field(repr=False, compare=False, default=None)

    @property
    def freedoms(self) -> int:
        """Joint variables: one per primitive screw."""
        return len(self.primitives)

    def place_axis(self, s, p, coords) -> list:
        """The primitive screws of a one-axis joint on the line of direction ``s``
        through ``p`` (None for a direction alone), the rest of its placement from
        ``coords`` (the helical pitch): a placement whose axis is set by design
        constraints (:func:`treesynth_cas.constraints.axes`)."""
        if self.place_on_axis is not None:
            return self.place_on_axis(s, p, coords)
        z = 0 * coords[0]
        s0 = dq.cross(p, s) if p is not None else (z, z, z)
        return [Screw(kind, s, (z, z, z) if kind == "P" else s0,
                      pitch=coords[5] if kind == "H" else None) for kind in self.primitives]


JOINTS: dict = {j.letter: j for j in [
    JointType("R", "revolute", ("R",), "a line", 5, _place_R, RevoluteModel(),
              "line"),
    JointType("P", "prismatic", ("P",), "a direction", 2, _place_P, PrismaticModel(),
              "direction"),
    JointType("H", "helical", ("H",), "a line and a pitch", 6, _place_H, HelicalModel(),
              "line"),
    JointType("C", "cylindrical", ("R", "P"), "an R and a P on one line", 5, _place_C,
              CylindricalModel(), "line"),
    JointType("T", "universal (Hooke)", ("R", "R"),
              "two R axes meeting at right angles", 8, _place_T, UniversalModel()),
    JointType("E", "planar", ("P", "P", "R"),
              "two P spanning a plane and an R normal to it", 8, _place_E, PlanarModel(),
              "direction", _place_E_on),
    JointType("S", "spherical", ("R", "R", "R"), "three R through one point", 12, _place_S,
              SphericalModel()),
]}

LETTERS = "".join(JOINTS)


def joint_type(letter: str) -> JointType:
    return JOINTS[letter]

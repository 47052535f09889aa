"""What a kinematic loop is equal to (Section 5.1, after Rico and Ravani [42]).

A loop is split into its two paths between the same two bodies.  At one random rational
placement of its joints that satisfies the design constraints (the counts' own placements,
:func:`~treesynth_cas.algebra.placed_twists`), in exact arithmetic:

* g1, g2: the Lie closures of each path's joint screws (Eq. 14 on one placement: the
  subalgebra that path's motions generate), and h = g1 n g2 their intersection;
* the loop's mobility F: the joints' freedoms less the rank of the loop's closure
  equations at the assembled reference configuration, ``[$_1 ... $_a  -$_(a+1) ... -$_n]``
  (first order, at a generic point of the closure variety: the finite mobility there);
* its relative mobility: the dimension of the two bodies' relative twists over the loop's
  motions;
* the CKG count of Eq. 21 with lambda the dimension of the algebra all its joints generate,
  ``F_ckg = sum f - lambda`` (one loop: n = j links and joints).

The class, as the paper names them:

* **trivial**: h is one path's algebra (the dominant path; if both, the one with fewer
  freedoms, then the first).  The other path is removed and the tree solved with the
  dominant one.  A trivial loop whose dominant path is no group (fewer freedoms than
  dim h) and whose mobility exceeds ``F_ckg`` is
* **paradoxical**: its motion comes from a special geometry that the algebra does not see
  (the Bennett 4R: F_ckg = -2, F = 1).  No general rule: named, not reduced;
* **exceptional**: h is smaller than both: the loop is the catalogue joint, or chain,
  whose locus is h (Sarrus: two planar 3R, h a translation: P), where its relative mobility
  is dim h; paradoxical where it is another number but 0.  An h no catalogue joint or
  chain has is named with its dimensions, not guessed;
* **partitioned**: h = 0, or the two bodies have no relative motion with these axes (an
  RP against an E: rigid): they merge.
"""

from __future__ import annotations

import random
from functools import lru_cache

import sympy as sp

from ..algebra import _basis, _dim, closure, placed_twists
from ..joints import JOINTS
from ..records import record

_R3 = [(0, 0, 0, 1, 0, 0), (0, 0, 0, 0, 1, 0), (0, 0, 0, 0, 0, 1)]


@record(frozen=True)
class Signature:
    """Invariants of a subalgebra of se(3) under rigid motions: its dimension, that of
    its pure translations, the rank of its rotation parts, and whether the pitch of its
    rotation is 0 or not where it has one rotation and no translation along it (None
    otherwise; a helical joint's pitch is a design unknown, so only 0 or not matters)."""

    dim: int
    translations: int
    rotations: int
    pitch: object = None

    def describe(self) -> str:
        p = "" if self.pitch is None else f", pitch {self.pitch}"  # (0 or nonzero)
        return (f"dimension {self.dim}: {self.rotations} rotation(s), "
                f"{self.translations} translation(s){p}")


def signature(basis) -> Signature:
    """:class:`Signature` of the span of ``basis`` (twists (w; v), exact)."""
    basis = list(basis)
    d = len(basis)
    if not d:
        return Signature(0, 0, 0)
    M = sp.Matrix([list(v) for v in basis])
    trans = len(basis) + 3 - _dim(basis + _R3)
    rot = M[:, :3].rank()
    pitch = None
    if rot == 1:
        # the rotation element: a combination with w != 0; its pitch w.v / w.w is fixed
        # modulo the translations in the span, unless one of them lies along w
        null = M[:, :3].T.nullspace()
        T = [tuple((sp.Matrix([list(n)]) * M)[0, 3:]) for n in null]
        e = next(v for v in basis if any(c != 0 for c in v[:3]))
        w = sp.Matrix(e[:3])
        if all((sp.Matrix(t).T * w)[0] == 0 for t in T):
            pitch = "0" if (w.T * sp.Matrix(e[3:]))[0] == 0 else "nonzero"
    return Signature(d, trans, rot, pitch)


def _same_space(a, b) -> bool:
    return len(a) == len(b) == _dim(list(a) + list(b))


def intersection(a, b) -> list:
    """A basis of span(a) n span(b)."""
    if not a or not b:
        return []
    M = sp.Matrix([list(v) for v in a] + [[-c for c in v] for v in b]).T
    out = []
    for n in M.nullspace():
        v = sp.zeros(1, 6)
        for k, row in enumerate(a):
            v += n[k] * sp.Matrix([list(row)])
        out.append(tuple(v))
    return _basis(out)


def catalogue(longest: int = 3):
    """(chain, signature), lazily, of every joint of the registry and every chain of up
    to ``longest`` whose screws at a generic placement span a subalgebra of dimension at
    most 5 (their closure adds nothing: the motions they make are a subgroup, so a loop's
    intersection can be one), fewest joints first and in the registry's order: R, P, H,
    C, E, S, then PP (planar translations), PE (Schoenflies), PPP (every translation)."""
    from itertools import product
    seen = set()
    for n in range(1, longest + 1):
        for chain in product(list(JOINTS), repeat=n):
            hit = _subgroup(chain)
            if hit is not None and hit not in seen:
                seen.add(hit)
                yield "".join(chain), hit


@lru_cache(maxsize=None)
def _subgroup(chain: tuple):
    """The signature of a chain's screws where they span a subalgebra of dimension at
    most 5, else None."""
    from ..algebra import placement_twists
    rng = random.Random(51)
    twists = [t for letter in chain for t in placement_twists(letter, rng)]
    if len(twists) > 5 or len(_basis(twists)) != len(twists):
        return None
    g = closure(twists)
    return signature(g) if len(g) == len(twists) else None


def substitute_for(h) -> str | None:
    """The first catalogue chain whose locus is span(h) (by :func:`signature`), or None."""
    sig = signature(h)
    for chain, s in catalogue():
        if s == sig:
            return chain
    return None


@record(frozen=True)
class LoopAnalysis:
    """What :func:`analyze_loop` finds (module doc)."""

    name: str
    text: str
    paths: tuple              # the graph joints' names of each path
    dims: tuple               # dim g1, dim g2
    intersection: int         # dim h
    generated: int            # lambda: the dimension of the algebra of all its joints
    freedoms: int
    mobility: int             # F, by the rank of the closure equations
    relative: int             # the two bodies' relative mobility
    ckg: int                  # Eq. 21: freedoms - lambda
    kind: str                 # trivial, exceptional, partitioned, paradoxical, unmatched
    dominant: int = None      # 0 or 1 for a trivial loop
    substitute: str = None    # the chain that replaces it ('' where the bodies merge)
    why: str = ""             # one line

    @property
    def reducible(self) -> bool:
        return self.kind in ("trivial", "exceptional", "partitioned")

    def to_dict(self) -> dict:
        return {"name": self.name, "text": self.text, "paths": [list(p) for p in self.paths],
                "path_dimensions": list(self.dims), "intersection_dimension": self.intersection,
                "generated_dimension": self.generated, "freedoms": self.freedoms,
                "mobility": self.mobility, "relative_mobility": self.relative,
                "ckg": self.ckg, "class": self.kind,
                "dominant_path": None if self.dominant is None else self.dominant + 1,
                "substitute": self.substitute, "why": self.why}


def loop_twists(loop, plan=None, seed: int = 7, lines: dict = None) -> tuple:
    """The twists of each path's joints at one random rational placement that satisfies
    ``plan`` (or at ``lines``: {joint: [twists]} given, a special geometry such as
    Bennett's), as two lists."""
    joints = list(loop.joints)
    if lines is not None:
        tw = {j.name: [tuple(sp.nsimplify(c) for c in t) for t in lines[j.name]] for j in joints}
    else:
        from ..algebra import placement_twists
        rng = random.Random(seed)
        if plan is not None:
            flat = placed_twists(joints, plan, rng)
        else:
            flat = [t for j in joints for t in placement_twists(j.type, rng)]
        tw, k = {}, 0
        for j in joints:
            n = len(JOINTS[j.type].primitives)
            tw[j.name], k = flat[k:k + n], k + n
    return ([t for j in loop.paths[0] for t in tw[j.name]],
            [t for j in loop.paths[1] for t in tw[j.name]])


def analyze_loop(loop, plan=None, seed: int = 7, lines: dict = None) -> LoopAnalysis:
    """The class, mobility and substitute of ``loop`` (:class:`~.graph.LoopOf`) with the
    design constraints of ``plan`` (module doc)."""
    t1, t2 = loop_twists(loop, plan, seed, lines)
    g1, g2 = closure(t1), closure(t2)
    h = intersection(g1, g2)
    lam = len(closure(t1 + t2))
    f1, f = len(t1), len(t1) + len(t2)
    J = sp.Matrix([list(t) for t in t1] + [[-c for c in t] for t in t2]).T
    null = J.nullspace()
    mobility = len(null)
    if null:
        N = sp.Matrix.hstack(*null)
        rel = (sp.Matrix([list(t) for t in t1]).T * N[:f1, :]).rank() if f1 else 0
    else:
        rel = 0
    ckg = f - lam
    names = tuple(tuple(j.name for j in p) for p in loop.paths)
    common = dict(name=loop.name, text=loop.text, paths=names, dims=(len(g1), len(g2)),
                  intersection=len(h), generated=lam, freedoms=f, mobility=mobility,
                  relative=rel, ckg=ckg)
    sig = signature(h)
    if not h:
        return LoopAnalysis(**common, kind="partitioned", substitute="",
                            why="its paths' algebras meet in 0: its two bodies have no "
                                "relative motion and merge")
    in1, in2 = _same_space(h, g1), _same_space(h, g2)
    if in1 or in2:
        if in1 and in2:
            dom = 0 if len(t1) <= len(t2) else 1
        else:
            dom = 0 if in1 else 1
        group = (len(t1), len(t2))[dom] == len(h)
        if not group and mobility > max(ckg, 0):
            # a dominant path that is a group moves as its group whatever the other
            # path's redundancy (a PP against CE); one that is not, Eq. 21 bounds
            return LoopAnalysis(**common, kind="paradoxical",
                                why=f"the intersection is a path's algebra ({sig.describe()}), "
                                    f"but it moves with {mobility} freedom(s) where Eq. 21 "
                                    f"gives {ckg}: a special geometry, no general rule")
        chain = "".join(j.type for j in loop.paths[dom])
        rigid = "" if mobility else (": rigid with these axes; the removed path is made to "
                                     "move with the dominant one")
        return LoopAnalysis(**common, kind="trivial", dominant=dom, substitute=chain,
                            why=f"the intersection is path {dom + 1}'s algebra "
                                f"({sig.describe()}){rigid}")
    if rel == 0:
        # the algebras share motions that neither path can make alone with its freedoms
        # (an RP against an E): with these axes the two bodies do not move
        return LoopAnalysis(**common, kind="partitioned", substitute="",
                            why=f"its paths' algebras meet in {sig.describe()}, but its two "
                                "bodies have no relative motion with these axes (rigid): "
                                "they merge")
    sub = substitute_for(h)
    if rel != len(h):
        return LoopAnalysis(**common, kind="paradoxical",
                            why=f"its paths' algebras meet in {sig.describe()}, but its two "
                                f"bodies move with {rel} freedom(s): no general rule")
    if sub is None:
        return LoopAnalysis(**common, kind="unmatched",
                            why=f"its paths' algebras meet in {sig.describe()}, which no "
                                "catalogue joint or chain of up to three has")
    return LoopAnalysis(**common, kind="exceptional", substitute=sub,
                        why=f"its paths' algebras meet in {sig.describe()}: the locus of {sub}")

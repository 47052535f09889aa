"""The ``ipopt`` local method: Ipopt through CasADi ``nlpsol`` on the symbolic graph.

The square system as equality constraints with no objective, a least-squares
objective otherwise.  0.8 converged solves per CPU-second on the Table 5 task
against 96 for ``oriented`` (benchmarks/results/solve.json): kept as the
independent check it is, not for speed.
"""

from __future__ import annotations

import numpy as np

MAX_ITER = 300


def _nlp(problem):
    import casadi as ca
    # Ipopt needs derivatives: the CasADi graph, expanded to SX (20x faster here)
    sx = (problem.graph or problem.system).expand()
    X = ca.SX.sym("x", sx.layout.n_x)
    P = ca.SX.sym("p", sx.layout.n_task)
    r = sx.residual(X, P)
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.tol": 1e-12, "ipopt.max_iter": MAX_ITER, "show_eval_warnings": False}
    if problem.square:
        nlp = {"x": X, "p": P, "f": 0, "g": r}
    else:
        nlp = {"x": X, "p": P, "f": 0.5 * ca.sumsqr(r)}
    return ca.nlpsol("local", "ipopt", nlp, opts)


def ipopt(problem, x0) -> list:
    nlp = problem.memo("ipopt", lambda: _nlp(problem))
    if problem.square:
        sol = nlp(x0=x0, p=problem.task, lbg=0, ubg=0)
    else:
        sol = nlp(x0=x0, p=problem.task)
    x = np.asarray(sol["x"]).ravel()
    return [(x, problem.r(x))]

import time, numpy as np, statistics, json
from treesynth_cas import compile
from treesynth_cas.solver.problem import prepare
from treesynth_cas.task import feasible_task
from treesynth_cas.solver.staged import Stages
from treesynth_cas.solver.arrowhead import ArrowheadSolver
from treesynth_cas.solver.sparse import min_norm_solver
s = compile("3R-(4R,4R,5R,5R,5R)"); s, _ = prepare(s, "staged")
x, poses = feasible_task(s, seed=1); task = s.task_vector(poses)
st = Stages(s, task); L = s.layout
rng = np.random.default_rng(0)
out = {}
for k in (2, 4, 6, 8, 10, 13, 16, 20, 23, 26):
    rows, cols = st.active(k)
    a = ArrowheadSolver.make(st.sparsity, rows, cols, L.x_position, L.r_position)
    m = min_norm_solver(st.sparsity, rows, cols)
    xp = x + 1e-3 * rng.standard_normal(len(x))
    r, J = s.jacobian(xp, task); r = np.asarray(r).ravel(); nz = np.array(J.nonzeros())
    m(J, r); a(nz, r)
    tm, ta = [], []
    for _ in range(15):
        t = time.perf_counter(); m(J, r); tm.append(time.perf_counter() - t)
        t = time.perf_counter(); a(nz, r); ta.append(time.perf_counter() - t)
    out[k] = (round(1e3*statistics.median(tm), 2), round(1e3*statistics.median(ta), 2))
    print(k, len(rows), len(cols), "MUMPS %.2f ms, arrowhead %.2f ms" % out[k], flush=True)

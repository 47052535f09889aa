/* Levenberg-Marquardt with geodesic acceleration over the generated residual and
 * Jacobian of one system.
 *
 * Linked into the same shared library as the generated code; with
 * -DTS_NAME=<system name> it exports TS_NAME_lm (see TS_ENGINE below).  Marquardt's diagonal scaling
 * (the running maximum of diag(J^T J), as MINPACK keeps it), Nielsen's update of
 * the damping from the gain ratio, and Transtrum and Sethna's geodesic
 * acceleration ("Improvements to the Levenberg-Marquardt algorithm for nonlinear
 * least-squares minimization", 2012): the second directional derivative of r
 * along the step, from one extra residual, bends the step along the curved
 * valleys the design equations have, which cuts the iterations of a Table 5
 * start 2.5-fold (docs/speed.md).  Dense normal equations,
 * formed row by row from the sparse Jacobian, and a left-looking Cholesky
 * factorisation within the profile: meant for systems of up to a few hundred unknowns.
 * This file is built at -O3 whatever the generated code's flags (GCC): 1.12x faster
 * than at -O1 on the Table 5 system (interleaved over 200 starts; with the row-major
 * Jacobian and this factorisation, 1.34x the previous loop), while the generated
 * straight-line code is fastest at -O1 (docs/speed.md).
 *
 *   status = TS_NAME_lm(task, x, max_iter, tol, gtol, weights, info, state)
 *   x: in the start, out the last iterate; gtol: stop (status 2) where the largest cosine
 *   between r and a column of J, |J_j . r| / (|J_j| |r|), is at most gtol -- MINPACK's
 *   test for a stationary point with r != 0; 0 switches it off; weights: NULL, or one per residual row
 *   (0 leaves a row out: the orientation-first stage solves the rotation rows
 *   alone); info[0..3]: iterations, max |weighted r|, residual evaluations,
 *   Jacobian evaluations; state: NULL, or 2 + n + STALL_STEPS numbers that carry the
 *   loop from one call to the next (state[0] = 0 on the first call): a caller runs a
 *   long solve as calls of a few iterations each, the same iterates as one call, and
 *   can stop between them (Ctrl-C, a deadline).
 *   status = TS_NAME_lm_part(task, x, free, max_iter, tol, gtol, weights, info, state)
 *   the same on the unknowns with free[c] != 0 alone, the others held where x has them
 *   (a part of a mechanism solved again with the rest of it fixed, solver/partners.py):
 *   its normal matrix and factorisation have the free unknowns' size; state needs
 *   2 + (free count) + STALL_STEPS numbers.
 *   status 0: max |r| <= tol; 1: iterations exhausted; 2: stalled (damping diverged, the
 *   cost no longer falls: STALL_STEPS, or gtol);
 *   3: evaluation failed; 4: out of memory.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#ifndef casadi_int
#define casadi_int long long int
#endif

/* the generated functions the loop calls, as pointers: the loop is compiled once (the
 * cache keeps it as an object, built with -DTS_ENGINE) and linked into every system's
 * library, since compiling it takes 1.7 s against 0.2-1.4 s for a system's own code */
typedef struct {
  int (*jacobian)(const double **arg, double **res, casadi_int *iw, double *w, int mem);
  int (*jacobian_work)(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw, casadi_int *sz_w);
  const casadi_int *(*jacobian_sparsity_out)(casadi_int i);
  int (*residual)(const double **arg, double **res, casadi_int *iw, double *w, int mem);
  int (*residual_work)(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw, casadi_int *sz_w);
} ts_system_t;

/* -DTS_ENGINE: the loop alone, not exported from the library it is linked into (two
 * systems' libraries in one process keep their own); -DTS_BIND_ONLY: the binding
 * alone, against that object; neither (a system's C given away, the embedding
 * example): both in one file, the loop static, so two systems link into one program */
#if !defined(TS_ENGINE) && !defined(TS_BIND_ONLY)
#define TS_LOOP static
#elif defined(__GNUC__)
#define TS_LOOP __attribute__((visibility("hidden")))
#else
#define TS_LOOP
#endif
TS_LOOP int ts_lm_loop(const ts_system_t *sys, const double *task, double *x, const double *free_,
                       casadi_int max_iter, double tol, double gtol, const double *wt,
                       double *info, double *state);

#ifndef TS_BIND_ONLY
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("O3")
#endif

/* stalled: the cost fell by less than STALL_DROP (relative) over the last STALL_STEPS
 * accepted steps -- no progress at all towards a minimum with a nonzero residual.  On
 * the Table 5 task (400 starts, seed 1) 5 starts crawl to their 500 iterations, cost
 * 0.19-0.65, 4 of them with 50-step drops below 1e-6 (the fifth falls 0.5 % per 50 steps);
 * of the 392 that converge, the one with the smallest drop fell 0.04 % in its slowest 50
 * steps and converged after 378: a rule that reads progress cannot be sharper. */
#define STALL_STEPS 50
#define STALL_DROP 1e-6

/* step h of the finite difference for the second directional derivative, and the
 * largest ratio 2|a|/|v| of acceleration to velocity (Transtrum and Sethna's values) */
#define GEO_H 0.1
#define GEO_ALPHA 0.75

typedef struct {
  const double **arg;
  double **res;
  casadi_int *iw;
  double *w;
} work_t;

static int work_alloc(work_t *wk, casadi_int a, casadi_int r, casadi_int i, casadi_int w) {
  wk->arg = malloc((a + 1) * sizeof *wk->arg);
  wk->res = malloc((r + 1) * sizeof *wk->res);
  wk->iw = malloc((i + 1) * sizeof *wk->iw);
  wk->w = malloc((w + 1) * sizeof *wk->w);
  return wk->arg && wk->res && wk->iw && wk->w;
}

static void work_free(work_t *wk) {
  free(wk->arg); free(wk->res); free(wk->iw); free(wk->w);
}

/* Four independent sums: the dot products are latency-bound otherwise. */
static double dot(const double *a, const double *b, int n) {
  double s0 = 0, s1 = 0, s2 = 0, s3 = 0;
  int k = 0;
  for (; k + 4 <= n; k += 4) {
    s0 += a[k] * b[k]; s1 += a[k + 1] * b[k + 1];
    s2 += a[k + 2] * b[k + 2]; s3 += a[k + 3] * b[k + 3];
  }
  for (; k < n; k++) s0 += a[k] * b[k];
  return (s0 + s1) + (s2 + s3);
}

static double maxabs(const double *v, int n) {
  double m = 0;
  for (int i = 0; i < n; i++) {
    double a = fabs(v[i]);
    if (!(a <= m)) m = a; /* NaN propagates */
  }
  return m;
}

static void weigh(double *r, int m, const double *wt) {
  if (wt) for (int k = 0; k < m; k++) r[k] *= wt[k];
}

/* The Jacobian row by row, its unknowns in the factorisation's order (see
 * order_unknowns): CSR entry e of row k is J[k, c] with pos[c] = pc[e], ascending in
 * pc within each row, and src[e] is its place among the CSC nonzeros the generated
 * code writes.  Every n-vector of the loop (g, D, steps) is in this order too; only x
 * keeps the original one. */
typedef struct {
  int m, n, nnz, na;
  int *rowptr, *pc, *src;
  int *act;               /* the na rows of nonzero weight: the others are left out */
  int *pos, *first;       /* the order of the unknowns, and the profile of U (and of
                             J^T J) in it: column j's first nonzero row */
  int *runptr, *run;      /* row i of the Cholesky factor U is nonzero (structurally) on
                             the runs [run[2r], run[2r + 1]), r = runptr[i] .. runptr[i+1]-1 */
  int *col;               /* the unknown of x each of the n columns is (n < x's size when
                             some are held: ts_lm_loop's free) */
} rows_t;

/* The unknowns ordered by how many others they share a row with, fewest first: the
 * joint values of one position (which meet only that position's rows) come before the
 * structural unknowns (which meet all), so J^T J is an arrowhead whose profile
 * Cholesky factors each position's block alone and leaves a dense Schur complement on
 * the structural unknowns. */
static int order_unknowns(rows_t *R, int m, const casadi_int *colind, const casadi_int *row) {
  int n = R->n;
  int *degree = malloc((size_t)n * sizeof(int)), *mark = malloc((size_t)n * sizeof(int)),
      *by = malloc((size_t)n * sizeof(int)), *rowptr = calloc((size_t)m + 1, sizeof(int)),
      *col = malloc(((size_t)R->nnz + 1) * sizeof(int)), *fill = calloc((size_t)m + 1, sizeof(int));
  int ok = degree && mark && by && rowptr && col && fill;
  if (ok) {
    for (int e = 0; e < R->nnz; e++) rowptr[row[e] + 1]++;
    for (int k = 0; k < m; k++) rowptr[k + 1] += rowptr[k];
    for (int c = 0; c < n; c++)
      for (casadi_int e = colind[c]; e < colind[c + 1]; e++) col[rowptr[row[e]] + fill[row[e]]++] = c;
    for (int c = 0; c < n; c++) mark[c] = -1;
    for (int c = 0; c < n; c++) {
      int d = 0;
      for (casadi_int e = colind[c]; e < colind[c + 1]; e++) {
        int k = (int)row[e];
        for (int f = rowptr[k]; f < rowptr[k + 1]; f++)
          if (mark[col[f]] != c) { mark[col[f]] = c; d++; }
      }
      degree[c] = d;
      by[c] = c;
    }
    for (int a = 1; a < n; a++) {               /* insertion sort by (degree, column): stable */
      int c = by[a], b = a - 1;
      while (b >= 0 && degree[by[b]] > degree[c]) { by[b + 1] = by[b]; b--; }
      by[b + 1] = c;
    }
    for (int i = 0; i < n; i++) R->pos[by[i]] = i;
  }
  free(degree); free(mark); free(by); free(rowptr); free(col); free(fill);
  return ok;
}

/* Where the Cholesky factor U of J^T J is nonzero, row by row as runs of columns: the
 * pattern of J^T J, then each row's pattern (less its diagonal) added to the row of its
 * parent in the elimination tree (its first off-diagonal nonzero), in order.  In the
 * arrowhead order a row of one position's joint values meets its own block and the
 * structural unknowns, not the other positions: the factorisation and the solves skip
 * those gaps (3R-(3R,3R,3R): 96 of 168 unknowns are values). */
static int symbolic(rows_t *R) {
  int n = R->n, nruns = 0;
  unsigned char *P = calloc((size_t)n * n + 1, 1);
  if (!P) return 0;
  for (int k = 0; k < R->m; k++)
    for (int e = R->rowptr[k]; e < R->rowptr[k + 1]; e++)
      for (int f = e; f < R->rowptr[k + 1]; f++) P[(size_t)R->pc[e] * n + R->pc[f]] = 1;
  for (int i = 0; i < n; i++) {
    unsigned char *Pi = P + (size_t)i * n;
    Pi[i] = 1;
    int parent = i + 1;
    while (parent < n && !Pi[parent]) parent++;
    if (parent < n) {
      unsigned char *Pp = P + (size_t)parent * n;
      for (int j = parent; j < n; j++) Pp[j] |= Pi[j];
    }
    for (int j = i; j < n; j++) nruns += Pi[j] && (j == i || !Pi[j - 1]);
  }
  R->runptr = malloc(((size_t)n + 1) * sizeof(int));
  R->run = malloc((2 * (size_t)nruns + 1) * sizeof(int));
  if (R->runptr && R->run) {
    int r = 0;
    for (int j = 0; j < n; j++) R->first[j] = -1;
    for (int i = 0; i < n; i++) {
      const unsigned char *Pi = P + (size_t)i * n;
      R->runptr[i] = r;
      for (int j = i; j < n;) {
        if (!Pi[j]) { j++; continue; }
        R->run[2 * r] = j;
        for (; j < n && Pi[j]; j++)
          if (R->first[j] < 0) R->first[j] = i;     /* column j's first row: its profile */
        R->run[2 * r + 1] = j;
        r++;
      }
    }
    R->runptr[n] = r;
  }
  free(P);
  return R->runptr && R->run;
}

/* Cholesky A = U^T U of the n x n matrix held in the upper triangle of U (row-major),
 * in place, left-looking: row i of U is A's row i less the rows k < i that meet it,
 * four at a time (one pass over row i per four: the loop is bound by its loads and
 * stores, not its arithmetic), then scaled -- on row i's runs only.  Only rows
 * k >= first[i] can meet row i (first[] is the profile of column i: J^T J keeps its
 * envelope through the factorisation).  1: not positive definite. */
static int cholesky(double *U, const rows_t *R) {
  int n = R->n;
  for (int i = 0; i < n; i++) {
    double *Ui = U + (size_t)i * n;
    const int *run = R->run + 2 * R->runptr[i], nrun = R->runptr[i + 1] - R->runptr[i];
    int k = R->first[i];
    for (; k + 4 <= i; k += 4) {
      const double *U0 = U + (size_t)k * n, *U1 = U0 + n, *U2 = U1 + n, *U3 = U2 + n;
      double c0 = U0[i], c1 = U1[i], c2 = U2[i], c3 = U3[i];
      if (c0 == 0 && c1 == 0 && c2 == 0 && c3 == 0) continue;
      for (int q = 0; q < nrun; q++)
        for (int j = run[2 * q]; j < run[2 * q + 1]; j++)
          Ui[j] -= (c0 * U0[j] + c1 * U1[j]) + (c2 * U2[j] + c3 * U3[j]);
    }
    for (; k < i; k++) {
      const double *Uk = U + (size_t)k * n;
      double c = Uk[i];
      if (c == 0) continue;
      for (int q = 0; q < nrun; q++)
        for (int j = run[2 * q]; j < run[2 * q + 1]; j++) Ui[j] -= c * Uk[j];
    }
    double d = Ui[i];
    if (!(d > 0)) return 1;
    double u = sqrt(d), inv = 1.0 / u;
    Ui[i] = u;
    for (int q = 0; q < nrun; q++)
      for (int j = run[2 * q] > i ? run[2 * q] : i + 1; j < run[2 * q + 1]; j++) Ui[j] *= inv;
  }
  return 0;
}

/* b <- (U^T U)^-1 b */
static void cholesky_solve(const double *U, const rows_t *R, double *b) {
  int n = R->n;
  for (int k = 0; k < n; k++) {
    const double *Uk = U + (size_t)k * n;
    double y = b[k] /= Uk[k];
    for (int q = R->runptr[k]; q < R->runptr[k + 1]; q++)
      for (int j = R->run[2 * q] > k ? R->run[2 * q] : k + 1; j < R->run[2 * q + 1]; j++)
        b[j] -= Uk[j] * y;
  }
  for (int i = n - 1; i >= 0; i--) {
    const double *Ui = U + (size_t)i * n;
    double s = 0;
    for (int q = R->runptr[i]; q < R->runptr[i + 1]; q++) {
      int a = R->run[2 * q] > i ? R->run[2 * q] : i + 1;
      s += dot(Ui + a, b + a, R->run[2 * q + 1] - a);
    }
    b[i] = (b[i] - s) / Ui[i];
  }
}

/* The rows of J on the free columns of the sparsity sp (free NULL: all of them). */
static int rows_alloc(rows_t *R, const casadi_int *sp, const double *free_) {
  int m = (int)sp[0], nx = (int)sp[1];
  const casadi_int *colind0 = sp + 2, *row0 = sp + 3 + nx;
  /* the free columns' part of the CSC pattern, and where each of its nonzeros is in J's */
  casadi_int *colind = malloc(((size_t)nx + 1) * sizeof *colind);
  casadi_int *row = malloc(((size_t)colind0[nx] + 1) * sizeof *row);
  int *emap = malloc(((size_t)colind0[nx] + 1) * sizeof(int));
  R->col = malloc(((size_t)nx + 1) * sizeof(int));
  if (!colind || !row || !emap || !R->col) { free(colind); free(row); free(emap); return 0; }
  int n = 0, nnz = 0;
  colind[0] = 0;
  for (int c = 0; c < nx; c++) {
    if (free_ && free_[c] == 0) continue;
    for (casadi_int e = colind0[c]; e < colind0[c + 1]; e++) { row[nnz] = row0[e]; emap[nnz++] = (int)e; }
    R->col[n++] = c;
    colind[n] = nnz;
  }
  R->m = m; R->n = n; R->nnz = nnz;
  R->rowptr = calloc((size_t)m + 1, sizeof(int));
  R->pc = malloc(((size_t)nnz + 1) * sizeof(int));
  R->src = malloc(((size_t)nnz + 1) * sizeof(int));
  R->pos = malloc(((size_t)n + 1) * sizeof(int));
  R->first = malloc(((size_t)n + 1) * sizeof(int));
  int *fill = calloc((size_t)m + 1, sizeof(int)), *inv = malloc(((size_t)n + 1) * sizeof(int));
  int ok = R->rowptr && R->pc && R->src && R->pos && R->first && fill && inv &&
           order_unknowns(R, m, colind, row);
  if (ok) {
    for (int c = 0; c < n; c++) inv[R->pos[c]] = c;
    for (int e = 0; e < nnz; e++) R->rowptr[row[e] + 1]++;
    for (int k = 0; k < m; k++) R->rowptr[k + 1] += R->rowptr[k];
    for (int p = 0; p < n; p++) {          /* columns in the new order: rows come out sorted */
      int c = inv[p];
      for (casadi_int e = colind[c]; e < colind[c + 1]; e++) {
        int k = (int)row[e], at = R->rowptr[k] + fill[k]++;
        R->pc[at] = p;
        R->src[at] = emap[e];
      }
    }
  }
  free(fill); free(inv); free(colind); free(row); free(emap);
  return ok && symbolic(R);
}

/* the rows of nonzero weight (all without weights) */
static int rows_weighted(rows_t *R, const double *wt) {
  R->act = malloc(((size_t)R->m + 1) * sizeof(int));
  if (!R->act) return 0;
  R->na = 0;
  for (int k = 0; k < R->m; k++)
    if (!wt || wt[k] != 0) R->act[R->na++] = k;
  return 1;
}

static void rows_free(rows_t *R) {
  free(R->act);
  free(R->rowptr); free(R->pc); free(R->src); free(R->pos); free(R->first);
  free(R->runptr); free(R->run); free(R->col);
}

/* out = J v (out has m entries) */
static void jmul(const rows_t *R, const double *Jr, const double *v, double *out) {
  if (R->na < R->m) memset(out, 0, R->m * sizeof *out);
  for (int a = 0; a < R->na; a++) {
    int k = R->act[a];
    double s = 0;
    for (int e = R->rowptr[k]; e < R->rowptr[k + 1]; e++) s += Jr[e] * v[R->pc[e]];
    out[k] = s;
  }
}

/* out = J^T u (out has n entries) */
static void jtmul(const rows_t *R, const double *Jr, const double *u, double *out) {
  memset(out, 0, R->n * sizeof *out);
  for (int a = 0; a < R->na; a++) {
    int k = R->act[a];
    for (int e = R->rowptr[k]; e < R->rowptr[k + 1]; e++) out[R->pc[e]] += Jr[e] * u[k];
  }
}

/* A = J^T J, upper triangle, row-major: each row of J adds its outer product, one row
 * of A at a time (a row's entries are in ascending order) */
static void normal_matrix(const rows_t *R, const double *Jr, double *A) {
  int n = R->n;
  for (int p = 0; p < n; p++)
    for (int q = R->runptr[p]; q < R->runptr[p + 1]; q++)
      memset(A + (size_t)p * n + R->run[2 * q], 0,
             (size_t)(R->run[2 * q + 1] - R->run[2 * q]) * sizeof *A);
  for (int a = 0; a < R->na; a++) {
    int k = R->act[a], end = R->rowptr[k + 1];
    for (int e = R->rowptr[k]; e < end; e++) {
      double v = Jr[e], *Ae = A + (size_t)R->pc[e] * n;
      for (int f = e; f < end; f++) Ae[R->pc[f]] += v * Jr[f];
    }
  }
}

static double scaled_norm(const double *v, const double *D, int n) {
  double s = 0;
  for (int c = 0; c < n; c++) s += D[c] * v[c] * v[c];
  return sqrt(s);
}

TS_LOOP int ts_lm_loop(const ts_system_t *sys, const double *task, double *x, const double *free_,
                       casadi_int max_iter, double tol, double gtol, const double *wt,
                       double *info, double *state) {
  const casadi_int *sp = sys->jacobian_sparsity_out(1);
  casadi_int a, r, i, w, a2, r2, i2, w2;
  sys->jacobian_work(&a, &r, &i, &w);
  sys->residual_work(&a2, &r2, &i2, &w2);
  work_t wk = {0};
  rows_t R = {0};
  int m = (int)sp[0], nx = (int)sp[1], nnz = (int)sp[2 + nx];
  int ok_rows = rows_alloc(&R, sp, free_);
  int n = R.n;              /* the free unknowns; x has nx */
  double *buf = malloc(sizeof(double) * (4 * (size_t)m + 2 * (size_t)nnz + 2 * (size_t)n * n +
                                         5 * (size_t)n + (size_t)nx));
  if (!buf || !ok_rows || !rows_weighted(&R, wt) ||
      !work_alloc(&wk, a > a2 ? a : a2, r > r2 ? r : r2, i > i2 ? i : i2, w > w2 ? w : w2)) {
    free(buf); rows_free(&R); work_free(&wk);
    return 4;
  }
  double *res = buf, *rn = res + m, *rh = rn + m, *lin = rh + m, *Jnz = lin + m,
         *Jr = Jnz + nnz, *A = Jr + nnz, *M = A + (size_t)n * n, *g = M + (size_t)n * n, *D = g + n,
         *v = D + n, *acc = v + n, *dx = acc + n, *xn = dx + n;
  memcpy(xn, x, nx * sizeof *x);       /* the held unknowns, which no step moves */
  long nres = 0, njac = 0, it = 0, it0 = 0;
  double past[STALL_STEPS];
  int status = 4;
  double lam = 1e-3, nu = 2.0, cost = 0, err = INFINITY;
  memset(D, 0, n * sizeof *D);
  if (state && state[0] > 0) {         /* resume: the damping, the count, scaling, history */
    lam = state[0];
    it0 = (long)state[1];
    memcpy(D, state + 2, n * sizeof *D);
    memcpy(past, state + 2 + n, sizeof past);
  }
  /* zero outside the runs of U, once: nothing writes there, and the factorisation reads
   * rows k < i on row i's runs, which may lie outside row k's own */
  memset(A, 0, 2 * sizeof(double) * (size_t)n * n);

#define EVAL_JAC(xv)                                                         \
  do {                                                                       \
    wk.arg[0] = (xv); wk.arg[1] = task; wk.res[0] = res; wk.res[1] = Jnz;     \
    if (sys->jacobian(wk.arg, wk.res, wk.iw, wk.w, 0)) { status = 3; goto done; } \
    weigh(res, m, wt);                                                       \
    for (int k = 0; k < m; k++) {                                            \
      double wk_ = wt ? wt[k] : 1.0;                                         \
      for (int e = R.rowptr[k]; e < R.rowptr[k + 1]; e++) Jr[e] = Jnz[R.src[e]] * wk_; \
    }                                                                        \
    njac++;                                                                  \
  } while (0)
#define EVAL_RES(xv, out)                                                    \
  do {                                                                       \
    wk.arg[0] = (xv); wk.arg[1] = task; wk.res[0] = (out);                   \
    if (sys->residual(wk.arg, wk.res, wk.iw, wk.w, 0)) { status = 3; goto done; } \
    weigh((out), m, wt);                                                     \
    nres++;                                                                  \
  } while (0)

  EVAL_JAC(x);
  for (int k = 0; k < m; k++) cost += res[k] * res[k];
  err = maxabs(res, m);
  status = 1;
  for (it = it0; it < it0 + max_iter; it++) {
    if (err <= tol) { status = 0; break; }
    if (!isfinite(cost)) { status = 2; break; }
    if (it >= STALL_STEPS && cost > (1 - STALL_DROP) * past[it % STALL_STEPS]) { status = 2; break; }
    past[it % STALL_STEPS] = cost;
    normal_matrix(&R, Jr, A);
    jtmul(&R, Jr, res, g);
    if (gtol > 0 && cost > 0) {        /* |J_j . r| / (|J_j| |r|): A_jj = |J_j|^2 */
      double worst = 0;
      for (int p = 0; p < n; p++) {
        double a_pp = A[(size_t)p * (n + 1)];
        if (a_pp > 0) {
          double c = fabs(g[p]) / sqrt(a_pp * cost);
          if (c > worst) worst = c;
        }
      }
      if (worst <= gtol) { status = 2; break; }
    }
    for (int p = 0; p < n; p++) {
      double a_pp = A[(size_t)p * (n + 1)];
      if (a_pp > D[p]) D[p] = a_pp;
    }
    for (;;) {
      for (int p = 0; p < n; p++) {
        for (int q = R.runptr[p]; q < R.runptr[p + 1]; q++) {
          size_t at = (size_t)p * n + R.run[2 * q];
          memcpy(M + at, A + at, (size_t)(R.run[2 * q + 1] - R.run[2 * q]) * sizeof *M);
        }
        M[(size_t)p * (n + 1)] += lam * (D[p] > 1e-12 ? D[p] : 1e-12);
      }
      double pred = 0, cn = INFINITY;
      int ok = !cholesky(M, &R);
      if (ok) {
        for (int p = 0; p < n; p++) v[p] = -g[p];
        cholesky_solve(M, &R, v);
        /* r'' along v from r(x + h v): the acceleration solves the same system */
        for (int c = 0; c < n; c++) xn[R.col[c]] = x[R.col[c]] + GEO_H * v[R.pos[c]];
        EVAL_RES(xn, rh);
        jmul(&R, Jr, v, lin);
        for (int k = 0; k < m; k++) rh[k] = -2.0 / GEO_H * ((rh[k] - res[k]) / GEO_H - lin[k]);
        jtmul(&R, Jr, rh, acc);
        cholesky_solve(M, &R, acc);
        int bend = 2 * scaled_norm(acc, D, n) <= GEO_ALPHA * scaled_norm(v, D, n);
        for (int p = 0; p < n; p++) dx[p] = v[p] + (bend ? 0.5 * acc[p] : 0.0);
        for (int c = 0; c < n; c++) xn[R.col[c]] = x[R.col[c]] + dx[R.pos[c]];
        EVAL_RES(xn, rn);
        cn = 0;
        for (int k = 0; k < m; k++) cn += rn[k] * rn[k];
        jmul(&R, Jr, dx, lin);       /* the model's decrease: |r|^2 - |r + J dx|^2 */
        double lc = 0;
        for (int k = 0; k < m; k++) lc += (res[k] + lin[k]) * (res[k] + lin[k]);
        pred = cost - lc;
      }
      if (ok && isfinite(cn) && cn < cost) {
        double rho = pred > 0 ? (cost - cn) / pred : 1.0, f;
        if (rho > 1) rho = 1;
        f = 2 * rho - 1;
        f = 1 - f * f * f;
        lam *= f > 1.0 / 3 ? f : 1.0 / 3;
        if (lam < 1e-15) lam = 1e-15;
        nu = 2;
        memcpy(x, xn, nx * sizeof *x);
        cost = cn;
        EVAL_JAC(x);
        err = maxabs(res, m);
        break;
      }
      lam *= nu;
      nu *= 2;
      if (lam > 1e16) { status = 2; goto done; }
    }
  }
  if (status == 1 && err <= tol) status = 0;
done:
  if (state) {
    state[0] = lam;
    state[1] = (double)it;
    memcpy(state + 2, D, n * sizeof *D);
    memcpy(state + 2 + n, past, sizeof past);
  }
  if (info) { info[0] = (double)it; info[1] = err; info[2] = (double)nres; info[3] = (double)njac; }
  work_free(&wk);
  rows_free(&R);
  free(buf);
#undef EVAL_JAC
#undef EVAL_RES
  return status;
}
#endif /* TS_BIND_ONLY */

#ifdef TS_NAME
#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define F(suffix) CAT(TS_NAME, suffix)
int F(_jacobian)(const double **arg, double **res, casadi_int *iw, double *w, int mem);
int F(_jacobian_work)(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw, casadi_int *sz_w);
const casadi_int *F(_jacobian_sparsity_out)(casadi_int i);
int F(_residual)(const double **arg, double **res, casadi_int *iw, double *w, int mem);
int F(_residual_work)(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw, casadi_int *sz_w);

int F(_lm)(const double *task, double *x, casadi_int max_iter, double tol, double gtol,
           const double *wt, double *info, double *state) {
  static const ts_system_t sys = {F(_jacobian), F(_jacobian_work), F(_jacobian_sparsity_out),
                                  F(_residual), F(_residual_work)};
  return ts_lm_loop(&sys, task, x, NULL, max_iter, tol, gtol, wt, info, state);
}

int F(_lm_part)(const double *task, double *x, const double *free_, casadi_int max_iter, double tol,
                double gtol, const double *wt, double *info, double *state) {
  static const ts_system_t sys = {F(_jacobian), F(_jacobian_work), F(_jacobian_sparsity_out),
                                  F(_residual), F(_residual_work)};
  return ts_lm_loop(&sys, task, x, free_, max_iter, tol, gtol, wt, info, state);
}
#endif

/* Levenberg-Marquardt with geodesic acceleration over the generated residual and
 * Jacobian of one system.
 *
 * Compiled into the same shared library as the generated code, with
 * -DTS_NAME=<system name>; exports TS_NAME_lm.  Marquardt's diagonal scaling
 * (the running maximum of diag(J^T J), as MINPACK keeps it), Nielsen's update of
 * the damping from the gain ratio, and Transtrum and Sethna's geodesic
 * acceleration ("Improvements to the Levenberg-Marquardt algorithm for nonlinear
 * least-squares minimization", 2012): the second directional derivative of r
 * along the step, from one extra residual, bends the step along the curved
 * valleys the design equations have, which cuts the iterations of a Table 5
 * start 2.5-fold (docs/speed.md).  Dense normal equations,
 * formed row by row from the sparse Jacobian, and a profile Cholesky factorisation:
 * meant for systems of up to a few hundred unknowns.
 *
 *   status = TS_NAME_lm(task, x, max_iter, tol, weights, info)
 *   x: in the start, out the last iterate; weights: NULL, or one per residual row
 *   (0 leaves a row out: the orientation-first stage solves the rotation rows
 *   alone); info[0..3]: iterations, max |weighted r|, residual evaluations,
 *   Jacobian evaluations.
 *   status 0: max |r| <= tol; 1: iterations exhausted; 2: damping diverged (stalled);
 *   3: evaluation failed; 4: out of memory.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#ifndef casadi_int
#define casadi_int long long int
#endif
#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define F(suffix) CAT(TS_NAME, suffix)

int F(_jacobian)(const double **arg, double **res, casadi_int *iw, double *w, int mem);
int F(_jacobian_work)(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw, casadi_int *sz_w);
const casadi_int *F(_jacobian_sparsity_out)(casadi_int i);
int F(_residual)(const double **arg, double **res, casadi_int *iw, double *w, int mem);
int F(_residual_work)(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw, casadi_int *sz_w);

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

/* Cholesky of the n x n matrix M (row-major, lower part used), in place, within its
 * profile: row i of M and of L is zero left of first[i] (the envelope of a matrix is
 * kept by its Cholesky factor).  Rows of L are contiguous, so every inner product runs
 * along memory. */
static int cholesky(double *M, int n, const int *first) {
  for (int i = 0; i < n; i++) {
    double *Li = M + (size_t)i * n;
    int fi = first[i];
    for (int j = fi; j < i; j++) {
      const double *Lj = M + (size_t)j * n;
      int s = fi > first[j] ? fi : first[j];
      Li[j] = (Li[j] - dot(Li + s, Lj + s, j - s)) / Lj[j];
    }
    double d = Li[i] - dot(Li + fi, Li + fi, i - fi);
    if (!(d > 0)) return 1;
    Li[i] = sqrt(d);
  }
  return 0;
}

/* b <- (L L^T)^-1 b */
static void cholesky_solve(const double *L, int n, const int *first, double *b) {
  for (int i = 0; i < n; i++) {
    int fi = first[i];
    b[i] = (b[i] - dot(L + (size_t)i * n + fi, b + fi, i - fi)) / L[i + (size_t)i * n];
  }
  for (int i = n - 1; i >= 0; i--) {
    b[i] /= L[i + (size_t)i * n];
    const double *Li = L + (size_t)i * n;
    for (int k = first[i]; k < i; k++) b[k] -= Li[k] * b[i];
  }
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

/* The Jacobian row by row: for CSR entry e, its column col[e] and its place
 * perm[e] among the CSC nonzeros the generated code writes. */
typedef struct {
  int m, n, nnz;
  int *rowptr, *col, *perm;
  int *pos, *first;       /* the factorisation's order of the unknowns, and its profile */
} rows_t;

/* The unknowns ordered by how many others they share a row with, fewest first: the
 * joint values of one position (which meet only that position's rows) come before the
 * structural unknowns (which meet all), so J^T J is an arrowhead whose profile
 * Cholesky factors each position's block alone and leaves a dense Schur complement on
 * the structural unknowns. */
static int order_unknowns(rows_t *R, const casadi_int *colind, const casadi_int *row) {
  int n = R->n;
  int *degree = malloc((size_t)n * sizeof(int)), *mark = malloc((size_t)n * sizeof(int)),
      *by = malloc((size_t)n * sizeof(int));
  R->pos = malloc((size_t)n * sizeof(int));
  R->first = malloc((size_t)n * sizeof(int));
  if (!degree || !mark || !by || !R->pos || !R->first) {
    free(degree); free(mark); free(by);
    return 0;
  }
  for (int c = 0; c < n; c++) mark[c] = -1;
  for (int c = 0; c < n; c++) {
    int d = 0;
    for (casadi_int e = colind[c]; e < colind[c + 1]; e++) {
      int k = (int)row[e];
      for (int f = R->rowptr[k]; f < R->rowptr[k + 1]; f++)
        if (mark[R->col[f]] != c) { mark[R->col[f]] = c; d++; }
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
  for (int i = 0; i < n; i++) R->first[i] = i;
  for (int k = 0; k < R->m; k++) {
    int lo = n;
    for (int f = R->rowptr[k]; f < R->rowptr[k + 1]; f++)
      if (R->pos[R->col[f]] < lo) lo = R->pos[R->col[f]];
    for (int f = R->rowptr[k]; f < R->rowptr[k + 1]; f++)
      if (R->first[R->pos[R->col[f]]] > lo) R->first[R->pos[R->col[f]]] = lo;
  }
  free(degree); free(mark); free(by);
  return 1;
}

static int rows_alloc(rows_t *R, const casadi_int *sp) {
  int m = (int)sp[0], n = (int)sp[1];
  const casadi_int *colind = sp + 2, *row = sp + 3 + n;
  int nnz = (int)colind[n];
  R->m = m; R->n = n; R->nnz = nnz;
  R->rowptr = calloc((size_t)m + 1, sizeof(int));
  R->col = malloc(((size_t)nnz + 1) * sizeof(int));
  R->perm = malloc(((size_t)nnz + 1) * sizeof(int));
  int *fill = calloc((size_t)m + 1, sizeof(int));
  if (!R->rowptr || !R->col || !R->perm || !fill) { free(fill); return 0; }
  for (int e = 0; e < nnz; e++) R->rowptr[row[e] + 1]++;
  for (int k = 0; k < m; k++) R->rowptr[k + 1] += R->rowptr[k];
  for (int c = 0; c < n; c++)            /* columns ascending within each row */
    for (casadi_int e = colind[c]; e < colind[c + 1]; e++) {
      int k = (int)row[e], at = R->rowptr[k] + fill[k]++;
      R->col[at] = c;
      R->perm[at] = (int)e;
    }
  free(fill);
  return order_unknowns(R, colind, row);
}

static void rows_free(rows_t *R) {
  free(R->rowptr); free(R->col); free(R->perm); free(R->pos); free(R->first);
}

/* out = J v (out has m entries) */
static void jmul(const rows_t *R, const double *Jnz, const double *v, double *out) {
  for (int k = 0; k < R->m; k++) {
    double s = 0;
    for (int e = R->rowptr[k]; e < R->rowptr[k + 1]; e++) s += Jnz[R->perm[e]] * v[R->col[e]];
    out[k] = s;
  }
}

/* out = J^T u (out has n entries) */
static void jtmul(const rows_t *R, const double *Jnz, const double *u, double *out) {
  memset(out, 0, R->n * sizeof *out);
  for (int k = 0; k < R->m; k++)
    for (int e = R->rowptr[k]; e < R->rowptr[k + 1]; e++) out[R->col[e]] += Jnz[R->perm[e]] * u[k];
}

/* A = J^T J in the factorisation's order (R->pos), lower triangle, row-major: each
 * row of J adds its outer product */
static void normal_matrix(const rows_t *R, const double *Jnz, double *A) {
  int n = R->n;
  memset(A, 0, sizeof(double) * (size_t)n * n);
  for (int k = 0; k < R->m; k++)
    for (int e = R->rowptr[k]; e < R->rowptr[k + 1]; e++) {
      double v = Jnz[R->perm[e]];
      int pe = R->pos[R->col[e]];
      for (int f = R->rowptr[k]; f <= e; f++) {
        int pf = R->pos[R->col[f]];
        A[pe > pf ? (size_t)pe * n + pf : (size_t)pf * n + pe] += v * Jnz[R->perm[f]];
      }
    }
}

/* b (original order) -> L L^T solve in the factorisation's order -> out (original order) */
static void solve_in_order(const rows_t *R, const double *L, const double *b, double *tmp,
                           double *out) {
  for (int c = 0; c < R->n; c++) tmp[R->pos[c]] = b[c];
  cholesky_solve(L, R->n, R->first, tmp);
  for (int c = 0; c < R->n; c++) out[c] = tmp[R->pos[c]];
}

static double scaled_norm(const double *v, const double *D, int n) {
  double s = 0;
  for (int c = 0; c < n; c++) s += D[c] * v[c] * v[c];
  return sqrt(s);
}

int F(_lm)(const double *task, double *x, casadi_int max_iter, double tol, const double *wt,
           double *info) {
  const casadi_int *sp = F(_jacobian_sparsity_out)(1);
  casadi_int a, r, i, w, a2, r2, i2, w2;
  F(_jacobian_work)(&a, &r, &i, &w);
  F(_residual_work)(&a2, &r2, &i2, &w2);
  work_t wk = {0};
  rows_t R = {0};
  int m = (int)sp[0], n = (int)sp[1], nnz = (int)sp[2 + n];
  double *buf = malloc(sizeof(double) * (4 * (size_t)m + nnz + 2 * (size_t)n * n + 6 * (size_t)n));
  if (!buf || !rows_alloc(&R, sp) ||
      !work_alloc(&wk, a > a2 ? a : a2, r > r2 ? r : r2, i > i2 ? i : i2, w > w2 ? w : w2)) {
    free(buf); rows_free(&R); work_free(&wk);
    return 4;
  }
  double *res = buf, *rn = res + m, *rh = rn + m, *lin = rh + m, *Jnz = lin + m,
         *A = Jnz + nnz, *M = A + (size_t)n * n, *g = M + (size_t)n * n, *D = g + n,
         *v = D + n, *acc = v + n, *dx = acc + n, *xn = dx + n;
  long nres = 0, njac = 0, it = 0;
  int status = 4;
  double lam = 1e-3, nu = 2.0, cost = 0, err = INFINITY;
  memset(D, 0, n * sizeof *D);

#define EVAL_JAC(xv)                                                         \
  do {                                                                       \
    wk.arg[0] = (xv); wk.arg[1] = task; wk.res[0] = res; wk.res[1] = Jnz;     \
    if (F(_jacobian)(wk.arg, wk.res, wk.iw, wk.w, 0)) { status = 3; goto done; } \
    weigh(res, m, wt);                                                       \
    if (wt) for (int k = 0; k < m; k++)                                      \
      for (int e = R.rowptr[k]; e < R.rowptr[k + 1]; e++) Jnz[R.perm[e]] *= wt[k]; \
    njac++;                                                                  \
  } while (0)
#define EVAL_RES(xv, out)                                                    \
  do {                                                                       \
    wk.arg[0] = (xv); wk.arg[1] = task; wk.res[0] = (out);                   \
    if (F(_residual)(wk.arg, wk.res, wk.iw, wk.w, 0)) { status = 3; goto done; } \
    weigh((out), m, wt);                                                     \
    nres++;                                                                  \
  } while (0)

  EVAL_JAC(x);
  for (int k = 0; k < m; k++) cost += res[k] * res[k];
  err = maxabs(res, m);
  status = 1;
  for (it = 0; it < max_iter; it++) {
    if (err <= tol) { status = 0; break; }
    if (!isfinite(cost)) { status = 2; break; }
    normal_matrix(&R, Jnz, A);
    jtmul(&R, Jnz, res, g);
    for (int c = 0; c < n; c++) {
      double a_cc = A[(size_t)R.pos[c] * (n + 1)];
      if (a_cc > D[c]) D[c] = a_cc;
    }
    for (;;) {
      memcpy(M, A, sizeof(double) * (size_t)n * n);
      for (int c = 0; c < n; c++)
        M[(size_t)R.pos[c] * (n + 1)] += lam * (D[c] > 1e-12 ? D[c] : 1e-12);
      double pred = 0, cn = INFINITY;
      int ok = !cholesky(M, n, R.first);
      if (ok) {
        for (int c = 0; c < n; c++) xn[c] = -g[c];
        solve_in_order(&R, M, xn, dx, v);
        /* r'' along v from r(x + h v): the acceleration solves the same system */
        for (int c = 0; c < n; c++) xn[c] = x[c] + GEO_H * v[c];
        EVAL_RES(xn, rh);
        jmul(&R, Jnz, v, lin);
        for (int k = 0; k < m; k++) rh[k] = 2.0 / GEO_H * ((rh[k] - res[k]) / GEO_H - lin[k]);
        jtmul(&R, Jnz, rh, acc);
        for (int c = 0; c < n; c++) xn[c] = -acc[c];
        solve_in_order(&R, M, xn, dx, acc);
        int bend = 2 * scaled_norm(acc, D, n) <= GEO_ALPHA * scaled_norm(v, D, n);
        for (int c = 0; c < n; c++) dx[c] = v[c] + (bend ? 0.5 * acc[c] : 0.0);
        for (int c = 0; c < n; c++) xn[c] = x[c] + dx[c];
        EVAL_RES(xn, rn);
        cn = 0;
        for (int k = 0; k < m; k++) cn += rn[k] * rn[k];
        jmul(&R, Jnz, dx, lin);       /* the model's decrease: |r|^2 - |r + J dx|^2 */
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
        memcpy(x, xn, n * sizeof *x);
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
  if (info) { info[0] = (double)it; info[1] = err; info[2] = (double)nres; info[3] = (double)njac; }
  work_free(&wk);
  rows_free(&R);
  free(buf);
#undef EVAL_JAC
#undef EVAL_RES
  return status;
}

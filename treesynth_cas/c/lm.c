/* Levenberg-Marquardt over the generated residual and Jacobian of one system.
 *
 * Compiled into the same shared library as the generated code, with
 * -DTS_NAME=<system name>; exports TS_NAME_lm.  Marquardt's diagonal scaling
 * (the running maximum of diag(J^T J), as MINPACK keeps it) and Nielsen's
 * update of the damping from the gain ratio.  Dense normal equations with a
 * Cholesky factorisation: meant for systems of up to a few hundred unknowns.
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

/* Cholesky of the n x n matrix M (column-major, lower part used), in place. */
static int cholesky(double *M, int n) {
  for (int j = 0; j < n; j++) {
    double d = M[j + j * n];
    for (int k = 0; k < j; k++) d -= M[j + k * n] * M[j + k * n];
    if (!(d > 0)) return 1;
    d = sqrt(d);
    M[j + j * n] = d;
    for (int i = j + 1; i < n; i++) {
      double s = M[i + j * n];
      for (int k = 0; k < j; k++) s -= M[i + k * n] * M[j + k * n];
      M[i + j * n] = s / d;
    }
  }
  return 0;
}

static void cholesky_solve(const double *L, int n, double *b) {
  for (int i = 0; i < n; i++) {
    double s = b[i];
    for (int k = 0; k < i; k++) s -= L[i + k * n] * b[k];
    b[i] = s / L[i + i * n];
  }
  for (int i = n - 1; i >= 0; i--) {
    double s = b[i];
    for (int k = i + 1; k < n; k++) s -= L[k + i * n] * b[k];
    b[i] = s / L[i + i * n];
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

int F(_lm)(const double *task, double *x, casadi_int max_iter, double tol, const double *wt,
           double *info) {
  const casadi_int *sp = F(_jacobian_sparsity_out)(1);
  int m = (int)sp[0], n = (int)sp[1];
  const casadi_int *colind = sp + 2, *row = sp + 3 + n;
  int nnz = (int)colind[n];
  casadi_int a, r, i, w, a2, r2, i2, w2;
  F(_jacobian_work)(&a, &r, &i, &w);
  F(_residual_work)(&a2, &r2, &i2, &w2);
  work_t wk;
  int status = 4;
  double *buf = malloc(sizeof(double) * (2 * m + nnz + (size_t)m * n + 2 * (size_t)n * n + 5 * n));
  if (!buf || !work_alloc(&wk, a > a2 ? a : a2, r > r2 ? r : r2, i > i2 ? i : i2, w > w2 ? w : w2)) {
    free(buf);
    return 4;
  }
  double *res = buf, *rn = res + m, *Jnz = rn + m, *J = Jnz + nnz, *A = J + (size_t)m * n,
         *M = A + (size_t)n * n, *g = M + (size_t)n * n, *D = g + n, *dx = D + n, *xn = dx + n,
         *Adx = xn + n;
  long nres = 0, njac = 0, it = 0;
  double lam = 1e-3, nu = 2.0, cost = 0, err = INFINITY;
  memset(D, 0, n * sizeof *D);

#define EVAL_JAC(xv)                                                         \
  do {                                                                       \
    wk.arg[0] = (xv); wk.arg[1] = task; wk.res[0] = res; wk.res[1] = Jnz;     \
    if (F(_jacobian)(wk.arg, wk.res, wk.iw, wk.w, 0)) { status = 3; goto done; } \
    weigh(res, m, wt);                                                       \
    if (wt) for (casadi_int q = 0; q < nnz; q++) Jnz[q] *= wt[row[q]];       \
    njac++;                                                                  \
  } while (0)

  EVAL_JAC(x);
  for (int k = 0; k < m; k++) cost += res[k] * res[k];
  err = maxabs(res, m);
  status = 1;
  for (it = 0; it < max_iter; it++) {
    if (err <= tol) { status = 0; break; }
    if (!isfinite(cost)) { status = 2; break; }
    memset(J, 0, sizeof(double) * (size_t)m * n);
    for (int c = 0; c < n; c++)
      for (casadi_int k = colind[c]; k < colind[c + 1]; k++) J[row[k] + (size_t)c * m] = Jnz[k];
    for (int c = 0; c < n; c++) {               /* A = J^T J (lower), g = J^T r */
      const double *Jc = J + (size_t)c * m;
      double s = 0;
      for (int k = 0; k < m; k++) s += Jc[k] * res[k];
      g[c] = s;
      for (int c2 = c; c2 < n; c2++) {
        const double *J2 = J + (size_t)c2 * m;
        double t = 0;
        for (casadi_int k = colind[c2]; k < colind[c2 + 1]; k++) t += Jc[row[k]] * Jnz[k];
        A[c2 + (size_t)c * n] = t;
        A[c + (size_t)c2 * n] = t;
        (void)J2;
      }
      if (A[c + (size_t)c * n] > D[c]) D[c] = A[c + (size_t)c * n];
    }
    for (;;) {
      memcpy(M, A, sizeof(double) * (size_t)n * n);
      for (int c = 0; c < n; c++) M[c + (size_t)c * n] += lam * (D[c] > 1e-12 ? D[c] : 1e-12);
      int ok = !cholesky(M, n);
      double pred = 0, cn = 0;
      if (ok) {
        for (int c = 0; c < n; c++) dx[c] = -g[c];
        cholesky_solve(M, n, dx);
        for (int c = 0; c < n; c++) xn[c] = x[c] + dx[c];
        wk.arg[0] = xn; wk.arg[1] = task; wk.res[0] = rn;
        if (F(_residual)(wk.arg, wk.res, wk.iw, wk.w, 0)) { status = 3; goto done; }
        weigh(rn, m, wt);
        nres++;
        for (int k = 0; k < m; k++) cn += rn[k] * rn[k];
        for (int c = 0; c < n; c++) {
          double s = 0;
          for (int c2 = 0; c2 < n; c2++) s += A[c + (size_t)c2 * n] * dx[c2];
          Adx[c] = s;
        }
        for (int c = 0; c < n; c++) pred -= dx[c] * (2 * g[c] + Adx[c]);
      }
      if (ok && isfinite(cn) && pred > 0 && cn < cost) {
        double rho = (cost - cn) / pred, f = 2 * rho - 1;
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
  free(buf);
#undef EVAL_JAC
  return status;
}

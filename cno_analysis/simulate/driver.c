/* Hand-written loops of the compiled simulator backend (cno_analysis/simulate/compiled.py).
 *
 * This file holds glue only: loops over a neighbour pair list and over robots, the leader
 * bookkeeping, the sensing cut-off test and the RK4 stages. Every formula of the paper is
 * evaluated by calling the C functions that CasADi generated from the model's Functions
 * (cno_pair_force = eq. 7, cno_stage_lin = eq. 3, 4, 8, 10, cno_unicycle = eq. 3);
 * the generated code is prepended to this file before compilation, together with the macros
 * SZ_ARG, SZ_RES, SZ_IW, SZ_W (the largest work sizes of those functions).
 *
 * Determinism: pair contributions are computed per pair (in parallel) into per-pair slots, then
 * each robot gathers its own slots in the fixed order of its CSR row (rowptr, ent). No sum
 * depends on the thread count or schedule, so a run is bitwise reproducible on one machine.
 *
 * Layout: q is (n, 3) row-major; per-robot 2-vectors are (n, 2) row-major; the pair list is
 * (pi[p], pj[p]), p < np, each unordered pair once; robot r's contributions are the entries
 * e = ent[rowptr[r] .. rowptr[r+1]-1]: e >= 0 means +slot[e] (r = pi[e]), e < 0 means
 * -slot[-e-1] (r = pj). rot = (cos theta_oi, sin theta_oi) per robot. par (doubles):
 *   0-3 potential [c_a, l_a, c_r, l_r], 4 sensing_distance^2, 5-6 alpha1, alpha2,
 *   7-8 k, gamma, 9 feedforward (1/0), 10 v_max, 11 w_max, 12 literal (1/0), 13 leader (1/0).
 */

#ifdef _OPENMP
#include <omp.h>
#endif

#define DECLARE_WORK \
  const casadi_real* arg[SZ_ARG]; casadi_real* res[SZ_RES]; \
  casadi_int iw[SZ_IW + 1]; casadi_real w[SZ_W + 1]

/* Workspace layout inside wk (doubles): per robot, then per pair. */
#define WK_F(n)      (0)
#define WK_DF(n)     (2 * (n))
#define WK_PDOT(n)   (4 * (n))
#define WK_PR(n)     (6 * (n))
#define WK_PRDOT(n)  (8 * (n))
#define WK_PDTMP(n)  (10 * (n))
#define WK_OUTTMP(n) (12 * (n))
#define WK_LIN(n)    (16 * (n))
#define LIN_W        11
#define WK_PAIR(n)   (27 * (n))
/* per pair: J (4 np), slot (2 np), r2tmp (np) */

CASADI_SYMBOL_EXPORT long long cno_workspace_size(long long n, long long np) {
  return 27 * n + 7 * np;
}

static int g_threads = 1;

CASADI_SYMBOL_EXPORT void cno_set_threads(int t) {
#ifdef _OPENMP
  if (t > 0) { omp_set_num_threads(t); g_threads = t; }
#else
  (void) t;
#endif
}

CASADI_SYMBOL_EXPORT int cno_threads(void) {
#ifdef _OPENMP
  return omp_get_max_threads();
#else
  return 1;
#endif
}

static void gather(long long n, const long long* rowptr, const int* ent, const double* slot,
                   double* acc) {
  long long r;
#pragma omp parallel for schedule(static)
  for (r = 0; r < n; ++r) {
    double a0 = 0.0, a1 = 0.0;
    long long e;
    for (e = rowptr[r]; e < rowptr[r + 1]; ++e) {
      const int s = ent[e];
      if (s >= 0) { a0 += slot[2 * s]; a1 += slot[2 * s + 1]; }
      else { a0 -= slot[2 * (-s - 1)]; a1 -= slot[2 * (-s - 1) + 1]; }
    }
    acc[2 * r] = a0; acc[2 * r + 1] = a1;
  }
}

/* One evaluation of the closed-loop right-hand side at state q.
 * ref = [P_r(2), P_r_dot(2)] of the scenario; so, rot = obstacle switch and rotation per robot.
 * Outputs: qdot (n,3); out (n,4) = v, w, rho, dphi; Pd (n,2); r2 (np) squared pair distances;
 * near2 (n, may be NULL) each robot's smallest r2 over its listed pairs (inf if none). */
CASADI_SYMBOL_EXPORT int cno_rhs(long long n, long long np, const int* pi, const int* pj,
                                 const long long* rowptr, const int* ent,
                                 const double* q, const double* ref, const double* so,
                                 const double* rot, const double* par, double* wk,
                                 double* qdot, double* out, double* Pd, double* r2,
                                 double* near2) {
  double* F = wk + WK_F(n);
  double* dF = wk + WK_DF(n);
  double* Pdot = wk + WK_PDOT(n);
  double* Pr = wk + WK_PR(n);
  double* Prdot = wk + WK_PRDOT(n);
  double* J = wk + WK_PAIR(n);
  double* slot = J + 4 * np;
  double* lin = wk + WK_LIN(n);
  const double sd2 = par[4];
  const int leader = par[13] != 0.0;
  int error = 0;
  long long i, p;

  /* Pass 1: pair force f(P_i - P_j) of (eq. 7) and its Jacobian, for sensed pairs.
   * One thread: scatter F_i += f, F_j -= f in pair order. Several: per-pair slots, then each
   * robot gathers its slots in CSR order. Both add robot r's contributions in the order of the
   * other robot's index (the pair list is sorted by (i, j)), so they are bitwise identical. */
  if (g_threads <= 1) {
    DECLARE_WORK;
    double d[2], f[2];
    const double theta[4] = {par[0], par[1], par[2], par[3]};
    for (i = 0; i < 2 * n; ++i) F[i] = 0.0;
    if (near2) for (i = 0; i < n; ++i) near2[i] = INFINITY;
    arg[0] = d; arg[1] = theta; res[0] = f;
    for (p = 0; p < np; ++p) {
      const int a = pi[p], b = pj[p];
      const double dx = q[3 * a] - q[3 * b], dy = q[3 * a + 1] - q[3 * b + 1];
      const double rr = dx * dx + dy * dy;
      r2[p] = rr;
      if (near2) {  /* branch-free minimum (minsd) */
        const double ma = near2[a], mb = near2[b];
        near2[a] = rr < ma ? rr : ma;
        near2[b] = rr < mb ? rr : mb;
      }
      if (rr < sd2) {
        d[0] = dx; d[1] = dy;
        res[1] = J + 4 * p;
        if (cno_pair_force(arg, res, iw, w, 0)) return 11;
        F[2 * a] += f[0]; F[2 * a + 1] += f[1];
        F[2 * b] -= f[0]; F[2 * b + 1] -= f[1];
      }
    }
  } else {
#pragma omp parallel
    {
      DECLARE_WORK;
      double d[2];
      /* A private copy of the potential: the compiler may then hoist its loads (and, with
       * -freciprocal-math, the reciprocals of l_a and l_r) out of the loop. */
      const double theta[4] = {par[0], par[1], par[2], par[3]};
#pragma omp for schedule(static)
      for (p = 0; p < np; ++p) {
        const int a = pi[p], b = pj[p];
        const double dx = q[3 * a] - q[3 * b], dy = q[3 * a + 1] - q[3 * b + 1];
        const double rr = dx * dx + dy * dy;
        r2[p] = rr;
        if (rr < sd2) {
          d[0] = dx; d[1] = dy;
          arg[0] = d; arg[1] = theta;
          res[0] = slot + 2 * p; res[1] = J + 4 * p;
          if (cno_pair_force(arg, res, iw, w, 0)) error = 11;
        } else {
          slot[2 * p] = 0.0; slot[2 * p + 1] = 0.0;
        }
      }
    }
    if (error) return error;
    gather(n, rowptr, ent, slot, F);
    if (near2) {
#pragma omp parallel for schedule(static)
      for (i = 0; i < n; ++i) {
        double m = INFINITY;
        long long e;
        for (e = rowptr[i]; e < rowptr[i + 1]; ++e) {
          const int s = ent[e];
          const double rr = r2[s >= 0 ? s : -s - 1];
          if (rr < m) m = rr;
        }
        near2[i] = m;
      }
    }
  }
  if (leader) { F[0] = 0.0; F[1] = 0.0; }

  /* References: the leader (robot 0) tracks P_r; the others track the leader's position. */
  for (i = 0; i < n; ++i) {
    if (leader && i > 0) { Pr[2 * i] = q[0]; Pr[2 * i + 1] = q[1]; }
    else { Pr[2 * i] = ref[0]; Pr[2 * i + 1] = ref[1]; }
  }

  /* Stage A: per robot, one evaluation of stage_lin: desired point (eq. 10), velocity
   * (eq. 3, 4), and w at zero rates with its gradient over the rates (P_r_dot, F_dot). */
#pragma omp parallel
  {
    DECLARE_WORK;
#pragma omp for schedule(static)
    for (i = 0; i < n; ++i) {
      double* L = lin + LIN_W * i;
      arg[0] = q + 3 * i; arg[1] = Pr + 2 * i; arg[2] = F + 2 * i; arg[3] = so + i;
      arg[4] = rot + 2 * i; arg[5] = par + 12; arg[6] = par + 5; arg[7] = par + 7;
      arg[8] = par + 9; arg[9] = par + 10;
      res[0] = Pd + 2 * i; res[1] = Pdot + 2 * i; res[2] = L; res[3] = L + 1; res[4] = L + 5;
      res[5] = L + 8; res[6] = out + 4 * i + 2; res[7] = out + 4 * i + 3; res[8] = out + 4 * i;
      if (cno_stage_lin(arg, res, iw, w, 0)) error = 21;
    }
  }
  if (error) return error;
  for (i = 0; i < n; ++i) {
    if (leader && i > 0) { Prdot[2 * i] = Pdot[0]; Prdot[2 * i + 1] = Pdot[1]; }
    else { Prdot[2 * i] = ref[2]; Prdot[2 * i + 1] = ref[3]; }
  }

  /* Pass 2: J(P_i - P_j) (Pdot_i - Pdot_j) per sensed pair, into dF_i/dt (scatter with one
   * thread, slots and gather with several; the same order, as in pass 1). */
  if (g_threads <= 1) {
    for (i = 0; i < 2 * n; ++i) dF[i] = 0.0;
    for (p = 0; p < np; ++p) {
      if (r2[p] < sd2) {
        const int a = pi[p], b = pj[p];
        const double u0 = Pdot[2 * a] - Pdot[2 * b], u1 = Pdot[2 * a + 1] - Pdot[2 * b + 1];
        const double t0 = J[4 * p] * u0 + J[4 * p + 2] * u1;
        const double t1 = J[4 * p + 1] * u0 + J[4 * p + 3] * u1;
        dF[2 * a] += t0; dF[2 * a + 1] += t1;
        dF[2 * b] -= t0; dF[2 * b + 1] -= t1;
      }
    }
  } else {
#pragma omp parallel for schedule(static)
    for (p = 0; p < np; ++p) {
      if (r2[p] < sd2) {
        const int a = pi[p], b = pj[p];
        const double u0 = Pdot[2 * a] - Pdot[2 * b], u1 = Pdot[2 * a + 1] - Pdot[2 * b + 1];
        /* J is column-major: J[0] = J00, J[1] = J10, J[2] = J01, J[3] = J11. */
        slot[2 * p] = J[4 * p] * u0 + J[4 * p + 2] * u1;
        slot[2 * p + 1] = J[4 * p + 1] * u0 + J[4 * p + 3] * u1;
      }
    }
    gather(n, rowptr, ent, slot, dF);
  }
  if (leader) { dF[0] = 0.0; dF[1] = 0.0; }

  /* Stage C: w = w0 + (dw/drates) . (P_r_dot, F_dot), exact because w is affine in the
   * rates; saturation; q_dot = q_dot0 + (dq_dot/dw) w, exact because eq. 3 is linear in w. */
  {
    const double wmax = par[11];
#pragma omp parallel for schedule(static)
    for (i = 0; i < n; ++i) {
      const double* L = lin + LIN_W * i;
      double wi = L[0] + L[1] * Prdot[2 * i] + L[2] * Prdot[2 * i + 1]
                  + L[3] * dF[2 * i] + L[4] * dF[2 * i + 1];
      wi = fmin(fmax(wi, -wmax), wmax);
      out[4 * i + 1] = wi;
      qdot[3 * i] = L[5] + L[8] * wi;
      qdot[3 * i + 1] = L[6] + L[9] * wi;
      qdot[3 * i + 2] = L[7] + L[10] * wi;
    }
  }
  return 0;
}

static int list_invalid(long long n, const double* q, const double* Pb, double half_skin2) {
  long long i;
  for (i = 0; i < n; ++i) {
    const double dx = q[3 * i] - Pb[2 * i], dy = q[3 * i + 1] - Pb[2 * i + 1];
    if (!(dx * dx + dy * dy <= half_skin2)) return 1;
  }
  return 0;
}

static void axpy(long long m, const double* x, double a, const double* y, double* z) {
  long long i;
#pragma omp parallel for schedule(static)
  for (i = 0; i < m; ++i) z[i] = x[i] + a * y[i];
}

static void rk4_combine(long long m, const double* q0, double dt, const double* k1,
                        const double* k2, const double* k3, const double* k4, double* q1) {
  long long i;
#pragma omp parallel for schedule(static)
  for (i = 0; i < m; ++i) q1[i] = q0[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

/* One classical RK4 step of the closed loop from q0 over dt. ref3 = the reference at t,
 * t + dt/2, t + dt (4 doubles each). The obstacle switches so, rot are held over the step.
 * Pb = positions at which the neighbour list was built; the step is refused (return 1) when a
 * stage position has moved more than half the skin from them (sqrt(half_skin2)).
 * The outputs out, Pd, r2, near2 are those of the evaluation at q0.
 * k must hold 4 * 3n doubles and qs 3n doubles. */
CASADI_SYMBOL_EXPORT int cno_rk4(long long n, long long np, const int* pi, const int* pj,
                                 const long long* rowptr, const int* ent,
                                 const double* q0, double dt, const double* ref3,
                                 const double* so, const double* rot, const double* par,
                                 double* wk, const double* Pb, double half_skin2, double* qs,
                                 double* k, double* q1, double* out, double* Pd, double* r2,
                                 double* near2) {
  double* Pdtmp = wk + WK_PDTMP(n);
  double* outtmp = wk + WK_OUTTMP(n);
  double* r2tmp = wk + WK_PAIR(n) + 6 * np;
  const long long m = 3 * n;
  double* k1 = k; double* k2 = k + m; double* k3 = k + 2 * m; double* k4 = k + 3 * m;
  int flag;
  if (list_invalid(n, q0, Pb, half_skin2)) return 1;
  flag = cno_rhs(n, np, pi, pj, rowptr, ent, q0, ref3, so, rot, par, wk, k1, out, Pd, r2,
                 near2);
  if (flag) return flag;
  axpy(m, q0, 0.5 * dt, k1, qs);
  if (list_invalid(n, qs, Pb, half_skin2)) return 1;
  flag = cno_rhs(n, np, pi, pj, rowptr, ent, qs, ref3 + 4, so, rot, par, wk, k2, outtmp, Pdtmp,
                 r2tmp, 0);
  if (flag) return flag;
  axpy(m, q0, 0.5 * dt, k2, qs);
  if (list_invalid(n, qs, Pb, half_skin2)) return 1;
  flag = cno_rhs(n, np, pi, pj, rowptr, ent, qs, ref3 + 4, so, rot, par, wk, k3, outtmp, Pdtmp,
                 r2tmp, 0);
  if (flag) return flag;
  axpy(m, q0, dt, k3, qs);
  if (list_invalid(n, qs, Pb, half_skin2)) return 1;
  flag = cno_rhs(n, np, pi, pj, rowptr, ent, qs, ref3 + 8, so, rot, par, wk, k4, outtmp, Pdtmp,
                 r2tmp, 0);
  if (flag) return flag;
  rk4_combine(m, q0, dt, k1, k2, k3, k4, q1);
  return 0;
}

/* Unicycle right-hand side (eq. 3) for held commands vw (n,2) = (v, w) per robot. */
static int hold_rhs(long long n, const double* q, const double* vw, double* qdot) {
  long long i;
  int error = 0;
#pragma omp parallel
  {
    DECLARE_WORK;
#pragma omp for schedule(static)
    for (i = 0; i < n; ++i) {
      arg[0] = q + 3 * i; arg[1] = vw + 2 * i; arg[2] = vw + 2 * i + 1;
      res[0] = qdot + 3 * i;
      if (cno_unicycle(arg, res, iw, w, 0)) error = 41;
    }
  }
  return error;
}

/* One RK4 step of (eq. 3) with the commands held (zero-order hold of sampled-data control). */
CASADI_SYMBOL_EXPORT int cno_hold_rk4(long long n, const double* q0, double dt, const double* vw,
                                      double* qs, double* k, double* q1) {
  const long long m = 3 * n;
  double* k1 = k; double* k2 = k + m; double* k3 = k + 2 * m; double* k4 = k + 3 * m;
  int flag;
  if ((flag = hold_rhs(n, q0, vw, k1))) return flag;
  axpy(m, q0, 0.5 * dt, k1, qs);
  if ((flag = hold_rhs(n, qs, vw, k2))) return flag;
  axpy(m, q0, 0.5 * dt, k2, qs);
  if ((flag = hold_rhs(n, qs, vw, k3))) return flag;
  axpy(m, q0, dt, k3, qs);
  if ((flag = hold_rhs(n, qs, vw, k4))) return flag;
  rk4_combine(m, q0, dt, k1, k2, k3, k4, q1);
  return 0;
}

/* Hand-written loops of the compiled simulator backend (cno_analysis/simulate/compiled.py).
 *
 * This file holds glue only: loops over a neighbour pair list and over robots, the leader
 * bookkeeping, the sensing cut-off test and the RK4 stages. Every formula of the paper is
 * evaluated by calling the C functions that CasADi generated from the model's Functions
 * (cno_pair_force = eq. 7, cno_stage_lin = eq. 3, 4, 8, 10, cno_unicycle = eq. 3);
 * the generated code is prepended to this file before compilation, together with the macros
 * SZ_ARG, SZ_RES, SZ_IW, SZ_W (the largest work sizes of those functions).
 *
 * Structure: one evaluation of the right-hand side is three phases, each ending in a barrier:
 * (1) per listed pair, the pair force f and Jacobian J (eq. 7), once per unordered pair (the
 * sensed pairs are compacted first, so the cut-off test is not a mispredicted branch);
 * (2) per robot, F_i gathered from its CSR row, then stage_lin; (3) per robot, dF_i/dt gathered
 * from its row (J (Pdot_i - Pdot_j): f is odd and J even in d, so robot j reuses pair (i, j)'s
 * values), w, q_dot and that robot's RK4 stage update. An RK4 step is one parallel region with
 * 12 barriers (no fork/join per loop), so a thread descheduled by a busy machine stalls the
 * others at most 12 times per step.
 *
 * Determinism: every sum is a per-robot gather in the fixed order of the robot's CSR row
 * (ascending other index), computed by the same code for any thread count; each pair's f, J
 * depend only on its d. So no result depends on the thread count or schedule (bitwise), nor on
 * the neighbour list's skin (unsensed listed pairs contribute exact zeros), and a run is
 * bitwise reproducible on one machine.
 *
 * Layout: q is (n, 3) row-major; per-robot 2-vectors are (n, 2) row-major; the pair list is
 * (pi[p], pj[p]), p < np, each unordered pair once, sorted by (pi, pj); robot r's entries are
 * e = rowptr[r] .. rowptr[r+1]-1 with pair cpair[e], other robot cother[e] and sign csign[e]
 * (+1 when r = pi[p], -1 when r = pj[p]). rot = (cos theta_oi, sin theta_oi) per robot.
 * par (doubles):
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
#define WK_PDOT(n)   (0)
#define WK_PDTMP(n)  (2 * (n))
#define WK_OUTTMP(n) (4 * (n))
#define WK_LIN(n)    (8 * (n))
#define LIN_W        11
#define WK_PAIR(n)   (19 * (n))
/* per pair: fJ (6 np: f0, f1, J00, J10, J01, J11), r2tmp (np), compacted sensed pairs (3 np) */
#define FJ_W         6

CASADI_SYMBOL_EXPORT long long cno_workspace_size(long long n, long long np) {
  return 19 * n + 10 * np;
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

/* Everything one evaluation of the right-hand side reads besides the state. */
typedef struct {
  long long n, np;
  const int *pi, *pj;
  const long long* rowptr;
  const int *cpair, *cother;  /* CSR entries: pair index, other robot */
  const double* csign;         /* +1 (row robot is pi[p]) or -1 (it is pj[p]) */
  const double *so, *rot, *par;
  double* wk;
  /* Flags, one per RK4 stage and phase: each is written only inside its phase's work-shared
   * loop and read only after that loop's barrier, so every thread takes the same branch. */
  volatile int err_pairs[4], err_a[4], expired[4];
} rhs_ctx;

/* What phase 3 does with robot i's q_dot (k = the stage's slope, qs = the next stage's state). */
enum { COMBINE_NONE, COMBINE_STAGE, COMBINE_FINAL };

/* The contiguous share [lo, hi) of m items of the calling thread, as schedule(static) would
 * give it (the whole range outside a parallel region). */
static void thread_range(long long m, long long* lo, long long* hi) {
#ifdef _OPENMP
  const long long t = omp_get_thread_num(), nt = omp_get_num_threads();
#else
  const long long t = 0, nt = 1;
#endif
  *lo = m * t / nt;
  *hi = m * (t + 1) / nt;
}

/* The pair kernel on the compacted entries e = lo .. hi-1 of cd = (dx, dy, p): f and J of pair p
 * into fJ + FJ_W p. Returns a kernel error flag (0). */
static int eval_sensed(const double* cd, long long lo, long long hi, const double* theta,
                       double* fJ) {
  long long e;
#if CNO_PAIR_V2
  /* Two pairs per call (an odd last pair fills both lanes); a lane's values depend only on its
   * own d, so the pairing (which follows the thread's share) does not change any result. */
  for (e = lo; e < hi; e += 2) {
    const long long e2 = e + 1 < hi ? e + 1 : e;
    const cno_v2d d0 = {cd[3 * e], cd[3 * e2]}, d1 = {cd[3 * e + 1], cd[3 * e2 + 1]};
    cno_v2d o[FJ_W];
    double* oa = fJ + FJ_W * (long long) cd[3 * e + 2];
    double* ob = fJ + FJ_W * (long long) cd[3 * e2 + 2];
    int l;
    cno_pair_force_v2(&d0, &d1, theta, o);
    for (l = 0; l < FJ_W; ++l) { oa[l] = o[l][0]; ob[l] = o[l][1]; }
  }
  return 0;
#else
  DECLARE_WORK;
  double d[2];
  arg[0] = d; arg[1] = theta;
  for (e = lo; e < hi; ++e) {
    double* out = fJ + FJ_W * (long long) cd[3 * e + 2];
    d[0] = cd[3 * e]; d[1] = cd[3 * e + 1];
    res[0] = out; res[1] = out + 2;
    if (cno_pair_force(arg, res, iw, w, 0)) return 11;
  }
  return 0;
#endif
}

/* Test hook: the pair kernel as the pair phase evaluates it, on m relative positions d (m, 2)
 * with the potential par[0..3]; out (m, 6) = f0, f1, J00, J10, J01, J11; cd: 3 m doubles.
 * Returns 1 when the two-lane kernel is compiled in, 0 for the scalar one, < 0 on error. */
CASADI_SYMBOL_EXPORT int cno_pair_values(long long m, const double* d, const double* par,
                                         double* out, double* cd) {
  long long e;
  const double theta[4] = {par[0], par[1], par[2], par[3]};
  for (e = 0; e < m; ++e) { cd[3 * e] = d[2 * e]; cd[3 * e + 1] = d[2 * e + 1]; cd[3 * e + 2] = (double) e; }
  if (eval_sensed(cd, 0, m, theta, out)) return -11;
  return CNO_PAIR_V2;
}

/* Phase 1 (each thread its share of the pairs, then a barrier; call from inside a parallel
 * region or serially): r2[p] = |P_a - P_b|^2 and, for sensed pairs, f(P_a - P_b) and J (zeros
 * otherwise). A first loop writes r2, zeros and d, and compacts the sensed pairs' indices
 * without a branch; a second evaluates the pair kernel on them (no mispredicted cut-off test).
 * Each pair's values depend only on its d, not on the share it falls in. */
static void phase_pairs(rhs_ctx* c, const double* q, double* r2, volatile int* err) {
  double* fJ = c->wk + WK_PAIR(c->n);
  double* cd = fJ + 7 * c->np;  /* compacted sensed pairs: (dx, dy, p) */
  const int* pi = c->pi;
  const int* pj = c->pj;
  const double sd2 = c->par[4];
  long long p, lo, hi, cnt = 0;
  const double theta[4] = {c->par[0], c->par[1], c->par[2], c->par[3]};
  thread_range(c->np, &lo, &hi);
  for (p = lo; p < hi; ++p) {
    const int a = pi[p], b = pj[p];
    const double dx = q[3 * a] - q[3 * b], dy = q[3 * a + 1] - q[3 * b + 1];
    const double rr = dx * dx + dy * dy;
    double* out = fJ + FJ_W * p;
    r2[p] = rr;
    out[0] = 0.0; out[1] = 0.0; out[2] = 0.0; out[3] = 0.0; out[4] = 0.0; out[5] = 0.0;
    cd[3 * (lo + cnt)] = dx; cd[3 * (lo + cnt) + 1] = dy; cd[3 * (lo + cnt) + 2] = (double) p;
    cnt += rr < sd2;  /* an unsensed pair's entry is overwritten by the next pair's */
  }
  if (eval_sensed(cd, lo, lo + cnt, theta, fJ)) *err = 11;
#pragma omp barrier
}

/* Phase 2 (work-shared over robots): F_i (eq. 7) gathered in CSR order, the references, and
 * one evaluation of stage_lin: desired point (eq. 10), velocity (eq. 3, 4), w at zero rates
 * and its gradient over the rates (P_r_dot, F_dot). near2 (may be NULL): smallest listed r2. */
static void phase_robots_a(rhs_ctx* c, const double* q, const double* ref, const double* r2,
                           double* out, double* Pd, double* near2, volatile int* err) {
  const long long n = c->n;
  const double* fJ = c->wk + WK_PAIR(n);
  double* Pdot = c->wk + WK_PDOT(n);
  double* lin = c->wk + WK_LIN(n);
  const long long* rowptr = c->rowptr;
  const int* cpair = c->cpair;
  const double* csign = c->csign;
  const double* par = c->par;
  const int leader = par[13] != 0.0;
  long long i;
  DECLARE_WORK;
  double F[2], Pr[2];
#pragma omp for schedule(static)
  for (i = 0; i < n; ++i) {
    double* L = lin + LIN_W * i;
    double a0 = 0.0, a1 = 0.0, m = INFINITY;
    long long e;
    /* a + (-1) f is a - f exactly: the sign is applied by multiplication, without a branch. */
    for (e = rowptr[i]; e < rowptr[i + 1]; ++e) {
      const double* f = fJ + FJ_W * cpair[e];
      a0 += csign[e] * f[0]; a1 += csign[e] * f[1];
    }
    if (near2) {
      for (e = rowptr[i]; e < rowptr[i + 1]; ++e) {
        const double rr = r2[cpair[e]];
        m = rr < m ? rr : m;
      }
      near2[i] = m;
    }
    /* The leader (robot 0) ignores the formation and tracks P_r; the others track it. */
    if (leader && i == 0) { a0 = 0.0; a1 = 0.0; }
    F[0] = a0; F[1] = a1;
    if (leader && i > 0) { Pr[0] = q[0]; Pr[1] = q[1]; }
    else { Pr[0] = ref[0]; Pr[1] = ref[1]; }
    arg[0] = q + 3 * i; arg[1] = Pr; arg[2] = F; arg[3] = c->so + i;
    arg[4] = c->rot + 2 * i; arg[5] = par + 12; arg[6] = par + 5; arg[7] = par + 7;
    arg[8] = par + 9; arg[9] = par + 10;
    res[0] = Pd + 2 * i; res[1] = Pdot + 2 * i; res[2] = L; res[3] = L + 1; res[4] = L + 5;
    res[5] = L + 8; res[6] = out + 4 * i + 2; res[7] = out + 4 * i + 3; res[8] = out + 4 * i;
    if (cno_stage_lin(arg, res, iw, w, 0)) *err = 21;
  }
}

/* Phase 3 (work-shared over robots): dF_i/dt = sum_j J(P_i - P_j) (Pdot_i - Pdot_j) gathered
 * in CSR order (J is even in d, so robot j uses pair (i, j)'s J with Pdot_j - Pdot_i: the same
 * bits as minus robot i's term); then w = w0 + (dw/drates) . (P_r_dot, F_dot), exact because w
 * is affine in the rates; saturation; q_dot = q_dot0 + (dq_dot/dw) w, exact because eq. 3 is
 * linear in w. Then, per robot, the RK4 combination `mode`:
 *   COMBINE_NONE:  qdot = q_dot;
 *   COMBINE_STAGE: k = q_dot, qs = q0 + h k, and *expired = 1 if qs left the list's region;
 *   COMBINE_FINAL: k = q_dot (the k4 slope), qs = q0 + dt/6 (k1 + 2 k2 + 2 k3 + k4) (ks). */
static void phase_robots_c(rhs_ctx* c, const double* ref, const double* r2, double* out,
                           double* qdot, int mode, const double* q0, double h,
                           const double* ks, double* qs, const double* Pb,
                           double half_skin2, volatile int* expired) {
  const long long n = c->n;
  const double* fJ = c->wk + WK_PAIR(n);
  const double* Pdot = c->wk + WK_PDOT(n);
  const double* lin = c->wk + WK_LIN(n);
  const long long* rowptr = c->rowptr;
  const int* cpair = c->cpair;
  const int* cother = c->cother;
  const double wmax = c->par[11];
  const int leader = c->par[13] != 0.0;
  const long long m3 = 3 * n;
  long long i;
#pragma omp for schedule(static)
  for (i = 0; i < n; ++i) {
    const double* L = lin + LIN_W * i;
    const double px = Pdot[2 * i], py = Pdot[2 * i + 1];
    double a0 = 0.0, a1 = 0.0, prx, pry, wi;
    long long e;
    /* Unsensed pairs have J = 0 (phase 1), so they add 0 without a branch. */
    for (e = rowptr[i]; e < rowptr[i + 1]; ++e) {
      const double* J = fJ + FJ_W * cpair[e] + 2;  /* column-major: J00, J10, J01, J11 */
      const int o = cother[e];
      const double u0 = px - Pdot[2 * o], u1 = py - Pdot[2 * o + 1];
      a0 += J[0] * u0 + J[2] * u1;
      a1 += J[1] * u0 + J[3] * u1;
    }
    if (leader && i == 0) { a0 = 0.0; a1 = 0.0; }
    if (leader && i > 0) { prx = Pdot[0]; pry = Pdot[1]; }
    else { prx = ref[2]; pry = ref[3]; }
    wi = L[0] + L[1] * prx + L[2] * pry + L[3] * a0 + L[4] * a1;
    wi = fmin(fmax(wi, -wmax), wmax);
    out[4 * i + 1] = wi;
    qdot[3 * i] = L[5] + L[8] * wi;
    qdot[3 * i + 1] = L[6] + L[9] * wi;
    qdot[3 * i + 2] = L[7] + L[10] * wi;
    if (mode == COMBINE_STAGE) {
      int k;
      for (k = 0; k < 3; ++k) qs[3 * i + k] = q0[3 * i + k] + h * qdot[3 * i + k];
      {
        const double dx = qs[3 * i] - Pb[2 * i], dy = qs[3 * i + 1] - Pb[2 * i + 1];
        if (!(dx * dx + dy * dy <= half_skin2)) *expired = 1;
      }
    } else if (mode == COMBINE_FINAL) {
      const double* k1 = ks; const double* k2 = ks + m3; const double* k3 = ks + 2 * m3;
      int k;
      for (k = 0; k < 3; ++k) {
        const long long j = 3 * i + k;
        qs[j] = q0[j] + h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + qdot[j]);
      }
    }
  }
}

static void ctx_init(rhs_ctx* c, long long n, long long np, const int* pi, const int* pj,
                     const long long* rowptr, const int* cpair, const int* cother,
                     const double* csign, const double* so,
                     const double* rot, const double* par, double* wk) {
  c->n = n; c->np = np; c->pi = pi; c->pj = pj; c->rowptr = rowptr;
  c->cpair = cpair; c->cother = cother; c->csign = csign;
  int s;
  c->so = so; c->rot = rot; c->par = par; c->wk = wk;
  for (s = 0; s < 4; ++s) { c->err_pairs[s] = 0; c->err_a[s] = 0; c->expired[s] = 0; }
}

/* One evaluation of the closed-loop right-hand side at state q.
 * ref = [P_r(2), P_r_dot(2)] of the scenario; so, rot = obstacle switch and rotation per robot.
 * Outputs: qdot (n,3); out (n,4) = v, w, rho, dphi; Pd (n,2); r2 (np) squared pair distances;
 * near2 (n, may be NULL) each robot's smallest r2 over its listed pairs (inf if none). */
CASADI_SYMBOL_EXPORT int cno_rhs(long long n, long long np, const int* pi, const int* pj,
                                 const long long* rowptr, const int* cpair,
                                 const int* cother, const double* csign,
                                 const double* q, const double* ref, const double* so,
                                 const double* rot, const double* par, double* wk,
                                 double* qdot, double* out, double* Pd, double* r2,
                                 double* near2) {
  rhs_ctx c;
  ctx_init(&c, n, np, pi, pj, rowptr, cpair, cother, csign, so, rot, par, wk);
#pragma omp parallel
  {
    phase_pairs(&c, q, r2, &c.err_pairs[0]);
    if (!c.err_pairs[0]) phase_robots_a(&c, q, ref, r2, out, Pd, near2, &c.err_a[0]);
    if (!c.err_pairs[0] && !c.err_a[0])
      phase_robots_c(&c, ref, r2, out, qdot, COMBINE_NONE, 0, 0.0, 0, 0, 0, 0.0,
                     &c.expired[0]);
  }
  return c.err_pairs[0] ? c.err_pairs[0] : c.err_a[0];
}

static int list_invalid(long long n, const double* q, const double* Pb, double half_skin2) {
  long long i;
  for (i = 0; i < n; ++i) {
    const double dx = q[3 * i] - Pb[2 * i], dy = q[3 * i + 1] - Pb[2 * i + 1];
    if (!(dx * dx + dy * dy <= half_skin2)) return 1;
  }
  return 0;
}

/* One classical RK4 step of the closed loop from q0 over dt. ref3 = the reference at t,
 * t + dt/2, t + dt (4 doubles each). The obstacle switches so, rot are held over the step.
 * Pb = positions at which the neighbour list was built; the step is refused (return 1) when a
 * stage position has moved more than half the skin from them (sqrt(half_skin2)).
 * The outputs out, Pd, r2, near2 are those of the evaluation at q0.
 * k must hold 4 * 3n doubles and qs 3n doubles. The whole step is one parallel region; the
 * stage arithmetic (q0 + dt/2 k1, ..., q0 + dt/6 (k1 + 2 k2 + 2 k3 + k4)) is per robot. */
CASADI_SYMBOL_EXPORT int cno_rk4(long long n, long long np, const int* pi, const int* pj,
                                 const long long* rowptr, const int* cpair,
                                 const int* cother, const double* csign,
                                 const double* q0, double dt, const double* ref3,
                                 const double* so, const double* rot, const double* par,
                                 double* wk, const double* Pb, double half_skin2, double* qs,
                                 double* k, double* q1, double* out, double* Pd, double* r2,
                                 double* near2) {
  double* Pdtmp = wk + WK_PDTMP(n);
  double* outtmp = wk + WK_OUTTMP(n);
  double* r2tmp = wk + WK_PAIR(n) + FJ_W * np;
  const long long m = 3 * n;
  rhs_ctx c;
  if (list_invalid(n, q0, Pb, half_skin2)) return 1;
  ctx_init(&c, n, np, pi, pj, rowptr, cpair, cother, csign, so, rot, par, wk);
#pragma omp parallel
  {
    int s;
    for (s = 0; s < 4; ++s) {
      const double* qin = s == 0 ? q0 : qs;
      const double* rs = ref3 + (s == 0 ? 0 : s == 3 ? 8 : 4);
      double* r2s = s == 0 ? r2 : r2tmp;
      double* outs = s == 0 ? out : outtmp;
      const double h = s == 2 ? dt : 0.5 * dt;  /* qs = q0 + h k_{s+1} */
      phase_pairs(&c, qin, r2s, &c.err_pairs[s]);
      if (c.err_pairs[s]) break;
      phase_robots_a(&c, qin, rs, r2s, outs, s == 0 ? Pd : Pdtmp, s == 0 ? near2 : 0,
                     &c.err_a[s]);
      if (c.err_a[s]) break;
      if (s < 3) {
        phase_robots_c(&c, rs, r2s, outs, k + s * m, COMBINE_STAGE, q0, h, 0, qs, Pb,
                       half_skin2, &c.expired[s]);
      } else {
        phase_robots_c(&c, rs, r2s, outs, k + s * m, COMBINE_FINAL, q0, dt, k, q1, Pb,
                       half_skin2, &c.expired[s]);
      }
      if (c.expired[s]) break;
    }
  }
  {
    int s;
    for (s = 0; s < 4; ++s) {
      if (c.err_pairs[s]) return c.err_pairs[s];
      if (c.err_a[s]) return c.err_a[s];
      if (c.expired[s]) return 1;
    }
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

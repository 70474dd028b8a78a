/* Hand-written loops of the compiled simulator backend (cno_analysis/simulate/compiled.py).
 *
 * This file holds glue only: loops over a neighbour pair list and over robots, the leader
 * bookkeeping, the sensing cut-off test and the RK4 stages. Every formula of the paper is
 * evaluated by calling the C functions that CasADi generated from the model's Functions
 * (cno_pair_force = eq. 7, cno_stage_a / cno_stage_c = eq. 3, 4, 8, 10, cno_unicycle = eq. 3);
 * the generated code is prepended to this file before compilation, together with the macros
 * SZ_ARG, SZ_RES, SZ_IW, SZ_W (the largest work sizes of those functions).
 *
 * Layout: q is (n, 3) row-major; per-robot 2-vectors are (n, 2) row-major; the pair list is
 * (pi[p], pj[p]), p < np, each unordered pair once. par (doubles):
 *   0-3 potential [c_a, l_a, c_r, l_r], 4 sensing_distance^2, 5-6 alpha1, alpha2,
 *   7-8 k, gamma, 9 feedforward (1/0), 10 v_max, 11 w_max, 12 literal (1/0), 13 leader (1/0).
 */

static const casadi_real* g_arg[SZ_ARG];
static casadi_real* g_res[SZ_RES];
static casadi_int g_iw[SZ_IW + 1];
static casadi_real g_w[SZ_W + 1];

/* Workspace layout inside wk (doubles). */
#define WK_F(n)      (0)
#define WK_DF(n)     (2 * (n))
#define WK_PDOT(n)   (4 * (n))
#define WK_PR(n)     (6 * (n))
#define WK_PRDOT(n)  (8 * (n))
#define WK_PDTMP(n)  (10 * (n))
#define WK_OUTTMP(n) (12 * (n))
#define WK_J(n)      (16 * (n))
/* then J (4 np) and r2tmp (np) */

CASADI_SYMBOL_EXPORT long long cno_workspace_size(long long n, long long np) {
  return 16 * n + 5 * np;
}

/* One evaluation of the closed-loop right-hand side at state q.
 * ref = [P_r(2), P_r_dot(2)] of the scenario; so, th = obstacle switch and angle per robot.
 * Outputs: qdot (n,3); out (n,4) = v, w, rho, dphi; Pd (n,2); r2 (np) squared pair distances. */
CASADI_SYMBOL_EXPORT int cno_rhs(long long n, long long np, const int* pi, const int* pj,
                                 const double* q, const double* ref, const double* so,
                                 const double* th, const double* par, double* wk,
                                 double* qdot, double* out, double* Pd, double* r2) {
  double* F = wk + WK_F(n);
  double* dF = wk + WK_DF(n);
  double* Pdot = wk + WK_PDOT(n);
  double* Pr = wk + WK_PR(n);
  double* Prdot = wk + WK_PRDOT(n);
  double* J = wk + WK_J(n);
  const double sd2 = par[4];
  const int leader = par[13] != 0.0;
  double d[2], f[2], Jl[4], vtmp;
  long long i, p;
  int flag;

  /* Pass 1: formation force F_i = sum_j f(P_i - P_j) over sensed pairs (eq. 7). */
  for (i = 0; i < 2 * n; ++i) F[i] = 0.0;
  g_arg[0] = d; g_arg[1] = par;
  g_res[0] = f; g_res[1] = Jl;
  for (p = 0; p < np; ++p) {
    const int a = pi[p], b = pj[p];
    d[0] = q[3 * a] - q[3 * b];
    d[1] = q[3 * a + 1] - q[3 * b + 1];
    r2[p] = d[0] * d[0] + d[1] * d[1];
    if (r2[p] < sd2) {
      flag = cno_pair_force(g_arg, g_res, g_iw, g_w, 0);
      if (flag) return 10 + flag;
      F[2 * a] += f[0]; F[2 * a + 1] += f[1];
      F[2 * b] -= f[0]; F[2 * b + 1] -= f[1];
      J[4 * p] = Jl[0]; J[4 * p + 1] = Jl[1]; J[4 * p + 2] = Jl[2]; J[4 * p + 3] = Jl[3];
    }
  }
  if (leader) { F[0] = 0.0; F[1] = 0.0; }

  /* References: the leader (robot 0) tracks P_r; the others track the leader's position. */
  for (i = 0; i < n; ++i) {
    if (leader && i > 0) { Pr[2 * i] = q[0]; Pr[2 * i + 1] = q[1]; }
    else { Pr[2 * i] = ref[0]; Pr[2 * i + 1] = ref[1]; }
  }

  /* Stage A: desired point (eq. 10) and velocity (eq. 3, 4), robot 0 first (leader). */
  for (i = 0; i < n; ++i) {
    g_arg[0] = q + 3 * i; g_arg[1] = Pr + 2 * i; g_arg[2] = F + 2 * i; g_arg[3] = so + i;
    g_arg[4] = th + i; g_arg[5] = par + 12; g_arg[6] = par + 5; g_arg[7] = par + 7;
    g_arg[8] = par + 10;
    g_res[0] = Pd + 2 * i; g_res[1] = &vtmp; g_res[2] = Pdot + 2 * i;
    flag = cno_stage_a(g_arg, g_res, g_iw, g_w, 0);
    if (flag) return 20 + flag;
  }
  for (i = 0; i < n; ++i) {
    if (leader && i > 0) { Prdot[2 * i] = Pdot[0]; Prdot[2 * i + 1] = Pdot[1]; }
    else { Prdot[2 * i] = ref[2]; Prdot[2 * i + 1] = ref[3]; }
  }

  /* Pass 2: dF_i/dt = sum_j J(P_i - P_j) (Pdot_i - Pdot_j) over sensed pairs. */
  for (i = 0; i < 2 * n; ++i) dF[i] = 0.0;
  for (p = 0; p < np; ++p) {
    if (r2[p] < sd2) {
      const int a = pi[p], b = pj[p];
      const double u0 = Pdot[2 * a] - Pdot[2 * b], u1 = Pdot[2 * a + 1] - Pdot[2 * b + 1];
      /* J is column-major: J[0] = J00, J[1] = J10, J[2] = J01, J[3] = J11. */
      const double t0 = J[4 * p] * u0 + J[4 * p + 2] * u1;
      const double t1 = J[4 * p + 1] * u0 + J[4 * p + 3] * u1;
      dF[2 * a] += t0; dF[2 * a + 1] += t1;
      dF[2 * b] -= t0; dF[2 * b + 1] -= t1;
    }
  }
  if (leader) { dF[0] = 0.0; dF[1] = 0.0; }

  /* Stage C: exact feed-forward, tracking law (eq. 4), saturation, kinematics (eq. 3). */
  for (i = 0; i < n; ++i) {
    g_arg[0] = q + 3 * i; g_arg[1] = Pr + 2 * i; g_arg[2] = Prdot + 2 * i; g_arg[3] = F + 2 * i;
    g_arg[4] = dF + 2 * i; g_arg[5] = so + i; g_arg[6] = th + i; g_arg[7] = par + 12;
    g_arg[8] = par + 5; g_arg[9] = par + 7; g_arg[10] = par + 9; g_arg[11] = par + 10;
    g_arg[12] = par + 11; g_arg[13] = Pdot + 2 * i;
    g_res[0] = qdot + 3 * i; g_res[1] = out + 4 * i; g_res[2] = out + 4 * i + 1;
    g_res[3] = out + 4 * i + 2; g_res[4] = out + 4 * i + 3; g_res[5] = 0; g_res[6] = 0;
    flag = cno_stage_c(g_arg, g_res, g_iw, g_w, 0);
    if (flag) return 30 + flag;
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

/* One classical RK4 step of the closed loop from q0 over dt. ref3 = the reference at t,
 * t + dt/2, t + dt (4 doubles each). The obstacle switches so, th are held over the step.
 * Pb = positions at which the neighbour list was built; the step is refused (return 1) when a
 * stage position has moved more than half the skin from them (sqrt(half_skin2)).
 * stage1 outputs (out, Pd, r2) are those of the evaluation at q0.
 * k must hold 4 * 3n doubles and qs 3n doubles. */
CASADI_SYMBOL_EXPORT int cno_rk4(long long n, long long np, const int* pi, const int* pj,
                                 const double* q0, double dt, const double* ref3,
                                 const double* so, const double* th, const double* par,
                                 double* wk, const double* Pb, double half_skin2, double* qs,
                                 double* k, double* q1, double* out, double* Pd, double* r2) {
  double* Pdtmp = wk + WK_PDTMP(n);
  double* outtmp = wk + WK_OUTTMP(n);
  double* r2tmp = wk + WK_J(n) + 4 * np;
  const long long m = 3 * n;
  double* k1 = k; double* k2 = k + m; double* k3 = k + 2 * m; double* k4 = k + 3 * m;
  long long i;
  int flag;
  if (list_invalid(n, q0, Pb, half_skin2)) return 1;
  flag = cno_rhs(n, np, pi, pj, q0, ref3, so, th, par, wk, k1, out, Pd, r2);
  if (flag) return flag;
  for (i = 0; i < m; ++i) qs[i] = q0[i] + 0.5 * dt * k1[i];
  if (list_invalid(n, qs, Pb, half_skin2)) return 1;
  flag = cno_rhs(n, np, pi, pj, qs, ref3 + 4, so, th, par, wk, k2, outtmp, Pdtmp, r2tmp);
  if (flag) return flag;
  for (i = 0; i < m; ++i) qs[i] = q0[i] + 0.5 * dt * k2[i];
  if (list_invalid(n, qs, Pb, half_skin2)) return 1;
  flag = cno_rhs(n, np, pi, pj, qs, ref3 + 4, so, th, par, wk, k3, outtmp, Pdtmp, r2tmp);
  if (flag) return flag;
  for (i = 0; i < m; ++i) qs[i] = q0[i] + dt * k3[i];
  if (list_invalid(n, qs, Pb, half_skin2)) return 1;
  flag = cno_rhs(n, np, pi, pj, qs, ref3 + 8, so, th, par, wk, k4, outtmp, Pdtmp, r2tmp);
  if (flag) return flag;
  for (i = 0; i < m; ++i) q1[i] = q0[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
  return 0;
}

/* Unicycle right-hand side (eq. 3) for held commands vw (n,2) = (v, w) per robot. */
static int hold_rhs(long long n, const double* q, const double* vw, double* qdot) {
  long long i;
  int flag;
  for (i = 0; i < n; ++i) {
    g_arg[0] = q + 3 * i; g_arg[1] = vw + 2 * i; g_arg[2] = vw + 2 * i + 1;
    g_res[0] = qdot + 3 * i;
    flag = cno_unicycle(g_arg, g_res, g_iw, g_w, 0);
    if (flag) return 40 + flag;
  }
  return 0;
}

/* One RK4 step of (eq. 3) with the commands held (zero-order hold of sampled-data control). */
CASADI_SYMBOL_EXPORT int cno_hold_rk4(long long n, const double* q0, double dt, const double* vw,
                                      double* qs, double* k, double* q1) {
  const long long m = 3 * n;
  double* k1 = k; double* k2 = k + m; double* k3 = k + 2 * m; double* k4 = k + 3 * m;
  long long i;
  int flag;
  if ((flag = hold_rhs(n, q0, vw, k1))) return flag;
  for (i = 0; i < m; ++i) qs[i] = q0[i] + 0.5 * dt * k1[i];
  if ((flag = hold_rhs(n, qs, vw, k2))) return flag;
  for (i = 0; i < m; ++i) qs[i] = q0[i] + 0.5 * dt * k2[i];
  if ((flag = hold_rhs(n, qs, vw, k3))) return flag;
  for (i = 0; i < m; ++i) qs[i] = q0[i] + dt * k3[i];
  if ((flag = hold_rhs(n, qs, vw, k4))) return flag;
  for (i = 0; i < m; ++i) q1[i] = q0[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
  return 0;
}

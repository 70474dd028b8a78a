/* Hand-written loops of the compiled simulator backend (cno_analysis/simulate/compiled.py).
 *
 * This file holds glue only: a cell list, loops over robots and their neighbours, the leader
 * bookkeeping, the sensing cut-off test and the RK4 stages. Every formula of the paper is
 * evaluated by calling the C functions that CasADi generated from the model's Functions
 * (cno_pair_force = eq. 7, cno_stage_lin = eq. 3, 4, 8, 10, cno_unicycle = eq. 3);
 * the generated code is prepended to this file before compilation, together with the macros
 * SZ_ARG, SZ_RES, SZ_IW, SZ_W (the largest work sizes of those functions).
 *
 * Neighbour search: a cell list rebuilt at every evaluation of the right-hand side (every RK4
 * stage), from the stage's own positions. Cells are squares of side `cell` = max(s_d,
 * 2 robot_radius) anchored at the origin; a robot's cell (floor(x / cell), floor(y / cell)) is
 * hashed into 2^b >= 2 n buckets and the robots are counting-sorted by bucket (stable, so in
 * index order inside a bucket). Every pair closer than `cell` lies in the 3 x 3 block of cells
 * around either robot; a candidate is kept only if its own cell is the block's cell (two cells
 * sharing a bucket never give a robot twice) and r^2 < s_d^2 (the exact cut-off). So the list
 * is exact at every stage, whatever the robots' speeds: there is no skin, nothing expires, and
 * the cost of a stage is O(n + candidates), independent of how far a robot moves per step.
 *
 * Structure of one evaluation (inside one parallel region, barriers between phases):
 * (0) per robot its cell and bucket; one thread counting-sorts the robots into the buckets;
 * (A) per robot i: scan the 3 x 3 cells, collect the sensed neighbours j (in scan order), the
 *     pair force f(P_i - P_j) and Jacobian J (eq. 7) by the generated kernel on chunks of
 *     CHUNK neighbours, F_i = sum f in that order, the nearest squared distance, then
 *     stage_lin (eq. 3, 4, 8, 10); j and J are kept in the thread's row buffer (J only while
 *     the buffer is within its memory budget; beyond it the row keeps j and phase C evaluates
 *     J again from the same d, bitwise the same values);
 * (C) per robot i: dF_i/dt = sum_j J (Pdot_i - Pdot_j) over its row, w, q_dot and that robot's
 *     RK4 stage update.
 * Each unordered pair is evaluated from both ends (f is odd, J even in d); the price of that is
 * one kernel call per directed pair, the gain is that every sum is a per-robot gather with no
 * shared pair arrays and no second barrier.
 *
 * Determinism: a robot's row is scanned in an order fixed by the positions alone (cells, then
 * buckets in index order), by the same code for any thread count; each pair's values depend
 * only on its d. So no result depends on the thread count or schedule (bitwise), and a run is
 * bitwise reproducible on one machine and build.
 *
 * Layout: q is (n, 3) row-major; per-robot 2-vectors are (n, 2) row-major;
 * rot = (cos theta_oi, sin theta_oi) per robot. par (doubles):
 *   0-3 potential [c_a, l_a, c_r, l_r], 4 sensing_distance^2, 5-6 alpha1, alpha2,
 *   7-8 k, gamma, 9 feedforward (1/0), 10 v_max, 11 w_max, 12 literal (1/0), 13 leader (1/0).
 */

#include <stdlib.h>
#include <string.h>
#ifdef _OPENMP
#include <omp.h>
#endif

#define DECLARE_WORK \
  const casadi_real* arg[SZ_ARG]; casadi_real* res[SZ_RES]; \
  casadi_int iw[SZ_IW + 1]; casadi_real w[SZ_W + 1]

/* f0, f1, J00, J10, J01, J11 per pair, as the generated pair kernel writes them */
#define FJ_W 6
#define LIN_W 11
/* A dense grid (padded by one empty cell on every side) is used while it has at most this many
 * cells; a wider, sparser swarm is hashed instead. */
#define DENSE_SLOTS(n) (4 * (n) + 64)
/* Cells have side cell / REACH, so every pair closer than `cell` lies in the
 * (2 REACH + 1)^2 block around either robot. REACH = 2 scans 6.25 cell^2 instead of 9, but in
 * five runs per robot instead of three: measured no faster (N = 1e4, 15 and 60 neighbours). */
#define REACH 1
/* neighbours evaluated per kernel batch (a robot's row is processed in chunks of this size) */
#define CHUNK 64

/* Error codes (returned; the Python side names them). */
#define ERR_PAIR 11
#define ERR_STAGE_A 21
#define ERR_UNICYCLE 41
#define ERR_MEMORY 51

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

static int thread_id(void) {
#ifdef _OPENMP
  return omp_get_thread_num();
#else
  return 0;
#endif
}

#if CNO_PAIR_V2
/* Four pairs per call on AVX2 (a short last group repeats its last pair in the free lanes). */
static CNO_AVX2 void eval_sensed_v4(const double* cd, long long lo, long long hi,
                                    const double* theta, double* fJ) {
  long long e;
  for (e = lo; e < hi; e += 4) {
    const long long e1 = e + 1 < hi ? e + 1 : hi - 1, e2 = e + 2 < hi ? e + 2 : hi - 1;
    const long long e3 = e + 3 < hi ? e + 3 : hi - 1;
    const cno_v4d d0 = {cd[3 * e], cd[3 * e1], cd[3 * e2], cd[3 * e3]};
    const cno_v4d d1 = {cd[3 * e + 1], cd[3 * e1 + 1], cd[3 * e2 + 1], cd[3 * e3 + 1]};
    cno_v4d o[FJ_W];
    double* oa = fJ + FJ_W * (long long) cd[3 * e + 2];
    double* ob = fJ + FJ_W * (long long) cd[3 * e1 + 2];
    double* oc = fJ + FJ_W * (long long) cd[3 * e2 + 2];
    double* od = fJ + FJ_W * (long long) cd[3 * e3 + 2];
    int l;
    cno_pair_force_v4(&d0, &d1, theta, o);
    for (l = 0; l < FJ_W; ++l) {
      oa[l] = o[l][0]; ob[l] = o[l][1]; oc[l] = o[l][2]; od[l] = o[l][3];
    }
  }
}

/* 1 = use the AVX2 kernel (the CPU has AVX2), 0 = the SSE2 one; -1 = not decided yet. */
static int g_simd4 = -1;

/* Test hook: force the two-lane (0) or, where the CPU allows, the four-lane kernel (1);
 * returns the kernel now in use (2 or 4 lanes). */
CASADI_SYMBOL_EXPORT int cno_set_lanes(int four) {
  g_simd4 = four && __builtin_cpu_supports("avx2");
  return g_simd4 ? 4 : 2;
}
#endif

/* The pair kernel on the compacted entries e = lo .. hi-1 of cd = (dx, dy, p): f and J of pair p
 * into fJ + FJ_W p. Returns a kernel error flag (0). A pair's values depend only on its own d
 * (libmvec computes every lane independently), not on the pairs sharing its vector. */
static int eval_sensed(const double* cd, long long lo, long long hi, const double* theta,
                       double* fJ) {
  long long e;
#if CNO_PAIR_V2
  if (g_simd4 < 0) g_simd4 = __builtin_cpu_supports("avx2");  /* same answer in every thread */
  if (g_simd4) { eval_sensed_v4(cd, lo, hi, theta, fJ); return 0; }
  /* Two pairs per call (an odd last pair fills both lanes). */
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
    if (cno_pair_force(arg, res, iw, w, 0)) return ERR_PAIR;
  }
  return 0;
#endif
}

/* Test hook: the pair kernel as the pair phase evaluates it, on m relative positions d (m, 2)
 * with the potential par[0..3]; out (m, 6) = f0, f1, J00, J10, J01, J11; cd: 3 m doubles.
 * Returns the lanes of the kernel used (4 AVX2, 2 SSE2, 1 scalar), < 0 on error. */
CASADI_SYMBOL_EXPORT int cno_pair_values(long long m, const double* d, const double* par,
                                         double* out, double* cd) {
  long long e;
  const double theta[4] = {par[0], par[1], par[2], par[3]};
  for (e = 0; e < m; ++e) {
    cd[3 * e] = d[2 * e]; cd[3 * e + 1] = d[2 * e + 1]; cd[3 * e + 2] = (double) e;
  }
  if (eval_sensed(cd, 0, m, theta, out)) return -11;
#if CNO_PAIR_V2
  return g_simd4 ? 4 : 2;
#else
  return 1;
#endif
}



/* A thread's rows: neighbour indices and (within budget) their Jacobians. */
typedef struct {
  int* j; double* J;
  long long cap_j, cap_J, used_j, used_J;
} row_buffer;

/* Everything an evaluation needs besides its inputs; allocated once per swarm (cno_ctx_new). */
typedef struct {
  long long n, nb;           /* robots, buckets (a power of two >= 2 n) */
  unsigned shift;            /* 64 - log2(nb): the hash's top bits pick the bucket */
  double cell;               /* cell side: max(s_d, 2 robot_radius), may be inf */
  long long J_budget;        /* doubles of J storage, all threads together */
  long long J_thread;        /* this call's share of it per thread */
  long long *cx, *cy, *bucket, *bstart, *rowstart, *rowJ;
  int *rowlen, *rowthr;
  /* the robots sorted by bucket (structure of arrays): position, cell, index */
  double *sx, *sy; long long *scx, *scy; int* sj;
  long long nslots;          /* bstart holds nslots + 1 entries: max(nb, DENSE_SLOTS(n)) */
  int dense;                 /* this build: 1 = dense grid (bucket = padded row-major cell) */
  long long gx0, gy0, gw;    /* dense grid: the cell (gx0, gy0) is slot gw + 1; row length gw */
  double *Pdot, *lin, *Pdtmp, *outtmp, *qs, *k;  /* qs: two stage states (3 n each) */
  row_buffer* tb; int ntb;
  long long builds, pairs_last;  /* cell-list builds; directed sensed pairs of the last one */
  /* flags, written only inside a work-shared loop and read after its barrier */
  volatile int err;
} cno_ctx;

CASADI_SYMBOL_EXPORT void cno_ctx_free(cno_ctx* c) {
  int t;
  if (!c) return;
  for (t = 0; t < c->ntb; ++t) { free(c->tb[t].j); free(c->tb[t].J); }
  free(c->tb); free(c->cx); free(c->cy); free(c->bucket); free(c->bstart); free(c->rowstart);
  free(c->rowJ); free(c->rowlen); free(c->rowthr); free(c->sx); free(c->sy); free(c->scx);
  free(c->scy); free(c->sj); free(c->Pdot); free(c->lin);
  free(c->Pdtmp); free(c->outtmp); free(c->qs); free(c->k); free(c);
}

/* A context for n robots and cells of side `cell`; J_budget_bytes caps the Jacobian storage of
 * all threads together. NULL when out of memory. */
CASADI_SYMBOL_EXPORT cno_ctx* cno_ctx_new(long long n, double cell, long long J_budget_bytes) {
  cno_ctx* c = (cno_ctx*) calloc(1, sizeof(cno_ctx));
  long long m = n > 0 ? n : 1, nb = 2;
  unsigned bits = 1;
  if (!c) return 0;
  while (nb < 2 * m) { nb *= 2; ++bits; }
  c->n = n; c->nb = nb; c->shift = 64 - bits; c->cell = cell;
  c->J_budget = J_budget_bytes / (long long) sizeof(double);
  c->cx = (long long*) malloc(m * sizeof(long long));
  c->cy = (long long*) malloc(m * sizeof(long long));
  c->bucket = (long long*) malloc(m * sizeof(long long));
  c->nslots = DENSE_SLOTS(m) > nb ? DENSE_SLOTS(m) : nb;
  c->bstart = (long long*) malloc((c->nslots + 1) * sizeof(long long));
  c->rowstart = (long long*) malloc(m * sizeof(long long));
  c->rowJ = (long long*) malloc(m * sizeof(long long));
  c->rowlen = (int*) malloc(m * sizeof(int));
  c->rowthr = (int*) malloc(m * sizeof(int));
  c->sx = (double*) malloc(m * sizeof(double));
  c->sy = (double*) malloc(m * sizeof(double));
  c->scx = (long long*) malloc(m * sizeof(long long));
  c->scy = (long long*) malloc(m * sizeof(long long));
  c->sj = (int*) malloc(m * sizeof(int));
  c->Pdot = (double*) malloc(2 * m * sizeof(double));
  c->lin = (double*) malloc(LIN_W * m * sizeof(double));
  c->Pdtmp = (double*) malloc(2 * m * sizeof(double));
  c->outtmp = (double*) malloc(4 * m * sizeof(double));
  c->qs = (double*) malloc(6 * m * sizeof(double));
  c->k = (double*) malloc(12 * m * sizeof(double));
  if (!c->cx || !c->cy || !c->bucket || !c->bstart || !c->rowstart || !c->rowJ || !c->rowlen
      || !c->rowthr || !c->sx || !c->sy || !c->scx || !c->scy || !c->sj || !c->Pdot
      || !c->lin || !c->Pdtmp || !c->outtmp || !c->qs
      || !c->k) {
    cno_ctx_free(c);
    return 0;
  }
  return c;
}

/* Cell-list builds so far, and directed sensed pairs (2 x unordered) at the last build. */
CASADI_SYMBOL_EXPORT long long cno_ctx_builds(const cno_ctx* c) { return c->builds; }
CASADI_SYMBOL_EXPORT long long cno_ctx_pairs(const cno_ctx* c) { return c->pairs_last; }

/* Per-thread row buffers for `nt` threads (called outside a parallel region). */
static int ensure_buffers(cno_ctx* c, int nt) {
  int t;
  row_buffer* tb;
  if (nt <= c->ntb) return 0;
  tb = (row_buffer*) realloc(c->tb, nt * sizeof(row_buffer));
  if (!tb) return ERR_MEMORY;
  for (t = c->ntb; t < nt; ++t) memset(tb + t, 0, sizeof(row_buffer));
  c->tb = tb; c->ntb = nt;
  return 0;
}

static int grow_j(row_buffer* b, long long need) {
  if (b->used_j + need > b->cap_j) {
    long long cap = 2 * (b->used_j + need) + 1024;
    int* p = (int*) realloc(b->j, cap * sizeof(int));
    if (!p) return ERR_MEMORY;
    b->j = p; b->cap_j = cap;
  }
  return 0;
}

/* Room for `need` more J doubles within `budget`; 0 when the row must not store its J. */
static int grow_J(row_buffer* b, long long need, long long budget) {
  if (b->used_J + need > budget) return 0;
  if (b->used_J + need > b->cap_J) {
    long long cap = 2 * (b->used_J + need) + 4096;
    double* p;
    if (cap > budget) cap = budget;
    p = (double*) realloc(b->J, cap * sizeof(double));
    if (!p) return 0;  /* no memory for J: the row falls back to evaluating it again */
    b->J = p; b->cap_J = cap;
  }
  return 1;
}

static inline long long cell_coord(double x, double cell) {
  const double c = x / cell;  /* x / inf = 0: one cell holds everyone */
  /* non-finite or absurd coordinates (a diverging step, reported after it) share one cell */
  if (!(c > -4e18 && c < 4e18)) return 0x3fffffffffffffffLL;
  return (long long) floor(c);
}

static inline long long bucket_of(const cno_ctx* c, long long cx, long long cy) {
  const unsigned long long h = (unsigned long long) cx * 0x9E3779B97F4A7C15ULL
                             ^ (unsigned long long) cy * 0xC2B2AE3D27D4EB4FULL;
  return (long long) ((h ^ (h >> 29)) * 0xBF58476D1CE4E5B9ULL >> c->shift);
}

/* Phase 0: the cell list at positions q (work-shared; ends with a barrier). Dense mode when
 * the cells' bounding box, padded by REACH cells, has at most nslots cells: then a robot's
 * block is 2 REACH + 1 runs of consecutive slots and no cell check is needed; otherwise the
 * cells are hashed into nb buckets and a candidate's own cell is compared. */
static void build_cells(cno_ctx* c, const double* q) {
  const long long n = c->n;
  long long i;
#pragma omp for schedule(static)
  for (i = 0; i < n; ++i) {
    c->cx[i] = cell_coord(q[3 * i], c->cell / REACH);
    c->cy[i] = cell_coord(q[3 * i + 1], c->cell / REACH);
  }
#pragma omp single
  {
    long long b, s = 0, x0 = c->cx[0], x1 = c->cx[0], y0 = c->cy[0], y1 = c->cy[0], nslots;
    for (i = 1; i < n; ++i) {
      x0 = c->cx[i] < x0 ? c->cx[i] : x0; x1 = c->cx[i] > x1 ? c->cx[i] : x1;
      y0 = c->cy[i] < y0 ? c->cy[i] : y0; y1 = c->cy[i] > y1 ? c->cy[i] : y1;
    }
    /* the box padded by REACH empty cells on every side, without overflow: each side first */
    c->dense = (x1 - x0 < c->nslots && y1 - y0 < c->nslots
                && (double) (x1 - x0 + 1 + 2 * REACH) * (double) (y1 - y0 + 1 + 2 * REACH)
                   <= (double) c->nslots);
    if (c->dense) {
      c->gx0 = x0; c->gy0 = y0; c->gw = x1 - x0 + 1 + 2 * REACH;
      nslots = c->gw * (y1 - y0 + 1 + 2 * REACH);
      for (i = 0; i < n; ++i)
        c->bucket[i] = (c->cy[i] - y0 + REACH) * c->gw + (c->cx[i] - x0 + REACH);
    } else {
      nslots = c->nb;
      for (i = 0; i < n; ++i) c->bucket[i] = bucket_of(c, c->cx[i], c->cy[i]);
    }
    for (b = 0; b <= nslots; ++b) c->bstart[b] = 0;
    for (i = 0; i < n; ++i) c->bstart[c->bucket[i] + 1]++;
    for (b = 0; b < nslots; ++b) { s += c->bstart[b + 1]; c->bstart[b + 1] = s; }
    /* stable scatter: bstart[b] walks through bucket b, then the starts are restored */
    for (i = 0; i < n; ++i) {
      const long long e = c->bstart[c->bucket[i]]++;
      c->sx[e] = q[3 * i]; c->sy[e] = q[3 * i + 1]; c->sj[e] = (int) i;
      c->scx[e] = c->cx[i]; c->scy[e] = c->cy[i];
    }
    for (b = nslots; b > 0; --b) c->bstart[b] = c->bstart[b - 1];
    c->bstart[0] = 0;
    c->builds++;
  }
}

/* f and J of the chunk's cnt pairs (cd = dx, dy, local index) into fJ (cnt x FJ_W). */
static int eval_chunk(const double* cd, long long cnt, const double* theta, double* fJ) {
  return eval_sensed(cd, 0, cnt, theta, fJ);
}

/* One chunk of robot i's sensed neighbours: f and J by the pair kernel, f added to (a0, a1)
 * in row order, j (and J while the row is within the budget) appended to the thread's row. */
static void flush_chunk(cno_ctx* c, row_buffer* b, const double* cd, const int* jc,
                        long long cnt, const double* theta, double* fJ, int* store,
                        long long J0, double* a0, double* a1) {
  long long e;
  if (eval_chunk(cd, cnt, theta, fJ)) { c->err = ERR_PAIR; return; }
  if (grow_j(b, cnt)) { c->err = ERR_MEMORY; return; }
  if (*store && !grow_J(b, 4 * cnt, c->J_thread)) { *store = 0; b->used_J = J0; }
  {
    /* locals, so that the stores below do not make the compiler reload the buffer state */
    int* restrict js = b->j + b->used_j;
    double s0 = *a0, s1 = *a1;
    for (e = 0; e < cnt; ++e) {
      s0 += fJ[FJ_W * e]; s1 += fJ[FJ_W * e + 1];
      js[e] = jc[e];
    }
    if (*store) {
      double* restrict Js = b->J + b->used_J;
      for (e = 0; e < cnt; ++e) {
        Js[4 * e] = fJ[FJ_W * e + 2]; Js[4 * e + 1] = fJ[FJ_W * e + 3];
        Js[4 * e + 2] = fJ[FJ_W * e + 4]; Js[4 * e + 3] = fJ[FJ_W * e + 5];
      }
      b->used_J += 4 * cnt;
    }
    b->used_j += cnt;
    *a0 = s0; *a1 = s1;
  }
}

/* Phase A (work-shared over robots; ends with a barrier): row, F_i, nearest r^2 and stage_lin
 * of every robot at positions q. near2 may be NULL. */
static void phase_robots_a(cno_ctx* c, const double* q, const double* ref, const double* par,
                           const double* so, const double* rot, double* out, double* Pd,
                           double* near2) {
  const long long n = c->n;
  const double sd2 = par[4];
  const int leader = par[13] != 0.0;
  const double theta[4] = {par[0], par[1], par[2], par[3]};
  const int t = thread_id();
  row_buffer* b = c->tb + t;
  long long i;
  double cd[3 * CHUNK], fJ[FJ_W * CHUNK];
  int jc[CHUNK];
  DECLARE_WORK;
  double F[2], Pr[2];
  b->used_j = 0; b->used_J = 0;
#pragma omp for schedule(static)
  for (i = 0; i < n; ++i) {
    const double xi = q[3 * i], yi = q[3 * i + 1];
    const long long cx = c->cx[i], cy = c->cy[i];
    double a0 = 0.0, a1 = 0.0, m = INFINITY;
    long long cnt = 0, row0 = b->used_j, J0 = b->used_J, len = 0;
    int store = 1, dx, dy;
    double* L = c->lin + LIN_W * i;
    if (c->err) continue;
    if (c->dense) {
      /* 2 REACH + 1 runs of 2 REACH + 1 consecutive cells: every entry is in the block.
       * Branch-free:
       * every candidate is written to the chunk and kept (cnt advances) only when sensed, so
       * the cut-off test is not a mispredicted branch (robot i itself counts as r^2 = inf). */
      const long long slot = c->bucket[i], gw = c->gw;
      const double* restrict sx = c->sx;
      const double* restrict sy = c->sy;
      const int* restrict sj = c->sj;
      const long long* restrict bs = c->bstart;
      for (dy = -REACH; dy <= REACH; ++dy) {
        const long long k1 = bs[slot + dy * gw + REACH + 1];
        long long k;
        for (k = bs[slot + dy * gw - REACH]; k < k1; ++k) {
          const double ex = xi - sx[k], ey = yi - sy[k];
          const int j = sj[k];
          const double rr = j == i ? INFINITY : ex * ex + ey * ey;
          m = rr < m ? rr : m;
          cd[3 * cnt] = ex; cd[3 * cnt + 1] = ey; cd[3 * cnt + 2] = (double) cnt;
          jc[cnt] = j;
          cnt += rr < sd2;
          if (cnt == CHUNK) {
            flush_chunk(c, b, cd, jc, cnt, theta, fJ, &store, J0, &a0, &a1);
            len += cnt; cnt = 0;
          }
        }
      }
    } else {
      for (dy = -REACH; dy <= REACH; ++dy) {
        for (dx = -REACH; dx <= REACH; ++dx) {
          const long long ccx = cx + dx, ccy = cy + dy;
          const long long bk = bucket_of(c, ccx, ccy);
          long long k;
          for (k = c->bstart[bk]; k < c->bstart[bk + 1]; ++k) {
            double ex, ey, rr;
            if (c->scx[k] != ccx || c->scy[k] != ccy || c->sj[k] == i) continue;
            ex = xi - c->sx[k]; ey = yi - c->sy[k];
            rr = ex * ex + ey * ey;
            m = rr < m ? rr : m;
            if (!(rr < sd2)) continue;
            cd[3 * cnt] = ex; cd[3 * cnt + 1] = ey; cd[3 * cnt + 2] = (double) cnt;
            jc[cnt] = c->sj[k];
            if (++cnt == CHUNK) {
              flush_chunk(c, b, cd, jc, cnt, theta, fJ, &store, J0, &a0, &a1);
              len += cnt; cnt = 0;
            }
          }
        }
      }
    }
    if (cnt) {
      flush_chunk(c, b, cd, jc, cnt, theta, fJ, &store, J0, &a0, &a1);
      len += cnt;
    }
    c->rowstart[i] = row0; c->rowlen[i] = (int) len; c->rowthr[i] = t;
    c->rowJ[i] = store ? J0 : -1;
    if (near2) near2[i] = m < c->cell * c->cell ? m : INFINITY;
    /* The leader (robot 0) ignores the formation and tracks P_r; the others track it. */
    if (leader && i == 0) { a0 = 0.0; a1 = 0.0; }
    F[0] = a0; F[1] = a1;
    if (leader && i > 0) { Pr[0] = q[0]; Pr[1] = q[1]; }
    else { Pr[0] = ref[0]; Pr[1] = ref[1]; }
    arg[0] = q + 3 * i; arg[1] = Pr; arg[2] = F; arg[3] = so + i;
    arg[4] = rot + 2 * i; arg[5] = par + 12; arg[6] = par + 5; arg[7] = par + 7;
    arg[8] = par + 9; arg[9] = par + 10;
    res[0] = Pd + 2 * i; res[1] = c->Pdot + 2 * i; res[2] = L; res[3] = L + 1; res[4] = L + 5;
    res[5] = L + 8; res[6] = out + 4 * i + 2; res[7] = out + 4 * i + 3; res[8] = out + 4 * i;
    if (cno_stage_lin(arg, res, iw, w, 0)) c->err = ERR_STAGE_A;
  }
}

/* What phase C does with robot i's q_dot (k = the stage's slope, qs = the next stage's state). */
enum { COMBINE_NONE, COMBINE_STAGE, COMBINE_FINAL };

/* Phase C (work-shared over robots): dF_i/dt = sum_j J(P_i - P_j) (Pdot_i - Pdot_j) over the
 * row (J even in d); w = w0 + (dw/drates) . (P_r_dot, F_dot), exact because w is affine in the
 * rates; saturation; q_dot = q_dot0 + (dq_dot/dw) w, exact because eq. 3 is linear in w. Then
 * the RK4 combination `mode`:
 *   COMBINE_NONE:  qdot = q_dot;
 *   COMBINE_STAGE: k = q_dot, qs = q0 + h k;
 *   COMBINE_FINAL: k = q_dot (the k4 slope), qs = q0 + h/6 (k1 + 2 k2 + 2 k3 + k4) (ks). */
static void phase_robots_c(cno_ctx* c, const double* q, const double* ref, const double* par,
                           double* out, double* qdot, int mode, const double* q0, double h,
                           const double* ks, double* qs) {
  const long long n = c->n;
  const double* Pdot = c->Pdot;
  const double wmax = par[11];
  const int leader = par[13] != 0.0;
  const double theta[4] = {par[0], par[1], par[2], par[3]};
  const long long m3 = 3 * n;
  double cd[3 * CHUNK], fJ[FJ_W * CHUNK];
  long long i;
#pragma omp for schedule(static)
  for (i = 0; i < n; ++i) {
    const double* L = c->lin + LIN_W * i;
    const double px = Pdot[2 * i], py = Pdot[2 * i + 1];
    const row_buffer* b = c->tb + c->rowthr[i];
    const int* js = b->j + c->rowstart[i];
    const long long len = c->rowlen[i];
    double a0 = 0.0, a1 = 0.0, prx, pry, wi;
    long long e;
    if (c->err) continue;
    if (c->rowJ[i] >= 0) {
      const double* Js = b->J + c->rowJ[i];
      for (e = 0; e < len; ++e) {
        const double* J = Js + 4 * e;  /* column-major: J00, J10, J01, J11 */
        const int o = js[e];
        const double u0 = px - Pdot[2 * o], u1 = py - Pdot[2 * o + 1];
        a0 += J[0] * u0 + J[2] * u1;
        a1 += J[1] * u0 + J[3] * u1;
      }
    } else {
      /* J again from the same d = P_i - P_j (bitwise the values phase A had), CHUNK at a time */
      long long e0;
      for (e0 = 0; e0 < len; e0 += CHUNK) {
        const long long cnt = len - e0 < CHUNK ? len - e0 : CHUNK;
        for (e = 0; e < cnt; ++e) {
          const int o = js[e0 + e];
          cd[3 * e] = q[3 * i] - q[3 * o]; cd[3 * e + 1] = q[3 * i + 1] - q[3 * o + 1];
          cd[3 * e + 2] = (double) e;
        }
        if (eval_chunk(cd, cnt, theta, fJ)) { c->err = ERR_PAIR; break; }
        for (e = 0; e < cnt; ++e) {
          const double* J = fJ + FJ_W * e + 2;
          const int o = js[e0 + e];
          const double u0 = px - Pdot[2 * o], u1 = py - Pdot[2 * o + 1];
          a0 += J[0] * u0 + J[2] * u1;
          a1 += J[1] * u0 + J[3] * u1;
        }
      }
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

/* Directed sensed pairs of the last phase A (one thread, after it). */
static void count_pairs(cno_ctx* c) {
  long long i, s = 0;
  for (i = 0; i < c->n; ++i) s += c->rowlen[i];
  c->pairs_last = s;
}

static int prepare(cno_ctx* c) {
#ifdef _OPENMP
  const int nt = omp_get_max_threads();
#else
  const int nt = 1;
#endif
  c->err = 0;
  c->J_thread = c->J_budget / nt;
  return ensure_buffers(c, nt);
}

/* One evaluation of the closed-loop right-hand side at state q.
 * ref = [P_r(2), P_r_dot(2)] of the scenario; so, rot = obstacle switch and rotation per robot.
 * Outputs: qdot (n,3); out (n,4) = v, w, rho, dphi; Pd (n,2); near2 (n, may be NULL) each
 * robot's smallest squared distance to another robot when it is below cell^2 (every such
 * robot is in the 3 x 3 cells), else inf. */
CASADI_SYMBOL_EXPORT int cno_rhs(cno_ctx* c, const double* q, const double* ref,
                                 const double* so, const double* rot, const double* par,
                                 double* qdot, double* out, double* Pd, double* near2) {
  int flag = prepare(c);
  if (flag) return flag;
#pragma omp parallel
  {
    build_cells(c, q);
    phase_robots_a(c, q, ref, par, so, rot, out, Pd, near2);
#pragma omp barrier
    if (!c->err) phase_robots_c(c, q, ref, par, out, qdot, COMBINE_NONE, 0, 0.0, 0, 0);
  }
  count_pairs(c);
  return c->err;
}

/* One classical RK4 step of the closed loop from q0 over dt. ref3 = the reference at t,
 * t + dt/2, t + dt (4 doubles each). The obstacle switches so, rot are held over the step.
 * The outputs out, Pd, near2 are those of the evaluation at q0. The whole step is one
 * parallel region; every stage rebuilds the cell list at its own positions. */
CASADI_SYMBOL_EXPORT int cno_rk4(cno_ctx* c, const double* q0, double dt, const double* ref3,
                                 const double* so, const double* rot, const double* par,
                                 double* q1, double* out, double* Pd, double* near2) {
  const long long m = 3 * c->n;
  double* k = c->k;
  int flag = prepare(c);
  if (flag) return flag;
#pragma omp parallel
  {
    int s;
    for (s = 0; s < 4; ++s) {
      /* Stage states alternate between two buffers: phase C writes the next stage's state
       * while phase C of other robots may still read this stage's positions (J again). */
      const double* qin = s == 0 ? q0 : c->qs + ((s - 1) % 2) * m;
      double* qnext = c->qs + (s % 2) * m;
      const double* rs = ref3 + (s == 0 ? 0 : s == 3 ? 8 : 4);
      double* outs = s == 0 ? out : c->outtmp;
      const double h = s == 2 ? dt : 0.5 * dt;  /* qs = q0 + h k_{s+1} */
      build_cells(c, qin);
      phase_robots_a(c, qin, rs, par, so, rot, outs, s == 0 ? Pd : c->Pdtmp,
                     s == 0 ? near2 : 0);
      if (c->err) break;  /* read after phase A's barrier: every thread breaks */
      if (s == 0) {
#pragma omp single nowait
        count_pairs(c);
      }
      if (s < 3) {
        phase_robots_c(c, qin, rs, par, outs, k + s * m, COMBINE_STAGE, q0, h, 0, qnext);
      } else {
        phase_robots_c(c, qin, rs, par, outs, k + s * m, COMBINE_FINAL, q0, dt, k, q1);
      }
      if (c->err) break;
    }
  }
  return c->err;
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

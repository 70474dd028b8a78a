/* Hand-written loops of the compiled simulator backend (cno_analysis/simulate/compiled.py).
 *
 * This file holds glue only: a neighbour search, loops over robots and their neighbours, the
 * leader bookkeeping, the sensing cut-off test and the RK4 stages. Every formula of the paper
 * is evaluated by calling the C functions that CasADi generated from the model's Functions
 * (cno_pair_force = eq. 7, cno_stage_lin = eq. 3, 4, 8, 10, cno_unicycle = eq. 3);
 * the generated code is prepended to this file before compilation, together with the macros
 * SZ_ARG, SZ_RES, SZ_IW, SZ_W (the largest work sizes of those functions).
 *
 * Neighbour search: sorted strips, rebuilt at every evaluation of the right-hand side (every
 * RK4 stage) from the stage's own positions. With `cell` = max(s_d, 2 robot_radius), a robot's
 * strip is floor(y / (cell (1 + 1e-12))) and the robots are sorted by (strip, x, index), a
 * strict total order (a stable counting sort by cells of cell x cell / 8 from the previous
 * stage's order, then an insertion sort inside each cell: O(n); by strips, or qsort, for a swarm
 * spread too wide for a dense grid of such cells). A pair closer than `cell` lies in one strip or in two
 * consecutive ones, with |dx| < cell. Each robot scans *forward* only: the later entries of
 * its strip and the next strip up, both in the x window xi +- cell (a pointer into the next
 * strip advances with xi); the exact tests are r^2 < cell^2 (nearest distance) and
 * r^2 < s_d^2 (sensed, the cut-off). So every unordered pair is found once, at every stage,
 * whatever the robots' speeds: there is no skin, nothing expires, and a stage costs
 * O(n + candidates), candidates covering 3 cell^2 per robot (the 3 x 3 cells of a cell list
 * cover 9), independent of how far a robot moves per step.
 *
 * Structure of one evaluation (inside one parallel region, barriers between phases):
 * (0) per robot its key (F and the nearest distance zeroed); one thread sorts and lists the
 *     strips by parity;
 * (A) per strip (one task): each robot's forward neighbours j, the pair force f(P_i - P_j)
 *     and Jacobian J (eq. 7) by the generated kernel on chunks of CHUNK pairs (a chunk holds
 *     consecutive rows of the strip; every sum still runs in row order);
 *     F_i += sum f in row order, F_j -= f (f is odd in d: bitwise the value j would compute);
 *     j and J are kept in the thread's row buffer (J only while the buffer is within its
 *     memory budget; beyond it the row keeps j and phase C evaluates J again from the same d,
 *     bitwise the same values). A strip's pairs reach only its own and the next strip, so the
 *     even strips run in parallel, then (barrier) the odd ones: no two tasks write one sum;
 * (A2) per robot: stage_lin (eq. 3, 4, 8, 10) with its F_i;
 * (C) per strip, even then odd: c = J (Pdot_i - Pdot_j) over each forward row, G_i += c,
 *     G_j -= c (J even in d), so G_i = dF_i/dt;
 * (C2) per robot: w, q_dot and that robot's RK4 stage update.
 * Each pair's kernel runs once per stage (Newton's third law), not once per end.
 *
 * Determinism: the sorted order is a function of the positions alone; a strip is one task and
 * its sums accumulate in its sort order; the even strips' contributions to a sum come before or
 * after the odd strips' ones by the strip's parity alone; each pair's values depend only on its
 * d. So no result depends on the thread count or schedule (bitwise), and a run is bitwise
 * reproducible on one machine and build.
 *
 * Layout: q is (n, 3) row-major; per-robot 2-vectors are (n, 2) row-major;
 * rot = (cos theta_oi, sin theta_oi) per robot. par (doubles):
 *   0-3 potential [c_a, l_a, c_r, l_r], 4 sensing_distance^2, 5-6 alpha1, alpha2,
 *   7-8 k, gamma, 9 feedforward (1/0), 10 v_max, 11 w_max, 12 literal (1/0), 13 leader (1/0).
 */

#include <limits.h>
#include <stdlib.h>
#include <string.h>
#if defined(__SSE2__)
#include <emmintrin.h>  /* _mm_stream_pd: see STREAM_J_MIN_BYTES */
#include <stdint.h>
#endif
#ifdef _OPENMP
#include <omp.h>
#endif

#define DECLARE_WORK \
  const casadi_real* arg[SZ_ARG]; casadi_real* res[SZ_RES]; \
  casadi_int iw[SZ_IW + 1]; casadi_real w[SZ_W + 1]

/* f0, f1, J00, J10, J01, J11 per pair, as the generated pair kernel writes them */
#define FJ_W 6
#define LIN_W 11
/* neighbours evaluated per kernel batch (a robot's row is processed in chunks of this size) */
#define CHUNK 64
/* Phase A writes the stored Jacobians with non-temporal (streaming) stores when each thread
 * stores at least this many bytes of them per evaluation (judged from the last counted pairs):
 * a store that misses the cache then costs no read of the line first, and the buffer no longer
 * evicts the sums and positions the loops reuse. Below it the Jacobians stay in the cache for
 * phase C. Measured (fig5, N = 1e4, two threads, A/B in one process): 1.03x at 3.3 MB a stage,
 * 1.10x at 5.6 MB, 1.06x at 13 MB; at 2.4 MB (the start) 0.99x, hence the threshold. */
#define STREAM_J_MIN_BYTES (1LL << 21)
/* The neighbour build runs on every thread from this many robots on (build_strips_parallel),
 * on one below (its barriers would cost more than its O(n) work), and on one past
 * MAX_BUILD_THREADS threads (gsplit's size). */
#define PARALLEL_BUILD_MIN_N 2048
#define MAX_BUILD_THREADS 64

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

/* Pair values are kept as structure of arrays: dx, dy (the pairs' d = P_i - P_j) and the six
 * outputs fo[0..5] = f0, f1, J00, J10, J01, J11, each with PAD entries of room past the last
 * pair, so the vector kernels load and store whole vectors (the lanes past the last pair
 * repeat it and their results are ignored). */
#define PAD 4

/* Copies the last pair into the PAD slots past it (m >= 1). */
static inline void pad_pairs(double* dx, double* dy, long long m) {
  int l;
  for (l = 0; l < PAD; ++l) { dx[m + l] = dx[m - 1]; dy[m + l] = dy[m - 1]; }
}

#if CNO_PAIR_V2
/* Four pairs per call on AVX2. */
static CNO_AVX2 void eval_pairs_v4(const double* dx, const double* dy, long long m,
                                   const double* theta, double* const* fo) {
  long long e;
  for (e = 0; e < m; e += 4) {
    cno_v4d d0, d1, o[FJ_W];
    int l;
    memcpy(&d0, dx + e, sizeof d0); memcpy(&d1, dy + e, sizeof d1);
    cno_pair_force_v4(&d0, &d1, theta, o);
    for (l = 0; l < FJ_W; ++l) memcpy(fo[l] + e, o + l, sizeof o[l]);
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

/* The pair kernel on the m >= 1 pairs (dx, dy) into fo (see PAD; pads dx, dy itself).
 * Returns a kernel error flag (0). A pair's values depend only on its own d (libmvec computes
 * every lane independently), not on the pairs sharing its vector. */
static int eval_pairs(double* dx, double* dy, long long m, const double* theta,
                      double* const* fo) {
  long long e;
  pad_pairs(dx, dy, m);
#if CNO_PAIR_V2
  if (g_simd4 < 0) g_simd4 = __builtin_cpu_supports("avx2");  /* same answer in every thread */
  if (g_simd4) { eval_pairs_v4(dx, dy, m, theta, fo); return 0; }
  for (e = 0; e < m; e += 2) {  /* two pairs per call */
    cno_v2d d0, d1, o[FJ_W];
    int l;
    memcpy(&d0, dx + e, sizeof d0); memcpy(&d1, dy + e, sizeof d1);
    cno_pair_force_v2(&d0, &d1, theta, o);
    for (l = 0; l < FJ_W; ++l) memcpy(fo[l] + e, o + l, sizeof o[l]);
  }
  return 0;
#else
  DECLARE_WORK;
  double d[2], out[FJ_W];
  arg[0] = d; arg[1] = theta;
  res[0] = out; res[1] = out + 2;
  for (e = 0; e < m; ++e) {
    int l;
    d[0] = dx[e]; d[1] = dy[e];
    if (cno_pair_force(arg, res, iw, w, 0)) return ERR_PAIR;
    for (l = 0; l < FJ_W; ++l) fo[l][e] = out[l];
  }
  return 0;
#endif
}

/* Test hook: the pair kernel as the pair phase evaluates it, on m relative positions d (m, 2)
 * with the potential par[0..3]; out (m, 6) = f0, f1, J00, J10, J01, J11; scratch: 8 (m + PAD)
 * doubles. Returns the lanes of the kernel used (4 AVX2, 2 SSE2, 1 scalar), < 0 on error. */
CASADI_SYMBOL_EXPORT int cno_pair_values(long long m, const double* d, const double* par,
                                         double* out, double* scratch) {
  const double theta[4] = {par[0], par[1], par[2], par[3]};
  const long long w = m + PAD;
  double* dx = scratch; double* dy = scratch + w;
  double* fo[FJ_W];
  long long e;
  int l;
  if (m <= 0) return 0;
  for (l = 0; l < FJ_W; ++l) fo[l] = scratch + (2 + l) * w;
  for (e = 0; e < m; ++e) { dx[e] = d[2 * e]; dy[e] = d[2 * e + 1]; }
  if (eval_pairs(dx, dy, m, theta, fo)) return -11;
  for (e = 0; e < m; ++e)
    for (l = 0; l < FJ_W; ++l) out[FJ_W * e + l] = fo[l][e];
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
  long long* col; long long cap_col, used_col;  /* colliding pairs found by this thread */
} row_buffer;

/* One thread's share of the keys in the parallel build: the bounds of its strips and x. */
struct build_share { long long r0, r1; double x0, x1; int finite; };

/* A robot's sort key: its strip (floor(y / cell)), then x, then its index: a strict total
 * order, so the sorted order is a function of the positions alone, whatever sort made it. */
typedef struct { long long r; double x; int i; } strip_key;

/* Everything an evaluation needs besides its inputs; allocated once per swarm (cno_ctx_new). */
typedef struct {
  long long n;
  double cell;               /* window half-width: max(s_d, 2 robot_radius) */
  double strip;              /* strip height: cell (1 + 1e-12), so |dy| < cell spans <= 2 strips
                              * even after the rounding of y / strip */
  long long J_budget;        /* doubles of J storage, all threads together */
  long long J_thread;        /* this call's share of it per thread */
  strip_key* key;            /* the sorted order of the last build (the next one starts from it) */
  strip_key* keytmp;         /* the counting sort's target (swapped with key) */
  long long* slot;           /* the counting sort's counts: nslots + 1 */
  long long* cellof;         /* the counting sort's slot of each key */
  long long nslots;          /* strips spanned that the counting sort handles: 4 n + 64 */
  double *sx, *sy; int* sj;  /* positions and index of the robots in sorted order */
  int* pos;                  /* pos[i]: robot i's sorted entry (sj's inverse) */
  long long *run0, *runrow, *runnext;  /* strips present: first sorted entry, strip, next strip */
  long long *runpar;         /* the strips, even ones first (npar0 of them), then odd ones */
  long long nruns, npar0;
  long long *rowstart, *rowJ; int *rowlen, *rowthr;  /* per sorted entry: its forward row */
  /* per sorted entry (robot sj[p] at p), so that the pair loops, which run in sorted order,
   * read and write neighbouring memory and the two threads' strips share no cache lines
   * (indexed by robot, a line held robots of several strips): force sum, dF/dt sum, nearest
   * squared distance, velocity */
  double *F, *G, *near, *Pdot;
  double *lin, *Pdtmp, *outtmp, *qs, *k;  /* per robot; qs: two stage states (3 n each) */
  row_buffer* tb; int ntb;
  /* the parallel build (build_strips_parallel): per thread, its share's key bounds and its
   * histogram of the fine cells (nslots + 1 entries each); the cells each thread sorts */
  struct build_share* share; long long* hist; long long gsplit[65];
  int bpath;                 /* 1: this build sorts by fine cells in parallel; 0: serially */
  long long b_r0, b_nc, b_ns; double b_x0, b_w;
  long long builds, pairs_last;  /* neighbour builds; directed sensed pairs of the last one */
  int want_near;             /* this evaluation returns the nearest distances (near2) */
  int stream_J;              /* this call stores J with streaming stores (STREAM_J_MIN_BYTES) */
  double collide2;           /* pairs closer than sqrt(collide2) are listed with near2 (the
                              * robots' collisions); < 0: none listed */
  /* flags, written only inside a work-shared loop and read after its barrier */
  volatile int err;
} cno_ctx;

CASADI_SYMBOL_EXPORT void cno_ctx_free(cno_ctx* c) {
  int t;
  if (!c) return;
  for (t = 0; t < c->ntb; ++t) { free(c->tb[t].j); free(c->tb[t].J); free(c->tb[t].col); }
  free(c->share); free(c->hist);
  free(c->tb); free(c->key); free(c->keytmp); free(c->slot); free(c->cellof); free(c->sx); free(c->sy); free(c->sj); free(c->pos); free(c->run0);
  free(c->runrow); free(c->runnext); free(c->runpar); free(c->rowstart); free(c->rowJ);
  free(c->rowlen); free(c->rowthr); free(c->F); free(c->G); free(c->near); free(c->Pdot);
  free(c->lin); free(c->Pdtmp); free(c->outtmp); free(c->qs); free(c->k); free(c);
}

/* A context for n robots and strips of height `cell`; J_budget_bytes caps the Jacobian storage
 * of all threads together. NULL when out of memory. */
CASADI_SYMBOL_EXPORT cno_ctx* cno_ctx_new(long long n, double cell, long long J_budget_bytes) {
  cno_ctx* c = (cno_ctx*) calloc(1, sizeof(cno_ctx));
  const long long m = n > 0 ? n : 1;
  long long i;
  if (!c) return 0;
  c->n = n; c->cell = cell; c->strip = cell * (1.0 + 1e-12); c->collide2 = -1.0;
  c->J_budget = J_budget_bytes / (long long) sizeof(double);
  c->key = (strip_key*) malloc(m * sizeof(strip_key));
  c->keytmp = (strip_key*) malloc(m * sizeof(strip_key));
  c->nslots = 4 * m + 64;
  c->slot = (long long*) malloc((c->nslots + 1) * sizeof(long long));
  c->cellof = (long long*) malloc(m * sizeof(long long));
  c->sx = (double*) malloc(m * sizeof(double));
  c->sy = (double*) malloc(m * sizeof(double));
  c->sj = (int*) malloc(m * sizeof(int));
  c->pos = (int*) malloc(m * sizeof(int));
  c->run0 = (long long*) malloc((m + 1) * sizeof(long long));
  c->runrow = (long long*) malloc(m * sizeof(long long));
  c->runnext = (long long*) malloc(m * sizeof(long long));
  c->runpar = (long long*) malloc(m * sizeof(long long));
  c->rowstart = (long long*) malloc(m * sizeof(long long));
  c->rowJ = (long long*) malloc(m * sizeof(long long));
  c->rowlen = (int*) malloc(m * sizeof(int));
  c->rowthr = (int*) malloc(m * sizeof(int));
  c->F = (double*) malloc(2 * m * sizeof(double));
  c->G = (double*) malloc(2 * m * sizeof(double));
  c->near = (double*) malloc(m * sizeof(double));
  c->Pdot = (double*) malloc(2 * m * sizeof(double));
  c->lin = (double*) malloc(LIN_W * m * sizeof(double));
  c->Pdtmp = (double*) malloc(2 * m * sizeof(double));
  c->outtmp = (double*) malloc(4 * m * sizeof(double));
  c->qs = (double*) malloc(6 * m * sizeof(double));
  c->k = (double*) malloc(12 * m * sizeof(double));
  if (!c->key || !c->keytmp || !c->slot || !c->cellof || !c->sx || !c->sy || !c->sj || !c->pos || !c->run0 || !c->runrow || !c->runnext
      || !c->runpar || !c->rowstart || !c->rowJ || !c->rowlen || !c->rowthr || !c->F || !c->G
      || !c->near || !c->Pdot || !c->lin || !c->Pdtmp || !c->outtmp || !c->qs || !c->k) {
    cno_ctx_free(c);
    return 0;
  }
  for (i = 0; i < n; ++i) c->key[i].i = (int) i;  /* the first build starts from index order */
  return c;
}

/* List, at every evaluation that returns near2, the pairs closer than `collide` (<= cell):
 * keys i n + j, i < j, each unordered pair once, in no fixed order. */
CASADI_SYMBOL_EXPORT void cno_ctx_set_collide(cno_ctx* c, double collide) {
  c->collide2 = collide >= 0.0 ? collide * collide : -1.0;
}

/* The pairs listed by the last evaluation that returned near2: how many, and (when out is not
 * NULL) their keys copied to out. */
CASADI_SYMBOL_EXPORT long long cno_ctx_collisions(const cno_ctx* c, long long* out) {
  long long s = 0;
  int t;
  for (t = 0; t < c->ntb; ++t) {
    if (out && c->tb[t].used_col)
      memcpy(out + s, c->tb[t].col, (size_t) c->tb[t].used_col * sizeof(long long));
    s += c->tb[t].used_col;
  }
  return s;
}

/* Neighbour builds so far, and directed sensed pairs (2 x unordered) at the last build. */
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
  c->tb = tb;
  if (nt > 1 && nt <= MAX_BUILD_THREADS) {
    struct build_share* sh = (struct build_share*) malloc(nt * sizeof(struct build_share));
    long long* h = (long long*) malloc((size_t) nt * (c->nslots + 1) * sizeof(long long));
    if (!sh || !h) { free(sh); free(h); return ERR_MEMORY; }
    free(c->share); free(c->hist);
    c->share = sh; c->hist = h;
  }
  c->ntb = nt;
  return 0;
}

static int push_collision(row_buffer* b, long long key) {
  if (b->used_col == b->cap_col) {
    const long long cap = 2 * b->cap_col + 256;
    long long* p = (long long*) realloc(b->col, cap * sizeof(long long));
    if (!p) return ERR_MEMORY;
    b->col = p; b->cap_col = cap;
  }
  b->col[b->used_col++] = key;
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

static inline long long strip_of(double y, double cell) {
  const double c = y / cell;  /* y / inf = 0: one strip holds everyone */
  /* non-finite or absurd coordinates (a diverging step, reported after it) share one strip */
  if (!(c > -4e18 && c < 4e18)) return 0x3fffffffffffffffLL;
  return (long long) floor(c);
}

static inline int key_less(const strip_key* a, const strip_key* b) {
  if (a->r != b->r) return a->r < b->r;
  if (a->x != b->x) return a->x < b->x;
  return a->i < b->i;
}

static int key_cmp(const void* pa, const void* pb) {
  const strip_key* a = (const strip_key*) pa;
  const strip_key* b = (const strip_key*) pb;
  return key_less(a, b) ? -1 : key_less(b, a) ? 1 : 0;
}

/* Sort keys[0..n) that share one strip by x: binary insertion from the previous order, which
 * is nearly sorted (a robot that changed strips arrives at one end of its new strip: a binary
 * search and one memmove place it), or qsort once the shifted entries exceed 64 n. */
static void sort_strip(strip_key* key, long long n) {
  long long p, moves = 0;
  for (p = 1; p < n; ++p) {
    strip_key v;
    long long lo = 0, hi = p - 1;
    if (!key_less(key + p, key + p - 1)) continue;
    v = key[p];
    while (lo < hi) {  /* the first entry in [0, p - 1] that v precedes */
      const long long mid = lo + (hi - lo) / 2;
      if (key_less(&v, key + mid)) hi = mid; else lo = mid + 1;
    }
    memmove(key + lo + 1, key + lo, (size_t) (p - lo) * sizeof(strip_key));
    key[lo] = v;
    moves += p - lo;
    if (moves > 64 * n) { qsort(key, (size_t) n, sizeof(strip_key), key_cmp); return; }
  }
}

/* Counting sort of key into c->keytmp by slot[] (values in [0, ns)), stable; swaps the two
 * arrays. c->slot needs ns + 1 entries. */
static void counting_sort(cno_ctx* c, const long long* slot_of, long long ns) {
  const long long n = c->n;
  strip_key* key = c->key;
  long long p, g, s;
  for (g = 0; g <= ns; ++g) c->slot[g] = 0;
  for (p = 0; p < n; ++p) c->slot[slot_of[p] + 1]++;
  for (g = 0, s = 0; g < ns; ++g) { s += c->slot[g + 1]; c->slot[g + 1] = s; }
  for (p = 0; p < n; ++p) c->keytmp[c->slot[slot_of[p]]++] = key[p];
  c->key = c->keytmp; c->keytmp = key;
}

/* The fine cells of the counting sort: strips x columns of width cell / 8 over the keys' bounds
 * (strips r0..r1, x in [x0, x1], all x finite); 0 when they span more than nslots cells, else
 * 1 with the grid in c->b_r0, b_x0, b_w, b_nc (columns) and b_ns (cells). */
static int fine_cells(cno_ctx* c, long long r0, long long r1, double x0, double x1, int finite) {
  const double w = c->cell / 8.0;
  double cols;
  if (!(finite && r1 - r0 >= 0 && r1 - r0 < c->nslots)) return 0;  /* also an overflow */
  cols = floor((x1 - x0) / w) + 1.0;
  if (!(cols * (double) (r1 - r0 + 1) <= (double) c->nslots)) return 0;
  c->b_r0 = r0; c->b_x0 = x0; c->b_w = w;
  c->b_nc = (long long) cols; c->b_ns = c->b_nc * (r1 - r0 + 1);
  return 1;
}

/* A key's fine cell (fine_cells' grid), row-major by strip: monotone in (strip, x). */
static inline long long cell_of(const cno_ctx* c, const strip_key* k) {
  long long col = (long long) floor((k->x - c->b_x0) / c->b_w);
  col = col < 0 ? 0 : col >= c->b_nc ? c->b_nc - 1 : col;  /* monotone in x: the order holds */
  return (k->r - c->b_r0) * c->b_nc + col;
}

/* The sorted entries [p0, p1) of key: positions, robot and its entry. */
static void fill_sorted(cno_ctx* c, const double* q, const strip_key* key, long long p0,
                        long long p1) {
  long long p;
  for (p = p0; p < p1; ++p) {
    const int i = key[p].i;
    c->sx[p] = q[3 * i]; c->sy[p] = q[3 * i + 1]; c->sj[p] = i; c->pos[i] = (int) p;
  }
}

/* Sort the keys by (strip, x, index), a strict total order, so the result is the same whatever
 * path sorts them. While the strips and x-columns of width cell / 8 span at most nslots cells,
 * a stable counting sort by cell from the previous order, then an insertion sort inside each
 * cell (a few robots); else a counting sort by strip and sort_strip per strip (when the strips
 * span at most nslots); else qsort. Uses c->keytmp, c->slot and c->cellof. */
static void sort_keys(cno_ctx* c) {
  const long long n = c->n;
  strip_key* key = c->key;
  long long p, r0, r1, g;
  double x0, x1;
  int finite = 1;
  if (n == 0) return;
  r0 = r1 = key[0].r; x0 = x1 = key[0].x;
  for (p = 0; p < n; ++p) {
    const double x = key[p].x;
    r0 = key[p].r < r0 ? key[p].r : r0; r1 = key[p].r > r1 ? key[p].r : r1;
    x0 = x < x0 ? x : x0; x1 = x > x1 ? x : x1;
    finite &= x - x == 0.0;
  }
  if (!(r1 - r0 >= 0 && r1 - r0 < c->nslots)) {  /* also catches r1 - r0 overflowing */
    qsort(key, (size_t) n, sizeof(strip_key), key_cmp);
    return;
  }
  if (fine_cells(c, r0, r1, x0, x1, finite)) {
    const long long ns = c->b_ns;
    for (p = 0; p < n; ++p) c->cellof[p] = cell_of(c, key + p);
    counting_sort(c, c->cellof, ns);
    key = c->key;
    for (g = 0; g < ns; ++g) {  /* slot[g] is now the end of cell g */
      const long long lo = g ? c->slot[g - 1] : 0, hi = c->slot[g];
      if (hi - lo > 1) sort_strip(key + lo, hi - lo);
    }
    return;
  }
  for (p = 0; p < n; ++p) c->cellof[p] = key[p].r - r0;
  counting_sort(c, c->cellof, r1 - r0 + 1);
  key = c->key;
  for (p = 0; p < n; p = g) {
    for (g = p + 1; g < n && key[g].r == key[p].r; ++g) {}
    sort_strip(key + p, g - p);
  }
}

/* Order the strips t[0..m) largest first, then by index (insertion sort: a few hundred strips
 * at most in a compact swarm; the order only schedules, it changes no result). */
static void largest_strips_first(long long* t, long long m, const long long* run0) {
  long long a, q;
  for (a = 1; a < m; ++a) {
    const long long v = t[a], nv = run0[v + 1] - run0[v];
    for (q = a; q > 0; --q) {
      const long long u = t[q - 1], nu = run0[u + 1] - run0[u];
      if (nu > nv || (nu == nv && u < v)) break;
      t[q] = u;
    }
    t[q] = v;
  }
}

/* The neighbour structure at positions q (one thread; ends with a barrier): the robots sorted
 * by (strip, x, index), the strips present, each strip's successor when it is the next strip
 * up, and the strips listed by parity. Also zeroes F and `near`, sets want_near, and with
 * count_rows first counts the previous evaluation's directed pairs. */
static void count_pairs(cno_ctx* c);
static void list_strips(cno_ctx* c);

static void build_strips(cno_ctx* c, const double* q, int want_near, int count_rows) {
  const long long n = c->n;
  long long p;
  /* one thread: a work-shared key loop would cost a barrier more than its O(n) work */
#pragma omp single
  {
    if (count_rows) count_pairs(c);  /* the previous evaluation's rows, before they change */
    c->want_near = want_near;
    if (want_near) {  /* the collision list is that of the last near2 evaluation */
      int t;
      for (t = 0; t < c->ntb; ++t) c->tb[t].used_col = 0;
    }
    for (p = 0; p < n; ++p) {
      strip_key* k = c->key + p;
      const double x = q[3 * k->i];
      k->r = strip_of(q[3 * k->i + 1], c->strip);
      k->x = x == x ? x : INFINITY;  /* NaN sorts last (a diverging step) */
      c->F[2 * p] = 0.0; c->F[2 * p + 1] = 0.0; c->near[p] = INFINITY;
    }
    sort_keys(c);
    fill_sorted(c, q, c->key, 0, n);
    list_strips(c);
  }
}

/* The strips of the sorted keys: each one's first entry and row, its successor when that is
 * the next strip up, and the strips listed by parity (largest first); counts the build. */
static void list_strips(cno_ctx* c) {
  const long long n = c->n;
  long long p, g = 0, e0 = 0, e1;
  for (p = 0; p < n; ++p) {
    if (p == 0 || c->key[p].r != c->key[p - 1].r) {
      c->run0[g] = p; c->runrow[g] = c->key[p].r; ++g;
    }
  }
  c->nruns = g; c->run0[g] = n;
  for (g = 0; g < c->nruns; ++g)
    c->runnext[g] = g + 1 < c->nruns && c->runrow[g + 1] == c->runrow[g] + 1 ? g + 1 : -1;
  /* strips of one parity never touch each other's robots' sums (a pair spans at most two
   * consecutive strips), so each parity class is processed in parallel, one strip per task */
  e1 = 0;
  for (g = 0; g < c->nruns; ++g) e1 += (c->runrow[g] & 1) == 0;
  c->npar0 = e1;
  for (g = 0; g < c->nruns; ++g) {
    if ((c->runrow[g] & 1) == 0) c->runpar[e0++] = g;
    else c->runpar[e1++] = g;
  }
  /* largest strips first, so the dynamic schedule ends with small tasks (the order of the
   * tasks changes no sum: a class's tasks write disjoint robots) */
  if (c->nruns <= 512) {  /* O(m^2) worst case; many strips balance well unsorted */
    largest_strips_first(c->runpar, c->npar0, c->run0);
    largest_strips_first(c->runpar + c->npar0, c->nruns - c->npar0, c->run0);
  }
  c->builds++;
}

/* build_strips on every thread of the team (n >= PARALLEL_BUILD_MIN_N, 2..MAX_BUILD_THREADS
 * threads), the same result: the sorted order is the unique (strip, x, index) order, whichever
 * sort made it. Each thread makes the keys of a contiguous share of the previous order; one
 * thread joins their bounds; while the fine cells fit (as in sort_keys), each thread counts its
 * share's cells, one thread turns the counts into each share's first slot in each cell (shares
 * in order, so the scatter is stable as the serial counting sort), each thread scatters its
 * share, then sorts the cells holding about 1 / nt of the keys and fills their sorted positions;
 * otherwise one thread runs sort_keys and the fill is shared. The strips are listed by one
 * thread. Six barriers instead of one. */
#ifdef _OPENMP
static void build_strips_parallel(cno_ctx* c, const double* q, int want_near, int count_rows) {
  const long long n = c->n;
  const int nt = omp_get_num_threads(), t = omp_get_thread_num();
  const long long lo = n * t / nt, hi = n * (t + 1) / nt;
  long long p;
  {
    struct build_share me;  /* an empty share joins as nothing */
    me.r0 = LLONG_MAX; me.r1 = LLONG_MIN; me.x0 = INFINITY; me.x1 = -INFINITY; me.finite = 1;
    for (p = lo; p < hi; ++p) {
      strip_key* k = c->key + p;
      const double x = q[3 * k->i];
      k->r = strip_of(q[3 * k->i + 1], c->strip);
      k->x = x == x ? x : INFINITY;  /* NaN sorts last (a diverging step) */
      c->F[2 * p] = 0.0; c->F[2 * p + 1] = 0.0; c->near[p] = INFINITY;
      me.r0 = k->r < me.r0 ? k->r : me.r0; me.r1 = k->r > me.r1 ? k->r : me.r1;
      me.x0 = k->x < me.x0 ? k->x : me.x0; me.x1 = k->x > me.x1 ? k->x : me.x1;
      me.finite &= k->x - k->x == 0.0;
    }
    c->share[t] = me;
  }
#pragma omp barrier
#pragma omp single
  {
    long long r0 = LLONG_MAX, r1 = LLONG_MIN;
    double x0 = INFINITY, x1 = -INFINITY;
    int finite = 1, s;
    if (count_rows) count_pairs(c);  /* the previous evaluation's rows, before they change */
    c->want_near = want_near;
    if (want_near) {  /* the collision list is that of the last near2 evaluation */
      for (s = 0; s < c->ntb; ++s) c->tb[s].used_col = 0;
    }
    for (s = 0; s < nt; ++s) {
      const struct build_share* sh = c->share + s;
      r0 = sh->r0 < r0 ? sh->r0 : r0; r1 = sh->r1 > r1 ? sh->r1 : r1;
      x0 = sh->x0 < x0 ? sh->x0 : x0; x1 = sh->x1 > x1 ? sh->x1 : x1;
      finite &= sh->finite;
    }
    c->bpath = fine_cells(c, r0, r1, x0, x1, finite);
    if (!c->bpath) sort_keys(c);  /* strips or qsort: one thread, as build_strips */
  }
  if (c->bpath) {
    const long long ns = c->b_ns;
    long long* h = c->hist + (long long) t * (c->nslots + 1);
    long long g;
    for (g = 0; g < ns; ++g) h[g] = 0;
    for (p = lo; p < hi; ++p) {
      c->cellof[p] = cell_of(c, c->key + p);
      h[c->cellof[p]]++;
    }
#pragma omp barrier
#pragma omp single
    {
      /* slot[g]: cell g's first entry; each share's counts become its first entry in g */
      long long run = 0, e = 1;
      int s;
      c->gsplit[0] = 0;
      for (g = 0; g < ns; ++g) {
        c->slot[g] = run;
        while (e < nt && run >= n * e / nt) c->gsplit[e++] = g;
        for (s = 0; s < nt; ++s) {
          long long* hs = c->hist + (long long) s * (c->nslots + 1);
          const long long v = hs[g];
          hs[g] = run; run += v;
        }
      }
      while (e <= nt) c->gsplit[e++] = ns;
      c->slot[ns] = n;
    }
    for (p = lo; p < hi; ++p) c->keytmp[h[c->cellof[p]]++] = c->key[p];
#pragma omp barrier
    {
      strip_key* key = c->keytmp;
      const long long g0 = c->gsplit[t], g1 = c->gsplit[t + 1];
      for (g = g0; g < g1; ++g) {
        const long long a = c->slot[g], b = c->slot[g + 1];
        if (b - a > 1) sort_strip(key + a, b - a);
      }
      fill_sorted(c, q, key, c->slot[g0], c->slot[g1]);
    }
  } else {
    fill_sorted(c, q, c->key, lo, hi);
  }
#pragma omp barrier
#pragma omp single
  {
    if (c->bpath) { strip_key* k = c->key; c->key = c->keytmp; c->keytmp = k; }
    list_strips(c);
  }
}
#endif

/* A chunk of pairs: d and the kernel's outputs (see PAD), with the neighbours' indices. */
typedef struct {
  double dx[CHUNK + PAD], dy[CHUNK + PAD], out[FJ_W][CHUNK + PAD];
  int j[CHUNK];               /* the neighbours' sorted entries */
} pair_chunk;

/* The rows of a chunk: the chunk holds the pairs of consecutive sorted entries of one strip
 * (a row may continue into the next chunk), so the kernel runs on full vectors even where
 * rows are short. */
typedef struct {
  int n;                      /* rows with entries (or none) in the chunk */
  long long p[CHUNK];         /* their sorted entries */
  int start[CHUNK + 1];       /* first chunk entry of each row; start[n] = the chunk's count */
  double s0, s1;              /* the first row's sum of f so far (it began in an earlier chunk) */
} chunk_rows;

/* The pair kernel on the chunk's cnt pairs, then, row by row in order: each row's f summed in
 * its order into (s0, s1), F_j -= f (f is odd in d: bitwise the value j would compute), j (and
 * J while within the budget) appended to the thread's buffers; a row that ended adds its sum to
 * F_i, a row that goes on (the last one, unless `last`) carries it to the next chunk. The order
 * of every sum is the rows' order, as if each row were flushed on its own. */
static void flush_rows(cno_ctx* c, row_buffer* b, pair_chunk* ch, chunk_rows* cr, int cnt,
                       const double* theta, int last) {
  double* fo[FJ_W] = {ch->out[0], ch->out[1], ch->out[2], ch->out[3], ch->out[4], ch->out[5]};
  double* restrict F = c->F;
  const double* restrict f0s = ch->out[0];
  const double* restrict f1s = ch->out[1];
  int* restrict js;
  int r, e = 0, store;
  double s0 = cr->s0, s1 = cr->s1;
  cr->start[cr->n] = cnt;
  if (cnt) {
    if (eval_pairs(ch->dx, ch->dy, cnt, theta, fo)) { c->err = ERR_PAIR; return; }
    if (grow_j(b, cnt)) { c->err = ERR_MEMORY; return; }
  }
  /* J of this chunk's rows is stored if it fits; else every row with pairs here evaluates it
   * again in phase C (its J stored in earlier chunks is given back) */
  store = cnt == 0 || grow_J(b, 4LL * cnt, c->J_thread);
  if (!store) {
    for (r = 0; r < cr->n; ++r) {
      const long long p = cr->p[r];
      if (c->rowJ[p] >= 0 && c->rowJ[p] < b->used_J) b->used_J = c->rowJ[p];
      c->rowJ[p] = -1;
    }
  }
  js = b->j + b->used_j;
  for (r = 0; r < cr->n; ++r) {
    const long long p = cr->p[r];
    const int end = cr->start[r + 1];
    if (store && cr->start[r] < end && (r > 0 || c->rowJ[p] == -2))
      c->rowJ[p] = b->used_J + 4LL * cr->start[r];  /* the row's first stored J */
    for (; e < end; ++e) {
      const int j = ch->j[e];
      const double f0 = f0s[e], f1 = f1s[e];
      s0 += f0; s1 += f1;
      F[2 * j] -= f0; F[2 * j + 1] -= f1;
      js[e] = j;
    }
    if (r + 1 < cr->n || last) {
      F[2 * p] += s0; F[2 * p + 1] += s1;
      s0 = 0.0; s1 = 0.0;
      if (c->rowJ[p] == -2) c->rowJ[p] = b->used_J + 4LL * cnt;  /* no pairs: any index */
    }
  }
  if (store && cnt) {
    double* restrict Js = b->J + b->used_J;
#if defined(__SSE2__)
    if (c->stream_J && ((uintptr_t) Js & 15) == 0) {  /* malloc's 16-byte alignment */
      for (e = 0; e < cnt; ++e) {
        _mm_stream_pd(Js + 4 * e, _mm_set_pd(ch->out[3][e], ch->out[2][e]));
        _mm_stream_pd(Js + 4 * e + 2, _mm_set_pd(ch->out[5][e], ch->out[4][e]));
      }
    } else
#endif
    for (e = 0; e < cnt; ++e) {
      Js[4 * e] = ch->out[2][e]; Js[4 * e + 1] = ch->out[3][e];
      Js[4 * e + 2] = ch->out[4][e]; Js[4 * e + 3] = ch->out[5][e];
    }
    b->used_J += 4LL * cnt;
  }
  b->used_j += cnt;
  /* the chunk starts again with the row that goes on, if any */
  if (!last && cr->n) {
    cr->p[0] = cr->p[cr->n - 1]; cr->n = 1;
  } else {
    cr->n = 0;
  }
  cr->start[0] = 0;
  cr->s0 = s0; cr->s1 = s1;
}

/* Candidates of one sorted entry in [k, k1) of the sorted arrays whose x is at most xhi: the
 * squared distance of each updates both nearest distances (and the collision list); the sensed
 * ones (r^2 < s_d^2) go to the chunk, flushed when it holds CHUNK pairs. Branch-free: every
 * candidate is written to the chunk and kept (cnt advances) only when sensed, so the cut-off
 * test is not a mispredicted branch. */
#define SCAN_CANDIDATES(K0, K1, XHI, NEAR)                                                  \
  for (k = (K0); k < (K1) && sx[k] <= (XHI); ++k) {                                     \
    const double ex = xi - sx[k], ey = yi - sy[k];                                      \
    const double rr = ex * ex + ey * ey;                                                \
    if (NEAR) {                                                                         \
      const int j = sj[k];                                                              \
      m = rr < m ? rr : m;                                                              \
      near[k] = rr < near[k] ? rr : near[k];                                            \
      if (rr < col2 && push_collision(b, i < j ? (long long) i * c->n + j               \
                                                : (long long) j * c->n + i))            \
        c->err = ERR_MEMORY;                                                            \
    }                                                                                   \
    ch.dx[cnt] = ex; ch.dy[cnt] = ey; ch.j[cnt] = (int) k;                              \
    cnt += rr < sd2;                                                                    \
    if (cnt == CHUNK) {                                                                 \
      flush_rows(c, b, &ch, &cr, cnt, theta, 0);                                        \
      cnt = 0;                                                                          \
    }                                                                                   \
  }

/* Phase A, one strip g (one task): for each sorted entry p of the strip, in x order, its
 * forward neighbours (later entries of its strip, then the next strip up, both within
 * x +- cell), their f and J; F_i += sum f, F_j -= f. Every unordered pair closer than `cell`
 * is visited exactly once, from its lower (strip, x, index) end. */
static void forces_of_strip(cno_ctx* c, long long g, const double* par, row_buffer* b,
                            int t) {
  const double sd2 = par[4];
  const double col2 = c->collide2;
  const double theta[4] = {par[0], par[1], par[2], par[3]};
  const double* restrict sx = c->sx;
  const double* restrict sy = c->sy;
  const int* restrict sj = c->sj;
  double* restrict near = c->near;
  const long long p0 = c->run0[g], p1 = c->run0[g + 1], g2 = c->runnext[g];
  long long w = g2 >= 0 ? c->run0[g2] : 0, w1 = g2 >= 0 ? c->run0[g2 + 1] : 0, p;
  pair_chunk ch;
  chunk_rows cr;
  int cnt = 0;
  cr.n = 0; cr.start[0] = 0; cr.s0 = 0.0; cr.s1 = 0.0;
  for (p = p0; p < p1 && !c->err; ++p) {
    const double xi = sx[p], yi = sy[p];
    /* the window is a pruning only (the exact tests are on r^2): widened past round-off */
    const double mg = 1e-9 * c->cell + 4e-16 * fabs(xi);
    const double xlo = xi - c->cell - mg, xhi = xi + c->cell + mg;
    const int i = sj[p];
    double m = INFINITY;
    long long k, len0;
    if (cr.n == CHUNK) {  /* the chunk's row list is full: its rows have all ended */
      flush_rows(c, b, &ch, &cr, cnt, theta, 1);
      cnt = 0;
    }
    /* this row's entries land after the buffer's and the chunk's */
    c->rowstart[p] = b->used_j + cnt; c->rowthr[p] = t;
    c->rowJ[p] = -2;  /* set when its first pairs are flushed (-1: J evaluated again) */
    cr.p[cr.n] = p; cr.start[cr.n] = cnt; cr.n++;
    len0 = b->used_j + cnt;
    /* the nearest distances are wanted at the step's first stage only */
    if (c->want_near) {
      SCAN_CANDIDATES(p + 1, p1, xhi, 1)
    } else {
      SCAN_CANDIDATES(p + 1, p1, xhi, 0)
    }
    if (g2 >= 0) {
      /* every robot of the next strip is at least dy >= top - yi above: |dx| < sqrt(cell^2 -
       * dy^2) there (dy lowered past the round-off of the strips' bounds) */
      const double top = (double) (c->runrow[g] + 1) * c->strip;
      const double dy = top - yi - 1e-6 * c->cell - 1e-14 * fabs(top);
      const double wx = dy > 0.0 ? (dy < c->cell ? sqrt(c->cell * c->cell - dy * dy) : -1.0)
                                 : c->cell;
      while (w < w1 && sx[w] < xlo) ++w;  /* xi grows along the strip: w only advances */
      if (wx >= 0.0) {
        const double lo2 = xi - wx - mg, hi2 = xi + wx + mg;
        long long k2 = w;
        while (k2 < w1 && sx[k2] < lo2) ++k2;
        if (c->want_near) {
          SCAN_CANDIDATES(k2, w1, hi2, 1)
        } else {
          SCAN_CANDIDATES(k2, w1, hi2, 0)
        }
      }
    }
    c->rowlen[p] = (int) (b->used_j + cnt - len0);
    if (c->want_near) near[p] = m < near[p] ? m : near[p];
  }
  if (!c->err) flush_rows(c, b, &ch, &cr, cnt, theta, 1);
#if defined(__SSE2__)
  if (c->stream_J) _mm_sfence();  /* streamed stores are weakly ordered: fence them before
                                   * the barrier after which other threads read them */
#endif
}

/* Phase C, one strip g: for each entry's forward row, c = J (Pdot_i - Pdot_j) (J even in d),
 * G_i += c, G_j -= c. J is the stored one, or evaluated again from the same d (bitwise). */
static void rates_of_strip(cno_ctx* c, long long g, const double* q, const double* par) {
  const double theta[4] = {par[0], par[1], par[2], par[3]};
  const double* Pdot = c->Pdot;
  double* restrict G = c->G;
  const long long p0 = c->run0[g], p1 = c->run0[g + 1];
  pair_chunk ch;
  double* fo[FJ_W] = {ch.out[0], ch.out[1], ch.out[2], ch.out[3], ch.out[4], ch.out[5]};
  long long p, e;
  const double* restrict sx = c->sx;
  const double* restrict sy = c->sy;
  (void) q;
  for (p = p0; p < p1 && !c->err; ++p) {
    const double px = Pdot[2 * p], py = Pdot[2 * p + 1];
    const row_buffer* b = c->tb + c->rowthr[p];
    const int* js = b->j + c->rowstart[p];
    const long long len = c->rowlen[p];
    double a0 = 0.0, a1 = 0.0;
    if (c->rowJ[p] >= 0) {
      const double* Js = b->J + c->rowJ[p];
      for (e = 0; e < len; ++e) {
        const double* J = Js + 4 * e;  /* column-major: J00, J10, J01, J11 */
        const int o = js[e];
        const double u0 = px - Pdot[2 * o], u1 = py - Pdot[2 * o + 1];
        const double c0 = J[0] * u0 + J[2] * u1, c1 = J[1] * u0 + J[3] * u1;
        a0 += c0; a1 += c1;
        G[2 * o] -= c0; G[2 * o + 1] -= c1;
      }
    } else {
      long long e0;
      for (e0 = 0; e0 < len; e0 += CHUNK) {
        const long long cnt = len - e0 < CHUNK ? len - e0 : CHUNK;
        for (e = 0; e < cnt; ++e) {
          const int o = js[e0 + e];
          ch.dx[e] = sx[p] - sx[o]; ch.dy[e] = sy[p] - sy[o];  /* copies of q: the same d */
        }
        if (eval_pairs(ch.dx, ch.dy, cnt, theta, fo)) { c->err = ERR_PAIR; break; }
        for (e = 0; e < cnt; ++e) {
          const double J[4] = {ch.out[2][e], ch.out[3][e], ch.out[4][e], ch.out[5][e]};
          const int o = js[e0 + e];
          const double u0 = px - Pdot[2 * o], u1 = py - Pdot[2 * o + 1];
          const double c0 = J[0] * u0 + J[2] * u1, c1 = J[1] * u0 + J[3] * u1;
          a0 += c0; a1 += c1;
          G[2 * o] -= c0; G[2 * o + 1] -= c1;
        }
      }
    }
    G[2 * p] += a0; G[2 * p + 1] += a1;
  }
}

/* Both parity classes of strips, one after the other (work-shared; barrier after each):
 * which = 0 the forces (phase A), 1 the rates (phase C). A strip is one task, so its sums are
 * accumulated in the same order by whichever thread runs it. */
static void over_strips(cno_ctx* c, int which, const double* q, const double* par) {
  const int t = thread_id();
  row_buffer* b = c->tb + t;
  int cls;
  if (which == 0) { b->used_j = 0; b->used_J = 0; }
  for (cls = 0; cls < 2; ++cls) {
    const long long lo = cls ? c->npar0 : 0, hi = cls ? c->nruns : c->npar0;
    long long e;
#pragma omp for schedule(dynamic, 1)
    for (e = lo; e < hi; ++e) {
        if (c->err) continue;
      if (which == 0) forces_of_strip(c, c->runpar[e], par, b, t);
      else rates_of_strip(c, c->runpar[e], q, par);
    }
  }
}

#if CNO_PAIR_V2 && CNO_STAGE_V4
/* 1 = stage_lin four robots at a time (AVX2), 0 = one at a time; -1 = not decided yet. */
static int g_stage4 = -1;

/* Test hook: force the scalar (0) or, where the CPU allows, the four-lane stage kernel (1);
 * returns the lanes now in use. */
CASADI_SYMBOL_EXPORT int cno_set_stage_lanes(int four) {
  g_stage4 = four && __builtin_cpu_supports("avx2");
  return g_stage4 ? 4 : 1;
}

/* stage_lin of robots 4 g .. 4 g + 3 (the lanes past robot n - 1 repeat it; their results are
 * not stored): the same inputs as the scalar call of phase_robots_a, the same outputs. */
static CNO_AVX2 void stage_group_v4(cno_ctx* c, long long g, const double* q,
                                    const double* ref, const double* par, const double* so,
                                    const double* rot, double* out, double* Pd) {
  const long long n = c->n;
  const int leader = par[13] != 0.0;
  cno_v4d x[CNO_SI_N], y[CNO_SO_N];
  int l, k;
  for (l = 0; l < 4; ++l) {
    const long long i = 4 * g + l < n ? 4 * g + l : n - 1;
    const int own = leader && i == 0;  /* the leader ignores the formation */
    for (k = 0; k < 3; ++k) x[CNO_SI_q + k][l] = q[3 * i + k];
    x[CNO_SI_P_r][l] = leader && i > 0 ? q[0] : ref[0];
    x[CNO_SI_P_r + 1][l] = leader && i > 0 ? q[1] : ref[1];
    x[CNO_SI_F][l] = own ? 0.0 : c->F[2 * c->pos[i]];
    x[CNO_SI_F + 1][l] = own ? 0.0 : c->F[2 * c->pos[i] + 1];
    x[CNO_SI_s_o][l] = so[i];
    x[CNO_SI_rot_o][l] = rot[2 * i]; x[CNO_SI_rot_o + 1][l] = rot[2 * i + 1];
  }
  x[CNO_SI_literal] = SV_BC(par[12]);
  x[CNO_SI_alpha] = SV_BC(par[5]); x[CNO_SI_alpha + 1] = SV_BC(par[6]);
  x[CNO_SI_gains] = SV_BC(par[7]); x[CNO_SI_gains + 1] = SV_BC(par[8]);
  x[CNO_SI_feedforward] = SV_BC(par[9]);
  x[CNO_SI_v_max] = SV_BC(par[10]);
  cno_stage_lin_v4(x, y);
  for (l = 0; l < 4 && 4 * g + l < n; ++l) {
    const long long i = 4 * g + l;
    double* L = c->lin + LIN_W * i;
    Pd[2 * i] = y[CNO_SO_P_d][l]; Pd[2 * i + 1] = y[CNO_SO_P_d + 1][l];
    c->Pdot[2 * c->pos[i]] = y[CNO_SO_P_dot][l]; c->Pdot[2 * c->pos[i] + 1] = y[CNO_SO_P_dot + 1][l];
    L[0] = y[CNO_SO_w0][l];
    for (k = 0; k < 4; ++k) L[1 + k] = y[CNO_SO_dw_drates + k][l];
    for (k = 0; k < 3; ++k) L[5 + k] = y[CNO_SO_q_dot0 + k][l];
    for (k = 0; k < 3; ++k) L[8 + k] = y[CNO_SO_dq_dot_dw + k][l];
    out[4 * i + 2] = y[CNO_SO_rho][l];
    out[4 * i + 3] = y[CNO_SO_dphi][l];
    out[4 * i] = y[CNO_SO_v][l];
  }
}
#endif

#if CNO_PAIR_V2 && CNO_STAGE_V4
static CNO_AVX2 void stage_values_v4(long long m, const double* x, double* y) {
  long long g;
  for (g = 0; g < m; g += 4) {
    cno_v4d xv[CNO_SI_N], yv[CNO_SO_N];
    int l, k;
    for (l = 0; l < 4; ++l) {
      const long long r = g + l < m ? g + l : m - 1;
      for (k = 0; k < CNO_SI_N; ++k) xv[k][l] = x[CNO_SI_N * r + k];
    }
    cno_stage_lin_v4(xv, yv);
    for (l = 0; l < 4 && g + l < m; ++l)
      for (k = 0; k < CNO_SO_N; ++k) y[CNO_SO_N * (g + l) + k] = yv[k][l];
  }
}
#endif

/* Test hook: stage_lin as phase A2 evaluates it, on m rows x (m, 17) of its inputs in the
 * Function's order, into y (m, 18) of its outputs. Returns the lanes of the kernel used (4
 * AVX2, 1 scalar), < 0 on error. */
CASADI_SYMBOL_EXPORT int cno_stage_values(long long m, const double* x, double* y) {
  long long r;
#if CNO_PAIR_V2 && CNO_STAGE_V4
  if (g_stage4 < 0) g_stage4 = __builtin_cpu_supports("avx2");
  if (g_stage4) { if (m > 0) stage_values_v4(m, x, y); return 4; }
#endif
  for (r = 0; r < m; ++r) {
    DECLARE_WORK;
    static const int in_size[10] = {3, 2, 2, 1, 2, 1, 2, 2, 1, 1};
    static const int out_size[9] = {2, 2, 1, 4, 3, 3, 1, 1, 1};
    int a, o = 0;
    for (a = 0; a < 10; o += in_size[a], ++a) arg[a] = x + 17 * r + o;
    for (a = 0, o = 0; a < 9; o += out_size[a], ++a) res[a] = y + 18 * r + o;
    if (cno_stage_lin(arg, res, iw, w, 0)) return -ERR_STAGE_A;
  }
  return 1;
}

/* Phase A2 (work-shared over robots; barrier): stage_lin (eq. 3, 4, 8, 10) of every robot with
 * its force F_i, the nearest distances out, and G zeroed for phase C. near2 may be NULL.
 * With the four-lane kernel the robots go in fixed groups of four (robot i in group i / 4,
 * whatever the thread count), each lane computed independently of its partners. */
static void phase_robots_a(cno_ctx* c, const double* q, const double* ref, const double* par,
                           const double* so, const double* rot, double* out, double* Pd,
                           double* near2) {
  const long long n = c->n;
  const int leader = par[13] != 0.0;
  const double cell2 = c->cell * c->cell;
  long long i;
  DECLARE_WORK;
  double F[2], Pr[2];
#if CNO_PAIR_V2 && CNO_STAGE_V4
  if (g_stage4) {
#pragma omp for schedule(static)
    for (i = 0; i < (n + 3) / 4; ++i) {
      long long e;
      if (c->err) continue;
      for (e = 4 * i; e < 4 * i + 4 && e < n; ++e) {
        const double ne = c->near[c->pos[e]];
        if (near2) near2[e] = ne < cell2 ? ne : INFINITY;  /* want_near */
        c->G[2 * e] = 0.0; c->G[2 * e + 1] = 0.0;
      }
      stage_group_v4(c, i, q, ref, par, so, rot, out, Pd);
    }
    return;
  }
#endif
#pragma omp for schedule(static)
  for (i = 0; i < n; ++i) {
    double* L = c->lin + LIN_W * i;
    const double ne = c->near[c->pos[i]];
    if (c->err) continue;
    if (near2) near2[i] = ne < cell2 ? ne : INFINITY;  /* want_near */
    c->G[2 * i] = 0.0; c->G[2 * i + 1] = 0.0;
    /* The leader (robot 0) ignores the formation and tracks P_r; the others track it. */
    if (leader && i == 0) { F[0] = 0.0; F[1] = 0.0; }
    else { F[0] = c->F[2 * c->pos[i]]; F[1] = c->F[2 * c->pos[i] + 1]; }
    if (leader && i > 0) { Pr[0] = q[0]; Pr[1] = q[1]; }
    else { Pr[0] = ref[0]; Pr[1] = ref[1]; }
    arg[0] = q + 3 * i; arg[1] = Pr; arg[2] = F; arg[3] = so + i;
    arg[4] = rot + 2 * i; arg[5] = par + 12; arg[6] = par + 5; arg[7] = par + 7;
    arg[8] = par + 9; arg[9] = par + 10;
    res[0] = Pd + 2 * i; res[1] = c->Pdot + 2 * c->pos[i]; res[2] = L; res[3] = L + 1; res[4] = L + 5;
    res[5] = L + 8; res[6] = out + 4 * i + 2; res[7] = out + 4 * i + 3; res[8] = out + 4 * i;
    if (cno_stage_lin(arg, res, iw, w, 0)) c->err = ERR_STAGE_A;
  }
}

/* What phase C2 does with robot i's q_dot (k = the stage's slope, qs = the next stage's state). */
enum { COMBINE_NONE, COMBINE_STAGE, COMBINE_FINAL };

/* Phase C2 (work-shared over robots): dF_i/dt = G_i; w = w0 + (dw/drates) . (P_r_dot, F_dot),
 * exact because w is affine in the rates; saturation; q_dot = q_dot0 + (dq_dot/dw) w, exact
 * because eq. 3 is linear in w. Then the RK4 combination `mode`:
 *   COMBINE_NONE:  qdot = q_dot;
 *   COMBINE_STAGE: k = q_dot, qs = q0 + h k;
 *   COMBINE_FINAL: k = q_dot (the k4 slope), qs = q0 + h/6 (k1 + 2 k2 + 2 k3 + k4) (ks). */
static void phase_robots_c(cno_ctx* c, const double* ref, const double* par, double* out,
                           double* qdot, int mode, const double* q0, double h,
                           const double* ks, double* qs) {
  const long long n = c->n;
  const double* Pdot = c->Pdot;
  const double wmax = par[11];
  const int leader = par[13] != 0.0;
  const long long m3 = 3 * n;
  long long i;
#pragma omp for schedule(static)
  for (i = 0; i < n; ++i) {
    const double* L = c->lin + LIN_W * i;
    double a0 = c->G[2 * c->pos[i]], a1 = c->G[2 * c->pos[i] + 1], prx, pry, wi;
    if (c->err) continue;
    if (leader && i == 0) { a0 = 0.0; a1 = 0.0; }
    if (leader && i > 0) { prx = Pdot[2 * c->pos[0]]; pry = Pdot[2 * c->pos[0] + 1]; }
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

/* Directed sensed pairs of the last phase A (one thread, after it): 2 x the forward rows. */
static void count_pairs(cno_ctx* c) {
  long long p, s = 0;
  for (p = 0; p < c->n; ++p) s += c->rowlen[p];
  c->pairs_last = 2 * s;
}

/* Streaming stores of J: -1 by size (STREAM_J_MIN_BYTES), 0 never, 1 always. */
static int g_stream_J = -1;

/* Test hook: set g_stream_J (the results do not depend on it); returns the previous mode. */
CASADI_SYMBOL_EXPORT int cno_set_stream_j(int mode) {
  const int old = g_stream_J;
  g_stream_J = mode < 0 ? -1 : mode > 0;
  return old;
}

static int prepare(cno_ctx* c) {
#ifdef _OPENMP
  const int nt = omp_get_max_threads();
#else
  const int nt = 1;
#endif
  c->err = 0;
  c->J_thread = c->J_budget / nt;
  /* pairs_last: directed pairs, 2 per stored J of 4 doubles */
  c->stream_J = g_stream_J >= 0 ? g_stream_J
              : c->pairs_last / 2 * 4 * (long long) sizeof(double) / nt >= STREAM_J_MIN_BYTES;
#if CNO_PAIR_V2 && CNO_STAGE_V4
  if (g_stage4 < 0) g_stage4 = __builtin_cpu_supports("avx2");  /* before the threads start */
#endif
  return ensure_buffers(c, nt);
}

/* One evaluation of the closed loop (inside a parallel region): neighbours, forces, stage_lin,
 * rates, then phase C2 with `mode`. */
static void evaluate(cno_ctx* c, const double* q, const double* ref, const double* so,
                     const double* rot, const double* par, double* out, double* Pd,
                     double* near2, double* qdot, int mode, const double* q0, double h,
                     const double* ks, double* qs, int count_rows) {
  /* No early return on an error: every thread passes every barrier (a thread that left while
   * another still works would deadlock it); the phases skip their work once err is set. */
#ifdef _OPENMP
  if (c->n >= PARALLEL_BUILD_MIN_N && c->share && omp_get_num_threads() > 1
      && omp_get_num_threads() <= MAX_BUILD_THREADS)
    build_strips_parallel(c, q, near2 != 0, count_rows);
  else
#endif
  build_strips(c, q, near2 != 0, count_rows);
  over_strips(c, 0, q, par);
  phase_robots_a(c, q, ref, par, so, rot, out, Pd, near2);
  over_strips(c, 1, q, par);
  phase_robots_c(c, ref, par, out, qdot, mode, q0, h, ks, qs);
}

/* One evaluation of the closed-loop right-hand side at state q.
 * ref = [P_r(2), P_r_dot(2)] of the scenario; so, rot = obstacle switch and rotation per robot.
 * Outputs: qdot (n,3); out (n,4) = v, w, rho, dphi; Pd (n,2); near2 (n, may be NULL) each
 * robot's smallest squared distance to another robot when it is below cell^2, else inf. */
CASADI_SYMBOL_EXPORT int cno_rhs(cno_ctx* c, const double* q, const double* ref,
                                 const double* so, const double* rot, const double* par,
                                 double* qdot, double* out, double* Pd, double* near2) {
  int flag = prepare(c);
  if (flag) return flag;
#pragma omp parallel
  evaluate(c, q, ref, so, rot, par, out, Pd, near2, qdot, COMBINE_NONE, 0, 0.0, 0, 0, 0);
  count_pairs(c);
  return c->err;
}

/* One classical RK4 step of the closed loop from q0 over dt. ref3 = the reference at t,
 * t + dt/2, t + dt (4 doubles each). The obstacle switches so, rot are held over the step.
 * The outputs out, Pd, near2 are those of the evaluation at q0. The whole step is one
 * parallel region; every stage finds the neighbours again at its own positions. */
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
      /* Stage states alternate between two buffers: phase C2 writes the next stage's state
       * while other threads may still read this stage's positions (J again, phase C). */
      const double* qin = s == 0 ? q0 : c->qs + ((s - 1) % 2) * m;
      double* qnext = c->qs + (s % 2) * m;
      const double* rs = ref3 + (s == 0 ? 0 : s == 3 ? 8 : 4);
      double* outs = s == 0 ? out : c->outtmp;
      const double h = s == 2 ? dt : 0.5 * dt;  /* qs = q0 + h k_{s+1} */
      /* the directed pairs are counted at the first stage (by the second stage's build) */
      evaluate(c, qin, rs, so, rot, par, outs, s == 0 ? Pd : c->Pdtmp, s == 0 ? near2 : 0,
               k + s * m, s < 3 ? COMBINE_STAGE : COMBINE_FINAL, q0, s < 3 ? h : dt,
               s < 3 ? 0 : k, s < 3 ? qnext : q1, s == 1);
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

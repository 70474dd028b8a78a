"""Every tolerance and numerical threshold of the simulator, named and justified in one place.

The loop and the tests import these names; no other module of :mod:`cno_analysis.simulate`
or ``tests/test_simulate*.py`` writes a bare threshold.
"""

from __future__ import annotations

from ..params import COORDINATE_BOUND

#: A state component whose magnitude exceeds this is taken as divergence (the paper's scenarios
#: live in a box of a few tens of units; 1e6 is far outside any bounded motion, eq. 5, yet far
#: below where float64 loses the unit-scale resolution of the dynamics).
DIVERGENCE_BOUND = COORDINATE_BOUND

#: Memory for the stored pair Jacobians (beyond it phase C re-evaluates J, bitwise the same).
ROW_JACOBIAN_BUDGET_BYTES = 512 << 20

#: Memory allowed for the recorded frames (state, desired) before the loop records every
#: k-th step instead of every step (the metrics are still computed at every step).
RECORD_BUDGET_BYTES = 1 << 30

#: Swarms of at least this many robots are integrated in a spatial (Morton) order for memory
#: locality (below it everything fits in cache and the order does not matter).
REORDER_MIN_N = 4096

#: Largest number of interacting pairs the all-pairs list (sensing_distance = inf) may hold.
MAX_ALL_PAIRS = 5_000_000

# ----------------------------------------------------------------------------- test tolerances

#: Compiled C kernels vs the CasADi Functions evaluated by CasADi's virtual machine: the same
#: expression graph, so only floating-point evaluation order (and libm) differs, a few ulp of
#: the largest intermediate. 1e-12 relative to O(1)..O(10) values leaves three decades of margin.
COMPILED_VS_CASADI = 1e-12

#: Neighbour-list force vs the all-pairs force: identical pair contributions, summed in a
#: different order, so round-off only (the issue's 1e-12).
NEIGHBOUR_VS_ALL_PAIRS = 1e-12

#: Steady tracking error of the closed forms (rho = V/gamma on a line, V/sqrt(gamma^2+Omega^2)
#: on a circle): relative, as the issue demands.
STEADY_RHO_REL = 1e-3

#: Exact feed-forward, dphi(t) = dphi(0) exp(-k t): RK4 at dt = 1e-3 has a local error
#: ~ (k dt)^5 / 120 ~ 3e-14 per step; over 2000 steps the global error stays < 1e-9.
FEEDFORWARD_ABS = 1e-9

#: RK4 step-halving ratio of errors is 2^4 = 16 in the asymptotic regime; higher-order terms at
#: the tested dt make it 16 within +-15%.
RK4_ORDER_RATIO_RANGE = (13.5, 18.5)

#: RK4 at dt = 2.5e-4 against solve_ivp (DOP853, rtol = atol = 1e-12) over 1 s of a five-robot
#: formation run: RK4's own error there is ~ (error at 2 dt) / 15 ~ 4e-9 (measured 4.7e-9 for
#: the difference), solve_ivp's ~1e-11; 1e-8 bounds their sum with a factor 2.
RK4_VS_SOLVE_IVP = 1e-8

#: Translation / rotation / permutation invariance: the same run in a moved frame differs only
#: by round-off (measured 3.5e-14 after 3 s of an 8-robot run); 1e-10 leaves room for its growth
#: through the dynamics on other platforms.
INVARIANCE_ABS = 1e-10

#: Two robots at a static reference: spacing after 20 s vs the root of A(s) = 1/(4 alpha1)
#: (brentq, xtol 1e-14). The approach is exponential (rate >= ~1/s here), so the transient is
#: below 1e-8 of the initial gap by then; measured 1.6e-13.
PAIR_SPACING_ABS = 1e-9

# ----------------------------------------------------------------------------- second integrator

#: solve_ivp (DOP853) settings of the second integrator: tight enough that its error is far
#: below RK4's at the tested steps, so their difference measures RK4's error.
SOLVE_IVP_METHOD = "DOP853"
SOLVE_IVP_RTOL = 1e-12
SOLVE_IVP_ATOL = 1e-12

#: Whole runs, compiled vs CasADi backend (350 steps, six robots, obstacle encounters): the
#: per-evaluation round-off (COMPILED_VS_CASADI) accumulates through the closed loop; measured
#: 9.5e-14, bounded here by 1e-10 (still far below any physical scale of the run).
WHOLE_RUN_BACKENDS = 1e-10

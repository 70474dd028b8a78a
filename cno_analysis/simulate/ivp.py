"""The second integrator: scipy's ``solve_ivp`` over a whole run, for small runs without
obstacles and with continuous control (the tests' check on RK4)."""

from __future__ import annotations

import numpy as np

from . import tolerances as tol
from .references import pack

__all__ = ["run_solve_ivp"]


def run_solve_ivp(impl, q0, ref, dt, steps, enc, sample):
    """Second integrator: solve_ivp over the whole run, sampled at the RK4 step times."""
    from scipy.integrate import solve_ivp

    n = q0.shape[0]

    def fun(t, y):
        return impl.rhs(y.reshape(n, 3), pack(ref, t), enc.s_o, enc.rot)[0].ravel()

    t_eval = np.arange(steps + 1) * dt
    sol = solve_ivp(fun, (0.0, steps * dt), q0.ravel(), method=tol.SOLVE_IVP_METHOD,
                    rtol=tol.SOLVE_IVP_RTOL, atol=tol.SOLVE_IVP_ATOL, t_eval=t_eval)
    done = sol.y.shape[1] - 1
    for k in range(done):
        qk = sol.y[:, k].reshape(n, 3)
        ref4 = pack(ref, t_eval[k])
        _qd, out, Pd, near2 = impl.rhs(qk, ref4, enc.s_o, enc.rot)
        sample(k, t_eval[k], qk, out, Pd, near2, ref4)
    return sol.y[:, done].reshape(n, 3).copy(), done

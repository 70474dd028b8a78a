"""The fast paths of the pair analysis give the reference implementation's bits (issue 14).

``numeric.radial`` runs the C build of the radial profile; the reference is CasADi's virtual
machine (``numeric.radial_vm``); both must agree bit for bit. ``pair.rootfinder_spacing``
builds its Newton solver once, with the potential and the residual's scale as inputs; the
reference below is the earlier construction, which folds the potential into a Function built
per call with the tolerance scaled instead: the same Newton iteration up to the rounding of the
scaling, so the same status and r* to a few ulps. (A sweep row equals ``check`` either way:
both run the same code.)
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from cno_analysis import pair
from cno_analysis.check.pair_section import pair_data
from cno_analysis.pair.analysis import analyse_pair_uncached
from cno_analysis.pair.rootfinder import ROOT_ABSTOL, sign_change_bracket
from cno_analysis.model import numeric as num
from cno_analysis.model import symbolic as sym
from cno_analysis.params import PotentialParams


def random_potentials(n: int, seed: int):
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        c_a = 1.0 if i % 2 else float(10 ** rng.uniform(-2, 2))   # 1.0 as in most files
        out.append(PotentialParams(c_a=c_a, l_a=float(10 ** rng.uniform(-2, 1)),
                                   c_r=float(10 ** rng.uniform(-2, 2)),
                                   l_r=float(10 ** rng.uniform(-2, 1))))
    return out


def bits(a) -> np.ndarray:
    return np.asarray(a, dtype=np.float64).view(np.int64)


def test_compiled_radial_profile_has_the_virtual_machine_s_bits():
    if num._compiled_radial() is None:
        pytest.skip("no C compiler: radial() is radial_vm() itself")
    for pot in random_potentials(60, seed=1):
        r_max = math.sqrt(700 * max(pot.l_a, pot.l_r))
        # the rootfinder's grid, and beyond it where both Gaussians underflow
        r = np.concatenate([np.geomspace(1e-7 * r_max, 2 * r_max, 2000), [0.0, 1e-300]])
        for fast, ref in zip(num.radial(r, pot), num.radial_vm(r, pot)):
            assert np.array_equal(bits(fast), bits(ref))


def reference_rootfinder(potential):
    """The per-call construction: the potential folded into the residual as constants."""
    theta = num.theta(potential)
    r_max = math.sqrt(700.0 * max(potential.l_a, potential.l_r))
    bracket = sign_change_bracket(potential, r_max)
    if bracket is None:
        return None
    r = ca.SX.sym("r")
    _, du, _ = sym.radial_profile()(r, theta)
    s = ca.SX.sym("s")
    l_max = max(potential.l_a, potential.l_r)
    g = ca.substitute(du / r * ca.exp(r ** 2 / l_max), r, ca.exp(s))
    residual = ca.Function("radial_gradient_residual", [s], [g])
    scale = max(potential.c_a / potential.l_a, potential.c_r / potential.l_r)
    solver = ca.rootfinder("pair_spacing", "newton", residual,
                           {"abstol": ROOT_ABSTOL * scale, "max_iter": 100,
                            "error_on_fail": False})
    s_star = float(solver(math.log(0.5 * (bracket[0] + bracket[1]))))
    return (math.exp(s_star), bool(solver.stats().get("success", False)),
            abs(float(residual(s_star))))


def test_rootfinder_built_once_agrees_with_the_per_call_construction():
    compared = 0
    worst = 0.0
    for pot in random_potentials(300, seed=2):
        got = pair.rootfinder_spacing(pot)
        ref = reference_rootfinder(pot)
        if ref is None:
            assert got.status == "none"
            continue
        r_star, ok, res = ref
        compared += 1
        scale = max(pot.c_a / pot.l_a, pot.c_r / pot.l_r)
        if got.status == "found":
            assert ok
            # Newton on g / scale instead of g: each iterate rounds differently, by ulps
            worst = max(worst, abs(got.spacing - r_star) / r_star)
            assert got.spacing == pytest.approx(r_star, rel=1e-13, abs=0.0)
            # the residual re-evaluated at r* is round-off of g (whose factor e^{r^2/l_max}
            # amplifies it), far below the O(scale) of g away from a root
            assert got.residual <= 1e-10 * scale
        else:
            assert got.status == "failed" and not ok
    assert compared > 100    # the sample must exercise the solver, not only "no root"


def test_repeated_pair_analysis_is_a_copy_of_the_first():
    pot = PotentialParams(c_r=3.0, l_r=0.2)
    first = pair.analyse_pair(pot)
    first.hessian_eigenvalues.append(-1.0)      # a caller's edit must not reach the cache
    again = pair.analyse_pair(pot)
    fresh = analyse_pair_uncached(pot)
    assert pair_data(again) == pair_data(fresh)
    assert again.hessian_eigenvalues is not first.hessian_eigenvalues


def test_compiled_pair_energy_has_the_virtual_machine_s_bits():
    if num._compiled_pair_terms() is None:
        pytest.skip("no C compiler: pair_potential_batch() is the VM itself")
    rng = np.random.default_rng(3)
    for pot in random_potentials(40, seed=4):
        # lattice sites as the H-stability witness uses them, the origin included
        d = np.vstack([[0.0, 0.0], rng.normal(size=(500, 2)) * 10 ** rng.uniform(-3, 1.5)])
        fast = num.pair_potential_batch(d, pot)
        assert np.array_equal(bits(fast), bits(num.pair_potential_batch_vm(d, pot)))


def test_compiled_pair_force_and_jacobian_have_the_virtual_machine_s_bits():
    if num._compiled_pair_terms() is None:
        pytest.skip("no C compiler: pair_force_batch() is the VM itself")
    rng = np.random.default_rng(5)
    for pot in random_potentials(40, seed=6):
        r = np.linspace(0.0, 10 * math.sqrt(max(pot.l_a, pot.l_r)), 501)   # the ray of
        d = np.vstack([np.column_stack([r, np.zeros_like(r)]),           # coupled.py
                       rng.normal(size=(500, 2)) * 10 ** rng.uniform(-3, 1.5)])
        for fast, ref in zip(num.pair_force_batch(d, pot), num.pair_force_batch_vm(d, pot)):
            assert fast.shape == ref.shape and np.array_equal(bits(fast), bits(ref))


def test_jacobian_bound_selects_the_index_of_the_full_batch_of_svds():
    from cno_analysis.tracking import coupled

    rng = np.random.default_rng(7)
    for pot in random_potentials(40, seed=8):
        r = np.linspace(0.0, 10 * math.sqrt(max(pot.l_a, pot.l_r)), 2001)
        _, jac = num.pair_force_batch(np.column_stack([r, np.zeros_like(r)]), pot)
        full = np.linalg.norm(jac, ord=2, axis=(1, 2))
        i = coupled._argmax_spectral_norm(jac)
        assert i == int(np.argmax(full))
        assert np.linalg.norm(jac[i], ord=2).hex() == full[i].hex()
    for t in range(60):   # general (not diagonal) matrices, with ties by repetition
        jac = rng.normal(size=(300, 2, 2)) * 10 ** rng.uniform(-3, 3)
        if t % 3 == 0:    # nearly isotropic ones (as at r = 0), where F^4 - 4 det^2 cancels
            jac = np.eye(2) * (1 + 1e-9 * rng.normal(size=(300, 1, 1))) \
                + 1e-12 * rng.normal(size=(300, 2, 2))
        jac = np.concatenate([jac, jac[::-1]])
        assert coupled._argmax_spectral_norm(jac) == int(
            np.argmax(np.linalg.norm(jac, ord=2, axis=(1, 2))))

"""The eq. 6 / eq. 7 audit against the hand derivation of proofs/theorem1.md."""

from __future__ import annotations

import numpy as np

from cno_analysis import audit
from cno_analysis.check import audit_section
from cno_analysis.model import symbolic as sym
from cno_analysis.params import DEFAULT


def test_audit_finds_the_repulsive_sign_error():
    r = audit.audit_equations(DEFAULT.potential)
    assert not r.eq6_matches_eq7
    assert r.corrected_matches_eq7
    assert r.attractive_term_sign == "same"
    assert r.repulsive_term_sign == "opposite"
    assert "repulsive" in audit_section.explanation(r)


def test_eq6_gradient_difference_is_twice_the_repulsive_term():
    # By hand: -grad(eq. 6) - eq. 7 = -(4 c_r / l_r) e^{-r^2/l_r} d.
    d = np.array([0.3, -0.2])
    theta = [1.0, 1.0, 2.0, 0.1]
    eq6 = audit.neg_grad(sym.pair_potential_eq6_printed())
    diff = np.asarray(eq6(d, theta)).ravel() - np.asarray(sym.pair_force_eq7_printed()(d, theta)).ravel()
    expected = -(4 * 2.0 / 0.1) * np.exp(-(d @ d) / 0.1) * d
    np.testing.assert_allclose(diff, expected, rtol=1e-12)


def test_audit_would_detect_a_correct_paper():
    # If eq. 6 were printed with the eq.-7-consistent sign, the audit must say they match:
    # the check is not hard-wired to "mismatch".
    d = np.array([0.4, 0.1])
    theta = [1.0, 1.0, 1.0, 0.1]
    corrected = audit.neg_grad(sym.pair_potential())
    assert audit.max_rel_error(corrected, sym.pair_force_eq7_printed(), [d], [theta]) <= audit.MATCH_RTOL


def test_an_overflowing_parameter_set_is_inconclusive_not_a_failed_audit():
    from cno_analysis.params import DEFAULT
    from cno_analysis.status import INCONCLUSIVE

    # c_r / l_r = 1e308 / 1e-3 overflows in eq. 7 itself (c_a = c_r = 1e300 compare finitely
    # since the measure uses hypot: tests/test_audit_extreme.py)
    sec = audit_section.section(DEFAULT.replace(potential={"c_r": 1e308, "l_r": 1e-3}))
    assert [c.status for c in sec.checks] == [INCONCLUSIVE]

"""The public Python API is documented like python-control's (docs/api.md, issue 13 item 6).

Every public function (a module's ``__all__``, for the modules docs/api.md lists) has the
numpydoc sections Parameters / Returns / Raises / Examples and complete type hints; its
Examples run (doctest); the argument convention (a whole ``Params`` as ``params``, or the named
section) is enforced with a field-named error; ``progress`` is one kind of argument.
"""

from __future__ import annotations

import doctest
import importlib
import inspect

import pytest

from cno_analysis.errors import ParameterError
from cno_analysis.params import DEFAULT

from .doctest_modules import doctest_modules

#: The modules whose ``__all__`` is the public API (docs/api.md, "What is public").
PUBLIC = ["cno_analysis", "cno_analysis.params", "cno_analysis.progress", "cno_analysis.check",
          "cno_analysis.pair", "cno_analysis.audit", "cno_analysis.formation",
          "cno_analysis.tracking", "cno_analysis.simulate", "cno_analysis.report",
          "cno_analysis.prove", "cno_analysis.repair",
          "cno_analysis.sweep", "cno_analysis.testing", "cno_analysis.schemas"]

#: Every module with Examples (``>>>``) runs them here, but the tracking, certificate and
#: model modules, which run in tests/test_tracking_doctests.py: found, not listed, so a module
#: that is split or moved keeps its examples running.
DOCTEST_MODULES = [m for m in doctest_modules()
                   if not m.startswith(("cno_analysis.tracking.", "cno_analysis.certify.",
                                        "cno_analysis.model."))]

SECTIONS = ("Parameters", "Returns", "Raises", "Examples")


#: Public functions of modules whose other names are internal (the script's ``main``).
ALSO = [("cno_analysis.report.regenerate", "regenerate")]


def public_functions():
    seen = {}
    for name, attr in ALSO:
        seen[getattr(importlib.import_module(name), attr)] = f"{name}.{attr}"
    for name in PUBLIC:
        mod = importlib.import_module(name)
        for attr in mod.__all__:
            obj = getattr(mod, attr)
            if inspect.isfunction(obj):
                seen.setdefault(obj, f"{name}.{attr}")
    return sorted(seen.items(), key=lambda kv: kv[1])


FUNCTIONS = public_functions()


def test_the_public_api_is_not_empty():
    # a broken __all__ (or import) would make every test below vacuous
    assert len(FUNCTIONS) >= 60


@pytest.mark.parametrize("fn", [f for f, _ in FUNCTIONS], ids=[n for _, n in FUNCTIONS])
def test_numpydoc_sections_and_type_hints(fn):
    doc = inspect.getdoc(fn) or ""
    missing = [s for s in SECTIONS if f"{s}\n{'-' * len(s)}" not in doc]
    assert not missing, f"docstring lacks {missing}"
    assert doc.index("Parameters\n") < doc.index("Returns\n") < doc.index("Raises\n") \
        < doc.index("Examples\n")
    assert ">>> " in doc.split("Examples\n", 1)[1], "Examples has no >>> line"
    sig = inspect.signature(fn)
    unhinted = [p for p, v in sig.parameters.items() if v.annotation is inspect.Parameter.empty]
    assert not unhinted, f"parameters without a type hint: {unhinted}"
    assert sig.return_annotation is not inspect.Signature.empty, "no return type hint"


@pytest.mark.parametrize("name", DOCTEST_MODULES)
def test_docstring_examples_run(name):
    result = doctest.testmod(importlib.import_module(name),
                             optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0
    assert result.attempted > 0


def _section_functions():
    from cno_analysis import audit, formation, pair, tracking
    from cno_analysis.formation import scalability

    P = [[0.0, 0.0], [0.5, 0.0]]
    return [
        ("potential", lambda v: pair.analyse_pair(v)),
        ("potential", lambda v: pair.closed_form_spacing(v)),
        ("potential", lambda v: pair.rootfinder_spacing(v)),
        ("potential", lambda v: pair.theorem1(v)),
        ("potential", lambda v: pair.pair_hessian(0.5, v)),
        ("potential", lambda v: audit.audit_equations(v)),
        ("potential", lambda v: formation.solve_equilibrium(v, 2)),
        ("potential", lambda v: formation.minimize_phi(P, v)),
        ("potential", lambda v: formation.phi_terms(P, v)),
        ("potential", lambda v: formation.hessian_spectrum(P, v)),
        ("potential", lambda v: formation.cutoff_pairs(P, v)),
        ("potential", lambda v: formation.n2_spacing(v, 0.5)),
        ("potential", lambda v: formation.n3_spacing(v, 0.5)),
        ("potential", lambda v: formation.pair_spacing_limit(v)),
        ("potential", lambda v: formation.basin_map(v, 2, 2)),
        ("potential", lambda v: formation.h_stability(v)),
        ("potential", lambda v: scalability.spacing_curve(v, 0.5, [2])),
        ("tracking", lambda v: tracking.certified_bound(v, 1.0)),
    ]


@pytest.mark.parametrize("section,call", _section_functions())
def test_a_section_function_refuses_the_whole_set_naming_the_section(section, call):
    with pytest.raises(ParameterError) as info:
        call(DEFAULT)
    assert info.value.field == section
    assert f"params.{section}" in str(info.value)   # says what to pass instead
    call(getattr(DEFAULT, section))                  # and the section itself is accepted


def _whole_set_functions():
    from cno_analysis import audit, check, pair, params, testing, tracking
    from cno_analysis.check import formation_section, scalability_section, tracking_section
    from cno_analysis.report import assemble
    from cno_analysis.simulate import simulate

    return [
        lambda v: check.run_check(v, providers=[]),
        lambda v: check.pair_section.pair_section(v),
        lambda v: check.pair_section.theorem1_section(v),
        lambda v: check.audit_section.section(v),
        lambda v: formation_section.formation_section(v),
        lambda v: scalability_section.scalability_section(v, ns=(2,)),
        lambda v: scalability_section.formation_and_scalability(v),
        lambda v: tracking_section.check_section(v),
        lambda v: tracking.analyse_tracking(v, simulate=False),
        lambda v: testing.certified_tracking_bound(v),
        lambda v: testing.compare_spacing_with_simulation(v),
        lambda v: assemble.gather(v),
        lambda v: params.to_toml(v),
        lambda v: simulate(v),
    ]


@pytest.mark.parametrize("call", _whole_set_functions())
def test_a_whole_set_function_refuses_a_section_naming_params(call):
    with pytest.raises(ParameterError) as info:
        call(DEFAULT.potential)
    assert info.value.field == "params" and "a Params" in str(info.value)


def _long_running():
    from cno_analysis import check, prove, repair
    from cno_analysis.formation import scalability
    from cno_analysis.report import assemble, regenerate, write
    from cno_analysis.simulate import simulate
    from cno_analysis.sweep.runner import run_sweep
    from cno_analysis.sweep.spec import loads

    spec = loads('[axes]\n"potential.c_r" = { values = [0.5] }\n')
    return [
        ("run_check", lambda p: check.run_check(DEFAULT, providers=[], progress=p)),
        ("simulate", lambda p: simulate(DEFAULT, progress=p)),
        ("gather", lambda p: assemble.gather(DEFAULT, progress=p)),
        ("build_report", lambda p: write.build_report(DEFAULT, "unused", progress=p)),
        ("regenerate", lambda p: regenerate.regenerate([], progress=p)),
        ("run_all", lambda p: prove.run_all(progress=p)),
        ("repair", lambda p: repair.repair(DEFAULT, progress=p)),
        ("run_sweep", lambda p: run_sweep(spec, "unused", progress=p)),
        ("spacing_curve", lambda p: scalability.spacing_curve(DEFAULT.potential, 0.5, [2],
                                                              progress=p)),
    ]


@pytest.mark.parametrize("name,call", _long_running(), ids=[n for n, _ in _long_running()])
def test_progress_is_a_callable_or_none_everywhere(name, call):
    # the refusal comes before any work (the "unused" outputs are never reached)
    with pytest.raises(TypeError, match="`progress` must be a callable taking one message"):
        call("yes")

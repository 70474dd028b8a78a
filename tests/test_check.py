"""The verdict logic of ``check``: soundness first (a failed analysis is never ``pass``)."""

from __future__ import annotations

import json

from cno_analysis import check, params
from cno_analysis.status import FAIL, INCONCLUSIVE, PASS, Check, CheckSection, combine


def test_combine():
    assert combine([PASS, PASS]) == PASS
    assert combine([PASS, INCONCLUSIVE]) == INCONCLUSIVE
    assert combine([INCONCLUSIVE, FAIL, PASS]) == FAIL
    assert combine([]) == INCONCLUSIVE      # nothing verified is not a pass


def test_a_provider_that_raises_is_inconclusive_not_pass():
    def ok(_):
        return CheckSection("ok", {"x": 1.0}, [Check("ok.thing", PASS, "fine")])

    def broken(_):
        raise FloatingPointError("NaN in the Hessian")

    r = check.run_check(params.DEFAULT, providers=[("ok", ok), ("broken", broken)])
    assert r.verdict == INCONCLUSIVE
    bad = [c for c in r.checks if c.name == "broken"]
    assert bad and bad[0].status == INCONCLUSIVE and "NaN in the Hessian" in bad[0].detail


def test_non_finite_numbers_stay_valid_json():
    def inf_section(_):
        return CheckSection("s", {"d": float("inf"), "e": float("nan")}, [Check("s", PASS, "")])

    out = check.run_check(params.DEFAULT, providers=[("s", inf_section)]).to_dict()
    text = json.dumps(out, allow_nan=False)
    assert json.loads(text)["s"] == {"d": "inf", "e": None}


def test_every_provider_section_of_the_contract_is_present():
    r = check.run_check(params.DEFAULT).to_dict()
    for key in ("audit", "pair", "theorem1", "formation", "scalability", "tracking"):
        assert key in r, key
    assert set(r["formation"]) >= {"n_robots", "min_spacing", "mean_nearest_spacing", "stable",
                                   "safe_separation"}
    assert set(r["scalability"]) >= {"h_stable", "verdict"}
    assert set(r["tracking"]) >= {"d", "delta", "method"}
    assert r["audit"]["eq6_matches_eq7"] is False


def test_a_raising_provider_keeps_its_contract_keys_and_the_other_providers_run():
    def broken(_):
        raise MemoryError("too many robots")

    providers = [(n, broken if n == "formation" else f, keys)
                 for n, f, keys in check.PROVIDERS if n in ("formation", "scalability")]
    r = check.run_check(params.DEFAULT, providers=providers)
    out = r.to_dict()
    assert out["formation"]["n_robots"] == params.DEFAULT.formation.n_robots
    assert all(out["formation"][k] is None for k in check.CONTRACT_KEYS["formation"]
               if k != "n_robots")
    assert "MemoryError: too many robots" in out["formation"]["error"]
    # the Fig. 5 set is catastrophic whatever N: the scalability check still fails the gate
    assert out["scalability"]["verdict"] == "catastrophic"
    assert r.verdict == FAIL


def test_keyboard_interrupt_turned_into_another_exception_is_not_recorded(monkeypatch):
    import pytest

    from cno_analysis import interrupt

    def casadi_like(_):
        monkeypatch.setattr(interrupt, "_requested", True)   # SIGINT arrived ...
        raise SystemError("returned a result with an exception set")   # ... and was wrapped

    with pytest.raises(KeyboardInterrupt):
        check.run_check(params.DEFAULT, providers=[("x", casadi_like)])

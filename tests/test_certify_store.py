"""The proposal store: JSON data only, tied to its inputs, proved again on every load."""

from __future__ import annotations

import json
import pickle

import pytest

from cno_analysis.certify import store
from cno_analysis.params import DEFAULT
from cno_analysis.status import PASS
from cno_analysis.tracking import analysis as checks


@pytest.fixture
def tmp_store(tmp_path, monkeypatch):
    monkeypatch.setattr(store, "store_dir", lambda: tmp_path)
    monkeypatch.delenv("CNO_ANALYSIS_NO_STORE", raising=False)
    checks._unit_bound.cache_clear()
    yield tmp_path
    checks._unit_bound.cache_clear()


def _fresh(tracking, W):
    checks._unit_bound.cache_clear()
    return checks.certified_bound(tracking, W)


def test_round_trip_gives_the_same_proved_bound(tmp_store):
    first = _fresh(DEFAULT.tracking, 1.0)
    assert first.status == PASS and "from_store" not in dict(first.timings)
    (path,) = tmp_store.glob("tracking-*.json")
    entry = json.loads(path.read_text())
    assert entry["inputs"]["feedforward"] == "exact" and entry["data"]["kind"] == "envelope"
    again = _fresh(DEFAULT.tracking, 1.0)
    assert again.status == PASS and dict(again.timings).get("from_store") is True
    assert again.d == first.d and again.proof.status == PASS


def test_a_tampered_proposal_is_rejected_and_solved_again(tmp_store):
    honest = _fresh(DEFAULT.tracking, 1.0)
    (path,) = tmp_store.glob("tracking-*.json")
    entry = json.loads(path.read_text())
    entry["data"]["d_unit"] = 0.2          # W/gamma: below the pass-through worst case 0.2535
    path.write_text(json.dumps(entry))
    again = _fresh(DEFAULT.tracking, 1.0)
    assert again.status == PASS and "from_store" not in dict(again.timings)
    assert again.d == pytest.approx(honest.d, rel=1e-12)


def test_an_entry_for_other_inputs_is_not_used(tmp_store):
    # the entry of W-independent gains k = 5, gamma = 5 copied under the key of gamma = 2
    _fresh(DEFAULT.tracking, 1.0)
    (path,) = tmp_store.glob("tracking-*.json")
    other = DEFAULT.tracking.__class__(k=5.0, gamma=2.0)
    inputs = {"k": (5.0).hex(), "gamma": (2.0).hex(), "feedforward": "exact"}
    (tmp_store / store.key("tracking", inputs)).write_text(path.read_text())
    b = _fresh(other, 1.0)
    assert b.status == PASS and "from_store" not in dict(b.timings)
    assert b.certificate.gamma == 2.0


def test_a_pickle_in_the_store_is_never_executed(tmp_store):
    # a pickle that would create a file when unpickled, under the name of a real entry
    _fresh(DEFAULT.tracking, 1.0)
    (path,) = tmp_store.glob("tracking-*.json")
    marker = tmp_store / "pwned"

    class Evil:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    path.write_bytes(pickle.dumps(Evil()))
    again = _fresh(DEFAULT.tracking, 1.0)
    assert again.status == PASS and not marker.exists()


def test_a_stored_ellipsoid_is_revalidated(tmp_store):
    lmi_first = checks.lmi_bounds(DEFAULT.tracking, 1.0)
    files = sorted(tmp_store.glob("lmi-*.json"))
    assert lmi_first["status"] == PASS and len(files) == 2
    for f in files:                                  # an indefinite "P" must not validate
        entry = json.loads(f.read_text())
        entry["data"]["P"] = [[-x for x in row] for row in entry["data"]["P"]]
        f.write_text(json.dumps(entry))
    lmi_again = checks.lmi_bounds(DEFAULT.tracking, 1.0)
    assert lmi_again["status"] == PASS
    assert lmi_again["d"] == pytest.approx(lmi_first["d"], rel=1e-6)


def test_the_store_can_be_turned_off(tmp_store, monkeypatch):
    monkeypatch.setenv("CNO_ANALYSIS_NO_STORE", "1")
    _fresh(DEFAULT.tracking, 1.0)
    assert not list(tmp_store.iterdir())

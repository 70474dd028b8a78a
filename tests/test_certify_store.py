"""The proposal store: a stored SOS/LMI answer is only a candidate, re-validated on every load."""

from __future__ import annotations

import pickle

import pytest

from cno_analysis.certify import store
from cno_analysis.params import DEFAULT
from cno_analysis.status import PASS
from cno_analysis.tracking import checks


@pytest.fixture
def tmp_store(tmp_path, monkeypatch):
    monkeypatch.setattr(store, "store_dir", lambda: tmp_path)
    monkeypatch.delenv("CNO_ANALYSIS_NO_STORE", raising=False)
    checks.certified_bound.cache_clear()
    yield tmp_path
    checks.certified_bound.cache_clear()


def _fresh(tracking, W):
    checks.certified_bound.cache_clear()
    return checks.certified_bound(tracking, W)


def test_round_trip_gives_the_same_validated_bound(tmp_store):
    first = _fresh(DEFAULT.tracking, 1.0)
    assert first.status == PASS and "from_store" not in first.timings
    assert len(list(tmp_store.glob("sos-*.pkl"))) == 1
    again = _fresh(DEFAULT.tracking, 1.0)
    assert again.status == PASS and again.timings.get("from_store") is True
    assert again.d == first.d and again.validation.status == PASS


def test_a_tampered_proposal_is_rejected_and_solved_again(tmp_store):
    honest = _fresh(DEFAULT.tracking, 1.0)
    (path,) = tmp_store.glob("sos-*.pkl")
    cert = pickle.loads(path.read_bytes())
    cert.beta = cert.d = 0.5 * honest.d            # below W/gamma = 0.2: cannot be valid
    path.write_bytes(pickle.dumps(cert))
    again = _fresh(DEFAULT.tracking, 1.0)
    assert again.status == PASS and "from_store" not in again.timings
    assert again.d == pytest.approx(honest.d, rel=1e-9)
    assert again.d >= 1.0 / DEFAULT.tracking.gamma


def test_an_unreadable_entry_means_solve_again(tmp_store):
    _fresh(DEFAULT.tracking, 1.0)
    (path,) = tmp_store.glob("sos-*.pkl")
    path.write_bytes(b"not a pickle")
    again = _fresh(DEFAULT.tracking, 1.0)
    assert again.status == PASS and "from_store" not in again.timings


def test_a_stored_ellipsoid_is_revalidated(tmp_store):
    lmi_first = checks.lmi_bounds(DEFAULT.tracking, 1.0)
    files = sorted(tmp_store.glob("lmi-*.pkl"))
    assert lmi_first["status"] == PASS and len(files) == 2
    for f in files:                                  # an indefinite "P" must not validate
        P, alpha = pickle.loads(f.read_bytes())
        f.write_bytes(pickle.dumps((-P, alpha)))
    lmi_again = checks.lmi_bounds(DEFAULT.tracking, 1.0)
    assert lmi_again["status"] == PASS
    assert lmi_again["d"] == pytest.approx(lmi_first["d"], rel=1e-6)


def test_the_store_can_be_turned_off(tmp_store, monkeypatch):
    monkeypatch.setenv("CNO_ANALYSIS_NO_STORE", "1")
    _fresh(DEFAULT.tracking, 1.0)
    assert not list(tmp_store.glob("*.pkl"))

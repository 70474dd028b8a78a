"""Certificates of the tracking loop (eq. 5) and the LMI, and their proofs.

Layering (the checker never depends on the programs that produce certificates):

- :mod:`.problem` - the problem a certificate is about, from the parameter set (k, gamma,
  feed-forward, W), with field-named errors;
- :mod:`.interval` - rigorous positivity of a function of one angle (python-flint ``arb``);
- :mod:`.verify` - **the checker**: proves an envelope or rho-p certificate for a problem from
  the CasADi model's error dynamics (:mod:`cno_analysis.model.polar`) and the certificate's
  numbers, in interval arithmetic;
- :mod:`.envelope` - builds the exact-feed-forward envelope certificate (LP), then asks the checker;
- :mod:`.cosine_lp` - builds the no-feed-forward cosine-series certificate (LP), then the checker;
- :mod:`.polynomial`, :mod:`.sos_program`, :mod:`.sos` - sparse polynomials, the SOS program
  builder and the no-feed-forward SOS certificate (Clarabel directly; cvxpy as a cross-check
  path), then the checker;
- :mod:`.attempts`, :mod:`.golden` - the builders' retry loop and golden-section search;
- :mod:`.lmi`, :mod:`.validate` - invariant ellipsoids of linearisations and their re-check;
- :mod:`.store` - JSON proposals on disk, proved again on every load.
"""

"""The retry loop of the LP certificate builders: build and prove each attempt in turn."""

from __future__ import annotations

import time

from ..status import PASS

__all__ = ["first_proved"]


def first_proved(attempts, build, prove, tag, *, better=None, enough=None):
    """Build and prove the proposal of each attempt in turn until one is proved and enough.

    Parameters
    ----------
    attempts : iterable of tuple
        Arguments of ``build``, tried in order.
    build : callable
        ``build(*attempt)``: a proposal, or None (the attempt is skipped).
    prove : callable
        ``prove(proposal)``: its proof (``status``, ``seconds``).
    tag : callable
        ``tag(*attempt)``: the attempt's name in the timings (``build[tag]``, ``prove[tag]``).
    better : callable, optional
        ``better(new, old)``: the proved ``new`` replaces the best proved ``old``; default never.
    enough : callable, optional
        ``enough(proposal)``: a proved proposal that ends the search; default every one.

    Returns
    -------
    tuple
        (proposal, proof, timings): the best proved proposal, else the last one built and its
        failed proof, else (None, None).

    Examples
    --------
    >>> from types import SimpleNamespace as NS
    >>> cert, proof, t = first_proved([(1,), (2,), (3,)], lambda a: a,
    ...                               lambda a: NS(status="pass" if a > 1 else "fail", seconds=0),
    ...                               lambda a: str(a))
    >>> cert, sorted(t)
    (2, ['build[1]', 'build[2]', 'prove[1]', 'prove[2]'])
    """
    timings: dict = {}
    best = last = (None, None)
    for attempt in attempts:
        t0 = time.perf_counter()
        cert = build(*attempt)
        timings[f"build[{tag(*attempt)}]"] = time.perf_counter() - t0
        if cert is None:
            continue
        proof = prove(cert)
        timings[f"prove[{tag(*attempt)}]"] = proof.seconds
        last = (cert, proof)
        if proof.status != PASS:
            continue
        if best[0] is None or (better is not None and better(cert, best[0])):
            best = (cert, proof)
        if enough is None or enough(cert):
            break
    chosen = best if best[0] is not None else last
    return chosen[0], chosen[1], timings

"""The parameters the paper never gives, and what each one does (README, "Parameters").

Run: ``python examples/parameter_effects.py`` (about a minute; ``--quick`` for a subset, as the
test suite runs it). Every number comes from the toolkit's analyses:

- gamma: the certified tracking bound d of (eq. 5) (SOS, validated) for |dP_r/dt| <= W = 1;
- k: the heading error's decay time 1/k (exact feed-forward: dphi' = -k dphi, proofs/tracking.md)
  and, without feed-forward, the certified d;
- alpha1: the N = 20 equilibrium of (eq. 10) for the Fig. 5 potential: minimum and median
  nearest spacing, and the largest stable RK4 step of the simulation (closed_loop.step_limits);
- s_d: the same equilibrium at alpha1 = 0.5 for several sensing distances;
- dt: the RK4 stability limit above, against the default dt = 0.01.
"""

from __future__ import annotations

import argparse
import math

from cno_analysis import closed_loop
from cno_analysis.check.formation_section import formation_section
from cno_analysis.params import DEFAULT
from cno_analysis.tracking.analysis import certified_bound


def tracking_rows(gammas, ks):
    rows = []
    for gamma in gammas:
        tr = DEFAULT.replace(tracking={"gamma": gamma}).tracking
        cert = certified_bound(tr, 1.0)
        rows.append((f"gamma = {gamma:g}", f"d = {cert.d:.4g} (W/gamma = {1 / gamma:.4g} only "
                                           f"if no target passes through the robot)",
                     cert.status))
    for k in ks:
        tr = DEFAULT.replace(tracking={"k": k, "feedforward": "none"}).tracking
        cert = certified_bound(tr, 1.0)
        d = f"{cert.d:.4g}" if cert.d is not None else "none"
        rows.append((f"k = {k:g}", f"heading decay 1/k = {1 / k:.3g} s (exact ff); "
                                   f"no ff: certified d = {d}", cert.status))
    return rows


def formation_rows(alpha1s, sensing):
    rows = []
    cases = [({"alpha1": a}, {}) for a in alpha1s] + [({}, {"sensing_distance": s}) for s in sensing]
    for formation, potential in cases:
        p = DEFAULT.replace(formation={"n_robots": 20, **formation}, potential=potential)
        sec = formation_section(p)
        lim = closed_loop.step_limits(p, sec.data)["rk4_dt_limit"]
        label = (f"alpha1 = {p.formation.alpha1:g}" if formation
                 else f"s_d = {p.potential.sensing_distance:g}")
        rows.append((label, f"N = 20: min spacing {sec.data['min_spacing']:.4g}, median nearest "
                            f"{sec.data['median_nearest_spacing']:.4g}, RK4 dt limit "
                            f"{lim:.3g}" if lim else "", sec.data["status"]))
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a subset (used by the test suite)")
    args = ap.parse_args(argv)
    if args.quick:
        rows = tracking_rows([5.0], [5.0]) + formation_rows([0.5], [])
    else:
        rows = (tracking_rows([2.5, 5.0, 10.0], [2.0, 5.0, 10.0])
                + formation_rows([0.1, 0.5, 2.0], [1.0, 2.0, math.inf]))
    width = max(len(r[0]) for r in rows)
    for label, text, status in rows:
        print(f"{label.ljust(width)}  {text}  [{status}]")
    return rows


if __name__ == "__main__":
    main()

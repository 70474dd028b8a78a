"""Formation solver benchmark and the spacing-vs-N study (issue 4).

Prints, for the Fig. 5 set and an H-stable set, the equilibrium spacing against N with and
without the alpha1 pull and the sensing cut-off, the wall time of each solve, and the ratio of
each solve's time to the N = 20 solve of the same variant measured in the same run.

    .venv/bin/python benchmarks/bench_formation.py [--max-n 1000] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import sys

from cno_analysis.formation import scalability as S
from cno_analysis.params import DEFAULT, PotentialParams

SETS = {
    "fig5": DEFAULT.potential,
    "scalable": PotentialParams(c_a=1.0, l_a=1.0, c_r=3.0, l_r=0.5, sensing_distance=6.0),
    "short_range": PotentialParams(c_a=1.0, l_a=0.2, c_r=10.0, l_r=0.05, sensing_distance=2.0),
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--max-n", type=int, default=200)
    ap.add_argument("--sets", default="fig5,short_range")
    ap.add_argument("--variants", default="pull+cut,pull,cut,none")
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    ns = [n for n in S.DEFAULT_NS if n <= a.max_n]
    out = {}
    for name in a.sets.split(","):
        pot = SETS[name]
        h = S.h_stability(pot)
        print(f"# {name}: {h.verdict} ({h.reason}); with cut-off: {h.with_cutoff}", flush=True)
        for var in a.variants.split(","):
            pull = "pull" in var
            cut = "cut" in var
            base = {}

            def show(p, var=var, base=base):
                if p.n_robots == 20:
                    base["t"] = p.wall_time_s
                ratio = p.wall_time_s / base["t"] if "t" in base else float("nan")
                print(f"{name:11s} {var:9s} N={p.n_robots:5d} {p.status:13s} "
                      f"min={p.min_spacing:.5g} mean_nn={p.mean_nearest_spacing:.5g} "
                      f"median_nn={p.median_nearest_spacing:.5g} R={p.radius:.4g} "
                      f"res={p.residual:.2g}/{p.tolerance:.2g} t={p.wall_time_s:.2f}s "
                      f"(x{ratio:.3g} of N=20)", flush=True)

            c = S.spacing_curve(pot, DEFAULT.formation.alpha1, ns, pull=pull, cutoff=cut)
            for p in c.points:
                show(p)
            print(f"{name} {var}: log-log slope of median spacing vs N = {c.exponent}; "
                  f"first N below 0.1: {c.first_unsafe(0.1)}", flush=True)
            out[f"{name}/{var}"] = c.to_dict()
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Claim ``obstacle_avoidance``: the obstacle rule of (eq. 8, 9, 11) leads to collision-free
movement (Sec. 3.2; proofs/claims.md).

Evidence: simulated runs of the obstacle scenarios under several seeds (the angle of eq. 9 is
random), counting intrusions into obstacles, for the text's reading of eq. 8 ("direction") and
for eq. 8 as printed ("literal").
"""

from __future__ import annotations

from _scenarios import example, max_penetration, run_summary, simulator

from cno_analysis.prove import HOLDS_UNDER, REFUTED, ClaimVerdict, emit, unavailable

ID = "obstacle_avoidance"
STATEMENT = ("Sec. 3.2: when a robot meets an obstacle, the rule of eq. 8, 9 and 11 'leads to the "
             "collision-free movement'.")
SCENARIOS = ("obstacles", "fig6_tunnel")
#: Seeds per scenario: eq. 9 draws the turning angle at random, so one run proves little.
SEEDS = (0, 1, 2)


def main() -> ClaimVerdict:
    simulate, reason = simulator()
    if simulate is None:
        return unavailable(ID, STATEMENT, reason)
    runs, missing = [], []
    bases = {}
    for name in SCENARIOS:
        base = example(name)
        if base is None:
            missing.append(f"examples/{name}.toml")
        else:
            bases[name] = base

    def run(name, mode, seed):
        base = bases[name]
        p = base.replace(scenario={"seed": base.scenario.seed + seed},
                         obstacle_avoidance={"mode": mode})
        r = simulate(p)
        runs.append({"scenario": f"examples/{name}.toml", "mode": mode,
                     "seed": p.scenario.seed, "encounters": r.encounters,
                     "max_penetration": max_penetration(r.state[:, :, :2], p.obstacles),
                     **{k: v for k, v in run_summary(r).items()
                        if k in ("status", "obstacle_intrusions", "collisions",
                                 "min_distance", "n_robots", "duration")}})
        return runs[-1]

    if not missing:
        # The text's reading over every scenario and seed, stopping at the first intrusion (one
        # counterexample refutes); eq. 8 as printed once per scenario, for comparison.
        for name in SCENARIOS:
            if any(r["obstacle_intrusions"] > 0 for r in runs):
                break
            for seed in SEEDS:
                if run(name, "direction", seed)["obstacle_intrusions"] > 0:
                    break
        for name in SCENARIOS[:1]:
            run(name, "literal", 0)
    evidence = {"runs": runs, "missing": missing}
    if missing:
        return unavailable(ID, STATEMENT, f"scenario files not available: {', '.join(missing)}",
                           **evidence)
    if any(r["status"] != "ok" for r in runs):
        return unavailable(ID, STATEMENT, "a simulation did not complete", **evidence)
    text = [r for r in runs if r["mode"] == "direction"]
    literal = [r for r in runs if r["mode"] == "literal"]
    bad = [r for r in text if r["obstacle_intrusions"] > 0]
    met = sum(r["encounters"] for r in text)
    lit_bad = sum(r["obstacle_intrusions"] > 0 for r in literal)
    if bad:
        evidence["counterexample"] = {**bad[0], "rerun": f"cno-analysis simulate "
                                      f"{bad[0]['scenario']} (scenario.seed = {bad[0]['seed']})"}
        return ClaimVerdict(ID, STATEMENT, REFUTED, None, evidence,
                            summary=(f"{bad[0]['scenario']} seed {bad[0]['seed']}: "
                                     f"{bad[0]['obstacle_intrusions']} samples with a robot centre "
                                     f"inside an obstacle, up to {bad[0]['max_penetration']:.3g} "
                                     f"deep (text's reading of eq. 8); eq. 8 as printed: "
                                     f"{sum(r['obstacle_intrusions'] for r in literal)}"))
    if met == 0:
        return unavailable(ID, STATEMENT, "no robot met an obstacle in the simulated runs",
                           **evidence)
    cond = (f"observed, not proved: no intrusion in {len(text)} simulated runs "
            f"({', '.join(SCENARIOS)}; seeds {list(SEEDS)}; {met} encounters) with eq. 8 read as "
            f"turning the direction of travel (the text); eq. 8 as printed (rotating the absolute "
            f"position) intrudes in {lit_bad} of {len(literal)} runs")
    return ClaimVerdict(ID, STATEMENT, HOLDS_UNDER, cond, evidence,
                        summary=f"0 intrusions in {len(text)} runs (direction reading); "
                                f"printed eq. 8: {lit_bad}/{len(literal)} runs intrude")


if __name__ == "__main__":
    emit(main())

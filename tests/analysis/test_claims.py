"""The claims' tables: differences, intervals and verdicts on synthetic analysis results."""

import numpy as np
import pytest

from seex.analysis.claims import (
    claim_tables,
    claims,
    coverage_claim,
    judged,
    minimum_detectable_effect,
    ood_claim,
    uncertainty_claim,
    verdict,
    verdict_text,
)


@pytest.mark.parametrize(("low", "high", "claimed", "expected"), [
    (-2.0, -1.0, "<", "holds"), (1.0, 2.0, "<", "contradicted"), (-1.0, 1.0, "<", "inconclusive"),
    (1.0, 2.0, ">", "holds"), (-2.0, -1.0, ">", "contradicted"),
    (float("nan"), 1.0, "<", "inconclusive")])
def test_verdict(low, high, claimed, expected):
    assert verdict(low, high, 0.0, claimed) == expected


def test_minimum_detectable_effect_is_the_power_analysis_of_the_interval():
    # a 95 % interval of width 2 · 1.96 · SE with SE = 1: MDE = (1.96 + 0.84) · SE at 80 % power
    assert minimum_detectable_effect(-1.959964, 1.959964, 0.95) == pytest.approx(2.8016, abs=1e-3)
    assert minimum_detectable_effect(0.0, 1.0, 0.95, power=0.5) == pytest.approx(0.5)
    assert minimum_detectable_effect(0.0, 2.0) == pytest.approx(
        2 * minimum_detectable_effect(0.0, 1.0))  # in proportion to the width


def test_only_an_inconclusive_verdict_carries_an_mde():
    inconclusive = judged({"low": -0.1, "high": 0.3}, 0.0, "<", 0.95)
    assert inconclusive["verdict"] == "inconclusive"
    assert inconclusive["mde"] == pytest.approx(0.714 * 0.4, abs=1e-3)
    assert verdict_text(inconclusive) == "inconclusive (MDE 0.286)"
    holds = judged({"low": -0.3, "high": -0.1}, 0.0, "<", 0.95)
    assert "mde" not in holds and verdict_text(holds) == "holds"
    assert "mde" not in judged({"low": float("nan"), "high": 1.0}, 0.0, "<", 0.95)


def _coverage(agent, distractors, value):
    return {"analysis": "coverage", "agent": agent, "task": "toy_reach",
            "distractors": distractors, "run": {"knn_entropy": value}}


def test_coverage_claim_holds_when_distractors_cost_the_other_method_more():
    results = [_coverage("seex", "none", v) for v in (2.0, 2.1, 1.9)]
    results += [_coverage("seex", "driving", v) for v in (1.9, 2.0, 1.8)]  # change -0.1
    results += [_coverage("plan2explore", "none", v) for v in (2.0, 2.2, 1.8)]
    results += [_coverage("plan2explore", "driving", v) for v in (1.0, 1.1, 0.9)]  # change -1.0
    found = coverage_claim(results, reps=500)
    rows = {(r["agent"], r["distractors"]): r for r in found["rows"]}
    assert rows[("seex", "none")]["point"] == pytest.approx(2.0)
    assert rows[("plan2explore", "driving")]["n"] == 3
    assert [r["agent"] for r in found["rows"]][:2] == ["seex", "seex"]  # SeeX first
    changes = {r["agent"]: r for r in found["changes"]}
    assert changes["seex"]["point"] == pytest.approx(-0.1)
    assert changes["plan2explore"]["point"] == pytest.approx(-1.0)
    (relative,) = found["relative"]
    assert relative["agent"] == "plan2explore" and relative["point"] == pytest.approx(-0.9)
    assert relative["low"] <= relative["point"] <= relative["high"] < 0
    assert relative["verdict"] == "holds"


def test_coverage_claim_is_contradicted_the_other_way_round():
    results = [_coverage("seex", "none", v) for v in (2.0, 2.1, 1.9)]
    results += [_coverage("seex", "driving", v) for v in (1.0, 1.1, 0.9)]
    results += [_coverage("plan2explore", d, v) for d in ("none", "driving")
                for v in (2.0, 2.1, 1.9)]
    assert coverage_claim(results, reps=500)["relative"][0]["verdict"] == "contradicted"



def test_grid_coverage_is_compared_with_random_actions_when_files_have_it():
    from seex.analysis.claims import claim_tables

    def grid(agent, run, random):
        entry = _coverage(agent, "none", 1.0)
        entry["run"]["grid_coverage"], entry["baseline"] = run, {"grid_coverage": random,
                                                                 "knn_entropy": 2.0}
        return entry

    results = [grid("seex", 0.5 + d, 0.3 + d) for d in (0.0, 0.02, -0.02)]  # +0.2 each
    results += [grid("plan2explore", 0.1, 0.3 + d) for d in (0.0, 0.02, -0.02)]
    results.append(_coverage("seex", "none", 1.0))  # an older file, without the grid
    found = claims({"coverage": results}, reps=500)
    rows = {r["agent"]: r for r in found["grid_coverage"]["rows"]}
    assert rows["seex"]["n"] == 3 and rows["seex"]["point"] == pytest.approx(0.5)
    assert rows["seex"]["random"]["point"] == pytest.approx(0.3)
    assert rows["seex"]["above_random"]["point"] == pytest.approx(0.2)
    assert rows["seex"]["above_random"]["verdict"] == "holds"
    assert rows["plan2explore"]["above_random"]["verdict"] == "contradicted"
    assert found["coverage"]["rows"][0]["n"] == 4  # the kNN entropy of every file
    tables = claim_tables(found, 0.95)
    assert len(tables) == 2  # one distractor set: no table of changes
    headers, body, caption, _ = tables[1]
    assert headers[-2:] == ["random actions [95% CI]", "run − random [95% CI]"]
    assert body[0][:4] == ("toy_reach", "seex", "none", 3) and body[0][-1].endswith(": holds")
    assert "uniform random actions" in caption
    assert claims({"coverage": [_coverage("seex", "none", 1.0)]})["grid_coverage"] == {}

def _uncertainty(policy, seex_plus, seex_minus, p2e):
    actor = "random" if policy == "random" else "seex"
    return {"analysis": "uncertainty", "policy": policy, "results": [
        {"agent": "seex", "policy_agent": actor,
         "measures": {"U(s+)": {"mean": seex_plus}, "U(s-)": {"mean": seex_minus}}},
        {"agent": "plan2explore", "policy_agent": actor,
         "measures": {"U(z)": {"mean": p2e}}}]}


def test_uncertainty_claim_orders_per_seed_and_names_the_policy():
    files = [_uncertainty("random", 1.0 + i, 5.0 + i, 3.0 + i) for i in range(3)]
    files += [_uncertainty("runs/s0/snapshots/snapshot_10.pt", 4.0, 2.0, 3.0)]
    rows = {r["policy"]: r for r in uncertainty_claim(files, reps=500)["rows"]}
    random = rows["random"]
    assert random["n"] == 3 and random["means"]["U(z)"] == pytest.approx(4.0)
    assert random["U(s+) − U(z)"]["point"] == pytest.approx(-2.0)
    assert random["U(s+) − U(z)"]["verdict"] == "holds"
    assert random["U(z) − U(s-)"]["verdict"] == "holds"
    own = rows["seex policy"]
    assert own["n"] == 1 and own["U(s+) − U(z)"]["point"] == pytest.approx(1.0)
    assert own["U(s+) − U(z)"]["verdict"] == "contradicted"  # one seed: a point interval


def test_uncertainty_claim_needs_both_snapshots_of_a_seed():
    lone = {"analysis": "uncertainty", "policy": "random", "results": [
        {"agent": "seex", "measures": {"U(s+)": {"mean": 1.0}, "U(s-)": {"mean": 2.0}}}]}
    assert uncertainty_claim([lone])["rows"] == []


def _ood(agent, train, test):
    return {"analysis": "ood", "agent": agent, "task": "toy_reach",
            "train": {"distractors": "driving", "normalized_score": train},
            "test": {"distractors": "random", "normalized_score": test}}


def test_ood_claim_compares_each_method_s_change_with_seex():
    results = [_ood("seex", 0.5, 0.45 + d) for d in (0.0, 0.01, -0.01)]
    results += [_ood("dreamer", 0.5, 0.2 + d) for d in (0.0, 0.02, -0.02)]
    found = ood_claim(results, reps=500)
    changes = {r["agent"]: r for r in found["rows"]}
    assert changes["seex"]["point"] == pytest.approx(-0.05)
    assert changes["dreamer"]["values"] == pytest.approx([-0.3, -0.28, -0.32])
    (relative,) = found["relative"]
    assert relative["point"] == pytest.approx(-0.25) and relative["verdict"] == "holds"


def test_claims_skip_what_has_no_data():
    found = claims({"coverage": [], "uncertainty": [], "ood": [_ood("seex", 0.5, 0.4)]})
    assert found["coverage"] == {} and found["uncertainty"] == {}
    assert np.isclose(found["ood"]["rows"][0]["point"], -0.1)
    assert found["ood"]["relative"] == []


def test_claim_tables_keep_three_significant_digits_of_small_uncertainties():
    from seex.analysis.claims import claim_tables

    files = [_uncertainty("random", 0.00123 + i * 1e-5, 0.0051, 0.0032) for i in range(3)]
    (table,) = claim_tables({"uncertainty": uncertainty_claim(files, reps=200)}, 0.95)
    headers, rows, caption, _ = table
    assert headers[:5] == ["policy", "seeds", "U(s+)", "U(z)", "U(s-)"]
    assert rows[0][:5] == ("random", 3, "0.00124", "0.0032", "0.0051")
    assert rows[0][5].startswith("-0.00196 [") and rows[0][5].endswith(": holds")
    assert "U(s+) < U(z) < U(s-)" in caption


def test_an_inconclusive_coverage_claim_shows_its_mde_in_the_tables():
    results = [_coverage("seex", "none", v) for v in (2.0, 2.4, 1.6)]
    results += [_coverage("seex", "driving", v) for v in (1.9, 2.3, 1.5)]
    results += [_coverage("plan2explore", "none", v) for v in (2.0, 2.4, 1.6)]
    results += [_coverage("plan2explore", "driving", v) for v in (2.0, 2.2, 1.4)]
    found = claims({"coverage": results}, reps=500)
    relative = found["coverage"]["relative"][0]
    assert relative["verdict"] == "inconclusive"
    assert relative["mde"] == pytest.approx(
        minimum_detectable_effect(relative["low"], relative["high"], 0.95))
    cells = [c for _, rows, _, _ in claim_tables(found, 0.95) for row in rows for c in row]
    assert any(isinstance(c, str) and "inconclusive (MDE " in c for c in cells)

"""The paper's claims as tables with intervals, from the analyses a report gathers.

Each claim compares SeeX with the other methods on the same runs and states its statistic, a
95 % (``confidence``) percentile interval from a stratified bootstrap over the runs (each group
of runs resampled on its own, as :func:`seex.analysis.aggregate.stratified_bootstrap` does for
tasks) and a verdict by one rule: **holds** when the interval lies entirely on the side the
paper claims, **contradicted** when it lies entirely on the other side, **inconclusive** when
it contains the boundary (0 for a difference, 0.5 for a probability of improvement). An
inconclusive verdict carries its **minimum detectable effect** (``mde``,
:func:`minimum_detectable_effect`): the smallest true difference that as many runs, as spread
as these, would detect at the same confidence with 80 % power.

* :func:`coverage_claim` — exploration under distractors: per method and distractor set the
  mean coverage of pre-training (``seex analyze coverage``, kNN entropy of the visited states),
  the change from the first set to each other one, and the change of each method minus
  SeeX's. The paper: Plan2Explore's coverage falls with distractors more than SeeX's, so the
  difference (other − SeeX) is < 0. The same tables for the grid coverage (the share of a
  position grid visited) when the coverage files have it, each row with the random-action
  baseline's value beside it and the run's margin over it (paired per file; claimed > 0).
* :func:`uncertainty_claim` — Table 1: U(s+) < U(z) < U(s-), each difference over the analysed
  seeds (SeeX's and Plan2Explore's snapshots of one seed form a pair, in one file).
* :func:`ood_claim` — Fig. 6b: the change of the normalised score from the training to the
  test distractor set per method, and each method's change minus SeeX's (the paper: SeeX
  loses less, so other − SeeX < 0).

Fine-tuning (IQM, mean and the probability of improvement with their intervals) is the report's
own overall and improvement tables. This module is light (NumPy only).
"""

from __future__ import annotations

from collections import defaultdict
from statistics import NormalDist
from typing import Any

import numpy as np

from seex.analysis.aggregate import stratified_bootstrap
from seex.analysis.html_format import interval
from seex.analysis.runs import method_order

#: The coverage measure the claim is decided on (``seex analyze coverage``'s run numbers).
COVERAGE_MEASURE = "knn_entropy"
#: The second coverage measure, shown with the random-action baseline when files have it.
GRID_MEASURE = "grid_coverage"
UNITS = {COVERAGE_MEASURE: "nats", GRID_MEASURE: "share of the grid's cells"}
SEEX = "seex"
VERDICT_RULE = ("Verdict: holds when the interval lies on the claimed side of 0, contradicted "
                "when it lies on the other side, inconclusive when it contains 0, with its minimum "
                "detectable effect (MDE: the true difference that as many runs would detect "
                "with 80 % power at the same confidence, 0.715 × the 95 % interval's width). "
                "Fine-tuning: "
                "the IQM, mean and probability-of-improvement tables.")


def verdict(low: float, high: float, boundary: float, claimed: str) -> str:
    """``holds`` / ``contradicted`` / ``inconclusive`` for an interval against ``boundary``;
    ``claimed`` is the side the paper claims (``"<"`` or ``">"``)."""
    if not (np.isfinite(low) and np.isfinite(high)):
        return "inconclusive"
    below, above = high < boundary, low > boundary
    if claimed == "<":
        return "holds" if below else "contradicted" if above else "inconclusive"
    return "holds" if above else "contradicted" if below else "inconclusive"


#: The power at which :func:`minimum_detectable_effect` is quoted.
POWER = 0.8


def minimum_detectable_effect(low: float, high: float, confidence: float = 0.95,
                              power: float = POWER) -> float:
    """The minimum detectable effect of an interval ``[low, high]`` at ``confidence``:
    ``(z_{1-(1-c)/2} + z_power) · SE``, the standard error read off the interval as
    ``SE = (high - low) / (2 z_{1-(1-c)/2})`` (a normal approximation of the bootstrap's
    distribution). A true difference of this size gives an interval that excludes the boundary
    with probability ``power`` in a rerun of the same size: 0.715 × the interval's width at
    95 % and 80 %."""
    z = NormalDist().inv_cdf(1 - (1 - confidence) / 2)
    return (z + NormalDist().inv_cdf(power)) * (high - low) / (2 * z)


def judged(entry: dict[str, Any], boundary: float, claimed: str,
           confidence: float) -> dict[str, Any]:
    """``entry`` (an interval ``low``/``high``) with its :func:`verdict` and, when that is
    inconclusive and the interval finite, its ``mde``."""
    found = verdict(entry["low"], entry["high"], boundary, claimed)
    out = {**entry, "verdict": found}
    if found == "inconclusive" and np.isfinite(entry["low"]) and np.isfinite(entry["high"]):
        out["mde"] = minimum_detectable_effect(entry["low"], entry["high"], confidence)
    return out


def verdict_text(entry: dict[str, Any]) -> str:
    """A judged entry's verdict as a table shows it: ``inconclusive (MDE 0.0123)`` when it
    has an ``mde``."""
    if "mde" in entry:
        return f"{entry['verdict']} (MDE {_significant(entry['mde'])})"
    return entry["verdict"]


def _difference_interval(groups: list[list[float]], signs: list[float], reps: int,
                         confidence: float, seed: int) -> dict[str, float]:
    """``Σ sign_g · mean(group_g)`` with its stratified-bootstrap interval."""

    def statistic(parts):
        return sum(s * p.mean(axis=1) for s, p in zip(signs, parts, strict=True))

    if any(len(g) == 0 for g in groups):
        return {"point": float("nan"), "low": float("nan"), "high": float("nan"), "n": 0}
    point, low, high = stratified_bootstrap([np.asarray(g, np.float64) for g in groups],
                                            statistic, reps, confidence, seed)
    return {"point": point, "low": low, "high": high, "n": min(len(g) for g in groups)}


def _mean_interval(values: list[float], reps: int, confidence: float,
                   seed: int) -> dict[str, float]:
    return _difference_interval([values], [1.0], reps, confidence, seed)


def coverage_claim(results: list[dict[str, Any]], reps: int = 2000, confidence: float = 0.95,
                   seed: int = 0, measure: str = COVERAGE_MEASURE) -> dict[str, Any]:
    """Coverage per (task, agent, distractors), its change with distractors and the change
    relative to SeeX's (module docstring). Sets are ordered ``none`` first."""
    values: dict[tuple[str, str, str], list[float]] = defaultdict(list)
    pairs: dict[tuple[str, str, str], list[tuple[float, float]]] = defaultdict(list)
    for r in results:
        value, base = (_finite((r.get(side) or {}).get(measure)) for side in ("run", "baseline"))
        if value is not None:
            key = (r["task"], r["agent"], r.get("distractors", "?"))
            values[key].append(value)
            if base is not None:
                pairs[key].append((value, base))
    rows, changes, relative = [], [], []
    for task in sorted({k[0] for k in values}):
        agents = method_order({k[1] for k in values if k[0] == task})
        sets = sorted({k[2] for k in values if k[0] == task}, key=lambda d: (d != "none", d))
        for agent in agents:
            for d in sets:
                found, paired = values.get((task, agent, d), []), pairs.get((task, agent, d), [])
                margin = _mean_interval([v - b for v, b in paired], reps, confidence, seed)
                rows.append({"task": task, "agent": agent, "distractors": d,
                             "values": found, **_mean_interval(found, reps, confidence, seed),
                             "random": _mean_interval([b for _, b in paired], reps, confidence,
                                                      seed),
                             "above_random": judged(margin, 0.0, ">", confidence)})
        for d in sets[1:]:
            base = sets[0]
            for agent in agents:
                groups = [values.get((task, agent, d), []), values.get((task, agent, base), [])]
                changes.append({"task": task, "agent": agent, "from": base, "to": d,
                                **_difference_interval(groups, [1.0, -1.0], reps, confidence,
                                                       seed)})
            if SEEX not in agents:
                continue
            for agent in (a for a in agents if a != SEEX):
                groups = [values.get((task, agent, d), []), values.get((task, agent, base), []),
                          values.get((task, SEEX, d), []), values.get((task, SEEX, base), [])]
                entry = _difference_interval(groups, [1.0, -1.0, -1.0, 1.0], reps, confidence,
                                             seed)
                relative.append(judged({"task": task, "agent": agent, "from": base, "to": d,
                                        **entry}, 0.0, "<", confidence))
    return {"measure": measure, "rows": rows, "changes": changes, "relative": relative,
            "statistic": f"mean {measure} ({UNITS.get(measure, 'as measured')}) over runs; "
                         "change = mean(to) − mean(from); "
                         f"relative = (change of the method) − (change of SeeX); "
                         f"{confidence:.0%} stratified-bootstrap intervals over runs ({reps} "
                         "resamples); the paper claims relative < 0"}


def _finite(value: Any) -> float | None:
    return float(value) if value is not None and np.isfinite(value) else None


def _policy_label(file: dict[str, Any]) -> str:
    """Who collected the states of an uncertainty file: ``random``, ``own policies`` or
    ``<method> policy`` (a snapshot's policy for all)."""
    policy = file.get("policy")
    if policy in ("random", "agent"):
        return "random" if policy == "random" else "own policies"
    return f"{(file.get('results') or [{}])[0].get('policy_agent', '?')} policy"


def uncertainty_claim(results: list[dict[str, Any]], reps: int = 2000, confidence: float = 0.95,
                      seed: int = 0) -> dict[str, Any]:
    """Table 1's ordering U(s+) < U(z) < U(s-) per policy, over the analysed files (seeds)."""
    per_policy: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for f in results:
        found: dict[str, float] = {}
        for r in f.get("results", []):
            measures = r.get("measures", {})
            if r.get("agent") == SEEX:
                for name in ("U(s+)", "U(s-)"):
                    if name in measures:
                        found[name] = float(measures[name]["mean"])
            elif "U(z)" in measures and r.get("agent") == "plan2explore":
                found["U(z)"] = float(measures["U(z)"]["mean"])
        if len(found) == 3:  # a pair from one file: SeeX and Plan2Explore of one seed
            policy = _policy_label(f)
            for name, value in found.items():
                per_policy[policy][name].append(value)
    rows = []
    for policy, found in sorted(per_policy.items()):
        entry: dict[str, Any] = {"policy": policy, "n": len(found["U(s+)"]),
                                 "means": {k: float(np.mean(v)) for k, v in found.items()},
                                 "values": {k: list(v) for k, v in found.items()}}
        for left, right in (("U(s+)", "U(z)"), ("U(z)", "U(s-)"), ("U(s+)", "U(s-)")):
            diff = [a - b for a, b in zip(found[left], found[right], strict=True)]
            interval = _mean_interval(diff, reps, confidence, seed)
            entry[f"{left} − {right}"] = judged(interval, 0.0, "<", confidence)
        rows.append(entry)
    return {"rows": rows, "statistic": "mean over seeds of the per-seed difference of the "
                                       "measures' means over states; "
                                       f"{confidence:.0%} bootstrap intervals over seeds; "
                                       "the paper claims every difference < 0"}


def ood_claim(results: list[dict[str, Any]], reps: int = 2000, confidence: float = 0.95,
              seed: int = 0) -> dict[str, Any]:
    """The change of the normalised score under the test distractors, per method, and its
    difference from SeeX's (module docstring)."""
    change: dict[tuple, list[float]] = defaultdict(list)
    for r in results:
        key = (r["task"], r["train"]["distractors"], r["test"]["distractors"], r["agent"])
        change[key].append(float(r["test"]["normalized_score"] - r["train"]["normalized_score"]))
    rows, relative = [], []
    for setting in sorted({k[:3] for k in change}):
        agents = method_order({k[3] for k in change if k[:3] == setting})
        for agent in agents:
            rows.append({"task": setting[0], "train": setting[1], "test": setting[2],
                         "agent": agent, "values": change[(*setting, agent)],
                         **_mean_interval(change[(*setting, agent)], reps, confidence, seed)})
        if SEEX not in agents:
            continue
        for agent in (a for a in agents if a != SEEX):
            entry = _difference_interval([change[(*setting, agent)], change[(*setting, SEEX)]],
                                         [1.0, -1.0], reps, confidence, seed)
            relative.append(judged({"task": setting[0], "train": setting[1],
                                    "test": setting[2], "agent": agent, **entry}, 0.0, "<",
                                   confidence))
    return {"rows": rows, "relative": relative,
            "statistic": "change = normalised score under test − under train, mean over runs; "
                         "relative = change of the method − change of SeeX; "
                         f"{confidence:.0%} stratified-bootstrap intervals over runs; the paper "
                         "claims relative < 0"}


def claims(analyses: dict[str, list[dict[str, Any]]], reps: int = 2000,
           confidence: float = 0.95, seed: int = 0) -> dict[str, Any]:
    """Every claim the gathered analyses allow (an empty dict for a claim without data)."""
    coverage = analyses.get("coverage", [])
    grid = [r for r in coverage if (r.get("run") or {}).get(GRID_MEASURE) is not None]
    return {"coverage": coverage_claim(coverage, reps, confidence, seed) if coverage else {},
            "grid_coverage": coverage_claim(grid, reps, confidence, seed, GRID_MEASURE)
            if grid else {},
            "uncertainty": uncertainty_claim(analyses.get("uncertainty", []), reps, confidence,
                                             seed) if analyses.get("uncertainty") else {},
            "ood": ood_claim(analyses.get("ood", []), reps, confidence, seed)
            if analyses.get("ood") else {}}


def _significant(value: float) -> str:
    """Three significant digits (the uncertainties are small numbers of any scale)."""
    return f"{value:.3g}" if np.isfinite(value) else "n/a"


#: A table of the claims: headers, rows of text cells, caption, left-aligned leading columns.
Table = tuple[list[str], list[tuple], str, int]


def coverage_tables(coverage: dict[str, Any], level: str,
                    against_random: bool = False) -> list[Table]:
    """A coverage claim's tables: the mean per method and distractor set (with the random
    actions' and the margin over them when ``against_random``), and the changes."""
    measure = coverage["measure"]
    headers = ["task", "method", "distractors", "runs", f"{measure} [{level} CI]"]
    rows = [(r["task"], r["agent"], r["distractors"], r["n"], interval(r))
            for r in coverage["rows"]]
    caption = f"coverage of pre-training: mean over runs [{level} CI]"
    if against_random:
        headers += [f"random actions [{level} CI]", f"run − random [{level} CI]"]
        rows = [(*row, interval(r["random"]),
                 f"{interval(r['above_random'])}: {verdict_text(r['above_random'])}")
                for row, r in zip(rows, coverage["rows"], strict=True)]
        caption = (f"{measure} of pre-training ({UNITS[measure]} ever visited) and of as "
                   "many episodes of uniform random actions: mean over runs, run − random "
                   f"paired per run [{level} CI]; holds when the run covers more")
    changes = [(r["task"], r["agent"], f"{r['from']} → {r['to']}", interval(r))
               for r in coverage["changes"]]
    changes += [(r["task"], f"{r['agent']} − seex", f"{r['from']} → {r['to']}",
                 f"{interval(r)}: {verdict_text(r)}") for r in coverage["relative"]]
    tables: list[Table] = [(headers, rows, caption, 3)]
    if changes:  # only with several distractor sets
        tables.append((["task", "method", "distractors", f"change [{level} CI]"], changes,
                       "claim: distractors lower the coverage of other methods more than "
                       f"SeeX's (method − seex < 0). {coverage['statistic']}", 3))
    return tables


def claim_tables(found: dict[str, Any], confidence: float) -> list[Table]:
    """The claims as text tables (what the report shows in HTML and in ``tables.md``)."""
    level = f"{confidence:.0%}"
    tables: list[Table] = []
    if found.get("coverage"):
        tables += coverage_tables(found["coverage"], level)
    if found.get("grid_coverage"):
        tables += coverage_tables(found["grid_coverage"], level, against_random=True)
    uncertainty = found.get("uncertainty")
    if uncertainty:
        pairs = ("U(s+) − U(z)", "U(z) − U(s-)", "U(s+) − U(s-)")
        rows = [(r["policy"], r["n"], *(_significant(r["means"][k]) for k in (
                    "U(s+)", "U(z)", "U(s-)")),
                 *(f"{_significant(r[p]['point'])} [{_significant(r[p]['low'])}, "
                   f"{_significant(r[p]['high'])}]: {verdict_text(r[p])}" for p in pairs))
                for r in uncertainty["rows"]]
        tables.append((["policy", "seeds", "U(s+)", "U(z)", "U(s-)", *pairs], rows,
                       "claim (Table 1): U(s+) < U(z) < U(s-). " + uncertainty["statistic"], 1))
    ood = found.get("ood")
    if ood:
        rows = [(r["task"], r["agent"], f"{r['train']} → {r['test']}", r["n"], interval(r))
                for r in ood["rows"]]
        rows += [(r["task"], f"{r['agent']} − seex", f"{r['train']} → {r['test']}", r["n"],
                  f"{interval(r)}: {verdict_text(r)}") for r in ood["relative"]]
        tables.append((["task", "method", "distractors", "runs", f"change [{level} CI]"], rows,
                       "claim (Fig. 6b): SeeX loses less under unseen distractors "
                       f"(method − seex < 0). {ood['statistic']}", 3))
    return tables

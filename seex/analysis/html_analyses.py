"""The analyses' part of ``index.html``: mask IoU, uncertainty (Table 1), OOD (Fig. 6b) and
coverage tables, from the JSON files of ``seex analyze``."""

from __future__ import annotations

from collections import defaultdict
from html import escape
from pathlib import Path
from typing import Any

from seex.analysis.claims import VERDICT_RULE, claim_tables
from seex.analysis.html_format import image, number, paragraph, plus_minus, table

#: Row order of the uncertainty measures.
MEASURES = ("U(s+)", "U(s-)", "U(z)", "U(s+) refit", "U(z) refit", "KL(s+)", "KL(s-)", "KL(z)")


def separation_table(results: list[dict[str, Any]]) -> str:
    """One row per ``seex analyze separation`` file."""
    rows = [(r.get("agent", "?"), r.get("task", "?"), r.get("policy", "?"),
             r.get("episodes", "?"), number(r["mask_iou"]), number(r.get("soft_iou")),
             number(r.get("agent_area")), number(r.get("distractor_iou")),
             _short(r.get("snapshot", "")), _short(r["file"])) for r in results]
    return table(["agent", "task", "policy", "episodes", "mask IoU", "soft IoU",
                  "all-ones IoU", "IoU with distractor", "snapshot", "file"], rows,
                 "learned mask vs ground-truth agent mask, pooled over every frame of the "
                 "episodes; an all-ones mask scores the agent area; lower IoU with the "
                 "look-alike distractor is better", left={0, 1, 2, 8, 9})


def separation_strips(results: list[dict[str, Any]]) -> list[str]:
    """The reconstruction strip of each separation result that has one, captioned."""
    return [f"<figure>{image(r['strip_figure'], 'separation strip')}<figcaption>"
            f"{escape(r.get('agent', '?'))} on {escape(r.get('task', '?'))}: rows o, ô, ô⁺, ô⁻, "
            f"learned mask m, true agent mask (mask IoU {number(r['mask_iou'])}; "
            f"{escape(_short(r['file']))})</figcaption></figure>"
            for r in results if r.get("strip_figure")]


def uncertainty_table(results: list[dict[str, Any]]) -> str:
    """Table 1's layout: rows (policy, method, measure), columns domains."""
    cells: dict[tuple, dict[str, list[str]]] = defaultdict(lambda: defaultdict(list))
    domains = sorted({r["domain"] for f in results for r in f["results"]})
    for f in results:
        for r in f["results"]:
            for name, m in r["measures"].items():
                cells[(_policy(f, r), r["agent"], name)][r["domain"]].append(
                    plus_minus(m["mean"], m["std"]))
    order = {m: i for i, m in enumerate(MEASURES)}
    keys = sorted(cells, key=lambda k: (k[0] != "random", k[0], not k[1].startswith("seex"),
                                        k[1], order.get(k[2], 99), k[2]))
    rows = [(policy, agent, name, *["; ".join(cells[(policy, agent, name)].get(d, ["—"]))
                                   for d in domains]) for policy, agent, name in keys]
    note = paragraph("U(s+) / U(z): the snapshot's intrinsic ensemble (reward before "
                     "normalisation). U(s-): an ensemble of the same architecture fitted in the "
                     "analysis on s-_t → next exo embedding; 'refit' rows apply that fitting to "
                     "the endogenous branch (a control). KL: the branch's KL(posterior ‖ prior) "
                     "in nats. Several snapshots of a domain are separated by ';'.", "small")
    files = ", ".join(_short(f["file"]) for f in results)
    return table(["policy", "method", "measure", *domains], rows,
                 f"uncertainty on collected states: mean ± std over states (files: {files})",
                 left=3) + note


def ood_table(rows: list[dict[str, Any]]) -> str:
    """Fig. 6b's layout, aggregated per method and domain."""
    body = [(r["agent"], r["domain"], ", ".join(r["tasks"]), r["n"],
             f"{number(r['train_mean'])} ({r['train']})",
             f"{plus_minus(r['test_mean'], r['test_stderr'])} ({r['test']})",
             number(r["drop"], 2), number(r["difference"])) for r in rows]
    return table(["method", "domain", "tasks", "runs", "train distractors", "test distractors",
                  "drop (relative)", "difference"], body,
                 "normalised score under the training and the test distractor set: mean over "
                 "the analysed snapshots (test: ± s.e. over them, over episodes for one); "
                 "drop = (test − train) / train as in the paper's Fig. 6b", left=3)


def coverage_table(results: list[dict[str, Any]]) -> str:
    """Run vs random actions, one row per ``seex analyze coverage`` file."""
    rows = []
    for r in results:
        run, base = r["run"], r.get("baseline") or {}
        rows.append((r["agent"], r["task"], r.get("frames") or "?", r["episodes_replayed"],
                     run["states"], "yes" if r["verified"] else "NO",
                     f"{number(run['histogram_entropy'])} / {number(base.get('histogram_entropy'))}"
                     f" (max {number(r['histogram_entropy_max'])})",
                     f"{number(run.get('joint_entropy'))} / {number(base.get('joint_entropy'))}",
                     f"{number(run['knn_entropy'])} / {number(base.get('knn_entropy'))}",
                     f"{number(run.get('grid_coverage'))} / "
                     f"{number(base.get('grid_coverage'))}", _short(r["run_dir"])))
    return table(["agent", "task", "PT frames", "episodes", "states", "replay verified",
                  "histogram entropy run / random", "joint entropy run / random",
                  "kNN entropy run / random", "grid coverage run / random", "run"], rows,
                 "state-space coverage of pre-training (entropies in nats; grid coverage: the "
                 "share of a fixed position grid's cells ever visited, n/a for files that "
                 "predate it or domains without a grid; higher = more of the proprioceptive "
                 "state space visited) against as many uniform-random-action episodes",
                 left={0, 1, 10})


def analyses_section(summary: dict[str, Any]) -> str:
    """Every analysis table that has results, or a line saying how to make them."""
    found = summary["analyses"]
    parts = ["<h2>Analyses</h2>"]
    if found["separation"]:
        parts += ["<h3>Separation: mask IoU</h3>", separation_table(found["separation"]),
                  *separation_strips(found["separation"])]
    if found["uncertainty"]:
        parts += ["<h3>Uncertainty (Table 1)</h3>", uncertainty_table(found["uncertainty"])]
    if found["ood_table"]:
        parts += ["<h3>OOD distractors (Fig. 6b)</h3>", ood_table(found["ood_table"])]
    if found["coverage"]:
        parts += ["<h3>State-space coverage</h3>", coverage_table(found["coverage"])]
    if found["unreadable"]:
        parts.append(table(["file", "reason"], [(u["file"], u["reason"])
                                                for u in found["unreadable"]],
                           "JSON files that could not be read", left=2))
    if len(parts) == 1:
        parts.append(paragraph("No analysis results found. `seex analyze separation | "
                               "uncertainty | ood | coverage ... out=FILE.json` below the runs' "
                               "folder adds them here.", "small"))
    return "".join(parts)


def _policy(file: dict[str, Any], result: dict[str, Any]) -> str:
    """Who collected the states: ``random``, ``own`` or ``<method> (<snapshot>)``."""
    policy = file["policy"]
    if policy in ("random", "agent"):
        return "random" if policy == "random" else "own exploration policy"
    return f"{result.get('policy_agent', '?')} ({_short(policy, 3)})"


def _short(path: str, keep: int = 4) -> str:
    parts = Path(path).parts
    return str(Path(*parts[-keep:])) if len(parts) > keep else path


def claims_section(summary: dict[str, Any]) -> str:
    """The paper's claims that the analyses allow testing, each a table with its intervals and
    verdicts (:mod:`seex.analysis.claims`); empty without data."""
    tables = claim_tables(summary.get("claims") or {}, summary["confidence"])
    if not tables:
        return ""
    return ("<h2>The paper's claims</h2>" + paragraph(VERDICT_RULE, "small")
            + "".join(table(headers, rows, caption, left=left)
                      for headers, rows, caption, left in tables))

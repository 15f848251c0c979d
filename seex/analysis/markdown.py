"""The report's numbers as Markdown tables (``tables.md``), for documents that quote them.

The same numbers as ``index.html`` (fine-tuning per domain, the probability of improvement of
SeeX over the other methods, the claims of :mod:`seex.analysis.claims`, the separation scores),
so a page such as ``docs/results.md`` can copy the tables and a test can check that they are
still what ``seex report`` writes.
"""

from __future__ import annotations

from typing import Any

from seex.analysis.claims import VERDICT_RULE, claim_tables, judged, verdict_text
from seex.analysis.html_format import interval, number


def markdown_table(headers: list[str], rows: list[tuple], caption: str) -> str:
    """A GitHub Markdown table with its caption in italics above it (``|`` escaped)."""

    def cells(values) -> str:
        return "| " + " | ".join(str(v).replace("|", "\\|") for v in values) + " |"

    lines = [f"*{caption}*", "", cells(headers), "|" + "---|" * len(headers)]
    return "\n".join([*lines, *(cells(r) for r in rows)])


def _setting(method: str) -> str:
    """What follows the agent in a method label (``seex · distractors=none`` → ``distractors
    =none``)."""
    return method.split(" · ", 1)[1] if " · " in method else ""


def finetune_tables(summary: dict[str, Any]) -> list[str]:
    """Per domain: IQM and mean with their intervals, and P(SeeX > method) in each setting."""
    level = f"{summary['confidence']:.0%}"
    out = []
    for domain, stats in summary["domains"].items():
        rows = [(m, stats[m]["n"], interval(stats[m]["iqm"]), interval(stats[m]["mean_ci"]))
                for m in summary["methods"] if m in stats]
        out.append(markdown_table(
            ["method", "runs", f"IQM [{level} CI]", f"mean [{level} CI]"], rows,
            f"{domain}: {summary['score']} after fine-tuning, over runs, {level} "
            "stratified-bootstrap intervals"))
        pairs = [p for p in summary["improvement"].get(domain, [])
                 if p["x"].split(" · ")[0] == "seex" and p["y"].split(" · ")[0] != "seex"
                 and _setting(p["x"]) == _setting(p["y"])]
        if pairs:
            rows = [(p["x"], p["y"], f"{interval(p)}: "
                     f"{verdict_text(judged(p, 0.5, '>', summary['confidence']))}")
                    for p in pairs]
            out.append(markdown_table(["X", "Y", f"P(X > Y) [{level} CI]"], rows,
                                      f"{domain}: probability of improvement of SeeX over each "
                                      "method with the same settings; the paper claims "
                                      "P(X > Y) > 0.5 (holds when the interval lies above 0.5)"))
    return out


def separation_rows(summary: dict[str, Any]) -> str | None:
    """One row per separation analysis, in file order."""
    found = summary["analyses"].get("separation") or []
    if not found:
        return None
    rows = [(r.get("agent", "?"), r.get("task", "?"), r.get("distractors", "?"),
             number(r["mask_iou"]), number(r.get("agent_area")),
             number(r.get("distractor_iou")), number(r.get("mask_area")),
             number(r.get("action_nats"), 2), r["file"].rsplit("/", 1)[-1])
            for r in found]
    return markdown_table(["agent", "task", "distractors", "mask IoU", "all-ones IoU",
                           "IoU look-alike", "mask area", "action nats", "file"], rows,
                          "the learned mask against the true agent mask (seex analyze "
                          "separation)")


def tables_markdown(summary: dict[str, Any]) -> str:
    """Every table of this module, separated by blank lines."""
    parts = finetune_tables(summary)
    claims = claim_tables(summary.get("claims") or {}, summary["confidence"])
    if claims:
        parts.append(f"*{VERDICT_RULE}*")
        parts += [markdown_table(headers, rows, caption) for headers, rows, caption, _ in claims]
    separation = separation_rows(summary)
    if separation:
        parts.append(separation)
    return "\n\n".join(parts) + "\n"

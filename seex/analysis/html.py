"""The report's ``index.html``: one self-contained page (inline CSS, relative image links).

Every table's caption says which statistic it shows; every number comes from ``summary.json``
(:mod:`seex.analysis.report`), whose entries list the run directories behind them.
"""

from __future__ import annotations

from html import escape
from typing import Any

from seex.analysis.html_analyses import analyses_section, claims_section
from seex.analysis.html_format import image, interval, number, paragraph, plus_minus, table

STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 24px auto;
       max-width: 1180px; color: #1d1d1f; line-height: 1.45; padding: 0 16px; }
h1 { font-size: 26px; margin-bottom: 4px; } h2 { margin-top: 36px; border-bottom: 2px solid #ddd; }
h3 { margin-top: 24px; } .meta { color: #555; font-size: 14px; }
table { border-collapse: collapse; margin: 8px 0 18px; font-size: 14px; }
th, td { border: 1px solid #ccc; padding: 4px 9px; text-align: right; }
th { background: #f2f2f5; } td.l, th.l { text-align: left; }
caption { caption-side: top; text-align: left; font-size: 13px; color: #444; padding: 4px 0; }
img { max-width: 100%; border: 1px solid #e3e3e3; margin: 6px 0 14px; display: block; }
.warn { background: #fff4e5; border: 1px solid #f0a020; padding: 8px 14px; border-radius: 4px; }
.ok { background: #eef8ee; border: 1px solid #6a6; padding: 8px 14px; border-radius: 4px; }
code { background: #f4f4f4; padding: 1px 4px; border-radius: 3px; font-size: 13px; }
.grid { display: grid; grid-template-columns: 1fr 1fr; gap: 0 14px; }
details { margin: 8px 0 16px; } .small { font-size: 12px; color: #555; }
"""


# --------------------------------------------------------------------------- sections
def header(summary: dict[str, Any]) -> str:
    """Title, provenance and the definitions of the statistics."""
    counts = summary["counts"]
    level = f"{summary['confidence']:.0%}"
    return "".join([
        "<h1>seex report</h1>",
        paragraph(f"Generated {summary['generated']} by `seex report` from "
                  f"runs={summary['runs_glob']} — {counts['runs']} finished runs, "
                  f"{counts['methods']} methods, {counts['tasks']} tasks, "
                  f"{counts['analyses']} analysis files. Every number is in summary.json with "
                  "the run directories it came from.", "meta"),
        paragraph(f"Per-run score: {summary['score']} = mean return of the run's final "
                  "evaluation (the actor's mean action) / the task's expert score. Mean ± s.e.: "
                  "over runs (seeds), standard error std(ddof=1)/√n. Domain mean ± s.e.: mean "
                  "over tasks of the task means, s.e. √(Σ s.e.²)/T. IQM: interquartile mean of "
                  f"all runs of all tasks pooled, with {level} percentile intervals from "
                  f"{summary['reps']} stratified bootstrap resamples (runs resampled within each "
                  "task). P(X > Y): probability of improvement (Mann–Whitney per task, averaged "
                  "over the tasks both methods have), same bootstrap.", "small")])


def problems(summary: dict[str, Any]) -> str:
    """Unfinished runs and unusable result files, or a line saying there are none."""
    pending, skipped = summary["not_done"], summary["skipped"]
    if not pending and not skipped:
        return "<h2>Runs not in the tables</h2>" + paragraph(
            f"None: every run directory below {summary['root']} is finished.", "ok")
    parts = ["<h2>Runs not in the tables</h2><div class=\"warn\">"]
    if pending:
        parts.append(table(["state", "kind", "run directory", "detail"],
                           [(p["state"], p["kind"], p["run_dir"], p["detail"]) for p in pending],
                           f"{len(pending)} run directories below {summary['root']} are not "
                           "finished (state as in `seex sweep status`)", left=4))
    if skipped:
        parts.append(table(["result file", "reason"],
                           [(s["path"], s["reason"]) for s in skipped],
                           f"{len(skipped)} result files could not be used", left=2))
    return "".join(parts) + "</div>"


def domain_section(summary: dict[str, Any], domain: str) -> str:
    """One domain: its summary table, per-task table, improvement table and figures."""
    level = f"{summary['confidence']:.0%}"
    stats = summary["domains"][domain]
    methods = [m for m in summary["methods"] if m in stats]
    rows = [(m, plus_minus(stats[m]["mean"], stats[m]["stderr"]), interval(stats[m]["iqm"]),
             interval(stats[m]["mean_ci"]), stats[m]["n"], len(stats[m]["tasks"]))
            for m in methods]
    parts = [f"<h2>Domain: {escape(domain)}</h2>",
             table(["method", "mean ± s.e.", f"IQM [{level} CI]", f"mean [{level} CI]", "runs",
                    "tasks"], rows,
                   f"{summary['score']} over the domain's tasks: mean over tasks ± s.e.; IQM and "
                   f"pooled mean of all runs with {level} stratified-bootstrap CIs")]
    tasks = summary["domain_tasks"][domain]
    task_rows = [(t, *[_task_cell(summary["tasks"][t].get(m)) for m in methods]) for t in tasks]
    parts.append(table(["task", *methods], task_rows,
                       f"{summary['score']} per task: mean ± s.e. over runs (n = runs)"))
    parts.append(improvement_matrix(summary, domain, methods))
    parts.extend(_figures_of(summary, domain))
    return "".join(parts)


def _task_cell(entry: dict[str, Any] | None) -> str:
    if entry is None:
        return "—"
    return f"{plus_minus(entry['mean'], entry['stderr'])} (n={entry['n']})"


def improvement_matrix(summary: dict[str, Any], domain: str, methods: list[str]) -> str:
    """P(row > column) with its interval, for every pair of methods."""
    pairs = {(p["x"], p["y"]): p for p in summary["improvement"].get(domain, [])}
    if not pairs:
        return ""
    rows = [(x, *[("—" if x == y else interval(pairs[(x, y)]) if (x, y) in pairs else "n/a")
                  for y in methods]) for x in methods]
    level = f"{summary['confidence']:.0%}"
    return table(["P(row > column)", *methods], rows,
                 f"probability of improvement of the row's method over the column's, "
                 f"[{level} stratified-bootstrap CI], over shared tasks")


def _figures_of(summary: dict[str, Any], domain: str) -> list[str]:
    parts = []
    for section in ("bars", "curves", "behaviour", "iqm", "improvement"):
        for entry in summary["figures"].get(section, []):
            if entry["file"].endswith(f"_{domain}.png"):
                parts.append(image(entry["file"], entry["title"]))
    return parts


def pretrain_section(summary: dict[str, Any]) -> str:
    """Score vs pre-training frames (Fig. 4b), when runs differ in them."""
    entries = summary["figures"].get("pretrain", [])
    if not entries:
        return ""
    return "<h2>Pre-training frames</h2>" + "".join(image(e["file"], e["title"])
                                                    for e in entries)


def paper_section(summary: dict[str, Any]) -> str:
    """The paper's walker numbers, for comparison, when walker tasks were run."""
    tasks = summary["domain_tasks"].get("walker")
    if not tasks:
        return ""
    paper = summary["paper"]["walker (Fig. 6a)"]
    rows = [(agent, *[number(values.get(t), 2) for t in tasks]) for agent, values in paper.items()]
    return "<h2>The paper's numbers</h2>" + table(["method (paper)", *tasks], rows,
                 "for comparison: the paper's normalised returns (Fig. 6a: 2M pre-training "
                 "frames, Kinetics Driving-car videos, GPU scale) — other videos and scales "
                 "give other numbers")


def strips_section(summary: dict[str, Any]) -> str:
    """The latest reconstruction strip of every SeeX run."""
    strips = summary["strips"]
    if not strips:
        return ""
    parts = ["<h2>Reconstructions (SeeX)</h2>",
             paragraph("Rows: observation o, reconstruction ô (mixed), endogenous ô⁺, exogenous "
                       "ô⁻, mask m (white = endogenous); the latest strip in each run's media/ "
                       "(else its pre-training run's).", "small")]
    missing = [s["run_dir"] for s in strips if s["figure"] is None]
    parts.append('<div class="grid">' + "".join(
        image(s["figure"], f"{s['method']} {s['task']}") for s in strips if s["figure"])
        + "</div>")
    if missing:
        parts.append(paragraph(f"{len(missing)} SeeX runs have no media/*.png, nor has their "
                               f"pre-training run: {', '.join(missing)}", "small"))
    return "".join(parts)


def runs_section(summary: dict[str, Any]) -> str:
    """Every run in the tables, in a collapsible list."""
    rows = [(r["method"], r["task"], r["seed"], number(r["score"]), r["pretrain_frames"],
             r["finetune_frames"], r["run_dir"]) for r in summary["runs"]]
    body = table(["method", "task", "seed", summary["score"], "PT frames", "FT frames",
                  "run directory"], rows, f"every run in the tables with its own "
                  f"{summary['score']} (its final evaluation; not aggregated)", left=2)
    return (f"<h2>Runs</h2><details><summary>{len(rows)} runs</summary>{body}</details>")


def render_html(summary: dict[str, Any]) -> str:
    """The whole page."""
    sections = [header(summary), problems(summary)]
    sections += [domain_section(summary, d) for d in summary["domain_tasks"]]
    sections += [overall_section(summary), pretrain_section(summary), paper_section(summary),
                 strips_section(summary), claims_section(summary), analyses_section(summary),
                 runs_section(summary)]
    return ("<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<title>seex report</title>"
            f"<style>{STYLE}</style></head><body>{''.join(sections)}</body></html>\n")


def overall_section(summary: dict[str, Any]) -> str:
    """IQM and mean over every task, when the runs span several domains."""
    stats = summary["overall"]
    if not stats:
        return ""
    level = f"{summary['confidence']:.0%}"
    rows = [(m, interval(stats[m]["iqm"]), interval(stats[m]["mean_ci"]), stats[m]["n"],
             len(stats[m]["tasks"])) for m in summary["methods"] if m in stats]
    return "<h2>All domains</h2>" + table(
        ["method", f"IQM [{level} CI]", f"mean [{level} CI]", "runs", "tasks"], rows,
        f"{summary['score']} over every task of every domain, {level} stratified-bootstrap CIs")

"""``seex report``: from fine-tuning run directories to the paper's tables and figures.

Numbers (all in ``summary.json``, each with the run directories it came from):

* ``tasks``: per task and method, mean ± standard error over runs (seeds) of the per-run score
  (URLB's statistic; :mod:`seex.analysis.runs` says what a run's score is);
* ``domains``: per domain and method, the mean over tasks of the task means ± its standard error
  (:func:`~seex.analysis.aggregate.domain_mean_stderr`), and the IQM and the mean of all the
  domain's runs with stratified-bootstrap confidence intervals (rliable's protocol);
* ``overall``: the same IQM and mean over every task when there are several domains;
* ``improvement``: per domain, the probability of improvement ``P(X > Y)`` of every method over
  every other, with its interval, over the tasks both have;
* ``curves``: per task and method, the score at each fine-tuning evaluation frame, mean and
  std over the runs that reached that frame;
* ``pretrain``: when runs differ in pre-training frames, the final score against them (Fig. 4b);
* ``behaviour``: per domain, the exploring actor's behaviour metrics over pre-training frames,
  mean and std over each method's pre-training runs (:mod:`seex.analysis.exploration`);
* ``analyses``: the JSON files of ``seex analyze separation | uncertainty | ood | coverage``
  found by the ``analyses`` glob, plus the OOD results aggregated per method (Fig. 6b);
* ``claims``: the paper's claims the analyses allow testing (coverage under distractors,
  Table 1's ordering, the OOD drop), SeeX against the others with intervals and a verdict
  (:mod:`seex.analysis.claims`);
* ``not_done`` and ``skipped``: unfinished run directories (failed, stopped, running, missing)
  and result files that could not be used, with the reason.

Figures are PNG files under ``figures/`` and ``strips/``; ``index.html`` shows them all with
relative links, so the folder can be copied and browsed anywhere. ``tables.md`` holds the main
tables in Markdown (:mod:`seex.analysis.markdown`).
"""

from __future__ import annotations

import glob
import json
import shutil
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from seex.analysis import aggregate
from seex.analysis.claims import claims
from seex.analysis.exploration import METRICS, behaviour_table
from seex.analysis.runs import RunRecord, glob_root, load_runs, method_order, not_done
from seex.errors import SeexError
from seex.jsonio import write_json

ANALYSIS_KINDS = ("separation", "uncertainty", "ood", "coverage")
#: Paper numbers for comparison (docs/architecture.md#the-papers-results; Fig. 6a: walker,
#: 2M PT frames, Driving-car).
PAPER_WALKER = {"seex": {"walker_stand": 0.99, "walker_walk": 0.91, "walker_run": 0.49,
                         "walker_flip": 0.78},
                "plan2explore": {"walker_stand": 0.97, "walker_walk": 0.77, "walker_run": 0.29,
                                 "walker_flip": 0.56}}


# ---------------------------------------------------------------------------- grouping
def task_order(tasks: list[str]) -> list[str]:
    """Tasks in the registry's order (URLB's: stand, walk, run, flip, ...)."""
    from seex.envs import TASKS

    known = list(TASKS)
    return sorted(tasks, key=lambda t: (known.index(t) if t in known else len(known), t))


def domain_order(domains) -> list[str]:
    """Domains in the paper's order (walker, quadruped, jaco), then others."""
    known = ["walker", "quadruped", "jaco"]
    return sorted(domains, key=lambda d: (known.index(d) if d in known else len(known), d))


def by(runs: list[RunRecord], *keys: str) -> dict[tuple, list[RunRecord]]:
    """Runs grouped by attributes, in sorted key order."""
    groups: dict[tuple, list[RunRecord]] = defaultdict(list)
    for run in runs:
        groups[tuple(getattr(run, k) for k in keys)].append(run)
    return dict(sorted(groups.items()))


def scores_by_task(runs: list[RunRecord]) -> dict[str, list[float]]:
    """``{task: [scores]}`` of one method's runs."""
    out: dict[str, list[float]] = defaultdict(list)
    for run in runs:
        out[run.task].append(run.score)
    return dict(sorted(out.items()))


def _finite(value: float) -> float | None:
    return None if value is None or not np.isfinite(value) else float(value)


def _interval(point: float, low: float, high: float) -> dict[str, float]:
    return {"point": point, "low": low, "high": high}


# ------------------------------------------------------------------------------ tables
def task_table(runs: list[RunRecord]) -> dict[str, dict[str, dict[str, Any]]]:
    """``{task: {method: {mean, stderr, n, seeds, runs}}}``."""
    table: dict[str, dict[str, dict[str, Any]]] = defaultdict(dict)
    for (task, method), group in by(runs, "task", "method").items():
        mean, se = aggregate.mean_stderr([r.score for r in group])
        table[task][method] = {"mean": mean, "stderr": _finite(se), "n": len(group),
                               "seeds": sorted(r.seed for r in group),
                               "runs": [r.run_dir for r in group]}
    return dict(table)


def pooled_stats(runs: list[RunRecord], cfg) -> dict[str, Any]:
    """Mean over tasks ± s.e., and IQM and mean of the runs with bootstrap intervals."""
    scores = scores_by_task(runs)
    mean, se = aggregate.domain_mean_stderr(scores)
    options = {"reps": cfg.reps, "confidence": cfg.confidence, "seed": cfg.seed}
    return {"mean": mean, "stderr": _finite(se), "tasks": sorted(scores), "n": len(runs),
            "iqm": _interval(*aggregate.iqm_interval(scores, **options)),
            "mean_ci": _interval(*aggregate.mean_interval(scores, **options)),
            "runs": [r.run_dir for r in runs]}


def domain_table(runs: list[RunRecord], cfg) -> dict[str, dict[str, dict[str, Any]]]:
    """``{domain: {method: pooled_stats}}``."""
    table: dict[str, dict[str, dict[str, Any]]] = defaultdict(dict)
    for (domain, method), group in by(runs, "domain", "method").items():
        table[domain][method] = pooled_stats(group, cfg)
    return dict(table)


def overall_table(runs: list[RunRecord], cfg) -> dict[str, dict[str, Any]]:
    """``{method: pooled_stats}`` over every task, when the runs span several domains."""
    if len({r.domain for r in runs}) < 2:
        return {}
    return {method: pooled_stats(group, cfg) for (method,), group in by(runs, "method").items()}


def improvement_table(runs: list[RunRecord], cfg) -> dict[str, list[dict[str, Any]]]:
    """``{domain: [{x, y, point, low, high, tasks, runs}]}`` for every ordered method pair."""
    table: dict[str, list[dict[str, Any]]] = {}
    for (domain,), group in by(runs, "domain").items():
        methods = {m: g for (m,), g in by(group, "method").items()}
        rows = []
        for x in method_order(methods):
            for y in method_order(methods):
                if x == y:
                    continue
                rows.append(_improvement(x, methods[x], y, methods[y], cfg))
        table[domain] = [row for row in rows if row is not None]
    return table


def _improvement(x: str, x_runs: list[RunRecord], y: str, y_runs: list[RunRecord],
                 cfg) -> dict[str, Any] | None:
    xs, ys = scores_by_task(x_runs), scores_by_task(y_runs)
    tasks = sorted(set(xs) & set(ys))
    if not tasks:
        return None
    point, low, high = aggregate.improvement_interval(xs, ys, cfg.reps, cfg.confidence, cfg.seed)
    used = [r.run_dir for r in x_runs + y_runs if r.task in tasks]
    return {"x": x, "y": y, "point": point, "low": low, "high": high, "tasks": tasks,
            "runs": used}


def curve_table(runs: list[RunRecord]) -> dict[str, dict[str, dict[str, list]]]:
    """``{task: {method: {frames, mean, std, n, runs}}}`` from the runs' evaluations."""
    table: dict[str, dict[str, dict[str, list]]] = defaultdict(dict)
    for (task, method), group in by(runs, "task", "method").items():
        points: dict[int, list[float]] = defaultdict(list)
        for run in group:
            for frame, score in run.curve:
                points[frame].append(score)
        if points:
            table[task][method] = {**aggregate.frame_curve(points),
                                   "runs": [r.run_dir for r in group]}
    return dict(table)


def pretrain_table(runs: list[RunRecord]) -> dict[str, dict[str, dict[str, list]]]:
    """``{task: {method without its PT frames: {frames, mean, stderr, n, runs}}}``, only when
    the runs differ in pre-training frames."""
    frames = {r.result.get("pretrain_frames") for r in runs}
    if len(frames) < 2 or None in frames:
        return {}
    table: dict[str, dict[str, dict[str, list]]] = defaultdict(dict)
    for run in runs:
        label = " · ".join(p for p in run.method.split(" · ")
                           if not p.startswith("pretrain_frames="))
        entry = table[run.task].setdefault(label, {"by_frame": defaultdict(list), "runs": []})
        entry["by_frame"][int(run.result["pretrain_frames"])].append(run.score)
        entry["runs"].append(run.run_dir)
    for methods in table.values():
        for label, entry in methods.items():
            by_frame = entry.pop("by_frame")
            stats = [aggregate.mean_stderr(by_frame[f]) for f in sorted(by_frame)]
            methods[label] = {"frames": sorted(by_frame), "mean": [m for m, _ in stats],
                              "stderr": [_finite(s) for _, s in stats],
                              "n": [len(by_frame[f]) for f in sorted(by_frame)],
                              "runs": entry["runs"]}
    return dict(table)


# ---------------------------------------------------------------------------- analyses
def classify(data: Any) -> str | None:
    """Which analysis wrote a JSON file (``None``: not an analysis result)."""
    if not isinstance(data, dict):
        return None
    if data.get("analysis") in ANALYSIS_KINDS:
        return data["analysis"]
    if "mask_iou" in data and "snapshot" in data:
        return "separation"
    return None


def gather_analyses(pattern: str, root: Path, out: Path) -> dict[str, list[dict[str, Any]]]:
    """Analysis results found by ``pattern`` (``auto``: ``<root>/**/*.json``; ``none``: skip).

    Returns:
        ``{kind: [result with its "file"]}`` for each kind, and ``unreadable``.
    """
    found: dict[str, list[dict[str, Any]]] = {kind: [] for kind in (*ANALYSIS_KINDS,
                                                                     "unreadable")}
    if pattern == "none":
        return found
    pattern = str(root / "**" / "*.json") if pattern == "auto" else pattern
    for name in sorted(glob.glob(pattern, recursive=True)):
        path = Path(name)
        if out.resolve() in path.resolve().parents or path.name == "result.json":
            continue  # the report's own files; results are read (and reported) as runs
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError) as error:
            found["unreadable"].append({"file": str(path), "reason": str(error)})
            continue
        kind = classify(data)
        if kind is not None:
            found[kind].append({"file": str(path), **data})
    for index, entry in enumerate(found["separation"]):
        entry.setdefault("agent", snapshot_agent(entry.get("snapshot", "")))
        entry["strip_figure"] = copy_strip(entry, out, index)
    return found


def copy_strip(entry: dict[str, Any], out: Path, index: int) -> str | None:
    """Copy a separation result's strip (``strip``: a PNG path, relative to the JSON file or
    absolute) to ``strips/separation_<index>.png`` of the report; its relative path, or
    ``None`` when the result has none or it is missing."""
    if not entry.get("strip"):
        return None
    source = Path(entry["strip"])
    if not source.is_absolute():
        source = Path(entry["file"]).parent / source
    if not source.is_file():
        return None
    target = out / "strips" / f"separation_{index}.png"
    target.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(source, target)
    return f"strips/{target.name}"


def snapshot_agent(snapshot: str) -> str:
    """The agent of a snapshot, from its run's ``config.yaml`` (``?`` if unknown)."""
    config = Path(snapshot).parent.parent / "config.yaml"
    if not config.is_file():
        return "?"
    from omegaconf import OmegaConf

    return str(OmegaConf.select(OmegaConf.load(config), "agent.name", default="?"))


def ood_table(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """OOD results aggregated per (agent, domain, train set, test set), Fig. 6b's layout: the
    mean normalised score under each set over the files (runs × tasks), the test set's standard
    error (over files; over episodes when there is one file), and the relative drop of the
    means."""
    groups: dict[tuple, list[dict[str, Any]]] = defaultdict(list)
    for r in results:
        groups[(r["agent"], r["domain"], r["train"]["distractors"],
                r["test"]["distractors"])].append(r)
    rows = []
    for (agent, domain, train, test), group in sorted(
            groups.items(), key=lambda item: (not item[0][0].startswith("seex"), item[0])):
        train_mean, _ = aggregate.mean_stderr([g["train"]["normalized_score"] for g in group])
        test_mean, test_se = aggregate.mean_stderr([g["test"]["normalized_score"] for g in group])
        if len(group) == 1:  # one run: the standard error over its episodes
            test_se = group[0]["test"].get("normalized_stderr")
        drop = (test_mean - train_mean) / train_mean if train_mean else None
        rows.append({"agent": agent, "domain": domain, "train": train, "test": test,
                     "n": len(group), "train_mean": train_mean, "test_mean": test_mean,
                     "test_stderr": _finite(test_se), "drop": drop,
                     "difference": test_mean - train_mean,
                     "tasks": sorted({g["task"] for g in group}),
                     "files": [g["file"] for g in group]})
    return rows


# ------------------------------------------------------------------------------ strips
def strip_source(run: RunRecord) -> Path | None:
    """The latest reconstruction strip of a run: its ``media/``, else its pre-training run's."""
    places = [Path(run.run_dir) / "media"]
    snapshot = run.result.get("snapshot")
    if snapshot:
        places.append(Path(snapshot).parent.parent / "media")
    for place in places:
        pngs = sorted(place.glob("*.png")) if place.is_dir() else []
        if pngs:
            return pngs[-1]
    return None


def draw_strips(runs: list[RunRecord], out: Path) -> list[dict[str, str]]:
    """A labelled figure and a raw copy of the latest strip of every SeeX run."""
    from seex.analysis.figures import strip_figure

    strips = []
    for number, run in enumerate(r for r in runs if r.agent == "seex"):
        source = strip_source(run)
        if source is None:
            strips.append({"run_dir": run.run_dir, "source": None, "figure": None,
                           "method": run.method, "task": run.task, "seed": run.seed})
            continue
        name = f"{number:03d}-{run.task}-s{run.seed}.png"
        raw = out / "strips" / "raw" / name
        raw.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(source, raw)
        title = f"{run.method} · {run.task} · seed {run.seed} · {source.parent.parent.name}/" \
                f"media/{source.name}"
        strip_figure(source, title, out / "strips" / name)
        strips.append({"run_dir": run.run_dir, "source": str(source), "method": run.method,
                       "task": run.task, "seed": run.seed,
                       "figure": f"strips/{name}", "raw": f"strips/raw/{name}"})
    return strips


# ----------------------------------------------------------------------------- figures
def draw_figures(summary: dict[str, Any], out: Path) -> dict[str, list[dict[str, str]]]:
    """Every figure of the report; returns ``{section: [{"file", "title"}]}``."""
    from seex.analysis import figures

    colors = figures.method_colors(summary["methods"])
    drawn: dict[str, list[dict[str, str]]] = defaultdict(list)
    for domain, tasks in summary["domain_tasks"].items():
        stats = {t: {m: (v["mean"], _nan(v["stderr"])) for m, v in summary["tasks"][t].items()}
                 for t in tasks}
        stats["domain mean"] = {m: (v["mean"], _nan(v["stderr"]))
                                for m, v in summary["domains"][domain].items()}
        title = f"{domain}: final {summary['score']}, mean ± s.e. over seeds"
        path = figures.bar_chart(title, [*tasks, "domain mean"], summary["methods"], stats,
                                 colors, out / "figures" / f"bars_{domain}.png")
        drawn["bars"].append({"file": _relative(path, out), "title": title})
        _curves(summary, domain, tasks, colors, out, drawn)
        _behaviour(summary, domain, colors, out, drawn)
        _intervals(summary, domain, colors, out, drawn)
    _pretrain(summary, colors, out, drawn)
    return dict(drawn)


def _curves(summary, domain, tasks, colors, out, drawn) -> None:
    from seex.analysis.figures import panel_curves

    if not any(summary["curves"].get(t) for t in tasks):
        return
    title = (f"{domain}: {summary['score']} during fine-tuning, mean over seeds "
             "(shaded: ±1 std)")
    path = panel_curves(title, tasks, summary["methods"], summary["curves"], colors,
                        out / "figures" / f"curves_{domain}.png")
    drawn["curves"].append({"file": _relative(path, out), "title": title})


def _behaviour(summary, domain, colors, out, drawn) -> None:
    from seex.analysis.figures import panel_curves

    table = summary["behaviour"].get(domain)
    if not table:
        return
    curves = {METRICS[metric]: table[metric] for metric in METRICS if metric in table}
    title = (f"{domain}: the exploring actor during pre-training, means over logging windows, "
             "mean over seeds (shaded: ±1 std)")
    path = panel_curves(title, list(curves), summary["methods"], curves, colors,
                        out / "figures" / f"behaviour_{domain}.png",
                        xlabel="pre-training frames (thousands)", ylabel="window mean",
                        share_y=False)
    drawn["behaviour"].append({"file": _relative(path, out), "title": title})


def _intervals(summary, domain, colors, out, drawn) -> None:
    from seex.analysis.figures import interval_chart

    level = f"{summary['confidence']:.0%}"
    stats = summary["domains"][domain]
    rows = [(m, v["iqm"]["point"], v["iqm"]["low"], v["iqm"]["high"]) for m, v in stats.items()]
    title = f"{domain}: IQM of {summary['score']} ({level} stratified-bootstrap CI)"
    path = interval_chart(title, f"IQM of {summary['score']}", _ordered(rows, summary), colors,
                          out / "figures" / f"iqm_{domain}.png")
    drawn["iqm"].append({"file": _relative(path, out), "title": title})
    pairs = summary["improvement"].get(domain, [])
    if pairs:
        rows = [(f"{p['x']} > {p['y']}", p["point"], p["low"], p["high"]) for p in pairs]
        title = f"{domain}: probability of improvement P(X > Y) ({level} CI)"
        path = interval_chart(title, "P(X > Y) over runs, averaged over shared tasks", rows,
                              colors, out / "figures" / f"improvement_{domain}.png",
                              reference=0.5)
        drawn["improvement"].append({"file": _relative(path, out), "title": title})


def _pretrain(summary, colors, out, drawn) -> None:
    from seex.analysis.figures import method_colors, panel_curves

    table = summary["pretrain"]
    if not table:
        return
    labels = method_order({m for methods in table.values() for m in methods})
    colors = method_colors(labels)
    title = f"final {summary['score']} vs pre-training frames, mean ± s.e. over seeds"
    path = panel_curves(title, sorted(table), labels, table, colors,
                        out / "figures" / "pretrain_frames.png",
                        xlabel="pre-training frames (thousands, log)", spread="stderr",
                        log_x=True, reference=0.9)
    drawn["pretrain"].append({"file": _relative(path, out), "title": title})


def _ordered(rows: list[tuple], summary: dict[str, Any]) -> list[tuple]:
    order = {m: i for i, m in enumerate(summary["methods"])}
    return sorted(rows, key=lambda r: order.get(r[0], len(order)))


def _nan(value: float | None) -> float:
    return float("nan") if value is None else value


def _relative(path: Path, out: Path) -> str:
    return path.relative_to(out).as_posix()


# ------------------------------------------------------------------------------ summary
def build_summary(runs: list[RunRecord], cfg) -> dict[str, Any]:
    """Every number of the report (see the module docstring), without figures."""
    domain_tasks: dict[str, list[str]] = defaultdict(list)
    for run in runs:
        if run.task not in domain_tasks[run.domain]:
            domain_tasks[run.domain].append(run.task)
    return {
        "score": cfg.score, "confidence": cfg.confidence, "reps": cfg.reps,
        "methods": method_order({r.method for r in runs}),
        "domain_tasks": {d: task_order(domain_tasks[d]) for d in domain_order(domain_tasks)},
        "runs": [{"run_dir": r.run_dir, "method": r.method, "agent": r.agent, "task": r.task,
                  "domain": r.domain, "seed": r.seed, "score": r.score,
                  "pretrain_frames": r.result.get("pretrain_frames"),
                  "finetune_frames": r.result.get("finetune_frames"),
                  "distractors": r.result.get("distractors")} for r in runs],
        "tasks": task_table(runs), "domains": domain_table(runs, cfg),
        "overall": overall_table(runs, cfg), "improvement": improvement_table(runs, cfg),
        "curves": curve_table(runs), "pretrain": pretrain_table(runs),
        "behaviour": behaviour_table(runs),
    }


def clean(value: Any) -> Any:
    """``value`` with every non-finite float replaced by ``None`` (valid JSON)."""
    if isinstance(value, dict):
        return {k: clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [clean(v) for v in value]
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def prepare_out(out: Path) -> None:
    """Create the output folder; refuse a non-empty folder that is not a seex report, and
    clear the figures of a previous report."""
    if out.exists() and not out.is_dir():
        raise SeexError(f"out={out} is a file; give a folder")
    if out.is_dir() and any(out.iterdir()) and not (out / "summary.json").is_file():
        raise SeexError(f"out={out} is a non-empty folder that holds no seex report "
                        "(no summary.json); give a new or empty folder")
    for sub in ("figures", "strips"):
        shutil.rmtree(out / sub, ignore_errors=True)
    out.mkdir(parents=True, exist_ok=True)


def write_report(cfg) -> dict[str, Any]:
    """Gather, compute, draw and write ``index.html`` and ``summary.json`` (module docstring).

    Raises:
        SeexError: when nothing matches (no result, no unfinished run) or ``out`` is unusable.
    """
    from seex.analysis.html import render_html
    from seex.analysis.markdown import tables_markdown

    out = Path(cfg.out)
    runs, skipped = load_runs(cfg.runs, cfg.score, cfg.method_keys)
    root = glob_root(cfg.runs)
    pending = not_done(root)
    if not runs and not skipped and not pending:
        raise SeexError(f"runs={cfg.runs!r} matches no result.json and {root} holds no run "
                        "directory; give the glob of your fine-tuning results, e.g. "
                        "runs=\"runs/**/result.json\"")
    prepare_out(out)
    summary = {"generated": time.strftime("%Y-%m-%d %H:%M:%S"), "runs_glob": cfg.runs,
               "root": str(root), **build_summary(runs, cfg), "not_done": pending,
               "skipped": skipped}
    analyses = gather_analyses(cfg.analyses, root, out)
    summary["analyses"] = {**analyses, "ood_table": ood_table(analyses["ood"])}
    summary["claims"] = claims(analyses, cfg.reps, cfg.confidence, cfg.seed)
    summary["figures"] = draw_figures(summary, out) if runs else {}
    summary["strips"] = draw_strips(runs, out)
    summary["paper"] = {"walker (Fig. 6a)": PAPER_WALKER}
    summary["counts"] = {"runs": len(runs), "methods": len(summary["methods"]),
                         "tasks": len(summary["tasks"]), "not_done": len(pending),
                         "skipped": len(skipped),
                         "analyses": sum(len(analyses[k]) for k in ANALYSIS_KINDS)}
    summary = clean(summary)
    write_json(out / "summary.json", summary, allow_nan=False)
    (out / "index.html").write_text(render_html(summary), encoding="utf-8")
    (out / "tables.md").write_text(tables_markdown(summary), encoding="utf-8")
    return summary

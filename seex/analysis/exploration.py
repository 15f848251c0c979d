"""How the exploring actor behaves during pre-training, from the pre-training runs' metrics.

Each fine-tuning run names its snapshot; the snapshot's run directory is the pre-training run,
whose ``metrics.jsonl`` holds one line per logging window (:mod:`seex.run.loop`). For each
domain and method, the :data:`METRICS` of its distinct pre-training runs are averaged over
runs at each logged frame (mean and std over runs, as the learning curves). A metric no run
logged (runs that predate it, or a method without it, e.g. Dreamer's random actions have no
actor) is left out; a domain without any has no curves. Light: NumPy only.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

from seex.analysis.aggregate import frame_curve
from seex.analysis.runs import RunRecord
from seex.jsonio import read_jsonl

#: The behaviour metrics of pre-training, each with the title of its panel.
METRICS = {
    "pretrain/action/saturated": "collected actions: share with |a| > 0.99",
    "pretrain/action/mean_abs": "collected actions: mean |a|",
    "pretrain/actor/saturated": "actor in imagination: P(|a| > 0.99)",
    "pretrain/actor/std": "actor: σ of its Normal",
    "pretrain/actor/mean_abs": "actor: |μ| of its Normal",
    "pretrain/actor/action_entropy": "actor: action entropy, 20 bins (nats / dim; max 3.00)",
    "pretrain/intrinsic/norm_magnitude": "intrinsic reward: its norm's running mean |r|",
}


def pretrain_dir(run: RunRecord) -> Path | None:
    """The pre-training run directory of a fine-tuning run (its snapshot's), if it kept its
    ``metrics.jsonl``; a relative snapshot path is read from the working directory."""
    snapshot = run.result.get("snapshot")
    if not snapshot:
        return None
    run_dir = Path(snapshot).parent.parent
    return run_dir if (run_dir / "metrics.jsonl").is_file() else None


def behaviour_table(runs: list[RunRecord]) -> dict[str, dict[str, dict[str, dict[str, Any]]]]:
    """``{domain: {metric: {method: {frames, mean, std, n, runs}}}}`` (module docstring)."""
    sources: dict[tuple[str, str], set[Path]] = defaultdict(set)
    for run in runs:
        run_dir = pretrain_dir(run)
        if run_dir is not None:
            sources[(run.domain, run.method)].add(run_dir)
    table: dict[str, dict[str, dict[str, dict[str, Any]]]] = defaultdict(dict)
    for (domain, method), dirs in sorted(sources.items()):
        points: dict[str, dict[int, list[float]]] = {m: defaultdict(list) for m in METRICS}
        for run_dir in sorted(dirs):
            for line in read_jsonl(run_dir / "metrics.jsonl"):
                for metric, found in points.items():
                    if line.get(metric) is not None:
                        found[int(line["frame"])].append(float(line[metric]))
        for metric, found in points.items():
            if found:
                table[domain].setdefault(metric, {})[method] = {
                    **frame_curve(found), "runs": [str(d) for d in sorted(dirs)]}
    return dict(table)

"""Gathering fine-tuning results for the report: one :class:`RunRecord` per ``result.json``.

A run's **score** is read from its ``result.json`` (``normalized_score``: the mean return of the
final evaluation divided by the task's expert score) or, for keys the result does not hold
(e.g. ``normalized_top30``), from the last line of its ``eval.jsonl``. Its **learning curve** is
that key over every line of ``eval.jsonl``.

A run's **method** is its agent, plus the value of every ``method_keys`` option, plus each of
:data:`SPLIT_KEYS` whose value differs between the gathered runs (so runs pre-trained for
different budgets, on different distractors or in different ablations are never averaged
together), e.g. ``seex · pretrain_frames=100000``.

Nothing is dropped silently: result files that cannot be used are returned as ``skipped`` with
the reason, and :func:`not_done` lists every run directory below the glob's folder that is not
finished (failed with its error line, stopped, running, or missing from a sweep's grid).
"""

from __future__ import annotations

import glob
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from seex.jsonio import read_jsonl

#: Settings that split a method when they vary among the runs (result.json or config.yaml).
SPLIT_KEYS = ("ablation_name", "preset", "distractors", "pretrain_frames")


def method_order(methods) -> list[str]:
    """SeeX first (every method whose name starts with it), then alphabetical."""
    return sorted(set(methods), key=lambda m: (not m.startswith("seex"), m))


@dataclass
class RunRecord:
    """One finished fine-tuning run.

    Attributes:
        run_dir: its directory.
        agent: ``result["agent"]``.
        task: the fine-tuning task.
        domain: the task's domain.
        seed: the run's seed.
        score: the per-run score (see the module docstring).
        result: the whole ``result.json``.
        config: the run's ``config.yaml`` as a dict (empty if unreadable).
        curve: ``[(fine-tuning frame, score)]`` from ``eval.jsonl``.
        method: the method label (set by :func:`label_methods`).
    """

    run_dir: str
    agent: str
    task: str
    domain: str
    seed: int
    score: float
    result: dict[str, Any]
    config: dict[str, Any]
    curve: list[tuple[int, float]]
    method: str = ""

    def setting(self, key: str) -> Any:
        """A setting from ``result.json``, else from ``config.yaml`` (dotted keys allowed)."""
        if key in self.result:
            return self.result[key]
        if key == "preset":
            key = "preset_name"
        value: Any = self.config
        for part in key.split("."):
            if not isinstance(value, dict) or part not in value:
                return None
            value = value[part]
        return value


def glob_root(pattern: str) -> Path:
    """The folder a glob pattern searches below: its path up to the first wildcard (for a
    pattern without one, the file's folder)."""
    parts = Path(pattern).parts
    fixed = []
    for part in parts:
        if any(c in part for c in "*?["):
            return Path(*fixed) if fixed else Path(".")
        fixed.append(part)
    return Path(pattern).parent


def load_run(path: Path, score_key: str) -> RunRecord:
    """Read one ``result.json`` and its run directory.

    Raises:
        ValueError: with the reason when the run cannot be used.
    """
    from seex.envs import domain_of

    result = json.loads(path.read_text())
    missing = [k for k in ("agent", "task", "seed") if k not in result]
    if missing:
        raise ValueError(f"result.json lacks {', '.join(missing)}")
    run_dir = path.parent
    evals = read_jsonl(run_dir / "eval.jsonl")
    score = result.get(score_key, evals[-1].get(score_key) if evals else None)
    if score is None:
        raise ValueError(f"neither result.json nor eval.jsonl has {score_key!r}")
    curve = [(int(e["frame"]), float(e[score_key])) for e in evals if score_key in e]
    return RunRecord(run_dir=str(run_dir), agent=str(result["agent"]), task=result["task"],
                     domain=domain_of(result["task"]), seed=int(result["seed"]),
                     score=float(score), result=result, config=_config(run_dir), curve=curve)


def _config(run_dir: Path) -> dict[str, Any]:
    path = run_dir / "config.yaml"
    if not path.is_file():
        return {}
    from omegaconf import OmegaConf

    try:
        return OmegaConf.to_container(OmegaConf.load(path), resolve=False)
    except Exception:  # a damaged config only loses the config-based labels
        return {}


def load_runs(pattern: str, score_key: str,
              method_keys: list[str] | tuple[str, ...] = ()) -> tuple[list[RunRecord],
                                                                      list[dict[str, str]]]:
    """Every ``result.json`` matching ``pattern`` (recursive ``**``), labelled by method.

    Returns:
        ``(runs, skipped)``; ``skipped`` holds ``{"path", "reason"}`` for unusable files.
    """
    runs, skipped = [], []
    for name in sorted(glob.glob(pattern, recursive=True)):
        path = Path(name)
        try:
            runs.append(load_run(path, score_key))
        except Exception as error:  # any unreadable file is reported, never fatal
            skipped.append({"path": str(path), "reason": f"{type(error).__name__}: {error}"})
    label_methods(runs, method_keys)
    return runs, skipped


def label_methods(runs: list[RunRecord], method_keys: list[str] | tuple[str, ...] = ()) -> None:
    """Set each run's ``method`` (see the module docstring)."""
    varying = [k for k in SPLIT_KEYS if len({_text(r.setting(k)) for r in runs}) > 1]
    keys = list(method_keys) + [k for k in varying if k not in method_keys]
    for run in runs:
        parts = [run.agent] + [f"{k}={_text(run.setting(k))}" for k in keys]
        run.method = " · ".join(parts)


def _text(value: Any) -> str:
    return "none" if value is None else str(value)


def not_done(root: Path) -> list[dict[str, str]]:
    """Every run directory below ``root`` that is not finished, with its state and detail.

    States are those of ``seex sweep status``: ``failed`` (with the last line of its
    ``error.txt``), ``stopped``, ``running``, and ``missing`` (expected by a sweep's grid).
    """
    from seex.run.grid import status

    if not root.is_dir():
        return []
    rows = []
    for run_dir, state, detail in status(root):
        if state != "done":
            rows.append({"run_dir": run_dir, "state": state, "detail": detail,
                         "kind": _kind(Path(run_dir))})
    return rows


def _kind(run_dir: Path) -> str:
    config = _config(run_dir)
    if not config:
        return "unknown"
    return "finetune" if "snapshot" in config else "pretrain"

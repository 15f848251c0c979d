"""The analysis commands: ``seex analyze separation | uncertainty | ood | coverage`` and
``seex report``.

Each command is a dataclass of ``key=value`` options (parsed strictly by
:func:`seex.options.parse`: an unknown key or a wrong type is one error line) and a function
that runs it and returns a JSON-ready dict; :func:`analyze` dispatches ``seex analyze <name>``
through :data:`ANALYSES`. This module stays light: torch, environments and matplotlib are
imported inside the functions.
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from seex.errors import SeexError
from seex.jsonio import write_json
from seex.options import help_text, opt, parse, wants_help


@dataclass
class SeparationConfig:
    """``seex analyze separation``: learned mask vs the ground-truth agent mask, the nats per
    step the actions save the endogenous prior (``action_nats``), and which branch draws what
    (``err_<image>_<region>``)."""

    snapshot: str = opt("???", "a SeeX snapshot (.pt)")
    task: str = opt("", "task (empty: the snapshot's)")
    distractors: str = opt("", "distractors (empty: the snapshot's)")
    episodes: int = opt(2, "fresh episodes to roll the world model over")
    policy: str = opt("agent", "who acts in those episodes: agent | random")
    seed: int = opt(2000, "seed of the episodes")
    device: str = opt("auto", "torch device")
    out: str = opt("", "write the scores as JSON here (empty: print only)")
    strip: str = opt("", "also write the reconstruction strip of one more fresh episode here "
                         "(PNG; rows o, ô, ô+, ô-, m, true agent mask)")


@dataclass
class UncertaintyConfig:
    """``seex analyze uncertainty``: Table 1 — U(s+), U(s-) (SeeX) and U(z) (Plan2Explore) on
    collected states, mean ± std over states, per snapshot."""

    snapshots: list[str] = opt([], "snapshots (.pt) to compare, e.g. [seex.pt,p2e.pt]")
    policy: str = opt("random", "who collects the states: random | agent (each snapshot's own "
                                "exploration policy) | a snapshot path (its policy, for all)")
    states: int = opt(1000, "transitions evaluated per snapshot")
    fit_states: int = opt(1000, "other transitions the refitted heads (U(s-), refits) train on")
    fit_updates: int = opt(1000, "Adam steps of each refitted ensemble")
    task: str = opt("", "task (empty: each snapshot's)")
    distractors: str = opt("driving", "distractors of the collected episodes (empty: each "
                                      "snapshot's)")
    seed: int = opt(4000, "seed of the collected episodes")
    device: str = opt("auto", "torch device")
    out: str = opt("", "write the result as JSON here (empty: print only)")


@dataclass
class OODConfig:
    """``seex analyze ood``: normalised return under the training and a test distractor set and
    the drop (Fig. 6b)."""

    snapshot: str = opt("???", "a snapshot (.pt), normally the end of a fine-tuning run")
    task: str = opt("", "task (empty: the snapshot's)")
    train: str = opt("", "training distractors (empty: the snapshot's)")
    test: str = opt("random", "test distractors: none | driving | random | a folder of videos")
    episodes: int = opt(10, "evaluation episodes per distractor set (the paper: 50)")
    top_k: int = opt(0, "if > 0, also report the mean of the best k episodes (labelled)")
    seed: int = opt(3000, "seed of the evaluation episodes (the same for both sets)")
    device: str = opt("auto", "torch device")
    out: str = opt("", "write the result as JSON here (empty: print only)")


@dataclass
class CoverageConfig:
    """``seex analyze coverage``: how much of the proprioceptive state space a pre-training run
    visited (histogram and kNN entropies; on a position grid: the share visited, the visit
    counts' entropy, the share of steps at a wall, the share of episodes reaching the far
    corner's quarter) and how saturated its actions are, against random actions and, with
    ``control=``, against its null control's."""

    run_dir: str = opt("???", "a pre-training run directory (with replay/ and config.yaml)")
    control: str = opt("", "the null control's run directory (the same run with "
                           "agent.intrinsic.scale=0), measured beside it (empty: none)")
    episodes: int = opt(50, "replay episodes to replay, evenly spaced (0: all)")
    skip_seed: bool = opt(True, "leave out episodes collected entirely in the random seed "
                                "frames")
    baseline: bool = opt(True, "also measure as many episodes of uniform random actions")
    bins: int = opt(20, "histogram bins per state dimension")
    k: int = opt(12, "neighbours of the kNN entropy")
    max_states: int = opt(10000, "states subsampled for the kNN entropy (it is quadratic)")
    seed: int = opt(0, "seed of the subsampling and of the baseline episodes")
    out: str = opt("", "write the result as JSON here (empty: print only)")


@dataclass
class ReportConfig:
    """``seex report``: tables (mean ± s.e., IQM with 95% stratified-bootstrap CIs, probability
    of improvement), learning curves, bar charts, reconstruction strips and the analyses, as
    PNG files + index.html + summary.json."""

    runs: str = opt("runs/**/result.json", "glob of fine-tuning result.json files")
    out: str = opt("report", "output folder (index.html, summary.json, figures/)")
    analyses: str = opt("auto", "glob of analysis JSON files (auto: **/*.json below the runs "
                                "glob's folder; none: skip)")
    score: str = opt("normalized_score", "the per-run score: normalized_score | "
                                         "normalized_top<k> (from eval.jsonl's last line)")
    method_keys: list[str] = opt([], "config keys that also name a method, e.g. "
                                     "[agent.intrinsic.heads]")
    reps: int = opt(2000, "bootstrap resamples")
    confidence: float = opt(0.95, "confidence of the intervals")
    seed: int = opt(0, "seed of the bootstrap")


# ------------------------------------------------------------------------------ helpers
def load_snapshot(path: str, task: str, distractors: str, seed: int, device: str):
    """Build a snapshot's agent and an environment for it (empty task / distractors: the
    snapshot's).

    Returns:
        ``(agent, env, source config, task, distractors)``.
    """
    from seex.run.snapshot import open_snapshot

    snapshot = open_snapshot(path)
    source = snapshot.config
    task, distractors = task or source.task, distractors or source.distractors
    env = snapshot.env(task, distractors, seed)
    return snapshot.agent(env, device), env, source, task, distractors


def _save(path: str, result: dict[str, Any]) -> None:
    """Write ``result`` as JSON at ``path`` (nothing for an empty path)."""
    if path:
        write_json(path, result)


def _note(text: str) -> None:
    print(f"seex analyze: {text}", file=sys.stderr, flush=True)


def _positive(**values: int) -> None:
    for name, value in values.items():
        if value <= 0:
            raise SeexError(f"{name}={value} must be > 0")


# -------------------------------------------------------------------------- uncertainty
def uncertainty(cfg: UncertaintyConfig) -> dict[str, Any]:
    """Run ``seex analyze uncertainty`` (see :mod:`seex.analysis.uncertainty`)."""
    from seex.analysis import uncertainty as module

    if not cfg.snapshots:
        raise SeexError("snapshots=[...] is empty; give one or more snapshot paths, e.g. "
                        "snapshots=[runs/a/snapshots/snapshot_1000000.pt]")
    _positive(states=cfg.states, fit_states=cfg.fit_states, fit_updates=cfg.fit_updates)
    results = []
    for path in cfg.snapshots:
        agent, env, source, task, distractors = load_snapshot(
            path, cfg.task, cfg.distractors, cfg.seed, cfg.device)
        actor, policy_agent = _actor(cfg.policy, agent, env, task, distractors, cfg)
        _note(f"{path}: {source.agent.name} on {task} ({distractors}), policy {cfg.policy}")
        found = module.snapshot_uncertainty(agent, env, cfg.states, cfg.seed, actor,
                                            cfg.fit_states, cfg.fit_updates,
                                            progress=lambda text, p=path: _note(f"{p}: {text}"))
        results.append({"snapshot": path, "agent": source.agent.name, "task": task,
                        "domain": _domain(task), "distractors": distractors,
                        "policy_agent": policy_agent,
                        "pretrain_frame": int(source.frame), **found})
    result = {"analysis": "uncertainty", "policy": cfg.policy, "seed": cfg.seed,
              "exo_measure": "heads fitted in the analysis on s-_t -> next exo embedding "
                             "(see seex/analysis/uncertainty.py); KL(s-) is the exo branch's "
                             "prior/posterior disagreement",
              "statistic": "mean +- std (population) over the collected states",
              "results": results}
    _save(cfg.out, result)
    return result


def _actor(policy: str, agent, env, task: str, distractors: str, cfg):
    """The agent that collects the states and the name of its method (``None``: random)."""
    if policy == "random":
        return None, "random"
    if policy == "agent":
        return agent, agent.config.name
    if not policy.endswith(".pt"):
        raise SeexError(f"policy={policy!r} is not random, agent or a snapshot path (.pt)")
    actor = load_snapshot(policy, task, distractors, cfg.seed, cfg.device)[0]
    return actor, actor.config.name


def _domain(task: str) -> str:
    from seex.envs import domain_of

    return domain_of(task)


# -------------------------------------------------------------------------------- OOD
def ood(cfg: OODConfig) -> dict[str, Any]:
    """Run ``seex analyze ood`` (see :mod:`seex.analysis.ood`)."""
    from seex.analysis.ood import distractor_shift

    _positive(episodes=cfg.episodes)
    agent, _, source, task, train = load_snapshot(cfg.snapshot, cfg.task, cfg.train, cfg.seed,
                                                  cfg.device)
    if cfg.test == train:
        _note(f"train and test distractors are both {train!r}: the drop measures nothing")
    from seex.envs import make_env, options_of

    def make(distractors: str):
        return make_env(task, distractors=distractors, seed=cfg.seed, render=source.render,
                        **options_of(source))

    found = distractor_shift(agent, make, task, train, cfg.test, cfg.episodes, cfg.seed,
                             cfg.top_k)
    result = {"analysis": "ood", "snapshot": cfg.snapshot, "agent": source.agent.name,
              "task": task, "domain": _domain(task), "seed": cfg.seed, **found}
    _save(cfg.out, result)
    return result


# ---------------------------------------------------------------------------- coverage
def coverage(cfg: CoverageConfig) -> dict[str, Any]:
    """Run ``seex analyze coverage`` (see :mod:`seex.analysis.coverage`)."""
    from seex.analysis.coverage import run_coverage

    _positive(bins=cfg.bins, k=cfg.k, max_states=cfg.max_states)
    if cfg.episodes < 0:
        raise SeexError(f"episodes={cfg.episodes} must be >= 0 (0: all)")
    result = run_coverage(Path(cfg.run_dir), episodes=cfg.episodes, skip_seed=cfg.skip_seed,
                          baseline=cfg.baseline, bins=cfg.bins, k=cfg.k,
                          max_states=cfg.max_states, seed=cfg.seed, progress=_note,
                          control=Path(cfg.control) if cfg.control else None)
    if not result["verified"]:
        _note("replayed images differ from the stored ones: the states below are not exactly "
              "the run's (see 'replay_check')")
    _save(cfg.out, result)
    return result


# -------------------------------------------------------------------------- separation
def separation(cfg: SeparationConfig) -> dict[str, Any]:
    """Mask IoU, soft IoU, agent area and distractor IoU of a snapshot's world model."""
    from seex.analysis.separation import separation_report
    from seex.run.snapshot import open_snapshot

    _positive(episodes=cfg.episodes)
    if cfg.policy not in ("agent", "random"):
        raise SeexError(f"policy={cfg.policy!r} is not one of agent, random")
    snapshot = open_snapshot(cfg.snapshot)
    if snapshot.config.agent.name != "seex":
        raise SeexError(f"{cfg.snapshot} is a {snapshot.config.agent.name} snapshot; only the "
                        "separated world model (agent=seex) has a mask")
    task = cfg.task or snapshot.config.task
    distractors = cfg.distractors or snapshot.config.distractors
    env = snapshot.env(task, distractors, cfg.seed)
    agent = snapshot.agent(env, cfg.device)
    scores = separation_report(agent, env, episodes=cfg.episodes, seed=cfg.seed,
                               policy=cfg.policy)
    result = {"snapshot": cfg.snapshot, "task": task, "distractors": distractors,
              "episodes": cfg.episodes, "policy": cfg.policy, **scores}
    if cfg.strip:
        result["strip"] = _write_strip(agent, env, cfg)
    _save(cfg.out, result)
    return result


def _write_strip(agent: Any, env: Any, cfg: SeparationConfig) -> str:
    """The strip of episode ``seed + episodes`` at ``cfg.strip``; its path relative to the
    JSON's folder when there is one (the report finds it from there)."""
    from PIL import Image

    from seex.analysis.separation import separation_rollouts, separation_strip

    episode = separation_rollouts(agent, env, 1, cfg.seed + cfg.episodes, cfg.policy)[0]
    path = Path(cfg.strip)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(separation_strip(agent, episode)).save(path)
    if not cfg.out:
        return str(path.resolve())
    return os.path.relpath(path.resolve(), Path(cfg.out).resolve().parent)


#: ``seex analyze <name>``: name → (options, runner).
ANALYSES = {
    "separation": (SeparationConfig, separation),
    "uncertainty": (UncertaintyConfig, uncertainty),
    "ood": (OODConfig, ood),
    "coverage": (CoverageConfig, coverage),
}
#: What each analysis measures, for ``seex analyze --help``.
SUMMARIES = {
    "separation": "score a SeeX snapshot's learned mask against the ground-truth agent mask",
    "uncertainty": "Table 1: ensemble uncertainty U(s+), U(s-), U(z) on collected states",
    "ood": "normalised return under the training and a test distractor set, and the drop",
    "coverage": "state-space coverage of a pre-training run against random actions",
}


def analyze_usage() -> str:
    """``seex analyze --help``: the analyses and what each measures."""
    from seex.options import listing

    return "\n".join(["usage: seex analyze <analysis> [key=value ...]", "", "analyses:",
                      *listing(SUMMARIES.items()), "",
                      "`seex analyze <analysis> --help` lists its options, e.g. "
                      "`seex analyze separation --help`."])


def analyze(argv: list[str]) -> None:
    """``seex analyze <analysis> key=value ...``: run it and print its result as JSON."""
    if not argv or argv[0] in ("-h", "--help"):
        print(analyze_usage())
        if not argv:
            raise SeexError(f"give an analysis: {', '.join(ANALYSES)} (listed above)")
        return
    if argv[0] not in ANALYSES:
        raise SeexError(f"unknown analysis {argv[0]!r}; valid: {', '.join(ANALYSES)} "
                        "(e.g. `seex analyze separation snapshot=PATH`)")
    name, rest = argv[0], argv[1:]
    schema, runner = ANALYSES[name]
    if wants_help(rest):
        print(help_text(f"analyze {name}", schema))
        return
    print(json.dumps(runner(parse(schema, rest, f"analyze {name}")), indent=1))


# ------------------------------------------------------------------------------ report
def report_command(argv: list[str]) -> None:
    """``seex report key=value ...``: write the report and say where it is."""
    if wants_help(argv):
        print(help_text("report", ReportConfig))
        return
    cfg = parse(ReportConfig, argv, "report")
    _positive(reps=cfg.reps)
    if not 0 < cfg.confidence < 1:
        raise SeexError(f"confidence={cfg.confidence} must be between 0 and 1")
    from seex.analysis.report import write_report

    summary = write_report(cfg)
    counts = summary["counts"]
    print(f"wrote {Path(cfg.out) / 'index.html'}: {counts['runs']} runs, {counts['methods']} "
          f"methods, {counts['tasks']} tasks, {counts['not_done']} runs not done, "
          f"{counts['analyses']} analysis files")

"""``seex study``: the paper's claims tested in miniature, end to end, by one resumable command.

A study is a YAML file (``seex/configs/study/<name>.yaml``, fields :class:`StudySpec`) naming
the grids of ``seex sweep`` it runs and the analyses it makes of them:

1. for every part (a grid, optionally once per distractor set), ``seex sweep run`` into
   ``<root>/<part>`` (pre-training, then fine-tuning of every snapshot) with the local joblib
   launcher, ``jobs`` runs at a time, each with ``cores // jobs`` torch threads;
2. for every run of the part, each analysis the part asks for, as ``seex analyze ...
   out=<root>/<part>/analysis/<name>.json``: ``coverage`` of every pre-training run,
   ``separation`` (with its strip) of every SeeX snapshot, ``uncertainty`` per seed on the SeeX
   and Plan2Explore snapshots (random policy and SeeX's policy), ``ood`` of every fine-tuned
   snapshot under ``ood_test``;
3. with ``prune=true``, the machinery's state is deleted (checkpoints, snapshots, replay,
   TensorBoard files, the runs' media): what stays is every run's ``config.yaml``,
   ``result.json``, ``eval.jsonl`` and ``metrics.jsonl``, and the analyses' JSON and strips;
4. ``seex report`` over ``<root>`` into ``<root>/report`` (the claims' tables with their
   intervals, :mod:`seex.analysis.claims`).

Every step is skipped when its output exists (a finished run, an analysis JSON), so running the
same command again continues a stopped study; a study whose runs are pruned only rewrites its
report. ``key=value`` arguments that are not the command's own options override the fields of
every grid of the study (e.g. ``preset=debug seeds=[0,1]``).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

from seex.errors import SeexError
from seex.options import help_text, opt, parse, wants_help

STUDY_DIR = Path(__file__).resolve().parent / "configs" / "study"
ANALYSES = ("coverage", "separation", "uncertainty", "ood")
#: What ``prune`` deletes below a run directory (the runs' strips too: the separation analyses
#: keep one per SeeX run, and the report shows them).
MACHINERY = ("checkpoints", "snapshots", "replay", "tb", "media")


@dataclass
class StudyConfig:
    """``seex study``: run a study's grids, analyses and report (resumable)."""

    study: str = opt("cpu_study", "study name (seex/configs/study/<name>.yaml) or a YAML file")
    root: str = opt("", "folder of the study (empty: results/<study>)")
    parts: list[str] = opt([], "parts to run (empty: every part of the study)")
    jobs: int = opt(2, "runs at a time (cores // jobs torch threads each)")
    prune: bool = opt(True, "delete checkpoints, snapshots and replay once the analyses exist")
    dry_run: bool = opt(False, "print the commands of the study without running them")


@dataclass
class PartSpec:
    """One part of a study: a grid, the distractor sets it is run with and its analyses."""

    name: str = opt("???", "the part's folder below the study's root")
    grid: str = opt("???", "grid name or YAML file (seex sweep)")
    distractors: str = opt("", "the grid's distractor set (empty: the grid's own)")
    analyses: list[str] = opt(list(ANALYSES), "analyses of the part's runs")


@dataclass
class StudySpec:
    """A study: its parts and the sizes of its analyses."""

    parts: list[PartSpec] = field(default_factory=list)
    coverage_episodes: int = opt(20, "replay episodes per coverage analysis")
    separation_episodes: int = opt(2, "fresh episodes per separation analysis")
    uncertainty_states: int = opt(500, "states per uncertainty analysis")
    uncertainty_fit_updates: int = opt(500, "Adam steps of each refitted ensemble")
    ood_test: str = opt("random", "test distractor set of the OOD analysis")
    ood_episodes: int = opt(10, "episodes per distractor set of the OOD analysis")


def load_study(name: str) -> StudySpec:
    """A study from its name or path."""
    from omegaconf import OmegaConf

    path = Path(name) if name.endswith(".yaml") else STUDY_DIR / f"{name}.yaml"
    if not path.is_file():
        choices = ", ".join(sorted(p.stem for p in STUDY_DIR.glob("*.yaml")))
        raise SeexError(f"unknown study {name!r}; valid studies: {choices} (or a .yaml file)")
    values = OmegaConf.to_container(OmegaConf.load(path))
    known = set(StudySpec.__dataclass_fields__)
    unknown = sorted(set(values) - known)
    if unknown:
        raise SeexError(f"{path}: unknown key(s) {', '.join(unknown)}; valid: "
                        f"{', '.join(sorted(known))}")
    parts = []
    for entry in values.pop("parts", []):
        extra = sorted(set(entry) - set(PartSpec.__dataclass_fields__))
        if extra:
            raise SeexError(f"{path}: part {entry.get('name', '?')!r} has unknown key(s) "
                            f"{', '.join(extra)}; valid: "
                            f"{', '.join(PartSpec.__dataclass_fields__)}")
        bad = sorted(set(entry.get("analyses", [])) - set(ANALYSES))
        if bad:
            raise SeexError(f"{path}: unknown analysis {', '.join(bad)}; valid: "
                            f"{', '.join(ANALYSES)}")
        parts.append(PartSpec(**entry))
    if not parts:
        raise SeexError(f"{path} has no parts; list them under parts:")
    defaults = StudySpec()
    for key, value in values.items():
        wanted = type(getattr(defaults, key))
        if type(value) is not wanted:
            raise SeexError(f"{path}: {key}={value!r} must be of type {wanted.__name__}")
    return StudySpec(parts=parts, **values)


def study(argv: list[str]) -> None:
    """``seex study [key=value ...]``: run (or continue) a study."""
    if wants_help(argv):
        print(help_text("study", StudyConfig))
        return
    known = {f"{k}=" for k in StudyConfig.__dataclass_fields__}
    own = [a for a in argv if any(a.startswith(k) for k in known)]
    cfg = parse(StudyConfig, own, "study")
    if cfg.jobs < 1:
        raise SeexError(f"jobs={cfg.jobs} must be >= 1")
    spec = load_study(cfg.study)
    overrides = [a for a in argv if a not in own]
    names = [p.name for p in spec.parts]
    unknown = sorted(set(cfg.parts) - set(names))
    if unknown:
        raise SeexError(f"unknown part(s) {', '.join(unknown)}; this study has "
                        f"{', '.join(names)}")
    root = Path(cfg.root or f"results/{Path(cfg.study).stem}")
    chosen = [p for p in spec.parts if not cfg.parts or p.name in cfg.parts]
    for part in chosen:
        part_grid(part, overrides)  # every grid and override checked before anything runs
    for part in chosen:
        run_part(part, spec, cfg, root, overrides)
    if cfg.prune and not cfg.dry_run:  # first, so that the report is what `seex report`
        for part in chosen:            # makes of what is kept; only the parts that ran
            prune(root / part.name)
    _seex(["report", f"runs={root}/**/result.json", f"out={root}/report"], cfg)


def part_grid(part: PartSpec, overrides: list[str]):
    """The part's grid with the study's and the command line's overrides."""
    from seex.run.grid import load_grid

    return load_grid(part.grid, _own(part, overrides) + overrides)


def _own(part: PartSpec, overrides: list[str]) -> list[str]:
    """The grid overrides a part makes itself, unless the command line's ``overrides`` set
    the same key (they win; an option given twice is an error of ``seex``)."""
    given = {item.split("=", 1)[0] for item in overrides}
    return [f"distractors={part.distractors}"] if part.distractors and \
        "distractors" not in given else []


def run_part(part: PartSpec, spec: StudySpec, cfg: StudyConfig, root: Path,
             overrides: list[str]) -> None:
    """Sweep the part's grid, then make every analysis that is not written yet."""
    from seex.run.grid import expected_snapshots

    grid = part_grid(part, overrides)
    folder = root / part.name
    _seex(["sweep", "run", f"grid={part.grid}", f"root={folder}", "launcher=joblib",
           f"jobs={cfg.jobs}", *_own(part, overrides), *overrides], cfg)
    for command in analysis_commands(part, spec, grid, folder, expected_snapshots(grid, folder)):
        out = Path(command[-1].split("=", 1)[1])
        if not out.is_file():
            _seex(["analyze", *command], cfg)


def run_label(run: Path) -> str:
    """``<agent>`` of a pre-training run ``pretrain/<agent>/<ablation>/s<seed>``, with
    ``-<ablation>`` unless it is ``none``."""
    ablation, agent = run.parent.name, run.parent.parent.name
    return agent if ablation == "none" else f"{agent}-{ablation}"


def analysis_commands(part: PartSpec, spec: StudySpec, grid, folder: Path,
                      snapshots: list[Path]) -> list[list[str]]:
    """``seex analyze`` argument lists of a part's runs; each ends with ``out=<its JSON>``.
    A pre-training run is analysed at its last fine-tuned snapshot."""
    from seex.run.grid import grid_tasks

    out = folder / "analysis"
    last = {s.parent.parent: s for s in snapshots}  # expected_snapshots: frames ascending
    commands = []
    by_seed: dict[str, dict[str, Path]] = {}
    for run, snapshot in last.items():
        label, seed = run_label(run), run.name
        by_seed.setdefault(seed, {})[label] = snapshot
        if "coverage" in part.analyses:
            commands.append(["coverage", f"run_dir={run}",
                             f"episodes={spec.coverage_episodes}",
                             f"out={out}/coverage_{label}_{seed}.json"])
        if "separation" in part.analyses and run.parent.parent.name == "seex":
            commands.append(["separation", f"snapshot={snapshot}",
                             f"episodes={spec.separation_episodes}",
                             f"strip={out}/separation_{label}_{seed}.png",
                             f"out={out}/separation_{label}_{seed}.json"])
    if "uncertainty" in part.analyses:
        for seed, found in sorted(by_seed.items()):
            if not {"seex", "plan2explore"} <= set(found):
                continue
            pair = f"snapshots=[{found['seex']},{found['plan2explore']}]"
            sizes = [f"states={spec.uncertainty_states}",
                     f"fit_states={spec.uncertainty_states}",
                     f"fit_updates={spec.uncertainty_fit_updates}",
                     f"distractors={grid.distractors}"]
            commands.append(["uncertainty", pair, *sizes,
                             f"out={out}/uncertainty_random_{seed}.json"])
            commands.append(["uncertainty", pair, f"policy={found['seex']}", *sizes,
                             f"out={out}/uncertainty_seex_{seed}.json"])
    if "ood" in part.analyses and spec.ood_test != grid.distractors:
        for snapshot in snapshots:
            run = snapshot.parent.parent
            for task in grid_tasks(grid):
                name = f"{task}-{snapshot.stem.replace('snapshot_', 'f')}-{run.name}"
                final = run / "finetune" / name / "snapshots" / \
                    f"snapshot_{grid.finetune_frames}.pt"
                commands.append(["ood", f"snapshot={final}", f"test={spec.ood_test}",
                                 f"episodes={spec.ood_episodes}",
                                 f"out={out}/ood_{run_label(run)}_{name}.json"])
    return commands


def prune(root: Path) -> None:
    """Delete the machinery's state below ``root`` (:data:`MACHINERY` in every run directory)."""
    for config in root.rglob("config.yaml"):
        for name in MACHINERY:
            shutil.rmtree(config.parent / name, ignore_errors=True)


def _seex(args: list[str], cfg: StudyConfig) -> None:
    """Print and run ``seex <args>``; stop on failure. A sweep's runs, ``jobs`` at a time,
    get ``cores // jobs`` torch threads each, an analysis (one at a time) every core, unless
    ``OMP_NUM_THREADS`` says otherwise."""
    print("seex " + " ".join(args), flush=True)
    if cfg.dry_run:
        return
    cores = os.cpu_count() or 1
    threads = os.environ.get("OMP_NUM_THREADS") or str(
        max(1, cores // cfg.jobs) if args[0] == "sweep" else cores)
    env = {**os.environ, "OMP_NUM_THREADS": threads, "MKL_NUM_THREADS": threads}
    code = subprocess.run([sys.executable, "-m", "seex.cli", *args], env=env).returncode
    if code != 0:
        raise SeexError(f"`seex {' '.join(args[:2])} ...` exited with status {code}; fix it "
                        "and run the same seex study command again (finished steps are kept)")

"""Sweeps: the paper's grids through Hydra's launchers, and their status.

``seex sweep run grid=<name> [root=DIR] [launcher=basic|joblib|submitit_local|submitit_slurm]
[key=value ...]`` expands a grid (``seex/configs/grid/<name>.yaml``) into two Hydra multiruns:

1. pre-training: agents × ablations × seeds on the domain's primal task,
   ``run_dir=<root>/pretrain/<agent>/<ablation>/s<seed>``;
2. fine-tuning: every snapshot of stage 1 at the grid's ``finetune_from`` frames × the domain's
   tasks, ``run_dir=<pre-training run>/finetune/<task>-f<frames>-s<seed>``.

Stage 2 starts when stage 1 has returned and picks up the snapshots that exist; a failed
pre-training run only removes its own fine-tuning jobs (they are listed as missing). Run
directories are deterministic, so re-running the same sweep skips finished runs (each run says
so) and resumes unfinished ones from their checkpoints — which is also what a SLURM job that was
preempted or timed out does when submitit requeues it (``max_num_timeout`` in the launcher
presets, ``seex/configs/hydra/launcher/``).

``seex sweep status DIR`` lists every run below DIR: done, running, stopped, failed (with the
last error line) and, for a grid, missing.
"""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from seex.errors import SeexError
from seex.jsonio import write_json
from seex.options import help_text, opt, parse, wants_help
from seex.run.rundir import run_state

GRID_DIR = Path(__file__).resolve().parent.parent / "configs" / "grid"
LAUNCHERS = ("basic", "joblib", "submitit_local", "submitit_slurm")


@dataclass
class GridConfig:
    """A methods × tasks × seeds grid (``seex/configs/grid/*.yaml``)."""

    domain: str = opt("walker", "domain: its primal task is pre-trained, its tasks fine-tuned")
    agents: list[str] = opt(["seex"], "agents to pre-train")
    ablations: list[str] = opt(["none"], "ablation presets (seex/configs/ablation/); none = "
                                         "the full method")
    seeds: list[int] = opt([0, 1, 2], "seeds (each pre-training seed is fine-tuned with it)")
    distractors: str = opt("driving", "distractor set of both stages")
    preset: str = opt("paper", "preset of both stages")
    pretrain_frames: int = opt(2_000_000, "pre-training frames")
    snapshots: list[int] = opt([100_000, 500_000, 1_000_000, 2_000_000], "snapshot frames")
    finetune_from: list[int] = opt([2_000_000], "snapshot frames that are fine-tuned")
    tasks: list[str] = opt([], "fine-tuning tasks (empty: the domain's four URLB tasks)")
    finetune_frames: int = opt(100_000, "fine-tuning frames")
    extra: list[str] = opt([], "further overrides given to both stages (e.g. render=fast)")


@dataclass
class SweepRunConfig:
    """``seex sweep run``: expand a grid and run it through a Hydra launcher."""

    grid: str = opt("???", "grid name (seex/configs/grid/<name>.yaml) or a YAML file")
    root: str = opt("", "sweep folder (empty: sweeps/<grid>)")
    launcher: str = opt("basic", "basic (sequential) | joblib (local parallel) | "
                                 "submitit_local | submitit_slurm")
    jobs: int = opt(2, "parallel jobs for the joblib launcher")
    partition: str = opt("", "SLURM partition (submitit_slurm)")
    dry_run: bool = opt(False, "print the two multirun commands without running them")


def sweep(argv: list[str]) -> None:
    """``seex sweep run ...`` or ``seex sweep status DIR``."""
    if not argv or argv[0] not in ("run", "status"):
        raise SeexError("usage: seex sweep run grid=NAME [key=value ...] | seex sweep status DIR")
    if argv[0] == "status":
        if len(argv) != 2:
            raise SeexError("usage: seex sweep status DIR")
        print(format_status(status(Path(argv[1]))))
        return
    if wants_help(argv[1:]):
        print(help_text("sweep run", SweepRunConfig))
        return
    known = {f"{k}=" for k in SweepRunConfig.__dataclass_fields__}
    own = [a for a in argv[1:] if any(a.startswith(k) for k in known)]
    cfg = parse(SweepRunConfig, own, "sweep run")
    grid = load_grid(cfg.grid, [a for a in argv[1:] if a not in own])
    run_grid(grid, cfg)


def load_grid(name: str, overrides: list[str]) -> GridConfig:
    """A grid from its name or path, with ``key=value`` overrides of its fields."""
    from omegaconf import OmegaConf

    path = Path(name) if name.endswith(".yaml") else GRID_DIR / f"{name}.yaml"
    if not path.is_file():
        choices = ", ".join(sorted(p.stem for p in GRID_DIR.glob("*.yaml")))
        raise SeexError(f"unknown grid {name!r}; valid grids: {choices} (or a .yaml file)")
    values = OmegaConf.to_container(OmegaConf.load(path))
    base = [f"{k}={_format(v)}" for k, v in values.items()]
    return parse(GridConfig, base + overrides, "sweep run")


def _format(value) -> str:
    if isinstance(value, list):
        return "[" + ",".join(str(v) for v in value) + "]"
    return str(value)


def grid_tasks(grid: GridConfig) -> list[str]:
    from seex.envs import TASKS, domain_of

    if grid.tasks:
        return list(grid.tasks)
    return [t for t in TASKS if domain_of(t) == grid.domain and grid.domain != "toy"] or [
        t for t in TASKS if domain_of(t) == grid.domain]


def stage_commands(grid: GridConfig, cfg: SweepRunConfig, root: Path) -> tuple[list, list]:
    """The two ``seex <command> -m ...`` argument lists (fine-tuning over existing snapshots)."""
    from seex.envs import PRIMAL_TASKS

    launch = _launcher_overrides(cfg, root)
    pretrain = ["pretrain", "-m", f"agent={','.join(grid.agents)}",
                f"ablation={','.join(grid.ablations)}",
                f"seed={','.join(map(str, grid.seeds))}", f"task={PRIMAL_TASKS[grid.domain]}",
                f"distractors={grid.distractors}", f"preset={grid.preset}",
                f"frames={grid.pretrain_frames}",
                f"snapshots=[{','.join(map(str, grid.snapshots))}]",
                f"run_dir={root}/pretrain/${{agent.name}}/${{ablation_name}}/s${{seed}}",
                *grid.extra, *launch]
    snapshots = [str(s) for s in expected_snapshots(grid, root) if s.exists()]
    finetune = ["finetune", "-m", f"snapshot={','.join(snapshots)}",
                f"task={','.join(grid_tasks(grid))}", f"frames={grid.finetune_frames}",
                f"preset={grid.preset}", *grid.extra, *launch] if snapshots else []
    return pretrain, finetune


def expected_snapshots(grid: GridConfig, root: Path) -> list[Path]:
    return [run / "snapshots" / f"snapshot_{frames}.pt"
            for run in _pretrain_runs(grid, root) for frames in grid.finetune_from]


def _pretrain_runs(grid: GridConfig, root: Path) -> list[Path]:
    """Pre-training run directories; an ablation that swaps the agent files under its name."""
    runs = []
    for agent in grid.agents:
        for ablation in grid.ablations:
            name = _ablation_agent(ablation) or agent
            runs += [root / "pretrain" / name / ablation / f"s{seed}" for seed in grid.seeds]
    return list(dict.fromkeys(runs))


def _ablation_agent(ablation: str) -> str | None:
    from omegaconf import OmegaConf

    path = Path(__file__).resolve().parent.parent / "configs" / "ablation" / f"{ablation}.yaml"
    if not path.is_file():
        raise SeexError(f"unknown ablation {ablation!r} in the grid")
    return OmegaConf.select(OmegaConf.load(path), "agent.name")


def expected_runs(grid: GridConfig, root: Path) -> list[Path]:
    """Every run directory the grid produces."""
    runs = _pretrain_runs(grid, root)
    for snapshot in expected_snapshots(grid, root):
        seed = snapshot.parent.parent.name[1:]
        frames = snapshot.stem.split("_")[1]
        runs += [snapshot.parent.parent / "finetune" / f"{t}-f{frames}-s{seed}"
                 for t in grid_tasks(grid)]
    return runs


def _launcher_overrides(cfg: SweepRunConfig, root: Path) -> list[str]:
    if cfg.launcher not in LAUNCHERS:
        raise SeexError(f"launcher={cfg.launcher!r} is not one of {', '.join(LAUNCHERS)}")
    out = [f"hydra.sweep.dir={root}"]
    if cfg.launcher == "joblib":
        out += ["hydra/launcher=joblib", f"hydra.launcher.n_jobs={cfg.jobs}"]
    elif cfg.launcher.startswith("submitit"):
        out += [f"hydra/launcher={cfg.launcher}"]
        if cfg.partition and cfg.launcher == "submitit_slurm":
            out += [f"hydra.launcher.partition={cfg.partition}"]
    return out


def run_grid(grid: GridConfig, cfg: SweepRunConfig) -> None:
    """Run both stages (each a ``seex ... -m`` subprocess), then print the status."""
    root = Path(cfg.root or f"sweeps/{Path(cfg.grid).stem}")
    pretrain, _ = stage_commands(grid, cfg, root)
    if cfg.dry_run:
        print("seex " + " ".join(pretrain))
        print("seex finetune -m snapshot=<the snapshots stage 1 wrote> ...")
        return
    root.mkdir(parents=True, exist_ok=True)
    write_json(root / "grid.json", grid.__dict__)
    _stage(pretrain)
    _, finetune = stage_commands(grid, cfg, root)
    if finetune:
        _stage(finetune)
    print(format_status(status(root)))


def _stage(args: list[str]) -> int:
    print("seex " + " ".join(args), flush=True)
    return subprocess.run([sys.executable, "-m", "seex.cli", *args]).returncode


# ------------------------------------------------------------------------------- status
def status(root: Path) -> list[tuple[str, str, str]]:
    """``(run_dir, state, detail)`` for every run below ``root`` (and the grid's missing ones)."""
    if not root.is_dir():
        raise SeexError(f"{root} is not a folder; give the sweep's root folder")
    found = {p.parent for p in root.rglob("config.yaml")}
    if (root / "grid.json").exists():
        grid = GridConfig(**json.loads((root / "grid.json").read_text()))
        found |= set(expected_runs(grid, root))
    return [(str(p), *run_state(p)) for p in sorted(found)]


def format_status(rows: list[tuple[str, str, str]]) -> str:
    counts: dict[str, int] = {}
    lines = []
    for run_dir, state, detail in rows:
        counts[state] = counts.get(state, 0) + 1
        lines.append(f"{state:<8} {run_dir}" + (f"  — {detail}" if detail else ""))
    summary = ", ".join(f"{n} {s}" for s, n in sorted(counts.items())) or "no runs"
    return "\n".join([*lines, summary])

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

import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from seex.errors import SeexError
from seex.jsonio import write_json
from seex.options import help_text, opt, parse, wants_help
from seex.run.grid import (
    GridConfig,
    expected_snapshots,
    grid_tasks,
    load_grid,
    status,
)

LAUNCHERS = ("basic", "joblib", "submitit_local", "submitit_slurm")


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


SWEEP_USAGE = """usage: seex sweep run grid=NAME [key=value ...] | seex sweep status DIR

  run     expand a grid (seex/configs/grid/<name>.yaml) into pre-training and fine-tuning
          multiruns and run them through a Hydra launcher; `seex sweep run --help` lists its
          options
  status  list every run below DIR: done, running, stopped, failed (with its last error line)
          and, for a grid, missing"""

STATUS_USAGE = """usage: seex sweep status DIR

List every run directory below DIR (a sweep's root, or any folder of runs) with its state:
done, running (pid and host), stopped (re-run the same command to resume), failed (with the
last error line) and, for a grid's root, missing; then the count of each. Reads files only."""


def sweep(argv: list[str]) -> None:
    """``seex sweep run ...`` or ``seex sweep status DIR``."""
    if argv and argv[0] in ("-h", "--help"):
        print(SWEEP_USAGE)
        return
    if not argv or argv[0] not in ("run", "status"):
        raise SeexError("usage: seex sweep run grid=NAME [key=value ...] | seex sweep status DIR"
                        " (`seex sweep --help` says more)")
    if argv[0] == "status":
        if wants_help(argv[1:]):
            print(STATUS_USAGE)
            return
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
    rows = status(root)
    print(format_status(rows))
    unfinished = sum(state != "done" for _, state, _ in rows)
    if unfinished:  # stopped, failed or not started: what follows (an analysis) must not run
        raise SeexError(f"{unfinished} of {len(rows)} runs of the grid are not done (listed "
                        "above); rerun the same command to resume them")


def _stage(args: list[str]) -> int:
    print("seex " + " ".join(args), flush=True)
    return subprocess.run([sys.executable, "-m", "seex.cli", *args]).returncode


# ------------------------------------------------------------------------------- status
def format_status(rows: list[tuple[str, str, str]]) -> str:
    counts: dict[str, int] = {}
    lines = []
    for run_dir, state, detail in rows:
        counts[state] = counts.get(state, 0) + 1
        lines.append(f"{state:<8} {run_dir}" + (f"  — {detail}" if detail else ""))
    summary = ", ".join(f"{n} {s}" for s, n in sorted(counts.items())) or "no runs"
    return "\n".join([*lines, summary])

"""Sweeps: the paper's grids through Hydra's launchers, and their status.

``seex sweep run grid=<name> [root=DIR] [launcher=basic|joblib|submitit_local|submitit_slurm|
slurm_gpu|slurm_cpu] [key=value ...]`` expands a grid (``seex/configs/grid/<name>.yaml``) into
two Hydra multiruns:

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

The SLURM launchers: ``submitit_slurm`` is Hydra's own (60 minutes, no GPU, no requeue);
``slurm_gpu`` and ``slurm_cpu`` are seex's presets (``seex/configs/hydra/launcher/``: one GPU,
48 h and 30 requeues per job; CPUs only, 4 h and 10 requeues). ``partition=``,
``timeout_min=``, ``gpus_per_node=`` and ``max_num_timeout=`` override them, and any
``hydra.launcher.<key>=`` (``account``, ``qos``, ``constraint``, ...) goes to both stages.

The sweep's own process forwards SIGTERM and SIGINT to the stage in progress (started in its own
process group, so that Ctrl-C reaches it once; the group holds the job processes of the local
launchers too), cancels the SLURM jobs of a SLURM launcher (which checkpoint and stop) and exits
with 128 + the signal and one line: rerunning the same command resumes.

``seex sweep status DIR`` lists every run below DIR: done, running, stopped, failed (with the
last error line) and, for a grid, missing.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

from seex.errors import SeexError, Stopped
from seex.jsonio import write_json
from seex.options import help_text, opt, parse, wants_help
from seex.run.grid import (
    GridConfig,
    expected_snapshots,
    grid_tasks,
    load_grid,
    pretrain_task_of,
    status,
)

LAUNCHERS = ("basic", "joblib", "submitit_local", "submitit_slurm", "slurm_gpu", "slurm_cpu")
#: The launchers that submit to SLURM (Hydra's own and seex's presets).
SLURM_LAUNCHERS = ("submitit_slurm", "slurm_gpu", "slurm_cpu")
#: ``seex sweep run`` options that set a submitit launcher's field of the same name, with the
#: value that keeps the launcher's own.
LAUNCHER_FIELDS = {"partition": "", "timeout_min": 0, "gpus_per_node": -1,
                   "max_num_timeout": -1}


@dataclass
class SweepRunConfig:
    """``seex sweep run``: expand a grid and run it through a Hydra launcher."""

    grid: str = opt("???", "grid name (seex/configs/grid/<name>.yaml) or a YAML file")
    root: str = opt("", "sweep folder (empty: sweeps/<grid>)")
    launcher: str = opt("basic", "basic (sequential) | joblib (local parallel) | "
                                 "submitit_local | submitit_slurm (Hydra's: 60 min, no GPU, no "
                                 "requeue) | slurm_gpu (1 GPU, 48 h, 30 requeues per job) | "
                                 "slurm_cpu (4 CPUs, 4 h, 10 requeues)")
    jobs: int = opt(2, "parallel jobs for the joblib launcher")
    partition: str = opt("", "SLURM partition (SLURM launchers; empty: the cluster's default)")
    timeout_min: int = opt(0, "time limit of each job in minutes (submitit launchers; 0: the "
                              "launcher's)")
    gpus_per_node: int = opt(-1, "GPUs per job (SLURM launchers; -1: the launcher's)")
    max_num_timeout: int = opt(-1, "how often submitit requeues a job that reached its time "
                                   "limit (submitit launchers; -1: the launcher's)")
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

HELP_AFTER = [("hydra.launcher.<key>=<value>", "any other field of a submitit launcher (account, "
               "qos, constraint, mem_gb, cpus_per_task, signal_delay_s, ...)"),
              ("<grid key>=<value>", "any other key=value sets a field of the grid "
               "(seex/configs/grid/<name>.yaml), e.g. seeds=[0,1]")]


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
        print(help_text("sweep run", SweepRunConfig, after=HELP_AFTER))
        return
    known = {f"{k}=" for k in SweepRunConfig.__dataclass_fields__}
    own = [a for a in argv[1:] if any(a.startswith(k) for k in known)]
    launcher = [a for a in argv[1:] if a.lstrip("+").startswith("hydra.launcher.")]
    cfg = parse(SweepRunConfig, own, "sweep run")
    grid = load_grid(cfg.grid, [a for a in argv[1:] if a not in own and a not in launcher])
    if any(e.replace(" ", "").lower() == "logger.wandb=true" for e in grid.extra):
        from seex.run.logger import require_wandb

        require_wandb()
    run_grid(grid, cfg, launcher)


def stage_commands(grid: GridConfig, cfg: SweepRunConfig, root: Path,
                   launcher: list[str] = ()) -> tuple[list, list]:
    """The two ``seex <command> -m ...`` argument lists (fine-tuning over existing snapshots);
    ``launcher``: further ``hydra.launcher.<key>=`` overrides."""
    launch = launcher_overrides(cfg, root, launcher)
    pretrain = ["pretrain", "-m", f"agent={','.join(grid.agents)}",
                f"ablation={','.join(grid.ablations)}",
                f"seed={','.join(map(str, grid.seeds))}", f"task={pretrain_task_of(grid)}",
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


def launcher_overrides(cfg: SweepRunConfig, root: Path, extra: list[str] = ()) -> list[str]:
    """The Hydra overrides that pick and set up ``cfg.launcher`` (one-line errors for options
    the launcher does not have)."""
    if cfg.launcher not in LAUNCHERS:
        raise SeexError(f"launcher={cfg.launcher!r} is not one of {', '.join(LAUNCHERS)}")
    given = [key for key, unset in LAUNCHER_FIELDS.items() if getattr(cfg, key) != unset]
    submitit = cfg.launcher.startswith("submitit") or cfg.launcher in SLURM_LAUNCHERS
    slurm_only = [k for k in given if k in ("partition", "gpus_per_node")]
    if slurm_only and cfg.launcher not in SLURM_LAUNCHERS:
        raise SeexError(f"{slurm_only[0]} is an option of the SLURM launchers "
                        f"({', '.join(SLURM_LAUNCHERS)}), not of launcher={cfg.launcher}")
    if (given or extra) and not submitit:
        raise SeexError(f"{(given or extra)[0].split('=')[0]} is an option of the submitit "
                        f"launchers ({', '.join(('submitit_local', *SLURM_LAUNCHERS))}), not "
                        f"of launcher={cfg.launcher}")
    for key in ("timeout_min", "gpus_per_node", "max_num_timeout"):
        if key in given and getattr(cfg, key) < (1 if key == "timeout_min" else 0):
            raise SeexError(f"{key}={getattr(cfg, key)} must be "
                            f"{'> 0 minutes' if key == 'timeout_min' else '>= 0'}")
    out = [f"hydra.sweep.dir={root}"]
    if cfg.launcher == "joblib":
        out += ["hydra/launcher=joblib", f"hydra.launcher.n_jobs={cfg.jobs}"]
    elif submitit:
        out += [f"hydra/launcher={cfg.launcher}"]
        out += [f"hydra.launcher.{key}={getattr(cfg, key)}" for key in given]
        out += list(extra)
    return out


def run_grid(grid: GridConfig, cfg: SweepRunConfig, launcher: list[str] = ()) -> None:
    """Run both stages (each a ``seex ... -m`` subprocess), then print the status."""
    root = Path(cfg.root or f"sweeps/{Path(cfg.grid).stem}")
    pretrain, _ = stage_commands(grid, cfg, root, launcher)
    jobs = describe_launcher(launcher_settings(pretrain))  # a bad launcher key fails here
    if cfg.dry_run:
        print("seex " + " ".join(pretrain))
        print("seex finetune -m snapshot=<the snapshots stage 1 wrote> ...")
        if jobs:
            print(jobs)
        return
    if jobs:
        print(jobs)
    root.mkdir(parents=True, exist_ok=True)
    write_json(root / "grid.json", grid.__dict__)
    def cancel() -> None:  # a stopped stage leaves its SLURM jobs behind: they stop too
        if cfg.launcher in SLURM_LAUNCHERS:
            cancel_jobs(root)

    run_stage(pretrain, cancel)
    _, finetune = stage_commands(grid, cfg, root, launcher)
    if finetune:
        run_stage(finetune, cancel)
    rows = status(root)
    print(format_status(rows))
    unfinished = sum(state != "done" for _, state, _ in rows)
    if unfinished:  # stopped, failed or not started: what follows (an analysis) must not run
        raise SeexError(f"{unfinished} of {len(rows)} runs of the grid are not done (listed "
                        "above); rerun the same command to resume them")


def launcher_settings(stage: list[str]) -> dict:
    """The resolved ``hydra.launcher`` of a stage's arguments (what each of its jobs asks for)."""
    from omegaconf import OmegaConf

    from seex.run.hydra_app import compose

    hydra = [a for a in stage if a.lstrip("+").startswith(("hydra.", "hydra/"))]
    fields = [a for a in hydra if a.lstrip("+").startswith("hydra.launcher.")]
    launcher = compose("pretrain", [a for a in hydra if a not in fields],
                       hydra=True).hydra.launcher
    for item in fields:
        key = item.lstrip("+").split("=", 1)[0].removeprefix("hydra.launcher.")
        if key.split(".")[0] not in launcher:
            name = next(a for a in hydra if a.startswith("hydra/launcher=")).split("=")[1]
            raise SeexError(f"hydra.launcher.{key} is not a field of launcher={name}; its "
                            f"fields: {', '.join(sorted(k for k in launcher if k[0] != '_'))}")
    launcher = compose("pretrain", hydra, hydra=True).hydra.launcher
    return OmegaConf.to_container(launcher, resolve=False)


def describe_launcher(settings: dict) -> str:
    """One line: what each job of a submitit launcher asks for (empty for the local ones)."""
    if "timeout_min" not in settings:
        return ""
    gpus, cpus = settings.get("gpus_per_node") or 0, settings.get("cpus_per_task") or 1
    asks = [f"{settings['timeout_min']} min", f"{gpus or 'no'} GPU{'s' * (gpus > 1)}",
            f"{cpus} CPU{'s' * (cpus > 1)}"]
    if settings.get("mem_gb"):
        asks.append(f"{settings['mem_gb']} GB")
    where = f" on partition {settings['partition']}" if settings.get("partition") else ""
    return (f"each job asks for {', '.join(asks)}{where}; submitit requeues it up to "
            f"{settings.get('max_num_timeout', 0)} times when it reaches its time limit")


def run_stage(args: list[str], on_stop=lambda: None) -> int:
    """Run ``seex <args>`` in a subprocess (its own process group) and wait for it; SIGTERM or
    SIGINT to this process is handed to that group (the stage and the job processes of a joblib
    or submitit_local launcher: each run checkpoints and stops), and once the stage has ended,
    ``on_stop()`` is called and :class:`Stopped` is raised.

    Raises:
        Stopped: a signal came while the stage ran (after the stage exited).
    """
    print("seex " + " ".join(args), flush=True)
    process = subprocess.Popen([sys.executable, "-m", "seex.cli", *args], process_group=0)
    received: list[int] = []

    def forward(signum: int, frame) -> None:  # to the stage and its workers (joblib, local)
        received.append(signum)
        try:
            os.killpg(process.pid, signum)
        except ProcessLookupError:  # the stage has just ended
            pass

    main = threading.current_thread() is threading.main_thread()  # signals reach it alone
    numbers = (signal.SIGTERM, signal.SIGINT) if main else ()
    previous = {n: signal.signal(n, forward) for n in numbers}
    try:
        code = process.wait()
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
    if received:
        on_stop()
        name = signal.Signals(received[0]).name
        how = f"exit status {code}" if code >= 0 else f"ended by {signal.Signals(-code).name}"
        raise Stopped(f"stopped by {name}: the {args[0]} stage stopped ({how}); rerun the same "
                      "command to resume", status=128 + received[0])
    return code


def cancel_jobs(root: Path) -> None:
    """``scancel`` the SLURM jobs of the sweep in ``root`` that are still queued or running
    (submitit's job folders ``root/.submitit/<job>_<task>``): SLURM sends them SIGTERM, and
    each run writes its checkpoint and stops."""
    folder = root / ".submitit"
    ours = {d.name.split("_")[0] for d in folder.iterdir()} if folder.is_dir() else set()
    if not ours or shutil.which("squeue") is None:
        return
    queued = subprocess.run(["squeue", "-h", "-o", "%F"], capture_output=True, text=True)
    jobs = sorted(ours & set(queued.stdout.split()))
    if jobs:
        subprocess.run(["scancel", *jobs], check=False)
        print(f"seex sweep: cancelled SLURM jobs {', '.join(jobs)}: each run writes its "
              "checkpoint and stops", file=sys.stderr, flush=True)


# ------------------------------------------------------------------------------- status
def format_status(rows: list[tuple[str, str, str]]) -> str:
    counts: dict[str, int] = {}
    lines = []
    for run_dir, state, detail in rows:
        counts[state] = counts.get(state, 0) + 1
        lines.append(f"{state:<8} {run_dir}" + (f"  — {detail}" if detail else ""))
    summary = ", ".join(f"{n} {s}" for s, n in sorted(counts.items())) or "no runs"
    return "\n".join([*lines, summary])

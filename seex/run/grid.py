"""The grids of ``seex sweep``: a methods × tasks × seeds grid, the run directories it produces,
and the state of every run below a sweep's folder (what ``seex sweep status`` and the report's
"not done" list show).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from seex.errors import SeexError
from seex.options import opt, parse
from seex.run.rundir import run_state

GRID_DIR = Path(__file__).resolve().parent.parent / "configs" / "grid"


@dataclass
class GridConfig:
    """A methods × tasks × seeds grid (``seex/configs/grid/*.yaml``)."""

    domain: str = opt("walker", "domain: its primal task is pre-trained, its tasks fine-tuned")
    pretrain_task: str = opt("", "the task pre-trained (empty: the domain's primal task); a "
                                 "task of the domain, e.g. toy_explore")
    agents: list[str] = opt(["seex"], "agents to pre-train")
    ablations: list[str] = opt(["none"], "ablation presets (seex/configs/ablation/); none = "
                                         "the full method")
    seeds: list[int] = opt([0, 1, 2], "seeds (each pre-training seed is fine-tuned with it)")
    distractors: str = opt("driving", "distractor set of both stages")
    preset: str = opt("paper", "preset of both stages")
    pretrain_frames: int = opt(2_000_000, "pre-training frames")
    snapshots: list[int] = opt([100_000, 500_000, 1_000_000, 2_000_000], "snapshot frames")
    finetune_from: list[int] = opt([2_000_000], "snapshot frames that are fine-tuned")
    tasks: list[str] = opt([], "fine-tuning tasks (empty: the domain's four URLB tasks; toy: "
                               "the pre-trained task)")
    finetune_frames: int = opt(100_000, "fine-tuning frames")
    extra: list[str] = opt([], "further overrides given to both stages (e.g. render=fast)")


def load_grid(name: str, overrides: list[str]) -> GridConfig:
    """A grid from its name or path, with ``key=value`` overrides of its fields."""
    from omegaconf import OmegaConf

    path = Path(name) if name.endswith(".yaml") else GRID_DIR / f"{name}.yaml"
    if not path.is_file():
        choices = ", ".join(sorted(p.stem for p in GRID_DIR.glob("*.yaml")))
        raise SeexError(f"unknown grid {name!r}; valid grids: {choices} (or a .yaml file)")
    values = OmegaConf.to_container(OmegaConf.load(path))
    fields = sorted(GridConfig.__dataclass_fields__)
    if not isinstance(values, dict):
        raise SeexError(f"grid file {path} holds no key: value lines; valid keys: "
                        f"{', '.join(fields)}")
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise SeexError(f"grid file {path} has unknown keys ({', '.join(map(str, unknown))}); "
                        f"valid keys: {', '.join(fields)}")
    base = [f"{k}={_format(v)}" for k, v in values.items()]
    grid = parse(GridConfig, base + overrides, "sweep run")
    pretrain_task_of(grid)  # one line if it is not a task of the domain
    beyond = [frames for frames in grid.snapshots if frames > grid.pretrain_frames]
    if beyond:
        end = grid.pretrain_frames
        raise SeexError(f"grid {name}: snapshots {beyond} lie beyond pretrain_frames={end}; "
                        f"give snapshots up to pretrain_frames (e.g. snapshots=[{end}] "
                        f"finetune_from=[{end}])")
    return grid


def _format(value) -> str:
    if isinstance(value, list):
        return "[" + ",".join(str(v) for v in value) + "]"
    return str(value)


def pretrain_task_of(grid: GridConfig) -> str:
    """The pre-trained task: ``pretrain_task``, or the domain's primal task."""
    from seex.envs import PRIMAL_TASKS, TASKS, domain_of

    if not grid.pretrain_task:
        return PRIMAL_TASKS[grid.domain]
    if grid.pretrain_task not in TASKS or domain_of(grid.pretrain_task) != grid.domain:
        own = ", ".join(t for t in TASKS if domain_of(t) == grid.domain)
        raise SeexError(f"pretrain_task={grid.pretrain_task!r} is not a task of domain "
                        f"{grid.domain}; give one of {own} (or leave it empty)")
    return grid.pretrain_task


def grid_tasks(grid: GridConfig) -> list[str]:
    """The fine-tuning tasks: ``tasks``, or the domain's URLB tasks; for the toy domain the
    pre-trained task alone (``toy_explore`` moves the disc otherwise than ``toy_reach``: it is
    a testbed of its own, not another reward of the same dynamics)."""
    from seex.envs import TASKS, domain_of

    if grid.tasks:
        return list(grid.tasks)
    if grid.domain == "toy":
        return [pretrain_task_of(grid)]
    return [t for t in TASKS if domain_of(t) == grid.domain]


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


def status(root: Path) -> list[tuple[str, str, str]]:
    """``(run_dir, state, detail)`` for every run below ``root`` (and the grid's missing ones)."""
    if not root.is_dir():
        raise SeexError(f"{root} is not a folder; give the sweep's root folder")
    found = {p.parent for p in root.rglob("config.yaml")}
    if (root / "grid.json").exists():
        grid = GridConfig(**json.loads((root / "grid.json").read_text()))
        found |= set(expected_runs(grid, root))
    return [(str(p), *run_state(p)) for p in sorted(found)]

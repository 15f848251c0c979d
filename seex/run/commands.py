"""The training commands ``seex pretrain | finetune | eval`` (their options are parsed by
:mod:`seex.run.hydra_app`) and ``seex env-preview``.

Each is a short function over the parts: a snapshot (:mod:`seex.run.snapshot`), the run
directory (:mod:`seex.run.rundir`), the agent, replay, environments and logger built by
:func:`make_run`, and the one loop (:func:`seex.run.loop.train`) with the phase's configuration.
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from seex.errors import SeexError
from seex.jsonio import read_jsonl, write_json
from seex.machine import describe
from seex.options import help_text, opt, parse, wants_help
from seex.run import rundir
from seex.run.snapshot import Snapshot, build_agent, check_images, device, open_snapshot, transfer


# ------------------------------------------------------------------------------ commands
def pretrain(cfg, given: list[str] = ()) -> dict[str, Any]:
    """``seex pretrain``: reward-free pre-training (docs/architecture.md#protocol).

    Args:
        cfg: the composed pre-training config.
        given: the command line's own overrides: snapshot frames given there must lie within
            ``frames`` (the default ones beyond it are left out).
    """
    from seex.envs import domain_of
    from seex.run.loop import Phase

    _check_common(cfg)
    cfg.agent.domain = domain_of(cfg.task)  # picks the domain's Exo-Rec α
    if cfg.reward not in ("intrinsic", "extrinsic", "none"):
        raise SeexError(f"reward={cfg.reward!r} is not one of intrinsic, extrinsic, none")
    beyond = [int(s) for s in cfg.snapshots if int(s) > int(cfg.frames)]
    if beyond and "snapshots" in _keys(given):
        raise SeexError(f"snapshots={list(cfg.snapshots)} asks for frames beyond "
                        f"frames={cfg.frames} ({', '.join(map(str, beyond))}); give snapshot "
                        "frames up to frames (the end always gets one)")
    phase = Phase("pretrain", int(cfg.frames), reward=cfg.reward, seed_policy="random",
                  snapshots=[int(s) for s in cfg.snapshots if 0 < int(s) <= int(cfg.frames)])
    return execute(cfg, phase, kind="pretrain")


def finetune(cfg, given: list[str] = ()) -> dict[str, Any]:
    """``seex finetune``: fine-tune a snapshot with the task's reward; writes result.json.

    Args:
        cfg: the composed fine-tuning config.
        given: the command line's own overrides; its ``agent.*`` options apply on top of the
            snapshot's agent.
    """
    from seex.envs import domain_of
    from seex.run.loop import Phase

    source = open_snapshot(cfg.snapshot, kind="pretrain")
    _check_common(cfg)
    if domain_of(cfg.task) != domain_of(source.config.task):
        raise SeexError(f"{cfg.snapshot} was pre-trained on {source.config.task} (domain "
                        f"{domain_of(source.config.task)}); fine-tune it on a task of that "
                        f"domain, not {cfg.task}")
    cfg = finetune_config(cfg, source.config, given)
    phase = Phase("finetune", int(cfg.frames), reward="extrinsic", seed_policy="agent",
                  evaluate=True)
    return execute(cfg, phase, kind="finetune", source=source)


def evaluate(cfg) -> dict[str, Any]:
    """``seex eval``: returns of any snapshot on any task / distractor set."""
    from seex.run.loop import run_episodes, score

    snapshot = open_snapshot(cfg.snapshot)
    source = snapshot.config
    if cfg.episodes <= 0:
        raise SeexError(f"episodes={cfg.episodes} must be > 0")
    task, distractors = cfg.task or source.task, cfg.distractors or source.distractors
    render = cfg.render or source.render
    env = snapshot.env(task, distractors, seed=int(cfg.seed), render=render)
    agent = snapshot.agent(env, cfg.device)
    returns = run_episodes(agent, env, int(cfg.episodes), seed=int(cfg.seed))
    result = {"snapshot": str(cfg.snapshot), "agent": source.agent.name, "task": task,
              "distractors": distractors, "render": render, "episodes": int(cfg.episodes),
              "returns": returns, **score(returns, task, int(cfg.top_k))}
    print(json.dumps({k: v for k, v in result.items() if k != "returns"}, indent=1))
    if cfg.out:
        write_json(cfg.out, result)
    return result


# ------------------------------------------------------------------------- the execution
def execute(cfg, phase, kind: str, source: Snapshot | None = None) -> dict[str, Any]:
    """Run ``phase`` in ``cfg.run_dir`` (new, resumed, or already done), keeping the marks
    ``seex sweep status`` reads up to date; returns the result file's contents."""
    from omegaconf import OmegaConf

    from seex.envs.spaces import observation_space
    from seex.envs.videos import make_source
    from seex.run.estimate import check_memory, replay_memory

    check_images(cfg.agent.world_model.image_size, observation_space())  # before any file
    run_dir = Path(cfg.run_dir)
    reason = resolve_precision(cfg)
    resolved = OmegaConf.to_container(cfg, resolve=True)
    memory = replay_memory(cfg)
    if not rundir.final_file(run_dir, kind).exists():  # (a finished run needs no memory)
        make_source(cfg.distractors)  # a bad video input is named first (cached for the envs)
        check_memory(memory)  # before anything is written or built
    with rundir.tracked(run_dir):
        if rundir.prepare(run_dir, resolved, kind) == "done":
            print(f"seex {kind}: {run_dir} already holds a finished run; nothing to do")
            return json.loads(rundir.final_file(run_dir, kind).read_text())
        run = make_run(cfg, run_dir, resolved, kind, source, capacity=memory.steps)
        print(memory.line(kind), file=sys.stderr)
        print(f"seex {kind}: precision {cfg.agent.precision} ({reason})", file=sys.stderr)
        run.logger.header(run.counters.frame, {"machine": describe(device(cfg.device)),
                                               "precision": cfg.agent.precision,
                                               "precision_reason": reason,
                                               "replay": memory.as_dict()})
        return _train(cfg, run, phase, kind)


def resolve_precision(cfg) -> str:
    """Set ``cfg.agent.precision`` to what this machine computes in (``auto`` resolved by
    :func:`seex.machine.resolve_precision`; ``precision_auto`` remembers that it was ``auto``,
    so that a resumed run or a snapshot loaded elsewhere resolves it again); returns why."""
    from seex.machine import resolve_precision as resolve

    cfg.agent.precision_auto = cfg.agent.precision == "auto"
    cfg.agent.precision, reason = resolve(cfg.agent.precision, device(cfg.device))
    return reason


def make_run(cfg, run_dir: Path, resolved: dict, kind: str, source: Snapshot | None = None,
             capacity: int | None = None):
    """The :class:`~seex.run.loop.Run` of a command: agent (with the snapshot's weights when
    fine-tuning), environments, replay (``capacity`` steps in memory,
    :func:`seex.run.estimate.replay_memory`; ``None``: grown as needed) and RNGs, restored from
    the newest checkpoint if there is one (the logger comes last, at the restored position)."""
    import numpy as np
    import torch
    from omegaconf import OmegaConf

    from seex.envs import make_env, options_of
    from seex.replay import Replay
    from seex.run import checkpoint
    from seex.run.loop import Run
    from seex.run.workers import EnvPool, EnvSpec

    if int(cfg.envs) < 1:
        raise SeexError(f"envs={cfg.envs} must be >= 1 (environment worker processes)")
    # the evaluation env is built first, in this process: bad task or video input fails here,
    # before any worker starts or any file is written
    eval_env = make_env(cfg.task, distractors=cfg.distractors, seed=int(cfg.seed) + 10_000,
                        render=cfg.render, **options_of(cfg))
    torch.manual_seed(int(cfg.seed))  # the same seed builds the same initial weights
    agent = build_agent(cfg.agent, eval_env, cfg.device)
    if source is not None:
        transfer(agent, source, critic=bool(cfg.transfer_critic))
    rundir.write_config(run_dir, resolved)
    specs = [EnvSpec(cfg.task, cfg.distractors, int(cfg.seed) + i, cfg.render, cfg.boundary)
             for i in range(int(cfg.envs))]
    env = EnvPool(specs)
    try:
        data = checkpoint.latest_checkpoint(run_dir / "checkpoints")
        episodes = int(data["replay"]["episodes"]) if data is not None else 0
        run = Run(cfg=cfg, run_dir=run_dir, agent=agent, env=env, eval_env=eval_env,
                  replay=Replay(run_dir / "replay", length=cfg.agent.batch_length,
                                seed=cfg.seed, capacity=capacity or None, episodes=episodes),
                  logger=None, action_repeat=env.action_repeat,
                  rng=np.random.default_rng(int(cfg.seed)),
                  shift_generator=torch.Generator().manual_seed(int(cfg.seed)),
                  snapshot_data=lambda: {"config": OmegaConf.to_yaml(resolved), "kind": kind})
        _restore_or_start(run, kind, resolved, data)
    except BaseException:
        env.close()
        raise
    return run


def _restore_or_start(run, kind: str, resolved: dict, data: dict | None) -> None:
    """Restore ``run`` from its newest checkpoint ``data``, or clear what an unfinished first
    attempt left (evaluations; its replay episodes were left out when the replay was opened);
    then open its logger at the restored position."""
    from seex.run.loop import restore

    run_dir = run.run_dir
    if data is not None:
        restore(run, data)
        rundir.truncate_jsonl(run_dir / "eval.jsonl", run.counters.frame)
        print(f"seex {kind}: resuming {run_dir} at frame {run.counters.frame}", file=sys.stderr)
    else:
        (run_dir / "eval.jsonl").unlink(missing_ok=True)
    run.logger = _logger(run.cfg, run_dir, data, resolved, kind)


def _train(cfg, run, phase, kind: str) -> dict[str, Any]:
    from seex.run.logger import progress_bar
    from seex.run.loop import train

    rundir.mark_running(run.run_dir)
    try:
        with progress_bar(cfg.logger.progress, phase, run.counters) as bar:
            run.progress = bar
            train(run, phase)
        result = _result(cfg, run, kind)
        write_json(rundir.final_file(run.run_dir, kind), result)
        return result
    finally:
        try:
            run.logger.close()
        finally:
            run.env.close()


def _result(cfg, run, kind: str) -> dict[str, Any]:
    """``done.json`` of a pre-training run, ``result.json`` of a fine-tuning run."""
    c = run.counters
    common = {"agent": cfg.agent.name, "task": cfg.task, "distractors": cfg.distractors,
              "seed": int(cfg.seed)}
    if kind == "pretrain":
        return {**common, "frames": c.frame, "updates": c.updates,
                "episodes": run.replay.episodes + run.replay.evicted,
                "replay": {"steps": run.replay.steps, "bytes": run.replay.nbytes},
                "snapshots": sorted(p.name for p in (run.run_dir / "snapshots").glob("*.pt"))}
    last = read_jsonl(run.run_dir / "eval.jsonl")[-1]
    return {**common, "pretrain_frames": int(cfg.pretrain_frames), "finetune_frames": c.frame,
            "return_mean": last["return_mean"], "return_std": last["return_std"],
            "normalized_score": last["normalized_score"], "snapshot": str(cfg.snapshot),
            "render": cfg.render, "preset": cfg.preset_name}


def _logger(cfg, run_dir: Path, data: dict | None, resolved: dict, kind: str):
    from seex.run.logger import Logger, wandb_settings

    position = data["logger"]["position"] if data else None
    frame = data["counters"]["frame"] if data else 0
    wandb = wandb_settings(cfg, kind) if cfg.logger.wandb else None
    return Logger(run_dir, tensorboard=cfg.logger.tensorboard, wandb=wandb,
                  position=position, frame=frame, config=resolved)


# ------------------------------------------------------------------------------- configs
def finetune_config(cfg, source, given: list[str] = ()):
    """The fine-tuning config: the snapshot's agent with the ``agent.*`` options of ``given``
    (the command line's overrides) on top, and what carries over from the pre-training run."""
    from omegaconf import OmegaConf

    from seex.agent import AgentConfig
    from seex.envs import options_of

    keys = [key for key in _keys(given) if key.startswith("agent.")]
    options = OmegaConf.from_dotlist([])
    for key in keys:
        OmegaConf.update(options, key[len("agent."):], OmegaConf.select(cfg, key), merge=False)
    saved = OmegaConf.to_container(source.agent, resolve=True)
    saved = rundir.with_former_defaults(saved, "agent.")
    merged = OmegaConf.merge(OmegaConf.structured(AgentConfig), saved, options)
    if merged.precision_auto and "agent.precision" not in keys:
        merged.precision = "auto"  # resolved again on this machine
    cfg = OmegaConf.merge(cfg, {"agent": merged})
    OmegaConf.set_struct(cfg, False)
    cfg.distractors = cfg.distractors or source.distractors
    cfg.boundary = cfg.boundary or options_of(source).get("boundary", "")
    # the pre-training run's fDA switch and ablation carry over (Fig. 6a's fDA runs)
    cfg.augment.finetune = bool(cfg.augment.finetune or source.augment.finetune)
    if cfg.ablation_name == "none":
        cfg.ablation_name = source.ablation_name
    cfg.pretrain_frames = int(source.frame)
    if cfg.seed < 0:
        cfg.seed = int(source.seed)
    cfg.pretrain_task = source.task
    if not cfg.run_dir:  # below the pre-training run; relative if the snapshot's path is
        source_run = os.path.normpath(os.path.join(cfg.snapshot, "..", ".."))
        cfg.run_dir = str(Path(source_run) / "finetune" / f"{cfg.task}-f{source.frame}-s{cfg.seed}")
    return cfg


def _keys(given: list[str]) -> list[str]:
    """The keys of ``key=value`` overrides (``+key=value`` included)."""
    return [o.split("=", 1)[0].lstrip("+") for o in given if "=" in o]


def _check_common(cfg) -> None:
    if int(cfg.frames) <= 0:
        raise SeexError(f"frames={cfg.frames} must be a positive number of frames")
    if int(cfg.frames) < int(cfg.train.seed_frames):
        raise SeexError(f"frames={cfg.frames} is smaller than train.seed_frames="
                        f"{cfg.train.seed_frames}: the run would end before its first update; "
                        "give more frames or fewer train.seed_frames")
    from seex.envs import check_task

    check_task(cfg.task)
    if cfg.logger.wandb:
        from seex.run.logger import require_wandb

        require_wandb()


# --------------------------------------------------------------------------- env-preview
@dataclass
class PreviewConfig:
    """``seex env-preview``: a PNG strip of frames (top) and ground-truth masks (bottom)."""

    task: str = opt("walker_walk", "task; `seex tasks` lists them")
    distractors: str = opt("driving", "none | driving | random | a folder of videos")
    out: str = opt("preview.png", "PNG file to write")
    steps: int = opt(8, "frames in the strip (random actions)")
    seed: int = opt(0, "episode seed")
    render: str = opt("paper", "paper | fast")


def env_preview(argv: list[str]) -> None:
    """Write the strip and say which GL backend rendered it."""
    if wants_help(argv):
        print(help_text("env-preview", PreviewConfig))
        return
    cfg = parse(PreviewConfig, argv, "env-preview")
    if cfg.steps <= 0:
        raise SeexError(f"steps={cfg.steps} must be > 0")
    from seex.envs.preview import write_preview

    path = write_preview(cfg.out, task=cfg.task, distractors=cfg.distractors, steps=cfg.steps,
                         seed=cfg.seed, render=cfg.render)
    print(f"wrote {path} ({cfg.task}, distractors={cfg.distractors}, render={cfg.render}, "
          f"GL backend: {_backend(cfg.task)})")


def _backend(task: str) -> str:
    from seex.envs import domain_of

    if domain_of(task) == "toy":
        return "none (NumPy)"
    from seex.envs.gl import gl_backend

    return gl_backend()

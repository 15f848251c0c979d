"""Pre-training, fine-tuning and evaluation: build a :class:`~seex.run.loop.Run`, resume it,
run the one loop with the phase's configuration, and write the run's result files.

Run directory layout::

    run_dir/
      config.yaml        the resolved config (a re-run with another config is refused)
      metrics.jsonl      one line per log step (`frame` + namespaced keys)
      tb/                TensorBoard event files
      replay/            finished episodes (*.npz), reloaded on resume
      checkpoints/       ckpt_<frame>.pt, the last two (resume)
      snapshots/         snapshot_<frame>.pt (pre-training: the configured frames + the end;
                         fine-tuning: the end)
      media/             reconstruction strips (PNG)
      eval.jsonl         fine-tuning: one line per evaluation
      result.json        fine-tuning: the run's score; done.json for pre-training
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

from seex.errors import SeexError
from seex.run.sweep import mark_finished, mark_running

#: Keys that may differ when a run directory is re-used (they do not change the run).
VOLATILE = ("debug", "device", "logger.progress")
#: State-dict prefixes that fine-tuning copies from a pre-training snapshot.
TRANSFER = ("world_model.endo.", "world_model.exo.", "world_model.mixer.", "behavior.actor.")
CRITIC = ("behavior.critic.", "behavior.critic_target.")


# ------------------------------------------------------------------------------ commands
def pretrain(cfg) -> dict[str, Any]:
    """``seex pretrain``: reward-free pre-training (REFERENCE.md §1)."""
    from seex.envs import domain_of
    from seex.run.loop import Phase

    _check_common(cfg)
    cfg.agent.domain = domain_of(cfg.task)  # picks the domain's Exo-Rec α (REFERENCE.md §4)
    if cfg.reward not in ("intrinsic", "extrinsic", "none"):
        raise SeexError(f"reward={cfg.reward!r} is not one of intrinsic, extrinsic, none")
    phase = Phase("pretrain", int(cfg.frames), reward=cfg.reward, seed_policy="random",
                  snapshots=[int(s) for s in cfg.snapshots if 0 < int(s) <= int(cfg.frames)])
    return _execute(cfg, phase, Path(cfg.run_dir), kind="pretrain")


def finetune(cfg) -> dict[str, Any]:
    """``seex finetune``: fine-tune a snapshot with the task's reward; writes result.json."""
    from seex.run.loop import Phase

    source = snapshot_config(cfg.snapshot)
    if source.get("kind") != "pretrain":
        raise SeexError(f"{cfg.snapshot} is a {source.get('kind')} snapshot; fine-tune a "
                        "pre-training snapshot (run_dir/snapshots/ of `seex pretrain`)")
    _check_common(cfg)
    from seex.envs import domain_of

    if domain_of(cfg.task) != domain_of(source.task):
        raise SeexError(f"{cfg.snapshot} was pre-trained on {source.task} (domain "
                        f"{domain_of(source.task)}); fine-tune it on a task of that domain, not "
                        f"{cfg.task}")
    cfg = _finetune_config(cfg, source)
    phase = Phase("finetune", int(cfg.frames), reward="extrinsic", seed_policy="agent",
                  evaluate=True)
    return _execute(cfg, phase, Path(cfg.run_dir), kind="finetune")


def evaluate(cfg) -> dict[str, Any]:
    """``seex eval``: returns of any snapshot on any task / distractor set."""
    from seex.envs import check_task
    from seex.run import checkpoint
    from seex.run.loop import run_episodes, score

    data = checkpoint.load(cfg.snapshot)
    source = snapshot_config(cfg.snapshot, data)
    task = cfg.task or source.task
    check_task(task)
    distractors = cfg.distractors or source.distractors
    if cfg.episodes <= 0:
        raise SeexError(f"episodes={cfg.episodes} must be > 0")
    render = cfg.render or source.render
    env = make_task_env(task, distractors, int(cfg.seed), render)
    agent = build_agent(source, env, cfg.device)
    load_weights(agent, data["agent"], prefixes=("",))
    returns = run_episodes(agent, env, int(cfg.episodes), seed=int(cfg.seed))
    result = {"snapshot": str(cfg.snapshot), "agent": source.agent.name, "task": task,
              "distractors": distractors, "render": render, "episodes": int(cfg.episodes),
              "returns": returns, **score(returns, task, int(cfg.top_k))}
    print(json.dumps({k: v for k, v in result.items() if k != "returns"}, indent=1))
    if cfg.out:
        _write_json(Path(cfg.out), result)
    return result


# ------------------------------------------------------------------------- the execution
def _execute(cfg, phase, run_dir: Path, kind: str) -> dict[str, Any]:
    """Run a phase in ``run_dir``, keeping the marks ``seex sweep status`` reads up to date."""
    try:
        result = _execute_run(cfg, phase, run_dir, kind)
    except Exception as error:
        if (run_dir / "config.yaml").is_file():  # a seex run: status reports it as failed
            mark_finished(run_dir, error)
        raise
    except BaseException:  # interrupted (Ctrl-C, SLURM signal): resumable, not failed
        if (run_dir / "running.json").is_file():
            mark_finished(run_dir)
        raise
    if (run_dir / "running.json").is_file():
        mark_finished(run_dir)
    return result


def _execute_run(cfg, phase, run_dir: Path, kind: str) -> dict[str, Any]:
    from omegaconf import OmegaConf

    from seex.run import checkpoint
    from seex.run.loop import Run, restore, train

    resolved = OmegaConf.to_container(cfg, resolve=True)
    status = _prepare(run_dir, resolved, kind)
    if status == "done":
        print(f"seex {kind}: {run_dir} already holds a finished run; nothing to do")
        return json.loads(_final_file(run_dir, kind).read_text())
    if int(cfg.envs) < 1:
        raise SeexError(f"envs={cfg.envs} must be >= 1 (environment worker processes)")
    # the evaluation env is built first, in this process: bad task or video input fails here,
    # before any worker starts or any file is written
    eval_env = make_task_env(cfg.task, cfg.distractors, int(cfg.seed) + 10_000, cfg.render)
    agent = build_agent(cfg, eval_env, cfg.device)
    if kind == "finetune":
        _transfer(agent, cfg)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(resolved))
    from seex.replay import Replay
    from seex.run.workers import EnvPool, EnvSpec

    specs = [EnvSpec(cfg.task, cfg.distractors, int(cfg.seed) + i, cfg.render)
             for i in range(int(cfg.envs))]
    env = EnvPool(specs)
    run = Run(cfg=cfg, run_dir=run_dir, agent=agent, env=env, eval_env=eval_env,
              replay=Replay(run_dir / "replay", length=cfg.agent.batch_length, seed=cfg.seed),
              logger=None, action_repeat=env.action_repeat,
              rng=np.random.default_rng(int(cfg.seed)),
              shift_generator=torch.Generator().manual_seed(int(cfg.seed)),
              snapshot_data=lambda: {"config": OmegaConf.to_yaml(resolved), "kind": kind})
    data = checkpoint.latest_checkpoint(run_dir / "checkpoints")
    if data is not None:
        restore(run, data)
        _truncate_jsonl(run_dir / "eval.jsonl", run.counters.frame)
        print(f"seex {kind}: resuming {run_dir} at frame {run.counters.frame}", file=sys.stderr)
    else:
        run.replay.truncate(0)
        (run_dir / "eval.jsonl").unlink(missing_ok=True)
    run.logger = _logger(cfg, run_dir, data, resolved)
    mark_running(run_dir)
    try:
        with _progress(cfg, phase, run) as bar:
            run.progress = bar
            train(run, phase)
        return _finish(cfg, run, kind)
    finally:
        run.logger.close()
        run.env.close()


def _prepare(run_dir: Path, resolved: dict, kind: str) -> str:
    """``new``, ``resume`` or ``done``; refuses a file or a run dir of another config."""
    if run_dir.exists() and not run_dir.is_dir():
        raise SeexError(f"run_dir={run_dir} is a file; give a folder path")
    saved = run_dir / "config.yaml"
    if not saved.exists():
        if run_dir.is_dir() and any(run_dir.iterdir()):
            raise SeexError(f"run_dir={run_dir} exists and is not a seex run (no config.yaml); "
                            "give an empty or new folder")
        return "new"
    from omegaconf import OmegaConf

    previous = OmegaConf.to_container(OmegaConf.load(saved), resolve=True)
    changed = sorted(_differences(previous, resolved))
    if changed:
        shown = ", ".join(changed[:6]) + (" ..." if len(changed) > 6 else "")
        raise SeexError(f"run_dir={run_dir} holds a run with another config (differs in: {shown});"
                        " use a new run_dir, or the same options to resume it")
    return "done" if _final_file(run_dir, kind).exists() else "resume"


def _differences(a: Any, b: Any, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in set(a) | set(b):
            path = f"{prefix}{key}"
            if path not in VOLATILE:
                out += _differences(a.get(key), b.get(key), path + ".")
        return out
    return [] if a == b else [prefix.rstrip(".")]


def _final_file(run_dir: Path, kind: str) -> Path:
    return run_dir / ("result.json" if kind == "finetune" else "done.json")


def _finish(cfg, run, kind: str) -> dict[str, Any]:
    c = run.counters
    if kind == "pretrain":
        result = {"agent": cfg.agent.name, "task": cfg.task, "distractors": cfg.distractors,
                  "seed": int(cfg.seed), "frames": c.frame, "updates": c.updates,
                  "episodes": run.replay.episodes,
                  "snapshots": sorted(p.name for p in (run.run_dir / "snapshots").glob("*.pt"))}
    else:
        last = json.loads((run.run_dir / "eval.jsonl").read_text().splitlines()[-1])
        result = {"agent": cfg.agent.name, "task": cfg.task, "distractors": cfg.distractors,
                  "seed": int(cfg.seed), "pretrain_frames": int(cfg.pretrain_frames),
                  "finetune_frames": c.frame, "return_mean": last["return_mean"],
                  "return_std": last["return_std"], "normalized_score": last["normalized_score"],
                  "snapshot": str(cfg.snapshot), "render": cfg.render,
                  "preset": cfg.preset_name}
    _write_json(_final_file(run.run_dir, kind), result)
    return result


# ------------------------------------------------------------------------------- helpers
def snapshot_config(path: str, data: dict | None = None):
    """The resolved config stored in a snapshot, with its ``kind`` (pretrain / finetune)."""
    from omegaconf import OmegaConf

    from seex.run import checkpoint

    data = data if data is not None else checkpoint.load(path)
    if "config" not in data or "kind" not in data:
        raise SeexError(f"{path} is a checkpoint without a config; give a snapshot "
                        "(run_dir/snapshots/snapshot_<frame>.pt)")
    cfg = OmegaConf.create(data["config"])
    cfg.kind = data["kind"]
    cfg.frame = int(data.get("frame", 0))
    return cfg


def _finetune_config(cfg, source):
    """The fine-tuning config: the snapshot's agent, plus the agent.* options given here."""
    from omegaconf import OmegaConf

    from seex.run.config import AgentConfig

    schema = OmegaConf.structured(AgentConfig)
    merged = OmegaConf.merge(schema, source.agent, _given_agent_options(cfg, schema))
    cfg = OmegaConf.merge(cfg, {"agent": merged})
    OmegaConf.set_struct(cfg, False)
    cfg.distractors = cfg.distractors or source.distractors
    # the pre-training run's fDA switch and ablation carry over (Fig. 6a's fDA runs)
    cfg.augment.finetune = bool(cfg.augment.finetune or source.augment.finetune)
    if cfg.ablation_name == "none":
        cfg.ablation_name = source.ablation_name
    cfg.pretrain_frames = int(source.frame)
    if cfg.seed < 0:
        cfg.seed = int(source.seed)
    cfg.pretrain_task = source.task
    if not cfg.run_dir:
        cfg.run_dir = str(Path(cfg.snapshot).resolve().parent.parent / "finetune" /
                          f"{cfg.task}-f{source.frame}-s{cfg.seed}")
    return cfg


def _given_agent_options(cfg, schema) -> dict:
    """The ``agent.*`` values of ``cfg`` that differ from what its preset alone gives, i.e. the
    options given on the command line; they apply on top of the snapshot's agent."""
    from omegaconf import OmegaConf

    from seex.run.hydra_app import CONFIG_DIR

    preset = OmegaConf.load(CONFIG_DIR / "preset" / f"{cfg.preset_name}.yaml")
    base = OmegaConf.to_container(OmegaConf.merge(schema, preset.get("agent", {})))
    given = OmegaConf.to_container(cfg.agent)
    return OmegaConf.from_dotlist([f"{k}={v}" for k in _differences(base, given)
                                   for v in [OmegaConf.select(cfg.agent, k)]])


def _check_common(cfg) -> None:
    if int(cfg.frames) <= 0:
        raise SeexError(f"frames={cfg.frames} must be a positive number of frames")
    from seex.envs import check_task

    check_task(cfg.task)


def make_task_env(task: str, distractors: str, seed: int, render: str):
    from seex.envs import make_env

    return make_env(task, distractors=distractors, seed=seed, render=render)


def _device(name: str) -> str:
    import torch

    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    return name


def build_agent(cfg, env, device: str):
    from omegaconf import OmegaConf

    from seex.agent import make_agent
    from seex.agent.config import AgentConfig

    agent_cfg = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(AgentConfig), cfg.agent))
    return make_agent(agent_cfg, action_dim=env.action_space.shape[0], device=_device(device))


def load_weights(agent, weights: dict, prefixes: tuple[str, ...]) -> dict[str, list[str]]:
    """Copy the entries of ``weights`` whose key starts with one of ``prefixes`` into ``agent``.

    Returns:
        ``{"loaded": [...], "missing": [...], "unexpected": [...]}`` key lists: ``missing`` are
        agent keys under the prefixes that ``weights`` lacks, ``unexpected`` the reverse.

    Raises:
        SeexError: when a copied tensor's shape differs (an incompatible snapshot).
    """
    state = agent.state_dict()
    wanted = [k for k in state if k.startswith(prefixes) and not k.startswith("optim")]
    given = [k for k in weights if k.startswith(prefixes) and not k.startswith("optim")]
    for key in set(wanted) & set(given):
        if tuple(state[key].shape) != tuple(weights[key].shape):
            raise SeexError(f"the snapshot is incompatible with this agent: {key} has shape "
                            f"{tuple(weights[key].shape)}, the agent expects "
                            f"{tuple(state[key].shape)}")
        state[key] = weights[key]
    agent.load_state_dict(state)
    return {"loaded": sorted(set(wanted) & set(given)),
            "missing": sorted(set(wanted) - set(given)),
            "unexpected": sorted(set(given) - set(wanted))}


def _transfer(agent, cfg) -> None:
    from seex.run import checkpoint

    data = checkpoint.load(cfg.snapshot)
    prefixes = TRANSFER + (CRITIC if cfg.transfer_critic else ())
    report = load_weights(agent, data["agent"], prefixes)
    if not report["loaded"]:
        raise SeexError(f"{cfg.snapshot} shares no weights with agent={cfg.agent.name}; it comes "
                        "from an incompatible agent")
    for kind in ("missing", "unexpected"):
        if report[kind]:
            print(f"seex finetune: {kind} keys when transferring: {', '.join(report[kind])}",
                  file=sys.stderr)


def _logger(cfg, run_dir: Path, data: dict | None, resolved: dict):
    from seex.run.logger import Logger

    position = data["logger"]["position"] if data else None
    frame = data["counters"]["frame"] if data else 0
    return Logger(run_dir, tensorboard=cfg.logger.tensorboard, wandb=cfg.logger.wandb,
                  position=position, frame=frame, config=resolved)


def _truncate_jsonl(path: Path, frame: int) -> None:
    if path.exists():
        lines = [line for line in path.read_text().splitlines()
                 if line.strip() and json.loads(line)["frame"] <= frame]
        path.write_text("".join(line + "\n" for line in lines))


def _write_json(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    tmp.replace(path)


class _progress:
    """A tqdm bar over frames showing fps, ETA and the last episode return."""

    def __init__(self, cfg, phase, run):
        self.enabled, self.total, self.start = cfg.logger.progress, phase.frames, run.counters.frame
        self.name = phase.name

    def __enter__(self):
        if not self.enabled:
            return lambda counters, info: None
        from tqdm import tqdm

        self.bar = tqdm(total=self.total, initial=self.start, unit="frame", desc=self.name,
                        dynamic_ncols=True, mininterval=1.0, file=sys.stderr)

        def update(counters, info):
            self.bar.update(counters.frame - self.bar.n)
            if "return" in info:
                self.bar.set_postfix(ret=f"{info['return']:.1f}", upd=counters.updates)

        return update

    def __exit__(self, *exc):
        if self.enabled:
            self.bar.close()
        return False

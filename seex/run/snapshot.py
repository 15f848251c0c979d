"""Snapshots: open one, read the config it was written with, build its agent, load or transfer
its weights. Every command that reads a snapshot goes through :func:`open_snapshot`.

A snapshot (``run_dir/snapshots/snapshot_<frame>.pt``, :mod:`seex.run.checkpoint`) holds the
agent's weights (no optimiser state), the resolved config of the run that wrote it, its
``kind`` (``pretrain`` or ``finetune``) and its frame.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from seex.errors import SeexError
from seex.run.rundir import with_former_defaults

#: State-dict prefixes that fine-tuning copies from a pre-training snapshot; ``updates`` is the
#: agent's update counter, which drives the schedules (Exo-Rec's delay and ramp, KL weights).
TRANSFER = ("world_model.endo.", "world_model.exo.", "world_model.mixer.", "behavior.actor.",
            "updates")
CRITIC = ("behavior.critic.", "behavior.critic_target.")


@dataclass
class Snapshot:
    """An opened snapshot.

    Attributes:
        path: the file.
        weights: the agent's state dict.
        config: the resolved config of the run that wrote it (an OmegaConf ``DictConfig``),
            with ``kind`` and ``frame`` added.
    """

    path: Path
    weights: dict[str, Any]
    config: Any

    @property
    def kind(self) -> str:
        """``pretrain`` or ``finetune``."""
        return str(self.config.kind)

    @property
    def frame(self) -> int:
        """The frame it was written at."""
        return int(self.config.frame)

    def env(self, task: str = "", distractors: str = "", seed: int = 0, render: str = ""):
        """An environment for this snapshot's agent (empty arguments: the snapshot's own).

        Raises:
            SeexError: an unknown task, or a task of another domain than the snapshot's.
        """
        from seex.envs import check_task, domain_of, make_env, options_of

        task = task or self.config.task
        check_task(task)
        if domain_of(task) != domain_of(self.config.task):
            raise SeexError(f"{self.path} was trained on {self.config.task}; give a task of the "
                            f"{domain_of(self.config.task)} domain, not {task}")
        return make_env(task, distractors=distractors or self.config.distractors, seed=seed,
                        render=render or self.config.render, **options_of(self.config))

    def agent(self, env, device: str = "auto"):
        """The snapshot's agent for ``env``, with every weight loaded, in eval mode."""
        agent = build_agent(self.config.agent, env, device)
        load_weights(agent, self.weights, prefixes=("",))
        return agent.eval()


def open_snapshot(path: str | Path, kind: str | None = None) -> Snapshot:
    """Read a snapshot file.

    Args:
        path: the ``.pt`` file.
        kind: if given, the kind it must be (``pretrain`` for fine-tuning).

    Raises:
        SeexError: a missing, unreadable or foreign file, a checkpoint instead of a snapshot,
            or a snapshot of another kind.
    """
    from omegaconf import OmegaConf

    from seex.run import checkpoint

    path = Path(path)
    if not path.is_file():
        raise SeexError(f"snapshot {path} does not exist; give a run_dir/snapshots/*.pt file")
    data = checkpoint.load(path)
    if "config" not in data or "kind" not in data:
        raise SeexError(f"{path} is a checkpoint without a config; give a snapshot "
                        "(run_dir/snapshots/snapshot_<frame>.pt)")
    config = OmegaConf.create(data["config"])
    config.kind = data["kind"]
    config.frame = int(data.get("frame", 0))
    if kind is not None and config.kind != kind:
        raise SeexError(f"{path} is a {config.kind} snapshot; fine-tune a pre-training "
                        "snapshot (run_dir/snapshots/ of `seex pretrain`)")
    return Snapshot(path=path, weights=data["agent"], config=config)


def device(name: str) -> str:
    """A torch device name; ``auto`` is CUDA when there is one, else the CPU."""
    if name != "auto":
        return name
    import torch

    return "cuda" if torch.cuda.is_available() else "cpu"


def build_agent(agent_config: Any, env, device_name: str = "auto"):
    """A fresh agent from a run config's ``agent`` section for ``env``'s action space (an
    option the section lacks takes its :data:`~seex.run.rundir.FORMER_DEFAULTS` value, if it
    has one, else its default)."""
    from omegaconf import OmegaConf

    from seex.agent import AgentConfig, make_agent

    saved = agent_config if isinstance(agent_config, dict) else OmegaConf.to_container(
        agent_config, resolve=True)
    # a snapshot made before an option that changed the behaviour ran with its former value
    saved = with_former_defaults(saved, "agent.")
    config = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(AgentConfig), saved))
    check_images(config.world_model.image_size, env.observation_space)
    if config.precision_auto:  # the run chose its precision from its machine: so does this one
        config.precision = "auto"
    return make_agent(config, action_dim=env.action_space.shape[0], device=device(device_name))


def check_images(size: int, space) -> None:
    """Raise a :class:`SeexError` unless the observation ``space``'s images are ``size × size``
    RGB (``agent.world_model.image_size``, first checked to be a size the nets take)."""
    from seex.nets.image import check_image_size

    check_image_size(size, "agent.world_model.image_size")
    shape = tuple(space["image"].shape)
    if shape != (size, size, 3):
        raise SeexError(f"agent.world_model.image_size={size} does not match the environment's "
                        f"{shape[0]} × {shape[1]} images (seex's environments render 64 × 64 "
                        f"only); leave agent.world_model.image_size at {shape[0]}")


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


def transfer(agent, snapshot: Snapshot, critic: bool = False) -> dict[str, list[str]]:
    """Fine-tuning's start: copy :data:`TRANSFER` (and :data:`CRITIC` if ``critic``) from a
    pre-training snapshot; missing and unexpected keys are reported on stderr.

    Raises:
        SeexError: when the snapshot shares no weights with ``agent``.
    """
    report = load_weights(agent, snapshot.weights, TRANSFER + (CRITIC if critic else ()))
    if not report["loaded"]:
        raise SeexError(f"{snapshot.path} shares no weights with agent={agent.config.name}; it "
                        "comes from an incompatible agent")
    for kind in ("missing", "unexpected"):
        if report[kind]:
            print(f"seex finetune: {kind} keys when transferring: {', '.join(report[kind])}",
                  file=sys.stderr)
    return report

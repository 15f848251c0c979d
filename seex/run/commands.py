"""The small commands: ``seex env-preview`` and ``seex analyze <analysis>``.

They take ``key=value`` options checked against a dataclass, like the Hydra commands: an unknown
key or a wrong type is one error line that lists the valid keys.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from seex.analysis.commands import ANALYSIS_COMMANDS
from seex.errors import SeexError
from seex.run.config import opt


@dataclass
class PreviewConfig:
    """``seex env-preview``: a PNG strip of frames (top) and ground-truth masks (bottom)."""

    task: str = opt("walker_walk", "task; `seex tasks` lists them")
    distractors: str = opt("driving", "none | driving | random | a folder of videos")
    out: str = opt("preview.png", "PNG file to write")
    steps: int = opt(8, "frames in the strip (random actions)")
    seed: int = opt(0, "episode seed")
    render: str = opt("paper", "paper | fast")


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


def parse(schema: type, argv: list[str], command: str):
    """``key=value`` arguments → a validated instance of ``schema``."""
    from omegaconf import OmegaConf

    from seex.run.config import valid_keys
    from seex.run.hydra_app import _unknown_key

    keys = valid_keys(schema)
    for item in argv:
        if "=" not in item:
            raise SeexError(f"argument {item!r} is not key=value; `seex {command} --help` lists "
                            "the options")
        if item.split("=", 1)[0] not in keys:
            raise SeexError(_unknown_key(command, item.split("=", 1)[0], keys))
    try:
        merged = OmegaConf.merge(OmegaConf.structured(schema), OmegaConf.from_dotlist(argv))
        return OmegaConf.to_object(merged)
    except Exception as error:
        from seex.run.hydra_app import _one_line

        raise SeexError(_one_line(error)) from None


def _help(schema: type, command: str) -> str:
    from seex.run.config import option_help

    rows = [f"  {k:<22}{h} [default: {d}]" for k, d, h in option_help(schema())]
    return "\n".join([f"usage: seex {command} [key=value ...]", "", schema.__doc__.strip(), "",
                      *rows])


def env_preview(argv: list[str]) -> None:
    """Write the strip and say which GL backend rendered it."""
    if any(a in ("-h", "--help") for a in argv):
        print(_help(PreviewConfig, "env-preview"))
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


ANALYSES = {"separation": SeparationConfig,
            **{name: schema for name, (schema, _) in ANALYSIS_COMMANDS.items()}}


def analyze(argv: list[str]) -> None:
    """``seex analyze <analysis> key=value ...``."""
    if not argv or argv[0] not in ANALYSES:
        given = argv[0] if argv else "nothing"
        raise SeexError(f"unknown analysis {given!r}; valid: {', '.join(ANALYSES)} "
                        "(e.g. `seex analyze separation snapshot=PATH`)")
    name, rest = argv[0], argv[1:]
    if any(a in ("-h", "--help") for a in rest):
        print(_help(ANALYSES[name], f"analyze {name}"))
        return
    cfg = parse(ANALYSES[name], rest, f"analyze {name}")
    result = separation(cfg) if name == "separation" else ANALYSIS_COMMANDS[name][1](cfg)
    print(json.dumps(result, indent=1))


def separation(cfg: SeparationConfig) -> dict:
    """Mask IoU, soft IoU, agent area and distractor IoU of a snapshot's world model."""
    from seex.analysis.separation import separation_report
    from seex.run import checkpoint, session

    if cfg.episodes <= 0:
        raise SeexError(f"episodes={cfg.episodes} must be > 0")
    if cfg.policy not in ("agent", "random"):
        raise SeexError(f"policy={cfg.policy!r} is not one of agent, random")
    data = checkpoint.load(cfg.snapshot)
    source = session.snapshot_config(cfg.snapshot, data)
    if source.agent.name != "seex":
        raise SeexError(f"{cfg.snapshot} is a {source.agent.name} snapshot; only the separated "
                        "world model (agent=seex) has a mask")
    task, distractors = cfg.task or source.task, cfg.distractors or source.distractors
    env = session.make_task_env(task, distractors, cfg.seed, source.render)
    agent = session.build_agent(source, env, cfg.device)
    session.load_weights(agent, data["agent"], prefixes=("",))
    scores = separation_report(agent, env, episodes=cfg.episodes, seed=cfg.seed,
                               policy=cfg.policy)
    result = {"snapshot": cfg.snapshot, "task": task, "distractors": distractors,
              "episodes": cfg.episodes, "policy": cfg.policy, **scores}
    if cfg.out:
        Path(cfg.out).parent.mkdir(parents=True, exist_ok=True)
        Path(cfg.out).write_text(json.dumps(result, indent=1) + "\n")
    return result

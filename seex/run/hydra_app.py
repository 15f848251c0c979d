"""Hydra front-end of ``seex pretrain | finetune | eval``.

A single run composes the config with Hydra's compose API (so every error becomes one line);
``-m``/``--multirun`` hands the same config to ``hydra.main`` so that Hydra's launchers (basic,
joblib, submitit) run the sweep. Either way the task function is the same.

Composition order: the typed schema (:mod:`seex.run.config`) ← ``agent=<name>``
(``seex/configs/agent/``) ← ``preset=<name>`` (``seex/configs/preset/``) ← overrides.
Hydra never changes the working directory and writes no files of its own.
"""

from __future__ import annotations

import difflib
import sys
from pathlib import Path

from seex.errors import SeexError

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"
GROUPS = ("agent", "preset", "ablation")
MULTIRUN_FLAGS = ("-m", "--multirun")


def run_command(command: str, argv: list[str]) -> None:
    """Parse ``argv`` (``key=value`` overrides) and run ``command``."""
    from seex.run.config import SCHEMAS

    schema = SCHEMAS[command]
    if any(a in ("-h", "--help") for a in argv):
        print(help_text(command, schema))
        return
    multirun = any(a in MULTIRUN_FLAGS for a in argv)
    overrides = [a for a in argv if a not in MULTIRUN_FLAGS]
    check_overrides(command, schema, overrides)
    if command == "finetune":
        overrides = _finetune_defaults(overrides)
    if multirun:
        _multirun(command, overrides)
    else:
        _task(command)(compose(command, overrides))


def compose(command: str, overrides: list[str]):
    """The resolved config of ``command`` with ``overrides`` (one-line errors)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    register()
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(str(CONFIG_DIR), version_base="1.3", job_name=command):
            return hydra_compose(config_name=command, overrides=overrides)
    except Exception as error:  # Hydra/OmegaConf composition and validation errors
        raise SeexError(_one_line(error)) from None


def register() -> None:
    """Register the structured schemas with Hydra's ConfigStore (idempotent)."""
    from hydra.core.config_store import ConfigStore

    from seex.run.config import SCHEMAS

    store = ConfigStore.instance()
    for name, schema in SCHEMAS.items():
        store.store(name=f"{name}_schema", node=schema)


def check_overrides(command: str, schema: type, overrides: list[str]) -> None:
    """Reject malformed overrides and unknown keys with the valid keys in the message."""
    from seex.run.config import valid_keys

    keys = valid_keys(schema)
    for item in overrides:
        if "=" not in item:
            raise SeexError(f"argument {item!r} is not key=value; `seex {command} --help` "
                            "lists the options")
        key = item.split("=", 1)[0].lstrip("+~")
        if key in GROUPS or key.startswith("hydra"):
            if command == "eval" and key in GROUPS:
                raise SeexError(f"'{key}' is not an option of seex eval: the snapshot "
                                "defines the agent and preset")
            continue
        if key not in keys:
            raise SeexError(_unknown_key(command, key, keys))


def _unknown_key(command: str, key: str, keys: list[str]) -> str:
    close = difflib.get_close_matches(key, keys, n=3, cutoff=0.6)
    hint = f"did you mean {' or '.join(close)}? " if close else ""
    prefix = key.rsplit(".", 1)[0] + "." if "." in key else ""
    level = sorted({k[len(prefix):].split(".")[0] for k in keys if k.startswith(prefix)})
    if not level:
        level = sorted({k.split(".")[0] for k in keys})
        prefix = ""
    return (f"unknown option '{key}'; {hint}valid options{' under ' + prefix if prefix else ''}: "
            f"{', '.join(level)} (`seex {command} --help` lists them all)")


def help_text(command: str, schema: type) -> str:
    """Every option of ``command`` with its default and help text."""
    from seex.run.config import option_help

    lines = [f"usage: seex {command} [-m] [key=value ...]", "", (schema.__doc__ or "").strip(), ""]
    if command != "eval":
        for group in GROUPS:
            choices = sorted(p.stem for p in (CONFIG_DIR / group).glob("*.yaml"))
            if choices:
                lines.append(f"  {group + '=<name>':<34}one of: {', '.join(choices)}")
    for key, default, text in option_help(schema()):
        lines.append(f"  {key:<34}{text} [default: {default}]")
    lines += ["", "  -m, --multirun                    sweep over comma-separated values "
                  "(Hydra launchers: hydra/launcher=joblib | submitit_slurm | submitit_local)"]
    return "\n".join(lines)


def _finetune_defaults(overrides: list[str]) -> list[str]:
    """Fine-tuning uses the pre-training run's preset unless ``preset=`` is given."""
    if any(o.split("=", 1)[0] == "preset" for o in overrides):
        return overrides
    snapshots = [o.split("=", 1)[1] for o in overrides if o.split("=", 1)[0] == "snapshot"]
    if not snapshots or "," in snapshots[0]:
        return overrides  # a sweep over snapshots: each job reads its own (see session)
    from seex.run.session import snapshot_config

    return [f"preset={snapshot_config(snapshots[0]).preset_name}", *overrides]


def _task(command: str):
    from seex.run import session

    return {"pretrain": session.pretrain, "finetune": session.finetune,
            "eval": session.evaluate}[command]


def _multirun(command: str, overrides: list[str]) -> None:
    import hydra

    register()
    task = _task(command)

    def job(cfg) -> None:
        try:
            task(cfg)
        except SeexError as error:  # one job's bad input must not end the sweep
            print(f"seex {command}: error: {error}", file=sys.stderr)
            raise

    sys.argv = [f"seex {command}", "--multirun", *overrides]
    hydra.main(config_path=str(CONFIG_DIR), config_name=command, version_base="1.3")(job)()


def _one_line(error: Exception) -> str:
    text = " ".join(str(error).split())
    cut = text.find(" full_key:")
    return text[:cut] if cut > 0 else text

"""Hydra front-end of ``seex pretrain | finetune | eval``.

A single run composes the config with Hydra's compose API (so every error becomes one line);
``-m``/``--multirun`` hands the same config to ``hydra.main`` so that Hydra's launchers (basic,
joblib, submitit) run the sweep. Either way the task function is the same.

Composition order: the typed schema (:mod:`seex.run.config`) ← ``agent=<name>``
(``seex/configs/agent/``) ← ``preset=<name>`` (``seex/configs/preset/``) ← overrides.
Hydra never changes the working directory and writes one file of its own, a multirun's
``multirun.yaml``: into the folder the sweep's run directories share (:func:`sweep_dir`), or
``hydra.sweep.dir`` if given.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from seex.agent.config import CONFIG_GROUPS
from seex.errors import SeexError
from seex.options import (
    check_key,
    check_required,
    help_text,
    one_line,
    unknown_key,
    wants_help,
)
from seex.run.config import SCHEMAS  # also registers the resolvers its run_dir templates use

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"
MULTIRUN_FLAGS = ("-m", "--multirun")


def run_command(command: str, argv: list[str]) -> None:
    """Parse ``argv`` (``key=value`` overrides) and run ``command``."""
    schema = SCHEMAS[command]
    if wants_help(argv):
        print(command_help(command, schema))
        return
    multirun = any(a in MULTIRUN_FLAGS for a in argv)
    overrides = [a for a in argv if a not in MULTIRUN_FLAGS]
    check_overrides(command, schema, overrides)
    check_required(command, schema, overrides)
    if command == "finetune":
        overrides = _finetune_defaults(overrides)
    if multirun:
        _multirun(command, overrides)
    else:
        _task(command)(compose(command, overrides), overrides)


def compose(command: str, overrides: list[str], hydra: bool = False):
    """The resolved config of ``command`` with ``overrides`` (one-line errors); ``hydra``: with
    Hydra's own ``hydra`` node (its launcher, sweep folder)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    register()
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(str(CONFIG_DIR), version_base="1.3", job_name=command):
            return hydra_compose(config_name=command, overrides=overrides,
                                 return_hydra_config=hydra)
    except Exception as error:  # Hydra/OmegaConf composition and validation errors
        raise SeexError(one_line(error)) from None


def register() -> None:
    """Register the structured schemas with Hydra's ConfigStore (idempotent)."""
    from hydra.core.config_store import ConfigStore

    store = ConfigStore.instance()
    for name, schema in SCHEMAS.items():
        store.store(name=f"{name}_schema", node=schema)


def check_overrides(command: str, schema: type, overrides: list[str]) -> None:
    """Reject malformed overrides and unknown keys with the valid keys in the message."""
    from seex.options import valid_keys

    keys = valid_keys(schema)
    for item in overrides:
        key = check_key(command, item, []).lstrip("+~")
        if key in CONFIG_GROUPS or key.startswith("hydra"):
            if command == "eval" and key in CONFIG_GROUPS:
                raise SeexError(f"'{key}' is not an option of seex eval: the snapshot "
                                "defines the agent and preset")
            continue
        if key not in keys:
            raise SeexError(unknown_key(command, key, keys))


def command_help(command: str, schema: type) -> str:
    """Every option of ``command`` with its default and help text, and the config groups."""
    groups = []
    if command != "eval":
        for group in CONFIG_GROUPS:
            choices = sorted(p.stem for p in (CONFIG_DIR / group).glob("*.yaml"))
            if choices:
                groups.append((f"{group}=<name>", f"one of: {', '.join(choices)}"))
    multirun = [("-m, --multirun", "sweep over comma-separated values (Hydra launchers: "
                 "hydra/launcher=joblib | submitit_local | submitit_slurm | slurm_gpu | "
                 "slurm_cpu)")]
    return help_text(command, schema, usage="[-m] [key=value ...]", before=groups,
                     after=multirun)


def _finetune_defaults(overrides: list[str]) -> list[str]:
    """Fine-tuning uses the pre-training run's preset unless ``preset=`` is given."""
    if any(o.split("=", 1)[0] == "preset" for o in overrides):
        return overrides
    snapshots = [o.split("=", 1)[1] for o in overrides if o.split("=", 1)[0] == "snapshot"]
    if not snapshots or "," in snapshots[0]:
        return overrides  # a sweep over snapshots: each job reads its own
    from seex.run.snapshot import open_snapshot

    return [f"preset={open_snapshot(snapshots[0]).config.preset_name}", *overrides]


def _task(command: str):
    """``task(cfg, overrides)`` of a command (fine-tuning applies the agent.* overrides on top
    of the snapshot's agent; pre-training checks the snapshot frames given)."""
    from seex.run import commands

    if command == "eval":
        return lambda cfg, overrides: commands.evaluate(cfg)
    return {"pretrain": commands.pretrain, "finetune": commands.finetune}[command]


def _multirun(command: str, overrides: list[str]) -> None:
    import hydra

    register()
    task = _task(command)

    def job(cfg) -> None:
        from hydra.core.hydra_config import HydraConfig

        from seex.run.estimate import listen

        hydra = HydraConfig.get()
        try:
            with listen(_time_limit_check(hydra.launcher)):
                task(cfg, list(hydra.overrides.task))  # this job's own values
        except SeexError as error:  # one job's bad input must not end the sweep
            print(f"seex {command}: error: {error}", file=sys.stderr)
            raise

    if not any(o.startswith("hydra.sweep.dir=") for o in overrides):
        overrides = [*overrides, f"hydra.sweep.dir={sweep_dir(command, overrides)}"]
    sys.argv = [f"seex {command}", "--multirun", *overrides]
    hydra.main(config_path=str(CONFIG_DIR), config_name=command, version_base="1.3")(job)()


def _time_limit_check(launcher):
    """A listener of the run's first estimate that prints one warning line when the job's time
    limit (a submitit launcher's ``timeout_min``) cannot hold the run even with its requeues
    (``max_num_timeout`` less the job's restarts so far, ``SLURM_RESTART_COUNT``)."""
    import time

    from seex.run.estimate import time_limit_warning

    start = time.time()
    restarts = int(os.environ.get("SLURM_RESTART_COUNT") or 0)

    def check(expected) -> None:
        limit = launcher.get("timeout_min")
        if not limit:
            return
        requeues = max(int(launcher.get("max_num_timeout") or 0) - restarts, 0)
        line = time_limit_warning(expected, float(limit), requeues, time.time() - start)
        if line:
            print(line, file=sys.stderr, flush=True)

    return check


def sweep_dir(command: str, overrides: list[str]) -> str:
    """The folder a sweep's run directories share: the fixed leading folders of ``run_dir``
    (``out`` for ``eval``) over its swept values; for fine-tuning into the default run_dir,
    the ``finetune`` folders of the snapshots' pre-training runs (or the folder those share).
    ``.`` when they share none."""
    values = dict(o.split("=", 1) for o in overrides if "=" in o)
    key = "out" if command == "eval" else "run_dir"
    if command == "finetune" and not values.get(key):
        paths = [os.path.normpath(os.path.join(s, "..", "..", "finetune"))
                 for s in values.get("snapshot", "").split(",") if s]
    else:
        template = values.get(key, getattr(SCHEMAS[command](), key))
        paths = [_fixed_folders(t) for t in template.split(",")]
    try:
        return os.path.commonpath(paths) or "." if paths else "."
    except ValueError:  # absolute and relative paths mixed
        return "."


def _fixed_folders(template: str) -> str:
    """The folders of a path template before its first ``${...}`` (a path without one: its
    parent folder, since the path itself is a run's)."""
    head = template.split("${", 1)[0]
    return (head.rpartition("/")[0] if "${" in template else os.path.dirname(template)) or "."

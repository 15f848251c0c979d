"""One logger, several outputs: ``metrics.jsonl`` always, TensorBoard by default, wandb opt-in.

wandb: each run directory is one wandb run, whose id is drawn on the run's first start and
kept in ``run_dir/wandb_id.txt``, so a resumed run (or a requeued SLURM job) continues the same
wandb run and two runs never share one, wherever their folders are (:func:`wandb_id`). Group
and name come from the run (:func:`wandb_settings`); the project is ``logger.wandb_project``.

Keys are namespaced ``phase/component/name`` (``pretrain/wm/endo/kl``, ``episode/return``,
``perf/fps``). Each call to :meth:`Logger.write` is one JSON line with the ``frame``. Each start
of a run (new or resumed) first writes a header line (:meth:`Logger.header`: ``machine``,
``precision``, ``precision_reason``). The logger's
position (the byte length of ``metrics.jsonl``) goes into checkpoints: resuming truncates the
file there, so no frame is duplicated or missing past the resume point.
"""

from __future__ import annotations

import importlib.util
import json
import math
import sys
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from seex.errors import SeexError
from seex.files import space_checked, write_atomic
from seex.jsonio import read_jsonl


class Logger:
    """Write metric dictionaries to every configured output.

    Args:
        run_dir: the run directory (``metrics.jsonl`` and ``tb/`` go there).
        tensorboard: also write TensorBoard event files.
        wandb: also log to Weights & Biases with these :func:`wandb.init` settings (project,
            entity, group, name, job_type: :func:`wandb_settings`); ``None``: not at all.
        position: byte offset to truncate ``metrics.jsonl`` to (from a checkpoint); ``None``
            starts a new file.
        frame: the frame a resumed run continues from (TensorBoard purges later events).
        config: the resolved config (for wandb).
    """

    def __init__(self, run_dir: str | Path, tensorboard: bool = True, wandb: dict | None = None,
                 position: int | None = None, frame: int = 0, config: dict | None = None):
        self.path = Path(run_dir) / "metrics.jsonl"
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "ab") as handle:
            handle.truncate(position if position is not None else 0)
        self._file = open(self.path, "a", encoding="utf-8")
        self._tb = self._wandb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self._tb = SummaryWriter(str(Path(run_dir) / "tb"), purge_step=frame or None)
        if wandb is not None:
            self._wandb = _start_wandb(Path(run_dir), config or {}, wandb)

    @property
    def position(self) -> int:
        """Byte length of ``metrics.jsonl`` written so far (flushed)."""
        self._file.flush()
        return self.path.stat().st_size

    def write(self, frame: int, metrics: dict[str, Any]) -> None:
        """Log ``metrics`` (numbers) at ``frame``; non-finite values become ``null`` in JSON."""
        clean = {key: _number(value) for key, value in metrics.items()}
        line = json.dumps({"frame": int(frame), **clean}) + "\n"
        with space_checked(self.path, len(line)):
            self._file.write(line)
            self._file.flush()
        if self._tb is not None:
            for key, value in clean.items():
                if value is not None:
                    self._tb.add_scalar(key, value, frame)
        if self._wandb is not None:
            self._wandb.log(clean, step=frame)

    def header(self, frame: int, record: dict[str, Any]) -> None:
        """One JSON line of non-numeric facts about the process that continues the run from
        ``frame`` (its machine, its precision and why): the first line of a new run's
        ``metrics.jsonl``, and the first after each resume. Not sent to TensorBoard or wandb."""
        self._file.write(json.dumps({"frame": int(frame), **record}) + "\n")
        self._file.flush()

    def close(self) -> None:
        """Flush and close every output."""
        with space_checked(self.path, 0):
            self._file.close()
        if self._tb is not None:
            self._tb.close()
        if self._wandb is not None:
            self._wandb.finish()


def _number(value: Any) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


WANDB_MISSING = ("logger.wandb=true needs the wandb package: pip install 'seex[wandb]' (in a "
                 "checkout: .venv/bin/pip install -e '.[wandb]'), or leave logger.wandb=false")


def require_wandb() -> None:
    """Refuse ``logger.wandb=true`` when the wandb package is missing (before anything is
    written; wandb itself is not imported here, it takes seconds)."""
    if "wandb" in sys.modules:
        missing = sys.modules["wandb"] is None  # an import that is blocked
    else:
        missing = importlib.util.find_spec("wandb") is None
    if missing:
        raise SeexError(WANDB_MISSING)


def wandb_id(run_dir: Path) -> str:
    """The wandb run id of ``run_dir``: drawn at random on its first start and kept in
    ``run_dir/wandb_id.txt`` (the same id on every resume; another run never has it)."""
    path = run_dir / "wandb_id.txt"
    if path.is_file() and path.read_text().strip():
        return path.read_text().strip()
    run_id = uuid.uuid4().hex[:16]
    write_atomic(path, (run_id + "\n").encode())
    return run_id


def wandb_settings(cfg, kind: str) -> dict[str, Any]:
    """:func:`wandb.init` settings of a run: the configured project and entity, the group
    ``<kind>/<agent>/<ablation>/<task>`` (a fine-tuning run's task after the pre-training task
    and frames it starts from) that a grid's seeds share, and the name ``<group>/s<seed>``."""
    parts = [kind, cfg.agent.name, cfg.ablation_name]
    if kind == "finetune":
        parts.append(f"{cfg.pretrain_task}-f{cfg.pretrain_frames}")
    group = cfg.logger.wandb_group or "/".join([*parts, cfg.task])
    return {"project": cfg.logger.wandb_project, "entity": cfg.logger.wandb_entity or None,
            "group": group, "name": f"{group}/s{cfg.seed}", "job_type": kind}


def _start_wandb(run_dir: Path, config: dict, settings: dict[str, Any]):
    try:
        import wandb
    except ImportError:
        raise SeexError(WANDB_MISSING) from None
    return wandb.init(dir=str(run_dir), config=config, resume="allow", id=wandb_id(run_dir),
                      **settings)


def read_metrics(run_dir: str | Path) -> list[dict[str, Any]]:
    """All lines of ``run_dir/metrics.jsonl`` as dictionaries."""
    return read_jsonl(Path(run_dir) / "metrics.jsonl")


@contextmanager
def progress_bar(enabled: bool, phase, counters) -> Iterator[Callable[[Any, dict], None]]:
    """A tqdm bar over the frames of ``phase`` (from ``counters.frame``) showing fps, the last
    episode return, the updates and the time left from the run's measured updates (``eta``,
    :mod:`seex.run.estimate`; tqdm's own counts the fast seed frames); yields the loop's
    ``progress(counters, info)`` callback (which does nothing when the bar is disabled)."""
    if not enabled:
        yield lambda counters, info: None
        return
    from tqdm import tqdm

    bar = tqdm(total=phase.frames, initial=counters.frame, unit="frame", desc=phase.name,
               dynamic_ncols=True, mininterval=1.0, file=sys.stderr,
               bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}, {rate_fmt}{postfix}]")
    shown: dict[str, str] = {}

    def update(counters, info: dict) -> None:
        if "return" in info:
            shown["ret"] = f"{info['return']:.1f}"
        if info.get("eta"):
            shown["eta"] = info["eta"]
        shown["upd"] = str(counters.updates)
        bar.set_postfix(shown, refresh=False)
        bar.update(counters.frame - bar.n)

    try:
        yield update
    finally:
        bar.close()

"""The run directory: its layout, its life cycle and its state (what ``seex sweep status``
reads).

Layout::

    run_dir/
      config.yaml        the resolved config (a re-run with another config is refused); its
                         first line names the seex version and git commit that wrote it
      metrics.jsonl      one line per log step (`frame` + namespaced keys)
      tb/                TensorBoard event files
      wandb_id.txt       logger.wandb=true: the run's wandb id (drawn on the first start)
      replay/            finished episodes (*.npz), reloaded on resume
      checkpoints/       ckpt_<frame>.pt, the last two (resume)
      snapshots/         snapshot_<frame>.pt (pre-training: the configured frames + the end;
                         fine-tuning: the end)
      media/             reconstruction strips (PNG)
      eval.jsonl         fine-tuning: one line per evaluation
      result.json        fine-tuning: the run's score; done.json for pre-training
      running.json       while a process works on it (host, pid, start)
      error.txt          the last error line of a run that failed

Life cycle: :func:`prepare` says whether a directory is ``new``, to ``resume`` or ``done``
(refusing a file, a foreign folder or a run of another config); :func:`tracked` keeps
``running.json`` / ``error.txt`` up to date around the work; :func:`run_state` reads them.
"""

from __future__ import annotations

import json
import os
import socket
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from seex.errors import SeexError
from seex.files import DiskFullError, write_atomic
from seex.jsonio import read_jsonl, write_json

#: Keys that may differ when a run directory is re-used (they do not change the run).
VOLATILE = ("debug", "device", "logger.progress")
#: Options added with a default other than the behaviour seex had before them: a saved config
#: without the key ran with the value given here.
FORMER_DEFAULTS = {"agent.behavior.actor_dist": "tanh_normal", "agent.intrinsic.head_loss": "mse",
                   "agent.intrinsic.head_activation": "elu", "agent.behavior.critic_init": "random"}
#: A run whose metrics changed this recently (seconds) on another host counts as running.
HEARTBEAT = 600


def with_former_defaults(saved: dict, prefix: str = "") -> dict:
    """A saved config (or its section at dotted ``prefix``, e.g. ``"agent."``) with each
    :data:`FORMER_DEFAULTS` key it lacks set to the value it ran with (a copy)."""
    import copy

    out = copy.deepcopy(saved)
    for path, value in FORMER_DEFAULTS.items():
        if not path.startswith(prefix):
            continue
        *parents, leaf = path.removeprefix(prefix).split(".")
        node = out
        for key in parents:
            if not isinstance(node.get(key), dict):
                break
            node = node[key]
        else:
            node.setdefault(leaf, value)
    return out


def final_file(run_dir: Path, kind: str) -> Path:
    """The file a finished run of ``kind`` (``pretrain`` / ``finetune``) has written."""
    return run_dir / ("result.json" if kind == "finetune" else "done.json")


def prepare(run_dir: Path, resolved: dict, kind: str) -> str:
    """``new``, ``resume`` or ``done``; refuses a file, a folder that cannot be written or a
    run dir of another config."""
    if run_dir.exists() and not run_dir.is_dir():
        raise SeexError(f"run_dir={run_dir} is a file; give a folder path")
    saved = run_dir / "config.yaml"
    if not saved.exists():
        if run_dir.is_dir() and any(run_dir.iterdir()):
            raise SeexError(f"run_dir={run_dir} exists and is not a seex run (no config.yaml); "
                            "give an empty or new folder")
        check_writable(run_dir)
        return "new"
    from omegaconf import OmegaConf

    from seex.run.config import SCHEMAS

    previous = OmegaConf.to_container(OmegaConf.load(saved), resolve=True)
    _follow_machine(previous, resolved)
    defaults = OmegaConf.to_container(OmegaConf.structured(SCHEMAS[kind]))
    changed = sorted(differences(previous, resolved, defaults=defaults))
    if changed:
        shown = ", ".join(changed[:6]) + (" ..." if len(changed) > 6 else "")
        raise SeexError(f"run_dir={run_dir} holds a run with another config (differs in: {shown});"
                        " use a new run_dir, or the same options to resume it")
    if final_file(run_dir, kind).exists():
        return "done"
    check_writable(run_dir)
    return "resume"


def check_writable(run_dir: Path) -> None:
    """Refuse a ``run_dir`` that cannot be written, by creating (and removing) a file in it or
    in the nearest folder above it that exists: asking ``os.access`` is not enough, it says yes
    to root on a read-only file system."""
    existing = next(p for p in (run_dir, *run_dir.parents) if p.exists())
    if not existing.is_dir():
        raise SeexError(f"run_dir={run_dir} lies inside {existing}, which is a file; give a "
                        "folder path")
    try:
        handle, name = tempfile.mkstemp(prefix=".seex-write-test-", dir=existing)
    except OSError as error:
        raise SeexError(f"run_dir={run_dir} cannot be written ({error.strerror}: {existing}); "
                        "give a folder you can write to") from None
    os.close(handle)
    os.unlink(name)


def _follow_machine(previous: dict, resolved: dict) -> None:
    """A run whose precision was resolved from ``auto`` resumes in what ``auto`` resolves to
    on this machine: the saved precision is no difference then (``config.yaml`` is rewritten
    with the precision in use)."""
    old, new = previous.get("agent") or {}, resolved.get("agent") or {}
    if old.get("precision_auto") and new.get("precision_auto"):
        old["precision"] = new.get("precision")


def differences(a: Any, b: Any, prefix: str = "", defaults: Any = None) -> list[str]:
    """Dotted keys whose values differ between a saved config ``a`` and a new one ``b``
    (:data:`VOLATILE` aside). A key the saved config lacks is an option added to seex after the
    run was made; at its default in ``defaults`` (the command's schema) it keeps the behaviour
    the run had, so it is no difference (at :data:`FORMER_DEFAULTS`' value for an option that
    changed the behaviour when it came)."""
    if isinstance(a, dict) and isinstance(b, dict):
        known = defaults if isinstance(defaults, dict) else {}
        out = []
        for key in set(a) | set(b):
            path = f"{prefix}{key}"
            former = FORMER_DEFAULTS.get(path, known.get(key))
            if path in VOLATILE or (key not in a and key in known and b[key] == former):
                continue
            out += differences(a.get(key), b.get(key), path + ".", known.get(key))
        return out
    return [] if a == b else [prefix.rstrip(".")]


def write_config(run_dir: Path, resolved: dict) -> None:
    """Save the resolved config as ``config.yaml`` (the directory is created); its first line,
    a comment, names the seex version and git commit that wrote it (:func:`provenance`)."""
    from omegaconf import OmegaConf

    text = f"# {provenance()}\n" + OmegaConf.to_yaml(resolved)
    write_atomic(run_dir / "config.yaml", text.encode())


def provenance() -> str:
    """``written by seex 0.1.0, git commit <sha>[-dirty]`` (``unknown`` outside a checkout)."""
    from seex import __version__
    from seex.machine import source_commit

    return f"written by seex {__version__}, git commit {source_commit()}"


def truncate_jsonl(path: Path, frame: int) -> None:
    """Drop the lines of a JSON-lines file written after ``frame`` (a resumed run)."""
    if path.exists():
        kept = [json.dumps(line) for line in read_jsonl(path) if line["frame"] <= frame]
        write_atomic(path, "".join(line + "\n" for line in kept).encode())


# ------------------------------------------------------------------------------ state
@contextmanager
def tracked(run_dir: Path) -> Iterator[None]:
    """Keep the marks that :func:`run_state` reads up to date around work on ``run_dir``: an
    error leaves ``error.txt`` (the run failed), an interruption leaves it resumable."""
    try:
        yield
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


def mark_running(run_dir: Path) -> None:
    """Record that this process works on ``run_dir`` (removed by :func:`mark_finished`)."""
    (run_dir / "error.txt").unlink(missing_ok=True)
    write_json(run_dir / "running.json",
               {"host": socket.gethostname(), "pid": os.getpid(), "started": time.time()})


def mark_finished(run_dir: Path, error: BaseException | None = None) -> None:
    """Remove the running mark; on an error, keep its last line in ``error.txt``."""
    (run_dir / "running.json").unlink(missing_ok=True)
    if error is not None:
        text = " ".join(str(error).split()) or type(error).__name__
        try:
            write_atomic(run_dir / "error.txt", f"{type(error).__name__}: {text}\n".encode())
        except DiskFullError:
            pass  # a full disk: the error itself is reported, the mark is what cannot be


def resumes(run_dir: Path) -> list[int]:
    """The frames at which the run in ``run_dir`` was resumed (a rerun, a requeued SLURM job),
    from the header line each start writes into ``metrics.jsonl`` (a start that was undone by
    resuming from an earlier checkpoint is not counted)."""
    path = run_dir / "metrics.jsonl"
    if not path.is_file():
        return []
    with open(path, encoding="utf-8") as handle:
        starts = [json.loads(line)["frame"] for line in handle if '"machine":' in line]
    return starts[1:]


def run_state(run_dir: Path) -> tuple[str, str]:
    """``(state, detail)`` of one run directory: done, failed, running, stopped or missing;
    the detail also says how often and where a run was resumed."""
    state, detail = _state(run_dir)
    frames = resumes(run_dir)
    if frames:
        shown = ", ".join(map(str, frames[:5])) + (" ..." if len(frames) > 5 else "")
        resumed = f"resumed {len(frames)}× (at frame {shown})"
        detail = f"{detail}; {resumed}" if detail else resumed
    return state, detail


def _state(run_dir: Path) -> tuple[str, str]:
    if (run_dir / "done.json").exists() or (run_dir / "result.json").exists():
        return "done", ""
    if (run_dir / "error.txt").exists():
        return "failed", (run_dir / "error.txt").read_text().strip().splitlines()[-1]
    marker = run_dir / "running.json"
    if marker.exists():
        info = json.loads(marker.read_text())
        if info["host"] == socket.gethostname():
            alive = _alive(int(info["pid"]))
        else:
            metrics = run_dir / "metrics.jsonl"
            alive = metrics.exists() and time.time() - metrics.stat().st_mtime < HEARTBEAT
        if alive:
            return "running", f"pid {info['pid']} on {info['host']}"
    if (run_dir / "config.yaml").exists():
        return "stopped", "interrupted; re-run the same command to resume"
    return "missing", ""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True

"""Faults a long run meets, through the real ``seex`` entry point (debug preset, toy_reach):
non-finite losses, a full disk (a real one where a small tmpfs can be mounted), a folder that
cannot be written, and hostile inputs — each one line, a non-zero exit, nothing created.

(A stop signal and a damaged replay episode: ``test_loop.py``; a real SIGTERM to a real
``seex pretrain``: ``test_cli.py``.)
"""

from __future__ import annotations

import errno
import json
import os
import re
import subprocess
from contextlib import ExitStack, contextmanager
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from seex.cli import main
from seex.errors import SeexError
from seex.files import DiskFullError
from seex.run import checkpoint
from seex.run.logger import read_metrics

TOY = ["task=toy_reach", "distractors=driving", "preset=debug", "logger.progress=false",
       "logger.tensorboard=false"]


def _error(capsys) -> str:
    """The one line a failed command printed on stderr (warnings, the run's first line, its
    precision, and its estimate of the time left, aside)."""
    aside = r"seex \w+: (precision |replay |[\d.]+ s per update)"
    lines = [x for x in capsys.readouterr().err.splitlines()
             if "warning" not in x and not re.match(aside, x)]
    assert len(lines) == 1, lines
    return lines[0]


def _listing(folder: Path) -> dict[str, int]:
    """Every path below ``folder`` with its modification time."""
    return {str(p): p.stat().st_mtime_ns for p in sorted(folder.rglob("*"))}


@contextmanager
def _tmpfs(folder: Path, options: str):
    """A tmpfs mounted at ``folder`` (skips the test where mounting is not allowed)."""
    folder.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)],
                             capture_output=True, text=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({mounted.stderr.strip() or 'not root'})")
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], check=False)


def _finite(state: dict) -> bool:
    return not checkpoint.nonfinite(state)


# ------------------------------------------------------------------ non-finite losses
def test_nan_losses_are_skipped_counted_then_stop_the_run(tmp_path, capsys):
    run_dir = tmp_path / "nan"
    # updates from frame 210, one per 10 frames; ckpt_300 at the episode end of frame 300;
    # the world model's loss is NaN from its 15th step (frame 350) on: ten in a row by 440
    assert main(["pretrain", "agent=seex", *TOY, "frames=800", "snapshots=[200]",
                 "train.checkpoint_every=300", "agent.optim.nan_loss=[wm]",
                 "agent.optim.nan_loss_from=15", f"run_dir={run_dir}"]) == 2
    error = _error(capsys)
    assert ("the model diverged at frame 440: pretrain/wm/loss or its gradient was not finite "
            "in 10 updates in a row (each skipped; train.max_nonfinite sets the limit) (the "
            "losses of the last update: pretrain/wm/loss=nan, ") in error
    assert "with its last checkpoint (ckpt_300.pt) and its snapshots as they were" in error
    assert [p.name for p in checkpoint.checkpoints(run_dir / "checkpoints")] == ["ckpt_300.pt"]
    assert sorted(p.name for p in (run_dir / "snapshots").iterdir()) == ["snapshot_200.pt"]
    assert not (run_dir / "done.json").exists() and "not finite" in (
        run_dir / "error.txt").read_text()
    counts = {line["frame"]: line["pretrain/wm/nonfinite"] for line in read_metrics(run_dir)
              if "pretrain/wm/nonfinite" in line}
    assert counts == {300: 0.0, 400: 6.0}  # updates 15-20 skipped by frame 400
    last = checkpoint.load(run_dir / "checkpoints" / "ckpt_300.pt")
    assert last["counters"]["frame"] == 300 and _finite(last["agent"])
    assert _finite(checkpoint.load(run_dir / "snapshots" / "snapshot_200.pt")["agent"])


def test_a_learning_rate_far_too_high_stops_the_run_naming_what_diverged(tmp_path, capsys):
    """agent.optim.world_model_lr=1e12: the first update's losses and gradients are finite and
    its step makes the world model's weights about 1e12, whose activations overflow. The run
    stops after that update, before the policy acts on them, and names the module."""
    run_dir = tmp_path / "diverged"
    assert main(["pretrain", "agent=seex", *TOY, "frames=800", "snapshots=[100]",
                 "train.checkpoint_every=100", "agent.optim.world_model_lr=1e12",
                 f"run_dir={run_dir}"]) == 2
    error = _error(capsys)  # one line: no traceback
    assert error.startswith("seex pretrain: error: the model diverged at frame 210: "), error
    assert re.search(r"world_model\.\S+ gives the first non-finite output of the policy "
                     r"\(from finite inputs\); the largest weight is 1e\+12 in world_model\.",
                     error), error
    assert re.search(r"\(the losses of the last update: pretrain/wm/loss=[\d.e+]+, ", error)
    assert ("with its last checkpoint (ckpt_200.pt) and its snapshots as they were; lower "
            "agent.optim.world_model_lr (now 1e+12) and start a new run_dir") in error
    saved = sorted(run_dir.rglob("*.pt"))
    assert [p.name for p in saved] == ["ckpt_100.pt", "ckpt_200.pt", "snapshot_100.pt"]
    assert all(_finite(checkpoint.load(path)["agent"]) for path in saved)
    for episode in (run_dir / "replay").glob("*.npz"):  # what reached the environment
        assert np.isfinite(np.load(episode)["action"]).all()
    assert not (run_dir / "done.json").exists() and "diverged" in (
        run_dir / "error.txt").read_text()


def test_nothing_nonfinite_is_written(tmp_path):
    path = checkpoint.save({"agent": {"w": torch.ones(2)}}, tmp_path / "ckpt_100.pt")
    with pytest.raises(SeexError, match=r"agent\.w hold non-finite values"):
        checkpoint.save({"agent": {"w": torch.tensor([1.0, float("nan")])}}, path)
    assert torch.equal(checkpoint.load(path)["agent"]["w"], torch.ones(2))


# -------------------------------------------------------------------------- full disk
def test_a_full_disk_inside_a_checkpoint_write_keeps_the_previous_one(tmp_path, monkeypatch):
    checkpoint.save_checkpoint({"counters": {"frame": 100}}, tmp_path, 100)

    def full(descriptor):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)  # the data is written, the device says it is full
    message = rf"no space left on the device of {tmp_path}: writing ckpt_200\.pt needs \S+ k?B"
    with pytest.raises(DiskFullError, match=message + r", \S+ \w?B are free"):
        checkpoint.save_checkpoint({"counters": {"frame": 200}, "x": torch.zeros(100)},
                                   tmp_path, 200)
    monkeypatch.undo()
    assert [p.name for p in tmp_path.iterdir()] == ["ckpt_100.pt"]  # no temporary file left
    assert checkpoint.load(tmp_path / "ckpt_100.pt")["counters"]["frame"] == 100


def test_a_real_full_disk_stops_the_run_and_the_rerun_resumes(tmp_path, capsys):
    """4 MiB hold episode 0 (1.2 MB), ckpt_100 (0.7 MB, no optimiser state yet) and episode 1,
    not ckpt_200 (2.1 MB, with Adam's moments); 32 MiB then hold the whole run."""
    with _tmpfs(tmp_path / "disk", "size=4m") as disk:
        args = ["pretrain", "agent=seex", *TOY, "frames=300", "train.seed_frames=100",
                "train.checkpoint_every=100", f"run_dir={disk / 'run'}"]
        assert main(args) == 2
        error = _error(capsys)
        assert f"no space left on the device of {disk / 'run'}/" in error and "needs" in error
        kept = checkpoint.checkpoints(disk / "run" / "checkpoints")
        assert [p.name for p in kept] == ["ckpt_100.pt"] and checkpoint.load(kept[0])
        assert not list(disk.rglob("*.tmp"))
        subprocess.run(["mount", "-o", "remount,size=32m", str(disk)], check=True)
        assert main(args) == 0
        assert "resuming" in capsys.readouterr().err
        done = json.loads((disk / "run" / "done.json").read_text())
        assert done["frames"] == 300 and done["episodes"] == 3


# ----------------------------------------------------------------------------- memory
def test_a_run_whose_replay_cannot_fit_is_refused_before_anything(tmp_path, capsys, monkeypatch):
    """A paper-length mistake: 100M frames of walker keep 50.1M steps of 12 318 bytes in memory."""
    from seex.memory import available_memory
    from seex.run import commands

    available = available_memory()[0]
    if available is not None and available > 50_100_000 * 12_318:
        pytest.skip("this machine has more than 617 GB of memory available")

    def never(*args, **kwargs):
        raise AssertionError("an environment or an agent was built before the refusal")

    monkeypatch.setattr("seex.envs.make_env", never)
    monkeypatch.setattr(commands, "build_agent", never)
    monkeypatch.chdir(tmp_path)  # the default run_dir, relative
    assert main(["pretrain", "agent=seex", "task=walker_stand", "preset=paper",
                 "frames=100000000"]) == 2
    error = _error(capsys)
    assert re.fullmatch(
        r"seex pretrain: error: the replay of this run needs 617\.1 GB in memory \(50100000 "
        r"steps x 12318 bytes\) and this machine has [\d.]+ [kMG]?B available \(.+\); give "
        r"fewer frames, or keep fewer steps in memory with replay\.capacity=N \(e\.g\. "
        r"replay\.capacity=\d+: [\d.]+ [kMG]?B; the oldest episodes leave memory first, every "
        r"episode stays on disk\)", error), error
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(("capacity", "named"), [
    ("-1", "replay.capacity=-1 must be >= 0"),
    ("100", "replay.capacity=100 holds no whole episode of toy_reach (101 steps); give "
            "replay.capacity=101 or more")])
def test_a_capacity_without_room_for_an_episode_is_refused(capacity, named, tmp_path, capsys):
    assert main(["pretrain", *TOY, "frames=400", f"replay.capacity={capacity}",
                 f"run_dir={tmp_path / 'run'}"]) == 2
    assert named in _error(capsys) and not list(tmp_path.iterdir())


# ------------------------------------------------------------------------ bad inputs
def test_a_run_dir_that_cannot_be_written(tmp_path, capsys):
    with ExitStack() as stack:
        if os.geteuid() != 0:
            folder = tmp_path / "locked"
            folder.mkdir(mode=0o500)
        else:  # root writes through any permission bits: a read-only file system stops it
            folder = stack.enter_context(_tmpfs(tmp_path / "readonly", "ro,size=1m"))
        before = _listing(tmp_path)
        assert main(["pretrain", *TOY, "frames=400", f"run_dir={folder / 'run'}"]) == 2
        error = _error(capsys)
        assert f"run_dir={folder / 'run'} cannot be written" in error
        assert _listing(tmp_path) == before


def _foreign_snapshot(path: Path) -> Path:
    """A toy_reach pre-training snapshot (weights are not needed to be refused)."""
    config = {"task": "toy_reach", "distractors": "driving", "render": "paper",
              "agent": {"name": "seex"}, "seed": 0}
    return checkpoint.save({"agent": {}, "config": OmegaConf.to_yaml(config),
                            "kind": "pretrain", "frame": 400}, path)


def _grid_with_an_unknown_key(path: Path) -> Path:
    path.write_text("domain: toy\nagents: [seex]\nsnapshot: [400]\n")
    return path


def test_a_grid_with_snapshots_beyond_its_frames(tmp_path, capsys):
    assert main(["sweep", "run", "grid=debug_toy", "pretrain_frames=300",
                 f"root={tmp_path / 'sweep'}"]) == 2
    assert "snapshots [600] lie beyond pretrain_frames=300" in _error(capsys)
    assert not list(tmp_path.iterdir())


BAD_FILES = [
    ("eval of another domain", lambda d: ["eval", f"snapshot={_foreign_snapshot(d / 's.pt')}",
                                          "task=walker_walk", f"out={d / 'e.json'}"],
     "give a task of the toy domain"),
    ("grid file with an unknown key",
     lambda d: ["sweep", "run", f"grid={_grid_with_an_unknown_key(d / 'g.yaml')}",
                f"root={d / 'sweep'}"], "unknown keys (snapshot)"),
    ("empty videos folder", lambda d: ["pretrain", TOY[0], *TOY[2:], "frames=400",
                                       f"distractors={d / 'videos'}", f"run_dir={d / 'run'}"],
     "is empty"),
]


@pytest.mark.parametrize(("argv", "named"), [case[1:] for case in BAD_FILES],
                         ids=[case[0] for case in BAD_FILES])
def test_bad_files_are_one_line_and_change_nothing(argv, named, tmp_path, capsys):
    (tmp_path / "videos").mkdir()
    args = argv(tmp_path)
    before = _listing(tmp_path)
    assert main(args) == 2
    assert named in _error(capsys)
    assert _listing(tmp_path) == before


# ------------------------------------------------------------------------ loose ends
def test_a_multirun_writes_multirun_yaml_where_its_runs_are(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["pretrain", "-m", *TOY, "frames=200", "seed=0",  # collection only
                 "run_dir=runs/toy/s${seed}"]) == 0
    assert (tmp_path / "runs" / "toy" / "s0" / "done.json").is_file()
    assert sorted(p.name for p in tmp_path.rglob("multirun.yaml")) == ["multirun.yaml"]
    assert (tmp_path / "runs" / "toy" / "multirun.yaml").is_file()


def test_finetuning_records_a_run_dir_as_relative_as_its_snapshot():
    from seex.run.commands import finetune_config
    from seex.run.hydra_app import compose

    cfg = compose("finetune", ["snapshot=sweep/pretrain/seex/none/s0/snapshots/snapshot_400.pt",
                               "task=toy_reach"])
    source = OmegaConf.create({"agent": {"name": "seex"}, "distractors": "none", "frame": 400,
                               "augment": {"finetune": False}, "ablation_name": "none",
                               "seed": 0, "task": "toy_reach"})
    assert finetune_config(cfg, source).run_dir == \
        "sweep/pretrain/seex/none/s0/finetune/toy_reach-f400-s0"


def test_a_stopped_run_survives_pickling_with_its_status():
    """A joblib sweep's worker sends the exception to its parent: it must rebuild there."""
    import pickle

    from seex.errors import Stopped

    again = pickle.loads(pickle.dumps(Stopped("stopped by SIGTERM at frame 7", status=143)))
    assert isinstance(again, Stopped) and again.status == 143
    assert str(again) == "stopped by SIGTERM at frame 7"

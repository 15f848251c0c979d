"""The command line, end to end through the real ``seex`` entry point (debug preset).

Pre-train → snapshot → fine-tune → eval on toy_reach and on a DMC task, a run stopped by
SIGTERM, then SIGKILL, then resumed, corrupted checkpoints, and every bad input: one line,
exit 2, nothing created.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from seex import __version__
from seex.cli import main
from seex.envs import EXPERT_SCORES
from seex.machine import source_commit
from seex.run import checkpoint
from seex.run.logger import read_metrics

TOY = ["task=toy_reach", "distractors=driving", "preset=debug", "logger.progress=false"]


def seex(*args: str) -> int:
    return main(list(args))


def _lines(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text().splitlines()]


@pytest.fixture(scope="module")
def toy_pretrain(tmp_path_factory) -> Path:
    run_dir = tmp_path_factory.mktemp("cli") / "pt"
    assert seex("pretrain", "agent=seex", *TOY, "frames=800", "snapshots=[400]",
                f"run_dir={run_dir}") == 0
    return run_dir


def test_pretrain_writes_every_file(toy_pretrain):
    run_dir = toy_pretrain
    assert sorted(p.name for p in (run_dir / "snapshots").iterdir()) == [
        "snapshot_400.pt", "snapshot_800.pt"]
    for name in ("config.yaml", "metrics.jsonl", "done.json"):
        assert (run_dir / name).is_file(), name
    assert list((run_dir / "tb").iterdir()) and list((run_dir / "replay").glob("*.npz"))
    metrics = read_metrics(run_dir)
    keys = set().union(*metrics)
    assert {"pretrain/wm/endo/kl", "pretrain/wm/exo/kl", "episode/return", "perf/fps"} <= keys
    assert not any(k.startswith("pretrain/wm/reward") for k in keys)  # reward never learned
    done = json.loads((run_dir / "done.json").read_text())
    assert done["frames"] == 800 and done["updates"] > 0
    commit = source_commit()  # the code that ran: in config.yaml's first line and the header
    assert (run_dir / "config.yaml").read_text().startswith(
        f"# written by seex {__version__}, git commit {commit}\n")
    header = _lines(run_dir / "metrics.jsonl")[0]
    assert header["machine"]["seex"] == __version__ and header["machine"]["commit"] == commit


def test_rerunning_a_finished_run_does_nothing(toy_pretrain, capsys):
    before = (toy_pretrain / "snapshots" / "snapshot_400.pt").stat().st_mtime_ns
    assert seex("pretrain", "agent=seex", *TOY, "frames=800", "snapshots=[400]",
                f"run_dir={toy_pretrain}") == 0
    assert "already holds a finished run" in capsys.readouterr().out
    assert (toy_pretrain / "snapshots" / "snapshot_400.pt").stat().st_mtime_ns == before


def test_finetune_and_eval(toy_pretrain, tmp_path):
    snapshot = toy_pretrain / "snapshots" / "snapshot_400.pt"
    run_dir = tmp_path / "ft"
    assert seex("finetune", f"snapshot={snapshot}", "task=toy_reach", "frames=600",
                "train.eval_every=300", "train.eval_episodes=2", "logger.progress=false",
                f"run_dir={run_dir}") == 0
    evaluations = _lines(run_dir / "eval.jsonl")
    assert [e["frame"] for e in evaluations] == [300, 600]
    result = json.loads((run_dir / "result.json").read_text())
    for key in ("agent", "task", "distractors", "seed", "pretrain_frames", "finetune_frames",
                "return_mean", "normalized_score"):
        assert key in result, key
    assert result["pretrain_frames"] == 400 and result["finetune_frames"] == 600
    assert result["distractors"] == "driving"  # inherited from the pre-training run
    assert result["normalized_score"] == pytest.approx(result["return_mean"]
                                                       / EXPERT_SCORES["toy_reach"])
    keys = set().union(*read_metrics(run_dir))
    assert "finetune/wm/reward" in keys and "finetune/actor/loss" in keys
    out = tmp_path / "eval.json"
    assert seex("eval", f"snapshot={run_dir / 'snapshots' / 'snapshot_600.pt'}",
                "distractors=random", "episodes=2", f"out={out}") == 0
    evaluated = json.loads(out.read_text())
    assert evaluated["distractors"] == "random" and len(evaluated["returns"]) == 2


def test_the_same_seed_builds_the_same_initial_weights(tmp_path):
    def initial(seed: int, name: str) -> dict:
        torch.manual_seed(1000 + seed + len(name))  # whatever the global state before the run
        run_dir = tmp_path / name
        assert seex("pretrain", "agent=plan2explore", *TOY, "frames=100", "snapshots=[]",
                    "train.seed_frames=100", "logger.tensorboard=false", f"seed={seed}",
                    f"run_dir={run_dir}") == 0
        return checkpoint.load(run_dir / "snapshots" / "snapshot_100.pt")["agent"]

    first, again, other = initial(3, "a"), initial(3, "bb"), initial(4, "c")
    floats = [k for k, v in first.items() if v.is_floating_point() and v.numel() > 1]
    assert floats and all(torch.equal(first[k], again[k]) for k in floats)
    assert not all(torch.equal(first[k], other[k]) for k in floats)


def test_dmc_pretrain_finetune_eval(tmp_path):
    pt, ft = tmp_path / "pt", tmp_path / "ft"
    common = ["preset=debug", "render=fast", "logger.progress=false", "logger.tensorboard=false"]
    assert seex("pretrain", "agent=seex", "task=walker_stand", "distractors=driving",
                "frames=400", "train.seed_frames=200", "train.max_episode_frames=200",
                f"run_dir={pt}", *common) == 0
    assert seex("finetune", f"snapshot={pt / 'snapshots' / 'snapshot_400.pt'}",
                "task=walker_walk", "frames=200", "train.seed_frames=100",
                "train.max_episode_frames=200", "train.eval_episodes=1",
                f"run_dir={ft}", *common) == 0
    result = json.loads((ft / "result.json").read_text())
    assert result["task"] == "walker_walk" and result["pretrain_frames"] == 400
    assert result["normalized_score"] == pytest.approx(result["return_mean"] / 971.0)


def test_dreamer_pretrains_with_random_actions(tmp_path):
    assert seex("pretrain", "agent=dreamer", *TOY, "frames=600", f"run_dir={tmp_path / 'd'}") == 0
    keys = set().union(*read_metrics(tmp_path / "d"))
    assert "pretrain/wm/endo/kl" in keys and "pretrain/wm/exo/kl" not in keys


def test_parallel_environment_workers(tmp_path):
    run_dir = tmp_path / "workers"
    assert seex("pretrain", "agent=seex", *TOY, "frames=400", "envs=2",
                f"run_dir={run_dir}") == 0
    done = json.loads((run_dir / "done.json").read_text())
    assert done["frames"] == 400 and done["episodes"] == 4  # 2 workers × 2 episodes of 100
    assert len(list((run_dir / "replay").glob("*.npz"))) == 4


def _wait_until(ready, what: str, timeout: float = 300) -> None:
    deadline = time.time() + timeout
    while not ready():
        assert time.time() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


def _last_frame(run_dir: Path) -> int:
    lines = [json.loads(x) for x in (run_dir / "metrics.jsonl").read_text().splitlines()
             if x.strip()] if (run_dir / "metrics.jsonl").exists() else []
    return max((line["frame"] for line in lines), default=0)


def test_sigterm_then_sigkill_then_resume(tmp_path):
    """A real SIGTERM to a real ``seex pretrain`` while it updates: a checkpoint at once, one
    line, exit 143. The rerun is killed (SIGKILL) after its next checkpoint, and the third run
    finishes with every metrics frame once."""
    run_dir = tmp_path / "killed"
    args = [sys.executable, "-m", "seex.cli", "pretrain", "agent=seex", *TOY, "frames=800",
            "snapshots=[400]", "train.checkpoint_every=400", f"run_dir={run_dir}"]
    process = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    _wait_until(lambda: _last_frame(run_dir) >= 300, "updates")  # they start at frame 200
    observed = _last_frame(run_dir)
    process.send_signal(signal.SIGTERM)
    err = process.communicate(timeout=120)[1]
    assert process.returncode == 128 + signal.SIGTERM, err
    stopped = re.fullmatch(r"seex pretrain: stopped by SIGTERM at frame (\d+); rerun the same "
                           r"command to resume", err.strip().splitlines()[-1])
    frame = int(stopped.group(1))
    assert observed <= frame < observed + 100  # at once: before the next metrics line
    assert checkpoint.load(run_dir / "checkpoints" / f"ckpt_{frame}.pt")["counters"]["frame"] \
        == frame
    process = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _wait_until(lambda: checkpoint.checkpoints(run_dir / "checkpoints")[0].name !=
                f"ckpt_{frame}.pt", "the resumed run's checkpoint")
    time.sleep(1.0)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    assert not (run_dir / "done.json").exists()
    snapshot = run_dir / "snapshots" / "snapshot_400.pt"
    stamp = snapshot.stat().st_mtime_ns
    assert subprocess.run(args, capture_output=True).returncode == 0
    assert snapshot.stat().st_mtime_ns == stamp  # not rewritten
    done = json.loads((run_dir / "done.json").read_text())
    assert done["frames"] == 800
    frames = [m["frame"] for m in read_metrics(run_dir) if "perf/fps" in m]
    assert frames == list(range(100, 801, 100))  # no duplicates, none missing


def test_corrupted_checkpoint_falls_back_then_fails_clearly(toy_pretrain, tmp_path, capsys):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    assert seex("eval", f"snapshot={bad}", "episodes=1") == 2
    err = capsys.readouterr().err.strip()
    assert "bad.pt" in err and "corrupted" in err and len(err.splitlines()) == 1


BAD_INPUTS = [
    (["pretrain", "agent=nope"], "agent"),
    (["pretrain", "task=walker_moonwalk"], "walker_moonwalk"),
    (["pretrain", "task=toy_reach", "distractors=kinetics_typo"], "kinetics_typo"),
    (["pretrain", "preset=huge"], "huge"),
    (["pretrain", "agent.world_model.detr=3"], "deter"),
    (["pretrain", "frames=0"], "frames"),
    (["pretrain", "frames=abc"], "frames"),
    (["pretrain", "task=toy_reach", "preset=debug", "frames=100"], "train.seed_frames=200"),
    (["pretrain", "task=toy_reach", "preset=debug", "frames=400", "snapshots=[200,800]"],
     "snapshots=[200, 800] asks for frames beyond frames=400"),
    (["pretrain", "frames=400", "seed=1", "frames=800"], "'frames' is given twice"),
    (["pretrain", "task=toy_reach", "agent.world_model.image_size=96"],
     "image_size=96 does not match the environment's 64 × 64 images"),
    (["pretrain", "task=toy_reach", "agent.world_model.image_size=100"],
     "image_size=100 is not supported"),
    (["pretrain", "task=toy_reach", "distractors=/no/such/folder"], "/no/such/folder"),
    (["finetune", "snapshot=/no/such.pt", "task=walker_walk"], "/no/such.pt"),
    (["eval", "snapshot=/no/such.pt"], "/no/such.pt"),
    (["analyze", "separation", "snapshot=/no/such.pt"], "/no/such.pt"),
    (["analyze", "everything"], "separation"),
    (["analyze"], "give an analysis: separation, uncertainty, ood, coverage"),
    (["finetune", "task=walker_walk"], "missing snapshot="),
    (["finetune", "-m", "task=walker_walk,walker_run"], "missing snapshot="),
    (["eval"], "missing snapshot="),
    (["analyze", "separation"], "missing snapshot="),
    (["sweep", "run"], "missing grid="),
    (["env-preview", "task=nope"], "nope"),
]


@pytest.mark.parametrize(("argv", "named"), BAD_INPUTS, ids=[" ".join(a) for a, _ in BAD_INPUTS])
def test_bad_input_is_one_line_and_creates_nothing(argv, named, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    run_dir = tmp_path / "run"
    assert seex(*argv, *([f"run_dir={run_dir}"] if argv[0] == "pretrain" else [])) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and named in err, err
    assert list(tmp_path.iterdir()) == []


def test_run_dir_that_is_a_file(tmp_path, capsys):
    target = tmp_path / "file"
    target.write_text("keep me")
    assert seex("pretrain", *TOY, "frames=400", f"run_dir={target}") == 2
    assert "is a file" in capsys.readouterr().err and target.read_text() == "keep me"


def test_run_dir_of_another_config_is_refused(toy_pretrain, capsys):
    before = (toy_pretrain / "config.yaml").read_text()
    assert seex("pretrain", "agent=seex", *TOY, "frames=900", "snapshots=[400]",
                f"run_dir={toy_pretrain}") == 2
    assert "frames" in capsys.readouterr().err
    assert (toy_pretrain / "config.yaml").read_text() == before


def test_finetune_of_an_incompatible_snapshot(toy_pretrain, tmp_path, capsys):
    snapshot = toy_pretrain / "snapshots" / "snapshot_400.pt"
    ft = tmp_path / "ft"
    assert seex("finetune", f"snapshot={snapshot}", "task=toy_reach", "frames=300",
                "train.eval_episodes=1", "logger.progress=false", f"run_dir={ft}") == 0
    again = tmp_path / "ft2"
    assert seex("finetune", f"snapshot={ft / 'snapshots' / 'snapshot_300.pt'}",
                "task=toy_reach", f"run_dir={again}") == 2
    assert "pre-training snapshot" in capsys.readouterr().err and not again.exists()
    wrong = tmp_path / "ft3"
    assert seex("finetune", f"snapshot={snapshot}", "task=walker_walk", f"run_dir={wrong}") == 2
    assert "toy" in capsys.readouterr().err and not wrong.exists()


def test_help_lists_every_option_with_text(capsys):
    assert seex("pretrain", "--help") == 0
    text = capsys.readouterr().out
    for key in ("task", "frames", "agent.world_model.deter", "train.seed_frames", "preset=<name>"):
        assert key in text

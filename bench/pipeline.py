"""Frames per second of a real ``seex pretrain`` run, and where the time goes.

Runs the actual command (the one training loop: collection + updates) in a subprocess with a
temporary run directory and reads its ``metrics.jsonl``: ``perf/fps``,
``perf/updates_per_second`` and the shares of wall time spent in acting (policy), the
environment (physics + rendering + compositing) and agent updates (``other_share``: the rest:
replay, logging, checkpoints). Every variant runs from this one process, one after the other,
so their ratio is measured on the same machine under the same load. Writes
``bench/results/pipeline.json``: ``results`` by render (``fps``, ``updates_per_second``,
``fps_seeding``, the shares) and ``fps_ratio`` (the first render over each other one).

``--baseline-commit COMMIT`` also measures the code of an earlier commit with the same command
line: a temporary ``git worktree`` of it goes first on the subprocess's ``PYTHONPATH`` (the
``seex`` each run imported is checked and recorded), each render runs there and then here, and
the JSON gains ``baseline`` (commit, its ``seex`` and its ``results``) and ``fps_over_baseline``
(this code's fps over the baseline's, by render). The worktree is always removed afterwards.

    .venv/bin/python bench/pipeline.py                      # small preset, walker_stand, driving
    .venv/bin/python bench/pipeline.py --baseline-commit 4876446   # vs the first pipeline
    .venv/bin/python bench/pipeline.py --frames 6000 --render paper fast --task toy_reach
    .venv/bin/python bench/pipeline.py --task toy_reach --preset debug --frames 400 \\
        --log-every 100 --render fast                       # a smoke run
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import torch
from timing import machine

from seex.run.logger import read_metrics

ROOT = Path(__file__).resolve().parents[1]
PARTS = ("act", "env", "update")
SEEX_FILE = "seex.__file__ = "
# What each measurement runs: torch threads as asked, then ``seex`` from the first entry of
# PYTHONPATH (printed, so that the caller can check which code ran), then its CLI.
DRIVER = f"""
import sys
import torch
if int(sys.argv[1]) > 0:
    torch.set_num_threads(int(sys.argv[1]))
import seex
print({SEEX_FILE!r} + seex.__file__, flush=True)
from seex.cli import main
sys.exit(main(sys.argv[2:]))
"""


def git(*args: str) -> str:
    """``git -C ROOT ARGS``; its stdout, stripped (a failure is this benchmark's error)."""
    result = subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True)
    if result.returncode != 0:
        raise SystemExit(f"git {' '.join(args)} failed: {result.stderr.strip()}")
    return result.stdout.strip()


def head_commit() -> str | None:
    """This checkout's HEAD (``None`` outside a git checkout); ``+dirty`` with local changes."""
    try:
        head = git("rev-parse", "HEAD")
    except (OSError, SystemExit):  # no git, or not a checkout
        return None
    return head + ("+dirty" if git("status", "--porcelain", "--untracked-files=no") else "")


@contextmanager
def worktree(commit: str) -> Iterator[Path]:
    """A temporary detached ``git worktree`` of ``commit``, removed on the way out."""
    with tempfile.TemporaryDirectory(prefix="seex-baseline-") as tmp:
        path = Path(tmp) / "tree"
        git("worktree", "add", "--detach", str(path), commit)
        try:
            yield path
        finally:
            removed = subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                                      str(path)], capture_output=True, text=True)
            if removed.returncode != 0:
                print(f"warning: could not remove the worktree {path}: "
                      f"{removed.stderr.strip()}", file=sys.stderr)


def pretrain_argv(args: argparse.Namespace, render: str, run_dir: Path) -> list[str]:
    """The ``seex pretrain`` command line; only options the first pipeline had too, so that a
    baseline commit runs the same command (``envs=`` only when it is not the default 1)."""
    frames = args.frames
    argv = ["pretrain", f"agent={args.agent}", f"task={args.task}", "distractors=driving",
            f"preset={args.preset}", f"frames={frames}", f"render={render}",
            f"seed={args.seed}", f"run_dir={run_dir}", "logger.progress=false",
            "logger.tensorboard=false", f"train.log_every={args.log_every}",
            f"train.seed_frames={frames // 4}", f"snapshots=[{frames}]"]
    return (argv + ([f"envs={args.envs}"] if args.envs != 1 else [])
            + ([f"device={args.device}"] if args.device != "auto" else []))


def run_pretrain(tree: Path, argv: list[str], threads: int) -> str:
    """Run ``seex pretrain`` with the ``seex`` of ``tree`` in a subprocess; the ``__file__`` of
    the ``seex`` it imported (checked to lie in ``tree``)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(tree), *filter(None, [os.environ.get("PYTHONPATH")])])}
    result = subprocess.run([sys.executable, "-c", DRIVER, str(threads), *argv], cwd=tree,
                            env=env, capture_output=True, text=True)
    output = result.stdout + result.stderr
    if result.returncode != 0:
        raise SystemExit(f"seex pretrain ({tree}) failed with status {result.returncode}:\n"
                         + output[-4000:])
    seex_file = next(line[len(SEEX_FILE):] for line in result.stdout.splitlines()
                     if line.startswith(SEEX_FILE))
    if not Path(seex_file).resolve().is_relative_to(tree.resolve()):
        raise SystemExit(f"the run in {tree} imported another seex: {seex_file}")
    return seex_file


def summarise(run_dir: Path, frames: int, log_every: int) -> dict[str, float | None]:
    """The perf lines of a run's ``metrics.jsonl`` after the seed frames: median fps, mean
    shares (the key names are the same since the first pipeline, 4876446)."""
    seed_frames = frames // 4
    lines = [m for m in read_metrics(run_dir) if "perf/fps" in m]
    if not lines:
        raise SystemExit(f"no perf lines: --frames {frames} is shorter than --log-every")
    # the first line after the seed frames still mixes seeding and training: skip it
    training = [m for m in lines if m["frame"] > seed_frames + log_every] or lines
    seeding = [m["perf/fps"] for m in lines if m["frame"] <= seed_frames]
    out = {"fps": statistics.median(m["perf/fps"] for m in training),
           "updates_per_second": statistics.median(m["perf/updates_per_second"]
                                                   for m in training),
           "fps_seeding": statistics.median(seeding) if seeding else None,
           "log_lines": len(training)}
    for part in PARTS:
        out[f"{part}_share"] = statistics.mean(m[f"perf/{part}_share"] for m in training)
    out["other_share"] = 1.0 - sum(out[f"{part}_share"] for part in PARTS)
    return out


def measure(args: argparse.Namespace, render: str, tree: Path = ROOT) -> dict:
    """One ``seex pretrain`` at ``render`` with the code of ``tree``, summarised."""
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / "run"
        seex_file = run_pretrain(tree, pretrain_argv(args, render, run_dir), args.threads)
        return {**summarise(run_dir, args.frames, args.log_every), "seex_file": seex_file}


def print_rows(rows: dict[str, dict]) -> None:
    print(f"{'render':<8}{'fps':>9}{'fps (seed)':>12}"
          + "".join(f"{p:>10}" for p in (*PARTS, "other")))
    for render, row in rows.items():
        seeding = f"{row['fps_seeding']:>12.1f}" if row["fps_seeding"] else f"{'-':>12}"
        print(f"{render:<8}{row['fps']:>9.1f}{seeding}"
              + "".join(f"{row[p + '_share']:>10.0%}" for p in (*PARTS, "other")))


def main(argv: list[str] | None = None) -> dict:
    """Measure, print, write the JSON (``--out``); returns what it wrote."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="walker_stand")
    parser.add_argument("--agent", default="seex")
    parser.add_argument("--preset", default="small")
    parser.add_argument("--frames", type=int, default=4000, help="frames (the first quarter "
                                                                 "are seed frames)")
    parser.add_argument("--render", nargs="+", default=["fast", "paper"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--envs", type=int, default=1, help="environment workers (envs=N)")
    parser.add_argument("--device", default="auto", help="torch device of the run (auto: "
                        "seex's default, CUDA when there is one)")
    parser.add_argument("--log-every", type=int, default=500, help="frames between perf lines")
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's)")
    parser.add_argument("--baseline-commit", default="", help="also measure this commit's "
                        "code (a temporary git worktree), render by render before this code's")
    parser.add_argument("--out", default="bench/results/pipeline.json")
    args = parser.parse_args(argv)
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    baseline: dict = {}
    if args.baseline_commit:
        commit = git("rev-parse", "--verify", f"{args.baseline_commit}^{{commit}}")
        baseline = {"commit": commit, "subject": git("log", "-1", "--format=%s", commit),
                    "results": {}}
        with worktree(commit) as tree:
            rows = {}
            for render in args.render:  # interleaved, so that both see the same load
                baseline["results"][render] = measure(args, render, tree)
                rows[render] = measure(args, render)
    else:
        rows = {render: measure(args, render) for render in args.render}
    print(f"seex pretrain agent={args.agent} task={args.task} preset={args.preset} "
          f"frames={args.frames} envs={args.envs} seed={args.seed} "
          f"(median over log lines after the seed frames)")
    print_rows(rows)
    first, *rest = rows
    ratio = {f"{first}_over_{other}": rows[first]["fps"] / rows[other]["fps"] for other in rest}
    for label, value in ratio.items():
        print(f"fps ratio {label.replace('_over_', '/')}: {value:.2f}x")
    over_baseline = {}
    if baseline:
        print(f"baseline {baseline['commit'][:7]} ({baseline['subject']}), "
              f"its seex from {next(iter(baseline['results'].values()))['seex_file']}:")
        print_rows(baseline["results"])
        for render, row in rows.items():
            over_baseline[render] = row["fps"] / baseline["results"][render]["fps"]
            print(f"fps over baseline ({render}): {row['fps']:.1f} / "
                  f"{baseline['results'][render]['fps']:.1f} = {over_baseline[render]:.2f}x")
    data = {"machine": machine(), "torch_threads": torch.get_num_threads(),
            "commit": head_commit(), "args": vars(args), "results": rows, "fps_ratio": ratio,
            **({"baseline": baseline, "fps_over_baseline": over_baseline} if baseline else {})}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(data, indent=1) + "\n")
    return data


if __name__ == "__main__":
    main()

"""Frames per second of a real ``seex pretrain`` run, and where the time goes.

Runs the actual command (the one training loop: collection + updates) in a temporary run
directory and reads its ``metrics.jsonl``: ``perf/fps`` and the shares of wall time spent in
acting (policy), the environment (physics + rendering + compositing) and agent updates
(``other_share``: the rest: replay, logging, checkpoints). Every variant runs in this one
process, one after the other, so their ratio is measured on the same machine under the same
load. Writes ``bench/results/pipeline.json``: ``results`` by render (``fps``,
``fps_seeding``, the shares) and ``fps_ratio`` (the first render over each other one).

    .venv/bin/python bench/pipeline.py                      # small preset, walker_stand, driving
    .venv/bin/python bench/pipeline.py --frames 6000 --render paper fast --task toy_reach
    .venv/bin/python bench/pipeline.py --task toy_reach --preset debug --frames 400 \\
        --log-every 100 --render fast                       # a smoke run
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import tempfile
from pathlib import Path

import torch

from seex.cli import main as seex
from seex.run.logger import read_metrics

PARTS = ("act", "env", "update")


def measure(args: argparse.Namespace, render: str) -> dict[str, float | None]:
    """Run ``seex pretrain`` and summarise its perf lines after the seed frames."""
    frames, seed_frames = args.frames, args.frames // 4
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / "run"
        status = seex(["pretrain", f"agent={args.agent}", f"task={args.task}",
                       "distractors=driving", f"preset={args.preset}", f"frames={frames}",
                       f"render={render}", f"envs={args.envs}", f"run_dir={run_dir}",
                       "logger.progress=false", "logger.tensorboard=false",
                       f"train.log_every={args.log_every}", f"train.seed_frames={seed_frames}",
                       f"snapshots=[{frames}]"])
        if status != 0:
            raise SystemExit(f"seex pretrain failed with status {status}")
        lines = [m for m in read_metrics(run_dir) if "perf/fps" in m]
    if not lines:
        raise SystemExit(f"no perf lines: --frames {frames} is shorter than --log-every")
    # the first line after the seed frames still mixes seeding and training: skip it
    training = [m for m in lines if m["frame"] > seed_frames + args.log_every] or lines
    seeding = [m["perf/fps"] for m in lines if m["frame"] <= seed_frames]
    out = {"fps": statistics.median(m["perf/fps"] for m in training),
           "fps_seeding": statistics.median(seeding) if seeding else None,
           "log_lines": len(training)}
    for part in PARTS:
        out[f"{part}_share"] = statistics.mean(m[f"perf/{part}_share"] for m in training)
    out["other_share"] = 1.0 - sum(out[f"{part}_share"] for part in PARTS)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="walker_stand")
    parser.add_argument("--agent", default="seex")
    parser.add_argument("--preset", default="small")
    parser.add_argument("--frames", type=int, default=4000, help="frames (the first quarter "
                                                                 "are seed frames)")
    parser.add_argument("--render", nargs="+", default=["fast", "paper"])
    parser.add_argument("--envs", type=int, default=1, help="environment workers (envs=N)")
    parser.add_argument("--log-every", type=int, default=500, help="frames between perf lines")
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's)")
    parser.add_argument("--out", default="bench/results/pipeline.json")
    args = parser.parse_args()
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    rows = {render: measure(args, render) for render in args.render}
    print(f"seex pretrain agent={args.agent} task={args.task} preset={args.preset} "
          f"frames={args.frames} envs={args.envs} (median over log lines after the seed frames)")
    print(f"{'render':<8}{'fps':>9}{'fps (seed)':>12}"
          + "".join(f"{p:>10}" for p in (*PARTS, "other")))
    for render, row in rows.items():
        seeding = f"{row['fps_seeding']:>12.1f}" if row["fps_seeding"] else f"{'-':>12}"
        print(f"{render:<8}{row['fps']:>9.1f}{seeding}"
              + "".join(f"{row[p + '_share']:>10.0%}" for p in (*PARTS, "other")))
    first, *rest = rows
    ratio = {f"{first}_over_{other}": rows[first]["fps"] / rows[other]["fps"] for other in rest}
    for label, value in ratio.items():
        print(f"fps ratio {label.replace('_over_', '/')}: {value:.2f}x")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"machine": platform.platform(),
                                          "torch_threads": torch.get_num_threads(),
                                          "args": vars(args), "results": rows,
                                          "fps_ratio": ratio}, indent=1) + "\n")


if __name__ == "__main__":
    main()

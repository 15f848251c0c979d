"""Frames per second of a real ``seex pretrain`` run, and where the time goes.

Runs the actual command (the one training loop: collection + updates) in a temporary run
directory and reads its ``metrics.jsonl``: ``perf/fps`` and the shares of wall time spent in
acting (policy), the environment (physics + rendering + compositing) and agent updates.
Every variant runs in this one process, one after the other, so their ratio is measured on the
same machine under the same load.

    .venv/bin/python bench/pipeline.py                      # small preset, walker_stand, driving
    .venv/bin/python bench/pipeline.py --frames 6000 --render paper fast --task toy_reach
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import tempfile
from pathlib import Path

from seex.cli import main as seex
from seex.run.logger import read_metrics

PARTS = ("act", "env", "update")


def measure(task: str, preset: str, frames: int, render: str, agent: str) -> dict[str, float]:
    """Run ``seex pretrain`` and summarise its perf lines after the seed frames."""
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / "run"
        status = seex(["pretrain", f"agent={agent}", f"task={task}", "distractors=driving",
                       f"preset={preset}", f"frames={frames}", f"render={render}",
                       f"run_dir={run_dir}", "logger.progress=false",
                       "logger.tensorboard=false", "train.log_every=500",
                       f"train.seed_frames={frames // 4}", f"snapshots=[{frames}]"])
        if status != 0:
            raise SystemExit(f"seex pretrain failed with status {status}")
        lines = [m for m in read_metrics(run_dir) if "perf/fps" in m]
    training = [m for m in lines if m["frame"] > frames // 4 + 500] or lines
    out = {"fps": statistics.median(m["perf/fps"] for m in training),
           "fps_seeding": statistics.median(m["perf/fps"] for m in lines
                                            if m["frame"] <= frames // 4) if frames >= 2000
           else float("nan")}
    for part in PARTS:
        out[f"{part}_share"] = statistics.mean(m[f"perf/{part}_share"] for m in training)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="walker_stand")
    parser.add_argument("--agent", default="seex")
    parser.add_argument("--preset", default="small")
    parser.add_argument("--frames", type=int, default=4000)
    parser.add_argument("--render", nargs="+", default=["fast", "paper"])
    parser.add_argument("--out", default="bench/results/pipeline.json")
    args = parser.parse_args()
    rows = {render: measure(args.task, args.preset, args.frames, render, args.agent)
            for render in args.render}
    print(f"seex pretrain agent={args.agent} task={args.task} preset={args.preset} "
          f"frames={args.frames} (median over log lines after the seed frames)")
    print(f"{'render':<8}{'fps':>9}{'fps (seed)':>12}" + "".join(f"{p:>10}" for p in PARTS))
    for render, row in rows.items():
        print(f"{render:<8}{row['fps']:>9.1f}{row['fps_seeding']:>12.1f}"
              + "".join(f"{row[p + '_share']:>10.0%}" for p in PARTS))
    if len(rows) > 1:
        first, *rest = rows
        for other in rest:
            print(f"fps ratio {first}/{other}: {rows[first]['fps'] / rows[other]['fps']:.2f}x")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"machine": platform.platform(), "args": vars(args),
                                          "results": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()

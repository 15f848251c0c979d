"""How exploration and the learned mask grow with pre-training updates (a benchmark, not a test).

One real ``seex pretrain`` with snapshots at ``--points`` evenly spaced update counts, then for
every snapshot:

- the learned mask against the true agent mask (``seex analyze separation``: IoU, soft IoU, the
  mask's area, and the agent's area, which is the IoU of an all-ones mask) on ``--episodes``
  fresh episodes that the snapshot's actor collects (SeeX only);
- the coverage of the episodes collected since the previous point (``seex analyze coverage``
  over that window of the replay: the 20 × 20 grid's visited share and the kNN entropy of the
  positions) against as many episodes of uniform random actions;
- the run's updates per second (``perf/updates_per_second`` in ``metrics.jsonl``).

Settings: ``toy`` is the CPU study's ``toy_reach`` pre-training (``seex/configs/grid/
cpu_study_toy.yaml``: 1000 random seed frames, one update per 10 frames, ``small``) run to
``--updates``; ``demo`` is ``seex demo``'s pre-training (distracted walker, its own sizes or
those of ``--demo`` options such as ``pretrain_frames=10600``; ``--updates`` is ignored).

    python bench/curves.py --setting toy --agent seex --updates 2000 --points 8 \\
        --out bench/results/curve_toy_seex.json
    python bench/curves.py --setting demo --points 6 --demo pretrain_frames=10600 \\
        --out bench/results/curve_demo_seex.json
    python bench/curves.py --table bench/results/curve_toy_seex.json

The run directory (``--root``) is kept; a finished run whose ``bench_job.json`` matches is
analysed again without pre-training it again.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def setting_options(setting: str, run_dir: Path, seed: int, demo: list[str]) -> list[str]:
    """The ``seex pretrain`` options of a setting: the CPU study's ``toy_reach`` pre-training
    (its ``frames`` are set from ``--updates`` later) or ``seex demo``'s (with the ``seex demo``
    options ``demo``, e.g. ``pretrain_frames=10600``)."""
    if setting == "toy":
        from explore import STUDY

        return list(STUDY)
    from seex.demo import DemoConfig, pretrain_options
    from seex.options import parse

    return pretrain_options(parse(DemoConfig, [*demo, f"seed={seed}"], "demo"), run_dir)


def plan(args: argparse.Namespace) -> dict[str, Any]:
    """The job: its ``seex pretrain`` options and the snapshots' frames and updates."""
    from seex.demo import preset_train

    if args.setting == "demo" and args.agent != "seex":
        raise SystemExit("--setting demo pre-trains SeeX (the demo's agent); drop --agent")
    run_dir = args.root / f"{args.setting}_{args.agent}_s{args.seed}"
    extra = [f"agent={args.agent}", f"distractors={args.distractors}"] \
        if args.setting == "toy" else []
    options = {o.partition("=")[0]: o.partition("=")[2] for o in [
        *setting_options(args.setting, run_dir, args.seed, args.demo), *extra, f"seed={args.seed}",
        "train.checkpoint_every=0", "logger.progress=false", "logger.tensorboard=false",
        f"run_dir={run_dir}", *args.override]}
    preset = preset_train(options.get("preset", "small"))
    seed_frames = int(options.get("train.seed_frames", preset["seed_frames"]))
    every = int(options.get("train.train_every", preset["train_every"]))
    if args.setting == "toy":
        options["frames"] = str(seed_frames + args.updates * every)
    updates = (int(options["frames"]) - seed_frames) // every
    points = sorted({round(updates * (i + 1) / args.points) for i in range(args.points)})
    snapshots = [seed_frames + u * every for u in points]
    snapshots[-1] = int(options["frames"])  # the run's last frame (the demo's snapshot)
    options["snapshots"] = f"[{','.join(map(str, snapshots))}]"
    return {"setting": args.setting, "agent": args.agent, "seed": args.seed,
            "run_dir": str(run_dir), "options": [f"{k}={v}" for k, v in options.items()],
            "seed_frames": seed_frames, "train_every": every, "updates": points,
            "snapshots": snapshots}


def pretrain(job: dict) -> float:
    """Run the job's pre-training unless a finished one with the same job is there; its wall
    seconds (0 when reused)."""
    run_dir = Path(job["run_dir"])
    stamp = run_dir / "bench_job.json"
    last = run_dir / "snapshots" / f"snapshot_{job['snapshots'][-1]}.pt"
    if last.is_file() and stamp.is_file() and json.loads(stamp.read_text()) == job:
        print(f"reusing {run_dir}", flush=True)
        return 0.0
    if run_dir.exists():
        raise SystemExit(f"{run_dir} holds another or an unfinished run; remove it or give "
                         "another --root")
    from seex.cli import main

    print("seex pretrain " + " ".join(job["options"]), flush=True)
    start = time.perf_counter()
    code = main(["pretrain", *job["options"]])
    if code:
        raise SystemExit(f"seex pretrain exited with {code}")
    stamp.write_text(json.dumps(job, indent=1))
    return time.perf_counter() - start


def analyse(job: dict, episodes: int) -> list[dict[str, Any]]:
    """Every snapshot's mask scores and its window's coverage."""
    from seex.analysis.commands import SeparationConfig, separation
    from seex.analysis.coverage import run_coverage
    from seex.errors import SeexError
    from seex.jsonio import read_jsonl
    from seex.options import parse

    run_dir = Path(job["run_dir"])
    speeds = [(line["frame"], line["perf/updates_per_second"])
              for line in read_jsonl(run_dir / "metrics.jsonl")
              if line.get("perf/updates_per_second")]
    rows, after = [], job["seed_frames"]
    for updates, frame in zip(job["updates"], job["snapshots"], strict=True):
        row: dict[str, Any] = {"updates": updates, "frame": frame}
        window = [v for f, v in speeds if after < f <= frame]
        row["updates_per_second"] = sum(window) / len(window) if window else None
        try:
            found = run_coverage(run_dir, episodes=0, window=(after, frame))
        except SeexError:  # no episode ended in this window: no coverage for it
            found = {"episodes_replayed": 0, "run": {}, "baseline": {}, "verified": None}
        run, base = found["run"], found["baseline"]
        row.update(episodes=found["episodes_replayed"], grid=run.get("grid_coverage"),
                   grid_random=base.get("grid_coverage"), knn=run.get("knn_entropy"),
                   knn_random=base.get("knn_entropy"), verified=found["verified"])
        if job["agent"] == "seex":
            snapshot = run_dir / "snapshots" / f"snapshot_{frame}.pt"
            masks = separation(parse(SeparationConfig, [f"snapshot={snapshot}",
                                                        f"episodes={episodes}"], "analyze"))
            row.update({key: masks.get(key) for key in (
                "mask_iou", "soft_iou", "agent_area", "mask_area", "action_nats")})
        print(json.dumps(row), flush=True)
        rows.append(row)
        after = frame
    return rows


def markdown(result: dict[str, Any]) -> str:
    """The curve as a markdown table."""
    def cell(value: Any, digits: int = 3) -> str:
        return "—" if value is None else f"{value:.{digits}f}"

    lines = ["| updates | updates/s | episodes | grid (random) | kNN (random) | mask IoU | "
             "all-ones IoU | mask area |", "|---|---|---|---|---|---|---|---|"]
    for row in result["rows"]:
        lines.append(
            f"| {row['updates']} | {cell(row['updates_per_second'], 2)} | {row['episodes']} | "
            f"{cell(row['grid'])} ({cell(row['grid_random'])}) | {cell(row['knn'], 2)} "
            f"({cell(row['knn_random'], 2)}) | {cell(row.get('mask_iou'))} | "
            f"{cell(row.get('agent_area'))} | {cell(row.get('mask_area'))} |")
    return "\n".join(lines)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--setting", choices=("toy", "demo"), default="toy")
    parser.add_argument("--agent", default="seex", help="seex | plan2explore | dreamer (toy)")
    parser.add_argument("--updates", type=int, default=2000, help="pre-training updates (toy)")
    parser.add_argument("--points", type=int, default=8, help="snapshots along the run")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--distractors", default="driving", help="distractors (toy)")
    parser.add_argument("--episodes", type=int, default=2, help="episodes the mask is scored on")
    parser.add_argument("--override", nargs="*", default=[], help="more seex pretrain options")
    parser.add_argument("--demo", nargs="*", default=[],
                        help="seex demo options of --setting demo, e.g. pretrain_frames=10600")
    parser.add_argument("--root", type=Path, default=Path("/tmp/curves"))
    parser.add_argument("--out", type=Path, default=HERE / "results" / "curve.json")
    parser.add_argument("--table", type=Path, help="print the markdown table of a result file")
    args = parser.parse_args(argv)
    if args.points < 1 or args.updates < 1:
        parser.error("--points and --updates must be >= 1")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.table:
        print(markdown(json.loads(args.table.read_text())))
        return 0
    from timing import machine

    job = plan(args)
    seconds = pretrain(job)
    result = {"machine": machine(), "job": job, "pretrain_seconds": seconds or None,
              "rows": analyse(job, args.episodes)}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    print(markdown(result))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

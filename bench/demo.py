"""``make demo`` from fresh clones, one per seed (a benchmark, not a test): the demo's figures.

For every ``--seeds`` N, in turn: ``git clone`` of this checkout's committed ``HEAD`` into
``--root/sN``, ``make setup`` there (timed on its own: a fresh virtual environment), then
``make demo DEMO_ARGS="seed=N"`` (timed: the demo itself, what its time limit is about). Each
seed's ``summary.json`` (the learned mask's IoU with the true agent mask, the agent's area, which
is the IoU of an all-ones mask, the mask's area, the fine-tuned score) and strip are copied to
``bench/results/demo/summary_sN.json`` and ``separation_sN.png``, and ``--out`` gets every seed
with its wall times, the commit and the machine.

    python bench/demo.py --seeds 0 1 2 --out bench/results/demo.json
    python bench/demo.py --table bench/results/demo.json     # the table of docs/results.md

``--check`` exits 1 unless every seed scores mask IoU >= 0.4 within its time: 20 minutes on a CPU
with native bf16, 35 without.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE))

MIN_IOU = 0.4
#: The demo's time limit in minutes, with and without native bf16.
LIMIT_MINUTES = {True: 20.0, False: 35.0}


def timed(command: list[str], cwd: Path, log: Path) -> float:
    """Run ``command`` in ``cwd`` with its output in ``log``; its wall seconds (exit on failure,
    naming the log)."""
    start = time.perf_counter()
    with log.open("w") as out:
        code = subprocess.run(command, cwd=cwd, stdout=out, stderr=subprocess.STDOUT).returncode
    if code:
        raise SystemExit(f"`{' '.join(command)}` in {cwd} exited with {code}; see {log}")
    return time.perf_counter() - start


def run_seed(seed: int, root: Path, results: Path) -> dict[str, Any]:
    """One fresh clone's set-up and demo; the seed's row."""
    clone = root / f"s{seed}"
    if clone.exists():
        raise SystemExit(f"{clone} exists; remove it or give another --root (a fresh clone is "
                         "what is measured)")
    root.mkdir(parents=True, exist_ok=True)
    subprocess.run(["git", "clone", "--quiet", str(REPO), str(clone)], check=True)
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=clone, check=True,
                            capture_output=True, text=True).stdout.strip()
    setup = timed(["make", "setup"], clone, root / f"setup_s{seed}.log")
    demo = timed(["make", "demo", f"DEMO_ARGS=seed={seed}"], clone, root / f"demo_s{seed}.log")
    summary = json.loads((clone / "demo_runs" / "summary.json").read_text())
    results.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(clone / "demo_runs" / "summary.json", results / f"summary_s{seed}.json")
    shutil.copyfile(summary["strip"] if Path(summary["strip"]).is_absolute()
                    else clone / summary["strip"], results / f"separation_s{seed}.png")
    masks, finetune = summary["separation"], summary["finetune"]
    row = {"seed": seed, "commit": commit, "setup_seconds": setup, "demo_seconds": demo,
           "mask_iou": masks["mask_iou"], "all_ones_iou": masks["agent_area"],
           "mask_area": masks["mask_area"], "score": finetune["normalized_score"],
           "pretrain_frames": finetune["pretrain_frames"]}
    print(json.dumps(row), flush=True)
    return row


def passes(row: dict[str, Any], native_bf16: bool) -> bool:
    """The demo's criterion on one seed: IoU >= 0.4 within the time limit."""
    return (row["mask_iou"] >= MIN_IOU
            and row["demo_seconds"] <= 60 * LIMIT_MINUTES[native_bf16])


def markdown(result: dict[str, Any]) -> str:
    """The seeds as a markdown table."""
    native = bool(result["machine"].get("cpu_native_bf16"))
    lines = ["| seed | demo wall | set-up wall | mask IoU | all-ones IoU | mask area | "
             "walker_walk score | criterion |", "|---|---|---|---|---|---|---|---|"]
    for row in result["rows"]:
        lines.append(
            f"| {row['seed']} | {row['demo_seconds'] / 60:.1f} min | "
            f"{row['setup_seconds'] / 60:.1f} min | {row['mask_iou']:.3f} | "
            f"{row['all_ones_iou']:.3f} | {row['mask_area']:.3f} | {row['score']:.3f} | "
            f"{'met' if passes(row, native) else 'not met'} |")
    return "\n".join(lines)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--root", type=Path, default=Path("/tmp/seex-demo-clones"))
    parser.add_argument("--results", type=Path, default=HERE / "results" / "demo",
                        help="folder for each seed's summary and strip")
    parser.add_argument("--out", type=Path, default=HERE / "results" / "demo.json")
    parser.add_argument("--check", action="store_true", help="exit 1 unless every seed passes")
    parser.add_argument("--table", type=Path, help="print the markdown table of a result file")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.table:
        print(markdown(json.loads(args.table.read_text())))
        return 0
    from timing import machine

    result = {"machine": machine(), "rows": []}
    for seed in args.seeds:
        result["rows"].append(run_seed(seed, args.root, args.results))
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1))  # every finished seed kept
    print(markdown(result))
    print(f"wrote {args.out}")
    native = bool(result["machine"].get("cpu_native_bf16"))
    return 0 if not args.check or all(passes(r, native) for r in result["rows"]) else 1


if __name__ == "__main__":
    sys.exit(main())

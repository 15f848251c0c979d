"""The ``paper`` update, its roofline and a short pre-training on a GPU (``make bench-gpu``).

Three parts (not a test), each measured by another benchmark's own code:

1. ``bench/update.py`` at ``--preset`` (``paper``) for SeeX, Dreamer and Plan2Explore in
   ``--precision`` (``auto``: bf16 on a card that computes it natively) on ``--device``: ms
   per update split into its phases, each agent's peak memory (CUDA: the allocator's peak) and
   the ratios between the agents;
2. ``bench/pipeline.py``: a real ``seex pretrain`` of SeeX on ``--task`` with ``--envs``
   environment worker processes (collection overlaps the updates): frames/s, updates/s and the
   shares of time spent acting, stepping the environments and updating. The first quarter of
   ``--frames`` are seed frames; with ``E`` workers the first walker episodes end at ``E × 1000``
   frames, and updates start only then;
3. ``bench/roofline.py`` for the same agents, preset and precision: the card's measured peaks
   (a ``--square`` matrix product in fp32 and bf16, the bandwidth, one tiny op's time), each
   stage's FLOPs, time, peak at its own shapes and efficiency (``--no-roofline`` skips it).

Writes ``bench/results/gpu_<card>.json`` (``--out`` to choose): ``device_name`` (CUDA:
``torch.cuda.get_device_name``), ``update``, ``pipeline`` and ``roofline`` (the benchmarks' JSON),
``target`` (a SeeX ``paper`` update of at most 100 ms on an H100-class card; ``met`` is only
judged at ``--preset paper`` on CUDA), ``pretrain_2m_hours`` (2M frames at the measured
frames/s, and the updates of 2M frames alone at the measured ms per update) and ``seconds``.

    .venv/bin/python bench/gpu.py                                   # make bench-gpu
    .venv/bin/python bench/gpu.py --device cpu --preset debug --task toy_reach --frames 400 \\
        --log-every 100 --render fast --repeats 1 --warmup 1 --threads 1 --square 256  # CPU
"""

from __future__ import annotations

import argparse
import json
import platform
import re
import tempfile
import time
from pathlib import Path

import pipeline
import roofline
import torch
import update
from timing import machine

from seex.run.config import TrainConfig

AGENTS = ["seex", "dreamer", "plan2explore"]
TARGET_MS = 100.0  # a SeeX paper update on an H100-class card
PROTOCOL_FRAMES = 2_000_000  # the paper's pre-training


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line options."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cuda", help="torch device (cuda, cuda:N, cpu)")
    parser.add_argument("--preset", default="paper", help="agent preset")
    parser.add_argument("--agents", nargs="+", default=AGENTS, help="agents of the update "
                        "part (bench/update.py's NAME[:REWARD][@KEY=VALUE...])")
    parser.add_argument("--precision", default="auto", help="auto (bf16 where native, else "
                        "fp32) | bf16 | fp32 | fp16 (CUDA only)")
    parser.add_argument("--repeats", type=int, default=10, help="timed updates per agent")
    parser.add_argument("--warmup", type=int, default=3, help="untimed updates first")
    parser.add_argument("--threads", type=int, default=4, help="torch CPU threads")
    parser.add_argument("--peak", action=argparse.BooleanOptionalAction, default=True,
                        help="measure each agent's peak memory in a process of its own")
    parser.add_argument("--task", default="walker_stand", help="pre-training task")
    parser.add_argument("--frames", type=int, default=6000, help="pre-training frames (the "
                        "first quarter are seed frames)")
    parser.add_argument("--envs", type=int, default=2, help="environment worker processes")
    parser.add_argument("--render", default="paper", help="render quality: paper | fast")
    parser.add_argument("--log-every", type=int, default=500, help="frames between perf lines")
    parser.add_argument("--roofline", action=argparse.BooleanOptionalAction, default=True,
                        help="part 3: the roofline of the agents' update (bench/roofline.py)")
    parser.add_argument("--square", type=int, default=8192, help="side of the roofline's "
                        "square matrix product (the card's peak)")
    parser.add_argument("--out", default="", help="JSON output (default: "
                        "bench/results/gpu_<card>.json)")
    parser.add_argument("overrides", nargs="*", help="agent config overrides key=value of the "
                        "update part (e.g. channels_last=true)")
    return parser.parse_args(argv)


def device_name(device: str) -> str:
    """The card's name on CUDA, else the processor's; a clear error when CUDA is missing."""
    if device.startswith("cuda"):
        if not torch.cuda.is_available():
            raise SystemExit("bench/gpu.py: CUDA is not available on this machine: run it on "
                             "a GPU machine, or pass --device cpu for the CPU path")
        return torch.cuda.get_device_name(torch.device(device))
    return platform.processor() or platform.machine()


def slug(name: str) -> str:
    """``NVIDIA H100 80GB HBM3`` → ``nvidia-h100-80gb-hbm3`` (for the file name)."""
    return re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-") or "device"


def time_updates(args: argparse.Namespace, folder: Path) -> dict:
    """Part 1: bench/update.py's JSON for the agents at the preset."""
    return update.main(["--presets", args.preset, "--agents", *args.agents,
                        "--device", args.device, "--repeats", str(args.repeats),
                        "--warmup", str(args.warmup), "--threads", str(args.threads),
                        "--out", str(folder / "update.json"), *([] if args.peak else ["--no-peak"]),
                        f"precision={args.precision}", *args.overrides])


def time_pretraining(args: argparse.Namespace, folder: Path) -> dict:
    """Part 2: bench/pipeline.py's JSON for one SeeX pre-training run."""
    return pipeline.main(["--task", args.task, "--agent", "seex", "--preset", args.preset,
                          "--frames", str(args.frames), "--render", args.render,
                          "--envs", str(args.envs), "--log-every", str(args.log_every),
                          "--device", args.device, "--threads", str(args.threads),
                          "--out", str(folder / "pipeline.json")])


def time_roofline(args: argparse.Namespace, folder: Path) -> dict | None:
    """Part 3: bench/roofline.py's JSON for the agents at the preset (``None``: skipped)."""
    if not args.roofline:
        return None
    return roofline.main(["--preset", args.preset, "--agents", *args.agents,
                          "--device", args.device, "--precision", args.precision,
                          "--repeats", str(args.repeats), "--square", str(args.square),
                          "--threads", str(args.threads), "--out", str(folder / "roofline.json"),
                          *args.overrides])


def summary(args: argparse.Namespace, updates: dict, pretraining: dict) -> dict:
    """The target and the 2M-frame projections from the two parts."""
    seex_ms = updates["results"][args.preset]["seex"]["ms_per_update"] \
        if "seex" in args.agents else None
    judged = args.preset == "paper" and args.device.startswith("cuda") and seex_ms is not None
    fps = pretraining["results"][args.render]["fps"]
    hours = {"at_measured_fps": PROTOCOL_FRAMES / fps / 3600}
    if seex_ms is not None and args.preset == "paper":  # the paper preset keeps the protocol's
        updates_2m = PROTOCOL_FRAMES / TrainConfig().train_every  # schedule: one update per 10
        hours["updates_alone"] = updates_2m * seex_ms / 1000 / 3600
    target = {"what": f"a SeeX paper update <= {TARGET_MS:.0f} ms on an H100-class card",
              "target_ms": TARGET_MS, "seex_ms": seex_ms,
              "met": (seex_ms <= TARGET_MS) if judged else None}
    return {"target": target, "pretrain_2m_hours": hours}


def main(argv: list[str] | None = None) -> dict:
    """Run both parts, print the target and the projections, write the JSON."""
    args = parse(argv)
    name = device_name(args.device)
    out = Path(args.out or f"bench/results/gpu_{slug(name)}.json")
    start = time.perf_counter()
    print(f"== {name}: {args.preset} update of {', '.join(args.agents)} ({args.precision})",
          flush=True)
    with tempfile.TemporaryDirectory(prefix="seex-gpu-") as tmp:
        updates = time_updates(args, Path(tmp))
        seconds = {"update": time.perf_counter() - start}
        print(f"== {name}: seex pretrain, {args.frames} frames, {args.envs} environment workers",
              flush=True)
        pretraining = time_pretraining(args, Path(tmp))
        seconds["pipeline"] = time.perf_counter() - start - seconds["update"]
        print(f"== {name}: roofline of the {args.preset} update", flush=True)
        roof = time_roofline(args, Path(tmp))
    seconds["roofline"] = time.perf_counter() - start - seconds["update"] - seconds["pipeline"]
    seconds["total"] = time.perf_counter() - start
    data = {"device_name": name, "device": args.device, "machine": machine(args.device),
            "torch": torch.__version__,
            "args": vars(args), **summary(args, updates, pretraining), "seconds": seconds,
            "update": updates, "pipeline": pretraining, "roofline": roof}
    target, hours = data["target"], data["pretrain_2m_hours"]
    verdict = {True: "met", False: "not met", None: "not judged (paper preset on CUDA only)"}
    if target["seex_ms"] is not None:
        print(f"target: {target['what']}: SeeX {target['seex_ms']:.0f} ms, "
              f"{verdict[target['met']]}")
    print("2M pre-training frames: " + ", ".join(f"{k.replace('_', ' ')} {v:.1f} h"
                                                 for k, v in hours.items()))
    print(f"bench/gpu.py took {seconds['total'] / 60:.1f} min; writing {out}")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(data, indent=1) + "\n")
    return data


if __name__ == "__main__":
    main()

"""How an update's cost grows with its work: update time and FLOPs against one factor at a time,
with the fitted exponent of each (a benchmark, not a test).

From a preset's agent config (the base), each factor is varied alone over ``--multipliers`` of
its base value (rounded to whole numbers): ``batch`` (``batch_size``, B), ``length``
(``batch_length``, T), ``horizon`` (``behavior.horizon``, H) and ``heads``
(``intrinsic.heads``, K); ``image`` (``world_model.image_size``, the side S of the square
images, on synthetic batches of that size) takes the sides ``--image-sizes`` instead (multiples
of 8 from 48 on, ``seex/nets/conv.py``; 64 is the base). At each point the agent is built
afresh, one update is counted (``bench/roofline.py``'s ``FlopCounterMode`` pass, also the
warm-up) and ``--repeats`` are timed (median; ``bench/roofline.py``'s stages). The exponent of
a factor is the slope of log(time) on log(work), least squares over its points
(``time ∝ work^exponent``), and the same for the FLOPs and for each stage's time; the work is
the factor's value, except for ``image``: its pixel count S², what the convolutions' work grows
with (an exponent against the side is twice that).

    python bench/scaling.py --preset small --agent seex --threads 2 --repeats 2
    python bench/scaling.py --preset debug --factors batch heads --multipliers 1 2 --plot ''
    python bench/scaling.py --factors image --merge   # image added to the JSON's factors

Writes ``bench/results/scaling.json`` (``{"machine", "points": {FACTOR: [{"value", "work",
"ms", "gflop", "stages_ms"}]}, "exponents": {FACTOR: {"time", "flops", "stages"}}}``) and the
plot ``--plot`` (a PNG; ``''``: none). ``--merge`` keeps the factors ``--out`` already holds
that this run does not measure (it must have been measured with the same agent, preset,
precision, repeats, threads and machine) and plots them all.
"""

from __future__ import annotations

import argparse
import gc
import json
import statistics
from pathlib import Path

import numpy as np
import roofline
import torch
import update
from timing import machine

from seex.agent import load_agent_config
from seex.errors import SeexError
from seex.nets.image import check_image_size

#: factor: (config key, what it is)
FACTORS = {"batch": ("batch_size", "batch size B"), "length": ("batch_length", "sequence length T"),
           "horizon": ("behavior.horizon", "imagination horizon H"),
           "heads": ("intrinsic.heads", "disagreement heads K"),
           "image": ("world_model.image_size", "image pixels S²")}
#: what a merged JSON must share with this run (top level, and of its machine)
SAME = ("agent", "preset", "precision", "repeats")
SAME_MACHINE = ("cpu", "cores", "cpu_native_bf16", "cpu_capability", "torch", "torch_threads")


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line options."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="small", help="the base's agent preset")
    parser.add_argument("--agent", default="seex", help="agent (bench/update.py's spec)")
    parser.add_argument("--factors", nargs="+", default=list(FACTORS), choices=list(FACTORS),
                        help="factors varied, each alone")
    parser.add_argument("--multipliers", nargs="+", type=float, default=[0.5, 1, 2, 4],
                        help="each factor's values, as multiples of its base value")
    parser.add_argument("--image-sizes", nargs="+", type=int, default=[64, 80, 96, 128],
                        help="the image factor's sides S (multiples of 8 from 48 on)")
    parser.add_argument("--device", default="cpu", help="torch device")
    parser.add_argument("--precision", default="fp32", help="agent precision")
    parser.add_argument("--repeats", type=int, default=2, help="timed updates per point")
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    parser.add_argument("--out", default="bench/results/scaling.json", help="JSON output")
    parser.add_argument("--plot", default="docs/img/scaling.png", help="PNG ('': none)")
    parser.add_argument("--merge", action="store_true",
                        help="keep the other factors --out holds, plot them all")
    parser.add_argument("overrides", nargs="*", help="config overrides key=value of the base")
    args = parser.parse_args(argv)
    if args.repeats < 1 or min(args.multipliers) <= 0:
        parser.error("--repeats and --multipliers must be positive")
    try:
        for side in args.image_sizes:
            check_image_size(side, "--image-sizes")
    except SeexError as error:
        parser.error(str(error))
    return args


def base_value(config, factor: str) -> int:
    """The factor's value in ``config`` (an agent config)."""
    value = config
    for part in FACTORS[factor][0].split("."):
        value = getattr(value, part)
    return value


def work(factor: str, value: int) -> int:
    """What the exponent is fitted against: the value; the pixel count for ``image``."""
    return value * value if factor == "image" else value


def values(args: argparse.Namespace, config, factor: str) -> list[int]:
    """The factor's points: its base value times each multiplier, whole and distinct (the
    image: ``--image-sizes``)."""
    base = base_value(config, factor)
    chosen = args.image_sizes if factor == "image" else [base * m for m in args.multipliers]
    points = sorted({max(1, round(value)) for value in chosen})
    if len(points) < 2:
        raise SystemExit(f"scaling: {factor} takes one value only ({points}): give "
                         f"--multipliers that differ")
    return points


def point(args: argparse.Namespace, factor: str, value: int) -> dict:
    """Update time (median, by stage) and FLOPs with ``factor`` at ``value``."""
    spec = f"{args.agent}@{FACTORS[factor][0]}={value}"
    agent, batch, reward, *_ = update.build(args.preset, spec, args)
    flops, _ = roofline.count_update(agent, batch, reward)  # also the warm-up
    runs = [roofline.time_update(agent, batch, reward) for _ in range(args.repeats)]
    del agent, batch
    gc.collect()
    stages = {name: statistics.median(run[name] for run in runs) for name in roofline.STAGES}
    return {"value": value, "work": work(factor, value),
            "ms": statistics.median(run["total"] for run in runs),
            "gflop": sum(sum(f.values()) for f in flops.values()) / 1e9, "stages_ms": stages,
            "stages_gflop": {name: sum(f.values()) / 1e9 for name, f in flops.items()}}


def exponent(xs: list[float], ys: list[float]) -> float | None:
    """Least-squares slope of log(y) on log(x); ``None`` where a y is not positive."""
    if min(ys) <= 0:
        return None
    return float(np.polyfit(np.log(xs), np.log(ys), 1)[0])


def exponents(points: list[dict]) -> dict:
    """Time's, FLOPs' and each stage's time's exponent over one factor's points (against their
    work; a JSON written before the work was recorded: the value)."""
    xs = [p.get("work", p["value"]) for p in points]
    return {"time": exponent(xs, [p["ms"] for p in points]),
            "flops": exponent(xs, [p["gflop"] for p in points]),
            "stages": {name: exponent(xs, [p["stages_ms"][name] for p in points])
                       for name in roofline.STAGES}}


def plot(data: dict, path: Path) -> None:
    """Time and FLOPs over their base value against each factor's work over its base's,
    log-log."""
    import matplotlib
    import matplotlib.ticker
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharex=True)
    for factor, points in data["points"].items():
        base = next(p for p in points if p["value"] == data["base"][factor])
        xs = [p.get("work", p["value"]) / base.get("work", base["value"]) for p in points]
        for axis, key in zip(axes, ("ms", "gflop"), strict=True):
            slope = data["exponents"][factor]["time" if key == "ms" else "flops"]
            axis.plot(xs, [p[key] / base[key] for p in points], "o-",
                      label=f"{FACTORS[factor][1]} ({slope:.2f})")
    ratios = sorted({work(f, p["value"]) / work(f, data["base"][f])
                     for f, ps in data["points"].items() for p in ps})
    for axis, title in zip(axes, ("update time", "FLOPs"), strict=True):
        axis.plot(ratios, ratios, "k:", label="proportional (1.00)")
        axis.set(xscale="log", yscale="log", title=f"{title} / base (exponent)",
                 xlabel="work / base work (the value; for the image, its pixels)")
        for scale in (axis.xaxis, axis.yaxis):  # ticks at powers of 2
            scale.set_major_locator(matplotlib.ticker.LogLocator(base=2))
            scale.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}"))
            scale.set_minor_formatter(matplotlib.ticker.NullFormatter())
        axis.legend(fontsize=8)
    where = data["machine"]
    figure.suptitle(f"{data['agent']} update, {data['preset']} base, {data['precision']}, "
                    f"{where['cpu']}, {where['torch_threads']} threads", fontsize=9)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)


def merged(path: Path, data: dict, factors: list[str]) -> dict | None:
    """The factors of ``path`` (a JSON of this script) that this run does not measure, checked
    to come from the same agent, preset, precision, repeats, threads and machine as ``data``;
    ``None`` when there is no file. Exits with one line on a mismatch."""
    if not path.exists():
        return None
    old = json.loads(path.read_text())
    differ = [key for key in SAME if old.get(key) != data[key]]
    differ += [f"machine.{key}" for key in SAME_MACHINE
               if old["machine"].get(key) != data["machine"][key]]
    if differ:
        shown = ", ".join(f"{key} {_get(old, key)!r} here {_get(data, key)!r}" for key in differ)
        raise SystemExit(f"scaling: --merge: {path} was measured differently ({shown}); "
                         f"measure every factor again without --merge, or give another --out")
    return {key: {f: v for f, v in old[key].items() if f not in factors}
            for key in ("points", "base", "exponents")}


def _get(data: dict, key: str):
    """``data[key]``, ``key`` dotted (``machine.cpu``)."""
    for part in key.split("."):
        data = data.get(part)
    return data


def main(argv: list[str] | None = None) -> dict:
    """Measure every factor's points, print the exponents, write the JSON and the plot."""
    args = parse(argv)
    args.overrides = [f"precision={args.precision}", *args.overrides]
    torch.set_num_threads(args.threads)
    config = load_agent_config(args.preset, update.parse_spec(args.agent)[0], "walker",
                               args.overrides)
    grid = {factor: values(args, config, factor) for factor in args.factors}  # before work
    data = {"machine": machine(args.device), "agent": args.agent, "preset": args.preset,
            "precision": args.precision, "repeats": args.repeats, "points": {},
            "base": {}, "exponents": {}}
    kept = merged(Path(args.out), data, args.factors) if args.merge else None
    point(args, args.factors[0], base_value(config, args.factors[0]))  # the process warms up
    print(f"{'factor':<9}{'value':>7}{'ms':>9}{'GFLOP':>9}")
    for factor, points in grid.items():
        base = base_value(config, factor)
        data["base"][factor] = base if base in points else points[0]
        data["points"][factor] = []
        for value in points:
            row = point(args, factor, value)
            data["points"][factor].append(row)
            print(f"{factor:<9}{value:>7}{row['ms']:>9.0f}{row['gflop']:>9.2f}", flush=True)
        data["exponents"][factor] = exponents(data["points"][factor])
        slopes = data["exponents"][factor]
        print(f"{factor:<9}exponent: time {slopes['time']:.2f}, FLOPs {slopes['flops']:.2f}")
    if kept is not None:
        for key in ("points", "base", "exponents"):
            data[key] = {**kept[key], **data[key]}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(data, indent=1) + "\n")
    if args.plot:
        plot(data, Path(args.plot))
    return data


if __name__ == "__main__":
    main()

"""A roofline of one update: its floating-point work by stage, each stage's time, the machine's
peak for the same operations, and the time no counted work explains (a benchmark, not a test).

For each agent (``bench/update.py``'s specs, on its synthetic replay batch) at each preset, one
update is split into stages, each moment of it belonging to the innermost stage open:

* ``world_model_forward``: the world model's loss (``WorldModel.loss``);
* ``world_model_backward``: the rest of the world-model step: backward pass, gradient clipping,
  weight decay and Adam;
* ``intrinsic``: training the intrinsic heads on replay (forward, backward and step);
* ``reward``: labelling the imagined transitions, forward only (the intrinsic module's reward
  in pre-training, the reward head for an extrinsic update); its backward, for the actor's
  dynamics gradients, belongs to ``behavior``;
* ``behavior``: imagination, actor and critic losses, their backward passes and steps;
* ``other``: the rest of ``Agent.update`` (the batch's image conversion, the metrics).

Three measurements per agent:

1. **Work** — one update under ``torch.utils.flop_counter.FlopCounterMode`` (also the warm-up):
   FLOPs by stage and by op (matrix products and convolutions; ``addmm_`` and ``baddbmm_``,
   which seex's fast paths call in place and torch's table lacks, are counted with the formulas
   of ``addmm`` and ``baddbmm``). Beside it a dispatch mode records, per stage, every counted
   op's shapes, strides and dtypes (its *signature*), and the other ops: how many, and the bytes
   of their tensors. Checked: the encoder's first convolution and a linear layer of the agent,
   counted forward and backward, against the hand count ``2·N·C_out·H_out·W_out·C_in·k²``
   (``2·N·in·out`` for a linear layer; the backward twice that); the signatures' FLOPs add up
   to the counter's in every stage.
2. **Time** — ``--repeats`` updates without counting, median milliseconds per stage.
3. **Peaks** — every signature replayed alone on random tensors of the same shapes, strides and
   dtype (``timing.best_ms``, after each timed update: the machine's drift hits both alike;
   median over the repeats): the stage's ``peak`` is its FLOPs over the time its counted ops
   take alone (split into its matrix products, ``gemm``, and convolutions, ``conv``); and the
   machine's: a large square matrix product in fp32 and bf16 (``--square``), the bandwidth of
   an element-wise add of large tensors, and the time of one tiny op (dispatch).

Per stage: ``gflops`` achieved (FLOPs / time), ``efficiency`` = FLOPs / (time × peak), i.e. the
share of the stage's time its counted ops take at their own speed alone (the five that take
longest alone: ``top_counted``), and
``square_efficiency`` against the square product's peak; ``unexplained_ms`` = time − counted
ops alone, with two lower bounds of what it is made of: the other ops' bytes at the measured
bandwidth (``elementwise_ms``) and their number of calls at the tiny op's time
(``dispatch_ms``); the rest is Python, autograd's bookkeeping, sampling and allocation. The
other ops with the most bytes are named (``top_other``). The whole update gets the same.

    python bench/roofline.py --preset paper --agents dreamer plan2explore seex --threads 2
    python bench/roofline.py --preset small --threads 1 --out bench/results/roofline_small.json
    python bench/roofline.py --device cuda --precision auto   # on a GPU (make bench-gpu)

Writes ``bench/results/roofline.json``: ``{"machine", "peaks": {"square_fp32_gflops", ...},
"results": {PRESET: {AGENT: {"stages": {STAGE: {...}}, "update": {...}, "hand_check"}}}}``.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import functools
import gc
import json
import statistics
import time
from pathlib import Path
from typing import Any, NamedTuple

import torch
import update
from timing import best_ms, machine
from torch.utils._python_dispatch import TorchDispatchMode
from torch.utils._pytree import tree_flatten
from torch.utils.flop_counter import FlopCounterMode, flop_registry

aten = torch.ops.aten
STAGES = ("world_model_forward", "world_model_backward", "intrinsic", "reward", "behavior",
          "other")


def _as_given(formula):
    """``formula`` (already taking tensors, as torch's table holds it) for ``custom_mapping``."""
    def counted(*args, **kwargs):
        return formula(*args, **kwargs)
    counted._get_raw = True  # FlopCounterMode: do not wrap it again
    return counted


#: In-place products torch's FLOP table lacks, counted with their out-of-place formulas.
IN_PLACE = {aten.addmm_: _as_given(flop_registry[aten.addmm]),
            aten.baddbmm_: _as_given(flop_registry[aten.baddbmm])}
AGENTS = ["dreamer", "plan2explore", "seex"]
DTYPES = {"fp32": torch.float32, "bf16": torch.bfloat16}
#: Ops that allocate without touching memory: no bytes counted for them.
ALLOCATING = {"empty", "empty_like", "empty_strided", "new_empty", "new_empty_strided"}


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line options."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", nargs="+", default=["small"], help="presets")
    parser.add_argument("--agents", nargs="+", default=AGENTS,
                        help="agents NAME[:REWARD][@KEY=VALUE...] (bench/update.py's specs)")
    parser.add_argument("--device", default="cpu", help="torch device")
    parser.add_argument("--precision", default="fp32",
                        help="agent precision: fp32 (default), auto, bf16 (fp16: CUDA)")
    parser.add_argument("--repeats", type=int, default=2, help="timed updates (median)")
    parser.add_argument("--op-repeats", type=int, default=1,
                        help="timed blocks of each op replayed alone after each timed update "
                             "(fastest)")
    parser.add_argument("--square", type=int, default=4096,
                        help="side of the square matrix product of the machine's peak")
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    parser.add_argument("--out", default="bench/results/roofline.json", help="JSON output")
    parser.add_argument("--merge", action="store_true", help="keep the presets and agents of "
                        "an existing --out file (same machine) that this run does not measure")
    parser.add_argument("overrides", nargs="*", help="config overrides key=value of every agent")
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.op_repeats < 1 or args.square < 1:
        parser.error("--repeats, --op-repeats and --square must be positive")
    return args


# ------------------------------------------------------------------------------- stages
class Meter:
    """Seconds (and, with a ``FlopCounterMode``, FLOPs by op) of nested stages, each moment
    belonging to the innermost stage open; has :meth:`update.Stopwatch.timed`."""

    def __init__(self, device: torch.device, counter: FlopCounterMode | None = None):
        self.device, self.counter = torch.device(device), counter
        self.stack: list[str] = []
        self.seconds: dict[str, float] = collections.defaultdict(float)
        self.flops: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
        self._mark, self._counted = time.perf_counter(), collections.Counter()

    def _switch(self) -> None:
        """Close the current stretch: its time (and FLOPs) go to the innermost open stage."""
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        now = time.perf_counter()
        if self.stack:
            self.seconds[self.stack[-1]] += now - self._mark
            if self.counter is not None:
                counts = collections.Counter(
                    {str(op): n for op, n in self.counter.flop_counts["Global"].items()})
                self.flops[self.stack[-1]].update(counts - self._counted)
                self._counted = counts
        self._mark = now

    @contextlib.contextmanager
    def stage(self, name: str):
        """The block is ``name``'s, but for the stages opened inside it."""
        self._switch()
        self.stack.append(name)
        try:
            yield
        finally:
            self._switch()
            self.stack.pop()

    def timed(self, name: str, function):
        """``function``, each call in stage ``name``."""
        @functools.wraps(function)
        def wrapper(*args, **kwargs):
            with self.stage(name):
                return function(*args, **kwargs)
        return wrapper


def stage_targets(agent, reward: str) -> list[tuple[object, str, str]]:
    """``(owner, method, stage)`` of an update's stages (see the module docstring)."""
    model = agent.world_model
    targets = [(agent, "train_world_model", "world_model_backward"),
               (model, "loss", "world_model_forward"), (agent, "train_intrinsic", "intrinsic"),
               (agent, "train_behavior", "behavior")]
    if reward == "intrinsic" and agent.intrinsic is not None:
        return [*targets, (agent.intrinsic, "reward", "reward")]
    return [*targets, (model, "imagined_reward", "reward"), (model, "start_reward", "reward")]


def run_update(agent, batch: dict, reward: str, meter: Meter) -> None:
    """One ``agent.update`` with its stages measured by ``meter``."""
    with update.instrumented(agent, meter, stage_targets(agent, reward)), meter.stage("other"):
        agent.update(batch, reward=reward)


def time_update(agent, batch: dict, reward: str) -> dict[str, float]:
    """Milliseconds of one update by stage, and ``total``."""
    meter = Meter(agent.device)
    run_update(agent, batch, reward, meter)
    times = {name: 1e3 * meter.seconds.get(name, 0.0) for name in STAGES}
    return {**times, "total": sum(times.values())}


# --------------------------------------------------------------------------------- work
class Spec(NamedTuple):
    """A tensor's shape, strides, dtype and device: what replaying an op needs."""
    shape: tuple
    stride: tuple
    dtype: torch.dtype
    device: str


def spec(value: Any) -> Any:
    """Tensors → :class:`Spec`, lists → tuples, dicts → sorted pairs (hashable)."""
    if isinstance(value, torch.Tensor):
        return Spec(tuple(value.shape), tuple(value.stride()), value.dtype, str(value.device))
    if isinstance(value, list | tuple):
        return tuple(spec(v) for v in value)
    if isinstance(value, dict):
        return tuple(sorted((k, spec(v)) for k, v in value.items()))
    return value


def materialise(value: Any) -> Any:
    """:func:`spec` undone with random tensors of the same shapes, strides and dtypes."""
    if isinstance(value, Spec):
        extent = 1 + sum((n - 1) * s for n, s in zip(value.shape, value.stride, strict=True))
        base = torch.randn(max(extent, 1) if all(value.shape) else 0, device=value.device)
        return base.to(value.dtype).as_strided(value.shape, value.stride)
    if isinstance(value, tuple):
        return [materialise(v) for v in value]
    return value


class Recorder(TorchDispatchMode):
    """Inside a ``FlopCounterMode``: per stage of ``meter``, the counted ops' signatures and
    calls, every op's calls, and the other (non-view) ops' calls and tensor bytes."""

    def __init__(self, meter: Meter, registry: dict):
        super().__init__()
        self.meter, self.registry = meter, registry
        self.counted: dict[str, collections.Counter] = collections.defaultdict(
            collections.Counter)
        self.ops: dict[tuple, tuple] = {}  # signature -> (op, args spec, kwargs spec, FLOPs)
        self.calls: collections.Counter = collections.Counter()
        self.other: dict[str, dict[str, list[int]]] = collections.defaultdict(
            lambda: collections.defaultdict(lambda: [0, 0]))

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        out = func(*args, **kwargs)
        stage = self.meter.stack[-1] if self.meter.stack else "other"
        self.calls[stage] += 1
        packet = func._overloadpacket
        if packet in self.registry:
            key = (str(func), spec(args), spec(kwargs))
            self.counted[stage][key] += 1
            if key not in self.ops:
                flops = self.registry[packet](*args, **kwargs, out_val=out)
                self.ops[key] = (func, key[1], key[2], flops)
        elif not func.is_view and str(packet).removeprefix("aten.") not in ALLOCATING:
            tensors = [t for t in tree_flatten((args, kwargs, out))[0]
                       if isinstance(t, torch.Tensor)]
            entry = self.other[stage][str(packet).removeprefix("aten.")]
            entry[0] += 1
            entry[1] += sum(t.numel() * t.element_size() for t in tensors)
        return out


def count_update(agent, batch: dict, reward: str) -> tuple[dict, Recorder]:
    """One update under ``FlopCounterMode`` and a :class:`Recorder`: ``({stage: {op:
    FLOPs}}, recorder)``; raises if the signatures' FLOPs and the counter's disagree."""
    with FlopCounterMode(display=False, custom_mapping=IN_PLACE) as counter:
        meter = Meter(agent.device, counter)
        with Recorder(meter, counter.flop_registry) as recorder:
            run_update(agent, batch, reward, meter)
    flops = {name: dict(meter.flops.get(name, {})) for name in STAGES}
    for name in STAGES:
        total = sum(n * recorder.ops[key][3] for key, n in recorder.counted[name].items())
        if total != sum(flops[name].values()):
            raise SystemExit(f"roofline: stage {name}: the recorded ops add up to {total} "
                             f"FLOPs, FlopCounterMode counted {sum(flops[name].values())}")
    return flops, recorder


def hand_check(agent) -> dict[str, dict]:
    """The agent's first convolution (on 2 images) and first linear layer (on 8 rows) forward
    and backward under ``FlopCounterMode``, beside their hand counts; raises on a mismatch."""
    modules = list(agent.world_model.modules())
    conv = next(m for m in modules if isinstance(m, torch.nn.Conv2d))
    linear = next(m for m in modules if isinstance(m, torch.nn.Linear))
    device = next(conv.parameters()).device
    image = torch.randn(2, conv.in_channels, 64, 64, device=device, requires_grad=True)
    rows = torch.randn(8, linear.in_features, device=device, requires_grad=True)
    checks = {}
    for name, layer, x in (("conv", conv, image), ("linear", linear, rows)):
        with FlopCounterMode(display=False, custom_mapping=IN_PLACE) as counter:
            out = layer(x)
            forward = counter.get_total_flops()
            out.sum().backward()
        macs = out.numel() * (x.shape[1] if name == "linear" else
                              conv.in_channels * conv.kernel_size[0] * conv.kernel_size[1])
        hand = {"forward": 2 * macs, "backward": 4 * macs}
        counted = {"forward": forward, "backward": counter.get_total_flops() - forward}
        checks[name] = {"layer": repr(layer), "input": list(x.shape), "hand": hand,
                        "counted": counted}
        if hand != counted:
            raise SystemExit(f"roofline: FlopCounterMode counts {counted} FLOPs for {layer!r} "
                             f"on {list(x.shape)}, the hand count is {hand}")
    return checks


# -------------------------------------------------------------------------------- peaks
def machine_peaks(args: argparse.Namespace) -> dict[str, float]:
    """The square product's GFLOP/s in fp32 and bf16, the element-wise bandwidth (GB/s of an
    add of three 128 MiB tensors) and one tiny op's microseconds."""
    n, device, peaks = args.square, args.device, {}
    for label, dtype in DTYPES.items():
        a = torch.randn(n, n, device=device).to(dtype)
        ms = best_ms(lambda a=a: torch.mm(a, a), args.op_repeats, device)
        peaks[f"square_{label}_gflops"] = 2 * n**3 / ms / 1e6
    size = 2**25
    a, b, c = (torch.randn(size, device=device) for _ in range(3))
    ms = best_ms(lambda: torch.add(a, b, out=c), args.op_repeats + 2, device)
    peaks["bandwidth_gbs"] = 3 * 4 * size / ms / 1e6
    tiny = torch.zeros(1, device=device)
    peaks["tiny_op_us"] = 1e3 * best_ms(lambda: torch.add(tiny, tiny), args.op_repeats + 2,
                                        device)
    peaks["square"] = n
    return peaks


def op_times(recorder: Recorder, repeats: int, device: str) -> dict[tuple, float]:
    """Each signature's milliseconds replayed alone (``timing.best_ms``)."""
    times = {}
    for key, (func, args, kwargs, _) in recorder.ops.items():
        call = functools.partial(func, *materialise(args), **dict(materialise(kwargs)))
        with torch.no_grad():
            times[key] = best_ms(call, repeats, device)
        del call
    return times


# ------------------------------------------------------------------------------ results
def stage_row(flops: dict[str, int], counted: collections.Counter, recorder: Recorder,
              stage: str, ms: float, cache: dict, peaks: dict, precision: str) -> dict:
    """One stage's (or the update's) roofline from its FLOPs, signatures and time."""
    alone = {"gemm": 0.0, "conv": 0.0}
    work = {"gemm": 0, "conv": 0}
    slowest = []
    for key, n in counted.items():
        kind = "conv" if "conv" in key[0] else "gemm"
        alone[kind] += n * cache[key]
        work[kind] += n * recorder.ops[key][3]
        shapes = [list(a.shape) for a in key[1] if isinstance(a, Spec)]
        slowest.append({"op": key[0], "shapes": shapes, "calls": n, "alone_ms": n * cache[key],
                        "gflops": gflops(recorder.ops[key][3], cache[key])})
    slowest.sort(key=lambda op: -op["alone_ms"])
    total, alone_ms = sum(flops.values()), sum(alone.values())
    square = peaks["square_bf16_gflops" if precision == "bf16" else "square_fp32_gflops"]
    other = recorder_other(recorder, stage)
    other_bytes = sum(b for _, b in other.values())
    calls = sum(recorder.calls[s] for s in ([stage] if stage in STAGES else STAGES))
    return {
        "ms": ms, "gflop": total / 1e9, "gflops": gflops(total, ms),
        "flops_by_op": flops, "peak_gflops": gflops(total, alone_ms),
        "gemm_peak_gflops": gflops(work["gemm"], alone["gemm"]),
        "conv_peak_gflops": gflops(work["conv"], alone["conv"]),
        "counted_alone_ms": alone_ms, "efficiency": alone_ms / ms if ms > 0 else None,
        "square_efficiency": gflops(total, ms) / square if ms > 0 else None,
        "unexplained_ms": ms - alone_ms, "other_ops": sum(c for c, _ in other.values()),
        "other_gb": other_bytes / 1e9, "elementwise_ms": other_bytes / peaks["bandwidth_gbs"] / 1e6,
        "ops": calls, "dispatch_ms": calls * peaks["tiny_op_us"] / 1e3,
        "top_other": [{"op": op, "calls": c, "gb": b / 1e9} for op, (c, b) in
                      sorted(other.items(), key=lambda item: -item[1][1])[:4]],
        "top_counted": slowest[:5]}


def recorder_other(recorder: Recorder, stage: str) -> dict[str, tuple[int, int]]:
    """``{op: (calls, bytes)}`` of the other ops of ``stage`` (``update``: of every stage)."""
    merged: dict[str, list[int]] = collections.defaultdict(lambda: [0, 0])
    for name in [stage] if stage in STAGES else STAGES:
        for op, (calls, nbytes) in recorder.other[name].items():
            merged[op][0] += calls
            merged[op][1] += nbytes
    return {op: (c, b) for op, (c, b) in merged.items()}


def gflops(flops: float, ms: float) -> float | None:
    """GFLOP/s of ``flops`` in ``ms`` milliseconds (``None`` without time)."""
    return flops / ms / 1e6 if ms > 0 else None


def measure(preset: str, spec_: str, args: argparse.Namespace, peaks: dict) -> dict:
    """The roofline of one agent at one preset (see the module docstring)."""
    agent, batch, reward, config, overrides = update.build(preset, spec_, args)
    checks = hand_check(agent)
    flops, recorder = count_update(agent, batch, reward)  # also the warm-up
    runs, alone = [], collections.defaultdict(list)
    for _ in range(args.repeats):  # the update and its ops alone in turn: the machine's
        runs.append(time_update(agent, batch, reward))  # drift hits both alike
        for key, value in op_times(recorder, args.op_repeats, args.device).items():
            alone[key].append(value)
    ms = {key: statistics.median(run[key] for run in runs) for key in runs[0]}
    cache = {key: statistics.median(values) for key, values in alone.items()}
    precision = agent.precision
    del agent, batch
    gc.collect()
    stages = {name: stage_row(flops[name], recorder.counted[name], recorder, name, ms[name],
                              cache, peaks, precision) for name in STAGES}
    every = sum((recorder.counted[name] for name in STAGES), collections.Counter())
    by_op = sum((collections.Counter(flops[name]) for name in STAGES), collections.Counter())
    whole = stage_row(dict(by_op), every, recorder, "update", ms["total"], cache, peaks,
                      precision)
    return {"stages": stages, "update": whole, "hand_check": checks, "precision": precision,
            "reward": reward, "batch": [config.batch_size, config.batch_length],
            "horizon": config.behavior.horizon, "overrides": overrides,
            "repeats": args.repeats, "signatures": len(recorder.ops)}


def show(preset: str, spec_: str, row: dict) -> None:
    """Print one agent's roofline."""
    print(f"{preset} {spec_} ({row['precision']}, reward {row['reward']}): "
          f"{row['update']['ms']:.0f} ms, {row['update']['gflop']:.1f} GFLOP")
    print(f"  {'stage':<22}{'GFLOP':>8}{'ms':>9}{'GFLOP/s':>9}{'peak':>8}{'eff':>6}"
          f"{'sq.eff':>7}{'unexpl.':>9}{'elem.':>8}{'disp.':>7}  largest other ops")
    for name, stage in [*row["stages"].items(), ("update", row["update"])]:
        top = ", ".join(f"{t['op']} {t['gb']:.2f} GB" for t in stage["top_other"][:2])
        print(f"  {name:<22}{stage['gflop']:>8.2f}{stage['ms']:>9.0f}"
              f"{number(stage['gflops']):>9}{number(stage['peak_gflops']):>8}"
              f"{percent(stage['efficiency']):>6}{percent(stage['square_efficiency']):>7}"
              f"{stage['unexplained_ms']:>9.0f}{stage['elementwise_ms']:>8.0f}"
              f"{stage['dispatch_ms']:>7.0f}  {top}", flush=True)


def number(value: float | None) -> str:
    """A GFLOP/s for the table (``-`` without FLOPs or time)."""
    return "-" if not value else f"{value:.0f}"


def percent(value: float | None) -> str:
    """A share for the table."""
    return "-" if value is None else f"{100 * value:.0f}%"


def main(argv: list[str] | None = None) -> dict:
    """Measure every (preset, agent), print the tables, write the JSON; returns it."""
    args = parse(argv)
    args.overrides = [f"precision={args.precision}", *args.overrides]
    torch.set_num_threads(args.threads)
    where, out = machine(args.device), Path(args.out)
    results = update.previous_results(out, where) if args.merge else {}
    peaks = machine_peaks(args)
    name = where.get("gpu", where["cpu"])
    print(f"== {name}, {args.threads} threads: square {args.square} product "
          f"{peaks['square_fp32_gflops']:.0f} GFLOP/s fp32, {peaks['square_bf16_gflops']:.0f} "
          f"bf16; add {peaks['bandwidth_gbs']:.1f} GB/s; tiny op {peaks['tiny_op_us']:.1f} us",
          flush=True)
    data = {"machine": where, "device_name": name, "peaks": peaks, "args": vars(args),
            "results": results}
    out.parent.mkdir(parents=True, exist_ok=True)
    for preset in args.preset:
        rows = results.setdefault(preset, {})
        for spec_ in args.agents:
            rows[spec_] = measure(preset, spec_, args, peaks)
            show(preset, spec_, rows[spec_])
            out.write_text(json.dumps(data, indent=1) + "\n")  # each agent's row kept
    return data


if __name__ == "__main__":
    main()

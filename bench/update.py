"""Milliseconds per update of SeeX and the one-branch Dreamer, split into parts (not a test).

For each preset and agent, builds the agent, warms up, then times full updates on a synthetic
replay batch of the preset's size, split into world model / intrinsic / behaviour phases, and
reports the median over repeats, the peak memory and three ratios measured in the same process:

* ``seex_over_dreamer``: SeeX's pre-training update (``reward="intrinsic"``: separated world
  model + disagreement heads + behaviour on their reward) over Dreamer's update (one-branch world
  model + behaviour on the reward head, ``reward="extrinsic"``: Dreamer has no intrinsic
  module);
* ``seex_over_dreamer_same_reward``: both with ``reward="extrinsic"`` (the fine-tuning update),
  i.e. the cost of the second branch and the mask alone;
* ``seex_over_plan2explore``: both pre-training with the same disagreement exploration on a
  one- vs a two-branch world model.

    python bench/update.py --presets small paper --agents seex dreamer --repeats 5
    python bench/update.py --presets small --agents seex,dreamer     # commas work too
    python bench/update.py --presets paper --repeats 1      # the paper preset is slow on CPU

Writes ``bench/results/update.json``:
``{"machine": ..., "results": {PRESET: {AGENT: {"ms_per_update", "ms_world_model",
"ms_intrinsic", "ms_behavior", "peak_mb", ...}}}, "seex_over_dreamer": {PRESET: ratio}}``.
Peak memory on CPU is the process's maximum resident set so far (monotone over the run: time
the presets from small to large); on CUDA it is the allocator's peak for that agent.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import platform
import resource
import statistics
import time
from pathlib import Path

import torch

from seex.agent import load_agent_config, make_agent

ACTIONS = 6  # walker's action size


def parse() -> argparse.Namespace:
    """Command-line options."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", default=["small"], help="presets to time")
    parser.add_argument("--agents", nargs="+",
                        default=["seex", "dreamer", "seex:extrinsic", "plan2explore"],
                        help="agents, optionally with the reward of the update (NAME:REWARD); "
                             "default reward: intrinsic if the agent has one, else extrinsic")
    parser.add_argument("--device", default="cpu", help="torch device")
    parser.add_argument("--repeats", type=int, default=5, help="timed updates (median)")
    parser.add_argument("--warmup", type=int, default=2, help="untimed updates first")
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    parser.add_argument("--out", default="bench/results/update.json", help="JSON output")
    parser.add_argument("overrides", nargs="*", help="agent config overrides key=value")
    args = parser.parse_args()
    args.presets = [p for value in args.presets for p in value.split(",") if p]
    args.agents = [a for value in args.agents for a in value.split(",") if a]
    return args


def synthetic_batch(size: int, length: int) -> dict[str, torch.Tensor]:
    """A replay batch ``[B, T, ...]`` of random images and actions."""
    is_first = torch.zeros(size, length, dtype=torch.bool)
    is_first[:, 0] = True
    return {"image": torch.randint(0, 256, (size, length, 64, 64, 3), dtype=torch.uint8),
            "action": torch.rand(size, length, ACTIONS) * 2 - 1,
            "reward": torch.rand(size, length), "is_first": is_first,
            "is_terminal": torch.zeros(size, length, dtype=torch.bool)}


class Stopwatch:
    """Accumulates wall-clock seconds per named phase (synchronising CUDA around each)."""

    def __init__(self, device: torch.device):
        self.device, self.seconds = device, {}

    @contextlib.contextmanager
    def phase(self, name: str):
        """Time the block into ``seconds[name]``."""
        self.sync()
        start = time.perf_counter()
        yield
        self.sync()
        self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - start

    def sync(self) -> None:
        """Wait for queued GPU work."""
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)


def timed_update(agent, batch: dict[str, torch.Tensor], reward: str) -> dict[str, float]:
    """One full update through the agent's three phases, timed; ms per phase and in total."""
    watch = Stopwatch(agent.device)
    with watch.phase("total"):
        data = agent.prepare(batch)
        with watch.phase("world_model"):
            _, output = agent.train_world_model(data, use_reward=reward == "extrinsic")
        with watch.phase("intrinsic"):
            if reward == "intrinsic" and agent.intrinsic is not None:
                agent.train_intrinsic(data, output)
        with watch.phase("behavior"):
            agent.train_behavior(output, reward)
        agent.updates += 1
    return {name: 1000 * seconds for name, seconds in watch.seconds.items()}


def peak_mb(device: torch.device) -> float:
    """Peak memory so far: CUDA allocator peak, or the process's max resident set (CPU)."""
    if device.type == "cuda":
        return torch.cuda.max_memory_allocated(device) / 2**20
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def measure(preset: str, spec: str, args: argparse.Namespace) -> dict[str, float]:
    """Median phase times of one agent (``NAME`` or ``NAME:REWARD``) at one preset."""
    name, _, reward = spec.partition(":")
    config = load_agent_config(preset, name, "walker", args.overrides)
    torch.manual_seed(0)
    agent = make_agent(config, ACTIONS, args.device)
    reward = reward or ("extrinsic" if agent.intrinsic is None else "intrinsic")
    batch = synthetic_batch(config.batch_size, config.batch_length)
    if agent.device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(agent.device)
    for _ in range(args.warmup):
        timed_update(agent, batch, reward)
    runs = [timed_update(agent, batch, reward) for _ in range(args.repeats)]
    median = {key: statistics.median(run[key] for run in runs) for key in runs[0]}
    return {"ms_per_update": median["total"], "ms_world_model": median["world_model"],
            "ms_intrinsic": median["intrinsic"], "ms_behavior": median["behavior"],
            "peak_mb": peak_mb(agent.device), "precision": config.precision,
            "batch": [config.batch_size, config.batch_length], "reward": reward}


RATIOS = {  # name: (numerator, denominator)
    "seex_over_dreamer": ("seex", "dreamer"),  # each agent's own update
    "seex_over_dreamer_same_reward": ("seex:extrinsic", "dreamer"),  # fine-tuning updates
    "seex_over_plan2explore": ("seex", "plan2explore"),  # pre-training, same exploration
}


def machine(device: str, threads: int) -> str:
    """A one-line description of where this ran."""
    if device.startswith("cuda"):
        return f"{torch.cuda.get_device_name(torch.device(device))}, torch {torch.__version__}"
    return (f"{platform.processor() or platform.machine()}, {threads} torch threads, "
            f"torch {torch.__version__}")


def main() -> None:
    """Time every (preset, agent), print a table with the SeeX/Dreamer ratio, write JSON."""
    args = parse()
    torch.set_num_threads(args.threads)
    results: dict[str, dict[str, dict]] = {}
    ratios: dict[str, dict[str, float]] = {}
    print(f"{'preset':<7}{'agent':<16}{'ms/update':>10}{'wm':>9}{'intr':>8}{'behav':>9}"
          f"{'peak MB':>9}")
    for preset in args.presets:
        results[preset] = {}
        for name in args.agents:
            row = measure(preset, name, args)
            results[preset][name] = row
            print(f"{preset:<7}{name:<16}{row['ms_per_update']:>10.0f}"
                  f"{row['ms_world_model']:>9.0f}{row['ms_intrinsic']:>8.0f}"
                  f"{row['ms_behavior']:>9.0f}{row['peak_mb']:>9.0f}", flush=True)
        ratios[preset] = {}
        for label, (top, bottom) in RATIOS.items():
            if {top, bottom} <= set(results[preset]):
                ratio = (results[preset][top]["ms_per_update"]
                         / results[preset][bottom]["ms_per_update"])
                ratios[preset][label] = ratio
                print(f"{preset:<7}{top} / {bottom} = {ratio:.2f}x")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"machine": machine(args.device, args.threads),
                               "results": results, "seex_over_dreamer": ratios},
                              indent=1) + "\n")


if __name__ == "__main__":
    main()

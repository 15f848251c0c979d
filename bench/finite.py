"""The cost of the divergence check over an update (not a test).

After every update the training loop checks that every weight of the agent is finite
(:func:`seex.nets.finite.all_finite` over every floating-point parameter and buffer: one sum
per tensor, stacked, one synchronisation). This builds an agent at a preset, then times its
update and the check taking turns (:func:`timing.interleaved_ms`) on a synthetic replay batch
of the preset's size (``bench/update.py``), and prints both and their ratio.

    python bench/finite.py --preset small --agent seex --repeats 10

Writes ``bench/results/finite.json``: ``{"machine": ..., "preset", "agent", "precision",
"parameters", "tensors", "ms_update", "ms_check", "check_over_update"}``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from timing import interleaved_ms, machine
from update import ACTIONS, synthetic_batch  # bench/update.py

from seex.agent import load_agent_config, make_agent
from seex.nets.finite import all_finite, floating_tensors

RESULTS = Path(__file__).parent / "results" / "finite.json"


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="small")
    parser.add_argument("--agent", default="seex")
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--threads", type=int, default=torch.get_num_threads())
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    config = load_agent_config(args.preset, args.agent, "walker", [])
    torch.manual_seed(0)
    agent = make_agent(config, ACTIONS, "cpu")
    batch = synthetic_batch(agent, config.batch_size, config.batch_length)
    reward = "extrinsic" if agent.intrinsic is None else "intrinsic"
    tensors = floating_tensors(agent)  # listed once, as the loop does
    agent.update(batch, reward=reward)  # warm-up
    ms = interleaved_ms({"update": lambda: agent.update(batch, reward=reward),
                         "check": lambda: all_finite(tensors)}, args.repeats)
    result = {"machine": machine(), "preset": args.preset, "agent": args.agent,
              "precision": agent.precision, "parameters": sum(t.numel() for t in tensors),
              "tensors": len(tensors), "ms_update": ms["update"], "ms_check": ms["check"],
              "check_over_update": ms["check"] / ms["update"]}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"{args.agent} at {args.preset} ({agent.precision}, {args.threads} threads): update "
          f"{ms['update']:.1f} ms, weight check {ms['check']:.3f} ms over {len(tensors)} "
          f"tensors ({result['parameters']} values): {100 * result['check_over_update']:.2f} % "
          "of an update")
    return result


if __name__ == "__main__":
    main()

"""Page faults, seconds and peak memory per update, freed memory kept vs glibc's defaults.

``seex.memory.retain_freed_memory`` (called by ``make_agent`` on a CPU) keeps freed blocks in
the process. This runs the same agent's updates in two fresh processes, one with it and one
with ``SEEX_GLIBC_DEFAULTS=1``, and prints for each update after the first: the minor page
faults (``getrusage``), its seconds, and the process's peak resident memory (``VmHWM``). Not a
test.

    python bench/faults.py --preset paper --agent seex batch_size=25 --threads 2
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import peak
import torch
from timing import machine

from seex.agent import load_agent_config, make_agent


def child(args: argparse.Namespace) -> dict:
    """In this process: build the agent, one untimed update, then ``--updates`` measured."""
    from update import ACTIONS, synthetic_batch  # bench/update.py

    torch.set_num_threads(args.threads)
    config = load_agent_config(args.preset, args.agent, "walker", args.overrides)
    torch.manual_seed(0)
    agent = make_agent(config, ACTIONS, "cpu")
    batch = synthetic_batch(agent, config.batch_size, config.batch_length)
    agent.update(batch, reward=args.reward)
    faults, seconds = [], []
    for _ in range(args.updates):
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        start = time.perf_counter()
        agent.update(batch, reward=args.reward)
        seconds.append(time.perf_counter() - start)
        faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
    return {"faults": faults, "seconds": seconds, "peak_mb": peak.peak_mb("cpu")}


def main() -> None:
    """Both settings in fresh processes; print and write their numbers."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="paper", help="agent preset")
    parser.add_argument("--agent", default="seex", help="agent name")
    parser.add_argument("--reward", default="extrinsic", help="reward of the update")
    parser.add_argument("--updates", type=int, default=4, help="measured updates")
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    parser.add_argument("--out", default="bench/results/faults.json", help="JSON file")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("overrides", nargs="*", help="agent config overrides key=value")
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(args)))
        return
    command = [sys.executable, __file__, "--child", "--preset", args.preset, "--agent",
               args.agent, "--reward", args.reward, "--updates", str(args.updates),
               "--threads", str(args.threads), *args.overrides]
    results = {}
    for name, extra in (("kept", {}), ("glibc_defaults", {"SEEX_GLIBC_DEFAULTS": "1"})):
        done = subprocess.run(command, env={**os.environ, **extra}, capture_output=True,
                              text=True, check=True)
        results[name] = json.loads(done.stdout.strip().splitlines()[-1])
        row = results[name]
        print(f"{name:>15}: page faults {row['faults']}, seconds "
              f"{[round(s, 2) for s in row['seconds']]}, peak {row['peak_mb']:.0f} MiB")
    result = {"machine": machine(),
              "preset": args.preset, "agent": args.agent, "overrides": args.overrides,
              "threads": args.threads, "results": results}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()

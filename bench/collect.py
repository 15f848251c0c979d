"""Agent steps per second of data collection (environment + policy), 1 vs N workers.

Uses the training loop's own pieces: an :class:`~seex.run.workers.EnvPool` and the agent's
``act`` (one batched call for all workers). All variants run in this one process, so the
ratio is measured under the same conditions.

    .venv/bin/python bench/collect.py --task walker_walk --workers 1 2 --preset small
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from seex.agent import load_agent_config, make_agent
from seex.envs import domain_of
from seex.run.workers import EnvPool, EnvSpec


def steps_per_second(task: str, workers: int, steps: int, agent, render: str) -> float:
    """Agent steps (all workers together) per second of act + step, after one warm-up step."""
    pool = EnvPool([EnvSpec(task, "driving", seed, render) for seed in range(workers)])
    try:
        obs = [pool.reset(i, seed=i) for i in range(workers)]
        state, first = None, np.ones(workers, bool)
        start, done = None, 0
        while done < steps + workers:
            batch = {"image": np.stack([o["image"] for o in obs]), "is_first": first}
            action, state = agent.act(batch, state, mode="train")
            pool.step_async(action)
            results = pool.step_wait()
            obs, first = [r[0] for r in results], np.zeros(workers, bool)
            done += workers
            if start is None:
                start, done = time.perf_counter(), 0
        return done / (time.perf_counter() - start)
    finally:
        pool.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="walker_walk")
    parser.add_argument("--preset", default="small")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--render", default="paper")
    parser.add_argument("--out", default="bench/results/collect.json")
    args = parser.parse_args()
    config = load_agent_config(args.preset, "seex", domain_of(args.task))
    probe = EnvPool([EnvSpec(args.task, "none", 0, args.render)])
    agent = make_agent(config, action_dim=probe.action_space.shape[0], device="cpu")
    probe.close()
    rows = {n: steps_per_second(args.task, n, args.steps, agent, args.render)
            for n in args.workers}
    print(f"collection: {args.task}, render={args.render}, seex policy at preset={args.preset}")
    for n, sps in rows.items():
        print(f"  {n} worker(s): {sps:8.1f} agent steps/s  ({sps / rows[args.workers[0]]:.2f}x)")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"machine": platform.platform(), "args": vars(args),
                                          "steps_per_second": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()

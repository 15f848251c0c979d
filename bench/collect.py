"""Agent steps per second of data collection (environment + policy), 1 vs N workers.

Uses the training loop's own pieces: an :class:`~seex.run.workers.EnvPool` (``envs=N``: one
process per environment when N > 1) and the agent's ``act`` (one batched call for all
workers); an environment whose episode ends is reset, as in training. All variants run in this
one process, so the ratio is measured under the same conditions. Writes
``bench/results/collect.json``: ``steps_per_second`` by number of workers, ``ratio_over_first``
(each over the first ``--workers`` value) and ``envs2_over_envs1`` when both were measured.

    .venv/bin/python bench/collect.py --task walker_walk --workers 1 2 --preset small
    .venv/bin/python bench/collect.py --task toy_reach --preset debug --steps 20   # a smoke run
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from timing import machine

from seex.agent import load_agent_config, make_agent
from seex.envs import domain_of
from seex.run.workers import EnvPool, EnvSpec


def steps_per_second(task: str, workers: int, steps: int, agent, render: str) -> float:
    """Agent steps (all workers together) per second of act + step (+ resets at episode
    ends), after one untimed warm-up step."""
    pool = EnvPool([EnvSpec(task, "driving", seed, render) for seed in range(workers)])
    try:
        obs = [pool.reset(i, seed=i) for i in range(workers)]
        state, first, episodes = None, np.ones(workers, bool), workers
        start, done = None, 0
        while done < steps:
            batch = {"image": np.stack([o["image"] for o in obs]), "is_first": first}
            action, state = agent.act(batch, state, mode="train")
            pool.step_async(action)
            results = pool.step_wait()
            obs, first = [r[0] for r in results], np.zeros(workers, bool)
            for i, (_, _, terminated, truncated) in enumerate(results):
                if terminated or truncated:
                    obs[i], first[i], episodes = pool.reset(i, seed=episodes), True, episodes + 1
            done += workers
            if start is None:
                start, done = time.perf_counter(), 0
        return done / (time.perf_counter() - start)
    finally:
        pool.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="walker_walk")
    parser.add_argument("--preset", default="small", help="agent preset of the SeeX policy")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--steps", type=int, default=200, help="timed agent steps per variant")
    parser.add_argument("--render", default="paper", choices=("paper", "fast"))
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's)")
    parser.add_argument("--out", default="bench/results/collect.json")
    args = parser.parse_args()
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    config = load_agent_config(args.preset, "seex", domain_of(args.task))
    probe = EnvPool([EnvSpec(args.task, "none", 0, args.render)])
    torch.manual_seed(0)
    agent = make_agent(config, action_dim=probe.action_space.shape[0], device="cpu")
    probe.close()
    rows = {n: steps_per_second(args.task, n, args.steps, agent, args.render)
            for n in args.workers}
    base = rows[args.workers[0]]
    ratio = {n: sps / base for n, sps in rows.items()}
    print(f"collection: {args.task}, render={args.render}, seex policy at preset={args.preset}")
    for n, sps in rows.items():
        print(f"  {n} worker(s): {sps:8.1f} agent steps/s  ({ratio[n]:.2f}x)")
    result = {"machine": machine(), "torch_threads": torch.get_num_threads(),
              "args": vars(args), "steps_per_second": rows, "ratio_over_first": ratio}
    if {1, 2} <= set(rows):
        result["envs2_over_envs1"] = rows[2] / rows[1]
        print(f"  envs=2 / envs=1: {result['envs2_over_envs1']:.2f}x")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()

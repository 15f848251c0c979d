"""Environment speed: agent steps/s with and without video distractors, paper vs fast render.

Measures walker_walk, quadruped_walk and jaco_reach_top_left with ``distractors="none"`` and
``"driving"`` under both render qualities, plus toy_reach, in one process. The two distractor
settings of a task are timed in interleaved rounds (same machine load for both), and the
compositing cost is reported as ``none_steps_per_s / driving_steps_per_s - 1`` (target
≤ 15 %). Writes ``bench/results/envs.json``.

Usage: ``.venv/bin/python bench/envs.py [--steps 40] [--rounds 3]``
"""

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from seex.envs import make_env
from seex.envs.gl import gl_backend

TASKS = ("walker_walk", "quadruped_walk", "jaco_reach_top_left")
DISTRACTORS = ("none", "driving")
RENDERS = ("paper", "fast")
RESULTS = Path(__file__).parent / "results" / "envs.json"


def time_steps(env, steps: int, rng: np.random.Generator) -> float:
    """Seconds for ``steps`` agent steps with uniform random actions (resets excluded)."""
    shape = env.action_space.shape
    elapsed = 0.0
    for _ in range(steps):
        action = rng.uniform(-1, 1, shape).astype(np.float32)
        start = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(action)
        elapsed += time.perf_counter() - start
        if terminated or truncated:
            env.reset()
    return elapsed


def measure_pair(task: str, render: str, steps: int, rounds: int) -> dict[str, float]:
    """Steps/s of ``none`` and ``driving`` for one task and render, interleaved rounds."""
    envs = {d: make_env(task, distractors=d, seed=0, render=render) for d in DISTRACTORS}
    seconds = dict.fromkeys(DISTRACTORS, 0.0)
    rng = np.random.default_rng(0)
    for env in envs.values():
        env.reset(seed=0)
        time_steps(env, 3, rng)  # warm-up
    for _ in range(rounds):
        for name, env in envs.items():
            seconds[name] += time_steps(env, steps, rng)
    for env in envs.values():
        env.close()
    return {name: steps * rounds / seconds[name] for name in DISTRACTORS}


def measure_toy(steps: int = 3000) -> float:
    env = make_env("toy_reach", distractors="driving", seed=0)
    env.reset(seed=0)
    return steps / time_steps(env, steps, np.random.default_rng(0))


def table(rows: list[dict]) -> str:
    lines = [f"{'task':<22}{'render':<8}{'none sps':>10}{'driving sps':>13}{'cost':>8}"]
    for row in rows:
        lines.append(f"{row['task']:<22}{row['render']:<8}{row['none']:>10.1f}"
                     f"{row['driving']:>13.1f}{row['composite_cost']:>+8.1%}")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=40, help="agent steps per round")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds per pair")
    args = parser.parse_args()
    rows = []
    for task in TASKS:
        for render in RENDERS:
            speed = measure_pair(task, render, args.steps, args.rounds)
            rows.append({"task": task, "render": render, **speed,
                         "composite_cost": speed["none"] / speed["driving"] - 1})
    by_key = {(r["task"], r["render"]): r for r in rows}
    speedups = {t: by_key[t, "fast"]["none"] / by_key[t, "paper"]["none"] for t in TASKS}
    toy = measure_toy()
    print(f"GL backend: {gl_backend()}   CPU cores: {os.cpu_count()}")
    print(table(rows))
    print("fast / paper speed-up (none): "
          + ", ".join(f"{t.split('_')[0]} {s:.1f}x" for t, s in speedups.items()))
    print(f"toy_reach (driving): {toy:.0f} steps/s")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps({
        "gl_backend": gl_backend(), "machine": platform.platform(), "cpus": os.cpu_count(),
        "steps_per_round": args.steps, "rounds": args.rounds, "rows": rows,
        "fast_over_paper": speedups, "toy_reach_steps_per_s": toy}, indent=2) + "\n")
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()

"""Environment speed: agent steps/s with and without video distractors, paper vs fast render.

Measures walker_walk, quadruped_walk and jaco_reach_top_left with ``distractors="none"`` and
``"driving"`` under both render qualities, plus toy_reach, in one process. The two distractor
settings of a task step in lockstep (same seed, same actions, one step of each in turn), so a
busy shared machine slows both alike; the compositing cost is reported as
``none_steps_per_s / driving_steps_per_s - 1`` (target ≤ 15 %), next to the time of the
compositing operation alone. Writes ``bench/results/envs.json``.

Usage: ``.venv/bin/python bench/envs.py [--steps 100] [--tasks walker_walk] [--renders fast]
[--toy-steps 3000] [--out FILE]``
"""

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
from timing import machine

from seex.envs import make_env
from seex.envs.gl import gl_backend
from seex.envs.render import BACKGROUND, SKY

TASKS = ("walker_walk", "quadruped_walk", "jaco_reach_top_left")
DISTRACTORS = ("none", "driving")
RENDERS = ("paper", "fast")
RESULTS = Path(__file__).parent / "results" / "envs.json"


def timed_step(env, action) -> float:
    """Seconds of one ``env.step`` (resetting, untimed, at the end of an episode)."""
    start = time.perf_counter()
    _, _, terminated, truncated, _ = env.step(action)
    elapsed = time.perf_counter() - start
    if terminated or truncated:
        env.reset()
    return elapsed


def measure_pair(task: str, render: str, steps: int) -> dict[str, float]:
    """Steps/s of ``none`` and ``driving`` for one task and render, stepped in lockstep."""
    envs = {d: make_env(task, distractors=d, seed=0, render=render) for d in DISTRACTORS}
    seconds = dict.fromkeys(DISTRACTORS, 0.0)
    rng = np.random.default_rng(0)
    for env in envs.values():
        env.reset(seed=0)
    shape = envs["none"].action_space.shape
    for step in range(steps + 3):  # the first 3 steps warm up
        action = rng.uniform(-1, 1, shape).astype(np.float32)
        for name, env in envs.items():
            elapsed = timed_step(env, action)
            seconds[name] += elapsed if step >= 3 else 0.0
    composite = composite_seconds(envs["driving"])
    for env in envs.values():
        env.close()
    speed = {name: steps / seconds[name] for name in DISTRACTORS}
    return {**speed, "composite_ms": composite * 1e3}


def composite_seconds(env, repeats: int = 200) -> float:
    """Seconds of the compositing operation alone (frame lookup + masked replace)."""
    rgb, category = env.render(), env.segmentation
    start = time.perf_counter()
    for step in range(repeats):
        background = env._stream.frame(step)
        replace = (category == SKY) | (category == BACKGROUND)
        np.where(replace[..., None], background, rgb)
    return (time.perf_counter() - start) / repeats


def measure_toy(steps: int = 3000) -> float:
    """Agent steps/s of toy_reach with the driving background."""
    env = make_env("toy_reach", distractors="driving", seed=0)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, 2)).astype(np.float32)
    return steps / sum(timed_step(env, action) for action in actions)


def table(rows: list[dict]) -> str:
    lines = [f"{'task':<22}{'render':<8}{'none sps':>10}{'driving sps':>13}{'cost':>8}"
             f"{'composite ms':>14}"]
    for row in rows:
        lines.append(f"{row['task']:<22}{row['render']:<8}{row['none']:>10.1f}"
                     f"{row['driving']:>13.1f}{row['composite_cost']:>+8.1%}"
                     f"{row['composite_ms']:>14.3f}")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100, help="timed agent steps per env")
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), help="MuJoCo tasks")
    parser.add_argument("--renders", nargs="+", default=list(RENDERS), choices=RENDERS)
    parser.add_argument("--toy-steps", type=int, default=3000, help="timed toy_reach steps")
    parser.add_argument("--out", default=str(RESULTS), help="JSON output")
    args = parser.parse_args()
    rows = []
    for task in args.tasks:
        for render in args.renders:
            speed = measure_pair(task, render, args.steps)
            rows.append({"task": task, "render": render, **speed,
                         "composite_cost": speed["none"] / speed["driving"] - 1})
    by_key = {(r["task"], r["render"]): r for r in rows}
    speedups = {t: by_key[t, "fast"]["none"] / by_key[t, "paper"]["none"] for t in args.tasks
                if {(t, "fast"), (t, "paper")} <= set(by_key)}
    toy = measure_toy(args.toy_steps)
    print(f"GL backend: {gl_backend()}   CPU cores: {os.cpu_count()}")
    print(table(rows))
    print("fast / paper speed-up (none): "
          + ", ".join(f"{t.split('_')[0]} {s:.1f}x" for t, s in speedups.items()))
    print(f"toy_reach (driving): {toy:.0f} steps/s")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({
        "gl_backend": gl_backend(), "machine": machine(), "cpus": os.cpu_count(),
        "steps": args.steps, "rows": rows,
        "fast_over_paper": speedups, "toy_reach_steps_per_s": toy}, indent=2) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()

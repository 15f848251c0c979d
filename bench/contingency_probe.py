"""How soon does the contingency head label the agent and not its look-alike? (a probe)

The contingency term's mask label (``seex/world_model/contingency.py``) can only steer which
branch takes the agent once its head ``g`` knows where the actions act. With the paper's
objective that split is decided within the first ~75 updates of a run (docs/separation.md, "In
the training loop"). This probe trains ``g`` alone, exactly as the term does (the agent's own
``Contingency`` module: ``world_model.contingency_pairs`` random frame pairs per step from
``batch_size × batch_length`` chunks, Adam at ``optim.world_model_lr``), on random-action
episodes of ``--task`` (``toy_reach`` without distractors by default: the race's setting), and
every evaluation step scores its label on fresh episodes
(``seex.analysis.separation.contingency_scores``):

* ``y agent`` / ``y look-alike`` / ``y rest``: the share of each region's changed pixels that
  ``g``'s score labels endogenous;
* ``cP agent`` / ``cP look-alike``: the pointwise score's mean on each disc (nats).

The head is the agent's: with ``world_model.contingency_head=mixture`` among the overrides the
probe trains the mixture head on its own likelihood, and ``y`` and ``cP`` are its own score
(the pointwise one, ``ablation=contingency``'s: ln(H·W·r_p), r the responsibility of a pixel
for the action taken); ``nll`` is then nats per transition, not per pixel.

In fp32 (``precision=fp32``, overridable). ``--zero-actions`` is the control (``g`` is
shown zeros: its label must be 0 everywhere).
``--episodes`` sets the training data: 10 episodes of 100 steps are the study's 1000 seed
frames, what a pre-warm of ``g`` before the first world-model update could use.

The criterion (docs/separation.md), fixed before the runs: y agent ≥ 0.5 and y look-alike ≤ 0.2
on fresh episodes by step 75 (the race's decision); the script prints the first step that meets
it, which is how many steps a pre-warm of ``g`` on the seed frames
(``world_model.contingency_prewarm``) would need.

    python bench/contingency_probe.py --episodes 10 --steps 1000 \\
        --out bench/results/contingency_probe.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch
from timing import machine

from seex.agent import load_agent_config, make_agent
from seex.analysis.separation import EpisodeSet, collect_episodes, contingency_scores
from seex.envs import domain_of, make_env

#: The criterion of docs/separation.md.
MIN_AGENT, MAX_LOOKALIKE, RACE_STEPS = 0.5, 0.2, 75


def parse(argv: list[str] | None) -> argparse.Namespace:
    """Command-line options."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="toy_reach", help="environment task")
    parser.add_argument("--distractors", default="none", help="background source")
    parser.add_argument("--preset", default="small", help="agent preset")
    parser.add_argument("--episodes", type=int, default=10, help="training episodes")
    parser.add_argument("--eval-episodes", type=int, default=5, help="fresh episodes per score")
    parser.add_argument("--steps", type=int, default=1000, help="training steps of g")
    parser.add_argument("--eval-at", type=int, nargs="+",
                        default=[25, 50, 75, 125, 250, 500, 1000, 2000], help="steps scored")
    parser.add_argument("--zero-actions", action="store_true", help="the control")
    parser.add_argument("--seed", type=int, default=0, help="seed of data and head")
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    parser.add_argument("--out", default="", help="JSON file of the curve (default: none)")
    parser.add_argument("overrides", nargs="*", help="agent config overrides key=value")
    args = parser.parse_args(argv)
    if args.steps < 1 or args.episodes < 1 or args.eval_episodes < 1:
        parser.error("--steps, --episodes and --eval-episodes must be at least 1")
    return args


def main(argv: list[str] | None = None) -> int:
    """Train g, score it at the evaluation steps, print and write the curve."""
    args = parse(argv)
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    overrides = ["precision=fp32", "world_model.contingency_mask_scale=0", *args.overrides,
                 *(["world_model.zero_actions=true"] if args.zero_actions else [])]
    config = load_agent_config(args.preset, "seex", domain_of(args.task), overrides,
                               ablation="contingency")
    env = make_env(args.task, distractors=args.distractors, seed=args.seed)
    agent = make_agent(config, env.action_space.shape[0], "cpu")
    term, world_model = agent.world_model.contingency, agent.world_model
    optimiser = torch.optim.Adam(term.head.parameters(), lr=config.optim.world_model_lr)
    data = EpisodeSet(collect_episodes(env, args.episodes, args.seed), seed=args.seed)
    fresh = collect_episodes(env, args.eval_episodes, 10_000 + args.seed)
    start, curve = time.perf_counter(), []
    print(f"{'step':>5} {'min':>5} {'y_ag':>5} {'y_la':>5} {'y_rest':>6} {'cP_ag':>6} "
          f"{'cP_la':>6} {'nll':>6}")
    for step in range(1, args.steps + 1):
        batch = agent.prepare(data.sample(config.batch_size, config.batch_length))
        losses = term.losses(batch.image, world_model.seen_actions(batch), batch.is_first,
                             None)[0]
        optimiser.zero_grad(set_to_none=True)
        losses["wm/contingency"].backward()
        optimiser.step()
        if step in args.eval_at or step == args.steps:
            scores = contingency_scores(agent, fresh)
            row = {"step": step, "minutes": (time.perf_counter() - start) / 60,
                   "nll": float(losses["wm/contingency"].detach()), **scores}
            curve.append(row)
            print(f"{step:5d} {row['minutes']:5.2f} {scores['contingency_target_agent']:5.2f} "
                  f"{scores['contingency_target_lookalike']:5.2f} "
                  f"{scores['contingency_target_rest']:6.3f} "
                  f"{scores['contingency_pointwise_agent']:6.2f} "
                  f"{scores['contingency_pointwise_lookalike']:6.2f} {row['nll']:6.3f}",
                  flush=True)
    met = [r["step"] for r in curve if r["contingency_target_agent"] >= MIN_AGENT
           and r["contingency_target_lookalike"] <= MAX_LOOKALIKE]
    verdict = (f"met from step {met[0]}" if met else "not met") + (
        f" (the race is decided by update {RACE_STEPS})")
    print(f"criterion (y agent >= {MIN_AGENT}, y look-alike <= {MAX_LOOKALIKE}): {verdict}")
    if args.out:
        record = {"machine": machine(), "command": " ".join(sys.argv),
                  "options": vars(args), "verdict": verdict, "curve": curve}
        Path(args.out).write_text(json.dumps(record, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Does SeeX's mask pick the agent? Mask IoU vs updates on ``toy_reach`` (a benchmark, not a test).

Collects a fixed data set of random-policy episodes from ``toy_reach`` (agent + look-alike
object + video background), trains only SeeX's world model on uniformly sampled chunks, and
every ``--eval-every`` updates scores the learned mask on fresh episodes
(``seex.analysis.separation``) and prints ``act``: the nats per step by which the actions
sharpen the endogenous prior (its KL with the actions shuffled in time minus with them as
taken) and which branch draws what (``seex.analysis.separation.region_errors``): ``e+ag`` /
``e-ag`` the endo / exo image's error on the agent's pixels, ``e+la`` / ``e-la`` on the
look-alike's (½ Σ (x̂ - o)² per frame; the JSON has every region and the mask's mean on each).
With a contingency head (``--ablation contingency``) it also prints the head's mean per-pixel
scores on the agent and on the look-alike (``cE`` expected, ``cP`` pointwise, nats) and the
share of their changed pixels labelled endogenous (``y``)
(``seex.analysis.separation.contingency_scores``).
``--zero-actions`` is the control: the same run with the actions hidden from the model (all
zeros), which must not separate the agent. ``--checkpoint`` saves the agent at the end and
``--resume`` continues from such a file (weights, optimisers and the update counter that drives
the schedules), so that later phases can be tried from one trained model. ``--check`` scores the
research target on the final row and exits 1 when it is not met: the mask picks the agent (IoU
≥ 0.5 and ≥ 5 × the all-ones mask's) and not its look-alike (IoU with it ≤ 0.2); with
``--zero-actions`` the target is the opposite, the control must not separate.
``--target objects`` checks the weaker property instead (with or without ``--zero-actions``),
that the mask takes the moving objects (the agent and its look-alike together: IoU ≥ 0.5) and
leaves the video to the exogenous branch (mask area ≤ 0.25): ``make bench-separation-objects``.

    python bench/separation.py --preset small --minutes 30
    python bench/separation.py --preset small --updates 1500 --zero-actions
    python bench/separation.py --updates 800 world_model.exo_rec_scale=3  # any agent override
    python bench/separation.py --updates 1200 --checkpoint a.pt
    python bench/separation.py --updates 700 --check  # then the same with --zero-actions
    python bench/separation.py --updates 600 --resume a.pt world_model.endo_kl_scale=30 \
        world_model.exo_kl_scale=30 world_model.kl_delay=1200 world_model.kl_ramp=200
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
from seex.analysis.separation import (
    EpisodeSet,
    action_information,
    collect_episodes,
    contingency_scores,
    fit_world_model,
    region_errors,
    score_rollouts,
    separation_strip,
)
from seex.envs import domain_of, make_env

# printed region errors (½ Σ (X - o)² per frame): endo/exo image on the agent / look-alike
# terms beyond the paper, printed and recorded when the run has them
EXTRA_METRICS = ("wm/inverse", "wm/action_nats", "wm/mask_action_gate", "wm/mask_action",
                 "wm/mask_action_unweighted", "wm/mask_action_target", "wm/endo_rec",
                 "wm/exo_adversary_r2", "wm/contingency", "wm/contingency_mask",
                 "wm/contingency_target", "wm/contingency_changed",
                 "wm/contingency_information", "wm/contingency_gate", "wm/openloop_recon",
                 "wm/openloop_mask", "wm/openloop_mask_unweighted", "wm/openloop_mask_mean")
# the contingency head's score on the agent / look-alike (printed when the model has one)
CONTINGENCY_COLUMNS = {"contingency_expected_agent": "cE_ag",
                       "contingency_expected_lookalike": "cE_la",
                       "contingency_pointwise_agent": "cP_ag",
                       "contingency_pointwise_lookalike": "cP_la",
                       "contingency_target_agent": "y_ag", "contingency_target_lookalike": "y_la"}
REGION_COLUMNS = {"err_endo_agent": "e+ag", "err_exo_agent": "e-ag",
                  "err_endo_lookalike": "e+la", "err_exo_lookalike": "e-la"}


def parse() -> argparse.Namespace:
    """Command-line options."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="small", help="agent preset (debug|small|paper)")
    parser.add_argument("--task", default="toy_reach", help="environment task")
    parser.add_argument("--distractors", default="driving", help="background source")
    parser.add_argument("--lookalike", default="", help="toy_reach: look-alike path "
                        "(lissajous|random; default: the environment's)")
    parser.add_argument("--minutes", type=float, default=0.0, help="wall-clock budget (0 = none)")
    parser.add_argument("--updates", type=int, default=2000,
                        help="maximum updates (with --resume: further updates)")
    parser.add_argument("--episodes", type=int, default=40, help="training episodes collected")
    parser.add_argument("--eval-every", type=int, default=100, help="updates between scores")
    parser.add_argument("--eval-episodes", type=int, default=3, help="fresh episodes per score")
    parser.add_argument("--ablation", default="none", help="an ablation preset "
                        "(seex/configs/ablation/, e.g. exclusive)")
    parser.add_argument("--zero-actions", action="store_true", help="control: hide actions "
                        "(world_model.zero_actions=true)")
    parser.add_argument("--seed", type=int, default=0, help="seed of data, model and sampling")
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    parser.add_argument("--device", default="cpu", help="torch device")
    parser.add_argument("--out", default="", help="JSON file for the curve (default: none)")
    parser.add_argument("--strip", default="", help="PNG of obs/recon/endo/exo/mask at the end")
    parser.add_argument("--checkpoint", default="", help="save the agent's state dict here")
    parser.add_argument("--resume", default="", help="start from a --checkpoint file (same "
                        "sizes; overrides of loss weights and schedules may differ)")
    parser.add_argument("--check", action="store_true", help="exit 1 unless the final row "
                        "meets the research target (see above)")
    parser.add_argument("--target", default="agent", choices=TARGETS,
                        help="what --check scores: agent (the mask takes the agent, not its "
                             "look-alike) | objects (the mask takes the moving objects and "
                             "leaves the video)")
    parser.add_argument("overrides", nargs="*", help="agent config overrides key=value")
    return parser.parse_args()


def separates(scores: dict[str, float]) -> bool:
    """The research target: the mask takes the agent and leaves its look-alike."""
    return (scores["mask_iou"] >= 0.5 and scores["mask_iou"] >= 5 * scores["agent_area"]
            and scores.get("distractor_iou", 0.0) <= 0.2)


def takes_the_objects(scores: dict[str, float]) -> bool:
    """The weaker target: the mask takes both moving objects and leaves the video to s⁻."""
    return scores["objects_iou"] >= 0.5 and scores["mask_area"] <= 0.25


TARGETS = ("agent", "objects")


def check(row: dict[str, float], zero_actions: bool, target: str = "agent") -> int:
    """Print whether ``row`` meets the target (the control's: not to separate); 0 if so."""
    if target == "objects":  # both objects move with or without the actions: no control
        met = takes_the_objects(row)
        print(f"check at update {row['updates']}: IoU with the moving objects "
              f"{row['objects_iou']:.3f} (target >= 0.5), mask area {row['mask_area']:.3f} "
              f"(target <= 0.25) -> {'target met' if met else 'target NOT met'}")
        return 0 if met else 1
    met = separates(row) != zero_actions
    print(f"check at update {row['updates']}: mask IoU {row['mask_iou']:.3f} (target >= 0.5 and "
          f">= 5 x all-ones {row['agent_area']:.3f}), look-alike IoU "
          f"{row.get('distractor_iou', float('nan')):.3f} (target <= 0.2): "
          f"{'separates' if separates(row) else 'does not separate'}"
          f"{' (zero-action control: must not)' if zero_actions else ''} -> "
          f"{'target met' if met else 'target NOT met'}")
    return 0 if met else 1


def write_strip(agent, env, path: str, seed: int) -> None:
    """Rows obs / recon / endo / exo / mask / ground truth of one fresh episode, as a PNG."""
    from PIL import Image

    grid = separation_strip(agent, collect_episodes(env, 1, seed)[0])
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(grid).save(path)


def main() -> None:
    """Train, score periodically, print the curve."""
    args = parse()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    overrides = [*args.overrides, *(["world_model.zero_actions=true"] if args.zero_actions
                                    else [])]
    config = load_agent_config(args.preset, "seex", domain_of(args.task), overrides,
                               ablation=args.ablation)
    options = {"lookalike": args.lookalike} if args.lookalike else {}
    env = make_env(args.task, distractors=args.distractors, seed=args.seed, **options)
    agent = make_agent(config, env.action_space.shape[0], args.device)
    if args.resume:  # module weights, optimisers and the update counter (the schedules' clock)
        agent.load_state_dict(torch.load(args.resume, map_location=args.device))
    done = int(agent.updates)
    episodes = collect_episodes(env, args.episodes, args.seed)  # the same data when resumed
    data = EpisodeSet(episodes, seed=args.seed + done)  # but not the same chunks again
    start, curve = time.perf_counter(), []
    label = "zero-action control" if args.zero_actions else "actions"
    print(f"# {args.task}/{args.distractors} preset={args.preset} ablation={args.ablation} "
          f"{label} {args.overrides}"
          + (f" resumed at update {done} from {args.resume}" if args.resume else ""))
    print(f"{'updates':>7} {'min':>6} {'iou':>6} {'soft':>6} {'distr':>6} {'obj':>6} {'m_area':>6} "
          f"{'a_area':>6} {'recon':>8} {'exo_rec':>8} {'kl+':>6} {'kl-':>6} {'act':>6} "
          + " ".join(f"{REGION_COLUMNS[k]:>5}" for k in REGION_COLUMNS))

    class Budget(Exception):
        pass

    def report(update: int, metrics: dict[str, float]) -> None:
        update += done
        fresh = collect_episodes(env, args.eval_episodes, 10_000 + args.seed)
        scores = score_rollouts(agent, fresh)
        actions = action_information(agent, fresh, seed=args.seed)
        regions = region_errors(agent, fresh)
        contingency = contingency_scores(agent, fresh)
        minutes = (time.perf_counter() - start) / 60
        exo_rec = metrics.get("wm/exo_rec", metrics.get("wm/exo_rec_unweighted", float("nan")))
        curve.append({"updates": update, "minutes": minutes, **scores,
                      "recon": metrics["wm/recon"], "exo_rec": exo_rec,
                      "endo_kl": metrics["wm/endo/kl_value"],
                      "exo_kl": metrics["wm/exo/kl_value"], **actions, **regions,
                      **contingency,
                      **{k: v for k, v in metrics.items() if k in EXTRA_METRICS}})
        print(f"{update:7d} {minutes:6.2f} {scores['mask_iou']:6.3f} {scores['soft_iou']:6.3f} "
              f"{scores.get('distractor_iou', float('nan')):6.3f} "
              f"{scores.get('objects_iou', float('nan')):6.3f} {scores['mask_area']:6.3f} "
              f"{scores['agent_area']:6.3f} {metrics['wm/recon']:8.2f} "
              f"{exo_rec:8.2f} {metrics['wm/endo/kl_value']:6.2f} "
              f"{metrics['wm/exo/kl_value']:6.2f} {actions['action_nats']:6.2f} "
              + " ".join(f"{regions.get(k, float('nan')):5.1f}" for k in REGION_COLUMNS)
              + "".join(f" {c}={contingency[k]:.2f}" for k, c in CONTINGENCY_COLUMNS.items()
                        if k in contingency)
              + "".join(f" {k.split('/')[-1]}={metrics[k]:.3g}" for k in EXTRA_METRICS
                        if k in metrics), flush=True)
        if args.minutes and minutes >= args.minutes:
            raise Budget

    try:
        fit_world_model(agent, data, args.updates, callback=report, every=args.eval_every)
    except Budget:
        pass
    if args.strip:
        write_strip(agent, env, args.strip, seed=20_000 + args.seed)
    if args.checkpoint:
        torch.save(agent.state_dict(), args.checkpoint)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps({"machine": machine(), "args": vars(args),
                                              "curve": curve}, indent=1))
    if args.check:
        sys.exit(check(curve[-1], args.zero_actions, args.target))


if __name__ == "__main__":
    main()

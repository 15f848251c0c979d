"""The null control of exploration: with the intrinsic reward scaled to zero, nothing should
drive the exploring actor, so it must keep the σ and the saturated share it started with, and
its mean must not move out towards the action bounds.

A debug pre-training of SeeX on ``toy_reach`` (``agent.intrinsic.scale=0``): 100 random seed
frames, then 40 updates, one every 5 frames, each logged (``train.log_every=5``), so the first
metrics line holds the initial actor's ``actor/*`` values (its distributions along the first
update's imagination, before its first step) and the last line the final actor's.

Why the actor's learning rate is 1e-3 here (the presets' 8e-5): Adam moves each parameter by
about its learning rate per update, whatever the gradient's scale, so ``lr × updates`` is what
the actor can drift. 40 updates at 1e-3 are the study's ~500 at 8e-5 (its actors saturated
within 100-250 of them); 40 at 8e-5 move nothing measurably, with or without the intrinsic
reward (Δσ ≤ 0.006, ΔP(|a| > 0.99) = 0.001, Δ|μ| ≤ 0.043 at seed 0, both scales), and would
let the test pass whatever drove the actor.

The tolerances are the drift of an actor that only its entropy bonus drives, measured by this
pre-training with the critic's output layer set to zero (V ≡ 0, so every λ-return is 0), seeds
0-2, both distributions: |Δσ| ≤ 0.06 (the bonus moves σ towards the entropy's maximum: up for
``trunc_normal``, whose bonus is the Normal's ``log σ``, down for ``tanh_normal``, whose
squashed entropy peaks below the initial σ ≈ 1.1), |ΔP(|a| > 0.99)| ≤ 0.017, and a mean |μ|
that grows by at most 0.015 (``tanh_normal``'s bonus pulls it in, by up to 0.10). Allowed:
|Δσ| ≤ 0.1, |ΔP| ≤ 0.03, a growth of |μ| ≤ 0.1. The collected actions' saturated share (40
windows of 5 steps, 400 components) must agree with the initial actor's within 0.08, about
three binomial standard errors at p ≈ 0.4.

With the critic's output layer at PyTorch's random initialisation (``behavior.critic_init=
random``, URLB-pixels'), it fails for both distributions: seeds 0-2, the mean |μ| grows by 0.28,
0.54, 0.15 (``tanh_normal``) and 0.28, 0.41, 0.13 (``trunc_normal``), and ``trunc_normal``'s
P(|a| > 0.99) by up to 0.053, as much as with the intrinsic reward at scale 1 (0.38, 0.54, 0.17
and 0.35, 0.41, 0.15): in its first updates the actor climbs the *randomly initialised*
critic's values through the dynamics (the slow target is the initial critic for the first 100
updates), not the intrinsic reward. The default zero-initialised output layer (DreamerV3's)
removes that drive; the test then checks that nothing else drives the actor.
"""

from __future__ import annotations

import pytest
import torch

from seex.cli import main
from seex.run.logger import read_metrics

#: Largest change of each actor statistic from the first to the last update (module docstring).
TOLERANCE = {"actor/std": 0.1, "actor/saturated": 0.03}
#: Largest growth of the actor's mean |μ| (towards the bounds) over the same updates.
GROWTH = 0.1
#: Largest difference of the collected actions' saturated share from the initial actor's.
COLLECTED_TOLERANCE = 0.08


@pytest.mark.parametrize("dist", ["tanh_normal", "trunc_normal"])
def test_without_intrinsic_reward_the_actor_keeps_its_initial_behaviour(dist, tmp_path):
    torch.manual_seed(0)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        assert main(["pretrain", "agent=seex", "task=toy_reach", "distractors=none",
                     "preset=debug", "frames=300", "snapshots=[]", "agent.intrinsic.scale=0",
                     f"agent.behavior.actor_dist={dist}", "agent.optim.actor_lr=1e-3",
                     "train.seed_frames=100", "train.train_every=5", "train.log_every=5",
                     "train.checkpoint_every=0", "train.media_every=0",
                     "logger.progress=false", "logger.tensorboard=false",
                     f"run_dir={tmp_path}"]) == 0
    finally:
        torch.set_num_threads(threads)
    lines = read_metrics(tmp_path)
    updates = [line for line in lines if "pretrain/actor/std" in line]
    assert len(updates) == 40 and all(line["pretrain/behavior/reward"] == 0.0
                                      for line in updates)
    first, last = updates[0], updates[-1]
    assert first["pretrain/actor/std"] == pytest.approx(1.1, abs=0.2)  # the initial actor
    changes = {key: last[f"pretrain/{key}"] - first[f"pretrain/{key}"]
               for key in (*TOLERANCE, "actor/mean_abs")}
    assert all(abs(changes[key]) <= limit for key, limit in TOLERANCE.items()), changes
    assert changes["actor/mean_abs"] <= GROWTH, changes
    collected = [line["pretrain/action/saturated"] for line in lines
                 if "pretrain/action/saturated" in line]
    assert len(collected) == 40
    assert sum(collected) / len(collected) == pytest.approx(first["pretrain/actor/saturated"],
                                                            abs=COLLECTED_TOLERANCE)

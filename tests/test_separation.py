"""Mask scores (golden), the separation analysis on toy_reach, and the learning test."""

import numpy as np
import pytest
import torch

from seex.agent import load_agent_config, make_agent
from seex.analysis.separation import (
    EpisodeSet,
    action_information,
    collect_episodes,
    episode_batch,
    region_errors,
    score_masks,
    score_rollouts,
    separation_report,
    separation_scores,
    separation_strip,
)

torch.set_num_threads(1)


def test_score_masks_golden():
    mask = np.zeros((2, 64, 64))
    mask[0, :8, :8] = 0.9  # 64 px predicted in frame 0
    mask[1, :8, :4] = 0.6  # 32 px predicted in frame 1
    truth = np.zeros((2, 64, 64), bool)
    truth[0, :8, :4] = True  # 32 px
    truth[1, :8, :8] = True  # 64 px
    distractor = np.zeros((2, 64, 64), bool)
    distractor[:, 60:, 60:] = True
    scores = score_masks(mask, {"agent_mask": truth, "distractor_mask": distractor})
    # pooled over frames: intersection 32 + 32, union 64 + 64
    assert scores["mask_iou"] == pytest.approx(0.5)
    # soft: Σ min = 32·0.9 + 32·0.6; Σ max = (32·1 + 32·0.9) + (32·1 + 32·1)
    assert scores["soft_iou"] == pytest.approx((28.8 + 19.2) / (60.8 + 64))
    assert scores["agent_area"] == pytest.approx(96 / (2 * 4096))
    assert scores["mask_area"] == pytest.approx(96 / (2 * 4096))
    assert scores["distractor_iou"] == 0.0
    # agent ∪ look-alike: 32 + 64 + 2·16 px; intersections as for the agent
    assert scores["objects_iou"] == pytest.approx(64 / (128 + 32))


def test_all_ones_mask_scores_the_agent_area():
    truth = np.zeros((3, 64, 64), bool)
    truth[:, 10:20, 10:30] = True
    scores = score_masks(np.ones((3, 64, 64)), {"agent_mask": truth})
    assert scores["mask_iou"] == pytest.approx(scores["agent_area"])
    assert "distractor_iou" not in scores


@pytest.fixture(scope="module")
def toy():
    from seex.envs import make_env

    return make_env("toy_reach", distractors="driving", seed=0)


def test_collected_episodes_follow_the_replay_convention(toy):
    episode = collect_episodes(toy, 1, seed=0)[0]
    length = len(episode["image"])
    assert episode["image"].shape == (length, 64, 64, 3) and episode["image"].dtype == np.uint8
    assert episode["is_first"][0] and not episode["is_first"][1:].any()
    np.testing.assert_array_equal(episode["action"][0], 0.0)
    assert episode["agent_mask"].shape == (length, 64, 64)
    batch = EpisodeSet([episode], seed=0).sample(3, 10)
    assert batch["image"].shape == (3, 10, 64, 64, 3) and batch["is_first"][:, 0].all()
    assert "agent_mask" not in batch and "distractor_mask" not in batch


@pytest.mark.parametrize("policy", ["agent", "random"])
def test_separation_scores_of_an_untrained_agent(toy, policy):
    torch.manual_seed(0)
    agent = make_agent(load_agent_config("debug", "seex", "toy"), 2)
    scores = separation_scores(agent, toy, episodes=1, seed=0, policy=policy)
    assert set(scores) == {"mask_iou", "soft_iou", "agent_area", "mask_area", "distractor_iou",
                           "objects_iou"}
    assert all(0.0 <= v <= 1.0 for v in scores.values())
    assert 0.04 < scores["agent_area"] < 0.09  # toy_reach's agent covers ≈ 6 % of the image


def test_separation_needs_the_separated_world_model(toy):
    agent = make_agent(load_agent_config("debug", "dreamer", "toy"), 2)
    with pytest.raises(ValueError, match="separated world model"):
        separation_scores(agent, toy, episodes=1, seed=0)


# Learning is a benchmark criterion, not a test (500 ``small`` updates are 12 minutes of one core
# without native bf16): ``make bench-separation-objects`` (the mask takes the two moving discs and
# leaves the video) and ``make bench-separation-check`` (it takes the agent and not its
# look-alike, and the zero-action control does not). The test below runs that benchmark, its
# criteria included, at the debug preset.
def test_separation_benchmark_runs_at_a_tiny_size(tmp_path):
    """``bench/separation.py`` end to end at the debug preset: the curve's rows and a strip."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    out, strip = tmp_path / "curve.json", tmp_path / "strip.png"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    result = subprocess.run(
        [sys.executable, str(root / "bench" / "separation.py"), "--preset", "debug",
         "--updates", "4", "--episodes", "2", "--eval-every", "2", "--eval-episodes", "1",
         "--threads", "1", "--out", str(out), "--strip", str(strip), "--check"],
        cwd=root, env=env, capture_output=True, text=True, timeout=120)
    # --check: four updates do not reach the research target; the curve is written all the same
    assert result.returncode == 1, result.stdout + result.stderr
    assert "does not separate" in result.stdout and "target NOT met" in result.stdout
    curve = json.loads(out.read_text())["curve"]
    assert [row["updates"] for row in curve] == [2, 4]
    for row in curve:
        assert 0.0 <= row["mask_iou"] <= 1.0 and 0.0 <= row["distractor_iou"] <= 1.0
        assert 0.04 < row["agent_area"] < 0.09
        assert row["action_nats"] == pytest.approx(row["endo_kl_shuffled"] - row["endo_kl"])
    assert strip.stat().st_size > 0
    assert all(row["err_exo_agent"] > 0 and 0 <= row["mask_agent"] <= 1 for row in curve)

    # --resume continues the checkpoint's clock (the schedules'), with different loss weights
    checkpoint = tmp_path / "agent.pt"
    common = [sys.executable, str(root / "bench" / "separation.py"), "--preset", "debug",
              "--episodes", "2", "--eval-every", "2", "--eval-episodes", "1", "--threads", "1"]
    first = subprocess.run(common + ["--updates", "4", "--checkpoint", str(checkpoint),
                                     "--zero-actions", "--check"],
                           cwd=root, env=env, capture_output=True, text=True, timeout=120)
    assert first.returncode == 0, first.stdout + first.stderr  # the control must not separate
    assert "zero-action control" in first.stdout and "target met" in first.stdout
    resumed = subprocess.run(
        common + ["--updates", "2", "--resume", str(checkpoint), "--out", str(out),
                  "world_model.endo_kl_scale=3", "world_model.kl_delay=0"],
        cwd=root, env=env, capture_output=True, text=True, timeout=120)
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert [row["updates"] for row in json.loads(out.read_text())["curve"]] == [6]
    assert "resumed at update 4" in resumed.stdout


def test_region_errors_split_each_image_loss_by_region(toy):
    torch.manual_seed(0)
    agent = make_agent(load_agent_config("debug", "seex", "toy"), 2)
    episodes = collect_episodes(toy, 2, seed=0)
    torch.manual_seed(1)
    errors = region_errors(agent, episodes)
    torch.manual_seed(1)  # the same posterior samples, the whole image at once
    totals = {"endo": 0.0, "exo": 0.0, "recon": 0.0}
    frames = 0
    for episode in episodes:
        data = agent.prepare(episode_batch(episode))
        with torch.no_grad(), agent.autocast():
            wm = agent.world_model
            parts = wm.decode_parts(wm.observe(data))
        for image in totals:
            totals[image] += float(0.5 * (parts[image].float() - data.image).square().sum())
        frames += data.image.shape[1]
    for image, total in totals.items():
        split = sum(errors[f"err_{image}_{r}"] for r in ("agent", "lookalike", "rest"))
        assert split == pytest.approx(total / frames, rel=1e-4)
    masks = [errors[f"mask_{r}"] for r in ("agent", "lookalike", "rest")]
    assert all(0.0 < m < 1.0 for m in masks)
    # an untrained model errs everywhere: the look-alike's ≈ 6 % of the pixels weigh less
    # than the ≈ 88 % of the rest
    assert errors["err_recon_lookalike"] < errors["err_recon_rest"]
    torch.manual_seed(2)
    given = score_rollouts(agent, episodes)
    torch.manual_seed(2)  # the same episodes, collected inside
    assert given == separation_scores(agent, toy, 2, seed=0, policy="random")


def test_action_information_is_zero_when_the_actions_carry_none(toy):
    torch.manual_seed(0)
    agent = make_agent(load_agent_config("debug", "seex", "toy"), 2)
    episodes = collect_episodes(toy, 2, seed=0)
    taken = action_information(agent, episodes, seed=0)
    assert taken["endo_kl"] > 0 and taken["endo_kl_shuffled"] > 0
    assert taken["endo_kl"] != taken["endo_kl_shuffled"]  # the prior reads the actions
    for episode in episodes:
        episode["action"][:] = 0.5  # the same action at every step: shuffling changes nothing
    constant = action_information(agent, episodes, seed=0)
    assert constant["action_nats"] == 0.0


def test_separation_strip_rows_end_with_the_true_mask(toy):
    torch.manual_seed(0)
    agent = make_agent(load_agent_config("debug", "seex", "toy"), 2)
    episode = collect_episodes(toy, 1, seed=0)[0]
    grid = separation_strip(agent, episode, frames=4)
    assert grid.shape == (6 * 64, 4 * 64, 3) and grid.dtype == np.uint8
    step = len(episode["image"]) // 4
    np.testing.assert_array_equal(grid[:64, 64:128], episode["image"][step])  # o, frame 2
    truth = grid[5 * 64:, :64, 0] == 255
    np.testing.assert_array_equal(truth, episode["agent_mask"][0])


def test_separation_report_adds_action_information_and_region_errors(toy):
    torch.manual_seed(0)
    agent = make_agent(load_agent_config("debug", "seex", "toy"), 2)
    report = separation_report(agent, toy, episodes=1, seed=0, policy="random")
    assert {"mask_iou", "distractor_iou", "action_nats", "endo_kl", "err_endo_agent",
            "err_exo_lookalike", "mask_agent"} <= set(report)
    assert report["action_nats"] == pytest.approx(report["endo_kl_shuffled"]
                                                  - report["endo_kl"])

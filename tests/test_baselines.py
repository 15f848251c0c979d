"""The baselines as plug-ins: a contract over every registered method, golden numbers for
their maths, skills, and pre-train → fine-tune through the CLI for each of them."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from seex.agent import load_agent_config, make_agent
from seex.intrinsic import INTRINSIC
from seex.intrinsic.aps import APS, task_vector
from seex.intrinsic.diayn import log_ratio
from seex.intrinsic.icm import forward_error
from seex.intrinsic.knn import (
    ParticleReward,
    RunningStats,
    dense_knn_distances,
    knn_distances,
)
from seex.intrinsic.rnd import rnd_labels
from seex.intrinsic.skills import Skills, sample_skills
from seex.types import Imagined
from tests.test_world_model import ACTIONS, fake_batch

torch.set_num_threads(1)
METHODS = sorted(INTRINSIC)
BASELINES = ["icm", "rnd", "lbs", "apt", "diayn", "aps"]


def agent(name: str, *overrides: str, seed: int = 0):
    torch.manual_seed(seed)
    return make_agent(load_agent_config("debug", name, "toy", overrides), ACTIONS)


def skill_batch(model, batch=2, length=6, seed=0) -> dict:
    """A fake replay batch; skill agents get stored skills (zeros at episode starts)."""
    data = fake_batch(batch, length, seed)
    if model.skills is not None:
        torch.manual_seed(seed)
        skill = sample_skills(model.skills.kind, model.skills.size, batch * length, "cpu")
        skill = skill.reshape(batch, length, -1)
        skill[data["is_first"]] = 0.0
        data["skill"] = skill
    return data


def imagine(model, batch: dict, seed: int = 0) -> tuple[Imagined, torch.Tensor | None]:
    """Imagined trajectories from the batch's posteriors under random actions, and the
    trajectories' skills (``None`` for methods without skills)."""
    data = model.prepare(batch)
    with torch.no_grad():
        observed = model.world_model.observe(data)
    start = {"endo": observed["endo"].post.flatten()}
    generator = torch.Generator().manual_seed(seed)

    def policy(feat):
        return torch.rand(feat.shape[0], ACTIONS, generator=generator) * 2 - 1

    imagined = model.world_model.imagine(start, model.config.behavior.horizon, policy)
    skill = None
    if model.skills is not None:
        skill = model.replay_skill(batch, data)
        skill = model.skills.starts(skill, data.shape, model.device)
    return imagined, skill


def reward_of(model, imagined, skill):
    return model.intrinsic.reward(imagined) if skill is None else model.intrinsic.reward(
        imagined, skill)


# --------------------------------------------------------------------------- contract
def test_every_baseline_is_registered():
    assert set(BASELINES) <= set(INTRINSIC)


@pytest.mark.parametrize("name", METHODS)
def test_contract_shape_finite_no_world_model_gradient_round_trip(name):
    model = agent(name)
    batch = skill_batch(model)
    data = model.prepare(batch)
    output = model.world_model.loss(data, use_reward=False)
    model.world_model.zero_grad(set_to_none=True)
    own = {k: v.detach().clone() for k, v in model.intrinsic.named_parameters()
           if v.requires_grad}
    skill = model.replay_skill(batch, data)
    metrics = model.train_intrinsic(data, output, skill)
    assert all(torch.isfinite(v).all() for v in metrics.values())
    assert all(p.grad is None for p in model.world_model.parameters()), "gradient into the WM"
    if own:  # a trained module actually learns
        assert any(not torch.equal(own[k], v) for k, v in model.intrinsic.named_parameters()
                   if k in own)

    imagined, starts = imagine(model, batch)
    size, horizon = imagined.action.shape[:2]
    reward = reward_of(model, imagined, starts)
    assert reward.shape == (size, horizon)
    assert torch.isfinite(reward).all()

    copy = agent(name, seed=1)
    copy.load_state_dict(model.state_dict())
    state = model.state_dict()
    expected = reward_of(model, imagined, starts)
    copy_reward = reward_of(copy, imagined, starts)
    torch.testing.assert_close(copy_reward, expected, rtol=0, atol=0)
    assert set(copy.state_dict()) == set(state)


@pytest.mark.parametrize("name", BASELINES)
def test_full_agent_update_keeps_the_world_model_out_of_intrinsic_training(name):
    model, other = agent(name), agent(name)
    batch = skill_batch(model)
    torch.manual_seed(5)
    metrics = model.update(batch, reward="intrinsic")
    assert metrics and all(math.isfinite(v) for v in metrics.values())
    assert "behavior/reward" in metrics
    # the world model changes only through its own optimiser step: the same update without
    # the intrinsic and behaviour steps gives the same world model
    torch.manual_seed(5)
    other.train_world_model(other.prepare(batch), use_reward=False)
    for key, value in model.world_model.state_dict().items():
        torch.testing.assert_close(value, other.world_model.state_dict()[key])


# ------------------------------------------------------------------------------ kNN
def test_knn_golden_on_a_line():
    x = torch.tensor([[0.0], [1.0], [3.0], [7.0]])
    distances = knn_distances(x, k=2, memory_mb=1e-6)  # one row per block
    torch.testing.assert_close(distances, torch.tensor([[0.0, 1.0], [0.0, 1.0], [0.0, 2.0],
                                                        [0.0, 4.0]]))
    reward = ParticleReward(k=2, rms=False, clip=0.0, memory_mb=1.0)(x)
    torch.testing.assert_close(reward, torch.log1p(torch.tensor([0.5, 0.5, 1.0, 2.0])))


@pytest.mark.parametrize("memory_mb", [1e-6, 0.01, 1.0])
def test_chunked_knn_equals_dense(memory_mb):
    x = torch.randn(700, 16, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(knn_distances(x, 12, memory_mb), dense_knn_distances(x, 12),
                               rtol=1e-5, atol=1e-5)


def test_chunked_particle_reward_equals_dense_with_rms_and_clip():
    x = torch.randn(500, 8, generator=torch.Generator().manual_seed(1)) * 3
    reward = ParticleReward(k=5, rms=True, clip=0.5, memory_mb=0.005)(x)
    dense = dense_knn_distances(x, 5)
    std = dense.flatten().var(unbiased=False).sqrt()  # first batch: the running std ≈ batch std
    expected = torch.log1p((dense / std - 0.5).clamp(min=0).mean(-1))
    torch.testing.assert_close(reward, expected, rtol=1e-3, atol=1e-3)


def test_knn_blocks_stay_below_a_gigabyte_at_the_paper_preset():
    config = load_agent_config("paper", "apt", "walker")
    points = config.batch_size * config.batch_length * config.behavior.horizon  # 37.5k
    rows = max(1, int(config.intrinsic.knn_memory_mb * 2**20 // (4 * 4 * points)))
    block_bytes = 4 * rows * points * 4 + rows * config.intrinsic.knn_k * (
        config.world_model.deter + 2) * 4
    assert points > 30_000 and block_bytes < 2**30
    dense_bytes = points * points * 4
    assert dense_bytes > 5 * 2**30  # what the reference allocates


# --------------------------------------------------------------------------- ICM, RND
def test_icm_forward_error_golden():
    predicted = torch.zeros(2, 2)
    target = torch.tensor([[3.0, 4.0], [0.0, 0.0]])
    torch.testing.assert_close(forward_error(predicted, target),
                               torch.tensor([math.log(6.0), 0.0]))


def test_icm_labels_use_the_action_taken_in_the_state_and_skip_episode_starts():
    model = agent("icm")
    module = model.intrinsic
    with torch.no_grad():
        for layer in module.forward_model.net:
            if isinstance(layer, torch.nn.Linear):
                layer.weight.zero_()
                layer.bias.zero_()
    batch = fake_batch(2, 6)
    batch["is_first"][1, 3] = True
    data = model.prepare(batch)
    output = model.world_model.loss(data, use_reward=False)
    labels, valid, _ = module.labels(data, output)
    embed = output.observed["endo"].embed.detach()
    expected = torch.log1p(embed[:, 1:].norm(dim=-1))  # f ≡ 0: error = ‖e_{t+1}‖
    torch.testing.assert_close(labels[:, 1:], expected)
    assert valid[:, 0].sum() == 0 and valid[1, 3] == 0 and valid[0, 3] == 1


def test_running_stats_and_rnd_normalisation_golden():
    stats = RunningStats(eps=1e-12)
    error = torch.tensor([1.0, 2.0, 3.0, 4.0])
    labels = rnd_labels(error, stats)
    std = math.sqrt(1.25)  # population variance of 1..4
    torch.testing.assert_close(labels, error / std)
    merged = RunningStats(eps=1e-12)
    merged(torch.tensor([1.0, 2.0]))
    mean, std2 = merged(torch.tensor([3.0, 4.0]))  # two batches merge to the same moments
    torch.testing.assert_close(mean, torch.tensor(2.5))
    torch.testing.assert_close(std2, torch.tensor(std))


def test_rnd_target_is_frozen_and_the_predictor_learns():
    model = agent("rnd")
    module = model.intrinsic
    target = {k: v.clone() for k, v in module.target.state_dict().items()}
    batch = fake_batch()
    data = model.prepare(batch)
    before = module.error(data.image).mean().item()
    for _ in range(5):
        module.update(data, model.world_model.loss(data, use_reward=False))
    for key, value in module.target.state_dict().items():
        torch.testing.assert_close(value, target[key])
    assert module.error(data.image).mean().item() < before


# -------------------------------------------------------------------------- skills
def test_diayn_log_ratio_golden():
    logits = torch.log(torch.tensor([[0.25, 0.75], [0.5, 0.5]]))
    skill = torch.tensor([[0.0, 1.0], [1.0, 0.0]])
    torch.testing.assert_close(log_ratio(logits, skill),
                               torch.tensor([math.log(0.75 / 0.5), 0.0]))
    certain = torch.tensor([[0.0] + [-1e4] * 49])
    torch.testing.assert_close(log_ratio(certain, torch.eye(50)[:1]),
                               torch.tensor([math.log(50.0)]))


def test_diayn_reward_is_the_discriminator_log_ratio_of_the_reached_state():
    model = agent("diayn")
    batch = skill_batch(model)
    imagined, skill = imagine(model, batch)
    logits = model.intrinsic.discriminator(imagined.endo.feat()[:, 1:])
    expected = (logits.log_softmax(-1) * skill[:, None]).sum(-1) + math.log(50.0)
    torch.testing.assert_close(model.intrinsic.reward(imagined, skill), expected)


def test_aps_least_squares_recovers_a_known_task_vector():
    generator = torch.Generator().manual_seed(0)
    mixing = torch.tensor([[1.0, 0.9, 0.0, 0.0, 0.0], [0.0, 0.3, 0.0, 0.0, 0.0],
                           [0.0, 0.0, 2.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.2, 0.0],
                           [0.0, 0.0, 0.0, 0.0, 1.0]])
    features = torch.randn(400, 5, generator=generator) @ mixing  # correlated, anisotropic
    task = torch.nn.functional.normalize(torch.tensor([1.0, -2.0, 0.5, 0.0, 3.0]), dim=0)
    reward = 2.0 * features @ task + 0.01 * torch.randn(400, generator=generator)
    torch.testing.assert_close(task_vector(features, reward), task, atol=1e-2, rtol=0)
    # the reference's way round (features regressed on the reward) does not recover it
    wrong = torch.linalg.lstsq(reward[:, None], features).solution[0]
    assert torch.dot(torch.nn.functional.normalize(wrong, dim=0), task) < 0.9


def test_aps_choose_skill_regresses_the_batch_reward_on_phi():
    model = agent("aps")
    module: APS = model.intrinsic
    batch = fake_batch(4, 8)
    data = model.prepare(batch)
    output = model.world_model.loss(data, use_reward=False)
    phi = module.features(output.observed["endo"].post.feat()).detach()
    task = torch.nn.functional.normalize(torch.tensor([0.3, -1.0, 0.2, 0.5, 0.1]), dim=0)
    data.reward = (phi @ task).float()
    chosen = module.choose_skill(data, output, torch.zeros(4, 8, 5))
    torch.testing.assert_close(chosen, task, atol=1e-3, rtol=0)


def test_diayn_choose_skill_takes_the_best_mean_reward():
    model = agent("diayn")
    batch = skill_batch(model, 2, 6)
    skill = batch["skill"]
    data = model.prepare(batch)
    best = int(skill[0, 1].argmax())
    data.reward = torch.where(skill.argmax(-1) == best, 1.0, 0.0) * (~data.is_first)
    chosen = model.intrinsic.choose_skill(data, None, skill)
    assert int(chosen.argmax()) == best and chosen.sum() == 1


def test_skills_resample_every_period_and_at_episode_starts_then_stay_chosen():
    skills = Skills("one_hot", 50, every=3)
    torch.manual_seed(0)
    skill, age = torch.zeros(2, 50), torch.full((2,), 3)
    seen = []
    for step in range(7):
        first = torch.tensor([False, step == 4])
        previous = skill
        skill, age = skills.advance(skill, age, first)
        seen.append(bool((skill != previous).any(-1)[0]))
        if step == 4:
            assert age[1] == 1
    assert seen == [True, False, False, True, False, False, True]
    fixed = torch.eye(50)[7]
    skills.choose(fixed)
    skill, _ = skills.advance(skill, torch.zeros(2, dtype=torch.long), torch.tensor([True, False]))
    assert torch.equal(skill, fixed.expand(2, -1))
    assert torch.equal(skills.starts(None, (2, 3), torch.device("cpu")), fixed.expand(6, -1))


@pytest.mark.parametrize("name", ["diayn", "aps"])
def test_skill_agents_act_store_skills_and_fix_one_when_fine_tuning(name):
    model = agent(name)
    obs = {"image": np.zeros((3, 64, 64, 3), np.uint8), "is_first": np.ones(3, bool)}
    action, state = model.act(obs, None)
    assert action.shape == (3, ACTIONS)
    stored = state["replay"]["skill"]
    assert stored.shape == (3, model.skills.size) and np.abs(stored).sum(-1).min() > 0
    assert model.behavior.actor.net.inputs == (model.world_model.endo.feat_size
                                               + model.skills.size)
    assert model.random_extras(3)["skill"].shape == (3, model.skills.size)
    assert not bool(model.skills.chosen)
    model.update(skill_batch(model, 4, 8), reward="extrinsic")
    assert bool(model.skills.chosen)
    obs["is_first"] = np.zeros(3, bool)
    _, state = model.act(obs, state)
    assert np.allclose(state["replay"]["skill"], model.skills.fixed.numpy())


# ------------------------------------------------------------------------ end to end
CLI = ["task=toy_reach", "distractors=none", "preset=debug", "logger.progress=false",
       "logger.tensorboard=false", "train.eval_episodes=1", "train.max_episode_frames=60",
       "train.seed_frames=80"]


def _pretrain_finetune(name: str, root: Path) -> tuple[Path, Path]:
    from seex.cli import main

    pretrain, finetune = root / name, root / f"{name}_ft"
    assert main(["pretrain", f"agent={name}", *CLI, "frames=160", f"run_dir={pretrain}"]) == 0
    snapshot = pretrain / "snapshots" / "snapshot_160.pt"
    assert main(["finetune", f"snapshot={snapshot}", *CLI, "frames=120",
                 f"run_dir={finetune}"]) == 0
    return pretrain, finetune


def _files(run_dir: Path) -> set[str]:
    return {p.name for p in run_dir.iterdir() if p.name != "replay"}


def _keys(run_dir: Path) -> set[str]:
    lines = (run_dir / "metrics.jsonl").read_text().splitlines()
    return {k for line in lines for k in json.loads(line) if "/intrinsic/" not in k}


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory) -> tuple[Path, Path]:
    return _pretrain_finetune("plan2explore", tmp_path_factory.mktemp("p2e"))


@pytest.mark.parametrize("name", BASELINES)
def test_pretrain_then_finetune_through_the_cli(name, reference_run, tmp_path):
    from seex.run import checkpoint

    pretrain, finetune = _pretrain_finetune(name, tmp_path)
    for run, reference in zip((pretrain, finetune), reference_run, strict=True):
        assert _files(run) == _files(reference)
        assert _keys(run) == _keys(reference)
    result = json.loads((finetune / "result.json").read_text())
    assert result["agent"] == name and math.isfinite(result["normalized_score"])
    weights = checkpoint.load(finetune / "snapshots" / "snapshot_120.pt")["agent"]
    if name in ("diayn", "aps"):
        assert bool(weights["skills.chosen"])  # chosen from task data after the seed frames
        assert np.load(next((pretrain / "replay").glob("*.npz")))["skill"].shape[-1] == (
            5 if name == "aps" else 50)
    if name == "aps":  # φ reached fine-tuning with the actor
        source = checkpoint.load(pretrain / "snapshots" / "snapshot_160.pt")["agent"]
        key = "behavior.actor.successor.net.0.weight"
        torch.testing.assert_close(weights[key], source[key])

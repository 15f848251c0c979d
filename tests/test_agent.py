"""Agent API: config loading, determinism, state-dict round trip, acting, learning."""

import dataclasses

import numpy as np
import pytest
import torch

from seex.agent import AgentConfig, load_agent_config, make_agent
from seex.agent.config import describe, preset_values
from seex.errors import SeexError
from tests.test_world_model import ACTIONS, fake_batch

torch.set_num_threads(1)


def agent(name="seex", *overrides, seed=0):
    torch.manual_seed(seed)
    return make_agent(load_agent_config("debug", name, "toy", overrides), ACTIONS)


# ------------------------------------------------------------------------------ config
def test_every_field_has_help_text():
    rows = describe()
    assert rows and all(help_text for _, _, help_text in rows)
    assert "world_model.exo_rec_scale" in {key for key, _, _ in rows}


def test_paper_preset_is_the_defaults():
    assert preset_values("paper") == {}
    assert load_agent_config("paper", "seex", "walker") == AgentConfig()
    defaults = AgentConfig()
    assert (defaults.world_model.deter, defaults.world_model.stoch, defaults.batch_size) == (
        200, 32, 50)
    assert defaults.optim.world_model_lr == 3e-4 and defaults.optim.actor_lr == 8e-5


@pytest.mark.parametrize("preset", ["debug", "small", "paper"])
@pytest.mark.parametrize("name", ["seex", "dreamer", "plan2explore"])
def test_presets_load_for_every_agent(preset, name):
    config = load_agent_config(preset, name, "walker")
    assert config.name == name and config.domain == "walker"


def test_overrides_apply_and_are_typed():
    config = load_agent_config("debug", "seex", "toy", ["world_model.deter=64",
                                                        "behavior.horizon=7"])
    assert config.world_model.deter == 64 and config.behavior.horizon == 7
    with pytest.raises(SeexError, match="deter"):
        load_agent_config("debug", "seex", "toy", ["world_model.deter=big"])


def test_unknown_key_lists_valid_keys():
    with pytest.raises(SeexError, match=r"world_model\.detr.*valid keys of world_model: "
                                        r"encoder_depth, decoder_depth, image_size, deter"):
        load_agent_config("debug", "seex", "toy", ["world_model.detr=3"])
    with pytest.raises(SeexError, match="valid keys: name, domain"):
        load_agent_config("debug", "seex", "toy", ["batchsize=3"])


def test_bad_choices_are_errors_naming_the_choices():
    with pytest.raises(SeexError, match=r"precision='fp8'.*\['auto', 'fp32', 'bf16', 'fp16'\]"):
        load_agent_config("debug", "seex", "toy", ["precision=fp8"])
    with pytest.raises(SeexError, match="unknown|not valid"):
        load_agent_config("debug", "nosuch", "toy")
    with pytest.raises(SeexError, match="policy_input=both"):
        load_agent_config("debug", "dreamer", "toy", ["policy_input=both"])


def test_alpha_follows_the_domain_unless_set():
    assert load_agent_config("paper", "seex", "walker").exo_rec_alpha() == 3.0
    assert load_agent_config("paper", "seex", "quadruped").exo_rec_alpha() == 1.0
    assert load_agent_config("paper", "seex", "jaco").exo_rec_alpha() == 1.0
    config = load_agent_config("paper", "seex", "walker", ["world_model.exo_rec_scale=2"])
    assert config.exo_rec_alpha() == 2.0


# ------------------------------------------------------------------------------- agent
def test_state_dict_prefixes_follow_the_interface():
    keys = set(agent("seex").state_dict())
    for prefix in ("world_model.endo.encoder", "world_model.endo.rssm", "world_model.endo.decoder",
                   "world_model.exo.encoder", "world_model.exo.rssm", "world_model.exo.decoder",
                   "world_model.mixer", "world_model.reward", "behavior.actor",
                   "behavior.critic", "behavior.critic_target", "intrinsic."):
        assert any(k.startswith(prefix) for k in keys), prefix
    assert {"optim.world_model", "optim.actor", "optim.critic", "optim.intrinsic"} <= keys
    dreamer = set(agent("dreamer").state_dict())
    assert not any(k.startswith("world_model.exo") or k.startswith("intrinsic") for k in dreamer)


def test_same_seed_same_losses_for_three_updates():
    runs = []
    for _ in range(2):
        model, losses = agent("seex", seed=3), []
        torch.manual_seed(7)
        for step in range(3):
            losses.append(model.update(fake_batch(seed=step), reward="intrinsic"))
        runs.append(losses)
    assert runs[0] == runs[1]


def test_state_dict_round_trip_gives_identical_actions_and_losses():
    source = agent("seex")
    for step in range(2):
        source.update(fake_batch(seed=step))
    copy = agent("seex", seed=99)
    copy.load_state_dict(source.state_dict())
    obs = {"image": fake_batch()["image"][:, 0].numpy(), "is_first": np.ones(2, bool)}
    actions = []
    for model in (source, copy):
        torch.manual_seed(4)  # the posterior state is sampled, as in DreamerV2
        actions.append(model.act(obs, None, mode="eval")[0])
    np.testing.assert_array_equal(*actions)
    results = []
    for model in (source, copy):
        torch.manual_seed(11)
        results.append(model.update(fake_batch(seed=5)))
    assert results[0] == results[1]


def test_act_shapes_modes_and_state():
    model = agent("seex", "policy_input=both")
    images = fake_batch(batch=3)["image"]
    obs = {"image": images[:, 0].numpy(), "is_first": np.ones(3, bool)}
    action, state = model.act(obs, None, mode="train")
    assert action.shape == (3, ACTIONS) and action.dtype == np.float32
    assert np.all(np.abs(action) <= 1)
    obs = {"image": images[:, 1].numpy(), "is_first": np.zeros(3, bool)}
    means = []
    for _ in range(2):
        torch.manual_seed(4)
        means.append(model.act(obs, state, mode="eval")[0])
    np.testing.assert_array_equal(*means)
    assert set(state) == {"endo", "exo", "action"}
    with pytest.raises(SeexError, match="mode"):
        model.act(obs, state, mode="greedy")


def test_reconstruct_returns_uint8_strips():
    strips = agent("seex").reconstruct(fake_batch())
    assert set(strips) == {"obs", "recon", "endo", "exo", "mask"}
    assert all(s.shape == (6, 64, 64, 3) and s.dtype == np.uint8 for s in strips.values())
    np.testing.assert_array_equal(strips["obs"], fake_batch()["image"][0].numpy())
    assert set(agent("dreamer").reconstruct(fake_batch())) == {"obs", "recon"}


@pytest.mark.parametrize("name", ["seex", "rnd"])
def test_an_agent_at_another_image_size_updates_acts_and_reconstructs(name):
    model = agent(name, "world_model.image_size=80")
    metrics = model.update(fake_batch(side=80), reward="intrinsic")
    assert all(np.isfinite(value) for value in metrics.values())
    images = fake_batch(side=80)["image"]
    action, _ = model.act({"image": images[:, 0].numpy(), "is_first": np.ones(2, bool)})
    assert action.shape == (2, ACTIONS)
    strips = model.reconstruct(fake_batch(side=80))
    assert all(s.shape == (6, 80, 80, 3) for s in strips.values())
    with pytest.raises(ValueError, match=r"batch\['image'\]: expected shape \(2, 6, 80, 80, 3\)"):
        model.update(fake_batch(), reward="intrinsic")


def test_an_unsupported_image_size_is_a_config_error():
    with pytest.raises(SeexError, match=r"image_size=100 is not supported.*48, 56, 64"):
        load_agent_config("debug", "seex", "toy", ["world_model.image_size=100"])


def test_reward_modes():
    model = agent("seex")
    intrinsic = model.update(fake_batch(), reward="intrinsic")
    assert "wm/reward" not in intrinsic and "intrinsic/loss" in intrinsic
    assert "actor/loss" in intrinsic
    extrinsic = model.update(fake_batch(), reward="extrinsic")
    assert "wm/reward" in extrinsic and "intrinsic/loss" not in extrinsic
    dreamer = agent("dreamer").update(fake_batch(), reward="intrinsic")
    assert "actor/loss" not in dreamer and "wm/recon" in dreamer
    assert all(isinstance(v, float) for v in dreamer.values())
    with pytest.raises(SeexError, match="reward"):
        model.update(fake_batch(), reward="none")


def test_extrinsic_training_lowers_the_reward_loss():
    model = agent("dreamer")
    batch = fake_batch()
    batch["reward"] = torch.full((2, 6), 0.7)
    losses = [model.update(batch, reward="extrinsic")["wm/reward"] for _ in range(25)]
    assert losses[-1] < 0.5 * losses[0]


def test_config_dataclasses_are_plain_and_frozen_in_shape():
    config = AgentConfig()
    assert dataclasses.is_dataclass(config.world_model) and dataclasses.is_dataclass(config.optim)


def test_debug_updates_on_toy_reach_lower_the_world_model_loss():
    from seex.analysis.separation import EpisodeSet, collect_episodes
    from seex.envs import make_env

    env = make_env("toy_reach", distractors="driving", seed=0)
    data = EpisodeSet(collect_episodes(env, 6, seed=0), seed=0)
    model = make_agent(load_agent_config("debug", "seex", "toy", ["batch_length=16"]), 2)
    torch.manual_seed(0)
    losses = []
    for _ in range(200):  # the world model's updates alone (the behaviour does not change them)
        losses.append(model.update(data.sample(2, 16), reward="intrinsic",
                                   world_model_only=True)["wm/loss"])
    first, last = np.mean(losses[:20]), np.mean(losses[-20:])
    assert last < 0.8 * first, (first, last)

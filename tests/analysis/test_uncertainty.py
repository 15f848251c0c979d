"""Uncertainty measures on tiny debug agents (SeeX and Plan2Explore) and the head fitting."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from seex.agent import load_agent_config, make_agent
from seex.analysis import uncertainty
from seex.envs import make_env
from seex.intrinsic.disagreement import disagreement


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """Tiny models run fastest on one thread (and do not fight other processes for cores)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def env():
    return make_env("toy_reach", distractors="driving", seed=0, episode_steps=30)


def _agent(name: str):
    torch.manual_seed(0)
    return make_agent(load_agent_config("debug", name, "toy"), action_dim=2)


def test_fit_heads_learns_a_map_and_agrees_where_it_was_trained():
    generator = torch.Generator().manual_seed(0)
    inputs = torch.randn(256, 3, generator=generator)
    targets = inputs @ torch.tensor([[1.0, -2.0], [0.5, 0.0], [0.0, 3.0]])
    untrained = uncertainty.fit_heads(inputs, targets, 5, 1, 32, 1e-2, updates=0)
    trained = uncertainty.fit_heads(inputs, targets, 5, 1, 32, 1e-2, updates=250)
    with torch.no_grad():
        error = (trained(inputs) - targets).square().mean().item()
        before, after = disagreement(untrained(inputs)).mean(), disagreement(trained(inputs)).mean()
    assert error < 0.05 * targets.var().item()
    assert after < before  # the heads converge on the data they were fitted on


def test_fit_heads_is_seeded_and_leaves_the_global_rng_alone():
    inputs, targets = torch.ones(8, 2), torch.zeros(8, 1)
    torch.manual_seed(123)
    expected = torch.rand(1)
    torch.manual_seed(123)
    a = uncertainty.fit_heads(inputs, targets, 2, 1, 4, 1e-3, updates=3, seed=7)
    assert torch.equal(torch.rand(1), expected)
    b = uncertainty.fit_heads(inputs, targets, 2, 1, 4, 1e-3, updates=3, seed=7)
    assert all(torch.equal(p, q) for p, q in zip(a.parameters(), b.parameters(), strict=True))


def test_statistics_of_known_values():
    stats = uncertainty.statistics(torch.tensor([1.0, 2.0, 3.0, 6.0]))
    assert stats == {"mean": 3.0, "std": pytest.approx(math.sqrt(3.5)), "median": 2.5,
                     "min": 1.0, "max": 6.0}


def test_transitions_of_an_episode(env):
    agent = _agent("seex")
    data, episodes = uncertainty.collect_transitions(agent, env, states=50, seed=0)
    assert len(data) == 50 and episodes == 2  # these episodes hold 30 transitions
    feat = agent.world_model.endo.feat_size
    embed = agent.world_model.endo.encoder.outputs
    for branch in ("endo", "exo"):
        assert data.feat[branch].shape == (50, feat)
        assert data.next_embed[branch].shape == (50, embed)
        assert data.kl[branch].shape == (50,) and (data.kl[branch] >= -1e-5).all()
    assert data.action.shape == (50, 2) and data.action.abs().max() <= 1.0
    again, _ = uncertainty.collect_transitions(agent, env, states=50, seed=0)
    assert torch.equal(again.feat["exo"], data.feat["exo"])  # same seed, same states


def test_pretrained_uncertainty_is_the_unnormalised_intrinsic_reward(env):
    agent = _agent("seex")
    data, _ = uncertainty.collect_transitions(agent, env, states=20, seed=1)
    values = uncertainty.pretrained_uncertainty(agent, data)
    with torch.no_grad():
        expected = disagreement(agent.intrinsic.heads(
            torch.cat([data.feat["endo"], data.action], -1)))
    torch.testing.assert_close(values, expected)


@pytest.mark.parametrize("name, headline, others", [
    ("seex", ["U(s+)", "U(s-)"], ["U(s+) refit", "KL(s+)", "KL(s-)"]),
    ("plan2explore", ["U(z)"], ["U(z) refit", "KL(z)"]),
    ("dreamer", [], ["U(z) refit", "KL(z)"]),  # no ensemble of its own
])
def test_snapshot_measures_have_the_table_1_keys(env, name, headline, others):
    agent = _agent(name)
    found = uncertainty.snapshot_uncertainty(agent, env, states=40, seed=2, actor=None,
                                             fit_states=60, fit_updates=5)
    assert found["headline"] == headline
    assert sorted(found["measures"]) == sorted(headline + others)
    assert found["states"] == 40 and found["fit_states"] == 60 and found["fit_updates"] == 5
    for key, entry in found["measures"].items():
        values = [entry[k] for k in ("mean", "std", "median", "min", "max")]
        assert all(np.isfinite(values)), key
        assert entry["min"] <= entry["mean"] <= entry["max"] and entry["std"] >= 0
        assert entry["measure"]
        if key.startswith("U("):
            assert entry["target_var"] > 0 and entry["mean"] > 0


def test_agent_policy_collects_other_states_than_random(env):
    agent = _agent("seex")
    random, _ = uncertainty.collect_transitions(agent, env, states=30, seed=3)
    acting, _ = uncertainty.collect_transitions(agent, env, states=30, seed=3, actor=agent)
    assert not torch.equal(random.action, acting.action)

"""RSSM shapes, the action-free transition, resets, and KL balancing with free nats (golden)."""

import math

import pytest
import torch

from seex.nets.distributions import categorical_kl
from seex.rssm import RSSM, kl_loss

torch.set_num_threads(1)


def make(action_size=2):
    torch.manual_seed(0)
    return RSSM(embed_size=12, action_size=action_size, deter=8, hidden=10, stoch=3, classes=4)


def sequence(batch=2, length=5, action_size=2):
    is_first = torch.zeros(batch, length, dtype=torch.bool)
    is_first[:, 0] = True
    return torch.randn(batch, length, 12), torch.randn(batch, length, action_size), is_first


def test_observe_shapes_and_feature_size():
    rssm = make()
    embed, action, is_first = sequence()
    post, prior = rssm.observe(embed, action, is_first)
    for state in (post, prior):
        assert state.deter.shape == (2, 5, 8)
        assert state.stoch.shape == (2, 5, 3, 4) and state.logits.shape == (2, 5, 3, 4)
        assert state.feat().shape == (2, 5, rssm.feat_size) and rssm.feat_size == 8 + 12
    torch.testing.assert_close(post.deter, prior.deter)  # the posterior shares h_t


def test_imagine_shapes_and_start():
    rssm = make()
    post, _ = rssm.observe(*sequence())
    start = post.flatten()
    states, actions = rssm.imagine(start, 4, lambda s: torch.tanh(s.deter[:, :2]))
    assert states.deter.shape == (10, 5, 8) and actions.shape == (10, 4, 2)
    torch.testing.assert_close(states.deter[:, 0], start.deter)


def test_action_free_rssm_has_no_action_input_and_imagines_without_policy():
    rssm = make(action_size=0)
    assert rssm.transition_in[0].in_features == 3 * 4
    embed, _, is_first = sequence()
    post, prior = rssm.observe(embed, None, is_first)
    states, actions = rssm.imagine(post.flatten(), 3)
    assert states.deter.shape == (10, 4, 8) and actions is None
    with pytest.raises(ValueError, match="action-free"):
        rssm.img_step(post.flatten().map(lambda x: x[:, 0]), torch.zeros(10, 2))


def test_missing_or_misshaped_action_is_an_error():
    rssm = make()
    state = rssm.initial(3, "cpu")
    with pytest.raises(ValueError, match="needs an action"):
        rssm.img_step(state, None)
    with pytest.raises(ValueError, match=r"expected shape \(3, 2\), got \(3, 5\)"):
        rssm.img_step(state, torch.zeros(3, 5))


def test_is_first_resets_the_state():
    rssm = make()
    embed, action, is_first = sequence(batch=1, length=6)
    post, _ = rssm.observe(embed, action, is_first)
    is_first[0, 3] = True
    torch.manual_seed(1)
    again, _ = rssm.observe(embed[:, 3:], action[:, 3:], is_first[:, 3:])
    torch.manual_seed(1)
    reset, _ = rssm.observe(embed, action, is_first)
    # after a reset the deterministic state no longer depends on what came before
    torch.testing.assert_close(reset.deter[:, 3], again.deter[:, 0])
    assert not torch.allclose(post.deter[:, 3], reset.deter[:, 3])


def test_kl_loss_golden_with_free_nats():
    post = torch.tensor([[[0.5, 0.5], [0.5, 0.5]]]).log()  # S = 2 variables, C = 2
    prior = torch.tensor([[[0.9, 0.1], [0.9, 0.1]]]).log()
    per_variable = 0.5 * math.log(0.5 / 0.9) + 0.5 * math.log(0.5 / 0.1)  # 0.5108256
    loss, value = kl_loss(post, prior, balance=0.8, free=1.0)
    assert value.item() == pytest.approx(2 * per_variable, rel=1e-6)  # 1.0216512
    assert loss.item() == pytest.approx(2 * per_variable, rel=1e-6)  # above the free nats
    loss, _ = kl_loss(post[:, :1], prior[:, :1], balance=0.8, free=1.0)
    assert loss.item() == pytest.approx(1.0)  # 0.51 nats < 1 free nat: clamped, no gradient


def test_free_nats_apply_to_the_batch_mean():
    post = torch.tensor([[[0.5, 0.5]], [[0.5, 0.5]]]).log()
    prior = torch.stack([torch.tensor([[0.9, 0.1]]), torch.tensor([[0.999, 0.001]])]).log()
    kls = categorical_kl(post, prior)  # 0.51 and 2.76: only the mean (1.64) is clamped
    loss, value = kl_loss(post, prior, balance=0.8, free=1.0)
    assert loss.item() == pytest.approx(kls.mean().item(), rel=1e-6) and kls.min() < 1.0


def test_kl_balancing_splits_the_gradient_08_02():
    post = torch.randn(4, 3, 5, requires_grad=True)
    prior = torch.randn(4, 3, 5, requires_grad=True)
    loss, _ = kl_loss(post, prior, balance=0.8, free=0.0)
    loss.backward()
    reference_post = post.detach().clone().requires_grad_(True)
    reference_prior = prior.detach().clone().requires_grad_(True)
    categorical_kl(reference_post, reference_prior).mean().backward()
    torch.testing.assert_close(prior.grad, 0.8 * reference_prior.grad)
    torch.testing.assert_close(post.grad, 0.2 * reference_post.grad)


@pytest.mark.parametrize("action_size", [2, 0])
def test_observe_equals_img_step_then_obs_step_with_the_same_random_stream(action_size):
    """observe runs the prior head once after its loop; step by step (img_step, then obs_step,
    as when acting) must give the same priors, posteriors and samples from the same seed."""
    rssm = make(action_size)
    embed, action, is_first = sequence(action_size=action_size)
    is_first[1, 3] = True  # a reset inside the sequence
    torch.manual_seed(3)
    post, prior = rssm.observe(embed, action if action_size else None, is_first)
    torch.manual_seed(3)
    state, posts, priors = rssm.initial(2, "cpu"), [], []
    for t in range(embed.shape[1]):
        state = rssm.reset(state, is_first[:, t])
        priors.append(rssm.img_step(state, action[:, t] if action_size else None))
        state = rssm.obs_step(priors[-1], embed[:, t])
        posts.append(state)
    for got, steps in ((post, posts), (prior, priors)):
        for field in ("deter", "stoch", "logits"):
            expected = torch.stack([getattr(s, field) for s in steps], 1)
            torch.testing.assert_close(getattr(got, field), expected)

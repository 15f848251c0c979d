"""The zero-action control and the exclusive-separation terms (seex/world_model/exclusive.py)."""

import pytest
import torch
import torch.nn.functional as F

from seex.agent import load_agent_config, make_agent
from seex.agent.agent import build_world_model
from seex.errors import SeexError
from seex.world_model import prepare_batch
from seex.world_model.exclusive import (
    action_dependence,
    action_nats,
    gate,
    mask_action_loss,
    windows,
)
from tests.test_world_model import ACTIONS, fake_batch

torch.set_num_threads(1)
EXCLUSIVE = ["world_model.mask_action_scale=1", "world_model.mask_action_gate=0",
             "world_model.endo_rec_scale=0.1", "world_model.exo_adversary_scale=1",
             "world_model.endo_kl_free=0"]


def model(*overrides, name="seex"):
    torch.manual_seed(0)
    return build_world_model(load_agent_config("debug", name, "toy", overrides), ACTIONS)


def data(batch=2, length=8, seed=0):
    return prepare_batch(fake_batch(batch, length, seed), ACTIONS, torch.device("cpu"))


# ------------------------------------------------------------------------- zero actions
def test_zero_actions_hide_the_actions_from_both_branches_and_the_inverse_head():
    wm = model("world_model.zero_actions=true", "world_model.inverse_scale=1")
    assert wm.endo.rssm.zero_actions and not wm.exo.rssm.zero_actions
    first, second = data(seed=0), data(seed=0)
    second.action.uniform_(-1, 1)  # other actions, the same images
    torch.manual_seed(1)
    a = wm.loss(first, use_reward=False)
    torch.manual_seed(1)
    b = wm.loss(second, use_reward=False)
    for key in a.losses:
        torch.testing.assert_close(a.losses[key], b.losses[key], msg=key)
    prev = wm.endo.rssm.initial(3, "cpu")
    torch.manual_seed(2)
    one = wm.endo.rssm.img_step(prev, torch.ones(3, ACTIONS))
    torch.manual_seed(2)
    other = wm.endo.rssm.img_step(prev, -torch.ones(3, ACTIONS))
    torch.testing.assert_close(one.logits, other.logits)


def test_without_zero_actions_the_losses_depend_on_the_actions():
    wm = model()
    first, second = data(seed=0), data(seed=0)
    second.action.uniform_(-1, 1)
    torch.manual_seed(1)
    a = wm.loss(first, use_reward=False)
    torch.manual_seed(1)
    b = wm.loss(second, use_reward=False)
    assert not torch.allclose(a.metrics["wm/endo/kl_value"], b.metrics["wm/endo/kl_value"])


def test_zero_action_agent_still_acts():
    agent = make_agent(load_agent_config("debug", "seex", "toy",
                                         ["world_model.zero_actions=true"]), ACTIONS)
    batch = {"image": torch.randint(0, 256, (3, 64, 64, 3), dtype=torch.uint8).numpy(),
             "is_first": [True, True, True]}
    action, state = agent.act(batch, None, mode="train")
    assert action.shape == (3, ACTIONS) and (abs(action) <= 1).all() and action.std() > 0


# ---------------------------------------------------------------------- free nats per branch
def test_free_nats_per_branch():
    wm = model("world_model.endo_kl_free=0", "world_model.kl_free=2")
    assert (wm.endo.kl_free, wm.exo.kl_free) == (0.0, 2.0)
    wm = model("world_model.exo_kl_free=0.5")
    assert (wm.endo.kl_free, wm.exo.kl_free) == (1.0, 0.5)


# ------------------------------------------------------------------------- mask_action
def test_windows_gather_the_next_k_entries():
    x = torch.arange(6.0).view(1, 6)
    assert windows(x, 2).tolist() == [[[1.0, 2.0], [2.0, 3.0], [3.0, 4.0], [4.0, 5.0]]]


def test_gate_ramps_from_half_the_threshold():
    assert [gate(n, 1.0) for n in (0.0, 0.5, 0.75, 1.0, 3.0)] == [0.0, 0.0, 0.5, 1.0, 1.0]
    assert gate(0.0, 0.0) == 1.0


def test_action_dependence_is_zero_when_the_prior_ignores_the_actions():
    wm = model("world_model.zero_actions=true")
    batch = data(length=8)
    post = wm.endo.observe(batch).post
    target, valid = action_dependence(wm.endo.rssm, wm.endo.decode, post, batch.action,
                                      batch.is_first, 3, 0.02)
    assert target.shape == (2, 5, 64, 64) and valid.shape == (2, 5)
    assert target.abs().max() == 0.0
    observed = wm.endo.observe(batch)
    assert action_nats(wm.endo.rssm, observed.post, observed.prior, batch.action,
                       batch.is_first) == pytest.approx(0.0, abs=1e-6)


def test_action_dependence_is_positive_when_the_prior_reads_the_actions():
    wm = model()
    with torch.no_grad():  # make the transition depend strongly on the actions
        wm.endo.rssm.transition_in[0].weight[:, -ACTIONS:] *= 50
    batch = data(length=8)
    batch.is_first[1, 4] = True  # an episode starts inside row 1
    post = wm.endo.observe(batch).post
    target, valid = action_dependence(wm.endo.rssm, wm.endo.decode, post, batch.action,
                                      batch.is_first, 3, 1e-4)
    assert target.max() > 0.1 and (target >= 0).all() and (target <= 1).all()
    # windows t+1..t+3 that contain step 4 of row 1: starts 1, 2, 3 (frames 4, 5, 6)
    assert valid[0].all() and valid[1].tolist() == [True, False, False, False, True]


def test_mask_action_loss_is_the_mean_bce_over_valid_frames():
    logit = torch.randn(2, 3, 3, 4, 4, requires_grad=True)
    target = torch.rand(2, 3, 4, 4)
    valid = torch.tensor([[True, False, True], [True, True, True]])
    loss = mask_action_loss(logit, target, valid)
    bce = F.binary_cross_entropy_with_logits(logit, target[:, :, None].expand(-1, -1, 3, -1, -1),
                                             reduction="none").mean(2).sum((-2, -1))
    torch.testing.assert_close(loss, bce[valid].mean())
    loss.backward()
    assert logit.grad[0, 1].abs().sum() == 0 and logit.grad[0, 0].abs().sum() > 0


def test_mask_action_reaches_the_mask_not_the_target():
    wm = model(*EXCLUSIVE)
    batch = data()
    observed = wm.observe(batch)
    endo, endo_logits = wm.endo.decode(observed["endo"].post.feat())
    exo, exo_logits = wm.exo.decode(observed["exo"].post.feat())
    loss, scale, metrics = wm.mask_action(batch, observed["endo"], endo_logits, exo_logits)
    assert scale == 1.0 and {"wm/action_nats", "wm/mask_action_gate"} <= set(metrics)
    loss.backward()
    assert wm.mixer.conv.weight.grad.abs().sum() > 0
    for branch in (wm.endo, wm.exo):  # the mask-logit channels learn, the image channels not
        bias = branch.decoder.net[-1].bias.grad
        assert bias[3:].abs().sum() > 0 and bias[:3].abs().sum() == 0
    # the target (imagined with the prior) passes no gradient
    assert all(p.grad is None for p in wm.endo.rssm.prior_head.parameters())


def test_gate_switches_the_term_off_below_the_threshold():
    wm = model(*EXCLUSIVE[:1], "world_model.mask_action_gate=1000")
    output = wm.loss(data(), use_reward=False)
    assert "wm/mask_action" not in output.scales  # nor computed: no counterfactual imagined
    assert "wm/mask_action_unweighted" not in output.metrics
    assert "wm/mask_action_target" not in output.metrics
    assert float(output.metrics["wm/mask_action_gate"]) == 0.0


def test_exclusive_loss_keys_and_scales():
    wm = model(*EXCLUSIVE)
    output = wm.loss(data(), use_reward=False)
    extra = {"wm/mask_action": 1.0, "wm/endo_rec": 0.1, "wm/exo_adversary": 1.0,
             "wm/exo_confusion": 1.0}
    for key, scale in extra.items():
        assert output.scales[key] == scale and torch.isfinite(output.losses[key])
    assert "wm/exo_adversary_r2" in output.metrics
    plain = model().loss(data(), use_reward=False)
    assert not set(extra) & set(plain.losses)  # off by default: the paper's SeeX


def test_endo_rec_is_the_endo_images_own_reconstruction():
    wm = model("world_model.endo_rec_scale=0.5")
    batch = data()
    torch.manual_seed(3)
    output = wm.loss(batch, use_reward=False)
    endo, _ = wm.endo.decode(output.observed["endo"].post.feat())
    torch.testing.assert_close(output.losses["wm/endo_rec"], wm.nll(batch.image, endo))


# -------------------------------------------------------------------------- the adversary
def _grads(module):
    return [p.grad for p in module.parameters()]


def _touched(module):
    return any(g is not None and g.abs().sum() > 0 for g in _grads(module))


def test_adversary_head_learns_from_its_loss_and_exo_from_the_confusion_only():
    wm = model("world_model.exo_adversary_scale=1")
    batch = data()
    observed = wm.observe(batch)
    head, confusion, r2 = wm.adversary.losses(observed["exo"].post.feat(), batch.action,
                                              batch.is_first)
    assert r2 <= 1.0
    head.backward(retain_graph=True)
    assert _touched(wm.adversary)
    assert not _touched(wm.exo.encoder) and not _touched(wm.exo.rssm)
    wm.zero_grad()
    confusion.backward()
    assert not _touched(wm.adversary)  # the head is frozen in the confusion term
    assert _touched(wm.exo.encoder) and _touched(wm.exo.rssm)
    assert not _touched(wm.endo)


def test_adversary_confusion_pulls_towards_the_batch_mean_action():
    wm = model("world_model.exo_adversary_scale=1")
    feat = torch.randn(2, 5, wm.exo.feat_size)
    action = torch.rand(2, 5, ACTIONS)
    is_first = torch.zeros(2, 5, dtype=torch.bool)
    with torch.no_grad():
        for p in wm.adversary.parameters():
            p.zero_()
    _, confusion, _ = wm.adversary.losses(feat, action, is_first)
    mean = action[:, 1:].mean((0, 1))  # a zero head predicts 0: the error is ½‖mean‖²
    torch.testing.assert_close(confusion, 0.5 * mean.square().sum())


# ---------------------------------------------------------------------------- configuration
def test_ablation_presets_load_and_unknown_ones_are_named():
    exclusive = load_agent_config("debug", "seex", "toy", ablation="exclusive").world_model
    assert exclusive.mask_action_scale > 0 and exclusive.endo_rec_scale > 0
    assert exclusive.exo_adversary_scale > 0 and exclusive.endo_kl_free == 0.0
    assert not exclusive.zero_actions
    control = load_agent_config("debug", "seex", "toy", ["world_model.zero_actions=true"],
                                ablation="exclusive").world_model
    assert control.zero_actions and control.mask_action_scale == exclusive.mask_action_scale
    with pytest.raises(SeexError, match=r"unknown ablation 'exclusiv'; valid: \[.*'exclusive'"):
        load_agent_config("debug", "seex", "toy", ablation="exclusiv")


@pytest.mark.parametrize("bad", ["world_model.mask_action_steps=0",
                                 "world_model.mask_action_temperature=0"])
def test_bad_mask_action_settings_are_refused(bad):
    with pytest.raises(SeexError, match="mask_action"):
        load_agent_config("debug", "seex", "toy", [bad])


def test_exclusive_agent_updates_and_stays_finite():
    agent = make_agent(load_agent_config("debug", "seex", "toy", EXCLUSIVE), ACTIONS)
    for seed in range(2):
        metrics = agent.update(fake_batch(2, 8, seed), reward="intrinsic")
        assert all(torch.isfinite(torch.tensor(v)) for v in metrics.values())


def test_adversary_explained_variance_is_zero_without_varying_actions():
    wm = model("world_model.exo_adversary_scale=1")
    feat = torch.randn(2, 5, wm.exo.feat_size)
    _, _, r2 = wm.adversary.losses(feat, torch.zeros(2, 5, ACTIONS),
                                   torch.zeros(2, 5, dtype=torch.bool))
    assert r2 == 0.0

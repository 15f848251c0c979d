"""Information access (seex/world_model/access.py): the exo branch predicts the last k frames."""

import dataclasses

import pytest
import torch

from seex.agent import load_agent_config, make_agent
from seex.errors import SeexError
from seex.world_model.access import access_image_losses, access_tail_losses, blind_prior
from seex.world_model.separated import autograd_image_losses, mixed_image_losses
from tests.test_exclusive import data, model
from tests.test_world_model import ACTIONS, fake_batch

torch.set_num_threads(1)
STEPS = 3
ON = f"world_model.access_steps={STEPS}"


def _decoded(wm, batch):
    observed = wm.observe(batch)
    endo, endo_logits = wm.endo.decode(observed["endo"].post.feat())
    exo, exo_logits = wm.exo.decode(observed["exo"].post.feat())
    return observed, endo, exo, endo_logits, exo_logits


def test_the_blind_prediction_does_not_see_the_last_frames():
    """The exo prediction of the last k frames depends on the frames before them (it starts
    from the posterior before them) and on none of the k."""
    wm = model(ON)
    batch = data()
    image = batch.image.clone().requires_grad_(True)
    batch = dataclasses.replace(batch, image=image)
    prior, valid = blind_prior(wm.exo, wm.observe(batch)["exo"].post, batch.is_first, STEPS)
    assert prior.batch_shape == (2, STEPS) and valid.all()
    prior.feat().square().sum().backward()
    reached = image.grad.flatten(2).abs().sum(-1) > 0  # [B, T]
    assert reached[:, :-STEPS].any(-1).all() and not reached[:, -STEPS:].any()


def test_the_blind_frames_train_neither_the_endo_image_nor_the_exo_posterior_image():
    wm = model(ON)
    batch = data()
    _, endo, exo, endo_logits, exo_logits = _decoded(wm, batch)
    leaves = [t.detach().requires_grad_(True) for t in (endo, exo, endo_logits, exo_logits)]
    blind = torch.rand_like(endo[:, -STEPS:], requires_grad=True)
    blind_logits = torch.zeros_like(blind, requires_grad=True)
    valid = torch.tensor([True, False])  # the second row keeps the paper's mix
    tail = slice(-STEPS, None)
    recon, unseen, mask = access_tail_losses(batch.image[:, tail], *(t[:, tail] for t in leaves),
                                             blind, blind_logits, wm.mixer, valid)
    assert recon.shape == unseen.shape == (2, STEPS) and not unseen.requires_grad
    recon.sum().backward()
    endo_grad, exo_grad, endo_logit_grad, _ = (t.grad[:, tail] for t in leaves)
    assert endo_grad[0].abs().sum() == 0 and exo_grad[0].abs().sum() == 0  # sg(ô⁺), no ô⁻
    assert endo_grad[1].abs().sum() > 0 and exo_grad[1].abs().sum() > 0  # the paper's mix
    assert blind.grad[0].abs().sum() > 0 and blind.grad[1].abs().sum() == 0
    assert endo_logit_grad[0].abs().sum() > 0  # the mask learns where the exo side is blind
    torch.testing.assert_close(unseen[0], recon[0].detach())
    assert (0 <= mask).all() and (mask <= 1).all()


@pytest.mark.parametrize("mixed", [mixed_image_losses, autograd_image_losses])
def test_rows_that_cross_an_episode_start_keep_the_papers_reconstruction(mixed):
    """With an episode start in every row's last k frames nothing is blind: wm/recon and
    wm/exo_rec are the paper's means over all frames."""
    wm = model(ON)
    batch = data()
    batch.is_first[:, -1] = True
    observed, *parts = _decoded(wm, batch)
    recon, exo_rec, mask, mixed_exo, metrics = access_image_losses(
        batch.image, *parts, wm.mixer, wm.exo, observed["exo"].post, batch.is_first, STEPS,
        mixed)
    expected = mixed(batch.image, *parts, wm.mixer)
    torch.testing.assert_close(recon, expected[0])
    torch.testing.assert_close(exo_rec, expected[1])
    torch.testing.assert_close(mask, expected[2])
    torch.testing.assert_close(mixed_exo, parts[3])  # the posterior's logits everywhere
    assert float(metrics["wm/access_rows"]) == 0.0


def test_the_blind_frames_change_the_reconstruction_and_train_the_exo_dynamics():
    wm = model(ON)
    batch = data()
    torch.manual_seed(1)
    output = wm.loss(batch, use_reward=False)
    torch.manual_seed(1)
    plain = model().loss(batch, use_reward=False)
    assert float(output.metrics["wm/access_rows"]) == 1.0
    assert 0 < float(output.metrics["wm/access_mask_mean"]) < 1
    assert not torch.allclose(output.losses["wm/recon"], plain.losses["wm/recon"])
    torch.testing.assert_close(output.losses["wm/exo_rec"], plain.losses["wm/exo_rec"])
    output.losses["wm/recon"].backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0
               for p in wm.exo.rssm.parameters())
    assert "wm/access_recon" not in plain.metrics  # off by default: the paper's SeeX


def test_access_settings_and_an_agent_update():
    with pytest.raises(SeexError, match="access_steps"):
        load_agent_config("debug", "seex", "toy", ["world_model.access_steps=-1"])
    length = load_agent_config("debug", "seex", "toy").batch_length
    with pytest.raises(SeexError, match="access_steps.*batch_length"):
        load_agent_config("debug", "seex", "toy", [f"world_model.access_steps={length}"])
    with pytest.raises(SeexError, match="separated world model"):
        load_agent_config("debug", "dreamer", "toy", [ON])
    agent = make_agent(load_agent_config("debug", "seex", "toy", [ON]), ACTIONS)
    metrics = agent.update(fake_batch(2, 8, 0), reward="intrinsic")
    assert all(torch.isfinite(torch.tensor(v)) for v in metrics.values())
    assert "wm/access_recon" in metrics


def test_with_the_contingency_label_the_blind_frames_train_the_mask_they_were_mixed_with():
    """Both terms on: the exo mask logits the label trains are the exo prediction's on the
    valid rows' blind frames (where only the endo branch can know where the actions put the
    agent) and the posterior's elsewhere."""
    wm = model(ON)
    batch = data()
    batch.is_first[1, -1] = True  # the second row keeps the paper's mix
    observed, *parts = _decoded(wm, batch)
    torch.manual_seed(2)  # the blind prior samples
    *_, mixed_exo, _ = access_image_losses(
        batch.image, *parts, wm.mixer, wm.exo, observed["exo"].post, batch.is_first, STEPS,
        mixed_image_losses)
    torch.manual_seed(2)
    prior, _ = blind_prior(wm.exo, observed["exo"].post, batch.is_first, STEPS)
    _, blind_logits = wm.exo.decode(prior.feat())
    exo_logits = parts[3]
    torch.testing.assert_close(mixed_exo[0, -STEPS:], blind_logits[0])
    torch.testing.assert_close(mixed_exo[0, :-STEPS], exo_logits[0, :-STEPS])
    torch.testing.assert_close(mixed_exo[1], exo_logits[1])
    label = ["world_model.contingency_scale=1", "world_model.contingency_mask_scale=1",
             "world_model.contingency_gate=0", "world_model.contingency_threshold=-100"]

    def reached(*overrides):  # does the label's loss train the exo prior (the blind frames)?
        wm = model(*overrides)
        wm.loss(data(), use_reward=False).losses["wm/contingency_mask"].backward()
        grads = [p.grad for n, p in wm.exo.rssm.named_parameters() if n.startswith("prior_head")]
        return any(g is not None and g.abs().sum() > 0 for g in grads)

    assert reached(ON, *label) and not reached(*label)


def test_with_access_endo_grad_the_blind_frames_train_the_endo_image_too():
    wm = model(ON)
    batch = data()
    _, endo, exo, endo_logits, exo_logits = _decoded(wm, batch)
    tail = slice(-STEPS, None)
    leaves = [t.detach()[:, tail].requires_grad_(True) for t in (endo, exo, endo_logits,
                                                                  exo_logits)]
    blind = torch.rand_like(leaves[0])
    valid = torch.tensor([True, True])
    for endo_grad in (False, True):
        for leaf in leaves:
            leaf.grad = None
        recon, _, _ = access_tail_losses(batch.image[:, tail], *leaves, blind,
                                         torch.zeros_like(blind), wm.mixer, valid, endo_grad)
        recon.sum().backward()
        assert (leaves[0].grad.abs().sum() > 0) == endo_grad
    with pytest.raises(SeexError, match="access_endo_grad needs"):
        load_agent_config("debug", "seex", "toy", ["world_model.access_endo_grad=true"])
    output = model(ON, "world_model.access_endo_grad=true").loss(data(), use_reward=False)
    assert torch.isfinite(output.losses["wm/recon"])

"""The open-loop separation terms (seex/world_model/openloop.py)."""

import pytest
import torch

from seex.agent import load_agent_config
from seex.errors import SeexError
from seex.world_model.exclusive import open_loop_starts
from seex.world_model.openloop import decode_prediction, open_loop_priors, openloop_losses
from seex.world_model.separated import MaskMixer
from tests.test_exclusive import data, model

torch.set_num_threads(1)
ON = "world_model.openloop_scale=1"
OPENLOOP = [ON, "world_model.openloop_mask_scale=0.5"]
KEYS = ("wm/openloop_recon", "wm/openloop_mask")


def _touched(module):
    return any(p.grad is not None and p.grad.abs().sum() > 0 for p in module.parameters())


def _terms(wm, batch, update=0):
    torch.manual_seed(1)
    return wm.openloop(batch, wm.observe(batch), update)


def _image_and_mask_bias(branch):
    """The gradients of the decoder's last bias: image channels, mask-logit channels."""
    grad = branch.decoder.net[-1].bias.grad
    return grad[:3].abs().sum(), grad[3:].abs().sum()


# ---------------------------------------------------------------------------- keys and scales
def test_openloop_loss_keys_and_scales():
    output = model(*OPENLOOP).loss(data(), use_reward=False)
    assert {key: output.scales[key] for key in KEYS} == {KEYS[0]: 1.0, KEYS[1]: 0.5}
    assert all(torch.isfinite(output.losses[key]) for key in KEYS)
    assert 0 < float(output.metrics["wm/openloop_mask_mean"]) < 1
    plain = model().loss(data(), use_reward=False)  # off by default: the paper's SeeX
    assert not set(KEYS) & set(plain.losses) and "wm/openloop_mask_mean" not in plain.metrics
    recon_only = model(OPENLOOP[0]).loss(data(), use_reward=False)
    assert KEYS[0] in recon_only.losses and KEYS[1] not in recon_only.losses
    assert "wm/openloop_mask_unweighted" in recon_only.metrics  # λ = 0: reported, not weighted


def test_openloop_scales_follow_the_separation_schedule():
    wm = model(*OPENLOOP, "world_model.separation_delay=2", "world_model.separation_ramp=2")
    batch = data()
    assert _terms(wm, batch, update=1) == ({}, {}, {})  # not even imagined before the ramp
    assert _terms(wm, batch, update=2)[1] == {KEYS[0]: 0.5, KEYS[1]: 0.25}
    assert _terms(wm, batch, update=3)[1] == {KEYS[0]: 1.0, KEYS[1]: 0.5}


def test_openloop_recon_compares_the_mix_of_the_predictions_with_the_real_frame():
    wm = model(*OPENLOOP)
    batch = data()
    observed = wm.observe(batch)
    torch.manual_seed(1)
    losses, _, metrics = wm.openloop(batch, observed, 0)
    torch.manual_seed(1)
    endo, exo, valid = open_loop_priors(wm.endo, wm.exo, observed["endo"].post,
                                        observed["exo"].post, batch.action, batch.is_first, 3)
    endo_image, endo_logits = wm.endo.decode(endo.feat())
    exo_image, exo_logits = wm.exo.decode(exo.feat())
    recon, area, mean = openloop_losses(batch.image[:, 3:], endo_image, exo_image, endo_logits,
                                        exo_logits, wm.mixer, valid)
    torch.testing.assert_close(losses[KEYS[0]], recon)
    torch.testing.assert_close(losses[KEYS[1]], area)
    torch.testing.assert_close(metrics["wm/openloop_mask_mean"], mean)


def test_openloop_losses_average_the_valid_frames():
    target = torch.rand(1, 2, 3, 4, 4) - 0.5
    endo, exo = torch.rand(2, 1, 2, 3, 4, 4) - 0.5
    big = torch.full((1, 2, 3, 4, 4), 30.0)
    valid = torch.tensor([[True, False]])
    # the symmetric start of the mixer: m = σ(l⁺ - l⁻) ≈ 1, the endo image alone
    recon, area, mean = openloop_losses(target, endo, exo, big, -big, MaskMixer(), valid)
    torch.testing.assert_close(recon, 0.5 * (target[0, 0] - endo[0, 0]).square().sum())
    torch.testing.assert_close(area, torch.tensor(3 * 4 * 4.0))
    torch.testing.assert_close(mean, torch.tensor(1.0))
    recon, area, mean = openloop_losses(target, endo, exo, -big, big, MaskMixer(), valid)
    torch.testing.assert_close(recon, 0.5 * (target[0, 0] - exo[0, 0]).square().sum())
    assert float(area.detach()) == pytest.approx(0.0, abs=1e-6)


# ------------------------------------------------------------------------ the rollout
def test_open_loop_priors_predict_k_steps_ahead_inside_episodes():
    wm = model(*OPENLOOP)
    batch = data(length=8)
    batch.is_first[1, 4] = True  # an episode starts inside row 1
    observed = wm.observe(batch)
    endo, exo, valid = open_loop_priors(wm.endo, wm.exo, observed["endo"].post,
                                        observed["exo"].post, batch.action, batch.is_first, 3)
    assert endo.batch_shape == exo.batch_shape == valid.shape == (2, 5)
    # windows t+1..t+3 that contain step 4 of row 1: starts 1, 2, 3
    assert valid[0].all() and valid[1].tolist() == [True, False, False, False, True]
    with pytest.raises(ValueError, match="wm/openloop_recon needs sequences longer"):
        open_loop_starts(observed["endo"].post, batch.action, batch.is_first, 8,
                         "wm/openloop_recon")


@pytest.mark.parametrize("zero", [True, False])
def test_zero_actions_give_the_endo_rollout_zeros(zero):
    wm = model(*OPENLOOP, f"world_model.zero_actions={str(zero).lower()}")
    first, second = data(seed=0), data(seed=0)
    second.action.uniform_(-1, 1)  # other actions, the same images
    observed = wm.observe(first)
    posts = observed["endo"].post, observed["exo"].post

    def rollout(batch):
        torch.manual_seed(1)
        return open_loop_priors(wm.endo, wm.exo, *posts, wm.seen_actions(batch),
                                batch.is_first, 3)

    (endo_a, exo_a, _), (endo_b, exo_b, _) = rollout(first), rollout(second)
    torch.testing.assert_close(exo_a.logits, exo_b.logits)  # exo: no actions either way
    assert torch.equal(endo_a.logits, endo_b.logits) == zero
    # the term itself reads seen_actions: equal losses for other actions even with the RSSM's
    # own zeroing switched off
    wm.endo.rssm.zero_actions = False
    torch.manual_seed(1)
    a = wm.openloop(first, observed, 0)[0]
    torch.manual_seed(1)
    b = wm.openloop(second, observed, 0)[0]
    assert torch.equal(a[KEYS[0]], b[KEYS[0]]) == zero


# ---------------------------------------------------------------------------- gradients
def test_openloop_recon_trains_the_priors_decoders_and_mixer_not_the_posteriors():
    wm = model(*OPENLOOP)
    losses, _, _ = _terms(wm, data())
    losses[KEYS[0]].backward()
    for branch in (wm.endo, wm.exo):
        assert not _touched(branch.encoder) and not _touched(branch.rssm.post_head)
        for part in (branch.rssm.transition_in, branch.rssm.gru, branch.rssm.prior_head):
            assert _touched(part)
        image, mask = _image_and_mask_bias(branch)
        assert image > 0 and mask > 0
    assert _touched(wm.mixer) and not _touched(wm.reward)


def test_the_open_loop_mask_is_decoded_from_detached_features():
    wm = model(*OPENLOOP)
    feat = torch.randn(2, 3, wm.endo.feat_size, requires_grad=True)
    image, logits = decode_prediction(wm.endo, feat)
    expected = wm.endo.decode(feat)
    torch.testing.assert_close(image, expected[0])
    torch.testing.assert_close(logits, expected[1])
    into_feat = torch.autograd.grad(logits.sum(), feat, retain_graph=True, allow_unused=True)[0]
    assert into_feat is None or into_feat.abs().sum() == 0
    assert torch.autograd.grad(image.sum(), feat)[0].abs().sum() > 0


def test_openloop_mask_term_reaches_the_mask_path_only():
    wm = model(*OPENLOOP)
    losses, _, _ = _terms(wm, data())
    losses[KEYS[1]].backward()
    assert _touched(wm.mixer)
    for branch in (wm.endo, wm.exo):  # the mask-logit channels learn, the image channels not
        image, mask = _image_and_mask_bias(branch)
        assert mask > 0 and image == 0
        assert not _touched(branch.encoder) and not _touched(branch.rssm)


# ---------------------------------------------------------------------------- configuration
def test_openloop_preset_loads():
    preset = load_agent_config("debug", "seex", "toy", ablation="openloop").world_model
    assert preset.openloop_scale > 0 and preset.openloop_mask_scale > 0
    assert preset.openloop_steps == 3 and not preset.zero_actions
    control = load_agent_config("debug", "seex", "toy", ["world_model.zero_actions=true"],
                                ablation="openloop").world_model
    assert control.zero_actions and control.openloop_scale == preset.openloop_scale


@pytest.mark.parametrize(("overrides", "named"), [
    ([ON, "world_model.openloop_steps=0"], "openloop_steps"),
    (["world_model.openloop_scale=-1"], "openloop_scale"),
    (["world_model.openloop_mask_scale=-1"], "openloop_mask_scale"),
    (["world_model.openloop_mask_scale=0.1"], "openloop_scale"),  # λ without the recon
    ([ON, "world_model.openloop_steps=8"], r"openloop_steps \(8\).*batch_length \(8\)"),
])
def test_bad_openloop_settings_are_refused(overrides, named):
    with pytest.raises(SeexError, match=named):
        load_agent_config("debug", "seex", "toy", overrides)


def test_openloop_steps_are_only_checked_against_the_batch_when_the_term_is_on():
    config = load_agent_config("debug", "seex", "toy", ["world_model.openloop_steps=8"])
    assert config.world_model.openloop_steps == 8 and config.batch_length == 8

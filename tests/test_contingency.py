"""The contingency-separation term (seex/world_model/contingency.py)."""

import math

import numpy as np
import pytest
import torch
from torch import nn

from seex.agent import load_agent_config, make_agent
from seex.analysis.separation import contingency_scores, fit_world_model
from seex.errors import SeexError
from seex.world_model.contingency import (
    Contingency,
    ContingencyHead,
    action_spread,
    consistency_loss,
    head_nll,
    marginal_nll,
    mask_loss,
    mixture_nll,
    mixture_score,
    noisy_or_loss,
    score,
    subsample,
    transitions,
)
from tests.test_exclusive import data, model
from tests.test_world_model import ACTIONS, fake_batch

torch.set_num_threads(1)
CONTINGENCY = ["world_model.contingency_scale=1", "world_model.contingency_mask_scale=1",
               "world_model.contingency_threshold=-100",  # every changed pixel labelled 1
               "world_model.contingency_gate=0"]  # the mask term on from update 0
MIXTURE = "world_model.contingency_head=mixture"


def _touched(module):
    return any(p.grad is not None and p.grad.abs().sum() > 0 for p in module.parameters())


def _parts(wm, batch):
    observed = wm.observe(batch)
    endo, endo_logits = wm.endo.decode(observed["endo"].post.feat())
    exo, exo_logits = wm.exo.decode(observed["exo"].post.feat())
    return wm.mixer.logit(endo_logits, exo_logits)  # frames 0 … T - 1


@pytest.mark.parametrize("head", [(), (MIXTURE,)])
def test_head_nll_trains_only_the_head(head):
    wm = model(*CONTINGENCY, *head)
    batch = data()
    image = batch.image.clone().requires_grad_(True)  # g's input: it must get no gradient
    losses, scales, metrics = wm.contingency.losses(image, batch.action, batch.is_first,
                                                    _parts(wm, batch))
    assert scales == {"wm/contingency": 1.0, "wm/contingency_mask": 1.0}
    losses["wm/contingency"].backward()
    assert _touched(wm.contingency.head)
    assert image.grad is None  # g reads the frames detached
    for name, child in wm.named_children():
        if name != "contingency":
            assert not _touched(child), name


@pytest.mark.parametrize("head", [(), (MIXTURE,)])
def test_g_learns_from_its_own_nll_alone(head):
    """Through the whole world-model loss g gets exactly the gradient of ``wm/contingency``:
    neither the mask term (its label) nor any other term reaches g."""
    wm = model(*CONTINGENCY, *head)
    torch.manual_seed(1)
    output = wm.loss(data(), use_reward=False)
    assert output.scales["wm/contingency_mask"] == 1.0
    head = list(wm.contingency.head.parameters())
    alone = torch.autograd.grad(output.losses["wm/contingency"], head, retain_graph=True)
    total = sum(output.scales[k] * v for k, v in output.losses.items())
    for found, expected in zip(torch.autograd.grad(total, head), alone, strict=True):
        torch.testing.assert_close(found, expected)


def test_mask_term_reaches_the_mask_path_only():
    wm = model(*CONTINGENCY)
    batch = data()
    losses, _, metrics = wm.contingency.losses(batch.image, batch.action, batch.is_first,
                                               _parts(wm, batch))
    assert float(metrics["wm/contingency_target"]) == 1.0  # τ_c = -100: all changed pixels
    losses["wm/contingency_mask"].backward()
    assert wm.mixer.conv.weight.grad.abs().sum() > 0
    for branch in (wm.endo, wm.exo):  # the mask-logit channels learn, the image channels not
        bias = branch.decoder.net[-1].bias.grad
        assert bias[3:].abs().sum() > 0 and bias[:3].abs().sum() == 0


def test_mask_loss_sums_bce_over_changed_pixels_and_channels():
    logit = torch.zeros(2, 3, 3, 4, 4, requires_grad=True)
    target = torch.ones(2, 3, 4, 4)
    changed = torch.zeros(2, 3, 4, 4, dtype=torch.bool)
    changed[0, 0, :2] = True  # 8 pixels of one frame
    inside = torch.tensor([[1.0, 1.0, 0.0], [1.0, 1.0, 1.0]])
    loss = mask_loss(logit, target, changed, inside)
    torch.testing.assert_close(loss, torch.tensor(8 * 3 * math.log(2.0) / 5))
    loss.backward()
    assert logit.grad[0, 0, :, :2].abs().min() > 0 and logit.grad[0, 0, :, 2:].abs().sum() == 0


def test_zero_action_control_gives_a_zero_target():
    wm = model(*CONTINGENCY, "world_model.zero_actions=true")
    batch = data()
    torch.manual_seed(1)
    output = wm.loss(batch, use_reward=False)
    assert float(output.metrics["wm/contingency_target"]) == 0.0  # even at τ_c = -100
    assert float(output.metrics["wm/contingency_changed"]) > 0  # random frames: all change
    zeros = torch.zeros_like(batch.action)
    now, before, taken, inside = transitions(batch.image, zeros, batch.is_first)
    mean, log_std = wm.contingency.head(now, before)
    for kind in ("expected", "pointwise"):
        assert score(mean, log_std, taken, inside, kind).abs().max() == 0.0


def test_scores_are_zero_for_a_head_at_the_batch_spread():
    action = torch.rand(3, 4, ACTIONS) * 2 - 1
    inside = torch.ones(3, 4)
    average, variance = action_spread(action, inside)
    mean = average[:, None, None].expand(3, 4, ACTIONS, 5, 5)
    log_std = 0.5 * torch.log(variance)[:, None, None].expand_as(mean)
    torch.testing.assert_close(score(mean, log_std, action, inside, "expected"),
                               torch.zeros(3, 4, 5, 5))
    torch.testing.assert_close(score(mean, log_std, action, inside, "pointwise"),
                               torch.zeros(3, 4, 5, 5))
    # half the spread on one action dimension: ln 2 nats
    narrow = log_std.clone()
    narrow[:, :, 0] -= math.log(2.0)
    torch.testing.assert_close(score(mean, narrow, action, inside, "expected"),
                               torch.full((3, 4, 5, 5), math.log(2.0)))


# ---------------------------------------------------------------- learning on synthetic data
SIZE = 16
_Y, _X = torch.meshgrid(torch.arange(SIZE) - SIZE / 2, torch.arange(SIZE) - SIZE / 2,
                        indexing="ij")
_LEFT = (torch.arange(SIZE) < SIZE // 2)[None, :].expand(SIZE, SIZE)  # region A: left half


def _pairs(count, generator):
    """Frame pairs ``[N, 2, 3, H, W]`` of two windows onto moving colour ramps: in the left
    half a ramp in channels 0 (along x) and 1 (along y) moves by 2 px × the action; in the
    right half a ramp in channel 2 moves by its own random step. The two look different within
    the head's receptive field, so it can learn which one follows the actions."""
    action, own = (torch.rand(2, count, 2, generator=generator) * 2 - 1).unbind(0)
    offset = torch.rand(2, count, 2, generator=generator) * 4 - 2

    def frame(a, b):
        x, y = _X - a[:, 0, None, None], _Y - a[:, 1, None, None]
        left = torch.stack([x, y, torch.zeros_like(x)], 1) * 0.04
        right = torch.stack([torch.zeros_like(x), torch.zeros_like(x),
                             _X - b[:, 0, None, None] + _Y - b[:, 1, None, None]], 1) * 0.03
        return torch.where(_LEFT, left, right)

    a, b = offset
    image = torch.stack([frame(a, b), frame(a + 2 * action, b + 2 * own)], 1)
    actions = torch.stack([torch.zeros_like(action), action], 1)
    is_first = torch.tensor([[True, False]]).expand(count, 2)
    return image, actions, is_first


def test_head_learns_a_high_score_where_the_action_moves_things_and_none_elsewhere():
    torch.manual_seed(0)
    generator = torch.Generator().manual_seed(0)
    head = ContingencyHead(ACTIONS)
    optimiser = torch.optim.Adam(head.parameters(), 3e-3)
    # g alone, 8 pairs of 16 × 16 frames per step (seconds on one thread); at 400 steps the score
    # off the agent still ranged over -0.6 to 0.33 across seeds 0-3, at 800 within 0.21
    for _ in range(800):
        now, before, taken, inside = transitions(*_pairs(8, generator))
        loss = head_nll(*head(now, before), taken, inside)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    now, before, taken, inside = transitions(*_pairs(256, generator))
    with torch.no_grad():
        mean, log_std = head(now, before)
    inner = torch.zeros(SIZE, SIZE, dtype=torch.bool)  # away from the border between halves
    inner[2:-2, 2:SIZE // 2 - 3] = True
    outer = inner.flip(-1)
    for kind in ("expected", "pointwise"):
        c = score(mean, log_std, taken, inside, kind)[:, 0]
        on, off = float(c[:, inner].mean()), float(c[:, outer].mean())
        assert on > 1.5 and abs(off) < 0.3, (kind, on, off)  # the preset labels c > 0.5


def test_marginal_nll_is_the_nll_of_the_batch_gaussian():
    action = torch.randn(4, 50, ACTIONS) * torch.tensor([0.5, 2.0])
    inside = torch.ones(4, 50)
    average, variance = action_spread(action, inside)
    nll = -torch.distributions.Normal(average, variance.sqrt()).log_prob(action).sum(-1).mean()
    torch.testing.assert_close(marginal_nll(variance), nll)


def test_mask_term_is_gated_until_g_beats_the_batch_marginal():
    """An untrained g is no better than the marginal: the gate is shut (scale 0, whatever the
    labels); once g predicts the actions where they move things, it opens."""
    torch.manual_seed(0)
    generator = torch.Generator().manual_seed(0)
    term = Contingency(ACTIONS, 32, 1.0, 1.0, 0.5, 0.01, "expected", gate_nats=0.1)
    logit = torch.zeros(32, 2, 3, SIZE, SIZE)  # frames 0 and 1

    def gated():
        image, action, is_first = _pairs(32, generator)
        _, scales, metrics = term.losses(image, action, is_first, logit)
        assert scales["wm/contingency_mask"] == float(metrics["wm/contingency_gate"])
        return float(metrics["wm/contingency_gate"]), float(metrics["wm/contingency_information"])

    shut, information = gated()
    assert shut == 0.0 and information < 0.05, information
    optimiser = torch.optim.Adam(term.parameters(), 3e-3)
    for _ in range(150):
        now, before, taken, inside = transitions(*_pairs(8, generator))
        loss = head_nll(*term.head(now, before), taken, inside)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    opened, information = gated()
    assert opened == 1.0 and information > 0.1, information


# ---------------------------------------------------------------------------- configuration
def test_contingency_loss_keys_and_scales():
    wm = model(*CONTINGENCY)
    output = wm.loss(data(), use_reward=False)
    for key in ("wm/contingency", "wm/contingency_mask"):
        assert output.scales[key] == 1.0 and torch.isfinite(output.losses[key])
    plain = model().loss(data(), use_reward=False)
    assert not {"wm/contingency", "wm/contingency_mask"} & set(plain.losses)
    assert not hasattr(model(), "contingency")  # off by default: the paper's SeeX
    head_only = model("world_model.contingency_scale=1").loss(data(), use_reward=False)
    assert "wm/contingency" in head_only.losses
    assert "wm/contingency_mask" not in head_only.losses


def test_contingency_preset_and_bad_settings():
    preset = load_agent_config("debug", "seex", "toy", ablation="contingency").world_model
    assert preset.contingency_scale > 0 and preset.contingency_mask_scale > 0
    assert preset.contingency_score == "pointwise" and not preset.zero_actions
    with pytest.raises(SeexError, match="contingency_scale"):
        load_agent_config("debug", "seex", "toy", ["world_model.contingency_mask_scale=1"])
    with pytest.raises(SeexError, match="contingency_score"):
        load_agent_config("debug", "seex", "toy", ["world_model.contingency_score=mean"])
    for bad in ("contingency_width=0", "contingency_change=-0.1", "contingency_scale=-1",
                "contingency_mask_scale=-1", "contingency_gate=-1", "contingency_pairs=-1"):
        with pytest.raises(SeexError, match=bad.split("=")[0]):
            load_agent_config("debug", "seex", "toy", [f"world_model.{bad}"])
    with pytest.raises(SeexError, match="contingency_score"):
        Contingency(ACTIONS, 8, 1.0, 1.0, 0.5, 0.05, "mean")
    with pytest.raises(SeexError, match="contingency_score"):
        score(*torch.zeros(2, 1, 1, ACTIONS, 2, 2), torch.zeros(1, 1, ACTIONS),
              torch.ones(1, 1), "mean")


@pytest.mark.parametrize("ablation", ["contingency", "exclusive", "openloop"])
@pytest.mark.parametrize("agent", ["dreamer", "plan2explore"])
def test_separation_ablations_need_the_separated_world_model(agent, ablation):
    with pytest.raises(SeexError, match="separated world model.*agent=seex"):
        load_agent_config("debug", agent, "toy", ablation=ablation)


def test_contingency_agent_updates_and_stays_finite():
    gated = make_agent(load_agent_config("debug", "seex", "toy", CONTINGENCY[:2]), ACTIONS)
    metrics = gated.update(fake_batch(2, 8, 0), reward="intrinsic")
    assert metrics["wm/contingency_gate"] == 0.0  # an untrained g: the mask term is shut
    on = CONTINGENCY[:2] + CONTINGENCY[3:]
    agent = make_agent(load_agent_config("debug", "seex", "toy", on), ACTIONS)
    for seed in range(2):
        metrics = agent.update(fake_batch(2, 8, seed), reward="intrinsic")
        assert all(torch.isfinite(torch.tensor(v)) for v in metrics.values())
        assert "wm/contingency_mask" in metrics and metrics["wm/contingency_gate"] == 1.0


# ------------------------------------------------------------------------------- evaluation
def _episodes():
    """Two hand-made episodes of 5 frames: rows 0-7 flip between black and white every frame
    (the only changed pixels), the rest is grey; the agent is columns 0-15, the look-alike
    columns 40-47; the second episode's actions spread 5 × wider than the first's."""
    found = []
    rng = np.random.default_rng(0)
    for width in (0.2, 1.0):
        image = np.full((5, 64, 64, 3), 128, np.uint8)
        image[1::2, :8] = 255
        image[0::2, :8] = 0
        action = (rng.uniform(-width, width, (5, ACTIONS))).astype(np.float32)
        action[0] = 0.0
        agent, lookalike = np.zeros((5, 64, 64), bool), np.zeros((5, 64, 64), bool)
        agent[:, :, :16], lookalike[:, :, 40:48] = True, True
        found.append({"image": image, "action": action, "reward": np.zeros(5, np.float32),
                      "is_first": np.arange(5) == 0, "is_terminal": np.zeros(5, bool),
                      "agent_mask": agent, "distractor_mask": lookalike})
    return found


class _SpreadHead(nn.Module):
    """A stand-in g: predicts the pooled spread of the episodes' actions at every pixel,
    ``narrower`` nats narrower (per action dimension) on columns 0-31."""

    def __init__(self, episodes, narrower=0.0):
        super().__init__()
        taken = torch.from_numpy(np.concatenate([e["action"][1:] for e in episodes]))
        self.average, variance = action_spread(taken[None], torch.ones(1, len(taken)))
        self.log_std = 0.5 * torch.log(variance)
        self.narrower = narrower

    def forward(self, image, previous):
        shape = (*image.shape[:-3], ACTIONS, *image.shape[-2:])
        log_std = self.log_std[:, None, None].expand(shape).clone()
        log_std[..., :32] -= self.narrower
        return self.average[:, None, None].expand(shape), log_std


def _scores(episodes, head=None, *overrides):
    agent = make_agent(load_agent_config("debug", "seex", "toy", [*CONTINGENCY[:2],
                                                                   *overrides]), ACTIONS)
    if head is not None:
        agent.world_model.contingency.head = head
    return contingency_scores(agent, episodes)


def test_contingency_scores_of_a_head_at_the_pooled_spread_are_zero():
    episodes = _episodes()
    scores = _scores(episodes, _SpreadHead(episodes))
    assert set(scores) == {f"contingency_{k}_{r}" for k in ("expected", "pointwise", "target")
                           for r in ("agent", "lookalike", "rest")}
    for key, value in scores.items():  # against each episode's own spread they would not be
        assert value == pytest.approx(0.0, abs=1e-5), key


def test_contingency_scores_under_zero_actions_are_zero():
    torch.manual_seed(0)
    scores = _scores(_episodes(), None, "world_model.zero_actions=true",
                     "world_model.contingency_threshold=-100")
    assert scores and all(value == 0.0 for value in scores.values()), scores


def test_contingency_scores_and_targets_of_a_hand_labelled_case():
    """g 1 nat narrower per dimension on columns 0-31: c = 2 nats there (τ_c = 0.5), 0 on
    the rest; the changed pixels are rows 0-7."""
    episodes = _episodes()
    scores = _scores(episodes, _SpreadHead(episodes, narrower=1.0))
    rest = 16 / 40  # of the rest's 40 columns (16-39, 48-63), 16-31 are labelled
    expected = {"expected_agent": 2.0, "expected_lookalike": 0.0, "expected_rest": 2.0 * rest,
                "target_agent": 1.0, "target_lookalike": 0.0, "target_rest": rest}
    for key, value in expected.items():
        assert scores[f"contingency_{key}"] == pytest.approx(value, abs=1e-5), key


def test_a_subsample_takes_the_same_pairs_of_every_tensor():
    torch.manual_seed(0)
    ids = torch.arange(24.0).reshape(4, 6)
    first, second = subsample((ids, ids[..., None, None].expand(4, 6, 2, 3) * 2), 5)
    assert first.shape == (5, 1) and second.shape == (5, 1, 2, 3)
    assert len(set(first.flatten().tolist())) == 5  # without replacement
    torch.testing.assert_close(second, first[..., None, None].expand(5, 1, 2, 3) * 2)


def test_the_mask_term_on_a_subsample_of_pairs_reaches_only_their_frames():
    wm = model(*CONTINGENCY, "world_model.contingency_pairs=3")
    batch = data()
    logit = _parts(wm, batch).detach().requires_grad_(True)
    losses, _, metrics = wm.contingency.losses(batch.image, batch.action, batch.is_first, logit)
    losses["wm/contingency_mask"].backward()
    reached = logit.grad[:, 1:].flatten(2).abs().sum(-1) > 0  # [B, T-1]: the frames it saw
    assert 1 <= int(reached.sum()) <= 3 < reached.numel()
    assert logit.grad[:, :1].abs().sum() == 0  # frame 0 is read only as the previous frame
    assert torch.isfinite(losses["wm/contingency"])


# ----------------------------------------------------- the noisy-OR label and the consistency
def _disc(centre_x, size=SIZE, radius=3):
    """A hard disc mask ``[size, size]`` bool centred at (centre_x, size / 2)."""
    y, x = torch.meshgrid(torch.arange(size), torch.arange(size), indexing="ij")
    return (x - centre_x) ** 2 + (y - size / 2) ** 2 <= radius ** 2


def _hard_logits(mask):
    """Mask logits ``[1, 1, 3, H, W]`` that saturate to ``mask`` (±20)."""
    return (mask.float() * 40 - 20)[None, None, None].expand(1, 1, 3, *mask.shape)


def test_the_noisy_or_label_of_a_moving_disc_is_the_union_of_its_two_discs():
    """A disc moves 4 px: every changed pixel is labelled 1. The true masks of frames t - 1
    and t satisfy the noisy-OR label on both crescents (the union of the two discs is 1 on
    every changed pixel), while the first version's BCE(m_t, y) charges the true mask of t for
    the trailing crescent, which is background at t."""
    before, now = _disc(6), _disc(10)
    changed = (before ^ now)[None, None]
    trailing = int((before & ~now).sum())
    target, inside = torch.ones(1, 1, SIZE, SIZE), torch.ones(1, 1)
    logit, previous = _hard_logits(now), _hard_logits(before)
    union = 1 - torch.exp(-(torch.nn.functional.softplus(logit)
                            + torch.nn.functional.softplus(previous)))
    assert torch.equal(union[0, 0, 0] > 0.5, before | now)
    assert float(noisy_or_loss(logit, previous, target, changed, inside)) < 1e-6
    assert trailing > 0
    current = float(mask_loss(logit, target, changed, inside))
    assert current == pytest.approx(trailing * 3 * 20, rel=1e-3)  # 20 nats per channel
    # a changed pixel labelled 0 (the look-alike) pushes both frames' masks off it
    logit = torch.zeros(1, 1, 3, SIZE, SIZE, requires_grad=True)
    previous = torch.zeros(1, 1, 3, SIZE, SIZE, requires_grad=True)
    noisy_or_loss(logit, previous, torch.zeros_like(target), changed, inside).backward()
    for grad in (logit.grad, previous.grad):
        assert (grad[0, 0][:, changed[0, 0]] > 0).all()
        assert grad[0, 0][:, ~changed[0, 0]].abs().sum() == 0
    # and at zero logits it is the BCE of u = ¾ against y, summed over channels and pixels
    zero = torch.zeros(1, 1, 3, SIZE, SIZE)
    expected = int(changed.sum()) * 3 * -math.log(0.75)
    torch.testing.assert_close(noisy_or_loss(zero, zero, target, changed, inside),
                               torch.tensor(expected))


def test_consistency_pulls_the_mask_logits_together_on_unchanged_pixels_only():
    previous = torch.zeros(2, 1, 3, SIZE, SIZE)
    logit = torch.zeros(2, 1, 3, SIZE, SIZE, requires_grad=True)
    changed = torch.zeros(2, 1, SIZE, SIZE, dtype=torch.bool)
    changed[:, :, :4] = True  # the first 4 rows changed
    inside = torch.tensor([[1.0], [0.0]])  # the second pair crosses an episode start
    with torch.no_grad():
        logit[:, :, :, :4] = 5.0  # differs only where the frame changed: no cost
    assert float(consistency_loss(logit.detach(), previous, changed, inside)) == 0.0
    with torch.no_grad():
        logit[:, :, 0, 8] = 2.0  # one unchanged row of one channel, 2 apart
    loss = consistency_loss(logit, previous, changed, inside)
    torch.testing.assert_close(loss, torch.tensor(0.5 * 4.0 * SIZE))
    loss.backward()
    assert logit.grad[0, 0, 0, 8].abs().min() > 0
    assert logit.grad[0, 0, :, :4].abs().sum() == 0 and logit.grad[1].abs().sum() == 0


def test_the_second_version_options_reach_the_mask_path_only():
    wm = model(*CONTINGENCY, "world_model.contingency_label=noisy_or",
               "world_model.contingency_consistency_scale=0.5")
    batch = data()
    losses, scales, _ = wm.contingency.losses(batch.image, batch.action, batch.is_first,
                                              _parts(wm, batch))
    assert scales["wm/contingency_consistency"] == 0.5
    total = losses["wm/contingency_mask"] + losses["wm/contingency_consistency"]
    total.backward()
    assert wm.mixer.conv.weight.grad.abs().sum() > 0
    for branch in (wm.endo, wm.exo):
        bias = branch.decoder.net[-1].bias.grad
        assert bias[3:].abs().sum() > 0 and bias[:3].abs().sum() == 0
    assert not _touched(wm.contingency.head)
    output = model("world_model.contingency_scale=1",
                   "world_model.contingency_consistency_scale=1").loss(data(), use_reward=False)
    assert output.scales["wm/contingency_consistency"] == 1.0  # without the mask term too
    assert "wm/contingency_consistency" not in model(*CONTINGENCY).loss(
        data(), use_reward=False).losses  # off by default
    with pytest.raises(SeexError, match="contingency_label"):
        load_agent_config("debug", "seex", "toy", ["world_model.contingency_label=both"])
    with pytest.raises(SeexError, match="contingency_scale"):
        load_agent_config("debug", "seex", "toy",
                          ["world_model.contingency_consistency_scale=1"])
    with pytest.raises(SeexError, match="contingency_label"):
        Contingency(ACTIONS, 8, 1.0, 1.0, 0.5, 0.05, "expected", label="both")


def _head_and_rest(agent):
    head = {n: p.detach().clone() for n, p in agent.world_model.contingency.head.named_parameters()}
    rest = {n: p.detach().clone() for n, p in agent.named_parameters()
            if "contingency" not in n}
    return head, rest


def test_the_prewarm_trains_g_alone_before_the_first_update_only():
    options = [*CONTINGENCY[:2], "world_model.contingency_prewarm=3"]
    agent = make_agent(load_agent_config("debug", "seex", "toy", options), ACTIONS)
    drawn = []

    def sample():
        drawn.append(1)
        return fake_batch(2, 8, len(drawn))

    head, rest = _head_and_rest(agent)
    metrics = agent.prewarm(sample)
    assert len(drawn) == 3 and set(metrics) == {"wm/contingency_prewarm",
                                                "wm/contingency_prewarm_information"}
    assert all(math.isfinite(v) for v in metrics.values())
    after, rest_after = _head_and_rest(agent)
    assert all(not torch.equal(head[n], after[n]) for n in head)  # every weight of g moved
    assert all(torch.equal(rest[n], rest_after[n]) for n in rest)  # nothing else did
    agent.update(fake_batch(2, 8, 9), reward="intrinsic")
    assert agent.prewarm(sample) == {} and len(drawn) == 3  # once updated: never again
    off = make_agent(load_agent_config("debug", "seex", "toy", CONTINGENCY[:2]), ACTIONS)
    assert off.prewarm(sample) == {} and len(drawn) == 3
    with pytest.raises(SeexError, match="contingency_scale"):
        load_agent_config("debug", "seex", "toy", ["world_model.contingency_prewarm=5"])


def test_fitting_the_world_model_alone_prewarms_g_first():
    options = [*CONTINGENCY[:2], "world_model.contingency_prewarm=2"]
    agent = make_agent(load_agent_config("debug", "seex", "toy", options), ACTIONS)

    class Data:
        drawn = 0

        def sample(self, batch, length):
            self.drawn += 1
            return fake_batch(2, 8, self.drawn)

    data = Data()
    fit_world_model(agent, data, updates=1)
    assert data.drawn == 2 + 1 and int(agent.updates) == 1


# ------------------------------------------------------------------------ the mixture head
def _mixture_outputs(generator, shape=(2, 3), pixels=(3, 4)):
    """Hand-made mixture outputs ``(μ, ln σ, w)`` and actions for ``shape`` pairs of
    ``pixels`` frames."""
    mean = torch.randn(*shape, ACTIONS, *pixels, generator=generator)
    log_std = torch.rand(*shape, ACTIONS, *pixels, generator=generator) * 2 - 1.5
    logit = torch.randn(*shape, *pixels, generator=generator) * 2
    action = torch.rand(*shape, ACTIONS, generator=generator) * 2 - 1
    return mean, log_std, logit, action


def test_mixture_nll_and_responsibilities_match_a_loop_over_pixels():
    """-ln Σ_p α_p Π_d N(a_d; μ_pd, σ_pd), nats per transition averaged over the pairs inside
    episodes, against a plain loop; c = ln(H W r_p) with r the posterior responsibilities,
    which sum to 1 per transition; the expected score is ln(H W α_p)."""
    generator = torch.Generator().manual_seed(0)
    mean, log_std, logit, action = _mixture_outputs(generator)
    inside = torch.tensor([[1.0, 0.0, 1.0], [1.0, 1.0, 1.0]])  # one pair crosses a start
    batch, length, _, height, width = mean.shape
    nlls, responsibilities = [], torch.zeros(batch, length, height, width, dtype=torch.float64)
    for b in range(batch):
        for t in range(length):
            weights = [math.exp(float(logit[b, t, i, j])) for i in range(height)
                       for j in range(width)]
            components = []
            for i in range(height):
                for j in range(width):
                    density = weights[i * width + j] / sum(weights)
                    for d in range(ACTIONS):
                        sd = math.exp(float(log_std[b, t, d, i, j]))
                        z = (float(action[b, t, d]) - float(mean[b, t, d, i, j])) / sd
                        density *= math.exp(-0.5 * z * z) / (sd * math.sqrt(2 * math.pi))
                    components.append(density)
            if inside[b, t]:
                nlls.append(-math.log(sum(components)))
            responsibilities[b, t] = torch.tensor(components).view(height, width) / sum(
                components)
    found = mixture_nll(mean, log_std, logit, action, inside)
    assert float(found) == pytest.approx(sum(nlls) / len(nlls), rel=1e-5)
    c = mixture_score(mean, log_std, logit, action, inside, "pointwise")
    share = torch.exp(c.double()) / (height * width)
    torch.testing.assert_close(share.sum((-2, -1)),  # fp32: to ~1e-7
                               torch.ones(batch, length, dtype=torch.float64), atol=1e-6,
                               rtol=0)
    torch.testing.assert_close(share, responsibilities, rtol=1e-4, atol=1e-7)
    alpha = torch.softmax(logit.flatten(-2), -1).view_as(logit)
    torch.testing.assert_close(mixture_score(mean, log_std, logit, action, inside, "expected"),
                               torch.log(height * width * alpha))
    with pytest.raises(SeexError, match="contingency_score"):
        mixture_score(mean, log_std, logit, action, inside, "mean")


def test_the_responsibility_tells_the_agent_from_an_identical_disc_and_attention_cannot():
    """Two identical discs, one moved by the action, one by its own random step: a head that
    reads only the local view predicts at each disc the action its own motion implies, with
    the same attention on both. The responsibility labels the agent's changed pixels and not
    the look-alike's; the attention alone scores both alike."""
    generator = torch.Generator().manual_seed(0)
    count = 64
    action, own = (torch.rand(2, count, ACTIONS, generator=generator) * 2 - 1).unbind(0)
    agent, lookalike = _disc(4, radius=2), _disc(12, radius=2)  # [16, 16] each
    inside = torch.ones(count, 1)
    taken = action[:, None]
    average, variance = action_spread(taken, inside)
    mean = average[None, None, :, None, None].expand(count, 1, ACTIONS, SIZE, SIZE).clone()
    log_std = (0.5 * torch.log(variance))[None, None, :, None, None].expand_as(mean).clone()
    mean[..., agent] = action[:, None, :, None]  # what the disc's motion implies
    mean[..., lookalike] = own[:, None, :, None]
    log_std[..., agent | lookalike] = math.log(0.05)
    logit = torch.zeros(count, 1, SIZE, SIZE)
    logit[..., agent | lookalike] = 3.0  # the same view, the same attention
    term = Contingency(ACTIONS, 8, 1.0, 1.0, 0.5, 0.05, "pointwise", head="mixture")
    outputs = (mean, log_std, logit)
    pointwise = term.score(outputs, taken, inside)
    expected = term.score(outputs, taken, inside, "expected")
    y = term.label(pointwise, variance)
    assert float(y[..., agent].mean()) > 0.95 and float(y[..., lookalike].mean()) < 0.05
    assert float(pointwise[..., agent].mean()) > 2 > -2 > float(pointwise[..., lookalike].mean())
    torch.testing.assert_close(expected[..., agent], expected[..., lookalike])
    assert float(expected[..., agent].mean()) > 0.5  # above τ_c on both: no help


class _MarginalMixture(nn.Module):
    """A stand-in mixture g: every pixel predicts the batch marginal of ``taken`` with uniform
    attention."""

    def __init__(self, taken, inside):
        super().__init__()
        self.average, variance = action_spread(taken, inside)
        self.log_std = 0.5 * torch.log(variance)

    def forward(self, image, previous):
        shape = (*image.shape[:-3], ACTIONS, *image.shape[-2:])
        return (self.average[:, None, None].expand(shape),
                self.log_std[:, None, None].expand(shape), torch.zeros(shape[:-3] + shape[-2:]))


def test_mixture_information_is_per_transition_and_zero_for_the_marginal():
    """Uniform attention and every pixel at the batch marginal: -ln p(a) is the marginal's NLL
    per transition, whatever the number of pixels, so the information (and the gate) is 0."""
    generator = torch.Generator().manual_seed(0)
    image, action, is_first = _pairs(48, generator)
    now, before, taken, inside = transitions(image, action, is_first)
    term = Contingency(ACTIONS, 8, 1.0, 1.0, 0.5, 0.01, "pointwise", gate_nats=0.1,
                       head="mixture")
    term.head = _MarginalMixture(taken, inside)
    nll, information, c, y, changed = term.pair_target(now, before, taken, inside)
    assert float(information) == pytest.approx(0.0, abs=1e-5)
    torch.testing.assert_close(nll, marginal_nll(action_spread(taken, inside)[1]))
    torch.testing.assert_close(c, torch.zeros_like(c), atol=1e-5, rtol=0)  # r = α = 1/(HW)
    assert float(y.sum()) == 0.0 and bool(changed.any())
    _, scales, metrics = term.losses(image, action, is_first, torch.zeros(48, 2, 3, SIZE, SIZE))
    assert scales["wm/contingency_mask"] == 0.0 == float(metrics["wm/contingency_gate"])


def test_the_mixture_head_learns_to_beat_the_marginal_by_nats_per_transition():
    """Trained alone on the two ramps (the left one follows the action), its information per
    transition opens the gate, and the responsibility concentrates on the left half."""
    torch.manual_seed(0)
    generator = torch.Generator().manual_seed(0)
    term = Contingency(ACTIONS, 16, 1.0, 1.0, 0.5, 0.01, "pointwise", gate_nats=0.5,
                       head="mixture")
    optimiser = torch.optim.Adam(term.parameters(), 3e-3)
    for _ in range(100):
        image, action, is_first = _pairs(8, generator)
        loss = term.losses(image, action, is_first, None)[0]["wm/contingency"]
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    image, action, is_first = _pairs(64, generator)
    _, scales, metrics = term.losses(image, action, is_first, torch.zeros(64, 2, 3, SIZE, SIZE))
    assert float(metrics["wm/contingency_information"]) > 0.5, metrics
    assert scales["wm/contingency_mask"] == 1.0
    with torch.no_grad():
        _, _, c, _, _ = term.pair_target(*transitions(image, action, is_first))
    share = torch.exp(c) / (SIZE * SIZE)
    assert float(share[..., _LEFT].sum(-1).mean()) > 0.9


def test_zero_action_control_gives_a_zero_target_with_the_mixture_head():
    wm = model(*CONTINGENCY, MIXTURE, "world_model.zero_actions=true")
    batch = data()
    torch.manual_seed(1)
    output = wm.loss(batch, use_reward=False)
    assert float(output.metrics["wm/contingency_target"]) == 0.0  # even at τ_c = -100
    assert float(output.metrics["wm/contingency_changed"]) > 0
    now, before, taken, inside = transitions(batch.image, torch.zeros_like(batch.action),
                                             batch.is_first)
    outputs = wm.contingency.head(now, before)
    for kind in ("expected", "pointwise"):
        assert wm.contingency.score(outputs, taken, inside, kind).abs().max() == 0.0


def test_the_mixture_head_option_and_its_agent():
    wm = model(*CONTINGENCY, MIXTURE)
    last = wm.contingency.head.net[-1]
    assert wm.contingency.head_kind == "mixture" and last.out_channels == 2 * ACTIONS + 1
    assert last.weight[-1].abs().sum() == 0 and last.bias[-1] == 0  # α starts uniform
    assert model(*CONTINGENCY).contingency.head.net[-1].out_channels == 2 * ACTIONS
    preset = load_agent_config("debug", "seex", "toy", [MIXTURE], ablation="contingency")
    assert preset.world_model.contingency_head == "mixture"
    with pytest.raises(SeexError, match="contingency_head"):
        load_agent_config("debug", "seex", "toy", ["world_model.contingency_head=global"])
    with pytest.raises(SeexError, match="contingency_head"):
        Contingency(ACTIONS, 8, 1.0, 1.0, 0.5, 0.05, "expected", head="global")
    agent = make_agent(load_agent_config("debug", "seex", "toy", [*CONTINGENCY, MIXTURE]),
                       ACTIONS)
    metrics = agent.update(fake_batch(2, 8, 0), reward="intrinsic")
    assert all(math.isfinite(v) for v in metrics.values())
    assert "wm/contingency_mask" in metrics and metrics["wm/contingency_gate"] == 1.0


class _AttentionHead(_SpreadHead):
    """A stand-in mixture g: every pixel at the pooled spread, attention logit ln 9 on columns
    0-31 and 0 on the rest."""

    def forward(self, image, previous):
        mean, log_std = super().forward(image, previous)
        logit = torch.zeros(*image.shape[:-3], *image.shape[-2:])
        logit[..., :32] = math.log(9.0)
        return mean, log_std, logit


def test_contingency_scores_of_the_mixture_head_are_its_shares():
    """Every component alike: r = α, α = 9 / (5 H W) on columns 0-31 (c = ln 1.8 > τ_c) and
    1 / (5 H W) on the rest (ln 0.2); the changed pixels are rows 0-7."""
    episodes = _episodes()
    scores = _scores(episodes, _AttentionHead(episodes), MIXTURE,
                     "world_model.contingency_score=pointwise")
    on, off, rest = math.log(1.8), math.log(0.2), 16 / 40
    expected = {"agent": on, "lookalike": off, "rest": rest * on + (1 - rest) * off}
    for kind in ("expected", "pointwise"):
        for region, value in expected.items():
            key = f"contingency_{kind}_{region}"
            assert scores[key] == pytest.approx(value, abs=1e-5), key
    targets = {"agent": 1.0, "lookalike": 0.0, "rest": rest}
    for region, value in targets.items():
        assert scores[f"contingency_target_{region}"] == pytest.approx(value, abs=1e-5)

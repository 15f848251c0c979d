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


def _touched(module):
    return any(p.grad is not None and p.grad.abs().sum() > 0 for p in module.parameters())


def _parts(wm, batch):
    observed = wm.observe(batch)
    endo, endo_logits = wm.endo.decode(observed["endo"].post.feat())
    exo, exo_logits = wm.exo.decode(observed["exo"].post.feat())
    return wm.mixer.logit(endo_logits, exo_logits)  # frames 0 … T - 1


def test_head_nll_trains_only_the_head():
    wm = model(*CONTINGENCY)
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


def test_g_learns_from_its_own_nll_alone():
    """Through the whole world-model loss g gets exactly the gradient of ``wm/contingency``:
    neither the mask term (its label) nor any other term reaches g."""
    wm = model(*CONTINGENCY)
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

"""The multi-step inverse term on the endo embedding (seex/world_model/inverse_steps.py)."""

import pytest
import torch

from seex.agent import load_agent_config, make_agent
from seex.errors import SeexError
from seex.world_model.config import WorldModelConfig
from seex.world_model.inverse_steps import InverseSteps, step_windows
from tests.test_exclusive import data, model
from tests.test_world_model import ACTIONS, fake_batch

torch.set_num_threads(1)
ON = "world_model.inverse_steps_scale=2"
KEY = "wm/inverse_steps"


def _touched(module):
    return any(p.grad is not None and p.grad.abs().sum() > 0 for p in module.parameters())


def _by_hand(wm, batch, zero=False):
    """``wm/inverse_steps`` as a loop over the windows ``(b, t, k)`` that lie inside one
    episode, from the head's own outputs (``zero``: the target is 0)."""
    embed = wm.endo.encoder(batch.image)
    steps = wm.inverse_steps.steps
    errors = []
    for b in range(batch.shape[0]):
        for k in range(1, steps + 1):
            for t in range(batch.shape[1] - k):
                if batch.is_first[b, t + 1:t + k + 1].any():
                    continue
                code = torch.zeros(steps)
                code[k - 1] = 1.0
                predicted = wm.inverse_steps.head(torch.cat([embed[b, t + k] - embed[b, t], code]))
                target = torch.zeros(ACTIONS) if zero else batch.action[b, t + 1]
                errors.append(0.5 * (predicted - target).square().sum())
    return torch.stack(errors).mean(), len(errors)


# ------------------------------------------------------------------------------- off by default
def test_the_term_is_off_by_default():
    assert (WorldModelConfig().inverse_steps_scale, WorldModelConfig().inverse_steps) == (0.0, 3)
    wm = model()
    assert not hasattr(wm, "inverse_steps")
    output = wm.loss(data(), use_reward=False)
    assert not [key for key in (*output.losses, *output.metrics) if "inverse_steps" in key]


def test_the_term_is_a_scaled_loss_with_its_r2():
    output = model(ON).loss(data(), use_reward=False)
    assert output.scales[KEY] == 2.0 and torch.isfinite(output.losses[KEY])
    assert float(output.metrics[f"{KEY}_r2"]) <= 1.0
    assert f"{KEY}_r2" in model(ON, "world_model.exo_adversary_scale=1").loss(
        data(), use_reward=False).metrics  # beside the adversary's terms


# ---------------------------------------------------------------------------- gradients
def test_the_gradient_reaches_the_endo_encoder_and_the_head_only():
    wm = model(ON)
    output = wm.loss(data(), use_reward=False)
    wm.zero_grad()
    output.losses[KEY].backward()
    assert _touched(wm.endo.encoder) and _touched(wm.inverse_steps)
    for part in (wm.exo, wm.endo.rssm, wm.endo.decoder, wm.mixer, wm.reward):
        assert not _touched(part)


# -------------------------------------------------------------------------------- windows
def test_windows_that_cross_an_episode_start_are_left_out():
    wm = model(ON)
    batch = data(length=8)
    batch.is_first[1, 4] = True  # an episode starts inside row 1
    expected, count = _by_hand(wm, batch)
    # row 0: 7 + 6 + 5 windows; row 1 loses those with t < 4 <= t + k: 1 + 2 + 3
    assert count == 18 + 12
    loss, _ = wm.inverse_steps.losses(wm.endo.encoder(batch.image), batch.action, batch.is_first)
    torch.testing.assert_close(loss, expected)
    other = data(length=8)
    other.is_first[1, 4] = True
    other.action[1, 4] += 5.0  # the action into an episode start is in no valid window
    assert torch.equal(wm.inverse_steps.losses(wm.endo.encoder(other.image), other.action,
                                               other.is_first)[0], loss)
    other.action[1, 5] += 5.0  # a_4 of the new episode is
    assert not torch.equal(wm.inverse_steps.losses(wm.endo.encoder(other.image), other.action,
                                                   other.is_first)[0], loss)


def test_step_windows_pair_the_embedding_change_with_k_and_the_action_at_its_start():
    embed = torch.arange(4.0)[None, :, None]  # e_t = t
    action = torch.arange(4.0)[None, :, None] * 10  # action[:, t] = a_{t-1} = 10 t
    is_first = torch.tensor([[True, False, True, False]])
    inputs, targets, valid = step_windows(embed, action, is_first, 2)
    # k = 1: t = 0, 1, 2; k = 2: t = 0, 1
    assert inputs[0].tolist() == [[1, 1, 0], [1, 1, 0], [1, 1, 0], [2, 0, 1], [2, 0, 1]]
    assert targets[0, :, 0].tolist() == [10, 20, 30, 10, 20]
    assert valid[0].tolist() == [True, False, True, False, False]
    with pytest.raises(ValueError, match="wm/inverse_steps needs sequences longer"):
        step_windows(embed, action, is_first, 4)


# ---------------------------------------------------------------------------- zero actions
def test_under_zero_actions_the_target_is_zero():
    wm = model(ON, "world_model.zero_actions=true")
    first, second = data(seed=0), data(seed=0)
    second.action.uniform_(-1, 1)  # other actions, the same images
    losses = [wm.loss(batch, use_reward=False) for batch in (first, second)]
    torch.testing.assert_close(losses[0].losses[KEY], losses[1].losses[KEY])
    torch.testing.assert_close(losses[0].losses[KEY], _by_hand(wm, first, zero=True)[0])
    assert float(losses[0].metrics[f"{KEY}_r2"]) == 0.0  # nothing to explain


# ---------------------------------------------------------------------------- settings
@pytest.mark.parametrize(("overrides", "named"), [
    (["world_model.inverse_steps=0"], "world_model.inverse_steps must be >= 1"),
    ([ON, "world_model.inverse_steps=-1"], "world_model.inverse_steps must be >= 1"),
    (["world_model.inverse_steps_scale=-1"], "world_model.inverse_steps_scale must be >= 0"),
    ([ON, "world_model.inverse_steps=8"], r"inverse_steps \(8\).*batch_length \(8\)"),
])
def test_bad_settings_are_refused(overrides, named):
    with pytest.raises(SeexError, match=named):
        load_agent_config("debug", "seex", "toy", overrides)


def test_k_is_checked_against_the_batch_only_when_the_term_is_on():
    assert load_agent_config("debug", "seex", "toy",
                             ["world_model.inverse_steps=8"]).world_model.inverse_steps == 8


@pytest.mark.parametrize("agent", ["dreamer", "plan2explore"])
def test_the_one_branch_agents_refuse_the_term(agent):
    with pytest.raises(SeexError, match="inverse_steps_scale.*separated world model.*agent=seex"):
        load_agent_config("debug", agent, "toy", [ON])


def test_an_agent_with_the_term_updates_and_reports_it():
    agent = make_agent(load_agent_config("debug", "seex", "toy", [ON]), ACTIONS)
    metrics = agent.update(fake_batch(2, 8, 0), reward="intrinsic")
    assert all(torch.isfinite(torch.tensor(v)) for v in metrics.values())
    assert {KEY, f"{KEY}_r2"} <= set(metrics)


# ---------------------------------------------------------------------------- learning
def test_the_head_learns_the_action_from_the_embedding_change():
    """Embeddings that integrate the actions, ``e_{t+1} = e_t + W a_t``: ``e_{t+k} - e_t`` gives
    ``a_t`` exactly for ``k = 1`` and only its share of the sum ``a_t + … + a_{t+k-1}`` for
    larger ``k``. An untrained head: about ``½ Σ Var a = 1/3`` or more; the best linear one
    about 0.12 here (``r2`` about 0.65; 300 steps reach 0.11-0.12 on seeds 0-2)."""
    torch.manual_seed(0)
    size, length, width = 32, 8, 6
    action = torch.rand(size, length, ACTIONS) * 2 - 1  # action[:, t] = a_{t-1}
    mixing = torch.randn(ACTIONS, width)
    embed = torch.randn(size, 1, width) + torch.cumsum(action @ mixing, 1)
    is_first = torch.zeros(size, length, dtype=torch.bool)
    is_first[:, 0] = True
    head = InverseSteps(width, ACTIONS, 3, 2, 64)
    optimiser = torch.optim.Adam(head.parameters(), lr=3e-3)
    start = float(head.losses(embed, action, is_first)[0].detach())
    for _ in range(300):
        loss, r2 = head.losses(embed, action, is_first)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    assert start > 0.25
    assert float(loss.detach()) < min(0.5 * start, 0.16) and float(r2) > 0.5

"""λ-returns (golden), what the actor and critic read, and that behaviour leaves the WM alone."""

import math

import pytest
import torch

from seex.agent import load_agent_config, make_agent
from seex.behavior import StreamNorm, discount_weights, lambda_returns, state_rewards
from seex.nets.optim import frozen as model_frozen
from seex.world_model import prepare_batch
from tests.test_world_model import ACTIONS, fake_batch

torch.set_num_threads(1)


def test_lambda_returns_golden():
    reward = torch.tensor([[1.0, 2.0]])
    value = torch.tensor([[0.5, 1.0, 3.0]])
    returns = lambda_returns(reward, value, discount=0.9, lam=0.5)
    # R_1 = 2 + 0.9 (0.5·3 + 0.5·3) = 4.7 ; R_0 = 1 + 0.9 (0.5·1 + 0.5·4.7) = 3.565
    torch.testing.assert_close(returns, torch.tensor([[3.565, 4.7]]))


def test_lambda_returns_limits_are_td0_and_monte_carlo():
    reward, value = torch.rand(3, 4), torch.rand(3, 5)
    td0 = lambda_returns(reward, value, 0.99, 0.0)
    torch.testing.assert_close(td0, reward + 0.99 * value[:, 1:])
    monte_carlo = lambda_returns(reward, value, 0.99, 1.0)
    expected = sum(0.99**k * reward[:, k] for k in range(4)) + 0.99**4 * value[:, -1]
    torch.testing.assert_close(monte_carlo[:, 0], expected)


def test_lambda_returns_rejects_misshaped_values():
    with pytest.raises(ValueError, match=r"expected shape \(3, 5\), got \(3, 4\)"):
        lambda_returns(torch.rand(3, 4), torch.rand(3, 4), 0.99, 0.95)


def test_discount_weights_and_stream_norm_golden():
    torch.testing.assert_close(discount_weights(3, 0.5, "cpu"), torch.tensor([1.0, 0.5, 0.25]))
    norm = StreamNorm(momentum=0.95)
    out = norm(torch.tensor([2.0, -2.0]))
    torch.testing.assert_close(norm.magnitude, torch.tensor(1.05))  # 0.95·1 + 0.05·2
    torch.testing.assert_close(out, torch.tensor([2.0, -2.0]) / 1.05)


def agent(name="seex", *overrides):
    torch.manual_seed(0)
    return make_agent(load_agent_config("debug", name, "toy", overrides), ACTIONS)


def starts(model, batch, both=False):
    output = model.world_model.loss(model.prepare(batch), use_reward=False)
    names = ("endo", "exo") if both else ("endo",)
    return {n: output.observed[n].post.detach().flatten() for n in names}, output


def test_actor_and_critic_read_only_the_endogenous_state():
    model = agent()
    size = model.world_model.endo.feat_size
    assert model.behavior.actor.net.inputs == size and model.behavior.critic.inputs == size
    both = agent("seex", "policy_input=both")
    total = size + both.world_model.exo.feat_size
    assert both.behavior.actor.net.inputs == total and both.behavior.critic.inputs == total


def test_exo_start_does_not_change_the_endo_only_imagination():
    model = agent()
    start, _ = starts(model, fake_batch())
    policy = model.behavior.actor
    torch.manual_seed(5)
    first = model.world_model.imagine(start, 3, lambda f: policy(f).mode())
    noisy = dict(start, exo=start["endo"].map(torch.randn_like))
    torch.manual_seed(5)
    second = model.world_model.imagine(noisy, 3, lambda f: policy(f).mode())
    torch.testing.assert_close(first.policy_feat(), second.policy_feat())
    assert first.exo is None


def test_both_branch_imagination_feeds_the_action_free_exo_prior():
    model = agent("seex", "policy_input=both")
    start, _ = starts(model, fake_batch(), both=True)
    imagined = model.world_model.imagine(start, 3, lambda f: model.behavior.actor(f).mode(),
                                         both=True)
    n = start["endo"].deter.shape[0]
    assert imagined.exo.deter.shape == (n, 4, model.world_model.exo.rssm.deter)
    assert imagined.policy_feat().shape == (n, 4, model.behavior.actor.net.inputs)


@pytest.mark.parametrize("reward", ["intrinsic", "extrinsic"])
def test_behaviour_training_leaves_world_model_parameters_unchanged(reward):
    model = agent()
    _, output = starts(model, fake_batch())
    before = {k: v.clone() for k, v in model.world_model.state_dict().items()}
    intrinsic = {k: v.clone() for k, v in model.intrinsic.heads.state_dict().items()}
    actor = [p.clone() for p in model.behavior.actor.parameters()]
    model.train_behavior(output, reward)
    for key, value in model.world_model.state_dict().items():
        torch.testing.assert_close(value, before[key], msg=f"{key} changed")
    assert all(p.grad is None for p in model.world_model.parameters())
    for key, value in model.intrinsic.heads.state_dict().items():
        torch.testing.assert_close(value, intrinsic[key])
    assert any(not torch.equal(a, b) for a, b in zip(actor, model.behavior.actor.parameters(),
                                                             strict=True))


def test_actor_gradient_flows_through_the_dynamics():
    model = agent()
    start, _ = starts(model, fake_batch())
    actor = model.behavior.actor
    # a reward that depends only on the imagined states: the actor can only influence it
    # through the actions fed to the (frozen) dynamics
    imagined = model.world_model.imagine(start, 3, lambda f: actor(f).rsample()[0])
    imagined.endo.deter[:, 1:].sum().backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in actor.parameters())


def test_critic_target_is_copied_after_every_target_every_th_update():
    model = agent("seex", "behavior.target_every=2")
    behavior = model.behavior
    batch = fake_batch()
    copies = []
    for _ in range(4):
        _, output = starts(model, batch)
        model.train_behavior(output, "intrinsic")
        copies.append(all(torch.equal(t, c) for t, c in zip(
            behavior.critic_target.parameters(), behavior.critic.parameters(), strict=True)))
    assert copies == [True, False, True, False]


def test_state_rewards_start_with_the_start_reward_and_leave_out_the_last_transition():
    reward = torch.tensor([[1.0, 2.0, 3.0]])
    torch.testing.assert_close(state_rewards(reward, torch.tensor([7.0])),
                               torch.tensor([[7.0, 1.0, 2.0]]))


def test_each_action_is_scored_by_the_return_of_the_state_it_leads_to():
    from seex.behavior.actor_critic import Rollout

    model = agent("seex", "behavior.horizon=3", "behavior.actor_entropy=0.5",
                  "behavior.discount=0.5")
    feat = torch.zeros(1, 4, model.world_model.endo.feat_size)
    returns, entropy = torch.tensor([[10.0, 20.0, 40.0]]), torch.tensor([[1.0, 2.0, 3.0]])
    rollout = Rollout(None, feat, torch.zeros(1, 3), torch.zeros(1), entropy, returns)
    # states 0 and 1: (R_1 + ½ H_0) and ½ (R_2 + ½ H_1); state 2's action leads to s_H only
    expected = -((20.0 + 0.5) + 0.5 * (40.0 + 1.0)) / 2
    torch.testing.assert_close(model.behavior.actor_loss(rollout), torch.tensor(expected))


def test_extrinsic_returns_count_the_start_state_s_reward_intrinsic_ones_zero():
    model = agent()
    start, _ = starts(model, fake_batch())
    for reward, first in (("extrinsic", model.world_model.start_reward), ("intrinsic", None)):
        label, frozen, start_reward = model.behavior_reward(reward)
        assert start_reward == first
        with model_frozen(model.world_model, *frozen):
            torch.manual_seed(3)
            rollout = model.behavior.rollout(model.world_model, start, label,
                                             start_reward=start_reward)
        value = model.behavior.critic_target(rollout.feat).squeeze(-1)
        expected = rollout.start_reward + 0.99 * (0.05 * value[:, 1] + 0.95 * rollout.returns[:, 1])
        torch.testing.assert_close(rollout.returns[:, 0], expected)
        if first is None:
            assert (rollout.start_reward == 0).all()
        else:
            torch.testing.assert_close(rollout.start_reward,
                                       first(rollout.imagined).detach(), rtol=1e-5, atol=1e-6)


def test_extrinsic_behaviour_reads_the_reward_head_and_intrinsic_the_ensemble():
    model = agent()
    start, _ = starts(model, fake_batch())
    imagined = model.world_model.imagine(start, 3, lambda f: model.behavior.actor(f).mode())
    extrinsic = model.world_model.imagined_reward(imagined)
    intrinsic = model.intrinsic.reward(imagined)
    assert extrinsic.shape == intrinsic.shape == imagined.action.shape[:2]
    assert (intrinsic >= 0).all()


def test_prepared_batch_is_unchanged_by_behaviour():
    data = prepare_batch(fake_batch(), ACTIONS, torch.device("cpu"))
    image = data.image.clone()
    model = agent()
    output = model.world_model.loss(data, use_reward=False)
    model.train_behavior(output, "intrinsic")
    torch.testing.assert_close(data.image, image)



def test_policy_metrics_average_the_imagined_steps_distributions():
    from seex.behavior.actor_critic import policy_metrics
    from seex.nets.distributions import TruncNormal, action_entropy, saturated_share

    steps = [TruncNormal(torch.tensor([[0.5, -1.0]]), torch.tensor([[0.2, 0.4]])),
             TruncNormal(torch.tensor([[0.0, 0.25]]), torch.tensor([[0.6, 0.8]]))]
    metrics = policy_metrics(steps)
    assert metrics["actor/mean_abs"].item() == pytest.approx((0.5 + 1.0 + 0.0 + 0.25) / 4)
    assert metrics["actor/std"].item() == pytest.approx(0.5)
    for key, measure in (("action_entropy", action_entropy),
                         ("saturated", lambda p: saturated_share(p, 0.99))):
        values = torch.cat([measure(step) for step in steps])
        assert metrics[f"actor/{key}"].item() == pytest.approx(values.mean().item()), key


@pytest.mark.parametrize("dist", ["tanh_normal", "trunc_normal"])
def test_an_update_reports_the_policy_and_the_reward_norm(dist):
    model = agent("seex", f"behavior.actor_dist={dist}")
    metrics = model.update(fake_batch())
    assert metrics["intrinsic/norm_magnitude"] == pytest.approx(
        model.intrinsic.norm.magnitude.item())
    assert metrics["intrinsic/norm_magnitude"] != 1.0  # the batch was folded in
    assert metrics["actor/std"] == pytest.approx(1.1, abs=0.3)  # both start near 1.1
    assert 0.0 < metrics["actor/action_entropy"] < math.log(20)
    assert "intrinsic/norm_magnitude" not in agent("dreamer").update(fake_batch())

def test_trunc_normal_actor_keeps_its_mean_in_the_box_and_its_std_above_the_floor():
    from seex.behavior.actor_critic import Actor
    from seex.errors import SeexError
    from seex.nets.distributions import TruncNormal

    torch.manual_seed(0)
    actor = Actor(8, 3, 1, 16, min_std=0.1, dist="trunc_normal")
    dist = actor(100.0 * torch.randn(64, 8))  # saturating inputs
    assert isinstance(dist, TruncNormal)
    assert (dist.mean.abs() <= 1).all() and (dist.std >= 0.1).all() and (dist.std <= 2.1).all()
    action, log_prob = dist.rsample()
    assert action.shape == (64, 3) and log_prob.shape == (64,)
    assert (-log_prob >= 3 * (0.5 * math.log(2 * math.pi * math.e) + math.log(0.1)) - 1e-5).all()
    with pytest.raises(SeexError, match="actor_dist='beta' is not one of"):
        Actor(8, 3, 1, 16, min_std=0.1, dist="beta")


def test_agent_config_selects_the_actor_distribution():
    config = load_agent_config("debug", "seex", "walker", ["behavior.actor_dist=tanh_normal"])
    agent = make_agent(config, ACTIONS, "cpu")
    assert agent.behavior.actor.dist == "tanh_normal"
    assert load_agent_config("debug", "seex", "walker").behavior.actor_dist == "trunc_normal"


@pytest.mark.parametrize(("method", "entropy"), [
    ("dreamer", 1e-4), ("plan2explore", 0.0), ("seex", 0.0), ("icm", 0.0), ("rnd", 0.0),
    ("lbs", 0.0), ("apt", 0.0), ("diayn", 0.1), ("aps", 0.0)])
def test_every_method_s_actor_is_urlb_pixels_with_its_entropy_weight(method, entropy):
    # configs/dreamer.yaml (actor: trunc_normal, min_std 0.1) and each agent's actor_ent
    behavior = load_agent_config("paper", method, "walker").behavior
    assert (behavior.actor_dist, behavior.actor_min_std) == ("trunc_normal", 0.1)
    assert behavior.actor_entropy == entropy


def test_a_zero_initialised_critic_values_every_state_zero_and_learns():
    model = agent("seex", "behavior.critic_init=zero")
    behavior = model.behavior
    feat = torch.randn(64, behavior.critic.inputs)
    assert torch.equal(behavior.critic(feat), torch.zeros(64, 1))
    assert torch.equal(behavior.critic_target(feat), torch.zeros(64, 1))
    random = agent("seex", "behavior.critic_init=random").behavior.critic(feat)
    assert random.abs().min() > 0  # PyTorch's default initialisation
    assert torch.equal(agent("seex").behavior.critic(feat), torch.zeros(64, 1))  # the default
    _, output = starts(model, fake_batch())
    model.train_behavior(output, "intrinsic")
    assert behavior.critic(feat).abs().max() > 0  # its output layer still learns


def test_an_unknown_critic_initialisation_is_refused():
    from seex.errors import SeexError

    with pytest.raises(SeexError, match="critic_init='ones': give random or zero"):
        agent("seex", "behavior.critic_init=ones")


@pytest.mark.parametrize("init_std", [0.3, 0.5, 1.5])
def test_the_trunc_normal_actor_starts_at_its_init_std(init_std):
    from seex.behavior.actor_critic import Actor

    actor = Actor(8, ACTIONS, 1, 16, 0.1, "trunc_normal", init_std)
    torch.nn.init.zeros_(actor.net.net[-1].weight)
    torch.nn.init.zeros_(actor.net.net[-1].bias)
    std = actor(torch.randn(4, 8)).std.detach()
    torch.testing.assert_close(std, torch.full((4, ACTIONS), init_std))
    default = Actor(8, ACTIONS, 1, 16, 0.1, "trunc_normal")
    torch.nn.init.zeros_(default.net.net[-1].weight)
    torch.nn.init.zeros_(default.net.net[-1].bias)
    torch.testing.assert_close(default(torch.randn(4, 8)).std.detach(),
                               torch.full((4, ACTIONS), 1.1))


@pytest.mark.parametrize("overrides", [["behavior.actor_init_std=2.2"],
                                       ["behavior.actor_init_std=0.05"],
                                       ["behavior.actor_dist=tanh_normal",
                                        "behavior.actor_init_std=0.5"]])
def test_an_impossible_actor_init_std_is_refused(overrides):
    from seex.errors import SeexError

    with pytest.raises(SeexError, match="actor_init_std="):
        agent("seex", *overrides)


@pytest.mark.parametrize("dist", ["trunc_normal", "tanh_normal"])
def test_log_prob_of_an_action_is_its_sample_s_log_density(dist):
    from seex.behavior.actor_critic import Actor

    actor = Actor(8, ACTIONS, 1, 16, 0.1, dist)
    policy = actor(torch.randn(5, 8))
    action, log_prob = policy.rsample()
    if dist == "tanh_normal":  # rsample gives the density of its own sample
        torch.testing.assert_close(policy.log_prob(action), log_prob, rtol=1e-4, atol=1e-4)
    else:  # the reference's: the clipped action read as a Normal sample
        normal = torch.distributions.Normal(policy.mean, policy.std)
        torch.testing.assert_close(policy.log_prob(action), normal.log_prob(action).sum(-1))


def rollout_of(model, horizon: int, actions: torch.Tensor, returns: torch.Tensor):
    """A rollout of ``N`` starts whose returns are given constants (no path through the
    dynamics), the actions ``[N, H, A]`` taken."""
    from seex.behavior.actor_critic import Rollout
    from seex.types import Imagined

    n = actions.shape[0]
    feat = torch.zeros(n, horizon + 1, model.world_model.endo.feat_size)
    imagined = Imagined(endo=None, action=actions)
    return Rollout(imagined, feat, torch.zeros(n, horizon), torch.zeros(n),
                   torch.zeros(n, horizon), returns)


@pytest.mark.parametrize("grad", ["dynamics", "reinforce", "both"])
def test_reinforce_moves_the_mean_towards_the_actions_with_the_larger_advantage(grad):
    model = agent("seex", "behavior.horizon=3", f"behavior.actor_grad={grad}",
                  "behavior.actor_grad_mix=0.5")
    behavior = model.behavior
    # two starts: the one that pushed +1 in the first dimension got the larger return
    actions = torch.zeros(2, 3, ACTIONS)
    actions[0, :, 0], actions[1, :, 0] = 1.0, -1.0
    returns = torch.tensor([[0.0, 5.0, 5.0], [0.0, -5.0, -5.0]])
    loss = behavior.actor_loss(rollout_of(model, 3, actions, returns))
    if grad == "dynamics":  # constant returns: nothing reaches the actor
        assert not loss.requires_grad
        return
    behavior.actor.zero_grad()
    loss.backward()
    out = behavior.actor.net.net[-1]  # the mean of action dimension 0 is output row 0
    # descent raises the first dimension's mean (tanh of row 0's output; the features are 0)
    assert out.bias.grad[0] < 0
    if grad == "both":  # constant returns: 'both' is (1 - mix) of REINFORCE's gradient
        full = agent("seex", "behavior.horizon=3", "behavior.actor_grad=reinforce").behavior
        full.actor.load_state_dict(behavior.actor.state_dict())
        full.critic_target.load_state_dict(behavior.critic_target.state_dict())
        full.actor.zero_grad()
        full.actor_loss(rollout_of(model, 3, actions, returns)).backward()
        torch.testing.assert_close(out.bias.grad, 0.5 * full.actor.net.net[-1].bias.grad)


def test_an_unknown_actor_gradient_or_mix_is_refused():
    from seex.errors import SeexError

    with pytest.raises(SeexError, match="actor_grad='policy': choose one of dynamics, "
                                        "reinforce, both"):
        agent("seex", "behavior.actor_grad=policy")
    with pytest.raises(SeexError, match=r"actor_grad_mix=1.5 is not a weight: give a value "
                                        r"in \[0, 1\]"):
        agent("seex", "behavior.actor_grad_mix=1.5")


def test_return_norm_divides_the_objective_by_the_running_percentile_spread():
    model = agent("seex", "behavior.horizon=3", "behavior.return_norm=true",
                  "behavior.discount=0.5")
    behavior = model.behavior
    returns = torch.linspace(0.0, 100.0, 3 * 101).reshape(101, 3)
    actions = torch.zeros(101, 3, ACTIONS)
    plain = agent("seex", "behavior.horizon=3", "behavior.discount=0.5").behavior
    expected = plain.actor_loss(rollout_of(model, 3, actions, returns))
    # the first update moves each percentile 1 % of the way from 0: the spread stays below 1
    torch.testing.assert_close(behavior.actor_loss(rollout_of(model, 3, actions, returns)),
                               expected)
    low, high = torch.quantile(returns, torch.tensor([0.05, 0.95]))
    torch.testing.assert_close(behavior.return_percentiles, 0.01 * torch.stack([low, high]))
    behavior.return_percentiles.copy_(torch.tensor([10.0, 50.0]))  # as after many updates
    got = behavior.actor_loss(rollout_of(model, 3, actions, returns))
    spread = 0.99 * 40.0 + 0.01 * float(high - low)
    torch.testing.assert_close(got, expected / spread)
    assert "return_percentiles" not in plain.state_dict()  # snapshots without it still load

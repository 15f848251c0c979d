"""Disagreement reward (golden), its action convention, and that it never trains the WM."""

import pytest
import torch

from seex.agent import load_agent_config, make_agent
from seex.intrinsic import INTRINSIC, SEPARATED, Disagreement
from seex.intrinsic.disagreement import BLOCK_ELEMENTS, block_rows, disagreement, is_one_hot
from seex.nets.distributions import sample_one_hot
from seex.nets.optim import frozen
from seex.types import Imagined, State
from tests.test_world_model import ACTIONS, fake_batch

torch.set_num_threads(1)


def agent(name="seex", *overrides):
    torch.manual_seed(0)
    return make_agent(load_agent_config("debug", name, "toy", overrides), ACTIONS)


def test_disagreement_golden():
    predictions = torch.tensor([[[0.0, 2.0]], [[2.0, 2.0]]])  # K = 2 heads, N = 1, E = 2
    # dim 0: values 0 and 2 → sample variance 2; dim 1: no spread → mean 1
    torch.testing.assert_close(disagreement(predictions), torch.tensor([1.0]))


def test_disagreement_of_five_heads_golden():
    predictions = torch.arange(5.0).reshape(5, 1, 1, 1).expand(5, 1, 1, 3)
    torch.testing.assert_close(disagreement(predictions), torch.tensor([[2.5]]))  # var(0..4)
    with pytest.raises(ValueError, match="at least 2 heads"):
        disagreement(predictions[:1])


@pytest.mark.parametrize("block", [BLOCK_ELEMENTS, 5 * 7 * 5, 1])  # one, 5+5+2, 12 blocks
@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
def test_disagreement_value_and_gradient_equal_torch_var(dtype, block):
    torch.manual_seed(0)
    predictions = torch.randn(5, 4, 3, 7).to(dtype).requires_grad_()  # 12 rows of 5 × 7
    weights = torch.randn(4, 3)
    before = predictions.detach().clone()
    reward = disagreement(predictions, block)
    torch.testing.assert_close(predictions.detach(), before, rtol=0, atol=0)  # not in place
    assert reward.dtype == torch.float32 and reward.shape == (4, 3)
    (reward * weights).sum().backward()
    fused_grad, predictions.grad = predictions.grad, None
    reference = predictions.float().var(0).mean(-1)  # unbiased, as URLB-pixels
    (reference * weights).sum().backward()
    torch.testing.assert_close(reward, reference)
    assert fused_grad.dtype == dtype
    torch.testing.assert_close(fused_grad, predictions.grad)


def test_disagreement_blocks_rows_on_a_cpu_and_takes_all_rows_on_a_gpu():
    cpu, gpu = torch.device("cpu"), torch.device("cuda")
    assert block_rows(cpu, 5, 512, 3840, BLOCK_ELEMENTS) == 51  # 131072 // 2560
    assert block_rows(cpu, 5, 512, 3840, 100) == 1  # never fewer than one row
    assert block_rows(gpu, 5, 512, 3840, BLOCK_ELEMENTS) == 3840
    assert block_rows(gpu, 5, 512, 0, BLOCK_ELEMENTS) == 1


def test_registry_names_plan2explore_and_seex_with_their_world_models():
    assert INTRINSIC["seex"] is Disagreement and INTRINSIC["plan2explore"] is Disagreement
    assert SEPARATED == ("seex",)
    seex, p2e = agent("seex"), agent("plan2explore")
    assert hasattr(seex.world_model, "exo") and not hasattr(p2e.world_model, "exo")
    # SeeX: input s+ ⊕ a, target h+ = E+(o); Plan2Explore: the full latent and its embedding
    for model in (seex, p2e):
        heads = model.intrinsic.heads
        assert heads.inputs == model.world_model.endo.feat_size + ACTIONS
        assert heads.outputs == model.world_model.endo.encoder.outputs
        assert heads.heads == 5


def test_reward_on_fixed_inputs_golden_through_the_module():
    model = agent("seex", "intrinsic.normalize=false")
    module = model.intrinsic
    with torch.no_grad():
        for layer in module.heads.layers:
            layer.weight.zero_()
            layer.bias.zero_()
        last = module.heads.layers[-1]
        last.bias[:, 0, 0] = torch.arange(5.0)  # head k predicts k in dim 0, 0 elsewhere
    n, horizon = 3, 2
    endo = model.world_model.endo.rssm.initial(n, "cpu").map(
        lambda x: x[:, None].expand(n, horizon + 1, *x.shape[1:]))
    reward = module.reward(Imagined(endo=endo, action=torch.zeros(n, horizon, ACTIONS)))
    expected = 2.5 / module.embed_size  # var(0..4) = 2.5 in one of E dims
    torch.testing.assert_close(reward, torch.full((n, horizon), expected))


def test_reward_normalisation_divides_by_running_magnitude():
    model = agent("seex")
    module = model.intrinsic
    n = 4
    endo = model.world_model.endo.rssm.initial(n, "cpu").map(
        lambda x: torch.randn(n, 3, *x.shape[1:]))
    imagined = Imagined(endo=endo, action=torch.zeros(n, 2, ACTIONS))
    raw = disagreement(module.predict(endo.feat()[:, :-1], imagined.action)).detach()
    normalised = module.reward(imagined).detach()
    magnitude = 0.95 + 0.05 * raw.abs().mean()
    torch.testing.assert_close(normalised, raw / magnitude)


def test_heads_learn_pairs_s_t_and_the_action_taken_at_t_to_predict_h_t_plus_1():
    model = agent("seex")
    batch = fake_batch(length=5)
    batch["is_first"][0, 3] = True  # an episode starts inside the first sequence
    data = model.prepare(batch)
    output = model.world_model.loss(data, use_reward=False)
    seen = {}
    original = model.intrinsic.predict

    def spy(feat, action):
        seen["feat"], seen["action"] = feat, action
        return original(feat, action)

    model.intrinsic.predict = spy
    loss = model.intrinsic.loss(data, output)
    endo = output.observed["endo"]
    torch.testing.assert_close(seen["feat"], endo.post.feat()[:, :-1])
    torch.testing.assert_close(seen["action"], data.action[:, 1:])  # action[t+1] = a_t
    assert not seen["feat"].requires_grad
    # the reported loss ignores the pair that crosses the episode start (t = 2 → 3 in row 0):
    # the mean over heads and pairs of the error's L2 norm (URLB-pixels)
    predictions = original(seen["feat"], seen["action"]).float()
    difference = predictions - endo.embed[:, 1:].detach()
    valid = torch.ones(2, 4, dtype=torch.bool)
    valid[0, 2] = False
    torch.testing.assert_close(loss, difference.norm(dim=-1)[:, valid].mean())
    model.intrinsic.head_loss = "mse"  # the Gaussian likelihood: heads' MSEs summed
    expected = difference.square().mean(-1)[:, valid].mean(-1).sum()
    torch.testing.assert_close(model.intrinsic.loss(data, output), expected)


def test_intrinsic_training_puts_no_gradient_into_the_world_model():
    model = agent("seex")
    data = model.prepare(fake_batch())
    output = model.world_model.loss(data, use_reward=False)
    before = {k: v.clone() for k, v in model.world_model.state_dict().items()}
    heads = [p.clone() for p in model.intrinsic.heads.parameters()]
    model.train_intrinsic(data, output)
    assert all(p.grad is None for p in model.world_model.parameters())
    for key, value in model.world_model.state_dict().items():
        torch.testing.assert_close(value, before[key])
    assert all(not torch.equal(a, b) for a, b in zip(heads, model.intrinsic.heads.parameters(),
                                                     strict=True))


def test_intrinsic_loss_decreases_on_a_fixed_batch():
    model = agent("seex")
    data = model.prepare(fake_batch())
    with torch.no_grad():
        output = model.world_model.loss(data, use_reward=False)
    losses = [model.train_intrinsic(data, output)["intrinsic/loss"].item() for _ in range(30)]
    # the loss is the error's norm: a squared error down to 0.8 is a norm down to √0.8
    assert losses[-1] < 0.8**0.5 * losses[0]


def test_predict_checks_shapes():
    model = agent("seex")
    with pytest.raises(ValueError, match="intrinsic action: expected shape"):
        model.intrinsic.predict(torch.zeros(3, model.intrinsic.feat_size), torch.zeros(3, 5))


def test_imagined_reward_passes_no_gradient_into_the_heads_action_input():
    model = agent("seex", "intrinsic.normalize=false")
    n, horizon = 4, 3
    endo = model.world_model.endo.rssm.initial(n, "cpu").map(
        lambda x: torch.randn(n, horizon + 1, *x.shape[1:]))
    endo.deter.requires_grad_(True)
    action = torch.rand(n, horizon, ACTIONS, requires_grad=True)
    seen = {}
    original = model.intrinsic.predict

    def spy(feat, action):
        seen["action"] = action
        return original(feat, action)

    model.intrinsic.predict = spy
    model.intrinsic.reward(Imagined(endo=endo, action=action)).sum().backward()
    assert not seen["action"].requires_grad  # URLB-pixels: stop_gradient(seq['action'])
    assert action.grad is None
    assert endo.deter.grad is not None and endo.deter.grad.abs().sum() > 0


def test_endo_stoch_target_predicts_the_next_posterior_sample():
    model = agent("seex", "intrinsic.target=endo_stoch")
    rssm = model.world_model.endo.rssm
    assert model.intrinsic.heads.outputs == rssm.stoch * rssm.classes
    data = model.prepare(fake_batch(length=5))
    output = model.world_model.loss(data, use_reward=False)
    endo = output.observed["endo"]
    predictions = model.intrinsic.predict(endo.post.feat()[:, :-1].detach(),
                                          data.action[:, 1:]).float()
    target = endo.post.stoch.flatten(-2)[:, 1:].detach()
    valid = ~data.is_first[:, 1:]
    expected = (predictions - target).norm(dim=-1)[:, valid].mean()
    torch.testing.assert_close(model.intrinsic.loss(data, output), expected)


def test_intrinsic_target_is_checked():
    from seex.errors import SeexError

    with pytest.raises(SeexError, match="intrinsic.target='embed' is not valid"):
        load_agent_config("debug", "seex", "toy", ["intrinsic.target=embed"])


def test_heads_without_the_action_input_predict_from_the_feature_alone():
    model = agent("plan2explore", "intrinsic.action_input=false")
    heads = model.intrinsic.heads
    assert heads.layers[0].weight.shape[-2] == model.intrinsic.feat_size
    feat = torch.randn(6, model.intrinsic.feat_size)
    first, second = torch.rand(6, ACTIONS) * 2 - 1, torch.rand(6, ACTIONS) * 2 - 1
    torch.testing.assert_close(model.intrinsic.predict(feat, first),
                               model.intrinsic.predict(feat, second))
    with_action = agent("plan2explore")
    assert with_action.intrinsic.heads.layers[0].weight.shape[-2] == (
        with_action.intrinsic.feat_size + ACTIONS)
    assert not torch.allclose(with_action.intrinsic.predict(feat, first),
                              with_action.intrinsic.predict(feat, second))
    data = model.prepare(fake_batch(length=5))
    output = model.world_model.loss(data, use_reward=False)
    assert torch.isfinite(model.intrinsic.loss(data, output))


def test_head_activation_and_loss_are_checked_and_used():
    from seex.errors import SeexError
    from seex.intrinsic.disagreement import heads_loss

    assert agent("seex", "intrinsic.head_activation=elu").intrinsic.heads.activation is (
        torch.nn.functional.elu)
    with pytest.raises(SeexError, match="intrinsic.head_activation"):
        agent("seex", "intrinsic.head_activation=tanh")
    with pytest.raises(SeexError, match="heads loss 'l1' is not one of norm, mse"):
        heads_loss(torch.zeros(2, 3, 4), torch.zeros(3, 4), torch.ones(3, dtype=torch.bool), "l1")


def test_the_uncertainty_refit_uses_the_snapshot_s_activation():
    from seex.analysis.uncertainty import fit_heads

    inputs, targets = torch.randn(64, 6), torch.randn(64, 3)
    relu = fit_heads(inputs, targets, 2, 1, 8, 1e-3, 0, activation="relu")
    elu = fit_heads(inputs, targets, 2, 1, 8, 1e-3, 0, activation="elu")
    assert relu.activation is torch.nn.functional.relu and elu.activation is torch.nn.functional.elu
    assert not torch.allclose(relu(inputs), elu(inputs))  # same seed, same weights: only ELU < 0


def imagined_like(model, n=5, horizon=4, seed=0):
    """Imagination-like states ``[n, horizon + 1]`` (straight-through one-hot samples, the start
    gradient-stopped) with leaves ``deter`` and ``logits`` to differentiate in."""
    generator = torch.Generator().manual_seed(seed)
    rssm = model.world_model.endo.rssm
    deter = torch.randn(n, horizon + 1, rssm.deter, generator=generator, requires_grad=True)
    logits = torch.randn(n, horizon + 1, rssm.stoch, rssm.classes, generator=generator,
                         requires_grad=True)
    stoch = sample_one_hot(logits, torch.rand(logits.shape, generator=generator))
    endo = State(deter=torch.cat([deter[:, :1].detach(), deter[:, 1:]], 1),
                 stoch=torch.cat([stoch[:, :1].detach(), stoch[:, 1:]], 1), logits=logits)
    action = torch.rand(n, horizon, ACTIONS, generator=generator)
    return Imagined(endo=endo, action=action), (deter, logits)


@pytest.mark.parametrize("layers", [1, 2])
def test_imagination_fast_path_equals_the_plain_reward_and_its_gradients(layers):
    model = agent("plan2explore", f"intrinsic.layers={layers}", "precision=fp32",
                  "intrinsic.normalize=false")  # the norm's state would move between the two
    module = model.intrinsic
    outputs = {}
    for fast in (False, True):
        imagined, leaves = imagined_like(model)
        weight = torch.randn(5, 4, generator=torch.Generator().manual_seed(1))
        with frozen(module):
            assert module.fast(imagined)
            if fast:
                reward = module.reward(imagined)
            else:  # the plain path
                reward = module.scale * disagreement(module.predict(
                    imagined.endo.feat()[:, :-1], imagined.action.detach()))
        outputs[fast] = reward.detach(), torch.autograd.grad((reward * weight).sum(), leaves)
    plain, fast = outputs[False], outputs[True]
    torch.testing.assert_close(fast[0], plain[0], rtol=1e-5, atol=1e-7)
    for got, expected in zip(fast[1], plain[1], strict=True):
        torch.testing.assert_close(got, expected, rtol=1e-4, atol=1e-7)
    assert fast[1][0][:, 0].abs().sum() == 0  # the start state: no gradient


def test_the_fast_path_applies_in_imagination_only():
    model = agent("plan2explore", "precision=fp32")
    module = model.intrinsic
    imagined, _ = imagined_like(model)
    assert not module.fast(imagined)  # the heads learn: their weights need gradients
    with frozen(module):
        assert module.fast(imagined)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            assert not module.fast(imagined)
        dense = Imagined(endo=imagined.endo.map(torch.randn_like), action=imagined.action)
        assert not module.fast(dense)  # not one-hot
        short = Imagined(endo=imagined.endo.map(lambda x: x[:, :2]),
                         action=imagined.action[:, :1])
        assert not module.fast(short)  # H = 1: nothing after the start
    assert is_one_hot(imagined.endo.stoch)  # a straight-through sample's nonzero is 1 ± ε


@pytest.mark.parametrize("option", ["intrinsic.action_input=false",
                                    "intrinsic.head_activation=elu"])
def test_heads_the_fast_path_does_not_compute_take_the_plain_one(option):
    model = agent("plan2explore", "precision=fp32", option)
    module = model.intrinsic
    imagined, _ = imagined_like(model)
    with frozen(module):
        assert not module.fast(imagined)
        reward = module.reward(imagined)
    assert reward.shape == imagined.action.shape[:2] and torch.isfinite(reward).all()

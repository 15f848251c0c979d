"""Shapes over leading batch dims, vectorised-ensemble equivalence, distributions."""

import math

import pytest
import torch
from torch import nn

from seex.nets import MLP, ConvDecoder, ConvEncoder, EnsembleLinear, EnsembleMLP
from seex.nets.distributions import (
    ACTION_BINS,
    TanhNormal,
    TruncNormal,
    action_entropy,
    categorical_kl,
    categorical_logits,
    gaussian_nll,
    sample_one_hot,
    saturated_share,
)

torch.set_num_threads(1)


@pytest.mark.parametrize("lead", [(), (3,), (2, 5)])
def test_mlp_keeps_leading_dims(lead):
    net = MLP(7, 4, layers=2, units=8, norm=True)
    assert net(torch.randn(*lead, 7)).shape == (*lead, 4)


def test_mlp_rejects_wrong_input_size_with_both_shapes():
    with pytest.raises(ValueError, match=r"expected \[\.\.\., 7\], got \(2, 6\)"):
        MLP(7, 4, 1, 8)(torch.randn(2, 6))


@pytest.mark.parametrize("lead", [(2,), (2, 3)])
def test_encoder_embedding_size_and_leading_dims(lead):
    encoder = ConvEncoder(depth=4)
    assert encoder(torch.randn(*lead, 3, 64, 64)).shape == (*lead, 128)


def test_paper_encoder_gives_1536_and_decoder_layers_are_paper_shaped():
    assert ConvEncoder(depth=48).outputs == 1536
    decoder = ConvDecoder(1224, depth=48, outputs=6)
    kernels = [m.kernel_size[0] for m in decoder.net if isinstance(m, torch.nn.ConvTranspose2d)]
    assert kernels == [5, 5, 6, 6]
    assert decoder.linear.out_features == 1536
    assert not isinstance(decoder.net[-1], torch.nn.ELU)  # no activation after the last layer


@pytest.mark.parametrize("outputs", [3, 6])
def test_decoder_shapes(outputs):
    decoder = ConvDecoder(10, depth=4, outputs=outputs)
    assert decoder(torch.randn(2, 3, 10)).shape == (2, 3, outputs, 64, 64)


@pytest.mark.parametrize(("size", "side", "kernel"),
                         [(48, 1, 3), (64, 2, 5), (80, 3, 7), (96, 4, 9), (128, 6, 13)])
def test_nets_at_each_image_size(size, side, kernel):
    encoder = ConvEncoder(depth=4, image_size=size)
    assert encoder.outputs == 8 * 4 * side * side
    assert encoder(torch.randn(2, 3, 3, size, size)).shape == (2, 3, encoder.outputs)
    decoder = ConvDecoder(10, depth=4, outputs=6, image_size=size)
    kernels = [m.kernel_size[0] for m in decoder.net if isinstance(m, torch.nn.ConvTranspose2d)]
    assert kernels == [kernel, 5, 6, 6] and decoder.linear.out_features == 128
    assert decoder(torch.randn(2, 3, 10)).shape == (2, 3, 6, size, size)


def test_decoder_first_layer_is_its_transposed_conv_at_another_size():
    decoder = ConvDecoder(10, depth=4, image_size=96)  # first kernel 9
    x = torch.randn(5, decoder.width)
    plain = decoder.net[0](x[:, :, None, None])
    torch.testing.assert_close(decoder.first_layer(x), plain, rtol=1e-5, atol=1e-6)


def test_64_is_the_default_and_keeps_the_parameters():
    torch.manual_seed(0)
    default = ConvDecoder(10, depth=4).state_dict()
    torch.manual_seed(0)
    given = ConvDecoder(10, depth=4, image_size=64).state_dict()
    assert default.keys() == given.keys()
    for key, value in default.items():
        torch.testing.assert_close(value, given[key], rtol=0, atol=0)
    assert [tuple(v.shape) for v in ConvEncoder(4).state_dict().values()] == [
        tuple(v.shape) for v in ConvEncoder(4, image_size=64).state_dict().values()]


@pytest.mark.parametrize("size", [100, 40, 63, 0])
def test_unsupported_image_size_names_the_supported_ones(size):
    from seex.errors import SeexError

    message = rf"world_model.image_size={size} is not supported.*multiple of 8 from 48"
    with pytest.raises(SeexError, match=message):
        ConvDecoder(10, depth=4, image_size=size)
    with pytest.raises(SeexError, match=message):
        ConvEncoder(4, image_size=size)


def test_encoder_rejects_wrong_image_shape():
    with pytest.raises(ValueError, match=r"expected \[\.\.\., 3, 64, 64\], got \(2, 64, 64, 3\)"):
        ConvEncoder(4)(torch.randn(2, 64, 64, 3))
    with pytest.raises(ValueError, match=r"expected \[\.\.\., 3, 80, 80\], got \(2, 3, 64, 64\)"):
        ConvEncoder(4, image_size=80)(torch.randn(2, 3, 64, 64))


def test_channels_last_gives_the_same_numbers():
    torch.manual_seed(0)
    plain = ConvEncoder(4)
    fast = ConvEncoder(4, channels_last=True)
    fast.load_state_dict(plain.state_dict())
    x = torch.randn(2, 3, 64, 64)
    torch.testing.assert_close(plain(x), fast(x), rtol=1e-4, atol=1e-5)


def test_ensemble_linear_equals_a_loop_over_heads():
    layer = EnsembleLinear(heads=3, inputs=4, outputs=2)
    x = torch.randn(3, 5, 4)
    out = layer(x)
    for k in range(3):
        torch.testing.assert_close(out[k], x[k] @ layer.weight[k] + layer.bias[k])


def test_ensemble_mlp_shape_and_heads_differ():
    net = EnsembleMLP(heads=5, inputs=6, outputs=3, layers=1, units=8)
    out = net(torch.randn(2, 4, 6))
    assert out.shape == (5, 2, 4, 3)
    assert not torch.allclose(out[0], out[1])


def test_ensemble_mlp_head_equals_its_own_mlp():
    net = EnsembleMLP(heads=2, inputs=3, outputs=2, layers=1, units=4)
    x = torch.randn(7, 3)
    first, second = net.layers
    expected = torch.nn.functional.elu(x @ first.weight[1] + first.bias[1])
    expected = expected @ second.weight[1] + second.bias[1]
    torch.testing.assert_close(net(x)[1], expected)


def test_ensemble_mlp_equals_a_loop_over_heads_with_gradients():
    torch.manual_seed(0)
    net = EnsembleMLP(heads=4, inputs=5, outputs=3, layers=2, units=6)
    x = torch.randn(2, 7, 5, requires_grad=True)
    out = net(x)
    (out.square().sum()).backward()
    fused_grad, x.grad = x.grad, None
    expected = []
    for k in range(4):
        h = x
        for i, layer in enumerate(net.layers):
            h = h @ layer.weight[k] + layer.bias[k]
            h = torch.nn.functional.elu(h) if i < 2 else h
        expected.append(h)
    expected = torch.stack(expected)
    torch.testing.assert_close(out, expected)
    expected.square().sum().backward()
    torch.testing.assert_close(fused_grad, x.grad)


def test_one_hot_sample_is_one_hot_with_straight_through_gradient():
    logits = torch.randn(4, 3, 5, requires_grad=True)
    sample = sample_one_hot(logits)
    assert torch.allclose(sample.detach().sum(-1), torch.ones(4, 3))
    torch.testing.assert_close(sample.detach(), sample.detach().round())  # values 0 or 1
    (sample * torch.arange(5.0)).sum().backward()
    assert logits.grad is not None and logits.grad.abs().sum() > 0


def test_unimix_mixes_one_percent_uniform():
    logits = torch.tensor([[[100.0, 0.0, 0.0, 0.0]]])
    probs = categorical_logits(logits, 0.01).softmax(-1)
    torch.testing.assert_close(probs, torch.tensor([[[0.9925, 0.0025, 0.0025, 0.0025]]]))
    assert categorical_logits(logits, 0.0) is logits


def test_categorical_kl_golden():
    p = torch.tensor([[0.5, 0.5]]).log()
    q = torch.tensor([[0.9, 0.1]]).log()
    expected = 0.5 * math.log(0.5 / 0.9) + 0.5 * math.log(0.5 / 0.1)
    assert categorical_kl(p, q).item() == pytest.approx(expected, rel=1e-6)


def test_gaussian_nll_golden():
    target = torch.zeros(2, 3, 4)
    mean = torch.ones(2, 3, 4)
    torch.testing.assert_close(gaussian_nll(target, mean, 2), torch.full((2,), 6.0))


def test_tanh_normal_log_prob_matches_torch_transformed_distribution():
    torch.manual_seed(0)
    mean, std = torch.randn(6, 2), torch.rand(6, 2) + 0.1
    action, log_prob = TanhNormal(mean, std).rsample()
    reference = torch.distributions.TransformedDistribution(
        torch.distributions.Normal(mean, std), [torch.distributions.TanhTransform()])
    torch.testing.assert_close(log_prob, reference.log_prob(action).sum(-1), rtol=1e-3,
                               atol=1e-3)
    assert (action.abs() < 1).all()
    torch.testing.assert_close(TanhNormal(mean, std).mode(), torch.tanh(mean))



@pytest.mark.parametrize("kind", [TanhNormal, TruncNormal])
def test_action_entropy_and_saturation_are_those_of_the_sampled_actions(kind):
    """The closed forms against 400k sampled (squashed or clipped) actions per distribution:
    the plug-in entropy's standard error is about sqrt(Var[ln p] / n) ≤ 0.002 nats, a share's
    at most 0.5 / sqrt(n) < 0.001."""
    torch.manual_seed(0)
    mean = torch.tensor([0.0, 0.9, -2.0 if kind is TanhNormal else -1.0, 0.3])
    std = torch.tensor([1.1, 0.1, 0.5, 2.0])
    exact = action_entropy(kind(mean, std))
    actions = kind(mean.expand(400_000, -1), std.expand(400_000, -1)).rsample()[0]
    for dim in range(4):
        counts = torch.histc(actions[:, dim], ACTION_BINS, -1.0, 1.0)
        p = counts[counts > 0] / counts.sum()
        assert exact[dim].item() == pytest.approx(-(p * p.log()).sum().item(), abs=6e-3), dim
    assert (exact >= 0).all() and (exact <= math.log(ACTION_BINS)).all()
    torch.testing.assert_close(saturated_share(kind(mean, std), 0.99),
                               (actions.abs() > 0.99).float().mean(0), atol=4e-3, rtol=0)


def test_action_entropy_is_zero_when_every_action_sits_at_a_bound():
    saturated = action_entropy(TruncNormal(torch.tensor([1.0, -1.0]), torch.tensor([1e-3] * 2)))
    torch.testing.assert_close(saturated, torch.zeros(2), atol=1e-4, rtol=0)
    squashed = action_entropy(TanhNormal(torch.tensor([5.0]), torch.tensor([0.1])))
    assert squashed.item() < 1e-3

def test_decoder_first_layer_equals_its_transposed_conv():
    decoder = ConvDecoder(10, depth=4, outputs=6)
    x = torch.randn(7, decoder.width)
    reference = decoder.net[0](x.reshape(7, decoder.width, 1, 1))
    torch.testing.assert_close(decoder.first_layer(x), reference, rtol=1e-5, atol=1e-5)


def test_channel_bias_equals_the_broadcast_add_in_values_and_gradients():
    from seex.nets.conv import channel_bias

    torch.manual_seed(0)
    x = torch.randn(4, 5, 6, 7, requires_grad=True)
    bias = torch.randn(5, requires_grad=True)
    grad = torch.randn(4, 5, 6, 7)
    out = channel_bias(x, bias)
    torch.testing.assert_close(out, x + bias[:, None, None])
    got = torch.autograd.grad(out, (x, bias), grad)
    expected = torch.autograd.grad(x + bias[:, None, None], (x, bias), grad)
    for a, b in zip(got, expected, strict=True):
        torch.testing.assert_close(a, b)
    # bf16 activations, fp32 bias: output in bf16, the bias gradient in fp32 (within bf16's
    # precision of the exact sum of the bf16 gradient)
    low = x.detach().bfloat16().requires_grad_()
    out = channel_bias(low, bias)
    assert out.dtype == torch.bfloat16
    grad_x, grad_bias = torch.autograd.grad(out, (low, bias), grad.bfloat16())
    assert grad_x.dtype == torch.bfloat16 and grad_bias.dtype == torch.float32
    torch.testing.assert_close(grad_bias, grad.bfloat16().double().sum((0, 2, 3)).float(),
                               rtol=1e-2, atol=1e-2)


def test_decoder_adds_the_bias_after_its_convs_only_in_reduced_precision(monkeypatch):
    from seex.nets import conv

    calls = []
    original = conv.channel_bias
    monkeypatch.setattr(conv, "channel_bias", lambda x, b: calls.append(x.dtype) or original(x, b))
    torch.manual_seed(0)
    decoder = ConvDecoder(10, depth=4, outputs=6)
    feat = torch.randn(5, 10)

    def sequential():  # every layer a PyTorch module, the bias inside each conv
        x = decoder.first_layer(decoder.linear(feat).reshape(-1, decoder.width))
        return decoder.net[1:](x)

    torch.testing.assert_close(decoder(feat), sequential())
    assert calls == []  # fp32: the bias stays inside the conv (faster there)
    with torch.autocast("cpu", torch.bfloat16):
        out = decoder(feat)
        reference = sequential()
    assert calls == [torch.bfloat16] * 3  # the three convs after the first layer
    assert out.dtype == torch.bfloat16
    torch.testing.assert_close(out.float(), reference.float(), rtol=2e-2, atol=2e-2)
    params = [p for name, p in decoder.named_parameters() if "bias" in name]
    got = torch.autograd.grad(out.float().square().sum(), params)
    expected = torch.autograd.grad(reference.float().square().sum(), params)
    for a, b in zip(got, expected, strict=True):
        torch.testing.assert_close(a, b, rtol=3e-2, atol=3e-2)


def test_optimizer_uses_fused_adam_with_the_numbers_of_the_per_tensor_loop():
    from seex.nets.optim import Optimizer

    torch.manual_seed(0)
    nets = [MLP(4, 3, 2, 8), MLP(4, 3, 2, 8)]
    nets[1].load_state_dict(nets[0].state_dict())
    fused = Optimizer("a", nets[0].parameters(), lr=1e-2, eps=1e-5, clip=0.5, weight_decay=1e-3)
    assert fused.adam.defaults["fused"]
    loop = Optimizer("b", nets[1].parameters(), lr=1e-2, eps=1e-5, clip=0.5, weight_decay=1e-3)
    loop.adam = torch.optim.Adam(loop.parameters, lr=1e-2, eps=1e-5, foreach=False)
    start = [p.detach().clone() for p in nets[0].parameters()]
    x = torch.randn(16, 4)
    for _ in range(5):
        for net, optimizer in zip(nets, (fused, loop), strict=True):
            optimizer.step(net(x).square().mean())
    for a, b in zip(nets[0].parameters(), nets[1].parameters(), strict=True):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    assert all((a != b).all() for a, b in zip(nets[0].parameters(), start, strict=True))


def test_weight_decay_shrinks_every_parameter_before_adam_steps_even_without_a_gradient():
    from seex.nets.optim import Optimizer

    torch.manual_seed(0)
    used, unused = MLP(4, 3, 1, 8), MLP(4, 3, 1, 8)
    params = [*used.parameters(), *unused.parameters()]
    before = [p.detach().clone() for p in params]
    optimizer = Optimizer("a", params, lr=1e-2, eps=1e-5, clip=100.0, weight_decay=0.1)
    plain = torch.optim.Adam([p.detach().clone().requires_grad_() for p in used.parameters()],
                             lr=1e-2, eps=1e-5)
    x = torch.randn(16, 4)
    optimizer.step(used(x).square().mean())
    for p, g in zip(plain.param_groups[0]["params"], used.parameters(), strict=True):
        p.grad = g.grad.clone()
    with torch.no_grad():
        for p in plain.param_groups[0]["params"]:
            p.mul_(0.9)
    plain.step()
    for a, b in zip(used.parameters(), plain.param_groups[0]["params"], strict=True):
        torch.testing.assert_close(a, b)
    for a, b in zip(unused.parameters(), before[len(list(used.parameters())):], strict=True):
        torch.testing.assert_close(a, 0.9 * b)  # no gradient: only the decay


def test_optimizer_state_from_the_per_tensor_loop_loads_and_keeps_the_fused_kernel():
    from seex.nets.optim import Optimizer

    net = MLP(4, 3, 2, 8)
    old = torch.optim.Adam(net.parameters(), lr=1e-2, foreach=False)  # a snapshot's optimiser
    net(torch.randn(5, 4)).sum().backward()
    old.step()
    optimizer = Optimizer("a", net.parameters(), lr=1e-2, eps=1e-5, clip=1.0, weight_decay=0)
    optimizer.load_state_dict({"adam": old.state_dict()})
    assert all(group["fused"] for group in optimizer.adam.param_groups)
    optimizer.step(net(torch.randn(5, 4)).sum())
    assert all(state["step"] == 2 for state in optimizer.adam.state.values())


def test_a_step_with_a_nonfinite_loss_or_gradient_is_not_applied():
    from seex.nets.optim import Optimizer

    net = MLP(4, 3, 2, 8)
    optimizer = Optimizer("a", net.parameters(), lr=1e-2, eps=1e-5, clip=1.0, weight_decay=0,
                          nan_from=2)  # the test hook: a NaN loss from the second step on
    x = torch.randn(5, 4)
    assert optimizer.step(net(x).square().mean())["a/nonfinite"] == 0
    weights = [p.detach().clone() for p in net.parameters()]
    moments = [state["exp_avg"].clone() for state in optimizer.adam.state.values()]
    skipped = optimizer.step(net(x).square().mean())
    assert skipped["a/nonfinite"] == 1 and skipped["a/loss"].isnan()
    assert all(torch.equal(a, b) for a, b in zip(net.parameters(), weights, strict=True))
    assert all(torch.equal(state["exp_avg"], m) and state["step"] == 1
               for state, m in zip(optimizer.adam.state.values(), moments, strict=True))
    optimizer.nan_from = 0
    infinite = net(x).sum() * torch.tensor(float("inf"))  # an infinite gradient
    assert optimizer.step(infinite)["a/nonfinite"] == 1
    assert all(torch.equal(a, b) for a, b in zip(net.parameters(), weights, strict=True))
    assert optimizer.step(net(x).square().mean())["a/nonfinite"] == 0
    assert all(state["step"] == 2 for state in optimizer.adam.state.values())


def test_trunc_normal_clips_with_a_straight_through_gradient_and_the_normal_s_entropy():
    torch.manual_seed(0)
    mean = torch.tensor([[0.99, -0.5], [0.0, -0.99]], requires_grad=True)
    std = torch.tensor([[0.5, 0.1], [1.0, 2.0]], requires_grad=True)
    dist = TruncNormal(mean, std)
    action, log_prob = dist.rsample()
    assert (action.abs() < 1).all() and (action.abs() >= 1 - 2 * TruncNormal.EPS).sum() == 2
    action.sum().backward()
    torch.testing.assert_close(mean.grad, torch.ones_like(mean))  # clipped or not: 1
    normal = torch.distributions.Normal(mean.detach(), std.detach())
    torch.testing.assert_close(-log_prob.detach(), normal.entropy().sum(-1))
    assert dist.entropy().detach()[0].item() == pytest.approx(
        math.log(2 * math.pi * math.e) + math.log(0.5) + math.log(0.1))
    torch.testing.assert_close(dist.mode(), mean)


def test_the_weight_check_finds_nan_and_infinity_and_not_huge_finite_values():
    from seex.nets.finite import all_finite, floating_tensors, weights_finite

    model = nn.Sequential(nn.Linear(3, 4), nn.LayerNorm(4))
    model.register_buffer("steps", torch.zeros((), dtype=torch.long))  # not floating: ignored
    assert len(floating_tensors(model)) == 4 and weights_finite(model)
    with torch.no_grad():
        model[0].weight.fill_(3e38)  # its L2 norm or its sum would overflow; its values do not
    assert weights_finite(model)
    for bad in (float("nan"), float("inf"), -float("inf")):
        with torch.no_grad():
            model[1].bias[2] = bad
        assert not weights_finite(model)
    assert all_finite([]) and not all_finite([torch.ones(2, dtype=torch.float64),
                                              torch.tensor([1.0, float("nan")])])


def test_the_first_module_with_a_nonfinite_output_is_named():
    from seex.nets.finite import first_nonfinite_output

    model = nn.Sequential(nn.Linear(3, 4), nn.LayerNorm(4), nn.Linear(4, 2))
    x = torch.ones(1, 3)
    assert first_nonfinite_output(model, lambda: model(x)) is None
    with torch.no_grad():
        model[0].weight.fill_(1e30)  # finite, but the layer norm's variance overflows
    assert first_nonfinite_output(model, lambda: model(x)) == ("1", True)
    assert first_nonfinite_output(model, lambda: model(x * float("nan"))) == ("0", False)
    assert not model[0]._forward_hooks  # the watch is removed

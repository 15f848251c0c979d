"""World-model invariants: mixing formula, mask range, action-free exo prior, loss keys."""

import pytest
import torch

from seex.agent import load_agent_config
from seex.agent.agent import build_world_model
from seex.world_model import MaskMixer, prepare_batch
from seex.world_model.separated import separation_schedule

torch.set_num_threads(1)
ACTIONS = 2


def fake_batch(batch=2, length=6, seed=0, side=64):
    generator = torch.Generator().manual_seed(seed)
    is_first = torch.zeros(batch, length, dtype=torch.bool)
    is_first[:, 0] = True
    return {"image": torch.randint(0, 256, (batch, length, side, side, 3), dtype=torch.uint8,
                                   generator=generator),
            "action": torch.rand(batch, length, ACTIONS, generator=generator) * 2 - 1,
            "reward": torch.rand(batch, length, generator=generator),
            "is_first": is_first, "is_terminal": torch.zeros(batch, length, dtype=torch.bool)}


def world_model(name="seex", *overrides):
    torch.manual_seed(0)
    return build_world_model(load_agent_config("debug", name, "toy", overrides), ACTIONS)


class Guarded(dict):
    """A batch that fails the test if a forbidden key is read."""

    def __init__(self, *args, forbidden=(), **kwargs):
        super().__init__(*args, **kwargs)
        self.forbidden = set(forbidden)

    def __getitem__(self, key):
        assert key not in self.forbidden, f"training read batch[{key!r}]"
        return super().__getitem__(key)

    def get(self, key, default=None):
        assert key not in self.forbidden, f"training read batch[{key!r}]"
        return super().get(key, default)


def test_prepare_batch_converts_images_and_checks_shapes():
    data = prepare_batch(fake_batch(), ACTIONS, torch.device("cpu"))
    assert data.image.shape == (2, 6, 3, 64, 64)
    assert data.image.min() >= -0.5 and data.image.max() <= 0.5
    bad = fake_batch()
    bad["action"] = torch.zeros(2, 6, 3)
    with pytest.raises(ValueError, match=r"batch\['action'\]: expected shape \(2, 6, 2\), "
                                         r"got \(2, 6, 3\)"):
        prepare_batch(bad, ACTIONS, torch.device("cpu"))


def test_branch_shapes_over_batch_and_time():
    model = world_model()
    data = prepare_batch(fake_batch(), ACTIONS, torch.device("cpu"))
    observed = model.observe(data)
    assert set(observed) == {"endo", "exo"}
    for name, branch in (("endo", model.endo), ("exo", model.exo)):
        assert observed[name].embed.shape == (2, 6, branch.encoder.outputs)
        assert observed[name].post.feat().shape == (2, 6, branch.feat_size)
        image, mask = branch.decode(observed[name].post.feat())
        assert image.shape == (2, 6, 3, 64, 64) and mask.shape == (2, 6, 3, 64, 64)


def test_endo_and_exo_are_two_builds_of_one_branch_without_shared_parameters():
    model = world_model()
    assert type(model.endo) is type(model.exo)
    assert model.endo.rssm.action_size == ACTIONS and model.exo.rssm.action_size == 0
    endo = {p.data_ptr() for p in model.endo.parameters()}
    assert not endo & {p.data_ptr() for p in model.exo.parameters()}


def test_mask_is_in_unit_interval_and_mixing_formula_holds():
    model = world_model()
    data = prepare_batch(fake_batch(), ACTIONS, torch.device("cpu"))
    with torch.no_grad():
        for p in model.mixer.parameters():
            p.mul_(50.0)  # push the mask towards its bounds
        parts = model.decode_parts(model.observe(data))
    mask = parts["mask"]
    assert mask.shape == (2, 6, 3, 64, 64)
    assert mask.min() >= 0.0 and mask.max() <= 1.0
    torch.testing.assert_close(parts["recon"], mask * parts["endo"] + (1 - mask) * parts["exo"])


@pytest.mark.parametrize("squash", ["sigmoid", "softmax"])
def test_mixer_squashes_into_unit_interval(squash):
    mixer = MaskMixer(squash)
    mask = mixer(20 * torch.randn(4, 3, 64, 64), 20 * torch.randn(4, 3, 64, 64))
    assert mask.shape == (4, 3, 64, 64) and 0.0 <= mask.min() and mask.max() <= 1.0


def test_softmax_mixer_equals_a_sigmoid_of_the_logit_difference():
    mixer = MaskMixer("softmax")
    endo, exo = torch.randn(2, 3, 64, 64), torch.randn(2, 3, 64, 64)
    logits = mixer.conv(torch.cat([endo, exo], 1))
    torch.testing.assert_close(mixer(endo, exo), torch.sigmoid(logits[:, :3] - logits[:, 3:]))


def test_changing_actions_cannot_change_the_exo_prior():
    model = world_model()
    batch = fake_batch()
    other = dict(batch, action=-batch["action"])
    outputs = []
    for b in (batch, other):
        torch.manual_seed(3)
        outputs.append(model.observe(prepare_batch(b, ACTIONS, torch.device("cpu"))))
    torch.testing.assert_close(outputs[0]["exo"].prior.logits, outputs[1]["exo"].prior.logits)
    torch.testing.assert_close(outputs[0]["exo"].post.deter, outputs[1]["exo"].post.deter)
    assert not torch.allclose(outputs[0]["endo"].prior.logits, outputs[1]["endo"].prior.logits)


@pytest.mark.parametrize("name", ["seex", "dreamer"])
@pytest.mark.parametrize("use_reward", [False, True])
def test_every_loss_is_finite_and_has_a_scale(name, use_reward):
    model = world_model(name)
    data = prepare_batch(fake_batch(), ACTIONS, torch.device("cpu"))
    output = model.loss(data, use_reward=use_reward)
    expected = {"wm/recon", "wm/endo/kl"} | ({"wm/reward"} if use_reward else set())
    if name == "seex":
        expected |= {"wm/exo_rec", "wm/exo/kl"}
    assert set(output.losses) == set(output.scales) == expected
    assert all(torch.isfinite(v) for v in output.losses.values())
    total = sum(output.scales[k] * v for k, v in output.losses.items())
    torch.testing.assert_close(output.total, total)


def test_exo_rec_weight_is_the_domain_alpha_unless_set():
    assert world_model().alpha == 1.0
    walker = build_world_model(load_agent_config("debug", "seex", "walker"), ACTIONS)
    assert walker.alpha == 3.0
    assert world_model("seex", "world_model.exo_rec_scale=0.5").alpha == 0.5


def test_separation_schedule_delay_then_ramp():
    values = [3 * separation_schedule(u, delay=2, ramp=3) for u in range(7)]
    assert values == [0.0, 0.0, 1.0, 2.0, 3.0, 3.0, 3.0]
    assert separation_schedule(0, delay=0, ramp=0) == 1.0


def test_schedule_ramps_exo_rec_and_the_endo_kl_weight():
    model = world_model("seex", "world_model.separation_delay=2",
                        "world_model.separation_ramp=2", "world_model.endo_kl_scale=5",
                        "world_model.exo_rec_scale=3")
    data = prepare_batch(fake_batch(), ACTIONS, torch.device("cpu"))
    early = model.loss(data, use_reward=False, update=0)
    late = model.loss(data, use_reward=False, update=10)
    assert "wm/exo_rec" not in early.scales  # weight 0: reported as a metric only
    assert "wm/exo_rec_unweighted" in early.metrics
    assert early.scales["wm/endo/kl"] == 1.0 and late.scales["wm/endo/kl"] == 5.0
    assert late.scales["wm/exo_rec"] == 3.0 and late.scales["wm/exo/kl"] == 1.0  # default


def test_training_never_reads_ground_truth_masks_nor_reward_without_reward_head():
    model = world_model()
    batch = Guarded(fake_batch(), agent_mask=None, distractor_mask=None,
                    forbidden={"agent_mask", "distractor_mask"})
    model.loss(prepare_batch(batch, ACTIONS, torch.device("cpu")), use_reward=True)
    data = prepare_batch(fake_batch(), ACTIONS, torch.device("cpu"))
    data.reward = torch.full_like(data.reward, float("nan"))  # never read without the head
    output = model.loss(data, use_reward=False)
    assert torch.isfinite(output.total)


def test_reward_head_reads_the_endogenous_features():
    model = world_model()
    assert model.reward.inputs == model.endo.feat_size


@pytest.mark.parametrize("chunk", [32, 4, 1])  # 6 frames: one block; 4 + 2; one per block
def test_fused_mixed_losses_match_autograd_values_and_gradients(chunk):
    from seex.world_model.separated import mixed_image_losses

    torch.manual_seed(0)
    mixer = MaskMixer("sigmoid").double()
    with torch.no_grad():
        mixer.conv.weight.add_(0.3 * torch.randn_like(mixer.conv.weight))
        mixer.conv.bias.add_(0.1)
    target = torch.rand(2, 3, 3, 64, 64, dtype=torch.float64) - 0.5
    inputs = [torch.randn(2, 3, 3, 64, 64, dtype=torch.float64, requires_grad=True)
              for _ in range(4)]

    def reference(endo, exo, endo_logits, exo_logits):
        mask = torch.sigmoid(mixer.conv(torch.cat([endo_logits, exo_logits], -3).flatten(0, 1)))
        mask = mask.reshape(endo.shape)
        recon = mask * endo + (1 - mask) * exo
        return (0.5 * (target - recon).square().sum() / 6,
                0.5 * (target - exo).square().sum() / 6, mask)

    fused = mixed_image_losses(target, *inputs, mixer, chunk=chunk)
    expected = reference(*inputs)
    for a, b in zip(fused, expected, strict=True):
        torch.testing.assert_close(a, b.detach())
    weights = (0.7, 2.0)
    params = [*inputs, mixer.conv.weight, mixer.conv.bias]
    grads = torch.autograd.grad(weights[0] * fused[0] + weights[1] * fused[1], params)
    expected_grads = torch.autograd.grad(weights[0] * expected[0] + weights[1] * expected[1],
                                         params)
    for a, b in zip(grads, expected_grads, strict=True):
        torch.testing.assert_close(a, b)


@pytest.mark.parametrize("squash", ["sigmoid", "softmax"])
def test_mask_mixer_under_bf16_autocast_computes_in_fp32(squash):
    """decode_parts (analysis, reconstructions) calls the mixer inside autocast with bf16
    decoder outputs: the mask is the fp32 one of those inputs, as in training."""
    torch.manual_seed(0)
    mixer = MaskMixer(squash)
    with torch.no_grad():
        mixer.conv.weight.add_(0.3 * torch.randn_like(mixer.conv.weight))
    logits = [torch.randn(2, 3, 3, 64, 64).bfloat16() for _ in range(2)]
    with torch.autocast("cpu", torch.bfloat16):
        mask = mixer(*logits)
    assert mask.dtype == torch.float32
    torch.testing.assert_close(mask, mixer(*(x.float() for x in logits)))


def test_fused_mix_differentiated_through_one_loss_alone():
    """Exo-Rec weighted 0 is left out of the loss: the fused function then gets no gradient
    for it (nor for the mask) and must give autograd's gradient of the mixed loss alone."""
    from seex.world_model.separated import mixed_image_losses

    torch.manual_seed(0)
    mixer = MaskMixer("sigmoid").double()
    target = torch.rand(5, 3, 64, 64, dtype=torch.float64) - 0.5
    inputs = [torch.randn(5, 3, 64, 64, dtype=torch.float64, requires_grad=True)
              for _ in range(4)]
    fused = mixed_image_losses(target, *inputs, mixer, chunk=2)
    got = torch.autograd.grad(fused[0], inputs)
    mask = mixer(inputs[2], inputs[3])
    recon = mask * inputs[0] + (1 - mask) * inputs[1]
    expected = torch.autograd.grad(0.5 * (target - recon).square().sum() / 5, inputs)
    for a, b in zip(got, expected, strict=True):
        torch.testing.assert_close(a, b)


def test_fused_mix_under_bf16_autocast_computes_in_fp32():
    """The agent calls the fused mix inside ``torch.autocast(bf16)`` with bf16 decoder outputs:
    it must run (autocast would turn its matmuls into bf16 ones) and give the fp32 numbers of
    those bf16 inputs, with gradients in the inputs' dtype (to within two bf16 roundings)."""
    from seex.world_model.separated import mixed_image_losses

    torch.manual_seed(0)
    mixer = MaskMixer("sigmoid")
    with torch.no_grad():
        mixer.conv.weight.add_(0.3 * torch.randn_like(mixer.conv.weight))
    target = torch.rand(2, 3, 3, 64, 64) - 0.5
    inputs = [torch.randn(2, 3, 3, 64, 64).bfloat16().requires_grad_() for _ in range(4)]
    with torch.autocast("cpu", torch.bfloat16):
        mixed = mixed_image_losses(target, *inputs, mixer)
    grads = torch.autograd.grad(mixed[0] + mixed[1], inputs)
    wide = [x.detach().float().requires_grad_() for x in inputs]
    expected = mixed_image_losses(target, *wide, mixer)
    expected_grads = torch.autograd.grad(expected[0] + expected[1], wide)
    for a, b in zip(mixed, expected, strict=True):
        torch.testing.assert_close(a, b.detach())
    assert mixed[2].dtype == torch.float32
    for a, b in zip(grads, expected_grads, strict=True):
        assert a.dtype == torch.bfloat16
        # stored per unit of upstream gradient in bf16, then scaled (and, for ô⁻, the two
        # losses' parts summed) in bf16: a few roundings of terms up to the gradient's size
        torch.testing.assert_close(a.float(), b, rtol=2**-7, atol=2**-7 * b.abs().max().item())


@pytest.mark.parametrize("name", ["seex", "dreamer"])
def test_a_bf16_world_model_update_runs_and_is_finite(name):
    from seex.agent import make_agent

    torch.manual_seed(0)
    agent = make_agent(load_agent_config("debug", name, "toy", ["precision=bf16"]), ACTIONS)
    metrics = agent.update(fake_batch(), reward="extrinsic", world_model_only=True)
    assert metrics["wm/recon"] > 0 and all(torch.isfinite(torch.tensor(v))
                                           for v in metrics.values())


def test_inverse_dynamics_head_is_off_by_default_and_trains_only_the_endo_encoder():
    """``world_model.inverse_scale`` (beyond the paper): absent at 0; when on, ``wm/inverse``
    is a scaled loss whose gradient reaches the endo encoder and the head, never the RSSM (whose
    state was fed the action), the decoders or the exo branch, and the action of a pair that
    crosses an episode start is not read."""
    plain = world_model("seex")
    assert not hasattr(plain, "inverse")
    data = prepare_batch(fake_batch(), ACTIONS, torch.device("cpu"))
    assert "wm/inverse" not in plain.loss(data, use_reward=False).losses

    torch.manual_seed(0)
    model = world_model("seex", "world_model.inverse_scale=2.5")
    output = model.loss(data, use_reward=False)
    assert output.scales["wm/inverse"] == 2.5 and torch.isfinite(output.losses["wm/inverse"])
    model.zero_grad()
    output.losses["wm/inverse"].backward()
    endo = [p.grad for p in model.endo.encoder.parameters()]
    exo = [p.grad for p in model.exo.parameters()]
    assert any(g is not None and g.abs().sum() > 0 for g in endo)
    assert all(g is None or g.abs().sum() == 0 for g in exo)
    for part in (model.endo.rssm, model.endo.decoder, model.mixer):
        assert all(p.grad is None or p.grad.abs().sum() == 0 for p in part.parameters())

    batch = fake_batch()
    batch["is_first"][:, 3] = True  # an episode starts at step 3
    data = prepare_batch(batch, ACTIONS, torch.device("cpu"))
    other = prepare_batch({**batch, "action": batch["action"].clone()}, ACTIONS,
                          torch.device("cpu"))
    other.action[:, 3] += 5.0  # the action "before" a first step is never a transition
    embed = model.observe(data)["endo"].embed.detach()
    assert model.inverse_loss(data, embed) == model.inverse_loss(other, embed)
    other.action[:, 4] += 5.0
    assert model.inverse_loss(data, embed) < model.inverse_loss(other, embed)


def _square_batch(moving: bool, generator: torch.Generator, batch=4, length=8):
    """Random actions in [-1, 1]² and frames of a white 8-pixel square on black: moved by 4
    pixels per unit of action (``moving``) or standing still at a random place for the whole
    sequence (frames that do not move: the actions are in no image)."""
    action = torch.rand(batch, length, ACTIONS, generator=generator) * 2 - 1
    start = torch.randint(4, 52, (batch, 1, 2), generator=generator).float()
    if moving:
        start = torch.full((batch, 1, 2), 28.0)
        # action[:, t] = a_{t-1} leads to frame t; frame 0 is the start
        place = start + 4 * torch.cat([torch.zeros(batch, 1, 2), action[:, 1:]], 1).cumsum(1)
    else:
        place = start.expand(batch, length, 2)
    pixels = torch.arange(64).float()
    x = (pixels - place[..., :1]).unsqueeze(-2)  # [B, T, 1, 64]
    y = (pixels - place[..., 1:]).unsqueeze(-1)  # [B, T, 64, 1]
    inside = (x >= 0) & (x < 8) & (y >= 0) & (y < 8)
    image = (inside.to(torch.uint8) * 255).unsqueeze(-1).expand(-1, -1, -1, -1, 3)
    is_first = torch.zeros(batch, length, dtype=torch.bool)
    is_first[:, 0] = True
    return prepare_batch({"image": image.contiguous(), "action": action, "is_first": is_first},
                         ACTIONS, torch.device("cpu"))


@pytest.mark.parametrize(("name", "head", "key"), [
    ("seex", "world_model.inverse_scale=1", "wm/inverse"),
    ("dreamer", "world_model.inverse_scale=1", "wm/inverse"),
    ("seex", "world_model.inverse_steps_scale=1@world_model.inverse_steps=1", "wm/inverse_steps")])
def test_no_inverse_head_can_reach_its_floor_from_the_actions_alone(name, head, key):
    """Trained on its own term alone (every parameter of the world model free), an inverse
    head's held-out loss on frames that do not move stays at chance (½ Σ Var a = 1/3 for
    uniform actions in [-1, 1]²): it reads nothing that was fed the action (a head on the
    RSSM state [h, z] goes to 0.02 here). Where the action moves the square, the same training
    goes well below chance."""
    generator = torch.Generator().manual_seed(0)
    chance = ACTIONS * 0.5 / 3
    held_out = {}
    for moving in (False, True):
        model = world_model(name, *head.split("@"))
        optimiser = torch.optim.Adam(model.parameters(), lr=3e-3)
        for _ in range(100):
            loss = model.loss(_square_batch(moving, generator), use_reward=False).losses[key]
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
        with torch.no_grad():
            data = _square_batch(moving, generator, batch=32)
            held_out[moving] = float(model.loss(data, use_reward=False).losses[key])
    assert held_out[False] > 0.8 * chance, held_out
    assert held_out[True] < 0.4 * chance, held_out

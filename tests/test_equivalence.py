"""Same seed, same losses: no speed optimisation may change the mathematics.

Two kinds of checks:

* an optimised path against the plain path it replaces, on identical inputs. Whole agent
  updates with ``channels_last`` on vs off are here; the others sit beside the code they test:
  the fused sigmoid mask-mix losses vs plain autograd
  (``tests/test_world_model.py::test_fused_mixed_losses_match_autograd_values_and_gradients``),
  the chunked kNN vs the dense matrix (``tests/test_baselines.py::test_chunked_knn_equals_dense``
  and ``::test_chunked_particle_reward_equals_dense_with_rms_and_clip``), the batched ensemble
  vs a loop over heads (``tests/test_nets.py::test_ensemble_*``), the decoder's first layer as a
  matmul vs its transposed conv
  (``tests/test_nets.py::test_decoder_first_layer_equals_its_transposed_conv``), the
  disagreement's hand-written backward vs ``torch.var``
  (``tests/test_intrinsic.py::test_disagreement_value_and_gradient_equal_torch_var``);
* a golden pin: three fp32 updates of the ``debug`` SeeX and Dreamer agents from a fixed seed on
  a fixed synthetic batch give the losses recorded below (rtol 1e-4). An "optimisation" that
  changes what is computed fails here even if it comes with its own reference. The numbers were
  recorded once, at the commit that added this file, on one thread (``tests/conftest.py``);
  re-record them only for a deliberate change of the method, and say so in the commit.
"""

import pytest
import torch

from seex.agent import load_agent_config, make_agent

torch.set_num_threads(1)

ACTIONS = 6  # walker's action size
CASES = [("seex", "intrinsic"), ("dreamer", "extrinsic")]  # extrinsic: Dreamer's behaviour runs


def fixed_batch(size: int = 2, length: int = 8) -> dict[str, torch.Tensor]:
    """The same replay batch ``[B, T, ...]`` at every call (its own generator)."""
    generator = torch.Generator().manual_seed(0)
    is_first = torch.zeros(size, length, dtype=torch.bool)
    is_first[:, 0] = True
    image = torch.randint(0, 256, (size, length, 64, 64, 3), dtype=torch.uint8,
                          generator=generator)
    return {"image": image,
            "action": torch.rand(size, length, ACTIONS, generator=generator) * 2 - 1,
            "reward": torch.rand(size, length, generator=generator), "is_first": is_first,
            "is_terminal": torch.zeros(size, length, dtype=torch.bool)}


def debug_agent(name: str, *overrides: str):
    """A ``debug``-preset walker agent in fp32 built from seed 0."""
    config = load_agent_config("debug", name, "walker", ["precision=fp32", *overrides])
    torch.manual_seed(0)
    return make_agent(config, ACTIONS)


def three_updates(model, reward: str) -> list[dict[str, float]]:
    """The metrics of three updates on :func:`fixed_batch`, sampling from seed 1."""
    batch = fixed_batch()
    torch.manual_seed(1)
    return [model.update(batch, reward=reward) for _ in range(3)]


@pytest.mark.parametrize(("name", "reward"), CASES)
def test_channels_last_updates_give_the_same_losses_and_weights(name, reward):
    plain, fast = debug_agent(name), debug_agent(name, "channels_last=true")
    fast.load_state_dict(plain.state_dict())
    expected, got = three_updates(plain, reward), three_updates(fast, reward)
    for step, (a, b) in enumerate(zip(got, expected, strict=True)):
        assert a.keys() == b.keys()
        for key in a:
            assert a[key] == pytest.approx(b[key], rel=1e-4, abs=1e-6), (step, key)
    weights = plain.state_dict()
    for key, value in fast.state_dict().items():
        if not key.startswith("optim."):  # module tensors (optimiser states are dicts)
            torch.testing.assert_close(value, weights[key], rtol=1e-4, atol=1e-6)


# Recorded with `three_updates(debug_agent(name), reward)`; re-recorded when the behaviour learning,
# the optimiser, the GRU, the disagreement heads and the default actor became URLB-pixels'
# (docs/parity.md), and when the critic's output layer started at zero (behavior.critic_init).
GOLDEN: dict[str, list[dict[str, float]]] = {
    "seex": [
        {"wm/loss": 2121.02, "wm/recon": 523.6924, "wm/exo_rec": 531.7758,
         "wm/endo/kl_value": 0.06204963, "wm/exo/kl_value": 0.102677, "wm/mask_mean": 0.5081367,
         "intrinsic/loss": 2.071864, "actor/loss": -0.06642167, "critic/loss": 0.00297088,
         "behavior/return": 0.07323968},
        {"wm/loss": 2119.18, "wm/recon": 523.3452, "wm/exo_rec": 531.2784,
         "wm/endo/kl_value": 0.05691241, "wm/exo/kl_value": 0.1001317, "wm/mask_mean": 0.508581,
         "intrinsic/loss": 2.03511, "actor/loss": -0.06884582, "critic/loss": 0.003146045,
         "behavior/return": 0.07577203},
        {"wm/loss": 2117.434, "wm/recon": 523.015, "wm/exo_rec": 530.8063,
         "wm/endo/kl_value": 0.05920691, "wm/exo/kl_value": 0.104933, "wm/mask_mean": 0.5090292,
         "intrinsic/loss": 2.052052, "actor/loss": -0.07265558, "critic/loss": 0.00353666,
         "behavior/return": 0.08026536},
    ],
    "dreamer": [
        {"wm/loss": 526.3419, "wm/recon": 525.197, "wm/reward": 0.1449501,
         "wm/endo/kl_value": 0.06204963, "actor/loss": -0.09668002, "critic/loss": 0.01520127,
         "behavior/return": 0.1111578},
        {"wm/loss": 525.9291, "wm/recon": 524.7947, "wm/reward": 0.134434,
         "wm/endo/kl_value": 0.06234502, "actor/loss": -0.05357121, "critic/loss": 0.01435278,
         "behavior/return": 0.06738602},
        {"wm/loss": 525.5729, "wm/recon": 524.4222, "wm/reward": 0.1506963,
         "wm/endo/kl_value": 0.0655662, "actor/loss": -0.1169645, "critic/loss": 0.01794665,
         "behavior/return": 0.1444882},
    ],
}


@pytest.mark.parametrize(("name", "reward"), CASES)
def test_golden_losses_of_three_fp32_updates(name, reward):
    got = three_updates(debug_agent(name), reward)
    assert len(got) == len(GOLDEN[name]) == 3
    for step, expected in enumerate(GOLDEN[name]):
        for key, value in expected.items():
            assert got[step][key] == pytest.approx(value, rel=1e-4, abs=1e-6), (step, key)

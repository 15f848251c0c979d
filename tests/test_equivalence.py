"""Same seed, same losses: no speed optimisation may change the mathematics (issue 7).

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


# Recorded with `three_updates(debug_agent(name), reward)` at the commit that added this file.
GOLDEN: dict[str, list[dict[str, float]]] = {
    "seex": [
        {"wm/loss": 2111.904, "wm/recon": 524.0974, "wm/exo_rec": 528.6021,
         "wm/endo/kl_value": 0.09030108, "wm/exo/kl_value": 0.08479884,
         "wm/mask_mean": 0.5054918, "intrinsic/loss": 0.2098867, "actor/loss": -0.1157492,
         "critic/loss": 0.008230194, "behavior/return": 0.1167414},
        {"wm/loss": 2110.368, "wm/recon": 523.7944, "wm/exo_rec": 528.1913,
         "wm/endo/kl_value": 0.1038827, "wm/exo/kl_value": 0.09538389, "wm/mask_mean": 0.5058715,
         "intrinsic/loss": 0.2037579, "actor/loss": -0.173214, "critic/loss": 0.01417882,
         "behavior/return": 0.1750881},
        {"wm/loss": 2108.894, "wm/recon": 523.4935, "wm/exo_rec": 527.8002,
         "wm/endo/kl_value": 0.08886421, "wm/exo/kl_value": 0.09002679,
         "wm/mask_mean": 0.5062449, "intrinsic/loss": 0.2095161, "actor/loss": -0.1891265,
         "critic/loss": 0.01081166, "behavior/return": 0.1912264},
    ],
    "dreamer": [
        {"wm/loss": 551.8803, "wm/recon": 550.7119, "wm/reward": 0.1684195,
         "wm/endo/kl_value": 0.09030108, "actor/loss": 0.1011802, "critic/loss": 0.01594361,
         "behavior/return": -0.1028997},
        {"wm/loss": 551.1459, "wm/recon": 549.9641, "wm/reward": 0.1819044,
         "wm/endo/kl_value": 0.0911719, "actor/loss": -0.01362638, "critic/loss": 0.01713336,
         "behavior/return": 0.01330367},
        {"wm/loss": 550.4606, "wm/recon": 549.2784, "wm/reward": 0.1821282,
         "wm/endo/kl_value": 0.08840004, "actor/loss": -0.04327545, "critic/loss": 0.01261992,
         "behavior/return": 0.04323524},
    ],
}


@pytest.mark.parametrize(("name", "reward"), CASES)
def test_golden_losses_of_three_fp32_updates(name, reward):
    got = three_updates(debug_agent(name), reward)
    assert len(got) == len(GOLDEN[name]) == 3
    for step, expected in enumerate(GOLDEN[name]):
        for key, value in expected.items():
            assert got[step][key] == pytest.approx(value, rel=1e-4, abs=1e-6), (step, key)

"""Options of the actor-critic trained in imagination, beside it (DreamerV2 / SeeX Table 2)."""

from __future__ import annotations

from dataclasses import dataclass

from seex.options import opt


@dataclass
class BehaviorConfig:
    """The actor-critic trained in imagination (DreamerV2)."""

    horizon: int = opt(15, "imagination horizon H")
    discount: float = opt(0.99, "discount γ")
    return_lambda: float = opt(0.95, "λ of the λ-returns")
    actor_layers: int = opt(4, "hidden layers of the actor")
    actor_units: int = opt(400, "hidden width of the actor")
    critic_layers: int = opt(4, "hidden layers of the critic")
    critic_units: int = opt(400, "hidden width of the critic")
    actor_entropy: float = opt(0.0, "weight η of the actor's entropy bonus: each method's "
                                    "URLB-pixels actor_ent (0 for Plan2Explore, and so SeeX, "
                                    "ICM, RND, LBS, APT and APS; the dreamer and diayn presets "
                                    "set 1e-4 and 0.1)")
    actor_dist: str = opt("trunc_normal", "the actor's distribution: trunc_normal (URLB-pixels': "
                                          "a Normal around tanh(x), clipped to [-1, 1]) | "
                                          "tanh_normal (a tanh-squashed Normal)")
    actor_min_std: float = opt(0.1, "minimum std of the actor's Normal")
    actor_init_std: float = opt(0.0, "trunc_normal: the std of the actor's Normal at the start "
                                     "(0: URLB-pixels', 1 + actor_min_std; it lies in "
                                     "(actor_min_std, 2 + actor_min_std))")
    critic_init: str = opt("zero", "the critic's output layer at the start: zero (DreamerV3: "
                                   "v ≡ 0, so no actor climbs a random critic) | random "
                                   "(PyTorch's default, as URLB-pixels)")
    target_every: int = opt(100, "updates between copies of the critic into its target")
    actor_grad: str = opt("dynamics", "the actor's gradient: dynamics (backpropagated through "
                                      "the imagined dynamics; URLB-pixels') | reinforce (the "
                                      "likelihood ratio of the taken actions times their "
                                      "advantage over the target critic) | both (DreamerV2's "
                                      "mix of the two, actor_grad_mix)")
    actor_grad_mix: float = opt(0.1, "actor_grad=both: the dynamics term's weight, REINFORCE's "
                                     "1 - mix (DreamerV2's actor_grad_mix, 0.1)")
    return_norm: bool = opt(False, "DreamerV3's return normalisation: the actor's returns and "
                                   "advantages divided by max(1, P95 - P5) of the λ-returns "
                                   "(each percentile a running mean, decay 0.99)")

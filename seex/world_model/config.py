"""Options of the world model (one branch or SeeX's separated pair), beside the model.

The defaults are the ``paper`` values (URLB-pixels sizes, SeeX Table 2;
docs/architecture.md#networks-and-hyper-parameters).
Exo-Rec weight α: ``exo_rec_scale = None`` means "the domain's value" (paper §5.4: 3 for walker,
1 for quadruped and jaco; 1 for ``toy``, see :data:`DOMAIN_EXO_REC`), resolved by
:meth:`WorldModelConfig.exo_rec_alpha`.
"""

from __future__ import annotations

from dataclasses import dataclass

from seex.errors import SeexError
from seex.nets.image import check_image_size
from seex.options import check_choice, opt

DOMAIN_EXO_REC = {"walker": 3.0, "quadruped": 1.0, "jaco": 1.0, "toy": 1.0}
MASK_SQUASHES = ("sigmoid", "softmax")
CONTINGENCY_SCORES = ("expected", "pointwise")  # seex.world_model.contingency.score
CONTINGENCY_LABELS = ("current", "noisy_or")  # seex.world_model.contingency.Contingency
CONTINGENCY_HEADS = ("pixel", "mixture")  # seex.world_model.contingency.Contingency


@dataclass
class WorldModelConfig:
    """Sizes and loss weights of the world model (one branch or the separated pair)."""

    encoder_depth: int = opt(48, "channels of the first encoder conv (×1,2,4,8; embed 32× at "
                                 "64 × 64)")
    decoder_depth: int = opt(48, "channels of the last hidden decoder layer (×4,2,1)")
    image_size: int = opt(
        64, "side S of the square images the encoder takes and the decoders draw: 64 (the "
        "environments', the paper's) or another multiple of 8 from 48 on; the environments "
        "render 64 only, so another size is for batches from elsewhere (bench/scaling.py)")
    deter: int = opt(200, "GRU (deterministic) state size D")
    hidden: int = opt(200, "hidden width around the GRU")
    stoch: int = opt(32, "number of categorical stochastic variables S")
    classes: int = opt(32, "classes per stochastic variable C")
    unimix: float = opt(0.0, "uniform mixture weight of the categoricals (0.01 = 1 %)")
    kl_balance: float = opt(0.8, "KL balancing: weight of the prior-training side")
    kl_free: float = opt(1.0, "free nats, applied to the batch-mean KL of each branch")
    endo_kl_scale: float = opt(
        1.0, "weight of KL(post+ ‖ prior+) (or the one branch's KL); for SeeX it starts at 1 "
        "and ramps to this value with the separation schedule")
    exo_kl_scale: float = opt(
        1.0, "SeeX: weight of KL(post- ‖ prior-); starts at 1 and ramps to this value with the "
        "separation schedule")
    exo_rec_scale: float | None = opt(
        None, "Exo-Rec weight α on -ln q(o|s-); null = the domain's value "
        "(walker 3, quadruped 1, jaco 1, toy 1)")
    separation_delay: int = opt(
        0, "SeeX: updates before the separation pressures start (Exo-Rec α = 0, KL weights 1)")
    separation_ramp: int = opt(
        0, "SeeX: updates over which α and the KL weights then ramp linearly to their values")
    kl_delay: int | None = opt(
        None, "SeeX: updates before the KL weights start ramping from 1 to endo_kl_scale / "
        "exo_kl_scale; null = separation_delay (the KL weights follow Exo-Rec's schedule)")
    kl_ramp: int | None = opt(
        None, "SeeX: updates of that KL ramp; null = separation_ramp")
    mask_squash: str = opt(
        "sigmoid", "final mask m from the 1×1 conv of the two masks: 'sigmoid' of its 3 "
        "outputs, or 'softmax' over endo/exo of its 6 outputs (same function class)")
    image_scale: float = opt(1.0, "weight of the (mixed) image reconstruction loss")
    inverse_scale: float = opt(
        0.0, "beyond the paper: weight of an inverse-dynamics head that predicts a_{t-1} from "
        "the endo encoder's embeddings [e+_{t-1}, e+_t] (wm/inverse; trains the endo encoder and "
        "the head only, never reads the RSSM state, which was fed the action); 0 = off, as in "
        "the paper")
    inverse_steps_scale: float = opt(
        0.0, "beyond the paper, SeeX only: weight of a multi-step inverse head g(e+_t+k - "
        "e+_t, onehot(k)) -> a_t on the endo encoder's embedding, k = 1..inverse_steps "
        "(wm/inverse_steps; trains the endo encoder and g only, a supplement that speeds up "
        "action grounding); 0 = off (no head), as in the paper")
    inverse_steps: int = opt(
        3, "K: the largest step k of wm/inverse_steps (at least 1, less than batch_length)")
    zero_actions: bool = opt(
        False, "control experiment: the world model (both RSSMs, the inverse heads) is trained, "
        "filtered and imagined with all-zero actions while the agent acts normally; a "
        "separation the actions decide must fail under it")
    endo_kl_free: float | None = opt(
        None, "free nats of the endo KL alone; null = kl_free (0: extra content in s+ is "
        "never free)")
    exo_kl_free: float | None = opt(None, "free nats of the exo KL alone; null = kl_free")
    endo_rec_scale: float = opt(
        0.0, "beyond the paper: weight of the endo decoder's own reconstruction "
        "-ln q(o|s+) (wm/endo_rec), so the endo branch keeps learning where the mask is "
        "small; 0 = off, as in the paper")
    mask_action_scale: float = opt(
        0.0, "beyond the paper: weight of the action-dependence mask target (wm/mask_action): "
        "the endo prior is imagined open-loop with the batch's actions and with permuted ones, "
        "and the mask is trained (BCE) towards 1 where the two endo images differ and 0 where "
        "they agree; 0 = off")
    mask_action_steps: int = opt(
        3, "open-loop steps of the counterfactual imagination of wm/mask_action")
    mask_action_temperature: float = opt(
        0.02, "τ of the target y = 1 - exp(-Σ_c (ô+(a) - ô+(a'))² / τ)")
    mask_action_gate: float = opt(
        0.5, "nats per step the actions must save the endo prior (one-step, on the batch) for "
        "wm/mask_action to be fully on; it ramps in from half this value (so nothing is "
        "excluded before the actions are learned)")
    exo_adversary_scale: float = opt(
        0.0, "beyond the paper: weight of the exogeneity adversary: a head predicts a_{t-1} "
        "from [s-_{t-1}, s-_t] (wm/exo_adversary, trains the head only) and s- is trained "
        "to make it predict the batch-mean action (wm/exo_confusion, trains s- only); 0 = off")
    contingency_scale: float = opt(
        0.0, "beyond the paper: weight of the contingency head g's NLL (wm/contingency): a "
        "3-layer 3x3 conv head on [o_t, o_t - o_t-1] predicts a Gaussian over a_t-1 at every "
        "pixel; only g learns from it; 0 = off (no head)")
    contingency_width: int = opt(32, "hidden channels of the contingency head g")
    contingency_mask_scale: float = opt(
        0.0, "weight of wm/contingency_mask: the final mask is trained (BCE, summed over "
        "changed pixels and channels) towards 1[c_p > contingency_threshold] on the pixels that "
        "changed between frames; needs contingency_scale > 0; 0 = off")
    contingency_head: str = opt(
        "pixel", "what g's likelihood of a_t-1 is: 'pixel' = each pixel's Gaussian on its own "
        "(wm/contingency averaged over pixels), 'mixture' = one likelihood per transition, the "
        "mixture of the pixels' Gaussians weighted by a softmax attention over the pixels that "
        "g also outputs (after Choi et al. 2019; see contingency_score for its score and "
        "contingency_gate for the gate's unit)")
    contingency_threshold: float = opt(
        0.5, "τ_c: nats of g's per-pixel score c_p above which a changed pixel is labelled "
        "endogenous")
    contingency_change: float = opt(
        0.05, "δ: a pixel changed between frames when max_c |o_t - o_t-1| > δ (images in "
        "[-0.5, 0.5])")
    contingency_score: str = opt(
        "expected", "g's per-pixel score c: 'expected' = ½ ln(σ̄²/σ_p²), 'pointwise' = "
        "ln N(a; μ_p, σ_p) - ln N(a; ā, σ̄) for the action taken (nats, summed over action "
        "dims); with contingency_head=mixture 'expected' = ln(H·W·α_p) (the attention, "
        "without the action), 'pointwise' = ln(H·W·r_p) (the responsibility for the action "
        "taken)")
    contingency_gate: float = opt(
        0.05, "nats by which g's NLL (wm/contingency) must beat the batch marginal's, Σ_d ½ "
        "ln(2πe σ̄²_d), for wm/contingency_mask to be fully on; it is off below half this "
        "value (an untrained g labels every changed pixel 0); the unit follows "
        "contingency_head: nats per pixel for 'pixel', per transition for 'mixture'; 0 = "
        "always on")
    contingency_label: str = opt(
        "current", "what wm/contingency_mask trains towards the label: 'current' = the mask of "
        "frame t, 'noisy_or' = the union of the masks of t-1 and t, 1 - (1 - m_t-1)(1 - m_t) "
        "(a changed pixel is agent at t-1 or at t: both crescents of a moving disc)")
    contingency_consistency_scale: float = opt(
        0.0, "weight of wm/contingency_consistency: on the pixels that did not change, the "
        "final mask logits of frames t-1 and t pulled together (½ (l_t - l_t-1)² summed over "
        "pixels and channels per frame), so a label carries over a disc's unchanged interior; "
        "needs contingency_scale > 0; 0 = off")
    contingency_prewarm: int = opt(
        0, "steps of the contingency head g alone on replay batches of the seed frames before "
        "the first world-model update (its own Adam at contingency_prewarm_lr), so that its "
        "label exists while the branches' split is decided; needs contingency_scale > 0; 0 = "
        "off")
    contingency_prewarm_lr: float = opt(1e-3, "learning rate of g's pre-warm")
    contingency_pairs: int = opt(
        64, "frame pairs per update, drawn at random from the batch, that g and "
        "wm/contingency_mask see (g's full-resolution convs cost in proportion); 0 = all")
    openloop_scale: float = opt(
        0.0, "beyond the paper: weight of the open-loop reconstruction (wm/openloop_recon): "
        "from the posteriors at t-k both priors are rolled k = openloop_steps steps (endo with "
        "the batch's actions, exo without) and o_t is reconstructed from their images mixed by "
        "the mask of the prior features; on the separation schedule; 0 = off")
    openloop_steps: int = opt(
        3, "k: open-loop steps of wm/openloop_recon (at least 1, less than batch_length)")
    openloop_mask_scale: float = opt(
        0.0, "λ: weight of wm/openloop_mask, the open-loop mask summed over pixels and channels "
        "per frame, so that the exo prediction is the default wherever the endo one does not "
        "beat it; on the separation schedule; needs openloop_scale > 0; 0 = off")
    access_steps: int = opt(
        0, "beyond the paper, after Iso-Dream's information access: on the last k steps of "
        "every training sequence the exo image and mask logits are decoded from the exo prior "
        "rolled k steps open-loop (it sees no frame there), and the mixed reconstruction uses "
        "sg(endo image) with them; on from update 0; 0 = off, as in the paper")
    access_endo_grad: bool = opt(
        False, "with access_steps: the blind frames' reconstruction also trains the endo image "
        "(no sg), so the endo branch, the only one that sees those frames, is pushed to draw "
        "what the exo prediction cannot")
    reward_scale: float = opt(1.0, "weight of the reward loss (when a reward is learned)")
    reward_layers: int = opt(4, "hidden layers of the reward head")
    reward_units: int = opt(400, "hidden width of the reward head")

    def __post_init__(self) -> None:
        check_image_size(self.image_size)
        check_choice("world_model.mask_squash", self.mask_squash, MASK_SQUASHES)
        if self.mask_action_steps < 1:
            raise SeexError("world_model.mask_action_steps must be at least 1, got "
                            f"{self.mask_action_steps}")
        check_choice("world_model.contingency_score", self.contingency_score,
                     CONTINGENCY_SCORES)
        check_choice("world_model.contingency_label", self.contingency_label,
                     CONTINGENCY_LABELS)
        check_choice("world_model.contingency_head", self.contingency_head, CONTINGENCY_HEADS)
        self.check_contingency()
        self.check_openloop()
        self.check_minimums({"inverse_steps_scale": (0, "0 = off"),
                             "access_steps": (0, "k, the blind steps; 0 = off"),
                             "inverse_steps": (1, "K, the largest step of wm/inverse_steps")})
        if self.access_endo_grad and self.access_steps <= 0:
            raise SeexError("world_model.access_endo_grad needs information access: set "
                            "world_model.access_steps > 0")
        if self.mask_action_temperature <= 0 or self.mask_action_gate < 0:
            raise SeexError("world_model.mask_action_temperature must be > 0 and "
                            "world_model.mask_action_gate >= 0")

    def check_minimums(self, minimums: dict[str, tuple[float, str]]) -> None:
        """Each option at least its minimum: ``{name: (minimum, what the minimum means)}``."""
        for name, (minimum, meaning) in minimums.items():
            value = getattr(self, name)
            if value < minimum:
                raise SeexError(f"world_model.{name} must be >= {minimum} ({meaning}), got "
                                f"{value}")

    def check_needs(self, name: str, needed: str, what: str) -> None:
        """Option ``name`` > 0 only with option ``needed`` > 0 (``what`` that one turns on)."""
        if getattr(self, name) > 0 and getattr(self, needed) <= 0:
            raise SeexError(f"world_model.{name} needs {what}: set world_model.{needed} > 0")

    def check_contingency(self) -> None:
        """The contingency options' ranges (:mod:`seex.world_model.contingency`)."""
        self.check_minimums({
            "contingency_scale": (0, "0 = off"), "contingency_mask_scale": (0, "0 = off"),
            "contingency_change": (0, "0 = every pixel that changed at all"),
            "contingency_gate": (0, "0 = always on"), "contingency_pairs": (0, "0 = all"),
            "contingency_width": (1, "g's hidden channels"),
            "contingency_consistency_scale": (0, "0 = off"),
            "contingency_prewarm": (0, "0 = off"), "contingency_prewarm_lr": (0, "0 = off")})
        self.check_needs("contingency_mask_scale", "contingency_scale", "the contingency head")
        self.check_needs("contingency_consistency_scale", "contingency_scale",
                         "the contingency head")
        self.check_needs("contingency_prewarm", "contingency_scale", "the contingency head")

    def check_openloop(self) -> None:
        """The open-loop options' ranges (:mod:`seex.world_model.openloop`); that
        ``openloop_steps`` is less than the batch length is checked with the agent's
        ``batch_length``."""
        self.check_minimums({"openloop_scale": (0, "0 = off"),
                             "openloop_mask_scale": (0, "0 = off"),
                             "openloop_steps": (1, "k, the open-loop steps")})
        self.check_needs("openloop_mask_scale", "openloop_scale", "the open-loop reconstruction")

    def exo_rec_alpha(self, domain: str) -> float:
        """α of Exo-Rec: ``exo_rec_scale`` or, if null, the domain's value."""
        if self.exo_rec_scale is not None:
            return float(self.exo_rec_scale)
        return DOMAIN_EXO_REC[domain]
